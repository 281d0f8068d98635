"""The shipped terrains (synthetic and the paper's grids) and the named-terrain registry."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import label

from bipednav_cli.errors import BipednavError, RegistryError, TerrainError
from bipednav_cli.terrain import (
    DEFAULT_TERRAIN,
    EMBEDDED_TERRAINS,
    Terrain,
    available,
    load_named,
    load_terrain,
    units_warning,
)
from bipednav_cli.terrain import paper_grids, registry, synthetic
from terrain_helpers import PAPER_TERRAINS, one_line_error, srtm_tile, write_hgt


# ----- synthetic -------------------------------------------------------------------------------


def test_recipes_are_the_embedded_terrains():
    assert tuple(synthetic.RECIPES) == EMBEDDED_TERRAINS
    assert DEFAULT_TERRAIN in EMBEDDED_TERRAINS


@pytest.mark.parametrize("name", EMBEDDED_TERRAINS)
def test_synthetic_terrains_meet_the_constraints(name):
    t = load_named(name)
    z = t.elevation_m
    assert t.name == name and t.shape == (50, 50)
    assert z.min() == 0.0 and z.max() == 0.5
    assert 0.15 <= t.untraversable_fraction(0.15) <= 0.40
    assert synthetic.feasible_path_exists(t, (-5.0, -6.0), (6.0, 6.0), 0.15)
    assert synthetic.feasible_path_exists(t, t.default_start[:2], t.default_goal)
    assert synthetic.constraint_violations(z) == []


@pytest.mark.parametrize("name", EMBEDDED_TERRAINS)
def test_regenerating_reproduces_the_shipped_files(name):
    shipped = np.load(registry.shipped_folder() / f"{name}.npy")
    made = synthetic.make(name, seed=0)
    assert made.dtype == shipped.dtype == np.float64
    np.testing.assert_array_equal(made, shipped)


def test_regeneration_script_writes_identical_bytes(tmp_path, capsys):
    synthetic.main(["--out", str(tmp_path)])
    for name in EMBEDDED_TERRAINS:
        assert (tmp_path / f"{name}.npy").read_bytes() == (
            registry.shipped_folder() / f"{name}.npy"
        ).read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.suffix != ".npy"]


def test_synthetic_terrains_have_their_character():
    blocked = {name: load_named(name).untraversable() for name in EMBEDDED_TERRAINS}
    eight = np.ones((3, 3), dtype=bool)
    # hills: many separate bumps
    assert 15 <= label(blocked["hills"], structure=eight)[1] <= 30
    # ridge: one region, elongated (principal axes at least 4:1)
    regions, count = label(blocked["ridge"], structure=eight)
    assert count == 1
    iy, ix = np.nonzero(blocked["ridge"])
    eig = np.linalg.eigvalsh(np.cov(np.vstack([ix, iy])))
    assert math.sqrt(eig[1] / eig[0]) >= 4
    # rolling: gentler than the hills everywhere
    steepest = {n: np.abs(np.gradient(load_named(n).elevation_m)).max() for n in ("hills", "rolling")}
    assert steepest["rolling"] < 0.5 * steepest["hills"]


def test_make_is_seeded():
    np.testing.assert_array_equal(synthetic.make("rolling", 3), synthetic.make("rolling", 3))
    assert not np.array_equal(synthetic.make("rolling", 3), synthetic.make("rolling", 4))
    t = synthetic.make_terrain("ridge", 2)
    assert t.source == "synthetic:ridge seed=2" and synthetic.constraint_violations(t.elevation_m) == []
    with pytest.raises(RegistryError, match="hills, rolling, ridge"):
        synthetic.make("dunes")


def test_feasible_path_exists_on_hand_grids():
    free = np.zeros((50, 50))
    start, goal = (-5.0, -6.0), (6.0, 6.0)
    assert synthetic.feasible_path_exists(free, start, goal)
    wall = free.copy()
    wall[:, 25] = 0.5  # a north-south wall between start (x=-5) and goal (x=6)
    assert not synthetic.feasible_path_exists(wall, start, goal)
    gap = wall.copy()
    gap[40, 25] = 0.0
    assert synthetic.feasible_path_exists(gap, start, goal)
    diagonal = np.full((50, 50), 0.5)  # free disks at start and goal joined by a diagonal chain
    t = Terrain("d", diagonal)
    points = t.grid_points()
    near = (np.hypot(*(points - start).T) <= 1.0) | (np.hypot(*(points - goal).T) <= 1.0)
    diagonal = np.where(near.reshape(50, 50), 0.0, diagonal)
    for k in range(50):
        diagonal[k, k] = 0.0  # x = y line: 8-connected only
    assert synthetic.feasible_path_exists(diagonal, start, goal)
    blocked_start = free.copy()
    ix, iy = np.argmin(np.abs(t.x_m - (-5.0))), np.argmin(np.abs(t.y_m - (-6.0)))
    blocked_start[iy, ix] = 0.2
    assert not synthetic.feasible_path_exists(blocked_start, start, goal)
    crowded = free.copy()
    crowded[iy, ix + 1] = 0.2  # about 0.3 m from the start point: inside the 0.6 m disk
    assert not synthetic.feasible_path_exists(crowded, start, goal)
    assert synthetic.feasible_path_exists(crowded, start, goal, clearance_m=0.0)
    assert synthetic.feasible_path_exists(crowded, start, goal, z_safe=0.25)
    assert not synthetic.feasible_path_exists(free, (-11.0, 0.0), goal)


# ----- registry --------------------------------------------------------------------------------


def test_shipped_folder_holds_the_embedded_and_paper_terrains():
    folder = registry.shipped_folder()
    assert folder is not None
    shipped = {p.name for p in folder.iterdir()}
    assert {f"{n}.npy" for n in (*EMBEDDED_TERRAINS, *PAPER_TERRAINS)} <= shipped
    assert {"README.md", "manifest.yaml"} <= shipped
    assert registry.search_path()[0] == folder


def test_shipped_folder_is_package_data():
    # a wheel carries only the patterns pyproject.toml lists: every shipped file must match one
    import fnmatch
    import tomllib

    pyproject = Path(registry.__file__).resolve().parents[2] / "pyproject.toml"
    patterns = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"][
        "bipednav_cli._terrains"]
    for path in registry.shipped_folder().iterdir():
        assert any(fnmatch.fnmatch(path.name, pattern) for pattern in patterns), path.name


def test_shipped_folder_falls_back_to_the_checkout(monkeypatch):
    monkeypatch.setattr(registry.importlib.util, "find_spec", lambda name: None)
    folder = registry.shipped_folder()
    assert folder == Path(registry.__file__).resolve().parents[2] / "terrains"


def test_search_path_order_and_missing_folders(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.setenv(registry.ENV_VAR, os.pathsep.join([str(b), str(tmp_path / "gone"), "", str(a)]))
    assert registry.search_path() == [registry.shipped_folder(), b, a]


def test_available_names_and_earlier_folders_win(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    np.save(a / "mesa.npy", np.full((4, 4), 1.0))
    np.save(b / "mesa.npy", np.full((4, 4), 2.0))
    np.save(b / "hills.npy", np.full((4, 4), 3.0))  # cannot shadow the shipped hills
    write_hgt(b / "N01W001.hgt.gz", srtm_tile())
    (b / "notes.txt").write_text("not a terrain")
    monkeypatch.setenv(registry.ENV_VAR, os.pathsep.join([str(a), str(b)]))
    names = available()
    assert set(names) == set(EMBEDDED_TERRAINS) | set(PAPER_TERRAINS) | {"mesa", "N01W001"}
    assert names["mesa"] == a / "mesa.npy"
    assert names["hills"].parent == registry.shipped_folder()
    mesa = load_named("mesa", grid=(4, 4))
    assert mesa.name == "mesa" and mesa.elevation_m.max() == 1.0
    assert load_named("N01W001").name == "N01W001"
    assert load_named("n01w001").name == "N01W001"  # a unique case-insensitive match


def test_two_files_of_one_name_in_one_folder_make_it_ambiguous(tmp_path, monkeypatch, capsys):
    from cli_helpers import run_cli

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    np.save(a / "mesa.npy", np.full((4, 4), 0.1))
    np.savetxt(a / "mesa.csv", np.full((4, 4), 0.2), delimiter=",")
    np.save(b / "mesa.npy", np.full((4, 4), 0.3))  # a later folder: shadowed, not ambiguous
    np.save(b / "butte.npy", np.full((4, 4), 0.1))
    monkeypatch.setenv(registry.ENV_VAR, os.pathsep.join([str(a), str(b)]))
    assert registry.ambiguous() == {"mesa": [a / "mesa.csv", a / "mesa.npy"]}
    why = f"terrain name 'mesa' is ambiguous: {a} holds mesa.csv, mesa.npy; give the file's path"
    for name in ("mesa", "MESA"):
        with pytest.raises(TerrainError) as excinfo:
            registry.resolve(name)
        one_line_error(excinfo, why)
    assert registry.resolve(a / "mesa.csv") == a / "mesa.csv"
    assert registry.resolve("butte") == b / "butte.npy"
    code, out, err = run_cli(["terrains", "list"], capsys)
    assert code == 0 and f"! {why}" in out.splitlines()
    assert any(line.split("│")[1].strip() == "mesa !" for line in out.splitlines() if "│" in line)


def test_a_folder_or_a_device_is_not_a_terrain_file(tmp_path):
    with pytest.raises(TerrainError) as excinfo:
        registry.resolve(tmp_path)
    one_line_error(excinfo, f"{tmp_path} is a folder, not a terrain file (to add its terrains by name, put it on "
                            "BIPEDNAV_TERRAIN_PATH)")
    with pytest.raises(TerrainError) as excinfo:
        registry.resolve("/dev/null")
    one_line_error(excinfo, "/dev/null is not a regular file (a device or a pipe), not a terrain file")


def test_resolve_accepts_paths_and_rejects_unknown_names(tmp_path, monkeypatch):
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    own = tmp_path / "elsewhere" / "crater.csv"
    own.parent.mkdir()
    np.savetxt(own, np.eye(3), delimiter=",")
    assert registry.resolve(own) == own
    assert registry.resolve(str(own)) == own
    assert load_named(own, grid=(3, 3)).name == "crater"
    with pytest.raises(TerrainError) as excinfo:
        load_named("atlantis")
    message = one_line_error(excinfo, "unknown terrain 'atlantis'", "BIPEDNAV_TERRAIN_PATH")
    assert "available: N17E102, N24W102, N37W112, hills, ridge, rolling" in message
    with pytest.raises(TerrainError, match="no such terrain file"):
        registry.resolve(tmp_path / "missing.png")
    assert issubclass(TerrainError, BipednavError)


# ----- the paper's terrains --------------------------------------------------------------------


def paper_image_or_skip(name: str) -> Path:
    """The image of paper terrain `name` in a folder of $BIPEDNAV_TERRAIN_PATH, or a skip saying so."""
    value = os.environ.get(registry.ENV_VAR, "")
    for folder in registry.search_path()[1:]:
        images = paper_grids.terrain_images(folder)
        if name in images:
            return images[name]
    pytest.skip(f"no {name} image on {registry.ENV_VAR} ({value or 'unset'}): cannot rebuild the "
                f"shipped grid from it")


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_paper_terrains_ship_by_name(name, monkeypatch):
    monkeypatch.delenv(registry.ENV_VAR, raising=False)
    t = load_named(name)
    assert t.name == name and t.shape == (50, 50) and Path(t.source).parent == registry.shipped_folder()
    assert t.extent_m == (-10.0, 10.0, -10.0, 10.0)
    assert t.elevation_m.dtype == np.float64
    assert t.elevation_m.min() == 0.0 and t.elevation_m.max() == 0.5
    assert 0.05 < t.untraversable_fraction(0.15) < 0.6
    # read as metres and already on the paper's 0 to 0.5 m: no units warning, nothing to rescale
    assert t.read_as_metres and units_warning(t) is None
    assert np.array_equal(load_named(name, rescale=True).elevation_m, t.elevation_m)


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_shipped_paper_grid_is_our_loader_on_its_image(name):
    image = paper_image_or_skip(name)
    shipped = np.load(registry.shipped_folder() / f"{name}.npy", allow_pickle=False)
    rebuilt = load_terrain(image, grid=(50, 50)).elevation_m
    assert shipped.dtype == rebuilt.dtype == np.float64
    np.testing.assert_array_equal(rebuilt, shipped)
    assert np.array_equal(paper_grids.paper_grid(image), shipped)


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_shipped_paper_grid_matches_an_independent_preprocessing(name):
    # flip, exact 6x6 block means of the 300x300 luma, min-max; Pillow rounds to 8 bits on the
    # way, so the two agree to within one grey level
    image = paper_image_or_skip(name)
    t = load_named(name)
    rgb = np.asarray(Image.open(image).convert("RGB"), dtype=np.float64)[::-1]
    luma = rgb @ np.array([0.299, 0.587, 0.114])
    blocks = luma.reshape(50, 6, 50, 6).mean(axis=(1, 3))
    ref = 0.5 * (blocks - blocks.min()) / (blocks.max() - blocks.min())
    one_level_m = 0.5 / (blocks.max() - blocks.min())
    assert np.abs(t.elevation_m - ref).max() <= 1.5 * one_level_m


def test_regeneration_entry_point_writes_the_shipped_bytes(tmp_path, capsys):
    image = paper_image_or_skip(PAPER_TERRAINS[0])
    paper_grids.main(["--from", str(image.parent), "--out", str(tmp_path), *PAPER_TERRAINS])
    assert capsys.readouterr().out.split() == [str(tmp_path / f"{n}.npy") for n in PAPER_TERRAINS]
    for name in PAPER_TERRAINS:
        assert (tmp_path / f"{name}.npy").read_bytes() == (
            registry.shipped_folder() / f"{name}.npy").read_bytes()


def test_regeneration_of_every_image_in_a_folder(tmp_path, capsys):
    source, out = tmp_path / "images", tmp_path / "out"
    source.mkdir()
    Image.fromarray(np.arange(64, dtype=np.uint8).reshape(8, 8) * 4).save(source / "ramp.png")
    Image.fromarray(np.full((8, 8, 3), 9, np.uint8)).save(source / "flat.jpg")
    np.save(source / "not_an_image.npy", np.zeros((4, 4)))
    paper_grids.main(["--from", str(source), "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["flat.npy", "ramp.npy"]
    np.testing.assert_array_equal(np.load(out / "ramp.npy"), load_terrain(source / "ramp.png").elevation_m)


@pytest.mark.parametrize("args, needle", [
    (["--from", "{tmp}/gone"], "no such folder"),
    (["--from", "{tmp}", "N00E000"], "no terrain image named N00E000"),
    (["--from", "{tmp}"], "holds no terrain images"),
])
def test_regeneration_errors_are_one_line(tmp_path, capsys, args, needle):
    argv = [a.format(tmp=tmp_path) for a in args] + ["--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as excinfo:
        paper_grids.main(argv)
    err = capsys.readouterr().err
    assert excinfo.value.code == 1 and err.startswith("error: ") and needle in err
    assert err.count("\n") == 1 and not (tmp_path / "out").exists()
