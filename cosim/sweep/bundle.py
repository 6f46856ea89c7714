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
from pathlib import Path

from ..scenario import read, referenced_files
from ..scratch import publish_folder


CODE_SUFFIXES = (".py", ".toml", ".c", ".txt")  # cosim's modules and package data (pyproject.toml)
_code_hash: str | None = None


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def installed_code() -> str:
    """SHA-256 of this process's cosim: its modules and package data, the applications' too (their data
    files). A worker whose cosim is not the client's would run other code or data under the same version
    number; its tasks are refused (worker.execute_shipped)."""
    global _code_hash
    if _code_hash is None:
        package = Path(__file__).resolve().parent.parent
        digest = hashlib.sha256()
        for path in sorted(package.rglob("*")):
            if path.suffix in CODE_SUFFIXES and "__pycache__" not in path.parts and path.is_file():
                digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes())
        _code_hash = digest.hexdigest()
    return _code_hash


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

        return {**task, "files": files, "cosim_version": __version__, "cosim_code": installed_code()}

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
        fmu = name.endswith(".fmu")
        path = target if fmu else target / name
        if (target / "modelDescription.xml").is_file() if fmu else path.is_file():
            return path
        if data is None:
            raise FileNotFoundError(f"{name} (sha256 {sha}) is not in this worker's cache and was not sent")
        if sha256_of(data) != sha:
            raise ValueError(f"{name}: the bytes received do not have the sha256 {sha} the task names")
        if fmu:
            from fmpy import extract  # refuses entries outside the folder, as cosim run's extraction does

            def fill(staging: Path) -> None:
                archive = staging.with_suffix(".fmu")
                archive.write_bytes(data)
                try:
                    extract(str(archive), str(staging))
                finally:
                    archive.unlink(missing_ok=True)

            publish_folder(target, fill)
        else:  # one file; the same bytes may be kept under other names beside it
            target.mkdir(parents=True, exist_ok=True)
            partial = target / f".{name}.{os.getpid()}.tmp"
            partial.write_bytes(data)
            os.replace(partial, path)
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
        except Exception:  # unreadable, an archive fmpy refuses to extract: the run meets it itself, and says so
            return task
        self.kept |= missing
        return localized

    def close(self) -> None:
        shutil.rmtree(self.cache.folder, ignore_errors=True)
