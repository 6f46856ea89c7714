"""Progress of a sweep: a tqdm bar on a terminal (count, rate, ETA), else a plain line every tenth
of the runs or 10 s, or a callable progress(done, total, row)."""

from __future__ import annotations

import math
import shutil
import sys
import time


class Progress:
    """tqdm on a terminal (count, rate, ETA), else a plain line every `every` runs or 10 s; or a
    callable progress(done, total, row)."""

    def __init__(self, mode, total: int, initial: int, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.done, self.initial = total, initial, initial
        self.failed = 0
        self.started = time.monotonic()
        self.last_line = self.started
        self.callback = mode if callable(mode) else None
        if mode == "auto":
            mode = "bar" if hasattr(self.stream, "isatty") and self.stream.isatty() else "log"
        self.mode = "callback" if self.callback else (mode if mode in ("bar", "log") else "off")
        self.every = max(1, math.ceil((total - initial) / 10))  # ~10 lines, and one at least every 10 s
        self.bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            # a terminal that reports a size of 0 x 0 (a pseudo-terminal, some CI consoles) would hide the
            # bar (tqdm draws no bar below the last of 0 rows): 100 x 24 then
            size = shutil.get_terminal_size((100, 24))
            self.bar = tqdm(total=total, initial=initial, unit="run", file=self.stream, smoothing=0.1,
                            ncols=size.columns if size.columns > 0 else 100,
                            nrows=size.lines if size.lines > 0 else 24, desc="sweep")
        elif self.mode == "log" and total > initial:
            self.log(f"{total - initial} runs to do ({initial} of {total} already finished)")

    def log(self, text: str):
        if self.mode in ("log", "bar"):
            if self.bar is not None:
                self.bar.write(f"[sweep] {text}", file=self.stream)
            else:
                print(f"[sweep] {text}", file=self.stream, flush=True)

    def update(self, row: dict):
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.bar is not None:
            self.bar.update(1)
            if self.failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            if row["status"] != "ok":
                self.log(f"run {row['run_id']} {row['status']}: {row['error'].splitlines()[0][:160]}")
        elif self.mode == "log":
            now = time.monotonic()
            if row["status"] != "ok":
                self.log(f"run {row['run_id']} {row['status']}: {row['error'].splitlines()[0][:160]}")
            if (self.done - self.initial) % self.every == 0 or now - self.last_line > 10 or self.done == self.total:
                self.last_line = now
                elapsed = now - self.started
                n = self.done - self.initial
                rate = n / elapsed if elapsed > 0 else 0.0
                eta = (self.total - self.done) / rate if rate > 0 else math.inf
                self.log(f"{self.done}/{self.total} runs ({self.failed} failed) {60 * rate:.1f} runs/min, "
                         f"ETA {_duration(eta)}")
        elif self.callback:
            self.callback(self.done, self.total, row)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else \
        f"{seconds // 60}:{seconds % 60:02d}"
