"""Reading a saved model-error GP back, from whatever a user names: the shipped model, no model,
or a model folder / model.npz / model.json (NumPy only).

`load_predictor(spec)` is the one place a model-error spec becomes a predictor: a name in
`SHIPPED_MODELS` is a shipped model (`shipped_model`; "default" is the full-order MuJoCo biped's,
as in the paper, and "pipm" the exact point mass's), "zero" predicts no deviation
(`locomotion.features.ZeroModelError`) and anything else is a path (`load_model`). A path that does not exist, or a file that is not a
model `ModelErrorGP.save` wrote, is a one-line `ConfigError` that names the path as given.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..locomotion.features import ModelErrorPredictor, ZeroModelError
from .falls import FALL_ARRAY_SHAPES, FallModel
from .model import ARRAY_NAMES, MODEL_FORMAT, OUTPUT_MAPS, SCALAR_NAMES, ModelErrorGP

_FEATURE_VECTORS = ("input_mean", "input_scale", "input_low", "input_high", "lengthscale")
"""The arrays with one entry per feature, shape (6,)."""

_DAMAGED = (OSError, EOFError, zipfile.BadZipFile, zlib.error)
"""What reading a truncated or overwritten archive raises."""


def _not_a_model(shown: str, reason: str) -> ConfigError:
    return ConfigError(f"{shown} is not a bipednav model-error model ({reason})")


def _files(path: Path, shown: str) -> tuple[Path, Path]:
    """(model.npz, model.json) of a model folder, or of a .npz or .json file and its twin
    beside it with the same stem."""
    if path.is_dir():
        npz, js = path / "model.npz", path / "model.json"
        if not npz.is_file():
            raise _not_a_model(shown, "the folder has no model.npz")
        return npz, js
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return path, path.with_suffix(".json")
    if suffix == ".json":
        npz = path.with_suffix(".npz")
        if not npz.is_file():
            raise _not_a_model(shown, f"no {npz.name} beside it")
        return npz, path
    raise _not_a_model(shown, "expected a model folder, a .npz or a .json file")


def _check_shapes(arrays: dict[str, np.ndarray], shown: str) -> None:
    # A model whose arrays do not fit together would fail only at the first prediction, mid-run.
    m = arrays["basis"].shape[0] if arrays["basis"].ndim == 2 else -1
    expected = {name: (6,) for name in _FEATURE_VECTORS}
    expected |= {"basis": (m, 6), "weights": (m,), "variance_matrix": (m, m)}
    expected |= {name: () for name in SCALAR_NAMES}
    expected |= {name: shape for name, shape in FALL_ARRAY_SHAPES.items() if name in arrays}
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            want = "(m, 6)" if name == "basis" else str(shape)
            raise _not_a_model(shown, f"{name} has shape {arrays[name].shape}, expected {want}")


def _read_arrays(npz: Path, shown: str) -> tuple[dict[str, np.ndarray], str, str]:
    """The float arrays, format tag and target of `npz`, refusing anything else with a reason."""
    if not zipfile.is_zipfile(npz):
        raise _not_a_model(shown, f"{npz.name} is not a NumPy .npz archive")
    try:
        with np.load(npz, allow_pickle=False) as data:
            missing = [n for n in ("format", "target", *ARRAY_NAMES, *SCALAR_NAMES) if n not in data.files]
            if missing:
                raise _not_a_model(shown, f"{npz.name} has no {', '.join(missing)}")
            fall = [n for n in FALL_ARRAY_SHAPES if n in data.files]
            if fall and len(fall) < len(FALL_ARRAY_SHAPES):
                raise _not_a_model(shown, f"{npz.name} has only part of a fall model ({', '.join(fall)})")
            arrays = {}
            for name in (*ARRAY_NAMES, *SCALAR_NAMES, *fall):
                try:
                    arrays[name] = np.array(data[name], dtype=np.float64)
                except ValueError:
                    raise _not_a_model(shown, f"{name} in {npz.name} is not an array of numbers") from None
            try:
                fmt, target = str(data["format"]), str(data["target"])
            except ValueError:
                raise _not_a_model(shown, f"{npz.name} has no readable format and target") from None
    except _DAMAGED as exc:
        raise _not_a_model(shown, f"{npz.name} is damaged: {exc}") from None
    return arrays, fmt, target


def _read_metadata(js: Path, shown: str) -> dict[str, Any]:
    if not js.exists():
        return {}
    try:
        metadata = json.loads(js.read_text())
    except (OSError, ValueError) as exc:
        raise _not_a_model(shown, f"{js.name} is not readable JSON: {exc}") from None
    if not isinstance(metadata, dict):
        raise _not_a_model(shown, f"{js.name} does not hold a JSON object")
    return metadata


def load_model(path: str | os.PathLike) -> ModelErrorGP:
    """The ModelErrorGP saved at `path` by `ModelErrorGP.save`, NumPy only.

    `path` is a model folder (model.npz, model.json), a .npz file (metadata from the .json of
    the same stem beside it, if any) or a .json file (arrays from the .npz beside it). Raises
    ConfigError "cannot load a model-error GP: PATH does not exist" for a missing path and
    "PATH is not a bipednav model-error model (REASON)" for anything else unusable, PATH as given."""
    shown = os.fspath(path)
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"cannot load a model-error GP: {shown} does not exist")
    npz, js = _files(path, shown)
    arrays, fmt, target = _read_arrays(npz, shown)
    if fmt != MODEL_FORMAT:
        raise _not_a_model(shown, f"format {fmt!r}, not {MODEL_FORMAT!r}")
    if target not in OUTPUT_MAPS:
        raise _not_a_model(shown, f"unknown target {target!r}; known: {', '.join(OUTPUT_MAPS)}")
    _check_shapes(arrays, shown)
    metadata = _read_metadata(js, shown)
    scalars = {name: float(arrays.pop(name)) for name in SCALAR_NAMES}
    fall_arrays = {name: arrays.pop(name) for name in FALL_ARRAY_SHAPES if name in arrays}
    fall = FallModel.from_arrays(fall_arrays, arrays["input_low"], arrays["input_high"]) if fall_arrays else None
    return ModelErrorGP(**arrays, **scalars, target=target, metadata=metadata, fall=fall)


SHIPPED_MODELS = {"default": "default", "mujoco": "default", "pipm": "pipm"}
"""Names of the shipped model-error GPs and their folders in the package: the default is the
one learnt from the MuJoCo biped (also named "mujoco"); "pipm" is learnt from the exact point
mass (`sim.point_mass`). `model_error/default/README.md` gives the commands that make them."""


def shipped_model_dir(name: str = "default") -> Path:
    """The folder of the shipped model `name` (`SHIPPED_MODELS`)."""
    return Path(str(resources.files("bipednav_cli.model_error") / SHIPPED_MODELS[name]))


def default_model_dir() -> Path:
    """The folder of the default shipped model (`model_error/default/`, the MuJoCo biped's)."""
    return shipped_model_dir("default")


def shipped_model(name: str = "default") -> ModelErrorGP:
    """The shipped model-error GP `name` (`SHIPPED_MODELS`)."""
    return load_model(shipped_model_dir(name))


def default_model() -> ModelErrorGP:
    """The default shipped model-error GP, learnt from the MuJoCo biped (see README)."""
    return shipped_model("default")


def load_predictor(spec: str) -> ModelErrorPredictor:
    """The model-error predictor named by `spec`: a name in `SHIPPED_MODELS` ("default" or
    "mujoco", "pipm") -> `shipped_model(spec)`, "zero" -> `ZeroModelError()` (|Delta y| = 0
    for every step), anything else -> `load_model(spec)`, a model folder, model.npz or
    model.json. Raises a one-line ConfigError naming `spec` when it is none of these."""
    if isinstance(spec, os.PathLike):
        spec = os.fspath(spec)
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"a model-error GP is {', '.join(SHIPPED_MODELS)}, zero or a model path, got {spec!r}")
    if spec == "zero":
        return ZeroModelError()
    if spec in SHIPPED_MODELS:
        return shipped_model(spec)
    return load_model(spec)
