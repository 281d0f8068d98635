"""How runs ended: success rates with Wilson intervals and the failure table per kernel and terrain.

The Wilson score interval of k successes in n runs at confidence c (z = Phi^-1((1 + c) / 2)):

    centre = (p + z^2 / (2n)) / (1 + z^2 / n),   half = z sqrt(p (1 - p) / n + z^2 / (4 n^2)) / (1 + z^2 / n),

p = k / n. Unlike p -+ z sqrt(p (1 - p) / n) it stays inside [0, 1] and is not empty at k = 0
or k = n, which is where a small sweep's rates often are.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from ..records import OUTCOMES, UNSAFE_OUTCOMES

CONFIDENCE = 0.95


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """(low, high) of the Wilson score interval for k successes in n trials (low = 0 at k = 0,
    high = 1 at k = n, and low <= k / n <= high); NaN for n = 0."""
    from scipy import stats

    if n <= 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # exact at the ends (k = 0: low = 0; k = n: high = 1), where rounding would leave 1e-17
    low = 0.0 if k <= 0 else min(p, max(0.0, centre - half))
    high = 1.0 if k >= n else max(p, min(1.0, centre + half))
    return low, high


def outcome_of(row: pd.Series) -> str:
    """A run's outcome category; rows from before the categories existed count as reached or
    other (raised runs as error)."""
    value = row.get("outcome")
    if isinstance(value, str) and value in OUTCOMES:
        return value
    if bool(row.get("reached_goal")):
        return "reached"
    return "error" if str(row.get("reason") or "").startswith("error:") else "other"


def outcome_table(runs: pd.DataFrame, kernels: list[str]) -> pd.DataFrame:
    """One row per (kernel, terrain or "overall"): runs, a count per outcome category, `unsafe`
    (the ends in `UNSAFE_OUTCOMES`) and `safe_stops` (every other failure)."""
    runs = runs.assign(_outcome=[outcome_of(r) for _, r in runs.iterrows()]) if len(runs) else \
        runs.assign(_outcome=pd.Series(dtype=str))
    out: list[dict[str, Any]] = []
    for kernel in kernels:
        sub = runs[runs["kernel"] == kernel]
        for terrain in list(dict.fromkeys(runs["terrain"])) + ["overall"]:
            part = sub if terrain == "overall" else sub[sub["terrain"] == terrain]
            counts = part["_outcome"].value_counts()
            row: dict[str, Any] = {"kernel": kernel, "terrain": terrain, "runs": int(len(part))}
            row.update({name: int(counts.get(name, 0)) for name in OUTCOMES})
            row["unsafe"] = sum(row[name] for name in UNSAFE_OUTCOMES)
            row["safe_stops"] = row["runs"] - row["reached"] - row["unsafe"]
            out.append(row)
    return pd.DataFrame(out)


def failure_grid(table: pd.DataFrame, label) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the failure table: per kernel and terrain, the unsafe ends, the safe
    stops, and each failure category that occurred anywhere (`label(kernel)` names a kernel)."""
    seen = [name for name in OUTCOMES if name != "reached" and table[name].sum() > 0]
    header = ["kernel", "terrain", "runs", "unsafe", "safe stops", *seen]
    body = [[label(r["kernel"]), r["terrain"], str(r["runs"]), str(r["unsafe"]), str(r["safe_stops"]),
             *(str(r[name]) for name in seen)] for _, r in table.iterrows()]
    return header, body


def outcome_legend() -> str:
    """One line naming each category."""
    return "; ".join(f"{name}: {text}" for name, text in OUTCOMES.items() if name != "reached")
