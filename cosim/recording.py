"""Where a run's recorded rows go: the master fills a chunk of fixed size (memory that does not grow
with the run's length) and hands each full chunk to a sink — kept in memory (:class:`MemoryRecord`,
a run whose files are not written and that is not isolated), or appended to a spool on disk
(:class:`Spool`) that a process killed or crashed mid-run leaves readable up to its last whole row.

A row in the chunk is ``[row number, value of column 0, value of column 1, ...]``, float64 (strings
and binaries as codes of the execution's string table, whose texts the spool keeps beside the rows);
the sink gets them with the row number replaced by the row's time (:func:`row_times`). A spool's
chunk is itself a file mapped into memory, so that even the rows not yet handed over survive a
crash: whoever reads the spool after the process died finds them there."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from .isolation import SignalGuard
from .slaves import ComponentError

CHUNK_BYTES = 4 << 20  # [B] one chunk of recorded rows: memory per run, and what a crash can lose at most
FRAME_BYTES = 2 << 30  # [B] a record larger than this stays on disk: streamed into the result file, not loaded
ROW_GROUP_BYTES = 64 << 20  # [B] of rows per Parquet row group when a record is streamed into its file


def row_times(rows: np.ndarray, start: float, interval: float, end_time: float | None = None) -> np.ndarray:
    """The times [s] of rows by number: start + number * interval (from integers, never a sum of
    steps), rounded to 1e-12 s so that row 1900 at 1 ms is the double 1.9 (frame.loc[1.9] works);
    the row numbered -1 is an FMU's end request, at `end_time`."""
    times = np.round(start + rows * interval, 12)
    if end_time is not None:
        times[rows < 0] = end_time
    return times


class MemoryRecord:
    """The chunks of a run kept in memory."""

    def __init__(self):
        self.columns: list[str] = []
        self._blocks: list[np.ndarray] = []
        self.texts: list = [""]  # the string table's values in code order

    def start(self, columns: list[str], start: float = 0.0, interval: float = 1.0) -> None:
        self.columns = list(columns)
        self._blocks.clear()  # the texts stay: the string table codes them once per execution

    def chunk(self, rows: int, width: int) -> np.ndarray:
        return np.full((rows, width), np.nan)

    def append(self, block: np.ndarray) -> None:
        self._blocks.append(block.copy())

    def add_text(self, value) -> None:
        self.texts.append(value)

    def rows(self) -> np.ndarray:
        width = len(self.columns) + 1
        return np.concatenate(self._blocks) if self._blocks else np.zeros((0, width))

    def remove(self) -> None:
        self._blocks.clear()


class Spool:
    """A run's rows on disk, in `folder`: ``columns.json`` (written before the first row),
    ``rows.f64`` (the rows appended chunk by chunk with one write each), ``texts.jsonl`` (the
    string table's values, appended as they appear). Another process (the one that started the run
    in a child) reads it back after the child ended, however it ended."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._rows_path, self._columns_path = self.folder / "rows.f64", self.folder / "columns.json"
        self._texts_path, self._chunk_path = self.folder / "texts.jsonl", self.folder / "chunk.f64"
        self._fd = self._texts = None

    def start(self, columns: list[str], start: float = 0.0, interval: float = 1.0) -> None:
        """Columns and the time of row number r, start + r * interval [s], before the first row."""
        if self._fd is not None:
            os.close(self._fd)
        self._columns_path.write_text(json.dumps({"columns": list(columns), "start": start, "interval": interval}))
        self._fd = os.open(self._rows_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)

    def chunk(self, rows: int, width: int) -> np.ndarray:
        """The master's chunk, the file chunk.f64 mapped shared: what the master wrote is in the
        page cache, whatever becomes of its process."""
        chunk = np.memmap(self._chunk_path, dtype=np.float64, mode="w+", shape=(rows, width))
        chunk[:] = np.nan
        return chunk

    def append(self, block: np.ndarray) -> None:
        data = memoryview(np.ascontiguousarray(block)).cast("B")
        while data:  # a regular file takes it whole; a short write is continued, not lost
            data = data[os.write(self._fd, data):]

    def add_text(self, value) -> None:
        entry = {"b": value.hex()} if isinstance(value, bytes) else {"s": value}
        if self._texts is None:  # the texts stay across starts: the string table codes them once per execution
            self._texts = open(self._texts_path, "a", encoding="utf-8")
        self._texts.write(json.dumps(entry) + "\n")
        self._texts.flush()  # before the row that holds its code reaches the disk

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._texts is not None:
            self._texts.close()
            self._texts = None

    def _header(self) -> dict:
        try:
            return json.loads(self._columns_path.read_text())
        except (OSError, ValueError):  # the process died before it had bound its components
            return {"columns": [], "start": 0.0, "interval": 1.0}

    @property
    def columns(self) -> list[str]:
        return self._header()["columns"]

    @property
    def texts(self) -> list:
        texts = [""]
        if self._texts_path.is_file():
            for line in self._texts_path.read_text(encoding="utf-8").splitlines():
                try:
                    entry = json.loads(line)
                except ValueError:  # a line cut off by a crash: no row holds its code
                    break
                texts.append(bytes.fromhex(entry["b"]) if "b" in entry else entry["s"])
        return texts

    def rows(self) -> np.ndarray:
        """Every whole row written, as a memory map (a row cut off by a crash is left out). After a
        crash the chunk's rows not handed over (numbered, before the first NaN, past the last row
        written) are appended to the file first: the rows are never all in memory."""
        self.close()
        header = self._header()
        width = len(header["columns"]) + 1
        self._recover_chunk(header, width)
        size = self._rows_path.stat().st_size if self._rows_path.is_file() else 0
        n = size // (8 * width)
        if n == 0:
            return np.zeros((0, width))
        return np.memmap(self._rows_path, dtype=np.float64, mode="r", shape=(n, width))

    def _recover_chunk(self, header: dict, width: int) -> None:
        size = self._chunk_path.stat().st_size if self._chunk_path.is_file() else 0
        if size < 8 * width:
            return
        chunk = np.memmap(self._chunk_path, dtype=np.float64, mode="r", shape=(size // (8 * width), width))
        numbers = np.array(chunk[:, 0])
        pending = int(np.argmax(np.isnan(numbers))) if np.isnan(numbers).any() else len(numbers)
        left = np.array(chunk[:pending])
        del chunk
        self._chunk_path.unlink()  # recovered once
        if not pending:
            return
        left[:, 0] = row_times(left[:, 0], header["start"], header["interval"])
        written = self._rows_path.stat().st_size // (8 * width) if self._rows_path.is_file() else 0
        if written:  # handed over already when the process died (its chunk not yet emptied): not twice
            last = np.fromfile(self._rows_path, dtype=np.float64, count=width, offset=(written - 1) * 8 * width)[0]
            left = left[left[:, 0] > last]
        with open(self._rows_path, "r+b" if self._rows_path.is_file() else "wb") as handle:
            handle.truncate(written * 8 * width)  # a row cut off by the crash
            handle.seek(0, os.SEEK_END)
            handle.write(np.ascontiguousarray(left).tobytes())

    def remove(self) -> None:
        self.close()
        shutil.rmtree(self.folder, ignore_errors=True)


def chunk_rows(n_columns: int, n_rows: int) -> int:
    """Rows per chunk: CHUNK_BYTES of rows, at least 16, at most the run's rows."""
    return max(1, min(n_rows, max(16, CHUNK_BYTES // (8 * (n_columns + 1)))))


class RecordChunk:
    """The master's recorded rows not yet in the sink: the staged row ``[row number, values...]``
    copied in by :meth:`add`, handed to the sink by :meth:`flush` when full and at the run's end."""

    def __init__(self, sink, columns: list[str], n_rows: int, start: float, interval: float, stage_row: np.ndarray,
                 plausibility: "Plausibility"):
        self.sink, self.start, self.interval, self.plausibility = sink, start, interval, plausibility
        self.columns = columns
        sink.start(columns, start, interval)
        self._block = sink.chunk(chunk_rows(len(columns), n_rows), len(columns) + 1)
        self._rows = list(self._block)
        self._stage_row, self._stage = stage_row, stage_row[1:]
        self.restart()

    def restart(self) -> None:
        """Empty, for a run from the start (the sink's rows of an earlier run are dropped)."""
        if getattr(self, "written", 0):
            self.sink.start(self.columns, self.start, self.interval)
        self._block[:, 0] = np.nan
        self.fill = 0  # rows in the chunk
        self.written = 0  # rows recorded: in the sink and in the chunk
        self.end_time: float | None = None  # [s] the time of the row numbered -1 (an FMU's end request)

    def add(self, row: int) -> None:
        """The staged values as row number `row` (-1: an end request's row); a row recorded already
        (a failure found at its step) takes the newer values."""
        if 0 <= row < self.written:
            if self.fill:
                np.copyto(self._rows[self.fill - 1][1:], self._stage)
            return
        self._stage_row[0] = row  # its time is computed per chunk, from the number
        np.copyto(self._rows[self.fill], self._stage_row)
        self.fill += 1
        self.written += 1
        if self.fill == len(self._rows):
            self.flush()

    def flush(self, check: bool = True) -> None:
        """The rows, stamped with their times, to the sink; with `check` the plausibility bounds
        first (a value outside one ends the run: the rows up to the one that shows it stay). The
        chunk itself keeps its row numbers until it is emptied, and SIGINT and SIGTERM wait while
        it is handed over: an interruption or a second flush neither loses nor repeats a row."""
        n = self.fill
        if not n:
            return
        violation = None
        with SignalGuard():
            block = self._block[:n]
            times = row_times(block[:, 0], self.start, self.interval, self.end_time)
            violation = self.plausibility.violation(block, times) if check else None
            if violation is not None:
                n = violation[0] + 1
            rows = block[:n].copy()
            rows[:, 0] = times[:n]
            self.sink.append(rows)
            self.written -= self.fill - n
            self._block[:, 0] = np.nan  # handed over: a crash from here finds no row of it pending
            self.fill = 0
        if violation is not None:
            raise violation[1]


class Plausibility:
    """The structure's plausibility bounds (cosim.system.Bound: an FMU's declared min/max of an
    output, or a scenario's [bounds]), checked on each chunk, vectorized — the step loop pays
    nothing: row by row on the recorded columns, and on the connected outputs not recorded at the
    chunk's end."""

    def __init__(self, structure, columns: list[str], signal_index: dict, outputs: np.ndarray, components: dict):
        bounds = getattr(structure, "bounds", {}) or {}
        recorded = [(k, bounds[name]) for k, name in enumerate(columns) if name in bounds]
        names = {k: f"{name}.{var}" for (name, var), k in signal_index.items()}
        connected = [(k, bounds[names[k]]) for k in sorted(names) if names[k] in bounds and names[k] not in columns]
        self.columns, self.names, self.outputs = columns, names, outputs
        # an FMU's Reals (a Python block may record NaN for "no value yet": its own convention)
        fmu_reals = [k for k, name in enumerate(columns) if structure.variable(name).kind == "real"
                     and structure.components[name.split(".", 1)[0]].kind == "fmu"]
        self.real_columns = np.array([1 + k for k in fmu_reals], dtype=np.intp)
        self.units, self.components = structure.units, components
        self.bounded_columns = np.array([1 + k for k, _ in recorded], dtype=np.intp)
        self.column_bounds = [b for _, b in recorded]
        self.column_low = np.array([b.low for b in self.column_bounds])
        self.column_high = np.array([b.high for b in self.column_bounds])
        self.bounded_signals = np.array([k for k, _ in connected], dtype=np.intp)
        self.signal_bounds = [b for _, b in connected]
        self.signal_low = np.array([b.low for b in self.signal_bounds])
        self.signal_high = np.array([b.high for b in self.signal_bounds])

    def violation(self, block: np.ndarray, times: np.ndarray):
        """(row, ComponentError) of the first value outside its bound in the rows `block` (at
        `times` [s]), or of the first non-finite Real an FMU gave (the master stops at a non-finite
        connected output; one nobody reads is found here), else None."""
        if len(self.real_columns):
            bad = ~np.isfinite(block[:, self.real_columns])
            if bad.any():
                r, j = np.argwhere(bad)[0]
                name = self.columns[self.real_columns[j] - 1]
                comp, var = name.split(".", 1)
                return int(r), ComponentError(comp, float(times[r]), "a non-finite output",
                                              f"{var} = {block[r, self.real_columns[j]]}",
                                              list(getattr(self.components[comp], "log_lines", [])))
        if len(self.bounded_columns):
            values = block[:, self.bounded_columns]
            # a non-finite value is the master's to report (it stops the run where it appears)
            outside = ((values < self.column_low) | (values > self.column_high)) & np.isfinite(values)
            if outside.any():
                r, j = np.argwhere(outside)[0]
                return int(r), self._error(self.columns[self.bounded_columns[j] - 1], values[r, j],
                                           self.column_bounds[j], float(times[r]))
        if len(self.bounded_signals):
            values = self.outputs[self.bounded_signals]
            outside = ((values < self.signal_low) | (values > self.signal_high)) & np.isfinite(values)
            if outside.any():
                j = int(np.argmax(outside))
                return len(block) - 1, self._error(self.names[int(self.bounded_signals[j])], values[j],
                                                   self.signal_bounds[j], float(times[-1]))
        return None

    def _error(self, name: str, value: float, bound, time: float) -> ComponentError:
        comp, var = name.split(".", 1)
        unit = self.units.get(name, "")
        return ComponentError(comp, time, "an implausible value",
                              f"{var} = {value:.6g}{' ' + unit if unit and unit != '1' else ''} is outside "
                              f"[{bound.low:g}, {bound.high:g}] ({bound.origin})",
                              list(getattr(self.components[comp], "log_lines", [])))
