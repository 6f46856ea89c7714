"""A sweep folder read back: the summary frame and the runs' frames (read lazily)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..results import read_json_object
from .store import FIXED_COLUMNS, MANIFEST_FILE, TAIL_COLUMNS, frame_file, read_rows, summary_frame


class SweepError(RuntimeError):
    """The sweep cannot go on as asked (e.g. its folder holds another sweep)."""


# sweep.json's entries a reader relies on, and their JSON types
MANIFEST_TYPES = {"title": str, "parameters": list, "links": dict, "overrides": dict, "variants": dict, "units": dict,
                  "variable_units": dict, "analysis": dict, "scenario_text": str, "package_versions": dict}
MANIFEST_REQUIRED = ("parameters",)


class SweepResult:
    """A sweep folder: `.summary` (one row per finished run, design order), `.frame(run_id)` (read
    lazily from runs/<run_id>.parquet), `.folder`, `.parameters` (the swept ones), `.metrics`."""

    def __init__(self, folder: str | Path, computed: list[str] | None = None, total: int | None = None,
                 interrupted: bool = False):
        self.folder = Path(folder)
        manifest = self.folder / MANIFEST_FILE
        if not manifest.is_file():
            raise SweepError(f"{self.folder} is not a sweep folder (no {MANIFEST_FILE})")
        self.manifest = read_json_object(manifest, MANIFEST_TYPES, MANIFEST_REQUIRED)
        self.computed = list(computed or [])  # run ids computed by the session that returned this
        self.total = total if total is not None else self.manifest.get("runs")
        self.interrupted = interrupted
        self._summary = None

    @property
    def parameters(self) -> list[str]:
        return list(self.manifest["parameters"])

    @property
    def variants(self) -> list[str]:
        return list(self.manifest.get("variants", {}))

    @property
    def units(self) -> dict:
        return dict(self.manifest.get("units", {}))

    @property
    def analysis(self) -> dict:
        return dict(self.manifest.get("analysis", {}))

    @property
    def summary(self) -> pd.DataFrame:
        if self._summary is None:
            self._summary = summary_frame(read_rows(self.folder), self.manifest)
        return self._summary

    @property
    def metrics(self) -> list[str]:
        known = set(FIXED_COLUMNS) | set(TAIL_COLUMNS) | set(self.parameters) | set(self.manifest.get("links", {}))
        return [c for c in self.summary.columns if c not in known and pd.api.types.is_numeric_dtype(self.summary[c])]

    def frame(self, run_id: str) -> pd.DataFrame:
        path = frame_file(self.folder, run_id)
        if not path.is_file():
            row = self.summary.loc[self.summary.run_id == run_id]
            why = f" (status {row.status.iloc[0]}: {row.error.iloc[0].splitlines()[0]})" if len(row) else ""
            raise KeyError(f"no frame for run {run_id}{why}")
        return pd.read_parquet(path)

    def frames(self, status: str | None = "ok"):
        """(run_id, frame) for every run (of `status`), read one at a time."""
        for _, row in self.summary.iterrows():
            if (status is None or row.status == status) and frame_file(self.folder, row.run_id).is_file():
                yield row.run_id, self.frame(row.run_id)

    def __len__(self):
        return len(self.summary)

    def __repr__(self):
        counts = self.summary.status.value_counts().to_dict() if len(self.summary) else {}
        return f"<SweepResult {self.folder}: {len(self)}/{self.total} runs {counts}>"


def open_sweep(folder: str | Path) -> SweepResult:
    """A written sweep folder (finished or not) as a SweepResult."""
    return SweepResult(folder)
