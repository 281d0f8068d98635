"""Which object measures the step-pair deviations for each simulator backend.

A sampler is anything with `step_pair_deviations(samples (n, 6), *, seed) -> StepPairResult`
(`sim.step_pair`). The full-order backend's simulator is its own sampler; the reduced-order
`pipm` backend's deviations come from the exact point mass of `sim.point_mass` (the pipm
simulator itself is driven by the model-error GP, so it cannot supply the GP's training data).
"""

from __future__ import annotations

from typing import Any, Callable

from ..registry import Registry
from ..sim.point_mass import PointMassSampler


def _mujoco_sampler() -> Any:
    from ..errors import ConfigError
    from ..sim import make_simulator

    try:
        return make_simulator("mujoco")
    except ImportError as exc:
        raise ConfigError(f"the mujoco backend is not available: {exc}") from None


SAMPLERS: Registry[Callable[[], Any]] = Registry("model-error backend")
SAMPLERS.register("pipm", PointMassSampler)
SAMPLERS.register("mujoco", _mujoco_sampler)


def make_sampler(backend: str) -> Any:
    """The step-pair sampler of backend `backend` (see `SAMPLERS`)."""
    return SAMPLERS.get(backend)()
