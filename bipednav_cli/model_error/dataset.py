"""The model-error dataset: step pairs simulated over the whole input range, resumable.

Design. n samples x_i = low + u_i (high - low), u_i the first n points of a scrambled Halton
sequence in [0, 1)^6 (`scipy.stats.qmc`, scrambled from the seed's "model_error_design"
stream): space-filling for any n, with no power-of-two restriction.

Chunks. The samples are cut into chunks of `chunk_samples` consecutive rows; chunk j is
simulated with its own seed s_j = the j-th child of the seed's "simulator" SeedSequence, so a
chunk's result depends on (seed, j, its samples) only, never on which worker ran it or when.
The chunk size is part of the dataset's config (it is not derived from the number of workers),
so the dataset is the same for any `jobs`; with a deterministic backend (the point mass) it
does not depend on the chunk size either.

Measurement. Each sample starts from the saved steady gait (apex `SHARED_APEX`), walks the two
commanded steps and reports the lateral deviation Delta y at apex L + 1 (positive to the robot's
left, `sim.protocol`). The model-error GP learns |Delta y|; the paper signs it by the stance foot
at that apex, +|Delta y| for the left foot and -|Delta y| for the right (`signed_by_foot`), and
the dataset keeps all three beside each other.

Resumption. Chunks run on a process pool (spawn context) and each finished chunk is written
atomically to `work_dir/chunk-NNNNN.csv` beside `work_dir/config.json`, the dataset's config. A
rerun with the same config skips the chunks on disk; a different config is an error.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import multiprocessing
import os
import shutil
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np
from scipy.stats import qmc

from ..config import to_dict
from ..errors import ConfigError, OutputError
from ..outputs import atomic_file, write_json_atomic
from ..process_pool import ignore_interrupts, interrupts_ignored, stop_pool
from ..seeding import rng, seed_sequence
from ..sim.protocol import signed_by_foot
from ..sim.step_pair import MEASURED_STEP, step_pair_case
from .ranges import FEATURE_COLUMNS, FeatureRanges
from .samplers import SAMPLERS, make_sampler

MIN_SAMPLES = 10
"""The fewest samples a dataset may have (a fifth is held out; the GP needs the rest)."""

FORMAT_VERSION = 1
"""Version of the chunk files and config record; part of the resumption check."""

COLUMNS = ("sample", "chunk", *FEATURE_COLUMNS, "lateral_deviation_m", "abs_lateral_deviation_m",
           "stance_foot", "signed_lateral_deviation_m", "fell")
"""The dataset CSV's columns: sample index, chunk, the six features, Delta y (robot-left
positive), |Delta y| (the GP's target), the stance foot at the measured apex, the paper's signed
form s |Delta y| (s = +1 left stance, -1 right) and whether the robot fell (then NaN)."""


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """What a model-error dataset is made of; equal configs give equal datasets."""

    samples: int = 2000
    """Number of step pairs simulated."""
    seed: int = 0
    """Run seed: the design and the simulator seeds derive from it."""
    backend: str = "mujoco"
    """Step-pair sampler (`samplers.SAMPLERS`)."""
    ranges: FeatureRanges = dataclasses.field(default_factory=FeatureRanges)
    """The input range the design fills."""
    chunk_samples: int = 50
    """Samples per chunk: the unit of parallel work and of resumption."""

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < MIN_SAMPLES:
            raise ConfigError(f"samples must be an integer of at least {MIN_SAMPLES}, got {self.samples}")
        if self.seed < 0:
            raise ConfigError(f"seed must be non-negative, got {self.seed}")
        if self.chunk_samples < 1:
            raise ConfigError(f"chunk_samples must be at least 1, got {self.chunk_samples}")
        SAMPLERS.get(self.backend)

    @property
    def chunks(self) -> int:
        """Number of chunks, ceil(samples / chunk_samples)."""
        return -(-self.samples // self.chunk_samples)

    def record(self) -> dict[str, Any]:
        """The config as JSON-ready dicts, ranges by feature name, with the format version."""
        out = to_dict(self)
        out["ranges"] = self.ranges.as_mapping()
        out["format_version"] = FORMAT_VERSION
        return out


class Dataset(NamedTuple):
    """A simulated model-error dataset."""

    features: np.ndarray
    """(n, 6) inputs (d_c, dtheta_c, dz_c, d_n, dtheta_n, dz_n) in m, rad, m, m, rad, m."""
    deviation_m: np.ndarray
    """(n,) Delta y at the measured apex, positive to the robot's left; NaN where it fell."""
    fell: np.ndarray
    """(n,) bool: the robot fell before the measured apex."""
    stance_foot: str
    """The stance foot at the measured apex ('left' or 'right'), the same for every sample."""
    config: DatasetConfig
    """What the dataset was made from."""

    @property
    def abs_deviation_m(self) -> np.ndarray:
        """(n,) |Delta y|, the model-error GP's target."""
        return np.abs(self.deviation_m)

    @property
    def signed_deviation_m(self) -> np.ndarray:
        """(n,) the paper's convention s |Delta y|, s = +1 for left stance and -1 for right."""
        return signed_by_foot(self.abs_deviation_m, [self.stance_foot] * len(self.fell))

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: walked to the measured apex with a finite deviation."""
        return ~self.fell & np.isfinite(self.deviation_m)


class DatasetProgress(NamedTuple):
    """A progress event of `generate_dataset`, sent after each chunk (and once at the start)."""

    completed_samples: int
    total_samples: int
    completed_chunks: int
    total_chunks: int
    resumed_chunks: int
    """Chunks found on disk from an earlier run (not simulated again)."""


def design(config: DatasetConfig) -> np.ndarray:
    """The (samples, 6) space-filling design: scrambled Halton points scaled to the ranges."""
    sampler = qmc.Halton(d=6, scramble=True, rng=rng(config.seed, "model_error_design"))
    return config.ranges.scale(sampler.random(config.samples))


def chunk_seed(seed: int, chunk: int) -> int:
    """s_j: the first word of child j of the run's "simulator" SeedSequence."""
    parent = seed_sequence(seed, "simulator")
    child = np.random.SeedSequence(parent.entropy, spawn_key=parent.spawn_key + (chunk,),
                                   pool_size=parent.pool_size)
    return int(child.generate_state(1)[0])


def measured_stance_foot() -> str:
    """The stance foot at the measured apex L + 1 of every step-pair plan."""
    return step_pair_case(np.array([0.3, 0.0, 0.0, 0.3, 0.0, 0.0])).plan.foot[MEASURED_STEP + 1]


def _format_float(value: float) -> str:
    return repr(float(value)) if np.isfinite(value) else "nan"


def _chunk_rows(config: DatasetConfig, chunk: int, x: np.ndarray, dy: np.ndarray, fell: np.ndarray,
                foot: str) -> str:
    start = chunk * config.chunk_samples
    sign = 1.0 if foot == "left" else -1.0
    lines = []
    for i in range(len(x)):
        magnitude = abs(float(dy[i]))
        fields = [str(start + i), str(chunk), *(_format_float(v) for v in x[i]), _format_float(dy[i]),
                  _format_float(magnitude), foot, _format_float(sign * magnitude), str(int(bool(fell[i])))]
        lines.append(",".join(fields))
    return "".join(line + "\n" for line in lines)


def _parse_rows(text: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    rows = [line.split(",") for line in text.splitlines() if line and not line.startswith("sample")]
    if any(len(r) != len(COLUMNS) for r in rows):
        raise ValueError("a row does not have the dataset's columns")
    index = np.array([int(r[0]) for r in rows], dtype=np.int64)
    x = np.array([[float(v) for v in r[2:8]] for r in rows], dtype=np.float64).reshape(-1, 6)
    dy = np.array([float(r[8]) for r in rows], dtype=np.float64)
    fell = np.array([r[12] == "1" for r in rows], dtype=bool)
    return index, x, dy, fell, [r[10] for r in rows]


def _chunk_path(work_dir: Path, chunk: int) -> Path:
    return work_dir / f"chunk-{chunk:05d}.csv"


def check_resumable(config: DatasetConfig, work_dir: Path) -> None:
    """Raise ConfigError if `work_dir` holds chunks of a different dataset config."""
    record_path = Path(work_dir) / "config.json"
    if not record_path.exists():
        return
    try:
        found = json.loads(record_path.read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{record_path} is unreadable; remove {work_dir} to start afresh") from None
    expected = config.record()
    if found != expected:
        diff = next((k for k in expected if found.get(k) != expected[k]), "format")
        raise ConfigError(
            f"{work_dir} holds a partial dataset of another config ({diff}: {found.get(diff)!r} there, "
            f"{expected.get(diff)!r} asked); use another --out or remove {work_dir}")


def _done_chunks(config: DatasetConfig, work_dir: Path, x: np.ndarray) -> dict[int, str]:
    done: dict[int, str] = {}
    for chunk in range(config.chunks):
        path = _chunk_path(work_dir, chunk)
        if not path.exists():
            continue
        text = path.read_text()
        lo, hi = chunk * config.chunk_samples, min((chunk + 1) * config.chunk_samples, config.samples)
        try:
            index, xs, _, _, _ = _parse_rows(text)
        except ValueError:
            raise ConfigError(f"{path} is not a chunk of this dataset; remove {work_dir} to start afresh") from None
        if not (np.array_equal(index, np.arange(lo, hi)) and np.array_equal(xs, x[lo:hi])):
            raise ConfigError(f"{path} is not a chunk of this dataset; remove {work_dir} to start afresh")
        done[chunk] = text
    return done


# A worker process builds (or unpickles) its sampler once, in the pool's initializer, because a
# full-order simulator is costly to build and need not be picklable when named by its backend.
_WORKER: dict[str, Any] = {}


def _init_worker(sampler_spec: Any) -> None:
    ignore_interrupts()
    _WORKER["sampler"] = make_sampler(sampler_spec) if isinstance(sampler_spec, str) else sampler_spec


def _simulate(sampler: Any, chunk: int, samples: np.ndarray, seed: int) -> tuple[int, np.ndarray, np.ndarray]:
    result = sampler.step_pair_deviations(samples, seed=seed)
    dy = np.asarray(result.deviation_m, dtype=np.float64).reshape(-1)
    fell = np.asarray(result.fell, dtype=bool).reshape(-1) | ~np.isfinite(dy)
    if dy.shape != (len(samples),) or fell.shape != (len(samples),):
        raise ValueError(f"the sampler returned {dy.shape} deviations for {len(samples)} samples")
    return chunk, np.where(fell, np.nan, dy), fell


def _simulate_in_worker(chunk: int, samples: np.ndarray, seed: int) -> tuple[int, np.ndarray, np.ndarray]:
    return _simulate(_WORKER["sampler"], chunk, samples, seed)


def generate_dataset(config: DatasetConfig, work_dir: Path, *, jobs: int | None = None, sampler: Any = None,
                     on_progress: Callable[[DatasetProgress], None] | None = None) -> Dataset:
    """Simulate the dataset of `config`, resuming from the chunks in `work_dir` (module docstring).

    `jobs` worker processes (default os.cpu_count(); 1 runs in this process) simulate the missing
    chunks; `sampler` overrides the backend's (`samplers.make_sampler(config.backend)`) with any
    object that has `step_pair_deviations` (picklable when jobs > 1). `on_progress` is called
    with a `DatasetProgress` at the start and after each chunk is on disk; if it raises, the
    chunks already written stay for the next run."""
    work_dir = Path(work_dir)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ConfigError(f"jobs must be at least 1, got {jobs}")
    x = design(config)
    check_resumable(config, work_dir)
    done = _done_chunks(config, work_dir, x) if work_dir.exists() else {}
    if not work_dir.exists():
        try:
            work_dir.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"cannot write to {work_dir}: {exc.strerror or exc}") from None
    write_json_atomic(work_dir / "config.json", config.record())
    foot = measured_stance_foot()
    todo = [c for c in range(config.chunks) if c not in done]
    size = config.chunk_samples
    bounds = {c: (c * size, min((c + 1) * size, config.samples)) for c in range(config.chunks)}
    progress = [sum(hi - lo for c, (lo, hi) in bounds.items() if c in done), len(done)]

    def report() -> None:
        if on_progress is not None:
            on_progress(DatasetProgress(progress[0], config.samples, progress[1], config.chunks, len(done)))

    def finish(chunk: int, dy: np.ndarray, fell: np.ndarray) -> None:
        lo, hi = bounds[chunk]
        text = _chunk_rows(config, chunk, x[lo:hi], dy, fell, foot)
        with atomic_file(_chunk_path(work_dir, chunk)) as tmp:
            tmp.write_text(text)
        done[chunk] = text
        progress[0] += hi - lo
        progress[1] += 1
        report()

    report()
    spec = config.backend if sampler is None else sampler
    # Built here even when workers build their own, so a backend that cannot start fails once,
    # with its message, before any worker does.
    local = make_sampler(spec) if isinstance(spec, str) and todo else spec
    if todo and not callable(getattr(local, "step_pair_deviations", None)):
        raise ConfigError(f"backend {config.backend!r} has no step_pair_deviations(samples, *, seed)")
    if todo and (jobs == 1 or len(todo) == 1):
        for chunk in todo:
            lo, hi = bounds[chunk]
            finish(*_simulate(local, chunk, x[lo:hi], chunk_seed(config.seed, chunk)))
    elif todo:
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=context,
                                                    initializer=_init_worker, initargs=(spec,)) as pool:
            with interrupts_ignored():  # the workers it starts begin with SIGINT ignored
                futures = [pool.submit(_simulate_in_worker, c, x[bounds[c][0]:bounds[c][1]],
                                       chunk_seed(config.seed, c)) for c in todo]
            try:
                for future in concurrent.futures.as_completed(futures):
                    finish(*future.result())
            except BaseException:
                stop_pool(pool)
                raise
    return _assemble(config, done, foot)


def _assemble(config: DatasetConfig, done: dict[int, str], foot: str) -> Dataset:
    _, x, dy, fell, _ = _parse_rows("".join(done[c] for c in range(config.chunks)))
    return Dataset(x, dy, fell, foot, config)


def dataset_csv(dataset: Dataset) -> str:
    """The dataset as CSV text: a header of `COLUMNS`, then one row per sample in order."""
    size = dataset.config.chunk_samples
    parts = [",".join(COLUMNS) + "\n"]
    for chunk in range(dataset.config.chunks):
        lo, hi = chunk * size, min((chunk + 1) * size, dataset.config.samples)
        parts.append(_chunk_rows(dataset.config, chunk, dataset.features[lo:hi], dataset.deviation_m[lo:hi],
                                 dataset.fell[lo:hi], dataset.stance_foot))
    return "".join(parts)


def read_dataset_csv(path: Path, config: DatasetConfig) -> Dataset:
    """A dataset CSV written by `dataset_csv` for `config` (its rows must match the design)."""
    path = Path(path)
    try:
        text = path.read_text()
        index, x, dy, fell, feet = _parse_rows(text)
    except (OSError, ValueError):
        raise ConfigError(f"{path} is not a model-error dataset") from None
    if not (np.array_equal(index, np.arange(config.samples)) and np.array_equal(x, design(config))):
        raise ConfigError(f"{path} does not hold the dataset of this config")
    return Dataset(x, dy, fell, feet[0] if feet else measured_stance_foot(), config)


def remove_work_dir(work_dir: Path) -> None:
    """Delete the chunk folder once the dataset is saved."""
    shutil.rmtree(work_dir, ignore_errors=True)
