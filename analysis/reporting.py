"""Small helpers for the markdown reports (no extra dependencies)."""
from __future__ import annotations

import numpy as np
import pandas as pd


def cov_pct(values) -> float:
    """Coefficient of variation as the paper uses it: sample standard deviation over the mean, %."""
    v = np.asarray(values, float)
    return float(100.0 * np.std(v, ddof=1) / abs(np.mean(v)))


def rank_correlation(x, y) -> float:
    """Spearman's rank correlation of two sequences (+1: y rises with x throughout)."""
    return float(pd.Series(np.asarray(x, float)).corr(pd.Series(np.asarray(y, float)), method="spearman"))


def markdown_table(df: pd.DataFrame, digits: int = 3) -> str:
    """A pipe table of a DataFrame, index first."""
    def cell(v):
        if isinstance(v, float):
            return f"{v:.{digits}g}" if abs(v) < 1e-3 or abs(v) >= 1e4 else f"{round(v, digits)}"
        return str(v)
    head = [df.index.name or ""] + [str(c) for c in df.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for idx, row in df.iterrows():
        lines.append("| " + " | ".join([str(idx)] + [cell(v) for v in row.tolist()]) + " |")
    return "\n".join(lines)
