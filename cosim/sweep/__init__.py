"""`cosim sweep`: parameter sweeps — hundreds to thousands of co-simulations of one scenario over a
design of parameter values, on every core or a Dask cluster, that survive failures and
interruptions and land in one pandas frame.

Sweep spec (TOML, its own file beside the scenarios)::

    title = "Stiffness sweep"
    scenario = "oscillator.toml"           # relative to this file

    [design]
    kind = "grid"          # grid | list | random | lhs
    replicates = 3         # runs per design point, each with its own seed
    seed = 1               # run seed: seed + replicate (random, lhs: seed + run number of the design)
    # draw_seed = 0        # seeds the random / lhs draws (default: seed)
    # n = 50               # number of points (random, lhs)
    # seed_parameter = "component.seed"   # set to the run seed in every run (default: none)

    [parameters]           # any component.parameter (or simulation.key)
    "spring.k" = { min = 50.0, max = 200.0, steps = 10 }
    # ... = { values = [3e4, 5e4, 1e5] }                         # grid, list: explicit values
    # ... = { min = 3e4, max = 1e5, log = true }                 # random / lhs: log-uniform
    # ... = { distribution = "normal", mean = 0, std = 1e-5, plus = "other.parameter" }   # random
    # ... = { min = 1, max = 5, steps = 5, integer = true }

    [links]                # set to a swept parameter's value in every run
    "sensor.k_assumed" = "spring.k"

    [overrides]            # applied to every run
    "spring.d" = 0.5

    [variants]             # optional: every design point runs in every variant (paired comparison)
    # pid = { "components.control.block" = "pid" }       # any 'components.NAME.KEY' or 'component.parameter'

    [output]
    folder = "results/stiffness_sweep"    # relative to the working directory, like a scenario's

Designs: ``grid`` — the Cartesian product of each parameter's values (``values`` or ``min``/``max``/
``steps``, evenly spaced, ``log = true`` for geometric); ``list`` — explicit points: every parameter
gives ``values`` of the same length, point k takes the k-th of each; ``random`` — a Monte Carlo of
``n`` points, each parameter drawn in declaration order: uniform (or ``log = true`` /
``distribution = "loguniform"``) in ``[min, max]``, one of ``values``, or ``distribution = "normal"``
with ``mean`` and ``std``, optionally ``plus`` the value an earlier parameter took; ``lhs`` — ``n``
points of a Latin hypercube (scipy.stats.qmc) over the same ranges. Every design point runs
``replicates`` times, in every variant. Every name and every point's values are checked against the
scenario's system structure when the spec is loaded.

Every run has a stable id: a hash of everything that determines it (the scenario's content, the
overrides, the parameter values, replicate, seed and variant; :func:`~cosim.sweep.spec.run_id`). One
session at a time holds a folder's lock. The folder is described in :mod:`cosim.sweep.store`.
``resume=True`` (``--resume``) runs only the design's unfinished runs: nothing finished is
recomputed and nothing is lost after Ctrl-C or ``kill -9``. A run that fails —
:class:`~cosim.runner.RunFailed` (status ``failed``, with the rows before the failure) or any
exception for just that run (status ``error``) — is recorded with its error text and the others go
on.

Executors: ``serial`` (in-process), ``pool`` (a process pool, default all cores), ``dask`` (a Dask
``LocalCluster`` — ``address=None`` or ``"local"`` — or an existing scheduler ``"tcp://host:port"``
or a ``distributed.Client``). The master is deterministic, so a run gives bit-identical frames and
metrics whichever executor ran it. Workers send the frame back as Parquet bytes and the parent
writes every file, so the workers of a remote cluster need the package, the FMUs and the scenario
files at the same paths but not the output folder.

The package, one module per concern: :mod:`~cosim.sweep.spec` (specs and designs),
:mod:`~cosim.sweep.worker` (one run), :mod:`~cosim.sweep.store` (the folder),
:mod:`~cosim.sweep.result` (reading it back), :mod:`~cosim.sweep.executors`,
:mod:`~cosim.sweep.progress`, :mod:`~cosim.sweep.session` (a sweep session),
:mod:`~cosim.sweep.cli`. From Python::

    import cosim
    result = cosim.sweep("stiffness_sweep.toml", executor="pool")   # also cosim.sweep.sweep
    result.summary            # DataFrame, one row per run, in design order
    result.frame(run_id)      # that run's frame, read from its Parquet file when asked for
"""

from __future__ import annotations

import sys
import types

from . import cli  # noqa: F401  (cosim.sweep.cli.main)
from .result import SweepError, SweepResult, open_sweep
from .session import EXECUTORS, sweep
from .spec import Run, SweepSpec, load_spec
from .store import SUMMARY_CSV, SUMMARY_FILE, frame_file, read_rows
from .worker import execute, worker_cache

__all__ = ["sweep", "load_spec", "open_sweep", "SweepSpec", "SweepResult", "SweepError", "Run", "EXECUTORS",
           "execute", "worker_cache", "read_rows", "frame_file", "SUMMARY_FILE", "SUMMARY_CSV"]


class _CallableModule(types.ModuleType):
    """`cosim.sweep(spec, ...)` calls :func:`sweep`; the package's other names stay reachable."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
