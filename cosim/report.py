"""`cosim report SWEEP_DIR`: figures of each metric against each swept parameter and a short text
summary of a sweep folder (see :mod:`cosim.sweep`).

For each swept parameter p the runs are grouped by p's value (by ten equal-width bins of p when it
takes more than 25 values, as a random or Latin-hypercube design does); other swept parameters and
the replicates are pooled within a group.

* success rate: successes / runs of the group with a 95 % Wilson interval; a run that failed or
  could not be set up counts as no success;
* every other metric: mean ± standard deviation over the group's successful runs (status ``ok``),
  with each run as a dot.

Written into ``SWEEP_DIR/report/`` (or ``-o``): ``<metric>__<parameter>.png`` for every numeric
metric, ``overview__<parameter>.png`` (success rate, force RMSE, conductor damage, efficiency) and
``report.md``, which is also printed. Figures are drawn on Agg canvases (no pyplot state), or onto
the axes given to :func:`plot_metric` (a notebook).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

KEY_METRICS = ["success", "force_rmse_N", "conductor_damage_m", "efficiency_m_per_min"]
MAX_GROUPS = 25
BINS = 10
LABELS = {
    "success": "success rate",
    "force_rmse_N": "force RMSE",
    "conductor_damage_m": "conductor damage",
    "efficiency_m_per_min": "efficiency",
}
SUFFIX_UNITS = [("_m_per_min", "m/min"), ("_pct", "%"), ("_Ns", "N·s"), ("_N", "N"), ("_V", "V"), ("_s", "s"),
                ("_m", "m")]


def metric_unit(metric: str) -> str:
    for suffix, unit in SUFFIX_UNITS:
        if metric.endswith(suffix):
            return unit
    return "1"


def _display_scale(values, unit: str) -> tuple[float, str]:
    """(factor, unit) for readable axes: lengths in mm or µm."""
    if unit != "m":
        return 1.0, unit
    finite = np.abs(np.asarray(values, dtype=float))
    finite = finite[np.isfinite(finite)]
    largest = float(finite.max()) if len(finite) else 0.0
    if 0 < largest < 1e-6:
        return 1e9, "nm"
    if 0 < largest < 1e-3:
        return 1e6, "µm"
    if 0 < largest < 1.0:
        return 1e3, "mm"
    return 1.0, "m"


def _groups(x: pd.Series) -> tuple[pd.Series, bool]:
    """Group key per run: the value itself, or the centre of its bin when there are many values."""
    values = x.dropna().unique()
    if len(values) <= MAX_GROUPS:
        return x, False
    edges = np.linspace(float(np.nanmin(x)), float(np.nanmax(x)), BINS + 1)
    index = np.clip(np.searchsorted(edges, x.to_numpy(dtype=float), side="right") - 1, 0, BINS - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return pd.Series(centres[index], index=x.index), True


def metric_stats(summary: pd.DataFrame, metric: str, parameter: str) -> pd.DataFrame:
    """One row per value (or bin) of `parameter`: runs, and for success the rate with its Wilson
    interval, else the mean, std, min and max over the successful runs."""
    from .compare import wilson_interval

    key, binned = _groups(summary[parameter])
    rows = []
    for value, group in summary.groupby(key, sort=True):
        row = {parameter: value, "runs": len(group)}
        if metric == "success":
            successes = int(np.nansum(group["success"].fillna(0.0).to_numpy() if "success" in group else 0))
            lo, hi = wilson_interval(successes, len(group))
            row.update(successes=successes, rate=successes / len(group), ci95_low=lo, ci95_high=hi)
        else:
            ok = group.loc[group.status == "ok", metric].astype(float) if metric in group else pd.Series(dtype=float)
            ok = ok[np.isfinite(ok)]
            row.update(n=len(ok), mean=ok.mean() if len(ok) else math.nan, std=ok.std(ddof=1) if len(ok) > 1 else
                       (0.0 if len(ok) else math.nan), min=ok.min() if len(ok) else math.nan,
                       max=ok.max() if len(ok) else math.nan)
        rows.append(row)
    stats = pd.DataFrame(rows)
    stats.attrs["binned"] = binned
    return stats


def plot_metric(summary: pd.DataFrame, metric: str, parameter: str, ax=None, parameter_unit: str = "1"):
    """Draw `metric` against `parameter` onto `ax` (a new Agg figure when None); returns the axes."""
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.2), constrained_layout=True)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    stats = metric_stats(summary, metric, parameter)
    px, punit = _display_scale(summary[parameter], parameter_unit)
    x = stats[parameter].to_numpy(dtype=float) * px
    if metric == "success":
        rate = stats.rate.to_numpy()
        ax.fill_between(x, stats.ci95_low, stats.ci95_high, alpha=0.25, step=None, label="95 % Wilson interval")
        ax.plot(x, rate, "o-", label="success rate")
        ax.set_ylim(-0.03, 1.12)
        ax.set_ylabel("success rate (successes / runs)")
        for xi, (_, r) in zip(x, stats.iterrows()):
            ax.annotate(f"{int(r.successes)}/{int(r.runs)}", (xi, r.rate), textcoords="offset points", xytext=(0, 6),
                        ha="center", fontsize=7)
    else:
        unit = metric_unit(metric)
        my, yunit = _display_scale(summary.get(metric, pd.Series(dtype=float)), unit)
        ok = summary[summary.status == "ok"]
        if metric in ok:
            ax.plot(ok[parameter].to_numpy(dtype=float) * px, ok[metric].to_numpy(dtype=float) * my, ".",
                    color="0.6", markersize=4, label="runs")
        ax.errorbar(x, stats["mean"] * my, yerr=stats["std"].fillna(0) * my, fmt="o-", capsize=3,
                    label="mean ± std")
        ax.set_ylabel(f"{LABELS.get(metric, metric)} [{yunit}]")
    binned = " (binned)" if stats.attrs.get("binned") else ""
    ax.set_xlabel(f"{parameter} [{punit}]{binned}")
    ax.set_title(f"{LABELS.get(metric, metric)} against {parameter}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def overview(summary: pd.DataFrame, parameter: str, parameter_unit: str = "1", axes=None):
    """The four key metrics against `parameter` in a 2 x 2 grid; returns the figure."""
    if axes is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 7), constrained_layout=True)
        FigureCanvasAgg(fig)
        axes = fig.subplots(2, 2)
    axes = np.asarray(axes).ravel()
    for ax, metric in zip(axes, KEY_METRICS):
        if metric in summary or metric == "success":
            plot_metric(summary, metric, parameter, ax=ax, parameter_unit=parameter_unit)
        else:
            ax.set_axis_off()
    return axes[0].figure


def _fmt(value: float, unit: str, scale: tuple[float, str] | None = None) -> str:
    """`value` in `unit`, shown with `scale` (factor, unit) or one chosen for the value itself."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    factor, shown = scale or _display_scale([value], unit)
    return f"{value * factor:.4g} {shown}" if shown != "1" else f"{value:.4g}"


def summary_text(result) -> str:
    """The Markdown summary of a sweep (a cosim.sweep.SweepResult)."""
    summary, manifest, units = result.summary, result.manifest, result.units
    counts = summary.status.value_counts().to_dict() if len(summary) else {}
    lines = [f"# Sweep report: {manifest.get('title') or result.folder.name}", ""]
    lines.append(f"{len(summary)} of {result.total} runs in `{result.folder}` ("
                 + ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "error")) + f"); scenario "
                 f"`{manifest.get('scenario_file')}`, {manifest.get('kind')} design over "
                 f"{', '.join(result.parameters)} with {manifest.get('replicates')} replicate(s).")
    if len(summary) < (result.total or 0):
        lines.append(f"**Incomplete**: {result.total - len(summary)} runs missing (resume the sweep).")
    lines.append("")
    for parameter in result.parameters:
        unit = units.get(parameter, "1")
        factor, shown = _display_scale(summary[parameter], unit)
        stats = metric_stats(summary, "success", parameter)
        lines += [f"## Success rate against {parameter}", "",
                  f"| {parameter} [{shown}] | runs | successes | rate | 95 % CI |", "|---|---|---|---|---|"]
        for _, r in stats.iterrows():
            lines.append(f"| {r[parameter] * factor:.4g} | {int(r.runs)} | {int(r.successes)} | {r.rate:.0%} | "
                         f"{r.ci95_low:.0%}–{r.ci95_high:.0%} |")
        clean = stats[stats.rate == 1.0][parameter]
        if len(clean) == len(stats) and len(stats):
            lines.append(f"\nEvery run succeeded over {parameter} = {stats[parameter].min() * factor:.4g}–"
                         f"{stats[parameter].max() * factor:.4g} {shown}.")
        elif len(clean):
            lines.append(f"\nEvery run succeeded at {parameter} = "
                         + ", ".join(f"{v * factor:.4g}" for v in clean) + f" {shown}; "
                         f"{(stats.rate < 1).sum()} of {len(stats)} values had failures.")
        else:
            lines.append(f"\nNo value of {parameter} succeeded in every run.")
        for metric in KEY_METRICS[1:]:
            if metric not in summary:
                continue
            m = metric_stats(summary, metric, parameter)
            unit_m = metric_unit(metric)
            best = m.loc[m["mean"].idxmin()] if m["mean"].notna().any() else None
            worst = m.loc[m["mean"].idxmax()] if m["mean"].notna().any() else None
            if best is not None:
                scale = _display_scale(summary[metric], unit_m)
                lines.append(f"- {LABELS[metric]}: mean {_fmt(m['mean'].min(), unit_m, scale)} at "
                             f"{best[parameter] * factor:.4g} {shown} to {_fmt(m['mean'].max(), unit_m, scale)} at "
                             f"{worst[parameter] * factor:.4g} {shown}")
        lines.append("")
    ok = summary[summary.status == "ok"]
    metrics = [m for m in result.metrics if m in ok]
    if metrics:
        lines += ["## Metrics over the successful runs", "", "| metric | mean | std | min | max |", "|---|---|---|---|---|"]
        for metric in metrics:
            values = ok[metric].astype(float)
            values = values[np.isfinite(values)]
            unit = metric_unit(metric)
            scale = _display_scale(values, unit)
            lines.append(f"| {metric} | " + " | ".join(_fmt(v, unit, scale) for v in (
                values.mean(), values.std(), values.min(), values.max())) + " |")
        lines.append("")
    bad = summary[summary.status != "ok"]
    if len(bad):
        lines += [f"## Runs that failed ({len(bad)})", ""]
        for _, row in bad.head(20).iterrows():
            params = ", ".join(f"{p} = {row[p]:.6g}" if isinstance(row[p], float) else f"{p} = {row[p]}"
                               for p in result.parameters)
            first = row.error.splitlines()[0] if row.error else ""
            lines.append(f"- `{row.run_id}` ({row.status}; {params}; replicate {row.replicate}): {first}")
        if len(bad) > 20:
            lines.append(f"- … and {len(bad) - 20} more (summary.csv)")
        lines.append("")
    wall = summary.wall_time_s.astype(float)
    if len(wall):
        lines.append(f"Wall time per run: mean {wall.mean():.2f} s, max {wall.max():.2f} s; "
                     f"{summary.worker.nunique()} worker process(es).")
    return "\n".join(lines) + "\n"


def report(folder: str | Path, output: str | Path | None = None, metrics: list[str] | None = None):
    """Write the figures and report.md of a sweep folder; returns (text, files)."""
    from .sweep import SweepResult

    result = SweepResult(folder)
    out = Path(output) if output is not None else result.folder / "report"
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary
    files = []
    if len(summary):
        chosen = metrics or (["success"] + [m for m in result.metrics if m != "success"])
        for parameter in result.parameters:
            unit = result.units.get(parameter, "1")
            for metric in chosen:
                if metric != "success" and metric not in summary:
                    continue
                ax = plot_metric(summary, metric, parameter, parameter_unit=unit)
                path = out / f"{metric}__{parameter}.png"
                ax.figure.savefig(path, dpi=110)
                files.append(path)
            fig = overview(summary, parameter, unit)
            fig.suptitle(result.manifest.get("title") or "", fontsize=11)
            path = out / f"overview__{parameter}.png"
            fig.savefig(path, dpi=110)
            files.append(path)
    text = summary_text(result)
    (out / "report.md").write_text(text)
    files.append(out / "report.md")
    return text, files


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of `cosim report` (also `python -m cosim.report`)."""
    p.add_argument("folder", metavar="SWEEP_DIR", help="a sweep folder (written by cosim sweep)")
    p.add_argument("-o", "--output", help="where to write the figures and report.md (default SWEEP_DIR/report)")
    p.add_argument("--metrics", help="comma-separated metrics to plot (default: all)")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print the summary")


def command(args) -> int:
    from .sweep import SweepError

    try:
        text, files = report(args.folder, args.output, args.metrics.split(",") if args.metrics else None)
    except SweepError as exc:
        print(f"cosim report: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(text)
    print(f"wrote {len(files) - 1} figures and {files[-1]}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.report", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
