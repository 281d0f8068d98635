"""The simulator backends, what each can do, and the one check of options against them.

`SIMULATORS` maps a backend name to its `SimulatorSpec`: the factory
`make(model_error=None, **options) -> Simulator` and the backend's capabilities. `pipm`
(reduced order, `pipm_backend`) is the one backend the model-error GP perturbs; `mujoco` (full
order, `sim.mujoco`, imported only when made) is the one that records a video, and its
deviations come from its own physics. Every rule of the form "option X needs backend Y" is read
from these specs (`check_backend_options`), never restated by the callers.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Literal

from ..errors import ConfigError
from ..registry import Registry
from .pipm_backend import PipmConfig, PipmSimulator
from .protocol import Simulator

Capability = Literal["records_video", "uses_model_error", "walks_backward"]
"""The boolean fields of `SimulatorSpec` that `capable_backends` can select on."""


@dataclasses.dataclass(frozen=True)
class SimulatorSpec:
    """One simulator backend: how to make it and what it can do."""

    name: str
    """The backend's name in `SIMULATORS` (and on the command line)."""
    make: Callable[..., Simulator]
    """make(model_error=None, **options): a new simulator; `model_error` is ignored by a
    backend that does not use one."""
    records_video: bool
    """The backend takes a `video` option (a .gif or .mp4 path) and records its walks."""
    uses_model_error: bool
    """The model-error GP perturbs the backend's walk (otherwise its deviations are its own)."""
    walks_backward: bool
    """The backend walks a plan backward from the robot's own apex: a plan whose headings are the
    robot's turned by pi (and its feet's names swapped) is the same walk, seen from behind. The
    navigation loop's retrace recovery needs it."""
    description: str
    """One line for help texts and listings."""


def _make_pipm(model_error=None, **options) -> PipmSimulator:
    return PipmSimulator(model_error, PipmConfig(**options) if options else None)


def _make_mujoco(model_error=None, **options) -> Any:
    # Imported here so that asking for the pipm backend never loads the MuJoCo package.
    from .mujoco import MujocoSimulator

    return MujocoSimulator(**options)


SIMULATORS: Registry[SimulatorSpec] = Registry("simulator backend")
SIMULATORS.register("pipm", SimulatorSpec(
    "pipm", _make_pipm, records_video=False, uses_model_error=True, walks_backward=True,
    description="reduced order: the PIPM walks the plan, perturbed by the model-error GP"))
SIMULATORS.register("mujoco", SimulatorSpec(
    "mujoco", _make_mujoco, records_video=True, uses_model_error=False, walks_backward=True,
    description="full order: a prismatic-leg biped in MuJoCo tracks the plan"))


def make_simulator(name: str, model_error=None, **options) -> Simulator:
    """The backend `name` (see `SIMULATORS`): SIMULATORS.get(name).make(model_error, **options);
    `model_error` feeds the deviation of a backend with `uses_model_error`."""
    return SIMULATORS.get(name).make(model_error, **options)


def capable_backends(capability: Capability) -> tuple[str, ...]:
    """Names of the backends whose spec has `capability` true, in registration order."""
    return tuple(name for name in SIMULATORS if getattr(SIMULATORS.get(name), capability))


def check_backend_options(backend: str, *, video: Path | None = None, model_error: str | None = None) -> None:
    """Raise a one-line `BipednavError` unless backend `backend` takes these options.

    An unknown backend is a `RegistryError` listing the valid names; a `video` for a backend
    without `records_video`, or a `model_error` for one without `uses_model_error`, is a
    `ConfigError` naming the backends that can; a video path of an unsupported format is the
    `ConfigError` of `sim.mujoco.video.check_video_path`. Whether the model-error GP named by
    `model_error` loads is `model_error.load_predictor`'s question, not this one's."""
    spec = SIMULATORS.get(backend)
    if model_error is not None and not spec.uses_model_error:
        raise ConfigError(f"the {backend} backend uses no model-error GP "
                          f"(only {' and '.join(capable_backends('uses_model_error'))})")
    if video is not None:
        if not spec.records_video:
            raise ConfigError(f"only the {' or '.join(capable_backends('records_video'))} backend "
                              f"records a video, not {backend}")
        from .mujoco.video import check_video_path

        check_video_path(Path(video))
