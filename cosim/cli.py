"""The `cosim` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args) -> int:
    from .fmu_build import MODELS_SRC, BuildError, ensure_built

    try:
        paths = ensure_built(force=args.force, log=print, source_dir=Path(args.models) if args.models else MODELS_SRC,
                             fmi_version=args.fmi)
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
            paths = ensure_built(log=print, fmi_version=args.fmi)
        except BuildError as exc:
            print(f"cosim validate: {exc}", file=sys.stderr)
            return 1
    failed = 0
    for path in paths:  # every FMU is reported on, whatever the one before it did
        try:
            problems = validate(path)
        except Exception as exc:  # a bug of cosim's, not of the FMU: still report the others
            problems = [f"cosim validate failed on it: {type(exc).__name__}: {exc}"]
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  - {problem}")
        else:
            print(f"{path}: no problems (cosim accepts it, fmpy's validation, a short co-simulation)")
    return 1 if failed else 0


def _path_argument(text: str) -> str:
    """An argparse type for a file or folder option: a path, not the empty string (which would be the
    current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    return text


def _parse_assignment(text: str):
    """'spring.k=1e3' -> ('spring.k', 1000.0); values are TOML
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


def _overrides(args, command: str) -> dict | None:
    """The --set assignments of a command; None (said on stderr) when one is malformed."""
    try:
        return dict(_parse_assignment(item) for item in args.set or [])
    except ValueError as exc:
        print(f"cosim {command}: {exc}", file=sys.stderr)
        return None


def _cmd_run(args) -> int:
    from .checks import ScenarioError
    from .isolation import exit_code
    from .runner import RunFailed, RunInterrupted, run

    overrides = _overrides(args, "run")
    if overrides is None:
        return 2
    try:  # in a child process: an FMU that crashes costs the run, not its rows and files
        result = run(Path(args.scenario), overrides, output=args.output, plot=args.plot,
                     fmt="csv" if args.csv else None, isolate=True)
    except ScenarioError as exc:
        print(f"cosim run: error: {exc}", file=sys.stderr)
        return 2
    except RunFailed as exc:
        print(f"cosim run: simulation failed: {exc}", file=sys.stderr)
        _print_summary(exc.result)
        return 1
    except RunInterrupted as exc:
        print(f"cosim run: {exc}; the rows so far are written", file=sys.stderr)
        _print_summary(exc.result)
        return exit_code(exc.signum)
    except KeyboardInterrupt:  # a signal that came after the simulation, while its files were written
        import signal

        from .isolation import RECEIVED

        print("cosim run: interrupted after the run ended; its files are written whole "
              "(metadata.json says how it ended)", file=sys.stderr)
        return exit_code(signal.SIGTERM if signal.SIGTERM in RECEIVED else signal.SIGINT)
    _print_summary(result)
    return 0


def _print_summary(result) -> None:
    for warning in result.warnings:
        print(f"warning: {warning}")
    print(f"scenario      {result.scenario.path or result.scenario.name}")
    print(f"status        {result.status}")
    if result.end is not None:  # a clean end an FMU asked for
        print(f"ended         {result.end['message']}")
    print(f"simulated     {result.simulated_time:.4g} s in {len(result.frame)} rows")
    print(f"wall time     {result.wall_time:.3f} s  (real-time factor {result.real_time_factor:.0f}x)")
    for key, value in result.metrics.items():
        print(f"  {key:<22} {value:.6g}")
    for path in result.files:
        print(f"wrote         {path}")


def _cmd_sweep(args) -> int:
    from .sweep.cli import command

    return command(args)


def _cmd_report(args) -> int:
    from .report import command

    return command(args)


def _cmd_export_ssp(args) -> int:
    from .checks import ScenarioError
    from .ssp import export_ssp
    from .structure import load

    overrides = _overrides(args, "export-ssp")
    if overrides is None:
        return 2
    try:
        structure = load(args.scenario, overrides)
        target = Path(args.output) if args.output else Path(f"{structure.name}.ssp")
        export_ssp(structure, target)
    except ScenarioError as exc:
        print(f"cosim export-ssp: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"cosim export-ssp: cannot write the archive: {exc}", file=sys.stderr)
        return 1
    values = sum(len(c.start_values) for c in structure.components.values())
    print(f"wrote {target}  ({len(structure.components)} FMUs, {len(structure.connections)} connections, "
          f"{values} start value{'' if values == 1 else 's'}, step {structure.settings.step:g} s)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of FMI 2.0 Co-Simulation FMUs and Python blocks by a Python master: "
        "scenario files, sweeps, reports. The installed applications add their own "
        "commands.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "build",
        help="compile the project's FMUs from models_src/ into fmus/",
        description="Compile every model of models_src/ (a folder with variables.toml, model.c and its "
        "Modelica specification) into fmus/<Model>.fmu (platform binary and C sources inside, through fmpy's "
        "CMake tooling); with --fmi 3 as FMI 3.0 FMUs into fmus/fmi3/. Only FMUs whose sources changed are "
        "rebuilt (content hash); every command that needs the FMUs does this first.",
    )
    p.add_argument("--force", action="store_true", help="rebuild all FMUs even if their sources are unchanged")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version: 2 (FMI 2.0, the default) or 3 (FMI 3.0, into the fmi3/ subfolder; models "
                   "that build as one version only are left out of the other)")
    p.add_argument("--models", metavar="DIR", help="another folder of model folders of the same shape, e.g. "
                   "tests/models (built into build/test_fmus/; any other into build/fmus/<name>-<hash>/)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "validate",
        help="check FMUs with fmpy's validation and a short simulation",
        description="Validate FMUs: fmpy's model-description checks (schema, variables, model structure, "
        "units) and a 0.1 s simulation with default inputs whose outputs must stay finite. Without "
        "arguments, the project's FMUs (built first when needed).",
    )
    p.add_argument("fmus", nargs="*", metavar="FMU", help="FMU files to validate (default: the project's FMUs)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="without FMU files: the project's FMUs of this FMI version (2, the default, or 3)")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser(
        "run",
        help="co-simulate a scenario file and write its results",
        description="Co-simulate the components of a scenario file (TOML; see the README's 'Scenario files') "
        "and write result.parquet (or result.csv), metadata.json and, with --plot, PNG figures into the "
        "output folder. Prints simulated time, wall time, real-time factor and the metrics. Exit code 2 "
        "for a mistake in the scenario, 1 when the simulation fails (results up to the failure are kept).",
    )
    p.add_argument("scenario", help="scenario file, e.g. scenarios/default.toml; or one FMU (model.fmu, run on its "
                   "DefaultExperiment) or an SSP (system.ssp)")
    p.add_argument("-o", "--output", type=_path_argument,
                   help="output folder (default: [output].folder, else results/<scenario>)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAMETER=VALUE",
                   help="override a parameter or a simulation setting (simulation.stop=2.0); repeatable")
    p.add_argument("--plot", action="store_true", help="also write the figures of the scenario's analysis (PNG)")
    p.add_argument("--csv", action="store_true", help="write result.csv instead of result.parquet")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep (grid, list, random or Latin hypercube) on all cores or a Dask cluster",
        description="Run the co-simulations of a sweep spec (TOML; see cosim/sweep/__init__.py and "
        "the README's 'Sweeps'): a grid, list, random or Latin-hypercube design over any "
        "component.parameter, with replicates and seeds, serially, on a process pool (default: all cores) "
        "or on Dask (--dask local, or --dask tcp://host:port). Each run's summary row is appended to "
        "summary.jsonl as it finishes and its frame written to runs/<run_id>.parquet; --resume continues "
        "after Ctrl-C or kill -9 without recomputing finished runs. Exit code 0 when every run succeeded, "
        "1 when some failed (recorded with their error), 2 for a mistake in the spec, 130 when interrupted.",
    )
    from .sweep.cli import add_arguments as sweep_arguments  # one definition, shared with python -m cosim.sweep

    sweep_arguments(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "report",
        help="an interactive HTML page of a run, sweep or application folder; a sweep's figures and summary",
        description="Write FOLDER/report.html, one self-contained interactive page (plotly.js embedded: it works "
        "offline) of a run folder (status, signals against time, metrics, scenario, provenance), a sweep folder "
        "or a folder an installed application claims. Of a sweep also plot each metric against each swept "
        "parameter (the analysis's outcome as a rate with a 95%% Wilson interval; the other metrics as mean and "
        "standard deviation over the completed runs; one curve per variant) into FOLDER/report/ as PNGs, with "
        "an overview of the analysis's key metrics, and write and print report.md, a short text summary (with "
        "the variants side by side and paired Wilcoxon tests when the sweep has variants). Exit code 2 for a "
        "folder that is none of these.",
    )
    from .report import add_arguments as report_arguments

    report_arguments(p)
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser(
        "export-ssp",
        help="write a scenario of FMUs as an SSP archive (.ssp) for other co-simulation engines",
        description="Write the FMUs, connections and start values of a scenario as an SSP 1.0 archive: "
        "SystemStructure.ssd, the FMUs under resources/ and a parameter set (.ssv) per component; the macro "
        "step and algorithm go into annotations (cosim's, and OSP's that libcosim reads). Python blocks, "
        "the [reference] profile and events have no SSP form: such a scenario is refused (exit code 2). "
        "`cosim run FILE.ssp` runs an archive, and a scenario can reference one with ssp = \"FILE.ssp\".",
    )
    p.add_argument("scenario", help="scenario file, e.g. a scenario of FMUs only")
    p.add_argument("-o", "--output", metavar="FILE.ssp", type=_path_argument,
                   help="the archive to write (default: <scenario>.ssp here)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAMETER=VALUE",
                   help="override a start value or a simulation setting before exporting; repeatable")
    p.set_defaults(func=_cmd_export_ssp)

    from .applications import load_applications

    for application in load_applications().values():
        if hasattr(application, "add_commands"):
            application.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    from .isolation import exit_code

    terminated = []

    def on_sigterm(signum, frame):  # ends a command as Ctrl-C does (results so far kept), exit 143
        terminated.append(signum)
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_sigterm) if main_thread else None
    try:
        parser = build_parser()  # imports the applications: a Ctrl-C here is an interruption too
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        code = args.func(args)
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        code = exit_code(signal.SIGINT)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    from .isolation import RECEIVED

    if code == exit_code(signal.SIGINT) and signal.SIGTERM in terminated + RECEIVED:
        return exit_code(signal.SIGTERM)
    return code


if __name__ == "__main__":
    sys.exit(main())
