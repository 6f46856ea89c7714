"""The HTML page of a comparison folder (`cosim compare`), which `cosim report FOLDER` writes: the
Table 2 of the trials, the controllers' force tracking on the nominal cable, each controller's
metrics there, the failed runs with their errors, the scenario and provenance. Registered with the
engine's pages (:mod:`cosim.html_report`), which know nothing of comparisons."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..html_report import PageKind, failed_runs, register_page, scenario_section, sweep_provenance
from .study import COMPARISON_FILES, TABLE_METRICS, open_comparison


@register_page("comparison")
class ComparisonPage(PageKind):
    expected = "trials/ and nominal/ sweep folders and table.csv, written by cosim compare"

    @staticmethod
    def claims(folder: Path) -> bool:
        from ..sweep.store import MANIFEST_FILE

        trials, nominal, table = (folder / name for name in COMPARISON_FILES)
        return (trials / MANIFEST_FILE).is_file() and (nominal / MANIFEST_FILE).is_file() and table.is_file()

    def title(self, folder: Path) -> str:
        from ..sweep import open_sweep

        return f"Comparison: {open_sweep(folder / 'trials').manifest.get('title') or folder.name}"

    def fill(self, page, folder: Path) -> None:
        from ..analysis import unit_of_metric

        comparison = open_comparison(folder)
        runs, nominal = comparison.runs, comparison.nominal.summary
        every = pd.concat([runs, nominal])
        page.paragraph(f"Comparison folder {folder.resolve()}: {len(comparison.table)} controllers on "
                       f"{runs.point.nunique() if len(runs) else 0} cables ({len(runs)} trial runs, "
                       f"{(runs.status != 'ok').sum()} failed) and on the nominal cable ({len(nominal)} runs).")
        page.status("ok" if len(every) and (every.status == "ok").all() else "failed")
        page.heading("Table 2: every controller over the cables")
        page.paragraph("Accuracy: successes / attempts with its 95 % Wilson interval; the other metrics are means "
                       "over the completed runs; p: two-sided Wilcoxon signed-rank test of the force RMSE, paired by "
                       "cable, against the RLS-impedance controller (cosim/wirestripper/study.py).")
        page.table(comparison.table, css_id="table2")
        page.heading("Force tracking on the nominal cable")
        try:
            page.charts(comparison.charts())
        except Exception as exc:  # e.g. the scenario file moved away: the page is still worth having
            page.paragraph(f"No figures: the scenario's signals could not be read ({exc}).", css="note")
        page.heading("Each controller's metrics on the nominal cable")
        metrics = [m for m in comparison.nominal.metrics if m in nominal]
        metrics = [m for m in TABLE_METRICS if m in metrics] + [m for m in metrics if m not in TABLE_METRICS]
        by_controller = nominal.set_index("variant")[metrics].T
        by_controller.insert(0, "unit", [unit_of_metric(m) for m in metrics])
        page.table(by_controller.reset_index(names="metric"), css_id="nominal-metrics")
        parameters = comparison.trials.parameters
        failed_runs(page, runs, parameters, "Failed trial runs")
        failed_runs(page, nominal, [], "Failed nominal runs")
        scenario_section(page, comparison.trials.manifest)
        sweep_provenance(page, comparison.trials.manifest, every)
