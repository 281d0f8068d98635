"""`bipednav map` through the real entry point: outputs, reproducibility and bad input."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli

from bipednav_cli.commands.app import main
from bipednav_cli.errors import ConfigError
from bipednav_cli.experiment.mapping import MapConfig, SamplingConfig, map_metrics, prior_samples, run_map
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.kernels import KERNELS
from bipednav_cli.terrain import load_named

FAST = ["--set", "gp.iterations_initial=60", "--set", "gp.lr_hyper=0.1"]


@pytest.fixture(scope="module")
def rbf_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "rbf"
    with pytest.raises(SystemExit) as exc:
        main(["map", "--terrain", "hills", "--kernel", "rbf", "--samples", "500", "--seed", "3",
              "--out", str(out), *FAST])
        raise SystemExit(0)
    assert (exc.value.code or 0) == 0
    return out


def test_map_writes_the_three_outputs(rbf_map: Path):
    record = json.loads((rbf_map / "map.json").read_text())
    for key in ("rmse_m", "mae_m", "env_error_sum_m", "mean_std_m", "nlpd"):
        assert np.isfinite(record[key])
    assert record["kernel"] == "rbf" and record["seed"] == 3 and record["samples"] == 500
    hp = record["hyperparameters"]
    assert {"lengthscale_m", "signal_variance_m2", "noise_variance_m2", "mean_m"} <= set(hp)
    assert record["config"]["gp"]["iterations_initial"] == 60
    assert set(record["timings"]) >= {"fit_s", "predict_s", "compile_s"}
    assert "jax" in record["versions"]
    data = np.load(rbf_map / "predictions.npz")
    assert data["X_train"].shape == (500, 2) and data["X_test"].shape == (2500, 2)
    assert np.all(data["var"] >= 0)
    # The metrics in the record are those of the saved arrays.
    err = data["mean"] - data["z_true"]
    assert record["env_error_sum_m"] == pytest.approx(np.abs(err).sum())
    assert record["rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert (rbf_map / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(rbf_map.parent.glob(".*partial*"))


def test_map_beats_the_prior_mean(rbf_map: Path):
    data = np.load(rbf_map / "predictions.npz")
    rmse = np.sqrt(np.mean((data["mean"] - data["z_true"]) ** 2))
    assert rmse < 0.5 * np.std(data["z_true"])


def test_same_seed_same_map_different_seed_different_samples():
    terrain = load_named("rolling")
    cfg = MapConfig(SamplingConfig(samples=60), GPConfig(kernel="rbf", iterations_initial=5))
    a, b = run_map(terrain, cfg, 7), run_map(terrain, cfg, 7)
    np.testing.assert_array_equal(a.X_train, b.X_train)
    np.testing.assert_array_equal(a.mean, b.mean)
    X_other, _ = prior_samples(terrain, SamplingConfig(samples=60), 8)
    assert not np.array_equal(a.X_train, X_other)


def test_prior_samples_are_distinct_grid_nodes():
    terrain = load_named("ridge")
    X, y = prior_samples(terrain, SamplingConfig(samples=500, noise_std_m=0.0), 0)
    assert len({tuple(p) for p in X}) == 500
    np.testing.assert_allclose(y, terrain.height(X, method="nearest"))


def test_prior_samples_keep_to_the_box_and_the_whole_map_draw_is_unchanged():
    """With box_m the nodes come from inside it; without, the draw is the one over every node
    (a box holding the whole map draws the same nodes, since the pool is every index in order)."""
    terrain = load_named("ridge")
    box = (-3.0, 5.0, -8.0, -1.0)
    X, _ = prior_samples(terrain, SamplingConfig(samples=150, box_m=box), 2)
    assert len({tuple(p) for p in X}) == 150
    assert np.all((X[:, 0] >= box[0]) & (X[:, 0] <= box[1]) & (X[:, 1] >= box[2]) & (X[:, 1] <= box[3]))
    whole, _ = prior_samples(terrain, SamplingConfig(samples=150), 2)
    covering, _ = prior_samples(terrain, SamplingConfig(samples=150, box_m=(-11.0, 11.0, -11.0, 11.0)), 2)
    np.testing.assert_array_equal(whole, covering)
    assert not np.all((whole[:, 0] >= box[0]) & (whole[:, 0] <= box[1]))
    with pytest.raises(ConfigError, match="inside sampling.box_m"):
        prior_samples(terrain, SamplingConfig(samples=500, box_m=(0.0, 1.0, 0.0, 1.0)), 2)
    with pytest.raises(ConfigError, match="holds no grid point"):
        prior_samples(terrain, SamplingConfig(samples=5, box_m=(30.0, 31.0, 0.0, 1.0)), 2)
    for bad in [(1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-math.inf, math.inf, 0.0, 1.0), (math.nan, 1.0, 0.0, 1.0)]:
        with pytest.raises(ValueError, match="box_m"):
            SamplingConfig(box_m=bad)


def test_map_cli_box_m_is_a_config_key(tmp_path, capsys):
    rc, out, err = run_cli(["map", "--terrain", "ridge", "--kernel", "rbf", "--samples", "40", "--seed", "1",
                            "--set", "gp.iterations_initial=2", "--set", "sampling.box_m=[-2, 2, -2, 2]",
                            "--out", str(tmp_path / "m")], capsys)
    assert rc == 0, err
    X = np.load(tmp_path / "m" / "predictions.npz")["X_train"]
    assert len(X) == 40 and np.all(np.abs(X) <= 2.0)
    rc, out, err = run_cli(["map", "--terrain", "ridge", "--kernel", "rbf", "--samples", "40", "--seed", "1",
                            "--set", "sampling.box_m=[2, -2, -2, 2]", "--out", str(tmp_path / "bad")], capsys)
    assert rc != 0 and "box_m" in err and "Traceback" not in out + err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_map_metrics_by_hand():
    z = np.array([0.0, 1.0]); mu = np.array([0.5, 1.0]); var = np.array([0.25, 0.25])
    m = map_metrics(z, mu, var, 0.0)
    assert m["env_error_sum_m"] == pytest.approx(0.5)
    assert m["mae_m"] == pytest.approx(0.25)
    assert m["rmse_m"] == pytest.approx(np.sqrt(0.125))
    assert m["mean_std_m"] == pytest.approx(0.5)
    expected_nlpd = np.mean(0.5 * np.log(2 * np.pi * 0.25) + 0.5 * np.array([0.25, 0.0]) / 0.25)
    assert m["nlpd"] == pytest.approx(expected_nlpd)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--kernel", "matern"], "unknown kernel 'matern'"),
        (["--samples", "0"], "samples must be at least 1"),
        (["--samples", "2501"], "at most the 2500 grid points"),
        (["--terrain", "atlantis"], "unknown terrain 'atlantis'"),
        (["--set", "gp.nope=1"], "unknown config key 'gp.nope'"),
        (["--set", "gp.kernel=bogus"], f"unknown kernel 'bogus'; valid: {', '.join(KERNELS.names())}"),
    ],
)
def test_bad_input_is_one_line_and_leaves_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    code, _, err = run_cli(["map", "--out", str(out), *argv], capsys)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []



def test_a_terrain_in_other_units_is_warned_first_unless_rescaled(tmp_path, capsys):
    tile = tmp_path / "tile.npy"
    np.save(tile, np.linspace(0.0, 255.0, 2500).reshape(50, 50))
    quick = ["map", "--terrain", str(tile), "--kernel", "rbf", "--samples", "30",
             "--set", "gp.iterations_initial=2"]
    code, _, err = run_cli([*quick, "--out", str(tmp_path / "raw")], capsys)
    assert code == 0
    first = err.splitlines()[0]
    assert first.startswith("warning: terrain 'tile'") and "0 to 255 m" in first
    assert json.loads((tmp_path / "raw" / "map.json").read_text())["terrain"]["source"] == str(tile)
    code, _, err = run_cli([*quick, "--rescale-elevation", "--out", str(tmp_path / "scaled")], capsys)
    assert code == 0 and "warning" not in err
    record = json.loads((tmp_path / "scaled" / "map.json").read_text())
    assert record["terrain"]["source"] == f"{tile} (rescaled from 0 to 255 onto 0 to 0.5 m)"
    z = np.load(tmp_path / "scaled" / "predictions.npz")["z_true"]
    assert z.min() == 0.0 and z.max() == 0.5


def test_shipped_and_image_terrains_are_not_warned(tmp_path, capsys):
    from PIL import Image

    photo = tmp_path / "photo.png"
    Image.fromarray(np.arange(64, dtype=np.uint8).reshape(8, 8) * 4).save(photo)
    for i, terrain in enumerate(("rolling", str(photo))):
        code, _, err = run_cli(["map", "--terrain", terrain, "--kernel", "rbf", "--samples", "30",
                                "--set", "gp.iterations_initial=2", "--out", str(tmp_path / f"o{i}")], capsys)
        assert code == 0 and "warning" not in err, err


def test_corrupt_terrain_file(tmp_path, capsys):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png at all")
    code, _, err = run_cli(["map", "--terrain", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name, content, message", [
    ("noise.npy", bytes(range(256)), "cannot read .npy array (no NumPy array header)"),
    ("objects.npy", None, "cannot read .npy array (an array of Python objects, not numbers)"),
    ("empty.csv", b"", "expected a 2-D array of at least 2x2"),
])
def test_a_damaged_array_file_says_what_is_wrong_on_one_line(tmp_path, capsys, name, content, message):
    bad = tmp_path / name
    if content is None:
        np.save(bad, np.array([{}, 2], dtype=object), allow_pickle=True)
    else:
        bad.write_bytes(content)
    code, _, err = run_cli(["map", "--terrain", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1 and message in err and "pickle" not in err


def test_a_scalar_where_a_section_goes_is_named_without_its_dot(tmp_path, capsys):
    code, _, err = run_cli(["map", "--set", "gp=1", "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "config section 'gp' must be a mapping" in err


def test_unwritable_output_folder(tmp_path, capsys):
    if os.geteuid() == 0:
        target = Path("/proc/bipednav-cannot-write-here")
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        target = locked / "out"
    code, _, err = run_cli(["map", "--samples", "10", "--out", str(target), *FAST], capsys)
    assert code == 1 and err.startswith("error: cannot write")


def test_malformed_yaml(tmp_path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("gp: [unclosed\n")
    code, _, err = run_cli(["map", "--config", str(cfg), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "malformed YAML" in err


@pytest.mark.parametrize("argv, needle, command", [
    (["map", "--samples", "many", "--out", "x"], "Invalid value for '--samples'", "bipednav map --help"),
    (["plan", "--bogus"], "No such option: --bogus", "bipednav plan --help"),
    (["terrains", "show", "hills"], "Missing option '--out'", "bipednav terrains show --help"),
    (["nosuch"], "No such command 'nosuch'", "bipednav --help"),
    (["map", "--samples"], "Option '--samples' requires an argument", "bipednav map --help"),
    (["terrains", "show", "hills", "--out"], "Option '--out' requires an argument", "bipednav terrains show --help"),
])
def test_usage_error_is_one_line_and_exits_2(capsys, argv, needle, command):
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert needle in lines[0] and f"(see '{command}')" in lines[0]


@pytest.mark.parametrize("argv", [[], ["terrains"]])
def test_a_group_without_arguments_prints_its_help_and_no_error_line(capsys, argv):
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and "Usage: bipednav" in out + err and "error:" not in out + err


def test_version(capsys):
    code, out, _ = run_cli(["--version"], capsys)
    assert code == 0 and out.startswith("bipednav ")


PAPER_TERRAINS = ("N37W112", "N24W102", "N17E102")


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_map_of_each_paper_terrain(name, tmp_path):
    from bipednav_cli.terrain import available

    if name not in available():
        pytest.skip(f"{name} is not on BIPEDNAV_TERRAIN_PATH ({os.environ.get('BIPEDNAV_TERRAIN_PATH', 'unset')})")
    terrain = load_named(name)
    result = run_map(terrain, MapConfig(SamplingConfig(samples=500), GPConfig(kernel="rbf", iterations_initial=60)), 0)
    assert result.metrics["rmse_m"] < np.std(terrain.grid_heights())
    assert np.all(np.isfinite(result.mean)) and np.all(result.var >= 0)
