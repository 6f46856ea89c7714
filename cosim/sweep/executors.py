"""Executors of a sweep: in-process, a process pool, a Dask cluster or any concurrent.futures
executor. Each yields the finished runs as they complete, keeping a bounded window of submitted
runs; a process pool that breaks (a worker died) is replaced and the runs in flight submitted
again."""

from __future__ import annotations

import os
import signal

from .result import SweepError
from .worker import execute, execute_shipped, free_worker_cache, init_worker, task_error

WORKER_WAIT_S = float(os.environ.get("COSIM_DASK_WORKER_WAIT_S", "300"))  # [s] a cluster's first worker may take

class Serial:
    """In this process, one run after the other; its FMU instances are its own and freed (their
    extracted folders removed) when the sweep ends, not when the process does."""

    def __init__(self):
        from ..slaves import SlaveCache

        self.cache = SlaveCache()

    def map_unordered(self, tasks):
        for task in tasks:
            out = execute(task, self.cache)
            if out["row"]["status"] == "interrupted":  # Ctrl-C reached the run's process: the sweep stops
                raise KeyboardInterrupt
            yield out

    def close(self, interrupted=False):
        self.cache.close()


class Futures:
    """A bounded window of submitted runs on a concurrent.futures executor or a Dask client;
    yields results as they complete. A run whose future raised one of `broken` (its worker died) is
    submitted again — on a process pool with every run in flight, once `restart` replaced the broken
    pool — and recorded as an error when that happened to it twice. `window`: the runs kept in flight, or a
    function giving it (a cluster whose workers come and go)."""

    def __init__(self, submit, wait, window, on_close, restart=None, broken=()):
        self.submit, self.wait, self.window, self.on_close = submit, wait, window, on_close
        self.restart, self.broken = restart, broken
        self.pending = {}

    def map_unordered(self, tasks):
        tasks = iter(tasks)
        exhausted = False
        while True:
            window = self.window() if callable(self.window) else self.window
            while not exhausted and len(self.pending) < window:
                task = next(tasks, None)
                if task is None:
                    exhausted = True
                    break
                try:
                    self.pending[self.submit(task)] = task
                except (OSError, ValueError, RuntimeError) as exc:  # its files unreadable here, a cluster that broke
                    yield task_error(task, f"{type(exc).__name__}: {exc} (the run could not be submitted)")
            if not self.pending:
                if exhausted:
                    return
                continue
            for future in self.wait(list(self.pending)):
                task = self.pending.pop(future)
                try:
                    out = future.result()
                except Exception as exc:  # the worker died (BrokenProcessPool, KilledWorker) or similar
                    if not isinstance(exc, self.broken):
                        yield infrastructure_failure(task, exc)
                        continue
                    if self.restart is None:  # a cluster: this run again, elsewhere
                        retry = [task]
                    else:  # a pool: a new one, and every run in flight again
                        retry = [task] + list(self.pending.values())
                        self.pending.clear()
                        self.submit = self.restart()
                    for again in retry:
                        again["crashes"] = again.get("crashes", 0) + 1
                        if again["crashes"] >= 2:
                            yield infrastructure_failure(again, exc)
                        else:
                            self.pending[self.submit(again)] = again
                    if self.restart is not None:
                        break  # the other futures of this wait belong to the old pool
                    continue
                yield out

    def close(self, interrupted=False):
        self.on_close(interrupted, self.pending)


def infrastructure_failure(task: dict, exc: BaseException) -> dict:
    return task_error(task, f"{type(exc).__name__}: {exc} (the worker running it failed)")


def pool(workers: int | None, mp_context: str):
    import concurrent.futures as cf
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    workers = workers or os.cpu_count() or 1
    state = {}

    def start():
        state["pool"] = cf.ProcessPoolExecutor(max_workers=workers, initializer=init_worker,
                                               mp_context=multiprocessing.get_context(mp_context))
        return submit

    def submit(task):
        # a worker starts (on a submit) with SIGINT blocked, which init_worker unblocks once it ignores it:
        # a Ctrl-C while it imports would kill it half-started and leave the pool's shutdown waiting for good
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return state["pool"].submit(execute, task)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def restart():
        state["pool"].shutdown(wait=False, cancel_futures=True)
        return start()

    def wait(futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED).done

    def close(interrupted, pending):
        state["pool"].shutdown(wait=True, cancel_futures=True)  # the runs in flight finish first

    return Futures(start(), wait, 2 * workers, close, restart, (BrokenProcessPool,)), workers


def wrap_executor(executor, workers, futures_wait=None):
    import concurrent.futures as cf

    def close(interrupted, pending):
        for future in pending:
            future.cancel()

    window = 2 * (workers or getattr(executor, "_max_workers", None) or os.cpu_count() or 1)
    return Futures(lambda task: executor.submit(execute, task), futures_wait or (
        lambda fs: cf.wait(fs, return_when=cf.FIRST_COMPLETED).done), window, close)


def dask(address, workers: int | None):
    """A Dask cluster's client: a LocalCluster, the scheduler at `address` or a given Client. The workers
    may be other machines without this one's files: each task carries its scenario document and names
    its files by content (:mod:`cosim.sweep.bundle`), whose bytes go to the cluster once, scattered to
    every worker (a worker killed leaves the others' copies; one that joins later gets them from a
    peer). A run whose worker died is run again by Dask elsewhere, and by us once more when Dask gave up
    on it (KilledWorker) or lost its files."""
    import logging
    import shutil

    from distributed import Client, LocalCluster, wait
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    from ..scratch import new_dir
    from .bundle import Shipment

    cluster, scratch = None, None
    if isinstance(address, Client):
        client, own = address, False
    elif address in (None, "", "local"):
        scratch = str(new_dir("dask"))  # the workers' scratch space, removed at the end
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR, local_directory=scratch)
        client, own = Client(cluster), True
    else:
        client, own = Client(address), True
    if cluster is None:  # a batch system's workers start when their jobs do: the sweep waits for the first
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:  # distributed's WorkerStartTimeoutError
            where = client.scheduler.address if client.scheduler is not None else address
            if own:
                client.close()
            raise SweepError(f"no Dask worker joined the scheduler at {where} within "
                             f"{WORKER_WAIT_S:g} s: start workers (dask worker ADDRESS) or scale the cluster") from None
    n = workers or max(1, sum(client.nthreads().values()))

    def window() -> int:  # twice the threads there now: workers that join later get runs too
        nonlocal n
        if not workers:
            try:
                n = max(1, sum(client.nthreads().values()))
            except (OSError, TimeoutError):  # the scheduler unreachable for a moment: the last count
                pass
        return 2 * n
    shipment, scattered = Shipment(), {}  # SHA-256 -> the future of that file's bytes on the cluster

    def files_of(task: dict) -> dict:
        needed = {ref["sha256"] for ref in task["files"].values()}
        missing = [sha for sha in needed if sha not in scattered or scattered[sha].status != "finished"]
        if missing:  # each file once (again, when every copy was lost)
            futures = client.scatter({f"cosim-file-{sha}": data for sha, data in shipment.contents(missing).items()},
                                     broadcast=True, hash=False)
            scattered.update({key.removeprefix("cosim-file-"): future for key, future in futures.items()})
        return {sha: scattered[sha] for sha in needed}

    def submit(task: dict):
        if "files" not in task:
            task.update(shipment.portable(task))  # in place: a run submitted again keeps its crash count
        return client.submit(execute_shipped, task, files_of(task), pure=False)

    def close(interrupted, pending):
        client.cancel(list(pending))
        try:  # free the FMU instances the workers keep (a terminated worker runs no exit handlers)
            client.run(free_worker_cache)
        except Exception:  # a worker that died or left: nothing to free there
            pass
        client.cancel(list(scattered.values()))
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)

    def wait_any(futures):
        return wait(futures, return_when="FIRST_COMPLETED").done

    return Futures(submit, wait_any, window, close, broken=(KilledWorker, FutureCancelledError)), n
