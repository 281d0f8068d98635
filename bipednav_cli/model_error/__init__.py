"""The model-error GP: a dataset of simulated step pairs, the 6-input GP fitted to it, and the
saved model the planners load (NumPy only; importing this package does not import JAX).

- `ranges`: the input range (`FeatureRanges`, YAML loading);
- `samplers`: which object simulates the step pairs of each backend;
- `dataset`: the space-filling design, chunked parallel simulation, resumption, the CSV;
- `fit` (imports JAX): the held-out split, the exact / sparse GP fit, the metrics;
- `model`: `ModelErrorGP`, the saved model's formula and its npz + json form;
- `falls`: the fall model, P(fall) over the six inputs, saved beside the GP;
- `loading`: `load_predictor` (a shipped name, zero or a path), `load_model`, `shipped_model`;
- `run` (imports JAX): dataset, fit and outputs in one call, for the CLI.
"""

from __future__ import annotations

from typing import Any

from .dataset import Dataset, DatasetConfig, DatasetProgress, generate_dataset
from .loading import SHIPPED_MODELS, default_model, default_model_dir, load_model, load_predictor, shipped_model
from .model import ModelErrorGP
from .ranges import FeatureRanges, load_ranges, ranges_from_mapping

_LAZY = {"FitConfig": "fit", "fit_model_error": "fit", "TrainConfig": "run", "train_model_error": "run",
         "TrainEvent": "run"}


def __getattr__(name: str) -> Any:
    # The fitting half needs JAX; planners that only load a model should not pay its import.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["SHIPPED_MODELS", "Dataset", "DatasetConfig", "DatasetProgress", "FeatureRanges", "FitConfig", "ModelErrorGP",
           "TrainConfig", "TrainEvent", "default_model", "default_model_dir", "fit_model_error",
           "generate_dataset", "load_model", "load_predictor", "load_ranges", "ranges_from_mapping", "shipped_model",
           "train_model_error"]
