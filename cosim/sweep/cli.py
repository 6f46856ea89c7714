"""`cosim sweep SPEC`: the command line of the sweep engine (also `python -m cosim.sweep`)."""

from __future__ import annotations

import argparse
import sys

from ..checks import ScenarioError
from .result import SweepError
from .session import EXECUTORS, sweep
from .spec import load_spec


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of `cosim sweep` (also `python -m cosim.sweep`)."""
    p.add_argument("spec", help="sweep spec (TOML)")
    p.add_argument("-o", "--output", help="output folder (default: [output].folder, else results/sweep_<spec>)")
    add_executor_arguments(p)


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """Where and how the runs go: shared by every command that runs a sweep."""
    p.add_argument("--executor", choices=EXECUTORS, help="serial, pool (default) or dask; --dask implies dask")
    p.add_argument("-j", "--workers", type=_positive, help="worker processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on Dask: 'local' for a LocalCluster of --workers "
                   "processes, or tcp://host:port for an existing scheduler")
    p.add_argument("--resume", action="store_true", help="continue the sweep in the output folder: only runs it "
                   "does not hold yet are computed")
    p.add_argument("--retry-failed", action="store_true", help="with --resume, also recompute failed runs")
    p.add_argument("--overwrite", action="store_true", help="delete the folder's summary and frames and start again")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or progress lines")


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of workers, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1 worker, got {value}")
    return value


def command(args) -> int:
    """`cosim sweep`: exit code 0 when every run succeeded, 1 when some failed, 2 for a mistake in
    the spec or the folder, 130 when interrupted."""
    executor = "dask" if args.dask else (args.executor or "pool")
    try:
        spec = load_spec(args.spec)
        result = sweep(spec, executor, workers=args.workers, address=args.dask, folder=args.output,
                       resume=args.resume, overwrite=args.overwrite, retry_failed=args.retry_failed,
                       progress=False if args.quiet else "auto")
    except ScenarioError as exc:
        print(f"cosim sweep: error: {exc}", file=sys.stderr)
        return 2
    except SweepError as exc:
        print(f"cosim sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    summary = result.summary
    counts = summary.status.value_counts().to_dict()
    wall = summary.wall_time_s.sum()
    print(f"sweep         {spec.path}  ({spec.kind}, {len(spec.points())} points x {spec.replicates} replicates)")
    print(f"folder        {result.folder}")
    print(f"runs          {len(summary)} of {result.total}: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {len(result.computed)} computed now")
    print(f"run time      {wall:.1f} s summed over runs")
    outcome = spec.analysis.get("outcome")
    if outcome in summary and summary[outcome].notna().any():
        print(f"{outcome:<13} {summary[outcome].fillna(0).mean():.1%} of runs")
    for _, row in summary[summary.status != "ok"].head(10).iterrows():
        print(f"  {row.status:<6} {row.run_id}: {row.error.splitlines()[0] if row.error else ''}")
    return 0 if counts.get("ok", 0) == len(summary) else 1


def main(argv: list[str] | None = None) -> int:
    from . import __doc__ as package_doc

    parser = argparse.ArgumentParser(prog="python -m cosim.sweep", description=package_doc.split("\n\n")[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))
