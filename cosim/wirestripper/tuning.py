"""Equal tuning: every force controller's gains from one automated procedure with one budget.

The procedure (``cosim tune``, :func:`tune`), the same for every controller:

- **the task**: constant-force tracking with the tenfold stiffness step
  (``scenarios/constant_force_stiffness_jump.toml``) on the physical cable, through the comparison's
  load cell (:data:`cosim.wirestripper.study.LOAD_CELL`);
- **the training set**: ``TRAINING_CABLES`` cables drawn from the comparison's population
  (:data:`cosim.wirestripper.study.CABLE_POPULATION`) with seed ``TRAINING_SEED``; the **held-out
  set**: ``HELD_OUT_CABLES`` others, seed ``HELD_OUT_SEED`` (the comparison's trials draw with seed 0);
- **the search**: the controller's hand-set defaults and ``CANDIDATES`` points of a seeded Latin
  hypercube (scipy.stats.qmc) over its gains of :data:`TUNING_SPACE`, log-uniform within the bounds;
- **the objective**: the mean over the training cables of the integral of abs(f − f_r) over the
  force-control phase (``force_iae_Ns``: the rise, the holding and the recovery from the jump; a run
  that fails counts as infinite); the best candidate wins;
- **the report**: the objective of the defaults and of the winner on the held-out cables.

The winners are written to ``cosim/wirestripper/tuned_gains.toml``, which the controllers read as
their defaults (:meth:`cosim.wirestripper.controllers.ForceController.declared_variables`); the
report to ``docs/tuning/``. The plant is never tuned: the cables are the population's, the drive its
datasheet's.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "constant_force_stiffness_jump.toml"
TUNED_FILE = Path(__file__).with_name("tuned_gains.toml")
OBJECTIVE = "force_iae_Ns"
CANDIDATES = 24
TRAINING_CABLES, TRAINING_SEED = 4, 101
HELD_OUT_CABLES, HELD_OUT_SEED = 8, 202
SEARCH_SEED = 7
# the gains each controller is tuned over, [low, high], log-uniform; the same kind of ranges for all:
# about a decade either side of the hand-set default
TUNING_SPACE = {
    "rls_impedance": {"m_impedance": (1.0, 200.0), "b_impedance": (1e3, 1e5), "k_impedance": (1e2, 1e5),
                      "kp_position": (2e4, 5e5), "ki_position": (1e4, 1e7)},
    "general_impedance": {"m_impedance": (1.0, 200.0), "b_impedance": (1e3, 1e5), "k_impedance": (1e2, 1e5),
                          "kp_position": (2e4, 5e5), "ki_position": (1e4, 1e7)},
    "pid_force": {"kp": (0.02, 1.0), "ki": (0.1, 10.0), "kd": (1e-6, 1e-3)},
    "fuzzy_pid": {"kp": (0.02, 1.0), "ki": (0.1, 10.0), "kd": (1e-6, 1e-3)},
    "rbf_adaptive": {"kp": (0.02, 1.0), "ki": (0.05, 5.0), "adaptation_gain": (1.0, 100.0)},
    "bspline_wavelet_adaptive": {"kp": (0.02, 1.0), "ki": (0.05, 5.0), "adaptation_gain": (1.0, 100.0)},
    "log_sliding_mode": {"lam": (2.0, 200.0), "k_nominal": (1e4, 1e7), "boundary_layer": (0.2, 5.0)},
}
# what the objective's metrics read (the frames of a tuning sweep stay small)
RECORDED = ["cable.f", "cable.contact_stiffness", "cable.residue", "cable.cut_depth", "cable.conductor_damage",
            "cable.stripped_length", "reference.value", "controller.phase", "controller.f_ref", "motor.u", "gear.x"]


def tuned_gains() -> dict[str, dict[str, float]]:
    """controller -> {gain: value} of the last tuning ({} when none was written)."""
    if not TUNED_FILE.is_file():
        return {}
    data = tomllib.loads(TUNED_FILE.read_text())
    return {name: {key: float(value) for key, value in table.items()} for name, table in data.items()
            if isinstance(table, dict)}


def hand_defaults(controller: str) -> dict[str, float]:
    """The gains of TUNING_SPACE as written in the block's source (before any tuning)."""
    from ..blocks import BLOCKS

    specs = {spec.name: spec for spec in BLOCKS[controller].declared_variables(tuned=False)}
    return {name: float(specs[name].start) for name in TUNING_SPACE[controller]}


def draw_cables(n: int, seed: int) -> list[dict[str, float]]:
    """n cables of the comparison's population (uniform in each range), each with its unevenness phase."""
    from .study import CABLE_POPULATION

    rng = np.random.default_rng(seed)
    cables = []
    for k in range(n):
        cable = {f"cable.{name}": float(rng.uniform(table["min"], table["max"]))
                 for name, table in CABLE_POPULATION.items()}
        cable["cable.seed"] = seed * 1000 + k + 1
        cables.append(cable)
    return cables


def candidates(controller: str, n: int = CANDIDATES, seed: int = SEARCH_SEED) -> list[dict[str, float]]:
    """The hand-set defaults, then n points of a seeded Latin hypercube over the log of each gain range."""
    from scipy.stats import qmc

    space = TUNING_SPACE[controller]
    low = np.log10([bounds[0] for bounds in space.values()])
    high = np.log10([bounds[1] for bounds in space.values()])
    points = 10.0 ** qmc.scale(qmc.LatinHypercube(d=len(space), seed=seed).random(n), low, high)
    return [hand_defaults(controller)] + [dict(zip(space, map(float, row))) for row in points]


def _spec(controller: str, gain_sets: list[dict], cables: list[dict], title: str) -> dict:
    """A list design: every gain set on every cable, the scenario's controller swapped for `controller`."""
    from ..runner import structure_of
    from .study import LOAD_CELL, controller_variant

    structure = structure_of(SCENARIO)
    rows = [(gains, cable) for gains in gain_sets for cable in cables]
    parameters = {}
    for key in [*gain_sets[0], *cables[0]]:
        name = f"controller.{key}" if "." not in key else key
        parameters[name] = {"values": [({**gains, **cable})[key] for gains, cable in rows]}
    overrides = {**controller_variant(structure, controller), "record.variables": RECORDED,
                 **{f"controller.{name}": value for name, value in LOAD_CELL.items()}}
    return {"title": title, "scenario": str(SCENARIO), "design": {"kind": "list"}, "parameters": parameters,
            "overrides": overrides}


@dataclass
class Tuning:
    controller: str
    candidates: pd.DataFrame  # one row per gain set: its gains and the mean objective on the training cables
    best: dict
    held_out: dict  # {"defaults": mean objective, "tuned": mean objective} on the held-out cables


def _objectives(summary: pd.DataFrame, gain_names: list[str], n_cables: int) -> pd.DataFrame:
    """Mean objective per gain set (design points in blocks of n_cables); a failed run makes it inf."""
    summary = summary.sort_values("point")
    rows = []
    for start in range(0, len(summary), n_cables):
        block = summary.iloc[start:start + n_cables]
        values = block[OBJECTIVE].to_numpy(dtype=float) if OBJECTIVE in block else np.full(len(block), np.nan)
        ok = (block.status == "ok").to_numpy() & np.isfinite(values)
        row = {name: float(block[f"controller.{name}"].iloc[0]) for name in gain_names}
        row[OBJECTIVE] = float(np.mean(values)) if ok.all() else math.inf
        rows.append(row)
    return pd.DataFrame(rows)


def tune_controller(controller: str, folder: Path, *, n_candidates: int = CANDIDATES,
                    training: int = TRAINING_CABLES, held_out: int = HELD_OUT_CABLES, executor="pool",
                    workers=None, progress=False, stop: float | None = None, resume: bool = False) -> Tuning:
    """The procedure of the module docstring for one controller; sweeps into `folder` (with `resume`,
    continuing the runs a folder holds, else starting afresh)."""
    from ..sweep import load_spec, sweep

    keep = {"resume": True} if resume else {"overwrite": True}
    names = list(TUNING_SPACE[controller])

    def evaluate(gain_sets: list[dict], cables: list[dict], part: str) -> pd.DataFrame:
        spec = _spec(controller, gain_sets, cables, f"tuning {controller}: {len(gain_sets)} gain sets x "
                     f"{len(cables)} cables ({part})")
        if stop is not None:
            spec["overrides"]["simulation.stop"] = stop
        result = sweep(load_spec(spec), executor=executor, workers=workers, folder=folder / controller / part,
                       progress=progress, **keep)
        return _objectives(result.summary, names, len(cables))

    gain_sets = candidates(controller, n_candidates)
    table = evaluate(gain_sets, draw_cables(training, TRAINING_SEED), "training")
    best = {name: float(table.loc[table[OBJECTIVE].idxmin(), name]) for name in names}
    pair = [gain_sets[0]] if best == gain_sets[0] else [gain_sets[0], best]  # the defaults may win
    check = evaluate(pair, draw_cables(held_out, HELD_OUT_SEED), "held_out")
    return Tuning(controller, table, best, {"defaults": float(check[OBJECTIVE].iloc[0]),
                                            "tuned": float(check[OBJECTIVE].iloc[-1])})


def write_gains(tunings: list[Tuning], path: Path = TUNED_FILE) -> Path:
    lines = ["# Written by `cosim tune` (cosim/wirestripper/tuning.py): every controller's gains from the same",
             f"# seeded search ({CANDIDATES} Latin-hypercube points and the hand-set defaults) on {TRAINING_CABLES} "
             f"training cables (seed {TRAINING_SEED}),",
             f"# objective {OBJECTIVE} on the constant-force stiffness-jump scenario through the comparison's load cell.",
             "# The controllers read these as their defaults. Do not edit by hand: rerun `cosim tune`.", ""]
    previous = tuned_gains() if path == TUNED_FILE else {}
    merged = {**previous, **{t.controller: t.best for t in tunings}}
    for controller in sorted(merged):
        lines.append(f"[{controller}]")
        lines += [f"{name} = {value!r}" for name, value in merged[controller].items()]
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def summary_rows(tunings: list[Tuning]) -> pd.DataFrame:
    """One row per controller: its tuned gains (as text) and the objective of its defaults and of the
    winner on the training and the held-out cables."""
    return pd.DataFrame([{
        "controller": t.controller, "gains": ", ".join(f"{name} {value:.3g}" for name, value in t.best.items()),
        "training_defaults": float(t.candidates[OBJECTIVE].iloc[0]), "training_tuned": float(t.candidates[OBJECTIVE].min()),
        "held_out_defaults": t.held_out["defaults"], "held_out_tuned": t.held_out["tuned"]} for t in tunings])


def report(rows: pd.DataFrame) -> str:
    lines = ["| controller | gains (tuned) | training objective: defaults → tuned | held-out: defaults → tuned |",
             "|---|---|---|---|"]
    for _, r in rows.iterrows():
        lines.append(f"| {r.controller} | {r.gains} | {r.training_defaults:.3g} → {r.training_tuned:.3g} | "
                     f"{r.held_out_defaults:.3g} → {r.held_out_tuned:.3g} |")
    return "\n".join(lines)


def tune(controllers: list[str] | None = None, folder: str | Path = "results/tuning", **kwargs) -> list[Tuning]:
    """Tune every controller (or `controllers`), write the gains and the report (docs/tuning/)."""
    from .study import controller_names

    folder = Path(folder)
    tunings = [tune_controller(name, folder, **kwargs) for name in controllers or controller_names()]
    write_gains(tunings)
    docs = ROOT / "docs" / "tuning"
    docs.mkdir(parents=True, exist_ok=True)
    # the summary of every controller tuned so far: a rerun for some replaces their rows only
    rows = summary_rows(tunings)
    if (docs / "summary.csv").is_file():
        previous = pd.read_csv(docs / "summary.csv")
        rows = pd.concat([previous[~previous.controller.isin(rows.controller)], rows], ignore_index=True)
        order = {name: k for k, name in enumerate(controller_names())}
        rows = rows.sort_values("controller", key=lambda c: c.map(order)).reset_index(drop=True)
    rows.to_csv(docs / "summary.csv", index=False)
    (docs / "tuning.md").write_text(
        f"Objective: mean {OBJECTIVE} [N s] over the cables (lower is better); the search of "
        "cosim/wirestripper/tuning.py.\n\n" + report(rows) + "\n")
    for t in tunings:
        t.candidates.to_csv(docs / f"{t.controller}_candidates.csv", index=False)
    return tunings


# ---- command line -------------------------------------------------------------------------------------


def add_command(sub) -> None:
    from ..sweep.cli import add_executor_arguments

    p = sub.add_parser("tune", help="equal automated tuning of every force controller's gains",
                       description="Tune every force controller (or --controllers) by the same seeded search and "
                       "budget on training cables and report them on held-out cables (cosim/wirestripper/tuning.py); "
                       "writes cosim/wirestripper/tuned_gains.toml, which the controllers read as their defaults, "
                       "and docs/tuning/.")
    p.add_argument("--controllers", help="comma-separated subset")
    p.add_argument("-o", "--output", default="results/tuning", help="sweep folders (default results/tuning)")
    add_executor_arguments(p)
    p.set_defaults(func=command)


def command(args) -> int:
    import sys

    from ..checks import ScenarioError
    from ..sweep import SweepError
    from .study import chosen_controllers

    try:
        chosen = chosen_controllers(args.controllers)
        tunings = tune(chosen, args.output, executor="dask" if args.dask else (args.executor or "pool"),
                       workers=args.workers, progress=False if args.quiet else "auto", resume=args.resume)
    except (ScenarioError, SweepError, ValueError) as exc:
        print(f"cosim tune: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(report(summary_rows(tunings)))
    print(f"wrote {TUNED_FILE} and docs/tuning/")
    return 0
