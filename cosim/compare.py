"""`cosim compare`: every controller on the same plant over a seeded Monte Carlo of cable variation,
summarised like the paper's Table 2 — with confidence intervals and paired tests instead of an
expert rating.

Each trial draws one cable (the same for every controller):

| parameter | distribution | source |
|---|---|---|
| CablePlant.insulation_thickness | uniform 2.5–3.4 mm | DESIGN.md range (thin / normal 10 kV) |
| CablePlant.k_insulation | log-uniform 3e4–1e5 N/m | DESIGN.md insulation contact range (upper part) |
| CablePlant.k_conductor | log-uniform 1e6–1e7 N/m | DESIGN.md conductor contact range |
| CablePlant.unevenness_amplitude | uniform 0–0.1 | chosen |
| CablePlant.seed | the trial number | — |
| controller.insulation_thickness_measured | true thickness + N(0, 10 µm), where the scenario gives one | the stripper's diameter measurement |

Table columns: accuracy = successes / attempts with a 95 % Wilson interval; efficiency = mean
stripped length per operation time [m/min]; stability = mean of the objective stability score of
:mod:`cosim.metrics` (10 / (1 + σ_e / (0.02 f_r)), σ_e the force ripple once tracking); force RMSE
[N] mean; and the p-value of a two-sided Wilcoxon signed-rank test, paired by trial, of the
RLS-impedance controller's force RMSE against each baseline's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

REFERENCE_CONTROLLER = "rls_impedance"


def controller_names() -> list[str]:
    """Every registered force controller, the paper's method first."""
    import importlib

    try:
        importlib.import_module("cosim.baselines")  # registers the baselines
    except ModuleNotFoundError:
        pass
    from .blocks import BLOCKS
    from .controllers import ForceController

    names = [name for name, cls in BLOCKS.items() if issubclass(cls, ForceController)]
    return sorted(names, key=lambda n: (n != REFERENCE_CONTROLLER, n != "general_impedance", n))


def draw_cables(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    cables = []
    for trial in range(n):
        cables.append({
            "insulation_thickness": float(rng.uniform(2.5e-3, 3.4e-3)),
            "k_insulation": float(np.exp(rng.uniform(np.log(3e4), np.log(1e5)))),
            "k_conductor": float(np.exp(rng.uniform(np.log(1e6), np.log(1e7)))),
            "unevenness_amplitude": float(rng.uniform(0.0, 0.1)),
            "seed": trial + 1,
            "measurement_error": float(rng.normal(0.0, 10e-6)),
        })
    return cables


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def roles_of_scenario(scenario) -> dict[str, str]:
    from .runner import roles_of
    from .scenario import build

    execution, _ = build(scenario)  # only to find which component plays which role
    try:
        return roles_of(execution)
    finally:
        execution.close()


def with_controller(scenario, controller: str):
    """The scenario (path, text or Scenario) with `controller` as its controller block; parameters
    the new block does not declare (e.g. an impedance controller's) are left out."""
    from .scenario import Scenario, load

    base = scenario if isinstance(scenario, Scenario) else load(scenario)
    return _scenario_for(base, roles_of_scenario(base), controller, None)


def _scenario_for(base, roles: dict[str, str], controller: str, cable: dict | None):
    """The scenario with `controller` as the controller block and the trial's cable."""
    from .blocks import BLOCKS
    from .scenario import load

    data = load(base.data).data
    ctrl, cable_name = roles["controller"], roles["cable"]
    spec = data["components"][ctrl]
    spec["block"] = controller
    declared = BLOCKS[controller]("probe").variables
    params = {k: v for k, v in spec.get("parameters", {}).items() if k in declared}
    spec["parameters"] = params
    if cable is None:  # the nominal cable of the scenario itself
        return load(data)
    if "insulation_thickness_measured" in params:
        params["insulation_thickness_measured"] = cable["insulation_thickness"] + cable["measurement_error"]
    cable_params = data["components"][cable_name].setdefault("parameters", {})
    for key in ("insulation_thickness", "k_insulation", "k_conductor", "unevenness_amplitude", "seed"):
        cable_params[key] = cable[key]
    return load(data)


def compare(scenario_path, n: int = 20, seed: int = 0, controllers: list[str] | None = None, progress=None):
    """Run every controller on n seeded cables; returns (runs, table, frames of each controller on the
    scenario's own cable — for the figures, roles)."""
    from .runner import RunFailed, run
    from .scenario import load

    base = load(scenario_path)
    roles = roles_of_scenario(base)
    controllers = controllers or controller_names()
    cables = draw_cables(n, seed)
    rows, nominal_frames = [], {}
    total, done = n * len(controllers), 0
    for trial, cable in enumerate(cables):
        for controller in controllers:
            scenario = _scenario_for(base, roles, controller, cable)
            try:
                result = run(scenario, write_files=False)
                status, error = "ok", ""
            except RunFailed as exc:
                result, status, error = exc.result, "failed", str(exc).splitlines()[0]
            row = {"trial": trial, "controller": controller, "status": status, "error": error,
                   **{f"cable.{k}": v for k, v in cable.items()}, **result.metrics}
            if status != "ok":
                row["success"] = 0.0
            rows.append(row)
            done += 1
            if progress:
                progress(done, total, controller, trial)
    for controller in controllers:  # the figures show the scenario's own (nominal) cable
        scenario = _scenario_for(base, roles, controller, None)
        try:
            nominal_frames[controller] = run(scenario, write_files=False).frame
        except RunFailed as exc:
            nominal_frames[controller] = exc.result.frame
    runs = pd.DataFrame(rows)
    return runs, summarise(runs), nominal_frames, roles


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    from scipy.stats import wilcoxon

    table = []
    reference = runs[runs.controller == REFERENCE_CONTROLLER].set_index("trial")
    for controller, group in runs.groupby("controller", sort=False):
        n = len(group)
        success = group.get("success", pd.Series(np.nan, index=group.index))
        if success.notna().any():  # a cutting scenario: success is defined
            successes = int(success.fillna(0).sum())
            lo, hi = wilson_interval(successes, n)
        else:  # pure force tracking: no stripping, no accuracy
            successes, lo, hi = math.nan, math.nan, math.nan
        row = {
            "controller": controller,
            "attempts": n,
            "failed_runs": int((group.status != "ok").sum()),
            "accuracy_pct": 100.0 * successes / n if n and not math.isnan(successes) else math.nan,
            "accuracy_ci95_low_pct": 100 * lo,
            "accuracy_ci95_high_pct": 100 * hi,
            "efficiency_m_per_min": float(group.get("efficiency_m_per_min", pd.Series(dtype=float)).mean()),
            "stability_score": float(group.get("stability_score", pd.Series(dtype=float)).mean()),
            "force_rmse_N": float(group.get("force_rmse_N", pd.Series(dtype=float)).mean()),
            "conductor_damage_um": 1e6 * float(group.get("conductor_damage_m", pd.Series(dtype=float)).mean()),
        }
        p = math.nan
        if controller != REFERENCE_CONTROLLER and len(reference) and "force_rmse_N" in runs:
            paired = group.set_index("trial")["force_rmse_N"].to_frame("other").join(
                reference["force_rmse_N"].rename("ref"), how="inner").dropna()
            diff = paired["ref"] - paired["other"]
            if len(paired) >= 2 and np.any(diff != 0):
                p = float(wilcoxon(paired["ref"], paired["other"]).pvalue)
        row["wilcoxon_p_rmse_vs_rls"] = p
        table.append(row)
    return pd.DataFrame(table)


def format_table(table: pd.DataFrame) -> str:
    """Markdown table in the layout of the paper's Table 2."""
    lines = ["| controller | accuracy % (95 % CI) | efficiency m/min | stability (0–10) | force RMSE N | "
             "p (RMSE vs RLS) | failed runs |",
             "|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        p = "—" if math.isnan(r.wilcoxon_p_rmse_vs_rls) else f"{r.wilcoxon_p_rmse_vs_rls:.3g}"
        accuracy = "—" if math.isnan(r.accuracy_pct) else (
            f"{r.accuracy_pct:.1f} ({r.accuracy_ci95_low_pct:.1f}–{r.accuracy_ci95_high_pct:.1f})")
        efficiency = "—" if not r.efficiency_m_per_min > 0 else f"{r.efficiency_m_per_min:.3f}"
        # no score: the force never came within 5 % of its reference, so there is no ripple to rate
        stability = "—" if math.isnan(r.stability_score) else f"{r.stability_score:.2f}"
        lines.append(f"| {r.controller} | {accuracy} | {efficiency} | {stability} | "
                     f"{r.force_rmse_N:.2f} | {p} | {r.failed_runs} |")
    return "\n".join(lines)


def write(folder: Path, runs: pd.DataFrame, table: pd.DataFrame, frames: dict, roles: dict) -> list[Path]:
    from .plots import plot_comparison

    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / "runs.csv", folder / "table.csv", folder / "table.md"]
    runs.to_csv(files[0], index=False)
    table.to_csv(files[1], index=False)
    files[2].write_text(format_table(table) + "\n")
    files += plot_comparison(frames, roles, folder)
    return files
