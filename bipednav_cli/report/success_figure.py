"""The figure of how a sweep's runs ended: per terrain and kernel, the success rate with its 95 %
Wilson interval (bars, `outcomes.wilson_interval`) and the unsafe ends (red marks, a count on
the right-hand axis). It draws the numbers of `table.success_table` and
`outcomes.outcome_table`, the tables' own, never recomputed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .outcomes import outcome_table
from .table import SweepRecords, kernel_label, kernels_of, success_table


def success_figure(records: SweepRecords, out_path: Path) -> Path:
    """Draw the success rates and unsafe ends of `records` into `out_path` (PNG, matplotlib Agg).

    Bar height: k / n, the runs that reached the goal over the runs of (kernel, terrain); error
    bar: the Wilson interval; mark: the count of unsafe ends (stepped on untraversable ground or
    fell)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    success = success_table(records)
    kernels = kernels_of(records.runs)
    outcomes = outcome_table(records.runs, kernels).set_index(["kernel", "terrain"])
    terrains = [t for t in dict.fromkeys(success["terrain"])]
    fig = Figure(figsize=(max(6.0, 1.3 * len(terrains) + 2.0), 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    unsafe_ax = ax.twinx()
    width = 0.8 / max(1, len(kernels))
    x = np.arange(len(terrains))
    most_unsafe = 0
    for i, kernel in enumerate(kernels):
        part = success[success["kernel"] == kernel].set_index("terrain").reindex(terrains)
        rate = part["success_rate"].to_numpy(np.float64)
        low = np.clip(np.nan_to_num(rate - part["rate_low"].to_numpy(np.float64)), 0.0, None)
        high = np.clip(np.nan_to_num(part["rate_high"].to_numpy(np.float64) - rate), 0.0, None)
        offset = x - 0.4 + width * (i + 0.5)
        ax.bar(offset, np.nan_to_num(rate), width * 0.9, yerr=[low, high], capsize=2, label=kernel_label(kernel))
        unsafe = [int(outcomes.loc[(kernel, t), "unsafe"]) if (kernel, t) in outcomes.index else 0 for t in terrains]
        most_unsafe = max(most_unsafe, *unsafe)
        unsafe_ax.plot(offset, unsafe, linestyle="none", marker="v", color="red", markersize=6)
    ax.set_xticks(x, terrains)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("reached the goal (share, 95 % Wilson)")
    unsafe_ax.set_ylim(0, max(1, most_unsafe) * 1.2)
    unsafe_ax.set_ylabel("unsafe ends (red marks, runs)", color="red")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(f"How the runs ended: {len(records.runs)} runs", fontsize=10)
    fig.tight_layout()
    out_path = Path(out_path)
    fig.savefig(out_path, format="png", dpi=100)
    return out_path
