"""The benchmark sweep's definition: episodes over kernels x terrains x seeds, validated and named.

`Sweep` checks a `SweepSpec` (what `bipednav benchmark` was asked), merges the base episode
config, loads the terrains and names every job: run id `<kernel>__<terrain>__seed<k>` (a terrain
file by its stem, `run_label`), plus
`__r<cadence>` under an adaptive protocol. The other parts of a sweep:
- `sweep_scheduler`: the protocols (`fixed`, `paper`), the events and `run_sweep`, the loop
  that submits jobs to an executor and records each as it ends;
- `sweep_store`: the sweep folder (sweep.json, runs.csv, cadences.csv, runs/<run>/), its atomic
  writes and the bookkeeping of `--resume` (`open_sweep`);
- `sweep_worker`: one run on a worker (`execute_run`), its row and files as bytes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from pathlib import Path
from typing import Any

from ..config import given_keys, merge, refuse_ineffective, to_dict
from ..errors import ConfigError
from ..terrain import Terrain, load_named
from .sweep_scheduler import PAPER_SCHEDULE, PROTOCOLS, REQUIRED_SUCCESSES, SweepProtocol
from .sweep_worker import RunJob


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """The arguments of a sweep (what `bipednav benchmark` was asked)."""

    kernels: tuple[str, ...]
    terrains: tuple[str, ...]
    seeds: int = 3
    protocol: str = "fixed"
    schedule: tuple[int, ...] = PAPER_SCHEDULE
    overrides: tuple[str, ...] = ()
    config_file: str | None = None
    rescale_elevation: bool = False
    """Min-max array terrains onto the paper's 0 to 0.5 m (`terrain.load_named(rescale=True)`)."""
    vary: tuple[tuple[str, tuple[str, ...]], ...] = ()
    """Config axes: (dotted key, its values as `--set` text), every combination run in turn."""


MAX_RUNS = 100_000
"""The most runs (per cadence level) one sweep may hold: its manifest lists every one, and the
paper's study is 90."""


class Sweep:
    """A validated sweep: the base config, the loaded terrains and the job naming.

    Cadence levels: the schedule under an adaptive protocol, else the one configured
    `retrain_every`; r = min(REQUIRED_SUCCESSES, seeds) runs must reach the goal at a level."""

    def __init__(self, spec: SweepSpec) -> None:
        from ..gp.kernels import KERNELS
        from .episode import EpisodeConfig

        if spec.seeds < 1:
            raise ConfigError("--seeds must be at least 1")
        if not spec.kernels:
            raise ConfigError("no kernel to run")
        if not spec.terrains:
            raise ConfigError("no terrain to run")
        for k in spec.kernels:
            KERNELS.get(k)
        self.protocol = PROTOCOLS.get(spec.protocol)
        if self.protocol.adaptive and (not spec.schedule or any(int(c) < 1 for c in spec.schedule)):
            raise ConfigError("the paper protocol's schedule must be cadences of at least 1 step")
        self.spec = spec
        config_file = Path(spec.config_file) if spec.config_file else None
        self.base_config = merge(EpisodeConfig(), config_file, list(spec.overrides))
        refuse_ineffective(given_keys(config_file, list(spec.overrides)), sweep_rules(self.base_config, self.protocol))
        self.terrains: dict[str, Terrain] = {name: load_named(name, rescale=spec.rescale_elevation)
                                             for name in spec.terrains}
        labels = [run_label(name) for name in spec.terrains]
        twice = sorted({label for label in labels if labels.count(label) > 1})
        if twice:
            raise ConfigError(f"two terrains would share the run name {twice[0]!r} (a file's stem): rename one")
        values = math.prod(len(v) for _, v in spec.vary)
        runs = len(spec.kernels) * len(spec.terrains) * values * spec.seeds
        if runs > MAX_RUNS:
            raise ConfigError(f"{len(spec.kernels)} kernels x {len(spec.terrains)} terrains x {values} "
                              f"config values x {spec.seeds} seeds = {runs:,} runs, over the {MAX_RUNS:,} one "
                              "sweep may hold")
        self.variants = variants(spec.vary)
        self.variant_configs = [merge(self.base_config, None, [f"{k}={v}" for k, v in variant])
                                for variant in self.variants]
        self.required_successes = min(REQUIRED_SUCCESSES, spec.seeds)
        self.cadences: tuple[int, ...] = (tuple(int(c) for c in spec.schedule) if self.protocol.adaptive
                                          else (self.base_config.retrain_every,))

    def identity(self) -> dict[str, Any]:
        """The arguments that define the sweep's records: resuming needs exactly these."""
        return {
            "kernels": list(self.spec.kernels),
            "terrains": {name: _terrain_hash(t) for name, t in self.terrains.items()},
            "seeds": self.spec.seeds,
            "protocol": self.protocol.name,
            "cadences": list(self.cadences),
            "required_successes": self.required_successes,
            "overrides": list(self.spec.overrides),
            "vary": [[key, list(values)] for key, values in self.spec.vary],
            "config": to_dict(self.base_config.resolved()),
        }

    def job(self, kernel: str, terrain: str, seed: int, level: int, variant: int = 0) -> RunJob:
        """The job of `kernel` on `terrain` with `seed` at cadence level `level`, with the values
        of variant `variant` (an index into `variants`)."""
        cadence = self.cadences[level]
        values = self.variants[variant]
        run_id = (f"{kernel}__{run_label(terrain)}__seed{seed}" + "".join(f"__{k}={v}" for k, v in values)
                  + (f"__r{cadence}" if self.protocol.adaptive else ""))
        base = self.variant_configs[variant]
        config = dataclasses.replace(base, gp=dataclasses.replace(base.gp, kernel=kernel), retrain_every=cadence)
        return RunJob(run_id, kernel, terrain, seed, cadence, level, config, self.terrains[terrain],
                      variant_label(values))

    def candidate_jobs(self) -> list[RunJob]:
        """Every job the sweep may run, in job order (kernel, terrain, variant, level, seed)."""
        return [self.job(k, t, s, lv, v) for k in self.spec.kernels for t in self.spec.terrains
                for v in range(len(self.variants)) for lv in range(len(self.cadences)) for s in range(self.spec.seeds)]


def sweep_rules(config, protocol: SweepProtocol) -> dict[str, str]:
    """The episode's `ineffective_rules`, and the keys a sweep sets itself: the kernel (the
    `--kernel` axis) and, under an adaptive protocol, the cadence (its schedule's)."""
    from .episode import ineffective_rules

    rules = {**ineffective_rules(config), "gp.kernel": "in a benchmark: its kernels are the --kernel axis"}
    if protocol.adaptive:
        rules["retrain_every"] = f"under --protocol {protocol.name}: its schedule sets the cadence"
    return rules


UNVARIED = ("gp.kernel", "retrain_every")
"""Keys `--vary` refuses: the kernel is an axis of its own (`--kernel`), the cadence the protocol's."""


def parse_vary(items: list[str] | None) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """`--vary KEY=V1,V2,...` (repeatable) as ((key, (v1, v2, ...)), ...); a malformed one, a key
    given twice or a key of `UNVARIED` raises ConfigError."""
    out: dict[str, tuple[str, ...]] = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        key = key.strip()
        values = tuple(v.strip() for v in raw.split(",") if v.strip())
        if not sep or not key or not values:
            raise ConfigError(f"--vary {item!r} is not of the form KEY=V1,V2,...")
        if key in UNVARIED:
            raise ConfigError(f"--vary cannot vary {key} (use --kernel or --protocol)")
        if key in out:
            raise ConfigError(f"--vary {key} given twice")
        if len(set(values)) != len(values):
            raise ConfigError(f"--vary {key} repeats a value")
        out[key] = values
    return tuple(out.items())


def variants(vary: tuple[tuple[str, tuple[str, ...]], ...]) -> list[tuple[tuple[str, str], ...]]:
    """Every combination of the varied values, the first key slowest; [()] without `--vary`."""
    import itertools

    keys = [key for key, _ in vary]
    return [tuple(zip(keys, combo)) for combo in itertools.product(*(values for _, values in vary))]


def variant_label(values: tuple[tuple[str, str], ...]) -> str:
    """"key=value;key=value" (the runs.csv `varied` column); '' for none."""
    return ";".join(f"{k}={v}" for k, v in values)


def _terrain_hash(terrain: Terrain) -> str:
    return hashlib.sha256(terrain.elevation_m.tobytes()).hexdigest()[:16]


def run_label(terrain: str) -> str:
    """A terrain's part of a run id: its name, or a file's stem (a path: it holds a separator or
    ends in a suffix)."""
    path = Path(terrain)
    return path.stem if "/" in terrain or os.sep in terrain or path.suffix else terrain


def sweep_terrains(names: list[str] | None) -> tuple[str, ...]:
    """The terrain names of `--terrain`: none -> the embedded ones; "all" -> every named terrain."""
    from ..terrain.registry import EMBEDDED_TERRAINS, available

    if not names:
        return tuple(EMBEDDED_TERRAINS)
    if "all" in names:
        return tuple(available())
    return tuple(dict.fromkeys(names))


def sweep_kernels(names: list[str] | None) -> tuple[str, ...]:
    """The kernels of `--kernel`: none or "all" -> every registered kernel, in registry order."""
    from ..gp.kernels import KERNELS

    if not names or "all" in names:
        return tuple(KERNELS.names())
    for name in names:
        KERNELS.get(name)
    return tuple(dict.fromkeys(names))
