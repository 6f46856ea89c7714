"""A sweep session: the runs of a spec that the folder does not hold yet, run on an executor, each
recorded in the folder as it finishes (see :mod:`cosim.sweep.store`)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..scenario import Scenario
from ..scenario import read as read_scenario
from . import executors
from .bundle import LocalFiles
from .progress import Progress
from ..results import ResultFileError, read_json_object
from .result import MANIFEST_REQUIRED, MANIFEST_TYPES, SweepError, SweepResult
from .spec import Run, SweepSpec, load_spec
from .store import (MANIFEST_FILE, RUN_IDS, RUNS_DIR, SUMMARY_CSV, SUMMARY_FILE, FolderLock, SummaryWriter,
                    atomic_write, frame_file, json_default, read_rows, summary_frame)
from .store import manifest as make_manifest

EXECUTORS = ("serial", "pool", "dask")


def task_of(run: Run, scenario: Scenario, outcome: str | None = None) -> dict:
    """The plain-data task a worker runs: the run's ids and overrides and the scenario document, read
    once for the whole sweep (`outcome`: the analysis's success metric)."""
    return {"run_id": run.run_id, "index": run.index, "point": run.point, "replicate": run.replicate,
            "seed": run.seed, "variant": run.variant, "parameters": run.parameters, "overrides": run.overrides,
            "scenario": scenario, "outcome": outcome}


def sweep(spec: str | Path | dict | SweepSpec, executor="pool", *, workers: int | None = None,
          address=None, folder: str | Path | None = None, resume: bool = False, overwrite: bool = False,
          retry_failed: bool = False, progress="auto", mp_context: str = "spawn") -> SweepResult:
    """Run a sweep and return its SweepResult.

    executor: "serial", "pool" (a process pool of `workers`, default all cores), "dask" (a
    LocalCluster of `workers` when `address` is None or "local", else the scheduler at `address` or
    a distributed.Client), or any concurrent.futures.Executor / distributed.Client.
    folder: output folder (default: the spec's [output].folder, else results/sweep_<spec name>).
    resume: run only the runs the folder does not hold yet (with `retry_failed` also those that
    failed); without it a folder that already holds runs is an error unless `overwrite` (which
    deletes its summary and frames first).
    progress: "auto" (a bar on a terminal, else log lines), "bar", "log", False, or a callable
    progress(done, total, row).
    The session locks the folder (:class:`~cosim.sweep.store.FolderLock`): a second session on it
    raises SweepError at once. On Ctrl-C the runs finished so far are kept (the runs in flight are
    finished first on a pool) and KeyboardInterrupt is raised again."""
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    folder = Path(folder) if folder is not None else (spec.folder or Path("results") / f"sweep_{spec.name}")
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {list(EXECUTORS)} or an executor object, got {executor!r}")
    runs = spec.runs()
    total = len(runs)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file there, or no right to make it
        raise SweepError(f"the sweep folder {folder} cannot be made: {exc.strerror or exc}") from None
    with FolderLock(folder, f"sweeping {spec.path or spec.title or spec.name}"):  # the whole session, Ctrl-C too
        (folder / RUNS_DIR).mkdir(exist_ok=True)
        manifest_path = folder / MANIFEST_FILE
        rows = read_rows(folder)
        if rows and not (resume or overwrite):
            raise SweepError(f"{folder} already holds {len(rows)} runs of a sweep: pass resume=True (--resume) to "
                             "continue it, or overwrite=True (--overwrite) to start again")
        if overwrite:
            for path in [folder / SUMMARY_FILE, folder / SUMMARY_CSV, *(folder / RUNS_DIR).glob("*.parquet")]:
                path.unlink(missing_ok=True)
            rows = []
        document = read_scenario(spec.scenario)  # one document for every run (a worker may not see the file)
        manifest = make_manifest(spec, total, document.text)
        if rows and manifest_path.is_file():
            try:
                old = read_json_object(manifest_path, MANIFEST_TYPES, MANIFEST_REQUIRED)
            except ResultFileError as exc:  # cut short or edited: its runs cannot be matched
                raise SweepError(f"{exc}; use another folder or --overwrite") from None
            if old.get("run_ids") != RUN_IDS:
                raise SweepError(f"{folder} holds a sweep written by an earlier cosim, whose run ids do not cover the "
                                 "scenario's content and overrides: its runs cannot be matched; use another folder "
                                 "or --overwrite")
            if old.get("fingerprint") != manifest["fingerprint"]:
                raise SweepError(f"{folder} holds a sweep of a different scenario (its text, FMUs or CSV profile), "
                                 f"overrides, links or seed parameter ({old.get('scenario_file')}): its runs would not "
                                 "be comparable; use another folder or --overwrite")
        atomic_write(manifest_path, json.dumps(manifest, indent=2, default=json_default).encode())

        finished = {r["run_id"] for r in rows if not (retry_failed and r.get("status") != "ok")}
        todo = [r for r in runs if r.run_id not in finished]
        design_ids = {r.run_id for r in runs}
        initial = sum(1 for i in finished if i in design_ids)
        tasks = (task_of(r, document, spec.analysis.get("outcome")) for r in todo)

        if todo:  # build stale FMUs once here, not in every worker at once
            from ..fmu_build import ensure_built

            ensure_built()
        bar = Progress(progress if progress not in (None, False, True) else ("auto" if progress else "off"),
                       total, initial)
        computed: list[str] = []
        interrupted = False
        backend = None
        writer = SummaryWriter(folder)

        def record(out: dict):
            row = out["row"]
            if row.get("status") == "interrupted":  # no result: left for a resume to run again
                return
            row["frame_file"] = ""
            if out["frame"] is not None:
                atomic_write(frame_file(folder, row["run_id"]), out["frame"])
                row["frame_file"] = f"{RUNS_DIR}/{row['run_id']}.parquet"
            writer.append(row)
            computed.append(row["run_id"])
            bar.update(row)

        local_files = None  # this machine's executors: each FMU extracted once for the sweep (bundle.LocalFiles)
        try:
            if not todo or executor == "serial":
                backend, local_files = executors.Serial(), LocalFiles()
            elif executor == "pool":
                backend, n = executors.pool(min(workers or os.cpu_count() or 1, len(todo)), mp_context)  # no idle ones
                local_files = LocalFiles()
                bar.log(f"process pool of {n} workers")
            elif executor == "dask":
                try:
                    backend, n = executors.dask(address, workers)
                except OSError as exc:  # no scheduler there (distributed raises OSError on a timeout)
                    raise SweepError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
                bar.log(f"Dask: {n} worker threads ({address or 'LocalCluster'})")
            elif type(executor).__module__.startswith("distributed"):
                backend, n = executors.dask(executor, workers)
            else:
                backend = executors.wrap_executor(executor, workers)
            for out in backend.map_unordered(map(local_files.localized, tasks) if local_files else tasks):
                record(out)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            try:
                if backend is not None:
                    pending = getattr(backend, "pending", {})
                    with _no_second_interrupt(interrupted and bool(pending), bar):
                        backend.close(interrupted)
                    for future, _ in list(pending.items()):  # finished while shutting down: keep them
                        try:
                            if future.done() and not future.cancelled():
                                record(future.result())
                        except BaseException:
                            pass
            finally:
                writer.close()
                bar.close()
                if local_files is not None:  # after the pool's close: the runs in flight use the files
                    local_files.close()
                rows = read_rows(folder)
                atomic_write(folder / SUMMARY_CSV, summary_frame(rows, manifest).to_csv(index=False).encode())
        result = SweepResult(folder, computed=computed, total=total, interrupted=interrupted)
        if interrupted:
            print(f"[sweep] interrupted: {len(result)} of {total} runs are in {folder}; continue with --resume",
                  file=sys.stderr)
            raise KeyboardInterrupt
        return result


class _no_second_interrupt:
    """While the runs in flight finish after a Ctrl-C, a second one is ignored: raised inside a process
    pool's shutdown it leaves the pool waiting for good (concurrent.futures). SIGKILL still ends it."""

    def __init__(self, active: bool, bar):
        import signal
        import threading

        self.active = active and threading.current_thread() is threading.main_thread()
        self.bar, self.previous, self.signal = bar, None, signal

    def __enter__(self):
        if self.active:
            self.previous = self.signal.signal(self.signal.SIGINT, self.signal.SIG_IGN)
            self.bar.log("interrupted: the runs in flight finish first (Ctrl-C again is ignored, kill -9 ends it)")
        return self

    def __exit__(self, *exc):
        if self.active:
            self.signal.signal(self.signal.SIGINT, self.previous)
        return False
