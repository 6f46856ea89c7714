"""The sweep folder: the manifest, the summary lines appended as runs finish, the runs' frames.

| file | what |
|---|---|
| ``sweep.json`` | the spec, the scenario's hash, the swept parameters and their units, the variants, the analysis |
| ``summary.jsonl`` | one JSON line per finished run, appended (write + flush + fsync) as runs finish |
| ``runs/<run_id>.parquet`` | the run's frame (also the rows before a failure), written to a temporary name and renamed before its summary line is appended |
| ``summary.csv`` | the summary as a table, rewritten at the end of each session |

A run is finished when its summary line exists: a trailing partial line (a killed writer) is
ignored and cut off before the next append, a frame without its summary line is recomputed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

SUMMARY_FILE, SUMMARY_CSV, MANIFEST_FILE, RUNS_DIR = "summary.jsonl", "summary.csv", "sweep.json", "runs"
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


def manifest(spec, total: int) -> dict:
    return {"title": spec.title, "spec_file": str(spec.path) if spec.path else None, "spec_text": spec.text,
            "scenario_file": str(spec.scenario), "scenario_hash": spec.scenario_hash,
            "fingerprint": spec.fingerprint(), "kind": spec.kind, "parameters": list(spec.parameters),
            "links": spec.links, "overrides": spec.overrides, "variants": spec.variants,
            "seed_parameter": spec.seed_parameter, "replicates": spec.replicates, "seed": spec.seed,
            "units": spec.units, "variable_units": spec.variable_units, "analysis": spec.analysis, "runs": total}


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
