"""What a task carries to a worker on another machine, which has cosim installed but none of this
machine's files: the scenario document as read here (its text, its data with an SSP archive merged, the
run's overrides) and every file it references — FMUs, a CSV profile — by content, named by SHA-256.

The client side (:class:`Shipment`) hashes each referenced file once and keeps hash -> path; the
executor sends each file's bytes to the cluster once (Dask: scattered to every worker). The worker
side (:class:`FileCache`) keeps each file under its hash in the worker's own folder — an FMU extracted
once, so that every later run on that worker uses the extracted folder in place — and reads the
document with its references pointing there (:attr:`cosim.scenario.Scenario.files`)."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

from ..scenario import read, referenced_files


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class Shipment:
    """The client's side: the tasks made portable, and the files they reference by hash."""

    def __init__(self):
        self.paths: dict[str, Path] = {}  # SHA-256 -> the file here
        self._digests: dict[tuple, str] = {}  # (path, size, mtime_ns) -> SHA-256: each file read once
        self._fmus: dict[str, Path] = {}  # an FMU reference -> its file: a model's build checked once a sweep

    def digest(self, path: Path) -> str:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
        if key not in self._digests:
            self._digests[key] = sha256_of(path.read_bytes())
        return self._digests[key]

    def portable(self, task: dict) -> dict:
        """The task with `files`: each file reference of its scenario (with its overrides, which may
        name another FMU) -> {"sha256", "name"}; the files are added to :attr:`paths`."""
        document = read(task["scenario"], task["overrides"])
        files = {}
        for reference, path in referenced_files(document, self._fmus).items():
            sha = self.digest(path)
            self.paths[sha] = path
            files[reference] = {"sha256": sha, "name": path.name}
        from .. import __version__

        return {**task, "files": files, "cosim_version": __version__}

    def contents(self, shas) -> dict[str, bytes]:
        return {sha: self.paths[sha].read_bytes() for sha in shas}


class FileCache:
    """A worker's files by content, in `folder`: ``<sha256>/`` is an FMU extracted (used in place by
    every run: extracted once per worker) or a folder holding the one file under its own name. Each
    appears whole: written into a staging folder and renamed into place (two processes of one
    machine may share the folder)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def local(self, sha: str, name: str, data: bytes | None) -> Path:
        """The local path of the file of hash `sha` (an FMU: its extracted folder); `data` its bytes, when
        not kept here yet (checked against the hash)."""
        target = self.folder / sha
        path = target if name.endswith(".fmu") else target / name
        if path.exists():
            return path
        if data is None:
            raise FileNotFoundError(f"{name} (sha256 {sha}) is not in this worker's cache and was not sent")
        if sha256_of(data) != sha:
            raise ValueError(f"{name}: the bytes received do not have the sha256 {sha} the task names")
        self.folder.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{sha[:16]}-", dir=self.folder))
        try:
            if name.endswith(".fmu"):
                archive = staging.with_suffix(".fmu")
                archive.write_bytes(data)
                try:
                    with zipfile.ZipFile(archive) as fmu:
                        fmu.extractall(staging)
                finally:
                    archive.unlink(missing_ok=True)
            else:
                (staging / name).write_bytes(data)
            try:
                os.replace(staging, target)
            except OSError:  # another process of this machine was first: its folder is whole
                pass
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return path

    def localized(self, task: dict, blobs: dict[str, bytes]) -> dict:
        """The task with its scenario's file references pointing into this cache."""
        scenario = task["scenario"]
        files = {reference: self.local(ref["sha256"], ref["name"], blobs.get(ref["sha256"]))
                 for reference, ref in task["files"].items()}
        return {**task, "scenario": dataclasses.replace(scenario, files={**scenario.files, **files})}


class LocalFiles:
    """A sweep on this machine (in-process or a process pool): each file the runs reference kept once for
    the whole sweep in a scratch folder — an FMU extracted once, not once a run — which every run uses in
    place; the folder is removed when the sweep ends (or, after a kill, by a later process: scratch.py)."""

    def __init__(self):
        from ..scratch import new_dir

        self.shipment = Shipment()
        self.cache = FileCache(new_dir("files"))
        self.kept: set[str] = set()

    def localized(self, task: dict) -> dict:
        try:
            portable = self.shipment.portable(task)
            missing = {ref["sha256"] for ref in portable["files"].values()} - self.kept
            localized = self.cache.localized(portable, self.shipment.contents(missing))
        except (OSError, ValueError, zipfile.BadZipFile):  # unreadable here: the run finds the files itself, and says so
            return task
        self.kept |= missing
        return localized

    def close(self) -> None:
        shutil.rmtree(self.cache.folder, ignore_errors=True)
