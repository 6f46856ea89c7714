"""The `cosim` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args) -> int:
    from .fmu_build import BuildError, ensure_built

    try:
        paths = ensure_built(force=args.force, log=print)
    except BuildError as exc:
        print(f"cosim build: {exc}", file=sys.stderr)
        return 1
    for path in paths:
        print(f"{path}  ({path.stat().st_size // 1024} KiB)")
    return 0


def _cmd_validate(args) -> int:
    from .fmu_build import BuildError, ensure_built
    from .validate import validate

    if args.fmus:
        paths = [Path(p) for p in args.fmus]
    else:
        try:
            paths = ensure_built(log=print)
        except BuildError as exc:
            print(f"cosim validate: {exc}", file=sys.stderr)
            return 1
    failed = 0
    for path in paths:
        problems = validate(path)
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  - {problem}")
        else:
            print(f"{path}: no problems (fmpy validate and a short simulation)")
    return 1 if failed else 0


def _parse_assignment(text: str):
    """'cable.insulation_thickness=3e-3' -> ('cable.insulation_thickness', 0.003); values are TOML
    literals (numbers, true/false, quoted strings), anything else is taken as a string."""
    import tomllib

    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected component.parameter=value")
    key, raw = (part.strip() for part in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _cmd_run(args) -> int:
    from .runner import RunFailed, run
    from .scenario import ScenarioError

    try:
        overrides = dict(_parse_assignment(item) for item in args.set or [])
    except ValueError as exc:
        print(f"cosim run: {exc}", file=sys.stderr)
        return 2
    try:
        result = run(args.scenario, overrides, output=args.output, plot=args.plot, fmt="csv" if args.csv else None)
    except ScenarioError as exc:
        print(f"cosim run: error: {exc}", file=sys.stderr)
        return 2
    except RunFailed as exc:
        result = exc.result
        print(f"cosim run: simulation failed: {exc}", file=sys.stderr)
        _print_summary(result)
        return 1
    _print_summary(result)
    return 0


def _print_summary(result) -> None:
    for warning in result.warnings:
        print(f"warning: {warning}")
    print(f"scenario      {result.scenario.path or result.scenario.name}")
    print(f"status        {result.status}")
    print(f"simulated     {result.simulated_time:.4g} s in {len(result.frame)} rows")
    print(f"wall time     {result.wall_time:.3f} s  (real-time factor {result.real_time_factor:.0f}x)")
    for key, value in result.metrics.items():
        print(f"  {key:<22} {value:.6g}")
    for path in result.files:
        print(f"wrote         {path}")


def _cmd_compare(args) -> int:
    from . import compare as cmp
    from .scenario import ScenarioError

    out = Path(args.output) if args.output else Path("results") / f"compare_{Path(args.scenario).stem}"
    controllers = args.controllers.split(",") if args.controllers else None
    try:
        names = cmp.controller_names()
        for name in controllers or []:
            if name not in names:
                print(f"cosim compare: unknown controller '{name}'; the controllers are {names}", file=sys.stderr)
                return 2

        def progress(done, total, controller, trial):
            if not args.quiet:
                print(f"[{done}/{total}] trial {trial} {controller}", file=sys.stderr)

        runs, table, frames, roles = cmp.compare(args.scenario, n=args.n, seed=args.seed, controllers=controllers,
                                                 progress=progress)
    except ScenarioError as exc:
        print(f"cosim compare: error: {exc}", file=sys.stderr)
        return 2
    files = cmp.write(out, runs, table, frames, roles)
    print(cmp.format_table(table))
    for path in files:
        print(f"wrote {path}")
    return 0


def _cmd_sweep(args) -> int:
    from .sweep import command

    return command(args)


def _cmd_report(args) -> int:
    from .report import command

    return command(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of a power-distribution robot's wire stripper: servo motor, gear train "
        "with lead screw and cable as FMI 2.0 Co-Simulation FMUs, stepped by a Python master.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "build",
        help="compile the plant FMUs from models_src/ into fmus/",
        description="Compile ServoMotor.fmu, GearTrain.fmu and CablePlant.fmu from models_src/ into fmus/ "
        "(platform binary and C sources inside, through fmpy's CMake tooling). Only FMUs whose sources "
        "changed are rebuilt (content hash); every command that needs the FMUs does this first.",
    )
    p.add_argument("--force", action="store_true", help="rebuild all FMUs even if their sources are unchanged")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "validate",
        help="check FMUs with fmpy's validation and a short simulation",
        description="Validate FMUs: fmpy's model-description checks (schema, variables, model structure, "
        "units) and a 0.1 s simulation with default inputs whose outputs must stay finite. Without "
        "arguments, the three plant FMUs (built first when needed).",
    )
    p.add_argument("fmus", nargs="*", metavar="FMU", help="FMU files to validate (default: the plant FMUs)")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser(
        "run",
        help="co-simulate a scenario file and write its results",
        description="Co-simulate the components of a scenario file (TOML; see the README's 'Scenario files') "
        "and write result.parquet (or result.csv), metadata.json and, with --plot, PNG figures into the "
        "output folder. Prints simulated time, wall time, real-time factor and the metrics. Exit code 2 "
        "for a mistake in the scenario, 1 when the simulation fails (results up to the failure are kept).",
    )
    p.add_argument("scenario", help="scenario file, e.g. scenarios/default.toml")
    p.add_argument("-o", "--output", help="output folder (default: [output].folder, else results/<scenario>)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAMETER=VALUE",
                   help="override a parameter or a simulation setting (simulation.stop=2.0); repeatable")
    p.add_argument("--plot", action="store_true", help="also write PNG figures (force, position, voltage, current)")
    p.add_argument("--csv", action="store_true", help="write result.csv instead of result.parquet")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "compare",
        help="every controller on a seeded Monte Carlo of cables: a table like the paper's Table 2",
        description="Run every force controller (or --controllers) on the same plant over N seeded cable "
        "variations (insulation thickness 2.5-3.4 mm, insulation and conductor stiffness, unevenness) and "
        "print and save a table like the paper's Table 2: accuracy (successes/attempts, 95%% Wilson "
        "interval), efficiency m/min, an objective stability score (see cosim/metrics.py), force RMSE and "
        "the p-value of a paired Wilcoxon signed-rank test of RLS-impedance against each baseline. Writes "
        "runs.csv, table.csv, table.md and figures.",
    )
    p.add_argument("scenario", help="scenario file, e.g. scenarios/full_operation.toml")
    p.add_argument("-n", type=int, default=20, help="number of cables (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the cable draw (default 0)")
    p.add_argument("--controllers", help="comma-separated subset, e.g. rls_impedance,pid_force")
    p.add_argument("-o", "--output", help="output folder (default results/compare_<scenario>)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep (grid, list, random or Latin hypercube) on all cores or a Dask cluster",
        description="Run the co-simulations of a sweep spec (TOML; see cosim/sweep.py and "
        "scenarios/insulation_sweep.toml): a grid, list, random or Latin-hypercube design over any "
        "component.parameter, with replicates and seeds, serially, on a process pool (default: all cores) "
        "or on Dask (--dask local, or --dask tcp://host:port). Each run's summary row is appended to "
        "summary.jsonl as it finishes and its frame written to runs/<run_id>.parquet; --resume continues "
        "after Ctrl-C or kill -9 without recomputing finished runs. Exit code 0 when every run succeeded, "
        "1 when some failed (recorded with their error), 2 for a mistake in the spec, 130 when interrupted.",
    )
    from .sweep import add_arguments as sweep_arguments  # one definition, shared with python -m cosim.sweep

    sweep_arguments(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "report",
        help="figures and a text summary of a sweep folder",
        description="Plot each metric of a sweep against each swept parameter (success rate with a 95%% "
        "Wilson interval; the other metrics as mean and standard deviation over the successful runs) "
        "into SWEEP_DIR/report/, with an overview of success rate, force RMSE, conductor damage and "
        "efficiency, and write and print report.md, a short text summary.",
    )
    from .report import add_arguments as report_arguments

    report_arguments(p)
    p.set_defaults(func=_cmd_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
