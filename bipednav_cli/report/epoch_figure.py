"""The paper's Fig. 9 from a sweep's per-epoch records: per kernel, against the planning epoch,
(a) the env error, (b) the env std, (c) the GP prediction time and (d) the training time.

Each curve is, at epoch e, the mean over the runs that have an epoch e of that epoch's value in
their `epochs.csv` (columns `env_error_mean_m`, `env_std_m`, `predict_time_s`, `fit_time_s`,
as `bipednav_cli.experiment.episode` writes them): y_bar(e) = (1 / |R_e|) sum_{r in R_e} y_r(e).
The runs are those of Table I (`table.table_runs`: reached the goal, at the cadence reached
under the paper protocol), pooled over terrains; with none of those, every run, and the title
says so. Values are read, never recomputed.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pandas as pd

from ..records import EPOCHS_CSV, RUNS_DIR
from .table import SweepRecords, kernel_label, kernels_of, table_runs

PANELS = (
    ("env_error_mean_m", "(a) env error, mean |mu - z| per cell [m]"),
    ("env_std_m", "(b) env std, mean sigma [m]"),
    ("predict_time_s", "(c) GP prediction time [s]"),
    ("fit_time_s", "(d) GP training time [s]"),
)
"""Fig. 9's panels: the epochs.csv column and its axis label."""


def epoch_frame(records: SweepRecords, runs: pd.DataFrame) -> pd.DataFrame:
    """Every epoch row of `runs` (their runs/<run_id>/epochs.csv), with `run_id` and `kernel`."""
    frames = []
    for run in runs.itertuples():
        if pd.isna(run.run_id):
            continue
        path = records.folder / RUNS_DIR / str(run.run_id) / EPOCHS_CSV
        if not path.is_file():
            continue
        try:
            frame = pd.read_csv(path)
        except (pd.errors.EmptyDataError, pd.errors.ParserError, OSError, UnicodeDecodeError):
            continue
        if frame.empty or "epoch" not in frame:
            continue
        frames.append(frame.assign(run_id=run.run_id, kernel=run.kernel))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def epoch_means(epochs: pd.DataFrame) -> pd.DataFrame:
    """Per (kernel, epoch): the mean of each panel's column over the runs, and the run count."""
    cols = [c for c, _ in PANELS if c in epochs]
    grouped = epochs.groupby(["kernel", "epoch"], sort=True)
    means = grouped[cols].mean(numeric_only=True)
    means["runs"] = grouped.size()
    return means.reset_index()


class Fig9Data(NamedTuple):
    """What Fig. 9 draws: the per-(kernel, epoch) means and a line saying over which runs."""

    means: pd.DataFrame
    caption: str


def fig9_data(records: SweepRecords) -> Fig9Data | None:
    """The means Fig. 9 plots (module docstring), or None if no run has epoch records."""
    runs = table_runs(records)
    which = "runs that reached the goal"
    if runs.empty:
        runs, which = records.runs, "all runs (none reached the goal)"
    epochs = epoch_frame(records, runs)
    if epochs.empty:
        return None
    terrains = ", ".join(dict.fromkeys(runs["terrain"].astype(str)))
    return Fig9Data(epoch_means(epochs), f"Fig. 9: mean over {which} ({len(runs)}; terrains {terrains})")


def epoch_figure(data: Fig9Data, out_path: Path) -> Path:
    """Draw Fig. 9 from `data` into `out_path` (PNG, matplotlib Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    means = data.means
    fig = Figure(figsize=(16, 4.0))
    FigureCanvasAgg(fig)
    for i, (column, label) in enumerate(PANELS):
        ax = fig.add_subplot(1, 4, i + 1)
        for kernel in kernels_of(means):
            part = means[means["kernel"] == kernel]
            if column in part:
                ax.plot(part["epoch"], part[column], marker="o", ms=3, lw=1.4, label=kernel_label(kernel))
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("planning epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend()
    fig.suptitle(data.caption, fontsize=11)
    fig.tight_layout()
    out_path = Path(out_path)
    fig.savefig(out_path, format="png", dpi=100)
    return out_path
