"""Result of a run: a pandas frame indexed by time, the metrics, the structure it ran; written to disk
as Parquet (or CSV) plus a metadata JSON. Only files of the names below (and the figures) are
written; nothing else in the output folder is touched."""

from __future__ import annotations

import hashlib
import math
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
    structure: object = None  # the cosim.structure.SystemStructure that ran (None when read back)
    status: str = "ok"  # or "failed"
    error: str | None = None
    wall_time: float = 0.0  # [s]
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    folder: Path | None = None
    metadata: dict = field(default_factory=dict)  # what metadata.json holds (a result read back)
    fired_events: list = field(default_factory=list)  # condition events that fired: dicts (when, held_s, ...)
    end: dict | None = None  # an FMU ended the simulation early: component, time_s, message
    kernel: str = ""  # the loop that took the macro steps: "compiled" (cosim.step_kernel) or "python" (why)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def scenario(self):
        return self.structure.scenario if self.structure is not None else None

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

    @property
    def title(self) -> str:
        if self.structure is not None:
            return self.structure.title
        return str(self.metadata.get("title") or (self.folder.name if self.folder else "run"))

    def charts(self) -> dict:
        """File name -> cosim.plots.Chart of this run: its analysis's figures (for a result read back,
        the analysis its metadata recorded; without one, the recorded signals of each component)."""
        from .analysis import analysis_of, recorded_analysis

        if not len(self.frame):
            return {}
        if self.structure is not None:
            return analysis_of(self.structure).charts(self.frame, self.title)
        return recorded_analysis(self.metadata.get("analysis") or {}).charts(self.frame, self.title)

    def figures(self) -> dict:
        """File name -> matplotlib Figure of each of `charts`."""
        from .plots import draw_all

        return draw_all(self.charts())

    def summary_text(self) -> str:
        lines = [f"**{self.title}** — status {self.status}, {self.simulated_time:.4g} s simulated in "
                 f"{len(self.frame)} rows, wall time {self.wall_time:.3f} s"]
        if self.error:
            lines.append(f"\n```\n{self.error}\n```")
        if self.metrics:
            lines += ["", "| metric | value |", "|---|---|"]
            lines += [f"| {key} | {value:.6g} |" if isinstance(value, float) else f"| {key} | {value} |"
                      for key, value in self.metrics.items()]
        return "\n".join(lines)

    def _ipython_display_(self):
        """In Jupyter: the metrics and the run's figures, inline."""
        from IPython.display import Image, Markdown, display

        from .plots import png_bytes

        display(Markdown(self.summary_text()))
        for fig in self.figures().values():
            display(Image(data=png_bytes(fig), format="png"))

    def __repr__(self):
        return (f"<Result {self.title!r}: {self.status}, {len(self.frame)} rows x {len(self.frame.columns)} columns, "
                f"{len(self.metrics)} metrics>")


# a recorded variable's column type by its kind (cosim.descriptions.KINDS); Reals stay float64
COLUMN_DTYPES = {"integer": "int64", "unsigned": "uint64", "enumeration": "int64", "boolean": "bool"}


def make_frame(times, values, columns, units: dict[str, str], kinds: dict[str, str] | None = None,
               texts: list | None = None) -> pd.DataFrame:
    """The frame of recorded rows (float64, as the master holds them) with each column of its
    variable's type: Integer and Enumeration int64 (FMI 3.0 UInt* uint64), Boolean bool, String str
    (Binary bytes) decoded from `texts`, the execution's string table in code order."""
    frame = pd.DataFrame(values, index=pd.Index(times, name="time"), columns=columns)
    for column, kind in (kinds or {}).items():
        if column not in frame:
            continue
        if kind in COLUMN_DTYPES:
            frame[column] = frame[column].astype(COLUMN_DTYPES[kind])
        elif kind in ("string", "binary"):
            decoded = [texts[int(c)] for c in frame[column]] if texts is not None else [""] * len(frame)
            frame[column] = pd.Series(decoded, index=frame.index, dtype=object)
    frame.attrs["units"] = {c: units.get(c, "1") for c in columns}
    return frame


def file_hash(path: Path) -> str:
    """SHA-256 of a file; of a folder (an extracted FMU), of its files' relative names and bytes in order."""
    path = Path(path)
    if not path.is_dir():
        return hashlib.sha256(path.read_bytes()).hexdigest()
    digest = hashlib.sha256()
    for member in sorted(p for p in path.rglob("*") if p.is_file()):
        digest.update(str(member.relative_to(path)).encode() + b"\0" + member.read_bytes())
    return digest.hexdigest()


def package_versions() -> dict[str, str]:
    versions = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("cosim", "numpy", "scipy", "pandas", "pyarrow", "fmpy"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def write(result: Result, folder: Path, fmt: str = "parquet", chunks=None, rows: int | None = None) -> list[Path]:
    """Write the frame and the metadata into `folder`; returns the files written. Each file is written
    whole under a temporary name and renamed into place (a reader never sees half of one, a crash
    leaves the previous one intact), the metadata last; the frame file of the other format, a previous
    run's, is removed so that reading the folder back gives this run. `chunks`: frames that make up
    the record (one Parquet row group each), streamed instead of `result.frame` (a record too large
    to load); `rows` their total."""
    folder.mkdir(parents=True, exist_ok=True)
    frame_file = folder / FRAME_FILES[fmt]
    staged = frame_file.with_name(f".{frame_file.name}.tmp")
    _write_frames(chunks if chunks is not None else [result.frame], staged, fmt)
    structure = result.structure
    scenario = structure.scenario
    fmus = {c.name: c.model.path for c in structure.components.values() if c.kind == "fmu"}
    meta = {
        "status": result.status,
        "error": result.error,
        "title": structure.title,
        "scenario_file": str(scenario.path) if scenario.path else None,
        "scenario_hash": scenario.hash,
        "scenario_text": scenario.text,
        "overrides": dict(scenario.overrides),
        "analysis": {"kind": structure.analysis.kind, "signals": structure.analysis.signals},
        "fmus": {name: {"path": str(path), "sha256": file_hash(path)} for name, path in fmus.items()},
        "versions": package_versions(),
        "wall_time_s": result.wall_time,
        "simulated_time_s": result.simulated_time,
        "rows": len(result.frame) if rows is None else rows,
        "units": result.units,
        "metrics": result.metrics,
        "warnings": result.warnings,
        "fired_events": result.fired_events,
        "end": result.end,
        "kernel": result.kernel,
        "notes": list(getattr(structure, "notes", [])),
    }
    meta_file = folder / METADATA_FILE
    staged_meta = meta_file.with_name(f".{meta_file.name}.tmp")
    staged_meta.write_text(json.dumps(meta, indent=2, default=_json_default))
    for other in FRAME_FILES.values():
        if other != frame_file.name:
            (folder / other).unlink(missing_ok=True)
    staged.replace(frame_file)
    staged_meta.replace(meta_file)
    return [frame_file, meta_file]


def _write_frames(frames, path: Path, fmt: str) -> None:
    """Frames one after the other into one file: Parquet row groups (the schema of the first), or CSV."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if fmt == "csv":
        with open(path, "w", newline="") as handle:
            for k, frame in enumerate(frames):
                frame.to_csv(handle, header=k == 0)
        return
    writer = schema = None
    try:
        for frame in frames:
            table = pa.Table.from_pandas(frame, schema=schema, preserve_index=True)
            if writer is None:
                schema = table.schema
                writer = pq.ParquetWriter(path, schema)
            writer.write_table(table)
    finally:
        if writer is not None:
            writer.close()


def _json_default(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


class ResultFileError(ValueError):
    """A run folder's file cut short, corrupted, or not of the shape cosim writes (said with the file)."""


# metadata.json's entries that a reader relies on, and their JSON types
METADATA_TYPES = {"title": str, "status": str, "metrics": dict, "units": dict, "analysis": dict, "warnings": list,
                  "fired_events": list, "fmus": dict, "versions": dict}


def read_metadata(folder: str | Path) -> dict:
    """A run folder's metadata.json, checked to be what cosim writes (ResultFileError else)."""
    return read_json_object(Path(folder) / METADATA_FILE, METADATA_TYPES)


def read_json_object(path: Path, types: dict, required: tuple[str, ...] = ()) -> dict:
    """A JSON file cosim wrote (a run's metadata, a sweep's manifest): an object with the `required`
    entries, whose entries `types` names have those JSON types where present; ResultFileError, naming the
    file and the entry, else."""
    try:
        content = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultFileError(f"{path}: not a JSON file as cosim writes it ({exc})") from None
    if not isinstance(content, dict):
        raise ResultFileError(f"{path}: expected a JSON object, got a {type(content).__name__}")
    missing = [key for key in required if key not in content]
    if missing:
        raise ResultFileError(f"{path}: no '{missing[0]}' entry (not written by cosim, or edited)")
    for key, kind in types.items():
        if content.get(key) is not None and not isinstance(content[key], kind):
            raise ResultFileError(f"{path}: '{key}' is of type {type(content[key]).__name__}, expected a "
                                  f"{'JSON object' if kind is dict else 'list' if kind is list else 'string'}")
    return content


def read_frame(folder: str | Path) -> pd.DataFrame:
    """The result frame of a run folder, with its units in `.attrs`."""
    folder = Path(folder)
    meta = read_metadata(folder)
    path = folder / FRAME_FILES["parquet"]
    if not path.is_file():
        path = folder / FRAME_FILES["csv"]
    try:
        frame = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path, index_col="time")
    except OSError:
        raise
    except Exception as exc:  # cut short or not of this format: pyarrow's and pandas' errors have no common base
        raise ResultFileError(f"{path}: cannot be read as {path.suffix[1:]} ({type(exc).__name__}: {exc})") from None
    frame.attrs["units"] = meta.get("units") or {}
    return frame


def read_run(folder: str | Path) -> Result:
    """A written run folder back as a Result (frame, metrics, status and the metadata)."""
    folder = Path(folder)
    meta = read_metadata(folder)
    return Result(frame=read_frame(folder), metrics=dict(meta.get("metrics") or {}), status=meta.get("status") or "ok",
                  error=meta.get("error"), wall_time=_number(meta.get("wall_time_s")),
                  warnings=list(meta.get("warnings") or []), folder=folder, metadata=meta,
                  fired_events=list(meta.get("fired_events") or []), end=meta.get("end"), kernel=meta.get("kernel", ""))


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
