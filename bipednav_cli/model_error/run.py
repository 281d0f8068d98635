"""`train_model_error`: simulate the dataset, fit the GP, write the outputs, in one call.

Out folder layout:
    dataset.partial/   chunk files and the dataset config while the dataset is being made
                       (kept after an interruption, removed once the outputs are written);
    dataset.csv        one row per sample (`dataset.COLUMNS`);
    model.npz          the arrays of `model.ModelErrorGP`;
    model.json         formula, hyperparameters, metrics, config, seed, provenance.
The three outputs appear together (`outputs.staged_dir`). A rerun into a folder that holds a
dataset of another config (from either a finished or an interrupted run) is an error; with the
same config it resumes (or, once finished, refits the saved dataset).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

from ..errors import ConfigError
from ..provenance import provenance
from ..outputs import check_writable, staged_dir
from .dataset import (Dataset, DatasetConfig, DatasetProgress, check_resumable, dataset_csv,
                      generate_dataset, read_dataset_csv, remove_work_dir)
from .fit import FitConfig, fit_model_error
from .model import ModelErrorGP

WORK_DIR_NAME = "dataset.partial"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The dataset and the fit of one `train-model-error` run."""

    dataset: DatasetConfig = dataclasses.field(default_factory=DatasetConfig)
    fit: FitConfig = dataclasses.field(default_factory=FitConfig)


class TrainEvent(NamedTuple):
    """Progress of `train_model_error`: stage 'simulate' (samples), then 'fit' (0 or 1 of 1)."""

    stage: str
    completed: int
    total: int
    resumed: int
    """Samples found on disk from an earlier run (stage 'simulate')."""


class TrainResult(NamedTuple):
    """What `train_model_error` returns."""

    model: ModelErrorGP
    dataset: Dataset
    metrics: dict[str, float]
    paths: tuple[Path, ...]
    dataset_s: float
    """Wall seconds spent simulating (zero for chunks resumed from disk)."""
    fit_s: float
    resumed_chunks: int


def _saved_dataset_config(out_dir: Path) -> dict[str, Any] | None:
    path = out_dir / "model.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text()).get("dataset")
    except (OSError, ValueError):
        raise ConfigError(f"{path} is unreadable; use another --out or remove it") from None


def check_out_dir(config: TrainConfig, out_dir: Path) -> None:
    """Raise OutputError if `out_dir` cannot be written, ConfigError if it holds (finished or
    partial) a dataset of another config."""
    out_dir = Path(out_dir)
    check_writable(out_dir)
    expected = config.dataset.record()
    saved = _saved_dataset_config(out_dir)
    if saved is not None and saved != expected:
        diff = next((k for k in expected if saved.get(k) != expected[k]), "format")
        raise ConfigError(f"{out_dir} holds a model-error dataset of another config ({diff}: {saved.get(diff)!r} "
                          f"there, {expected.get(diff)!r} asked); use another --out or remove it")
    check_resumable(config.dataset, out_dir / WORK_DIR_NAME)


def train_model_error(config: TrainConfig, out_dir: Path, *, jobs: int | None = None, sampler: Any = None,
                      on_event: Callable[[TrainEvent], None] | None = None) -> TrainResult:
    """Make (or resume) the dataset of `config.dataset` in `out_dir`, fit the GP and write
    dataset.csv, model.npz and model.json (module docstring). `jobs` and `sampler` are those of
    `dataset.generate_dataset`; `on_event` receives a `TrainEvent` per chunk and per stage."""
    out_dir = Path(out_dir)
    check_out_dir(config, out_dir)
    work_dir = out_dir / WORK_DIR_NAME
    saved = _saved_dataset_config(out_dir)

    def relay(p: DatasetProgress) -> None:
        if on_event is not None:
            resumed = min(p.resumed_chunks * config.dataset.chunk_samples, p.total_samples)
            on_event(TrainEvent("simulate", p.completed_samples, p.total_samples, resumed))

    t0 = time.perf_counter()
    resumed_chunks = 0
    if saved is not None and (out_dir / "dataset.csv").exists() and not work_dir.exists():
        dataset = read_dataset_csv(out_dir / "dataset.csv", config.dataset)
        resumed_chunks = config.dataset.chunks
        relay(DatasetProgress(config.dataset.samples, config.dataset.samples, resumed_chunks,
                              config.dataset.chunks, resumed_chunks))
    else:
        seen: list[DatasetProgress] = []

        def track(p: DatasetProgress) -> None:
            seen.append(p)
            relay(p)

        dataset = generate_dataset(config.dataset, work_dir, jobs=jobs, sampler=sampler, on_progress=track)
        resumed_chunks = seen[0].resumed_chunks if seen else 0
    dataset_s = time.perf_counter() - t0

    if on_event is not None:
        on_event(TrainEvent("fit", 0, 1, 0))
    outcome = fit_model_error(dataset, config.fit)
    if on_event is not None:
        on_event(TrainEvent("fit", 1, 1, 0))
    dc = config.dataset
    metadata = {
        **outcome.model.metadata,
        "backend": dc.backend, "seed": dc.seed, "samples": dc.samples,
        "ranges": dc.ranges.as_mapping(),
        "dataset": dc.record(),
        "timings": {"dataset_s": dataset_s, "fit_s": outcome.fit_s},
        "resumed_chunks": resumed_chunks,
        "provenance": provenance(),
    }
    model = dataclasses.replace(outcome.model, metadata=metadata)
    with staged_dir(out_dir) as stage:
        (stage / "dataset.csv").write_text(dataset_csv(dataset))
        model.save(stage)
    remove_work_dir(work_dir)
    paths = tuple(out_dir / name for name in ("dataset.csv", "model.npz", "model.json"))
    return TrainResult(model, dataset, outcome.metrics, paths, dataset_s, outcome.fit_s, resumed_chunks)
