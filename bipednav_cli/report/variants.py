"""A sweep with `--vary` axes: the runs split by their varied values, and the compact table of
success and unsafe ends against the value, per kernel."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pandas as pd

from .outcomes import outcome_of, wilson_interval


def variant_values(runs: pd.DataFrame) -> list[str]:
    """The distinct `varied` labels in run order; [] for a sweep without `--vary`."""
    if "varied" not in runs:
        return []
    labels = [v for v in dict.fromkeys(runs["varied"].fillna("").astype(str)) if v]
    return labels


def runs_with(runs: pd.DataFrame, label: str) -> pd.DataFrame:
    """The runs whose varied values are `label`."""
    return runs[runs["varied"].fillna("").astype(str) == label]


def compact_grid(runs: pd.DataFrame, kernels: list[str],
                 label: Callable[[str], str]) -> tuple[list[str], list[list[str]]]:
    """Per kernel (rows) and varied value (columns): reached / runs with the success rate's 95 %
    Wilson interval, the unsafe ends, and the mean steps and seconds of the runs that reached."""
    values = variant_values(runs)
    header = ["kernel", *values]
    body = []
    for kernel in kernels:
        line = [label(kernel)]
        for value in values:
            part = runs_with(runs, value)
            part = part[part["kernel"] == kernel]
            n = int(len(part))
            if not n:
                line.append("-")
                continue
            reached = part[part["reached_goal"].astype(bool)]
            k = int(len(reached))
            low, high = wilson_interval(k, n)
            unsafe = sum(outcome_of(r).startswith("unsafe") for _, r in part.iterrows())
            steps = float(np.nanmean(pd.to_numeric(reached["steps"], errors="coerce"))) if k else math.nan
            secs = float(np.nanmean(pd.to_numeric(reached["total_time_s"], errors="coerce"))) if k else math.nan
            cost = f"; {steps:.0f} steps, {secs:.0f} s" if k else ""
            line.append(f"{k}/{n} [{100 * low:.0f}, {100 * high:.0f} %], {unsafe} unsafe{cost}")
        body.append(line)
    return header, body
