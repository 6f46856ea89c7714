"""`cosim report SWEEP_DIR`: figures of each metric against each swept parameter and a short text
summary of a sweep folder (see :mod:`cosim.sweep`); `cosim report FOLDER` also writes the folder's
interactive HTML page (:mod:`cosim.html_report`: of a run, a sweep, or an application's folder).

For each swept parameter p the runs are grouped by p's value (by ten equal-width bins of p when it
takes more than 25 values, as a random or Latin-hypercube design does); other swept parameters and
the replicates are pooled within a group, the variants (if any) are kept apart.

* the outcome (the analysis's success metric, if it has one): successes / runs of the group with a
  95 % Wilson interval; a run that failed or could not be set up counts as no success;
* every other metric: mean ± standard deviation over the group's completed runs (status ``ok``),
  with each run as a dot.

Written into ``SWEEP_DIR/report/`` (or ``-o``): ``<metric>__<parameter>.png`` for every numeric
metric, ``overview__<parameter>.png`` (the analysis's key metrics) and ``report.md``, which is also
printed; a sweep with variants gets the table of :func:`cosim.stats.variant_table` too. Each figure
is a :class:`cosim.plots.Chart` (:func:`metric_panel`, :func:`overview_chart`), drawn on Agg canvases
(no pyplot state), onto the axes given to :func:`plot_metric` (a notebook), or on the HTML page.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from .plots import GREY, Chart, Panel, Trace, draw, draw_panel, length_scale, new_figure

MAX_GROUPS = 25
BINS = 10
MAX_OVERVIEW = 4


def label(metric: str) -> str:
    """A metric's name for people: 'settling_time_s' -> 'settling time' (the unit goes on the axis)."""
    from .analysis import SUFFIX_UNITS

    if ":" in metric:
        return metric
    for suffix, _ in SUFFIX_UNITS:
        if metric.endswith(suffix):
            metric = metric[: -len(suffix)]
            break
    return metric.replace("_", " ")


def outcome_of(result) -> str | None:
    """The analysis's outcome metric, where the runs define it (not every run of an analysis has one)."""
    outcome = result.analysis.get("outcome")
    summary = result.summary
    return outcome if outcome in summary and summary[outcome].notna().any() else None


def key_metrics(result) -> list[str]:
    """The overview's metrics: the outcome and the analysis's key metrics, else the first metrics."""
    summary = result.summary
    keys = [m for m in result.analysis.get("key_metrics", []) if m in summary and summary[m].notna().any()]
    return keys or result.metrics[:MAX_OVERVIEW]


def _groups(x: pd.Series) -> tuple[pd.Series, bool]:
    """Group key per run: the value itself, or the centre of its bin when there are many values."""
    values = x.dropna().unique()
    if len(values) <= MAX_GROUPS:
        return x, False
    edges = np.linspace(float(np.nanmin(x)), float(np.nanmax(x)), BINS + 1)
    index = np.clip(np.searchsorted(edges, x.to_numpy(dtype=float), side="right") - 1, 0, BINS - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return pd.Series(centres[index], index=x.index), True


def metric_stats(summary: pd.DataFrame, metric: str, parameter: str, outcome: bool = False) -> pd.DataFrame:
    """One row per value (or bin) of `parameter`: runs, and for an outcome the rate with its Wilson
    interval, else the mean, std, min and max over the completed runs."""
    from .stats import wilson_interval

    key, binned = _groups(summary[parameter])
    rows = []
    for value, group in summary.groupby(key, sort=True):
        row = {parameter: value, "runs": len(group)}
        if outcome:
            successes = int(np.nansum(group[metric].where(group.status == "ok", 0.0).fillna(0.0).to_numpy()
                                      if metric in group else 0))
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


def _unit(result, metric: str) -> str:
    from .analysis import unit_of_metric

    return unit_of_metric(metric, result.manifest.get("variable_units", {}))


def _by_variant(summary: pd.DataFrame):
    """(variant label, its rows) for each variant of the sweep, or one group for a plain sweep."""
    if "variant" in summary and summary["variant"].nunique() > 1:
        return [(str(v), group) for v, group in summary.groupby("variant", sort=False)]
    return [("", summary)]


def metric_panel(result, metric: str, parameter: str) -> Panel:
    """The panel of `metric` of a SweepResult against `parameter`, one curve per variant: the outcome
    as a rate with its Wilson band, any other metric as mean ± std with each run as a dot."""
    summary = result.summary
    outcome = metric == outcome_of(result)
    px, punit = length_scale(result.units.get(parameter, "1"), summary[parameter])
    panel = Panel(title=f"{label(metric)} against {parameter}")
    binned = False
    for variant, group in _by_variant(summary):
        stats = metric_stats(group, metric, parameter, outcome=outcome)
        binned = binned or stats.attrs.get("binned")
        x = stats[parameter].to_numpy(dtype=float) * px
        name = f"{variant}: " if variant else ""
        if outcome:
            panel.traces.append(Trace(x, low=stats.ci95_low.to_numpy(), high=stats.ci95_high.to_numpy(),
                                      label=f"{name}95 % Wilson interval", style="band"))
            counts = None if variant else [f"{int(r.successes)}/{int(r.runs)}" for _, r in stats.iterrows()]
            panel.traces.append(Trace(x, stats.rate.to_numpy(), f"{name}{label(metric)} rate", style="points",
                                      labels=counts))
        else:
            my, yunit = length_scale(_unit(result, metric), summary.get(metric, pd.Series(dtype=float)))
            ok = group[group.status == "ok"]
            if metric in ok and not variant:
                panel.traces.append(Trace(ok[parameter].to_numpy(dtype=float) * px, ok[metric].to_numpy(dtype=float)
                                          * my, "runs", style="dots", color=GREY))
            panel.traces.append(Trace(x, stats["mean"].to_numpy() * my, f"{name}mean ± std", style="points",
                                      error=stats["std"].fillna(0).to_numpy() * my))
            panel.ylabel = f"{label(metric)} [{yunit}]"
    if outcome:
        panel.ylim = (-0.03, 1.12)
        panel.ylabel = f"{label(metric)} rate (successes / runs)"
    panel.xlabel = f"{parameter} [{punit}]{' (binned)' if binned else ''}"
    return panel


def plot_metric(result, metric: str, parameter: str, ax=None):
    """Draw `metric` of a SweepResult against `parameter` (:func:`metric_panel`) onto `ax` (a new Agg
    figure when None); returns the axes."""
    if ax is None:
        ax = new_figure(6.4, 4.2).add_subplot()
    return draw_panel(ax, metric_panel(result, metric, parameter))


def overview_chart(result, parameter: str) -> Chart:
    """The key metrics of a SweepResult against `parameter` in a 2 x 2 grid."""
    panels = [metric_panel(result, metric, parameter) for metric in key_metrics(result)[:MAX_OVERVIEW]]
    return Chart(panels, size=(10, 7), rows=2, columns=2, title=result.manifest.get("title") or "")


def overview(result, parameter: str, axes=None):
    """The key metrics of a SweepResult against `parameter` in a 2 x 2 grid (:func:`overview_chart`),
    onto `axes` when given; returns the figure."""
    return draw(overview_chart(result, parameter), axes)


def _fmt(value: float, unit: str, scale: tuple[float, str] | None = None) -> str:
    """`value` in `unit`, shown with `scale` (factor, unit) or one chosen for the value itself."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    factor, shown = scale or length_scale(unit, [value])
    return f"{value * factor:.4g} {shown}" if shown != "1" else f"{value:.4g}"


def variant_section(result) -> list[str]:
    """The variants side by side (cosim.stats.variant_table) as Markdown lines."""
    from .stats import variant_table

    outcome = outcome_of(result)
    metrics = [m for m in key_metrics(result) if m != outcome]
    present = list(dict.fromkeys(result.summary["variant"]))
    reference = next((v for v in result.variants if v in present), present[0])  # the spec's first variant
    table = variant_table(result.summary, metrics, outcome, reference=reference)
    head = ["variant", "runs", "failed"] + ([f"{outcome} % (95 % CI)"] if outcome else []) + metrics + [
        f"p {m} vs {reference}" for m in metrics]
    lines = [f"## Variants (paired by design point; p: Wilcoxon signed-rank against {reference})", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in table.iterrows():
        cells = [str(r.variant), str(r.runs), str(r.failed_runs)]
        if outcome:
            rate = r[f"{outcome}_rate"]
            cells.append("—" if not math.isfinite(rate) else f"{100 * rate:.1f} ({100 * r[f'{outcome}_ci95_low']:.1f}–"
                         f"{100 * r[f'{outcome}_ci95_high']:.1f})")
        cells += [_fmt(r[m], _unit(result, m)) for m in metrics]
        cells += ["—" if not math.isfinite(r[f"{m}_p_vs_{reference}"]) else f"{r[f'{m}_p_vs_{reference}']:.3g}"
                  for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def summary_text(result) -> str:
    """The Markdown summary of a sweep (a cosim.sweep.SweepResult)."""
    summary, manifest, units = result.summary, result.manifest, result.units
    outcome = outcome_of(result)
    counts = summary.status.value_counts().to_dict() if len(summary) else {}
    lines = [f"# Sweep report: {manifest.get('title') or result.folder.name}", ""]
    variants = f", {len(result.variants)} variants" if result.variants else ""
    lines.append(f"{len(summary)} of {result.total} runs in `{result.folder}` ("
                 + ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "error")) + f"); scenario "
                 f"`{manifest.get('scenario_file')}`, {manifest.get('kind')} design over "
                 f"{', '.join(result.parameters) or 'no parameter'} with {manifest.get('replicates')} replicate(s)"
                 f"{variants}.")
    if len(summary) < (result.total or 0):
        lines.append(f"**Incomplete**: {result.total - len(summary)} runs missing (resume the sweep).")
    lines.append("")
    if result.variants and len(summary):
        lines += variant_section(result)
    for parameter in result.parameters:
        unit = units.get(parameter, "1")
        factor, shown = length_scale(unit, summary[parameter])
        if outcome:
            stats = metric_stats(summary, outcome, parameter, outcome=True)
            lines += [f"## {label(outcome).capitalize()} rate against {parameter}", "",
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
        else:
            lines += [f"## Against {parameter}", ""]
        for metric in key_metrics(result):
            if metric == outcome or metric not in summary:
                continue
            m = metric_stats(summary, metric, parameter)
            unit_m = _unit(result, metric)
            if m["mean"].notna().any():
                best, worst = m.loc[m["mean"].idxmin()], m.loc[m["mean"].idxmax()]
                scale = length_scale(unit_m, summary[metric])
                lines.append(f"- {label(metric)}: mean {_fmt(m['mean'].min(), unit_m, scale)} at "
                             f"{best[parameter] * factor:.4g} {shown} to {_fmt(m['mean'].max(), unit_m, scale)} at "
                             f"{worst[parameter] * factor:.4g} {shown}")
        lines.append("")
    ok = summary[summary.status == "ok"]
    metrics = [m for m in result.metrics if m in ok]
    if metrics:
        lines += ["## Metrics over the completed runs", "", "| metric | mean | std | min | max |",
                  "|---|---|---|---|---|"]
        for metric in metrics:
            values = ok[metric].astype(float)
            values = values[np.isfinite(values)]
            unit = _unit(result, metric)
            scale = length_scale(unit, values)
            lines.append(f"| {metric} | " + " | ".join(_fmt(v, unit, scale) for v in (
                values.mean(), values.std(), values.min(), values.max())) + " |")
        lines.append("")
    bad = summary[summary.status != "ok"]
    if len(bad):
        lines += [f"## Runs that failed ({len(bad)})", ""]
        for _, row in bad.head(20).iterrows():
            params = ", ".join(f"{p} = {row[p]:.6g}" if isinstance(row[p], float) else f"{p} = {row[p]}"
                               for p in result.parameters)
            variant = f"variant {row.variant}; " if "variant" in row and row.variant else ""
            first = row.error.splitlines()[0] if row.error else ""
            lines.append(f"- `{row.run_id}` ({row.status}; {variant}{params}; replicate {row.replicate}): {first}")
        if len(bad) > 20:
            lines.append(f"- … and {len(bad) - 20} more (summary.csv)")
        lines.append("")
    wall = summary.wall_time_s.astype(float)
    if len(wall):
        lines.append(f"Wall time per run: mean {wall.mean():.2f} s, max {wall.max():.2f} s; "
                     f"{summary.worker.nunique()} worker process(es).")
    return "\n".join(lines) + "\n"


def _file_name(metric: str) -> str:
    return metric.replace(":", "-")


def report(folder: str | Path, output: str | Path | None = None, metrics: list[str] | None = None):
    """Write the figures and report.md of a sweep folder; returns (text, files)."""
    from .sweep import SweepResult

    result = SweepResult(folder)
    out = Path(output) if output is not None else result.folder / "report"
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary
    outcome = outcome_of(result)
    files = []
    if len(summary):
        chosen = metrics or ([outcome] if outcome else []) + [m for m in result.metrics if m != outcome]
        for parameter in result.parameters:
            for metric in chosen:
                if metric != outcome and metric not in summary:
                    continue
                ax = plot_metric(result, metric, parameter)
                path = out / f"{_file_name(metric)}__{parameter}.png"
                ax.figure.savefig(path, dpi=110)
                files.append(path)
            fig = overview(result, parameter)
            path = out / f"overview__{parameter}.png"
            fig.savefig(path, dpi=110)
            files.append(path)
    text = summary_text(result)
    (out / "report.md").write_text(text)
    files.append(out / "report.md")
    return text, files


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of `cosim report` (also `python -m cosim.report`)."""
    p.add_argument("folder", metavar="FOLDER", help="a run folder (cosim run), a sweep folder (cosim sweep) or a "
                   "folder an installed application claims")
    p.add_argument("-o", "--output", help="the HTML page to write (a name ending in .html), or a folder for the page "
                   "and a sweep's figures and report.md (default FOLDER/report.html and FOLDER/report/)")
    p.add_argument("--open", action="store_true", help="open the page in the web browser once it is written")
    p.add_argument("--metrics", help="of a sweep: comma-separated metrics to plot as PNGs (default: all)")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print a sweep's summary")


def command(args) -> int:
    """Exit 2, with a message and no traceback, for a folder that is none cosim can report on."""
    import webbrowser

    from .html_report import PAGE_FILE, ReportError, SweepPage, page_kind_of, write_page
    from .results import ResultFileError
    from .sweep import SweepError

    folder = Path(args.folder)
    out = Path(args.output) if args.output else None
    page_file = out if out is not None and out.suffix == ".html" else (out / PAGE_FILE if out is not None else None)
    try:
        if isinstance(page_kind_of(folder), SweepPage):  # the PNGs and report.md stay, for print
            text, files = report(folder, out if page_file != out else None,
                                 args.metrics.split(",") if args.metrics else None)
            if not args.quiet:
                print(text)
            print(f"wrote {len(files) - 1} figures and {files[-1]}")
        path = write_page(folder, page_file)
    except (ReportError, SweepError, ResultFileError) as exc:
        print(f"cosim report: {exc}", file=sys.stderr)
        return 2
    except (OSError, json.JSONDecodeError) as exc:  # a folder's file unreadable or cut short
        print(f"cosim report: cannot read {folder}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    if args.open:
        webbrowser.open(path.resolve().as_uri())
        print(f"opened {path} in the web browser")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.report", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
