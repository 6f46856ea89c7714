"""The sweep folder: the manifest, the summary lines appended as runs finish, the runs' frames.

| file | what |
|---|---|
| ``sweep.json`` | the spec, the scenario's hash, the swept parameters and their units, the variants, the analysis |
| ``summary.jsonl`` | one JSON line per finished run, appended (write + flush + fsync) as runs finish |
| ``runs/<run_id>.parquet`` | the run's frame (also the rows before a failure), written to a temporary name and renamed before its summary line is appended |
| ``summary.csv`` | the summary as a table, rewritten at the end of each session |
| ``.sweep.lock`` | locked (flock) by the session running in the folder; records its pid, host and start |

A run is finished when its summary line exists: a trailing partial line (a killed writer) is
ignored and cut off before the next append, a frame without its summary line is recomputed.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import pandas as pd

SUMMARY_FILE, SUMMARY_CSV, MANIFEST_FILE, RUNS_DIR = "summary.jsonl", "summary.csv", "sweep.json", "runs"
LOCK_FILE = ".sweep.lock"
RUN_IDS = 2  # the run ids' scheme: 2 covers the scenario's content and the overrides (1, unnamed, did not)
FIXED_COLUMNS = ["run_id", "index", "point", "replicate", "seed", "variant"]
TAIL_COLUMNS = ["status", "error", "wall_time_s", "worker", "frame_file"]


def read_rows(folder: Path) -> list[dict]:
    """The summary lines of a sweep folder; a trailing partial line (a killed writer) is ignored and
    a run recorded twice (a retried run) counts once, its last record."""
    path = Path(folder) / SUMMARY_FILE
    if not path.is_file():
        return []
    rows: dict[str, dict] = {}
    for line in path.read_bytes().split(b"\n"):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            continue  # a partial line
        if isinstance(row, dict) and "run_id" in row:
            rows[row["run_id"]] = row
    return list(rows.values())


class SummaryWriter:
    """Appends summary lines: one os.write per line on an O_APPEND file, then fsync."""

    def __init__(self, folder: Path):
        self.path = Path(folder) / SUMMARY_FILE
        if self.path.is_file():  # cut off a partial line a killed writer left
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):
                with open(self.path, "r+b") as handle:
                    handle.truncate(data.rfind(b"\n") + 1)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, row: dict) -> None:
        line = (json.dumps(row, default=json_default) + "\n").encode()
        os.write(self.fd, line)
        os.fsync(self.fd)

    def close(self):
        os.close(self.fd)


_HELD_LOCKS: set[int] = set()  # the descriptors of the folder locks this process holds


def _drop_locks_in_child() -> None:
    """A forked child (a run's simulation process) drops its copies of the lock descriptors, so that
    the lock ends with the session's process and not with its last child; closing a copy unlocks nothing."""
    for fd in _HELD_LOCKS:
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()


os.register_at_fork(after_in_child=_drop_locks_in_child)


class FolderLock:
    """One session per sweep folder: an exclusive, non-blocking flock on LOCK_FILE, held while the
    session runs (a context manager). The kernel releases it when the holder dies, kill -9
    included, so a lock file left behind blocks nothing. The holder writes its pid, host and start
    time into the file for the message another session gets."""

    def __init__(self, folder: Path, what: str = ""):
        self.path = Path(folder) / LOCK_FILE
        self.what = what  # e.g. the spec: said in the message
        self.fd: int | None = None

    def __enter__(self) -> FolderLock:
        from .result import SweepError  # (result imports this module)

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)  # not O_TRUNC: it may name the holder
        except OSError as exc:
            raise SweepError(f"cannot write in the sweep folder {self.path.parent}: {exc}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise SweepError(f"{self.path.parent} is in use by another sweep ({holder}): one sweep per folder; "
                             "wait for it to end, or use another folder") from None
        except OSError as exc:
            os.close(fd)
            raise SweepError(f"cannot lock {self.path} ({exc}): a sweep folder must be on a file system with "
                             "file locks") from exc
        record = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(), "what": self.what}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        self.fd = fd
        _HELD_LOCKS.add(fd)
        return self

    def __exit__(self, *exc_info) -> None:
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        _HELD_LOCKS.discard(fd)
        try:
            os.ftruncate(fd, 0)  # no holder to name once released
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


def _holder(fd: int) -> str:
    try:
        record = json.loads(os.pread(fd, 4096, 0))
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(record["started"]))
        what = f", {record['what']}" if record.get("what") else ""
        return f"process {record['pid']} on {record['host']} since {started}{what}"
    except (OSError, ValueError, KeyError, TypeError):  # locked but not yet written (or not by cosim)
        return "a process that has not yet recorded itself in its lock file"


def json_default(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    return str(value)


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def frame_file(folder: Path, run_id: str) -> Path:
    return Path(folder) / RUNS_DIR / f"{run_id}.parquet"


def manifest(spec, total: int, scenario_text: str | None = None) -> dict:
    """The sweep folder's manifest.json: the spec, the scenario's text as the runs got it, its hash, the
    package versions of the machine that ran the sweep, the design's size."""
    from ..results import package_versions

    return {"title": spec.title, "spec_file": str(spec.path) if spec.path else None, "spec_text": spec.text,
            "scenario_file": str(spec.scenario), "scenario_text": scenario_text, "scenario_hash": spec.scenario_hash,
            "package_versions": package_versions(),
            "fingerprint": spec.fingerprint(), "kind": spec.kind, "parameters": list(spec.parameters),
            "links": spec.links, "overrides": spec.overrides, "variants": spec.variants,
            "seed_parameter": spec.seed_parameter, "replicates": spec.replicates, "seed": spec.seed,
            "units": spec.units, "variable_units": spec.variable_units, "analysis": spec.analysis, "runs": total,
            "run_ids": RUN_IDS}


def summary_frame(rows: list[dict], manifest: dict) -> pd.DataFrame:
    """The summary rows as a table in design order: the fixed columns, the parameters, the metrics,
    the status columns (the variant column only when the sweep has variants)."""
    fixed = [c for c in FIXED_COLUMNS if c != "variant" or manifest.get("variants")]
    frame = pd.DataFrame(rows)
    if frame.empty:
        return pd.DataFrame(columns=fixed + list(manifest.get("parameters", [])) + TAIL_COLUMNS)
    frame = frame.sort_values("index", kind="stable").reset_index(drop=True)
    params = [p for p in manifest.get("parameters", []) + list(manifest.get("links", {})) if p in frame]
    rest = [c for c in frame.columns if c not in FIXED_COLUMNS + params + TAIL_COLUMNS]
    frame["error"] = frame.get("error", pd.Series("", index=frame.index)).fillna("")
    frame["frame_file"] = frame.get("frame_file", pd.Series("", index=frame.index)).fillna("")
    return frame[[c for c in fixed + params + rest + TAIL_COLUMNS if c in frame]]
