"""Terrain manifests: each named terrain's default start, heading, goal and description."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bipednav_cli.errors import TerrainError
from bipednav_cli.terrain import EMBEDDED_TERRAINS, Terrain, load_named
from bipednav_cli.terrain import registry
from bipednav_cli.terrain.manifest import MANIFEST_NAME, TerrainTask, folder_manifest, read_manifest
from terrain_helpers import PAPER_TERRAINS, one_line_error

GENERIC = Terrain("generic", np.zeros((2, 2)))
"""A terrain built in code: the generic default start and goal."""

ENTRY = """\
terrains:
  mesa:
    description: a flat mesa
    start: [1, 2]
    heading_deg: 90
    goal: [-3.5, 4]
"""


def shipped_manifest() -> dict[str, TerrainTask]:
    return read_manifest(registry.shipped_folder() / MANIFEST_NAME)


def test_the_shipped_manifest_gives_n17e102_its_task():
    task = shipped_manifest()["N17E102"]
    assert task.start_xy == (-5.0, -6.0) and task.goal_xy == (6.0, 6.0)
    assert task.heading_rad == pytest.approx(math.pi / 4, abs=1e-15)
    assert task.start == (-5.0, -6.0, task.heading_rad)
    t = load_named("N17E102")
    assert t.default_start == task.start and t.default_goal == (6.0, 6.0)
    assert "ridge" in t.description


def test_the_shipped_manifest_names_every_shipped_terrain_once():
    manifest = shipped_manifest()
    assert set(manifest) == set(EMBEDDED_TERRAINS) | set(PAPER_TERRAINS)
    for name, task in manifest.items():
        assert task.description and "\n" not in task.description, name


def test_n24w102_starts_facing_its_goal():
    t = load_named("N24W102")
    (sx, sy, heading), (gx, gy) = t.default_start, t.default_goal
    assert (gx, gy) == (6.0, 3.0)  # the research code's goal; its start is cut off on our grid
    assert (sx, sy) == (1.5, -7.5)
    towards_goal = math.degrees(math.atan2(gy - sy, gx - sx))  # 66.8 deg
    assert math.degrees(heading) == pytest.approx(round(towards_goal))


@pytest.mark.parametrize("name", [*EMBEDDED_TERRAINS, "N37W112"])
def test_other_shipped_tasks_are_the_generic_default(name):
    t = load_named(name)
    assert t.default_goal == GENERIC.default_goal
    np.testing.assert_allclose(t.default_start, GENERIC.default_start, rtol=0, atol=1e-15)


def test_a_user_terrain_without_an_entry_keeps_the_generic_default(tmp_path, monkeypatch):
    np.save(tmp_path / "crater.npy", np.zeros((5, 5)))
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    for t in (load_named("crater"), load_named(tmp_path / "crater.npy")):
        assert t.default_start == GENERIC.default_start and t.default_goal == GENERIC.default_goal
        assert t.description == ""


def test_a_user_folder_manifest_applies_to_its_own_files(tmp_path, monkeypatch):
    folder, elsewhere = tmp_path / "mine", tmp_path / "elsewhere"
    folder.mkdir()
    elsewhere.mkdir()
    (folder / MANIFEST_NAME).write_text(ENTRY)
    np.save(folder / "mesa.npy", np.zeros((5, 5)))
    np.save(folder / "butte.npy", np.zeros((5, 5)))
    (elsewhere / MANIFEST_NAME).write_text(ENTRY)
    np.save(elsewhere / "mesa.npy", np.zeros((5, 5)))
    monkeypatch.setenv(registry.ENV_VAR, str(folder))
    for t in (load_named("mesa"), load_named(folder / "mesa.npy")):
        assert t.default_start == (1.0, 2.0, math.pi / 2) and t.default_goal == (-3.5, 4.0)
        assert t.description == "a flat mesa"
    assert load_named("butte").default_goal == GENERIC.default_goal  # not named in it
    # a folder off the search path: its manifest is not read
    assert load_named(elsewhere / "mesa.npy").default_goal == GENERIC.default_goal


def test_folder_without_a_manifest(tmp_path):
    assert folder_manifest(tmp_path) == {}


@pytest.mark.parametrize("text, needle", [
    ("terrains: [unclosed\n", "not YAML"),
    ("", "one top-level key 'terrains'"),
    ("- a list\n", "one top-level key 'terrains'"),
    ("terrains: {}\nextra: 1\n", "one top-level key 'terrains'"),
    ("terrains:\n  mesa: 3\n", "terrain 'mesa': expected a mapping"),
    (ENTRY.replace("    heading_deg: 90\n", ""), "missing heading_deg"),
    (ENTRY + "    height: 2\n", "unknown height"),
    (ENTRY.replace("[1, 2]", "[1, 2, 3]"), "start must be [x, y]"),
    (ENTRY.replace("[-3.5, 4]", "[-3.5, north]"), "goal must hold finite numbers"),
    (ENTRY.replace("heading_deg: 90", "heading_deg: yes"), "heading_deg must hold finite numbers"),
    (ENTRY.replace("heading_deg: 90", "heading_deg: .nan"), "heading_deg must hold finite numbers"),
    (ENTRY.replace("a flat mesa", '""'), "description must be one non-empty line"),
    (ENTRY.replace("a flat mesa", '"two\\nlines"'), "description must be one non-empty line"),
])
def test_a_malformed_manifest_is_one_line_naming_the_file(tmp_path, monkeypatch, text, needle):
    path = tmp_path / MANIFEST_NAME
    path.write_text(text)
    with pytest.raises(TerrainError) as excinfo:
        read_manifest(path)
    one_line_error(excinfo, str(path), needle)
    np.save(tmp_path / "mesa.npy", np.zeros((5, 5)))
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    with pytest.raises(TerrainError) as excinfo:
        load_named("mesa")
    one_line_error(excinfo, str(path), "malformed terrain manifest")


def test_an_unreadable_manifest_names_the_file(tmp_path):
    path = tmp_path / MANIFEST_NAME
    path.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(TerrainError) as excinfo:
        read_manifest(path)
    one_line_error(excinfo, str(path), "terrain manifest")


def test_a_task_off_its_terrain_names_the_manifest(tmp_path, monkeypatch):
    (tmp_path / MANIFEST_NAME).write_text(ENTRY.replace("[-3.5, 4]", "[-3.5, 14]"))
    np.save(tmp_path / "mesa.npy", np.zeros((5, 5)))
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    with pytest.raises(TerrainError) as excinfo:
        load_named("mesa")
    one_line_error(excinfo, str(tmp_path / MANIFEST_NAME), "'mesa'", "goal (-3.5, 14) lies outside")


def test_side_m_makes_a_larger_map_at_the_papers_spacing(tmp_path, monkeypatch):
    """An entry's optional side_m lays the file over a square of that side centred on the
    origin, side_m / 0.4 nodes a side; an entry without it keeps the paper's 20 m map."""
    (tmp_path / MANIFEST_NAME).write_text(ENTRY + "    side_m: 100\n" + ENTRY.replace("terrains:\n", "")
                                          .replace("mesa", "butte").replace("a flat butte", "a butte"))
    z = np.random.default_rng(0).uniform(0.0, 0.5, (250, 250))
    np.save(tmp_path / "mesa.npy", z)
    np.save(tmp_path / "butte.npy", z)
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    big = load_named("mesa")
    assert big.shape == (250, 250) and big.extent_m == (-50.0, 50.0, -50.0, 50.0)
    assert np.allclose(big.elevation_m, z)
    assert big.default_goal == (-3.5, 4.0)
    small = load_named("butte")
    assert small.shape == (50, 50) and small.extent_m == (-10.0, 10.0, -10.0, 10.0)
    for bad, needle in (("0.5", "side_m must be at least 0.8 m"), ("wide", "side_m must hold finite numbers")):
        (tmp_path / MANIFEST_NAME).write_text(ENTRY + f"    side_m: {bad}\n")
        with pytest.raises(TerrainError) as excinfo:
            load_named("mesa")
        one_line_error(excinfo, str(tmp_path / MANIFEST_NAME), needle)
