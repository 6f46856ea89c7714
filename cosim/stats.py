"""Statistics of sweeps and comparisons, from scipy: Wilson intervals of success rates
(``scipy.stats.binomtest(...).proportion_ci``) and paired Wilcoxon signed-rank tests of a metric
between variants run on the same design points."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a proportion successes/n (nan, nan for n = 0)."""
    from scipy.stats import binomtest

    if n == 0:
        return (math.nan, math.nan)
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def paired_wilcoxon(a, b) -> float:
    """Two-sided p-value of the Wilcoxon signed-rank test of paired samples a and b (nan when fewer
    than two pairs or every difference is zero)."""
    from scipy.stats import wilcoxon

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    if len(a) < 2 or not np.any(a != b):
        return math.nan
    return float(wilcoxon(a, b).pvalue)


def variant_table(summary: pd.DataFrame, metrics: list[str], outcome: str | None = None,
                  reference: str | None = None, pair_on: tuple[str, ...] = ("point", "replicate")) -> pd.DataFrame:
    """One row per variant of a sweep with variants: runs, failed runs, the outcome's rate with its
    95 % Wilson interval (a run that failed counts as no success), the mean of each metric over the
    runs that completed, and for each metric the paired Wilcoxon p-value against the `reference`
    variant (default: the first), paired by `pair_on` (the design point and its replicate: the runs
    that share everything but the variant)."""
    variants = list(dict.fromkeys(summary["variant"]))
    reference = reference if reference is not None else (variants[0] if variants else None)
    pair_on = [column for column in pair_on if column in summary]
    ref_rows = summary[summary.variant == reference].set_index(pair_on) if reference is not None else None
    rows = []
    for variant in variants:
        group = summary[summary.variant == variant]
        row = {"variant": variant, "runs": len(group), "failed_runs": int((group.status != "ok").sum())}
        if outcome is not None:
            if outcome in group and group[outcome].notna().any():
                ok = group[outcome].where(group.status == "ok", 0.0).fillna(0.0)
                successes = int(ok.sum())
                lo, hi = wilson_interval(successes, len(group))
                row.update({f"{outcome}_rate": successes / len(group), f"{outcome}_ci95_low": lo,
                            f"{outcome}_ci95_high": hi})
            else:
                row.update({f"{outcome}_rate": math.nan, f"{outcome}_ci95_low": math.nan,
                            f"{outcome}_ci95_high": math.nan})
        completed = group[group.status == "ok"]
        for metric in metrics:
            values = completed[metric].astype(float) if metric in completed else pd.Series(dtype=float)
            row[metric] = float(values.mean()) if len(values) else math.nan
            p = math.nan
            if variant != reference and ref_rows is not None and metric in group:
                paired = group.set_index(pair_on)[[metric]].join(
                    ref_rows[[metric]].rename(columns={metric: f"{metric}_reference"}), how="inner")
                p = paired_wilcoxon(paired[f"{metric}_reference"], paired[metric])
            row[f"{metric}_p_vs_{reference}"] = p
        rows.append(row)
    return pd.DataFrame(rows)
