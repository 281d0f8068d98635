"""The benchmark sweep's definition: episodes over kernels x terrains x seeds, validated and named.

`Sweep` checks a `SweepSpec` (what `bipednav benchmark` was asked), merges the base episode
config, loads the terrains and names every job: run id `<kernel>__<terrain>__seed<k>`, plus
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
from pathlib import Path
from typing import Any

from ..config import given_keys, merge, refuse_ineffective, to_dict
from ..errors import ConfigError
from ..terrain import Terrain, load_named
from .sweep_scheduler import PAPER_SCHEDULE, PROTOCOLS, REQUIRED_SUCCESSES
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


class Sweep:
    """A validated sweep: the base config, the loaded terrains and the job naming.

    Cadence levels: the schedule under an adaptive protocol, else the one configured
    `retrain_every`; r = min(REQUIRED_SUCCESSES, seeds) runs must reach the goal at a level."""

    def __init__(self, spec: SweepSpec) -> None:
        from ..gp.kernels import KERNELS
        from .episode import EpisodeConfig
        from .navigation import ineffective_rules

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
        refuse_ineffective(given_keys(config_file, list(spec.overrides)), ineffective_rules(self.base_config))
        self.terrains: dict[str, Terrain] = {name: load_named(name, rescale=spec.rescale_elevation)
                                             for name in spec.terrains}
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
            "config": to_dict(self.base_config.resolved()),
        }

    def job(self, kernel: str, terrain: str, seed: int, level: int) -> RunJob:
        """The job of `kernel` on `terrain` with `seed` at cadence level `level`."""
        cadence = self.cadences[level]
        run_id = f"{kernel}__{terrain}__seed{seed}" + (f"__r{cadence}" if self.protocol.adaptive else "")
        config = dataclasses.replace(self.base_config, gp=dataclasses.replace(self.base_config.gp, kernel=kernel),
                                     retrain_every=cadence)
        return RunJob(run_id, kernel, terrain, seed, cadence, level, config, self.terrains[terrain])

    def candidate_jobs(self) -> list[RunJob]:
        """Every job the sweep may run, in job order (kernel, terrain, level, seed)."""
        return [self.job(k, t, s, lv) for k in self.spec.kernels for t in self.spec.terrains
                for lv in range(len(self.cadences)) for s in range(self.spec.seeds)]


def _terrain_hash(terrain: Terrain) -> str:
    return hashlib.sha256(terrain.elevation_m.tobytes()).hexdigest()[:16]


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
