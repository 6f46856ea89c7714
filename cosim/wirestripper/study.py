"""`cosim compare`: every force controller on the same plant over a seeded Monte Carlo of cables,
summarised like the paper's Table 2 — with confidence intervals and paired tests instead of an
expert rating. The comparison is a sweep (:mod:`cosim.sweep`): a random design of cables whose
variants are the controllers, so it runs on the same executors (serial, pool, Dask), resumes, shows
a progress bar and lands in a sweep folder that ``cosim report`` reads.

Each trial draws one cable (the same for every controller), parameter by parameter in this order:

| parameter | distribution | source |
|---|---|---|
| insulation_thickness | uniform 2.5–3.4 mm | docs/design.md range (thin / normal 10 kV) |
| E_insulation | uniform 0.1–0.4 GPa | docs/design.md row "cable bending (paper Eq. 9)": XLPE modulus |
| insulation_yield_stress | uniform 8–12 MPa | LDPE-based XLPE at 23 °C (CablePlant variables.toml) |
| insulation_fracture_energy | uniform 1–2 kJ/m² | Gent & Wang 1996: LDPE 1, crosslinked HDPE 2 kJ/m² |
| unevenness_amplitude | uniform 0–0.1 | chosen |
| the controller's insulation_thickness_measured | the local thickness + N(0, σ), σ = 168 µm, where the scenario's controller uses the depth stop | the stripper's outer-diameter measurement within the cable standards' tolerances (below) |

and the cable's ``seed`` (the phase of its unevenness) is the trial number + 1. Every controller of
the comparison reads its force through the same load cell: ``sensor_noise`` 0.2 N, ``quantization``
0.015 N (below).

**The thickness measurement.** The stripper clamps the cable and computes the insulation thickness
from the outer diameter OD: (OD − d_nominal)/2, the mean thickness around the cable. The blade cuts
the *local* thickness under it, which differs by the insulation's eccentricity: IEC 60502-1/-2 and
GB/T 14049 let the smallest thickness fall to 0.9 t_n − 0.1 mm (and the mean stay ≥ t_n), i.e. an
eccentricity e up to 0.1 t_n + 0.1 mm; drawn uniform in [0, e_max] at a uniform angle, e cos θ has
the standard deviation e_max/√6 (161 µm at the mid thickness 2.95 mm). The conductor's diameter
tolerance, ±1 % of 16.6 mm (IEC 61089 / GB/T 1179, uniform), adds (0.166 mm)/√12 = 48 µm to the
thickness; the OD sensor's own 5 µm (judgement) is negligible. Together σ = 168 µm, drawn as one
normal error — the standards' envelope, not a measured production spread.

**The load cell.** A 500 N strain-gauge cell of accuracy class 0.2 (e.g. HBM U9C: ±0.2 % of the
nominal force, ±1 N, over linearity, hysteresis and repeatability): noise 0.2 N rms (judgement within
that band), resolution 0.015 N (a 16-bit converter over ±500 N). First contact then counts at
``contact_force`` 1.0 N, five noise standard deviations: the controllers' 0.5 N default fires in the
air under this noise (measured: every trial of a first run located the surface 0.2–0.8 mm early).

The folder holds ``trials/`` (the Monte Carlo sweep) and ``nominal/`` (every controller on the
scenario's own cable, for the figures), and ``runs.csv``, ``table.csv``, ``table.md`` and the
figures. Table columns: accuracy = successes / attempts with a 95 % Wilson interval; efficiency =
mean stripped length per operation time [m/min]; stability = mean of the objective stability score
of :mod:`cosim.wirestripper.metrics`; force RMSE [N] mean; and the p-value of a two-sided Wilcoxon
signed-rank test, paired by trial, of each controller's force RMSE against the RLS-impedance
controller's (:mod:`cosim.stats`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

REFERENCE_CONTROLLER = "rls_impedance"
# the cable population of the comparison, in draw order (see the module docstring)
CABLE_POPULATION = {
    "insulation_thickness": {"min": 2.5e-3, "max": 3.4e-3},
    "E_insulation": {"min": 0.1e9, "max": 0.4e9},
    "insulation_yield_stress": {"min": 8e6, "max": 12e6},
    "insulation_fracture_energy": {"min": 1e3, "max": 2e3},
    "unevenness_amplitude": {"min": 0.0, "max": 0.1},
}



def thickness_measurement_std(nominal_thickness: float = 2.95e-3, conductor_diameter: float = 16.6e-3,
                              sensor_std: float = 5e-6) -> float:
    """[m] standard deviation of the local insulation thickness under the blade about the stripper's
    outer-diameter estimate (module docstring): eccentricity within the cable standards' minimum
    0.9 t_n − 0.1 mm (e uniform in [0, 0.1 t_n + 0.1 mm], uniform angle: σ = e_max/√6), the conductor
    diameter tolerance ±1 % (uniform: halved for a thickness, σ = 0.01 d / √12) and the sensor's own."""
    eccentricity_max = 0.1 * nominal_thickness + 0.1e-3
    return math.sqrt(eccentricity_max ** 2 / 6 + (0.01 * conductor_diameter) ** 2 / 12 + sensor_std ** 2)


THICKNESS_MEASUREMENT_STD = thickness_measurement_std()  # [m] 168 um
# the load cell every compared controller reads (module docstring): noise std [N] and resolution [N];
# first contact counts at 5 noise standard deviations (a 0.5 N threshold under 0.2 N of noise fires in the air)
LOAD_CELL = {"sensor_noise": 0.2, "quantization": 0.015, "contact_force": 1.0}
TABLE_METRICS = ["efficiency_m_per_min", "stability_score", "force_rmse_N", "rise_time_s", "jump_rmse_N",
                 "conductor_damage_m", "residue_m", "residue_max_m", "operation_time_s"]


def controller_names() -> list[str]:
    """Every registered force controller, the paper's method first."""
    from ..blocks import BLOCKS
    from .controllers import ForceController

    names = [name for name, cls in BLOCKS.items() if issubclass(cls, ForceController)]
    return sorted(names, key=lambda n: (n != REFERENCE_CONTROLLER, n != "general_impedance", n))


def chosen_controllers(text: str | None) -> list[str] | None:
    """The controllers of a comma-separated command-line list (None: all); ValueError names an unknown one."""
    if not text:
        return None
    names = controller_names()
    chosen = [name.strip() for name in text.split(",")]
    for name in chosen:
        if name not in names:
            raise ValueError(f"unknown controller '{name}'; the controllers are {names}")
    return chosen


def parts(structure) -> tuple[str, str]:
    """(the force controller's component, the cable's component) of a wire-stripper scenario: the
    block that is a ForceController, and the component of the analysis's force signal."""
    from ..checks import ScenarioError
    from .controllers import ForceController

    controllers = [c.name for c in structure.components.values()
                   if c.kind == "block" and issubclass(c.model.block_class, ForceController)]
    force = structure.analysis.signals.get("force") if structure.analysis.kind == "wire_stripper" else None
    if len(controllers) != 1 or force is None:
        raise ScenarioError(structure.scenario.path, "components", "a comparison needs a wire-stripper scenario "
                            "([analysis] kind = \"wire_stripper\") with exactly one force controller block; found "
                            f"{controllers or 'none'}")
    return controllers[0], force.split(".", 1)[0]


# the two ways a cut ends (the ablation): the depth stop, and the identification-based supervisor
STOPS = {"depth stop": {}, "supervisor": {"supervise": 1.0}}


def variant_name(controller: str, stop: str = "depth stop") -> str:
    return controller if stop == "depth stop" else f"{controller} + supervisor"


def controller_variant(structure, controller: str, stop: str = "depth stop", uncertainty: float | None = None) -> dict:
    """The overrides that make `controller` the scenario's force controller: its block, and of the
    scenario's controller parameters those the new block declares (an impedance controller's
    identification settings mean nothing to a PID); with `stop` = "supervisor" the identification-
    based stop, told the thickness measurement's standard deviation `uncertainty` [m]."""
    from ..blocks import BLOCKS

    name, _ = parts(structure)
    declared = {spec.name for spec in BLOCKS[controller].declared_variables()}
    given = structure.scenario.data["components"][name].get("parameters", {})
    parameters = {k: v for k, v in given.items() if k in declared}
    parameters.update(STOPS[stop])
    if stop == "supervisor" and uncertainty is not None:
        parameters["thickness_uncertainty"] = uncertainty
    variant = {f"components.{name}.block": controller, f"components.{name}.parameters": parameters}
    # signals the scenario points at the controller explicitly, which this block may not have
    explicit = structure.scenario.data.get("analysis", {}).get("signals", {})
    if any(ref.split(".", 1)[0] == name and ref.split(".", 1)[1] not in declared for ref in explicit.values()):
        variant["analysis.signals"] = {signal: ref for signal, ref in explicit.items()
                                       if ref.split(".", 1)[0] != name or ref.split(".", 1)[1] in declared}
    return variant


def with_controller(scenario, controller: str):
    """The system structure of a wire-stripper scenario with `controller` as its force controller."""
    from ..runner import structure_of

    structure = structure_of(scenario)
    return structure_of(structure, controller_variant(structure, controller))


def comparison_specs(scenario, n: int = 20, seed: int = 0, controllers: list[str] | None = None,
                     sigma: float = THICKNESS_MEASUREMENT_STD, stops=None) -> tuple[dict, dict]:
    """The two sweep specs of a comparison: the trials (a random design of n cables drawn with
    `seed`, every controller with every stop a variant) and the nominal runs (every controller on the
    scenario's own cable). `sigma` [m]: the thickness measurement's error; `stops`: of STOPS (default:
    both where the scenario measures the thickness, else the depth stop alone, which then never acts)."""
    from ..runner import structure_of

    structure = structure_of(scenario)
    controller, cable = parts(structure)
    controllers = controllers or controller_names()
    measured = f"{controller}.insulation_thickness_measured"
    stops = list(stops or (STOPS if structure.start_value(measured) else ["depth stop"]))
    variants = {variant_name(name, stop): controller_variant(structure, name, stop, sigma)
                for name in controllers for stop in stops}
    parameters = {f"{cable}.{key}": dict(table) for key, table in CABLE_POPULATION.items()}
    if structure.start_value(measured):  # the scenario uses the depth stop: the measurement has an error
        parameters[measured] = {"distribution": "normal", "mean": 0.0, "std": sigma,
                                "plus": f"{cable}.insulation_thickness"}
    if structure.scenario.path is None:
        from ..checks import ScenarioError

        raise ScenarioError(None, "", "a comparison runs its scenario as a sweep, from a file: save the scenario "
                            "to a .toml file and compare that")
    path = str(Path(structure.scenario.path).resolve())
    # the scenario's own overrides go to every run; those of the controller are in each variant already
    overrides = {key: value for key, value in structure.scenario.overrides.items()
                 if not key.startswith((f"{controller}.", f"components.{controller}."))}
    overrides.update({f"{controller}.{name}": value for name, value in LOAD_CELL.items()})
    title = structure.title
    trials = {"title": f"{title}: every controller on {n} cables", "scenario": path,
              "design": {"kind": "random", "n": n, "seed": 1, "draw_seed": seed, "seed_parameter": f"{cable}.seed"},
              "parameters": parameters, "variants": variants, "overrides": overrides}
    nominal = {"title": f"{title}: every controller on the nominal cable", "scenario": path,
               "design": {"kind": "grid"}, "variants": variants, "overrides": overrides}
    return trials, nominal


@dataclass
class Comparison:
    """The result of a comparison: the two sweeps, the table, and the folder."""

    trials: object  # SweepResult
    nominal: object  # SweepResult
    table: pd.DataFrame
    folder: Path
    trial_ids: frozenset = frozenset()  # the runs of this comparison's design (a resumed folder may hold others)
    nominal_ids: frozenset = frozenset()

    @property
    def runs(self) -> pd.DataFrame:
        summary = self.trials.summary
        return summary[summary.run_id.isin(self.trial_ids)].reset_index(drop=True) if self.trial_ids else summary

    def nominal_frames(self) -> dict:
        """Controller -> its frame on the scenario's own cable."""
        summary = self.nominal.summary
        if self.nominal_ids:
            summary = summary[summary.run_id.isin(self.nominal_ids)]
        return {row.variant: self.nominal.frame(row.run_id) for _, row in summary.iterrows() if row.frame_file}

    def charts(self) -> dict:
        """File name -> cosim.plots.Chart: the controllers' force tracking on the nominal cable."""
        from ..checks import ScenarioError
        from ..runner import structure_of
        from .analysis import SIGNALS
        from .plots import comparison_charts

        try:
            signals = structure_of(self.trials.manifest["scenario_file"]).analysis.signals
        except (ScenarioError, OSError):  # the scenario moved or changed since: the signals' default names
            signals = {name: signal.defaults[0] for name, signal in SIGNALS.items() if signal.defaults}
        return comparison_charts(self.nominal_frames(), signals)

    def figures(self) -> dict:
        from ..plots import draw_all

        return draw_all(self.charts())

    def _ipython_display_(self):
        from IPython.display import Image, Markdown, display

        from ..plots import png_bytes

        display(Markdown(format_table(self.table)))
        for fig in self.figures().values():
            display(Image(data=png_bytes(fig), format="png"))


COMPARISON_FILES = ("trials", "nominal", "table.csv")  # what makes a folder a comparison's


def open_comparison(folder: str | Path) -> Comparison:
    """A comparison folder written by `compare` read back (its table from table.csv)."""
    from ..sweep import open_sweep

    folder = Path(folder)
    return Comparison(open_sweep(folder / "trials"), open_sweep(folder / "nominal"), pd.read_csv(folder / "table.csv"),
                      folder)


def compare(scenario, n: int = 20, seed: int = 0, controllers: list[str] | None = None, *, executor="pool",
            workers: int | None = None, address=None, folder: str | Path | None = None, resume: bool = False,
            overwrite: bool = False, retry_failed: bool = False, progress="auto", sigma: float = THICKNESS_MEASUREMENT_STD,
            stops=None) -> Comparison:
    """Run every controller (or `controllers`), with every stop (or `stops`), on n seeded cables and on
    the nominal cable, as two sweeps into `folder` (default results/compare_<scenario>); writes the
    table and figures."""
    from ..runner import structure_of
    from ..sweep import load_spec, sweep

    structure = structure_of(scenario)
    folder = Path(folder) if folder is not None else Path("results") / f"compare_{structure.name}"
    trials_spec, nominal_spec = comparison_specs(structure, n, seed, controllers, sigma, stops)
    kwargs = dict(executor=executor, workers=workers, address=address, resume=resume, overwrite=overwrite,
                  retry_failed=retry_failed, progress=progress)
    trials_spec, nominal_spec = load_spec(trials_spec), load_spec(nominal_spec)
    trials = sweep(trials_spec, folder=folder / "trials", **kwargs)
    nominal = sweep(nominal_spec, folder=folder / "nominal", **kwargs)
    comparison = Comparison(trials, nominal, pd.DataFrame(), folder,
                            frozenset(r.run_id for r in trials_spec.runs()), frozenset(r.run_id for r in nominal_spec.runs()))
    comparison.table = summarise(comparison.runs)
    write(comparison)
    return comparison


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """The paper's Table 2 from the trials' summary: one row per controller."""
    from ..stats import variant_table

    variants = list(dict.fromkeys(runs["variant"]))
    reference = REFERENCE_CONTROLLER if REFERENCE_CONTROLLER in variants else variants[0]
    table = variant_table(runs, TABLE_METRICS, outcome="success", reference=reference)
    # the force RMSE and rise time are means over the runs whose force reached f_r: how many did
    reached = {variant: int(np.isfinite(group.rise_time_s.astype(float)).sum()) if "rise_time_s" in group else 0
               for variant, group in runs[runs.status == "ok"].groupby("variant")}
    return pd.DataFrame({
        "controller": table.variant,
        "attempts": table.runs,
        "failed_runs": table.failed_runs,
        "accuracy_pct": 100.0 * table.success_rate,
        "accuracy_ci95_low_pct": 100.0 * table.success_ci95_low,
        "accuracy_ci95_high_pct": 100.0 * table.success_ci95_high,
        "efficiency_m_per_min": table.efficiency_m_per_min,
        "stability_score": table.stability_score,
        "force_rmse_N": table.force_rmse_N,
        "reached_reference": [reached.get(v, 0) for v in table.variant],
        "rise_time_s": table.rise_time_s,
        "jump_rmse_N": table.jump_rmse_N,
        "conductor_damage_um": 1e6 * table.conductor_damage_m,
        # the ring's largest residue where the cable reports its ring, else the residue at the blade's angle
        "residue_um": 1e6 * (table.residue_max_m if "residue_max_m" in table else table.residue_m),
        "operation_time_s": table.operation_time_s,
        "wilcoxon_p_rmse_vs_rls": table[f"force_rmse_N_p_vs_{reference}"],
    })


def _number(value, fmt: str) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


def format_table(table: pd.DataFrame) -> str:
    """Markdown table in the layout of the paper's Table 2, with the metrics that measure the
    controller (cosim/wirestripper/metrics.py): the force RMSE once the contact rise is over and
    outside the window after a jump, the rise time, the ring's largest residue and the worst strand's dent
    (means over the runs)."""
    lines = ["| controller | accuracy % (95 % CI) | efficiency m/min | stability (0–10) | force RMSE N (runs that "
             "reached f_r) | rise s | residue um | dent um | p (RMSE vs RLS) | failed runs |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        accuracy = "—" if math.isnan(r.accuracy_pct) else (
            f"{r.accuracy_pct:.1f} ({r.accuracy_ci95_low_pct:.1f}–{r.accuracy_ci95_high_pct:.1f})")
        efficiency = "—" if not r.efficiency_m_per_min > 0 else f"{r.efficiency_m_per_min:.3f}"
        # no score: the force never came within 5 % of its reference, so there is no ripple to rate
        rmse = _number(r.force_rmse_N, ".2f")
        if r.reached_reference < r.attempts - r.failed_runs:  # a mean over fewer runs: say over how many
            rmse += f" ({r.reached_reference}/{r.attempts - r.failed_runs})" if r.reached_reference else ""
        residue = "—" if math.isnan(r.accuracy_pct) else _number(r.residue_um, ".0f")  # a cut only
        dent = "—" if math.isnan(r.accuracy_pct) else _number(r.conductor_damage_um, ".1f")
        lines.append(f"| {r.controller} | {accuracy} | {efficiency} | {_number(r.stability_score, '.2f')} | "
                     f"{rmse} | {_number(r.rise_time_s, '.3f')} | {residue} | {dent} | "
                     f"{_number(r.wilcoxon_p_rmse_vs_rls, '.3g')} | {r.failed_runs} |")
    return "\n".join(lines)


# ---- accuracy against the thickness measurement's uncertainty ------------------------------------------

SIGMA_SWEEP = (10e-6, 25e-6, 50e-6, 100e-6)  # [m]
SIGMA_SWEEP_STOP = 7.0  # [s] the runs end once the strip has begun (success needs a stripped length)


def accuracy_vs_sigma(scenario, sigmas=SIGMA_SWEEP, n: int = 20, seed: int = 0, controllers: list[str] | None = None,
                      *, folder: str | Path | None = None, stops=None, **kwargs) -> pd.DataFrame:
    """Accuracy of every controller with each stop as the thickness measurement's σ grows: for each σ,
    the comparison's trials (n cables, seed) with the measured thickness off by N(0, σ) and the
    supervisor told σ. Returns one row per variant and σ (accuracy with its 95 % Wilson interval);
    writes accuracy_vs_sigma.csv/.md and a figure into `folder`."""
    from ..runner import structure_of
    from ..stats import variant_table
    from ..sweep import load_spec, sweep

    structure = structure_of(scenario)
    folder = Path(folder) if folder is not None else Path("results") / f"accuracy_{structure.name}"
    rows = []
    for sigma in sigmas:
        spec, _ = comparison_specs(structure, n, seed, controllers, sigma, stops)
        spec["overrides"]["simulation.stop"] = SIGMA_SWEEP_STOP
        spec["title"] += f", thickness measured within sigma = {1e6 * sigma:g} um"
        result = sweep(load_spec(spec), folder=folder / f"sigma_{1e6 * sigma:g}um", **kwargs)
        summary = result.summary
        table = variant_table(summary[summary.variant.isin(spec["variants"])], [], outcome="success")
        for _, r in table.iterrows():
            rows.append({"variant": r.variant, "sigma_um": 1e6 * sigma, "runs": r.runs, "failed_runs": r.failed_runs,
                         "accuracy_pct": 100 * r.success_rate, "ci95_low_pct": 100 * r.success_ci95_low,
                         "ci95_high_pct": 100 * r.success_ci95_high})
    frame = pd.DataFrame(rows)
    folder.mkdir(parents=True, exist_ok=True)
    frame.to_csv(folder / "accuracy_vs_sigma.csv", index=False)
    (folder / "accuracy_vs_sigma.md").write_text(format_sigma_table(frame) + "\n")
    from ..plots import save
    from .plots import accuracy_figure

    save({"accuracy_vs_sigma.png": accuracy_figure(frame)}, folder)
    return frame


def format_sigma_table(frame: pd.DataFrame) -> str:
    """Markdown: one row per controller and stop, one column per σ: accuracy % (95 % CI)."""
    sigmas = sorted(frame.sigma_um.unique())
    lines = ["| controller | " + " | ".join(f"σ = {s:g} µm" for s in sigmas) + " |",
             "|---|" + "---|" * len(sigmas)]
    for variant in dict.fromkeys(frame.variant):
        cells = []
        for sigma in sigmas:
            r = frame[(frame.variant == variant) & (frame.sigma_um == sigma)].iloc[0]
            cells.append(f"{r.accuracy_pct:.0f} ({r.ci95_low_pct:.0f}–{r.ci95_high_pct:.0f})")
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write(comparison: Comparison) -> list[Path]:
    from ..plots import save

    folder = comparison.folder
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / "runs.csv", folder / "table.csv", folder / "table.md"]
    comparison.runs.to_csv(files[0], index=False)
    comparison.table.to_csv(files[1], index=False)
    files[2].write_text(format_table(comparison.table) + "\n")
    files += save(comparison.figures(), folder)
    return files


# ---- command line -------------------------------------------------------------------------------------


def add_command(sub) -> None:
    """`cosim compare`, added to the cosim command line by the application."""
    from ..sweep.cli import add_executor_arguments

    p = sub.add_parser(
        "compare",
        help="every controller on a seeded Monte Carlo of cables: a table like the paper's Table 2",
        description="Run every force controller (or --controllers) on the same plant over N seeded cable "
        "variations (insulation thickness 2.5-3.4 mm, insulation and conductor stiffness, unevenness) as a "
        "sweep with the controllers as variants (serial, process pool or Dask; --resume continues), and print "
        "and save a table like the paper's Table 2: accuracy (successes/attempts, 95%% Wilson interval), "
        "efficiency m/min, an objective stability score, force RMSE and the p-value of a paired Wilcoxon "
        "signed-rank test of RLS-impedance against each baseline. Writes trials/ and nominal/ (sweep folders), "
        "runs.csv, table.csv, table.md and figures.",
    )
    p.add_argument("scenario", help="scenario file, e.g. scenarios/full_operation.toml")
    p.add_argument("-n", type=int, default=20, help="number of cables (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the cable draw (default 0)")
    p.add_argument("--controllers", help="comma-separated subset, e.g. rls_impedance,pid_force")
    p.add_argument("-o", "--output", help="output folder (default results/compare_<scenario>)")
    p.add_argument("--sigma", type=float, default=1e6 * THICKNESS_MEASUREMENT_STD,
                   help="thickness measurement error, standard deviation in um (default: the standards', 168)")
    p.add_argument("--stops", help="comma-separated subset of 'depth stop', 'supervisor' (default both, where "
                   "the scenario measures the thickness)")
    p.add_argument("--sigma-sweep", metavar="UM,UM,...", help="instead of the table: accuracy of every controller "
                   "and stop for each of these measurement sigmas in um, e.g. 10,25,50,100")
    add_executor_arguments(p)
    p.set_defaults(func=command)


def command(args) -> int:
    """Exit 0 when every run completed, 1 when some failed, 2 for a mistake, 130 when interrupted."""
    import sys

    from ..checks import ScenarioError
    from ..sweep import SweepError

    try:
        try:
            controllers = chosen_controllers(args.controllers)
        except ValueError as exc:
            print(f"cosim compare: {exc}", file=sys.stderr)
            return 2
        if args.n < 1:
            print(f"cosim compare: -n must be at least 1, got {args.n}", file=sys.stderr)
            return 2
        executor = "dask" if args.dask else (args.executor or "pool")
        stops = [stop.strip() for stop in args.stops.split(",")] if args.stops else None
        for stop in stops or []:
            if stop not in STOPS:
                print(f"cosim compare: unknown stop '{stop}'; the stops are {list(STOPS)}", file=sys.stderr)
                return 2
        kwargs = dict(executor=executor, workers=args.workers, address=args.dask, resume=args.resume,
                      overwrite=args.overwrite, retry_failed=args.retry_failed, progress=False if args.quiet else "auto")
        if args.sigma_sweep:
            try:
                sigmas = [1e-6 * float(value) for value in args.sigma_sweep.split(",")]
            except ValueError:
                print(f"cosim compare: --sigma-sweep takes numbers in um, got {args.sigma_sweep!r}", file=sys.stderr)
                return 2
            frame = accuracy_vs_sigma(args.scenario, sigmas, n=args.n, seed=args.seed, controllers=controllers,
                                      folder=args.output, stops=stops, **kwargs)
            print(format_sigma_table(frame))
            return 0 if frame.failed_runs.sum() == 0 else 1
        comparison = compare(args.scenario, n=args.n, seed=args.seed, controllers=controllers, folder=args.output,
                             sigma=1e-6 * args.sigma, stops=stops, **kwargs)
    except (ScenarioError, SweepError) as exc:
        print(f"cosim compare: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(format_table(comparison.table))
    print(f"wrote {comparison.folder}/ (trials/, nominal/, runs.csv, table.csv, table.md, figures)")
    return 0 if (comparison.runs.status == "ok").all() else 1
