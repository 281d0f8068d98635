"""The model-error GP: the point-mass sampler, the dataset (determinism, resumption), the fit,
the NumPy-only saved model, and `bipednav train-model-error` through the real entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli

from bipednav_cli.errors import ConfigError
from bipednav_cli.locomotion.features import ZeroModelError
from bipednav_cli.model_error import (DatasetConfig, FeatureRanges, ModelErrorGP, default_model, default_model_dir,
                                      generate_dataset, load_model, load_predictor, ranges_from_mapping)
from bipednav_cli.model_error.dataset import COLUMNS, dataset_csv, design
from bipednav_cli.sim.point_mass import PointMassSampler, point_mass_deviation_m
from bipednav_cli.sim.step_pair import FEATURES

CFG = DatasetConfig(samples=40, seed=5, backend="pipm", chunk_samples=8)


@pytest.fixture(scope="module")
def dataset_one_job(tmp_path_factory):
    return generate_dataset(CFG, tmp_path_factory.mktemp("ds") / "work", jobs=1)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    from bipednav_cli.model_error.fit import FitConfig, fit_model_error

    cfg = DatasetConfig(samples=150, seed=2, backend="pipm")
    data = generate_dataset(cfg, tmp_path_factory.mktemp("fit") / "work", jobs=1)
    return data, fit_model_error(data, FitConfig())


def test_point_mass_is_exact_on_straight_flat_steps_and_deviates_when_turning():
    for x in ([0.3, 0, 0, 0.3, 0, 0], [0.15, 0, 0.05, 0.5, 0, -0.05], [0.52, 0, 0, 0.12, 0, 0]):
        assert abs(point_mass_deviation_m(np.array(x))) < 1e-9
    left = point_mass_deviation_m(np.array([0.3, 0.1, 0, 0.3, 0, 0]))
    right = point_mass_deviation_m(np.array([0.3, -0.1, 0, 0.3, 0, 0]))
    # Inertia carries the CoM straight on: right of a left turn, left of a right turn.
    assert left < -0.01 and right > 0.01


def test_sampler_result_shape_and_determinism():
    x = design(CFG)[:5]
    a = PointMassSampler().step_pair_deviations(x, seed=0)
    b = PointMassSampler().step_pair_deviations(x, seed=9)
    assert a.deviation_m.shape == (5,) and not a.fell.any()
    np.testing.assert_array_equal(a.deviation_m, b.deviation_m)


def test_design_fills_the_ranges_and_depends_on_the_seed():
    x = design(DatasetConfig(samples=500, seed=0, backend="pipm"))
    r = FeatureRanges()
    assert np.all(x >= r.low) and np.all(x <= r.high)
    # space-filling: every tenth of every range is visited
    for j in range(6):
        bins = np.floor((x[:, j] - r.low[j]) / (r.high[j] - r.low[j]) * 10)
        assert len(np.unique(bins)) == 10
    assert not np.array_equal(x, design(DatasetConfig(samples=500, seed=1, backend="pipm")))


def test_dataset_is_deterministic_and_independent_of_jobs(dataset_one_job, tmp_path):
    again = generate_dataset(CFG, tmp_path / "a", jobs=2)
    assert dataset_csv(again) == dataset_csv(dataset_one_job)
    d = dataset_one_job
    assert d.features.shape == (40, 6) and d.valid.all()
    np.testing.assert_array_equal(d.abs_deviation_m, np.abs(d.deviation_m))
    sign = 1.0 if d.stance_foot == "left" else -1.0
    np.testing.assert_array_equal(d.signed_deviation_m, sign * d.abs_deviation_m)
    # A deterministic backend does not depend on the chunking either.
    rechunked = generate_dataset(DatasetConfig(samples=40, seed=5, backend="pipm", chunk_samples=13),
                                 tmp_path / "b", jobs=1)
    np.testing.assert_array_equal(rechunked.deviation_m, d.deviation_m)


def test_interrupted_generation_resumes_to_the_identical_dataset(dataset_one_job, tmp_path):
    work = tmp_path / "work"
    calls = []

    def stop_after_two_chunks(progress):
        calls.append(progress)
        if progress.completed_chunks == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(CFG, work, jobs=1, on_progress=stop_after_two_chunks)
    assert len(list(work.glob("chunk-*.csv"))) == 2
    seen = []
    resumed = generate_dataset(CFG, work, jobs=1, on_progress=seen.append)
    assert seen[0].resumed_chunks == 2 and seen[-1].completed_samples == 40
    assert dataset_csv(resumed) == dataset_csv(dataset_one_job)


def test_a_different_config_in_the_same_folder_is_an_error(tmp_path):
    work = tmp_path / "work"
    small = DatasetConfig(samples=16, seed=5, backend="pipm", chunk_samples=8)
    generate_dataset(small, work, jobs=1)
    with pytest.raises(ConfigError, match="another config"):
        generate_dataset(DatasetConfig(samples=16, seed=6, backend="pipm", chunk_samples=8), work, jobs=1)


def test_ranges_validation():
    good = {name: [0.1, 0.2] for name in FEATURES}
    assert ranges_from_mapping(good).d_c_m == (0.1, 0.2)
    with pytest.raises(ConfigError, match="inverted"):
        ranges_from_mapping(good | {"dtheta_c": [0.1, -0.1]})
    with pytest.raises(ConfigError, match="unknown feature 'speed'"):
        ranges_from_mapping(good | {"speed": [0, 1]})
    with pytest.raises(ConfigError, match="missing"):
        ranges_from_mapping({k: v for k, v in good.items() if k != "dz_n"})
    with pytest.raises(ConfigError, match="at least 10"):
        DatasetConfig(samples=5, backend="pipm")


def test_gp_fits_the_point_mass_dataset(fitted):
    data, outcome = fitted
    m = outcome.metrics
    assert m["heldout_mae_m"] < 0.1 * m["mean_abs_perturbation_m"]
    assert len(outcome.split.heldout) == 30 and len(outcome.split.train) == 120
    assert not set(outcome.split.heldout) & set(outcome.split.train)
    x = np.random.default_rng(0).uniform(FeatureRanges().low - 0.05, FeatureRanges().high + 0.05, (300, 6))
    assert np.all(outcome.model.predict(x) >= 0) and np.all(outcome.model.predict_var(x) > 0)


def test_saved_model_round_trips_with_numpy_only(fitted, tmp_path):
    _, outcome = fitted
    outcome.model.save(tmp_path)
    x = design(DatasetConfig(samples=30, seed=11, backend="pipm"))
    np.testing.assert_array_equal(load_model(tmp_path).predict(x), outcome.model.predict(x))
    np.testing.assert_array_equal(load_model(tmp_path / "model.json").predict_var(x), outcome.model.predict_var(x))
    np.save(tmp_path / "x.npy", x)
    np.save(tmp_path / "expected.npy", outcome.model.predict(x))
    # A fresh interpreter that blocks JAX loads and evaluates the model.
    script = (
        "import sys; sys.modules['jax'] = None\n"
        "import numpy as np\n"
        "from bipednav_cli.model_error import load_model\n"
        f"m = load_model({str(tmp_path)!r})\n"
        f"x = np.load({str(tmp_path / 'x.npy')!r})\n"
        f"assert np.array_equal(m.predict(x), np.load({str(tmp_path / 'expected.npy')!r}))\n"
        "assert 'jax' not in sys.modules or sys.modules['jax'] is None\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, cwd=Path(__file__).resolve().parents[1])


def test_default_model_loads_and_predicts():
    model = default_model()
    x = np.array([[0.3, 0.0, 0.0, 0.3, 0.0, 0.0], [0.4, 0.09, 0.05, 0.3, -0.05, 0.0]])
    p = model.predict(x)
    assert p.shape == (2,) and np.all(p >= 0) and np.all(model.predict_var(x) > 0)
    # Learnt from the full-order biped, as in the paper; the point mass's model is "pipm".
    assert model.metadata["backend"] == "mujoco" and load_predictor("mujoco").metadata["backend"] == "mujoco"
    assert load_predictor("pipm").metadata["backend"] == "pipm"
    # Turning while stepping up deviates more than walking straight on the flat.
    assert p[0] < p[1]


@pytest.mark.parametrize("name", ["default", "pipm"])
def test_a_shipped_model_loads_with_numpy_alone_and_predicts_its_json_on_its_heldout_set(name):
    from bipednav_cli.model_error import shipped_model

    meta = shipped_model(name).metadata
    # The targets for the shipped models: at most 10 % held-out error, under 2 % falls.
    assert meta["heldout_ratio"] <= 0.10 and meta["fall_share"] < 0.02
    assert len(meta["heldout"]["features"]) == meta["n_heldout"]
    # The metadata were computed on the machine that trained the model; another processor's BLAS
    # rounds the held-out predictions differently in the last bits (3e-12 relative seen on an AMD
    # EPYC against an Intel-made file), far below what a wrong or differently loaded model gives.
    script = (
        "import json, sys; sys.modules['jax'] = None\n"
        "import numpy as np\n"
        "from bipednav_cli.model_error import shipped_model\n"
        f"m = shipped_model({name!r})\n"
        "h = m.metadata['heldout']\n"
        "mae = float(np.mean(np.abs(m.predict(np.array(h['features'])) - np.array(h['abs_deviation_m']))))\n"
        "assert abs(mae - m.metadata['heldout_mae_m']) <= 1e-9 * m.metadata['heldout_mae_m'], mae\n"
        "assert abs(mae / m.metadata['mean_abs_perturbation_m'] - m.metadata['heldout_ratio']) <= 1e-9 * m.metadata['heldout_ratio']\n"
        "assert 'jax' not in sys.modules or sys.modules['jax'] is None\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, cwd=Path(__file__).resolve().parents[1])


def test_cli_tiny_run_writes_the_three_outputs(tmp_path, capsys):
    out = tmp_path / "me"
    code, stdout, err = run_cli(["train-model-error", "--samples", "60", "--backend", "pipm", "--seed", "1",
                                 "--jobs", "1", "--out", str(out)], capsys)
    assert code == 0, err
    record = json.loads((out / "model.json").read_text())
    for key in ("mean_abs_perturbation_m", "heldout_mae_m", "heldout_rmse_m", "heldout_ratio", "n_train",
                "n_heldout", "ranges", "backend", "seed", "provenance", "formula", "hyperparameters"):
        assert key in record, key
    assert record["n_train"] == 48 and record["n_heldout"] == 12 and record["backend"] == "pipm"
    assert set(record["ranges"]) == set(FEATURES)
    header = (out / "dataset.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == COLUMNS
    assert len((out / "dataset.csv").read_text().splitlines()) == 61
    assert not (out / "dataset.partial").exists()
    assert not list(tmp_path.glob(".*partial*"))
    # the same folder with another seed is a one-line error
    code, _, err = run_cli(["train-model-error", "--samples", "60", "--backend", "pipm", "--seed", "2",
                            "--jobs", "1", "--out", str(out)], capsys)
    assert code == 1 and err.startswith("error:") and "another config" in err and err.count("\n") == 1


@pytest.mark.parametrize("ranges, extra, message", [
    ({"dtheta_c": [0.1, -0.1]}, [], "inverted"),
    ({"step_height": [0.0, 0.1]}, [], "unknown feature"),
    (None, ["--samples", "5"], "at least 10"),
])
def test_cli_bad_input_is_a_one_line_error(tmp_path, capsys, ranges, extra, message):
    args = ["train-model-error", "--backend", "pipm", "--samples", "20", "--out", str(tmp_path / "o"), *extra]
    if ranges is not None:
        mapping = FeatureRanges().as_mapping() | ranges
        path = tmp_path / "ranges.yaml"
        path.write_text("".join(f"{k}: {v}\n" for k, v in mapping.items()))
        args += ["--ranges", str(path)]
    code, _, err = run_cli(args, capsys)
    assert code == 1 and err.startswith("error:") and message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_cli_unwritable_out_is_a_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = run_cli(["train-model-error", "--backend", "pipm", "--samples", "20",
                            "--out", str(blocker / "out")], capsys)
    assert code == 1 and err.startswith("error:") and err.count("\n") == 1


def test_load_predictor_names_the_shipped_the_zero_and_a_saved_model():
    assert isinstance(load_predictor("zero"), ZeroModelError)
    x = np.array([[0.4, 0.09, 0.05, 0.3, -0.05, 0.0]])
    shipped = load_predictor("default")
    assert isinstance(shipped, ModelErrorGP)
    np.testing.assert_array_equal(shipped.predict(x), default_model().predict(x))
    folder = default_model_dir()
    for spec in (str(folder), str(folder / "model.npz"), str(folder / "model.json")):
        np.testing.assert_array_equal(load_predictor(spec).predict_var(x), shipped.predict_var(x))


def test_a_missing_model_file_is_named_as_given(tmp_path):
    missing = str(tmp_path / "x" / "missing.npz")
    with pytest.raises(ConfigError) as exc:
        load_predictor(missing)
    message = str(exc.value)
    assert message == f"cannot load a model-error GP: {missing} does not exist"
    assert "model.npz" not in message


def _corrupt_models(folder: Path) -> dict[str, tuple[Path, str]]:
    """Broken model files and the reason each error gives."""
    shipped = (default_model_dir() / "model.npz").read_bytes()
    arrays = dict(np.load(default_model_dir() / "model.npz"))
    cases = {}
    (folder / "text.npz").write_bytes(b"not an archive at all")
    cases["text"] = (folder / "text.npz", "text.npz is not a NumPy .npz archive")
    (folder / "truncated.npz").write_bytes(shipped[: len(shipped) // 2])
    cases["truncated"] = (folder / "truncated.npz", "truncated.npz is not a NumPy .npz archive")
    damaged = bytearray(shipped)
    damaged[5000:5100] = bytes(100)
    (folder / "damaged.npz").write_bytes(bytes(damaged))
    cases["damaged"] = (folder / "damaged.npz", "damaged.npz is damaged")
    np.savez(folder / "objects.npz", **(arrays | {"basis": np.array([{"a": 1}], dtype=object)}))
    cases["objects"] = (folder / "objects.npz", "basis in objects.npz is not an array of numbers")
    np.savez(folder / "shape.npz", **(arrays | {"basis": arrays["basis"][:, :5]}))
    cases["shape"] = (folder / "shape.npz", "basis has shape (512, 5), expected (m, 6)")
    np.savez(folder / "incomplete.npz", **{k: v for k, v in arrays.items() if k != "weights"})
    cases["incomplete"] = (folder / "incomplete.npz", "incomplete.npz has no weights")
    np.savez(folder / "other.npz", **(arrays | {"format": np.asarray("other/2")}))
    cases["format"] = (folder / "other.npz", "format 'other/2'")
    (folder / "empty").mkdir()
    cases["folder"] = (folder / "empty", "the folder has no model.npz")
    return cases


@pytest.mark.parametrize("case", ["text", "truncated", "damaged", "objects", "shape", "incomplete", "format",
                                  "folder"])
def test_a_corrupt_model_is_a_one_line_error_naming_the_path_given(tmp_path, case):
    path, reason = _corrupt_models(tmp_path)[case]
    with pytest.raises(ConfigError) as exc:
        load_predictor(str(path))
    message = str(exc.value)
    assert message.startswith(f"{path} is not a bipednav model-error model (") and message.endswith(")")
    assert reason in message and "\n" not in message and "pickle" not in message


@pytest.mark.parametrize("name", ["missing.npz", "model.npz"])
def test_cli_model_error_file_errors_name_the_users_path(tmp_path, capsys, name):
    folder = tmp_path / "x"
    folder.mkdir()
    path = folder / name
    if name == "model.npz":
        path.write_bytes(b"\x00 a corrupt model")
    out = tmp_path / "out"
    code, _, err = run_cli(["plan", "--terrain", "ridge", "--execute", "pipm", "--model-error", str(path),
                            "--out", str(out)], capsys)
    assert code == 1 and err.startswith("error: ") and err.count("\n") == 1
    assert str(path) in err and "pickle" not in err
    assert ("does not exist" if name == "missing.npz" else "is not a bipednav model-error model") in err
    assert not out.exists()


def test_model_error_imports_no_experiment():
    script = ("import sys\n"
              "import bipednav_cli.model_error, bipednav_cli.model_error.run, bipednav_cli.model_error.samplers\n"
              "bad = [m for m in sys.modules if m.startswith('bipednav_cli.experiment')]\n"
              "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", script], check=True, cwd=Path(__file__).resolve().parents[1])


class _StumblingSampler:
    """The exact point mass, except that every step pair whose next step is short and high falls."""

    def step_pair_deviations(self, samples, *, seed):
        result = PointMassSampler().step_pair_deviations(samples, seed=seed)
        fell = (samples[:, 3] < 0.22) & (np.abs(samples[:, 5]) > 0.03)
        return type(result)(deviation_m=np.where(fell, np.nan, result.deviation_m), fell=fell)


def test_falls_are_recorded_left_out_of_the_fit_and_learnt_by_the_fall_model(tmp_path):
    from bipednav_cli.model_error.fit import FitConfig, fit_model_error

    cfg = DatasetConfig(samples=200, seed=4, backend="pipm")
    data = generate_dataset(cfg, tmp_path / "work", jobs=1, sampler=_StumblingSampler())
    fell = data.fell
    assert 10 < fell.sum() < 100
    assert np.all(np.isnan(data.deviation_m[fell])) and np.all(np.isfinite(data.deviation_m[~fell]))
    outcome = fit_model_error(data, FitConfig())
    split = outcome.split
    assert not (set(split.train) | set(split.heldout)) & set(np.flatnonzero(fell))
    assert len(split.train) + len(split.heldout) == int((~fell).sum())
    assert outcome.model.metadata["n_fell"] == int(fell.sum())
    assert outcome.metrics["fall_share"] == pytest.approx(fell.mean())
    good, bad = [0.3, 0.0, 0.0, 0.4, 0.0, 0.0], [0.3, 0.0, 0.0, 0.15, 0.0, 0.07]
    p_good, p_bad = outcome.model.fall_probability(np.array([good, bad]))
    assert p_bad > 0.5 > 0.05 > p_good
    # The fall model is saved beside the GP and loads back with it.
    outcome.model.save(tmp_path / "m")
    loaded = load_model(tmp_path / "m")
    np.testing.assert_array_equal(loaded.fall_probability(np.array([good, bad])), [p_good, p_bad])


def test_a_dataset_without_falls_gives_a_small_constant_fall_probability(fitted):
    _, outcome = fitted
    p = outcome.model.fall_probability(design(DatasetConfig(samples=20, seed=3, backend="pipm")))
    assert np.all(p == p[0]) and 0.0 < p[0] < 1.0 / 150
