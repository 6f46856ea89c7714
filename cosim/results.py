"""Result of a run: a pandas frame indexed by time, the metrics, the scenario; written to disk as
Parquet (or CSV) plus a metadata JSON. Only files of the names below are written; nothing else in the
output folder is touched."""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import pandas as pd

FRAME_FILES = {"parquet": "result.parquet", "csv": "result.csv"}
METADATA_FILE = "metadata.json"


@dataclass
class Result:
    frame: pd.DataFrame  # index 'time' [s], columns 'component.variable', units in frame.attrs['units']
    metrics: dict
    scenario: object  # cosim.scenario.Scenario
    status: str = "ok"  # or "failed"
    error: str | None = None
    wall_time: float = 0.0  # [s]
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    roles: dict[str, str] = field(default_factory=dict)  # role (motor, gear, cable, ...) -> component
    folder: Path | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def units(self) -> dict[str, str]:
        return self.frame.attrs.get("units", {})

    @property
    def simulated_time(self) -> float:
        return float(self.frame.index[-1] - self.frame.index[0]) if len(self.frame) else 0.0

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")


def make_frame(times, values, columns, units: dict[str, str]) -> pd.DataFrame:
    frame = pd.DataFrame(values, index=pd.Index(times, name="time"), columns=columns)
    frame.attrs["units"] = {c: units.get(c, "1") for c in columns}
    return frame


def file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def package_versions() -> dict[str, str]:
    versions = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("cosim", "numpy", "scipy", "pandas", "pyarrow", "fmpy"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def write(result: Result, folder: Path, fmt: str = "parquet", fmus: dict[str, Path] | None = None) -> list[Path]:
    """Write the frame and the metadata into `folder`; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    frame_file = folder / FRAME_FILES[fmt]
    if fmt == "parquet":
        result.frame.to_parquet(frame_file)
    else:
        result.frame.to_csv(frame_file)
    scenario = result.scenario
    meta = {
        "status": result.status,
        "error": result.error,
        "scenario_file": str(scenario.path) if scenario.path else None,
        "scenario_hash": scenario.hash,
        "scenario_text": scenario.text,
        "overrides": {k: v for k, v in scenario.overrides.items()},
        "fmus": {name: {"path": str(path), "sha256": file_hash(path)} for name, path in (fmus or {}).items()},
        "versions": package_versions(),
        "wall_time_s": result.wall_time,
        "simulated_time_s": result.simulated_time,
        "rows": len(result.frame),
        "units": result.units,
        "metrics": result.metrics,
        "warnings": result.warnings,
    }
    meta_file = folder / METADATA_FILE
    meta_file.write_text(json.dumps(meta, indent=2, default=_json_default))
    return [frame_file, meta_file]


def _json_default(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def read(folder: str | Path) -> pd.DataFrame:
    """The result frame of a run folder, with its units in `.attrs`."""
    folder = Path(folder)
    meta = json.loads((folder / METADATA_FILE).read_text())
    if (folder / FRAME_FILES["parquet"]).is_file():
        frame = pd.read_parquet(folder / FRAME_FILES["parquet"])
    else:
        frame = pd.read_csv(folder / FRAME_FILES["csv"], index_col="time")
    frame.attrs["units"] = meta.get("units", {})
    return frame
