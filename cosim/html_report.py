"""`cosim report FOLDER`: one self-contained, interactive HTML page of a run folder, a sweep folder, or
a folder an installed application claims (:func:`register_page`).

Self-contained: plotly.js is embedded once in the page (not once per figure), no MathJax, no web
font, no stylesheet, script or image from anywhere else, so the page works offline and from an
e-mail attachment. The figures are the same :class:`cosim.plots.Chart` objects the PNGs are drawn
from, drawn by plotly; a trace longer than :data:`cosim.plots.MAX_BROWSER_POINTS` reaches the
browser as its min/max envelope, which the page says under the figure.

| page | what it shows |
|---|---|
| run | status (and the error), the analysis's figures against time, the metrics, the scenario, provenance (metadata.json) |
| sweep | each metric against each swept parameter (cosim.report), the summary table, the failed runs, the spec and scenario, provenance (manifest.json) |
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from .applications import Registry, load_applications
from .plots import MAX_BROWSER_POINTS, Chart, to_plotly

PAGE_FILE = "report.html"
PAGES = Registry("kind")  # name -> PageKind subclass; applications register theirs (a comparison, ...)
register_page = PAGES.register
MAX_TABLE_ROWS = 2000  # rows of a summary table on the page (summary.csv has them all)

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.5em auto; max-width: 1250px;
       padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
.status { display: inline-block; padding: 0.15em 0.6em; border-radius: 0.3em; font-weight: bold; color: white; }
.status-ok { background: #2a8a3a; } .status-failed, .status-error { background: #c0392b; }
.status-interrupted { background: #d68910; }
pre { background: #f5f5f5; padding: 0.7em; overflow-x: auto; font-size: 0.85em; max-height: 32em; }
pre.error { background: #fdecea; border-left: 4px solid #c0392b; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ddd; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } table.sortable th { cursor: pointer; } table.sortable th:hover { background: #e2e2e2; }
td.number { text-align: right; font-variant-numeric: tabular-nums; }
.scroll { max-height: 36em; overflow: auto; }
/* a fixed number of columns: a figure is drawn as it is parsed, at the width its cell has then */
.figures { display: grid; grid-template-columns: repeat(2, minmax(0, 1fr)); gap: 1em; }
@media (max-width: 1000px) { .figures { grid-template-columns: minmax(0, 1fr); } }
figure { margin: 0; border: 1px solid #e4e4e4; padding: 0.3em; } figcaption { font-size: 0.8em; color: #555; }
.note { font-size: 0.8em; color: #8a5a00; }
"""

# a click on a column's head sorts the table by it (numbers as numbers), a second click reverses
SORT_SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  table.querySelectorAll("th").forEach(function (th, column) {
    th.addEventListener("click", function () {
      var body = table.tBodies[0], rows = Array.from(body.rows), up = th.dataset.order !== "up";
      var key = function (row) { var t = row.cells[column].dataset.value ?? row.cells[column].textContent;
                                 var n = parseFloat(t); return isNaN(n) ? t : n; };
      rows.sort(function (a, b) { var x = key(a), y = key(b);
        var c = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === "number" ? -1 : 1);
        return up ? c : -c; });
      th.dataset.order = up ? "up" : "down";
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
});
"""


class ReportError(ValueError):
    """The folder is none that a page can be made of (said with what was expected)."""


def text(value) -> str:
    return html.escape(str(value))


def number(value) -> str:
    """A value for a table cell: numbers with 6 significant digits, NaN and None as a dash."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, (float, np.floating)):
        return f"{value:.6g}"
    return str(value)


class Page:
    """An HTML page being assembled, part after part; :meth:`html` gives the whole document."""

    def __init__(self, title: str, kind: str, max_points: int = MAX_BROWSER_POINTS):
        self.title, self.kind, self.max_points = title, kind, max_points
        self.parts: list[str] = []
        self.figures = 0  # plotly figures on the page
        self.reduced = 0  # traces reduced to their envelope

    def add(self, markup: str) -> None:
        self.parts.append(markup)

    def heading(self, content: str, level: int = 2) -> None:
        self.add(f"<h{level}>{text(content)}</h{level}>")

    def paragraph(self, content: str, css: str = "") -> None:
        self.add(f'<p class="{css}">{text(content)}</p>' if css else f"<p>{text(content)}</p>")

    def status(self, status: str, error: str | None = None) -> None:
        self.add(f'<p>status <span class="status status-{text(status)}" id="status">{text(status)}</span></p>')
        if error:
            self.code(error, css="error")

    def code(self, content: str, css: str = "") -> None:
        self.add(f'<pre class="{css}">{text(content)}</pre>')

    def items(self, entries) -> None:
        self.add("<ul>" + "".join(f"<li>{text(e)}</li>" for e in entries) + "</ul>")

    def table(self, frame: pd.DataFrame, sortable: bool = True, css_id: str = "") -> None:
        """A table of `frame`'s columns (escaped; numbers right-aligned, sortable by clicking a head)."""
        shown = frame.head(MAX_TABLE_ROWS)
        head = "".join(f"<th>{text(c)}</th>" for c in shown.columns)
        rows = []
        for values in shown.itertuples(index=False):
            cells = []
            for value in values:
                numeric = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
                sort_key = f' data-value="{float(value)!r}"' if numeric and math.isfinite(float(value)) else ""
                cells.append(f'<td class="number"{sort_key}>{text(number(value))}</td>' if numeric
                             else f"<td>{text(number(value))}</td>")
            rows.append("<tr>" + "".join(cells) + "</tr>")
        attributes = (f' id="{css_id}"' if css_id else "") + (' class="sortable"' if sortable else "")
        self.add(f'<div class="scroll"><table{attributes}><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}'
                 "</tbody></table></div>")
        if len(frame) > MAX_TABLE_ROWS:
            self.paragraph(f"The first {MAX_TABLE_ROWS} of {len(frame)} rows.", css="note")

    def pairs(self, entries: dict, css_id: str = "") -> None:
        """A two-column table: name, value (dicts and lists as JSON)."""
        values = [v if isinstance(v, (str, int, float)) or v is None else json.dumps(v, default=str)
                  for v in entries.values()]
        self.table(pd.DataFrame({"": list(entries), "value": values}), sortable=False, css_id=css_id)

    def charts(self, charts: dict, captions: dict | None = None) -> None:
        """The charts (name -> Chart) as interactive plotly figures in a grid."""
        self.add('<div class="figures">')
        for name, chart in charts.items():
            self.chart(chart, (captions or {}).get(name, name))
        self.add("</div>")

    def chart(self, chart: Chart, caption: str = "") -> None:
        import plotly.io

        fig, notes = to_plotly(chart, self.max_points)
        self.figures += 1
        self.reduced += len(notes)
        div = plotly.io.to_html(fig, full_html=False, include_plotlyjs=False, include_mathjax=False,
                                div_id=f"figure-{self.figures}", config={"displaylogo": False, "responsive": True})
        notes_markup = "".join(f'<p class="note reduced">{text(n)}</p>' for n in notes)
        self.add(f"<figure>{div}<figcaption>{text(caption)}</figcaption>{notes_markup}</figure>")

    def html(self) -> str:
        import plotly.offline

        # plotly.js once, in the head, before every figure's call of Plotly.newPlot
        return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                f'<meta name="viewport" content="width=device-width, initial-scale=1">'
                f"<title>{text(self.title)}</title><style>{STYLE}</style>"
                f'<script type="text/javascript">{plotly.offline.get_plotlyjs()}</script></head>\n'
                f'<body data-kind="{text(self.kind)}" data-figures="{self.figures}">\n'
                f"<h1>{text(self.title)}</h1>\n" + "\n".join(self.parts)
                + f'\n<p class="note">{self.figures} interactive figure(s); drag to zoom, double-click to reset.</p>'
                f"\n<script>{SORT_SCRIPT}</script>\n</body></html>\n")


class PageKind:
    """A kind of folder a page is made of: `claims(folder)` says whether the folder is one, `fill`
    assembles its page. `expected` says what such a folder holds (for the message of a folder that
    is none)."""

    kind = "folder"
    expected = ""

    @staticmethod
    def claims(folder: Path) -> bool:
        raise NotImplementedError

    def title(self, folder: Path) -> str:
        return folder.name

    def fill(self, page: Page, folder: Path) -> None:
        raise NotImplementedError


def page_kind_of(folder: Path) -> PageKind:
    """The kind of page a folder makes; the applications' kinds are asked first (registered last)."""
    load_applications()
    if not folder.is_dir():
        raise ReportError(f"no such folder: {folder}")
    kinds = list(PAGES.values())[::-1]
    for kind in kinds:
        if kind.claims(folder):
            return kind()
    raise ReportError(f"{folder} is not a folder cosim can report on: expected "
                      + "; or ".join(f"{k.kind} folder ({k.expected})" for k in kinds[::-1]))


def write_page(folder: str | Path, output: str | Path | None = None, max_points: int = MAX_BROWSER_POINTS) -> Path:
    """Write the HTML page of a run, sweep or application folder to `output` (default
    FOLDER/report.html); returns its path. ReportError for a folder that is none of them."""
    folder = Path(folder)
    kind = page_kind_of(folder)
    page = Page(kind.title(folder), kind.kind, max_points)
    kind.fill(page, folder)
    path = Path(output) if output is not None else folder / PAGE_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page.html(), encoding="utf-8")
    return path


# ---- run folders ----------------------------------------------------------------------------------------


@register_page("run")
class RunPage(PageKind):
    expected = "metadata.json and result.parquet or result.csv, written by cosim run"

    @staticmethod
    def claims(folder: Path) -> bool:
        from .results import FRAME_FILES, METADATA_FILE

        return (folder / METADATA_FILE).is_file() and any((folder / f).is_file() for f in FRAME_FILES.values())

    def title(self, folder: Path) -> str:
        from .results import read_metadata

        return f"Run: {read_metadata(folder).get('title') or folder.name}"

    def fill(self, page: Page, folder: Path) -> None:
        from .analysis import unit_of_metric
        from .results import read_run

        result = read_run(folder)
        meta = result.metadata
        page.paragraph(f"Run folder {folder.resolve()}")
        page.status(result.status, result.error)
        if result.end:
            page.paragraph(f"Ended early by {result.end.get('component')}: {result.end.get('message')}")
        page.paragraph(f"{result.simulated_time:.6g} s simulated in {len(result.frame)} rows; wall time "
                       f"{result.wall_time:.3f} s.")
        if result.warnings:
            page.heading("Warnings")
            page.items(result.warnings)
        page.heading("Signals against time")
        page.charts(result.charts())
        page.heading("Metrics")
        metrics = result.metrics
        page.table(pd.DataFrame({"metric": list(metrics), "value": list(metrics.values()),
                                 "unit": [unit_of_metric(m, result.units) for m in metrics]}), css_id="metrics")
        if result.fired_events:
            page.heading("Events that fired")
            page.table(pd.DataFrame(result.fired_events).astype(str), sortable=False)
        page.heading("Scenario")
        page.paragraph(f"{meta.get('scenario_file') or 'given as data'}; overrides "
                       f"{json.dumps(meta.get('overrides') or {})}")
        page.code(meta.get("scenario_text") or "(not recorded)", css="scenario")
        page.heading("Provenance")
        page.pairs({"scenario hash (sha256 of the text and the overrides)": meta.get("scenario_hash"),
                    "analysis": meta.get("analysis"), "kernel": meta.get("kernel"),
                    "wall time [s]": meta.get("wall_time_s"), "simulated time [s]": meta.get("simulated_time_s"),
                    "rows": meta.get("rows"), "notes": meta.get("notes")}, css_id="provenance")
        fmus = meta.get("fmus") or {}
        if fmus:
            page.table(pd.DataFrame([{"component": name, "path": f.get("path"), "sha256": f.get("sha256")}
                                     for name, f in fmus.items()]), sortable=False)
        page.pairs(meta.get("versions") or {})


# ---- sweep folders --------------------------------------------------------------------------------------


def failed_runs(page: Page, summary: pd.DataFrame, parameters: list[str], heading: str = "Failed runs") -> None:
    """The runs of a sweep summary that did not end ok, each with its parameters and whole error."""
    bad = summary[summary.status != "ok"]
    page.heading(f"{heading} ({len(bad)})")
    if not len(bad):
        page.paragraph("None: every run ended ok.")
    for _, row in bad.head(50).iterrows():
        values = ", ".join(f"{p} = {number(row[p])}" for p in parameters if p in row)
        variant = f"variant {row.variant}; " if "variant" in row and row.variant else ""
        page.add(f'<p class="failed-run"><code>{text(row.run_id)}</code> ({text(row.status)}; {text(variant)}'
                 f"{text(values)}; replicate {text(row.replicate)})</p>")
        page.code(row.error or "(no error recorded)", css="error")
    if len(bad) > 50:
        page.paragraph(f"… and {len(bad) - 50} more (summary.csv).", css="note")


def scenario_section(page: Page, manifest: dict) -> None:
    """The sweep's spec as written and its scenario file as it is now."""
    page.heading("Scenario and spec")
    scenario = manifest.get("scenario_file")
    page.paragraph(f"Spec {manifest.get('spec_file') or '(given as data)'}:")
    spec = manifest.get("spec_text") or ""
    try:  # a spec given as data was recorded as one line of JSON
        spec = json.dumps(json.loads(spec), indent=2)
    except ValueError:
        pass
    page.code(spec or "(not recorded)", css="spec")
    path = Path(scenario) if scenario else None
    if manifest.get("scenario_text"):
        page.paragraph(f"Scenario {scenario}, as the runs got it:")
        page.code(manifest["scenario_text"], css="scenario")
    elif path is not None and path.is_file():  # a folder of an earlier cosim, which kept only the hash
        page.paragraph(f"Scenario {path}, as the file reads now (the sweep recorded its hash, under Provenance):")
        page.code(path.read_text(), css="scenario")
    else:
        page.paragraph(f"Scenario {scenario}: the file is no longer there.", css="note")


def sweep_provenance(page: Page, manifest: dict, summary: pd.DataFrame) -> None:
    from .results import package_versions

    page.heading("Provenance")
    wall = summary.wall_time_s.astype(float) if "wall_time_s" in summary else pd.Series(dtype=float)
    page.pairs({"scenario hash": manifest.get("scenario_hash"), "spec fingerprint": manifest.get("fingerprint"),
                "design": manifest.get("kind"), "replicates": manifest.get("replicates"),
                "seed": manifest.get("seed"), "seed parameter": manifest.get("seed_parameter"),
                "analysis": manifest.get("analysis"), "runs (design)": manifest.get("runs"),
                "workers": int(summary.worker.nunique()) if "worker" in summary else None,
                "wall time per run, mean / max [s]": f"{wall.mean():.3f} / {wall.max():.3f}" if len(wall) else None},
               css_id="provenance")
    if manifest.get("package_versions"):
        page.paragraph("Package versions of the machine that ran the sweep:")
        page.pairs(manifest["package_versions"])
    else:  # a folder of an earlier cosim
        page.paragraph("Package versions of the machine that wrote this page (the sweep recorded none):")
        page.pairs(package_versions())


def summary_table(page: Page, summary: pd.DataFrame) -> None:
    """The summary, one row per run, sortable; errors cut to their first line (whole under Failed runs)."""
    shown = summary.drop(columns=[c for c in ("frame_file",) if c in summary])
    shown = shown.assign(error=shown.error.map(lambda e: e.splitlines()[0][:120] if e else ""))
    page.table(shown, css_id="summary")


@register_page("sweep")
class SweepPage(PageKind):
    expected = "sweep.json, written by cosim sweep"

    @staticmethod
    def claims(folder: Path) -> bool:
        from .sweep.store import MANIFEST_FILE

        return (folder / MANIFEST_FILE).is_file()

    def title(self, folder: Path) -> str:
        from .sweep import SweepResult

        return f"Sweep: {SweepResult(folder).manifest.get('title') or folder.name}"

    def fill(self, page: Page, folder: Path) -> None:
        from .report import metric_panel, outcome_of
        from .sweep import SweepResult

        result = SweepResult(folder)
        summary, manifest = result.summary, result.manifest
        counts = summary.status.value_counts().to_dict() if len(summary) else {}
        page.paragraph(f"Sweep folder {folder.resolve()}: {len(summary)} of {result.total} runs ("
                       + ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "error"))
                       + f"), {manifest.get('kind')} design over {', '.join(result.parameters) or 'no parameter'}"
                       + (f", {len(result.variants)} variants" if result.variants else "") + ".")
        page.status("ok" if len(summary) and (summary.status == "ok").all() else "failed" if len(summary) else "error")
        outcome = outcome_of(result)
        # a metric no run has a number of (e.g. a time of an event that never came) has nothing to draw
        drawn = [m for m in result.metrics if m != outcome and np.isfinite(summary[m].astype(float)).any()]
        metrics = ([outcome] if outcome else []) + drawn
        for parameter in result.parameters if len(summary) else []:
            page.heading(f"Against {parameter}")
            page.charts({f"{metric}__{parameter}": Chart([metric_panel(result, metric, parameter)], size=(6.4, 4.2))
                         for metric in metrics})
        undrawn = [m for m in result.metrics if m != outcome and m not in drawn]
        if undrawn:
            page.paragraph(f"Not drawn, no run has a value of: {', '.join(undrawn)}.", css="note")
        page.heading("Summary")
        summary_table(page, summary)
        failed_runs(page, summary, result.parameters)
        scenario_section(page, manifest)
        sweep_provenance(page, manifest, summary)
