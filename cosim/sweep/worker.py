"""Running one run of a sweep in a worker process (or in-process for the serial executor): the
task is plain data (the scenario document, overrides, ids; on a Dask cluster its files by content), the
answer the summary row and the frame as Parquet bytes. Each run simulates in a forked child of the worker (`isolate`, the default): an FMU
that crashes its process fails its run, not the worker and the runs in flight. Without isolation a
worker keeps one SlaveCache: its FMUs are extracted and instantiated once and fmi2Reset between runs."""

from __future__ import annotations

import io
import math
import os
import socket
import sys
import time
from pathlib import Path

from ..checks import ScenarioError

_CACHE = None  # this process's SlaveCache: FMUs extracted and instantiated once per worker


def worker_cache():
    global _CACHE
    if _CACHE is None:
        import atexit

        from ..slaves import SlaveCache

        _CACHE = SlaveCache()
        atexit.register(_CACHE.close)  # free the instances and remove their extracted folders
    return _CACHE


def free_worker_cache() -> None:
    """Free this process's FMU instances and remove their extracted folders (the end of a sweep on
    workers that stay alive, such as a Dask cluster's)."""
    if _CACHE is not None:
        _CACHE.close()


def init_worker():
    """Pool workers: leave Ctrl-C to the parent, and die with it (Linux) instead of running on."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked while it started (executors.pool)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass


def execute(task: dict, cache=None) -> dict:
    """Run one co-simulation; never raises for a failure of the run itself. Returns the summary
    row and the frame as Parquet bytes (None when no frame was computed)."""
    import warnings

    from ..runner import RunFailed, RunInterrupted, run

    started = time.perf_counter()
    row = task_row(task)
    frame, status, error, metrics = None, "ok", "", {}
    isolate = task.get("isolate", True)  # in a child process: an FMU that crashes costs this run only
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = run(task["scenario"], task["overrides"], write_files=False, isolate=isolate,
                         cache=None if isolate else cache if cache is not None else worker_cache())
        frame, metrics = result.frame, result.metrics
    except RunFailed as exc:
        frame, metrics, status, error = exc.result.frame, exc.result.metrics, "failed", str(exc)
    except RunInterrupted as exc:  # not a result: the session records it not, a resume runs it again
        frame, metrics, status, error = None, {}, "interrupted", str(exc)
    except Exception as exc:  # a ScenarioError for this run's values, or anything else: recorded
        status, error = "error", f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, ScenarioError):
            import traceback

            error += "\n" + traceback.format_exc(limit=-3)
    payload = None
    if frame is not None:
        buffer = io.BytesIO()
        frame.to_parquet(buffer)
        payload = buffer.getvalue()
    row.update(metrics)
    outcome = task.get("outcome")  # the analysis's success metric: a run that failed did not succeed
    if status != "ok" and outcome and outcome in row:
        row[outcome] = 0.0
    row.update(status=status, error=error, wall_time_s=time.perf_counter() - started,
               worker=_worker_name())
    return {"row": row, "frame": payload}


def execute_shipped(task: dict, blobs: dict[str, bytes]) -> dict:
    """A task of a Dask cluster's client, run where none of the client's files may be: its files come by
    content (`blobs`: SHA-256 -> bytes, sent to this worker once) into this worker's cache, an FMU extracted
    once (:mod:`cosim.sweep.bundle`); then as :func:`execute`."""
    from .. import __version__
    from .bundle import FileCache, installed_code

    if task.get("cosim_version") not in (None, __version__):  # another cosim may read the scenario otherwise
        return task_error(task, f"this worker has cosim {__version__}, the client {task['cosim_version']}: install "
                          "the same version on the workers", _worker_name())
    if task.get("cosim_code") not in (None, installed_code()):  # the same version, other files
        return task_error(task, f"this worker's cosim {__version__} is not the client's: their installed files differ "
                          "(a changed module, an application's other data); install the client's cosim on the workers",
                          _worker_name())
    try:
        task = FileCache(shipped_files_folder()).localized(task, blobs)
    except Exception as exc:  # a full disk, a corrupted transfer: this run's error
        return task_error(task, f"the scenario's files could not be kept on this worker: {type(exc).__name__}: {exc}",
                          _worker_name())
    return execute(task)


_own_files_folder: Path | None = None  # outside a Dask worker: this process's scratch folder


def shipped_files_folder() -> Path:
    """This worker's cache of files by content: in a Dask worker's own local directory (removed with the
    worker), else in a scratch folder of this process (removed by a later process once this one ended)."""
    global _own_files_folder
    try:
        from distributed import get_worker

        return Path(get_worker().local_directory) / "cosim-files"
    except (ImportError, ValueError):  # not inside a Dask worker
        if _own_files_folder is None:
            from ..scratch import new_dir

            _own_files_folder = new_dir("files")
        return _own_files_folder


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def task_error(task: dict, error: str, worker: str = "") -> dict:
    """The outcome of a task that did not run: its row with status "error", no frame."""
    row = {**task_row(task), "status": "error", "error": error, "wall_time_s": math.nan, "worker": worker}
    return {"row": row, "frame": None}


def task_row(task: dict) -> dict:
    """The identifying columns of a task's summary row."""
    row = {"run_id": task["run_id"], "index": task["index"], "point": task["point"], "replicate": task["replicate"],
           "seed": task["seed"]}
    if task.get("variant"):
        row["variant"] = task["variant"]
    row.update(task["parameters"])
    return row
