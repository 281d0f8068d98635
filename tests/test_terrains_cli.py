"""`bipednav terrains list|show`: the sub-app directly, and through the top-level entry point."""

from __future__ import annotations

import importlib
import os
import stat
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from bipednav_cli.commands import terrains
from bipednav_cli.errors import OutputError, TerrainError
from bipednav_cli.terrain import EMBEDDED_TERRAINS
from terrain_helpers import PAPER_TERRAINS

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(terrains.app, list(args), terminal_width=240)


def top_level_main():
    try:
        return importlib.import_module("bipednav_cli.commands.app").main
    except ImportError as exc:  # the lead's app also wires commands that may not exist yet
        pytest.skip(f"bipednav_cli.commands.app does not import yet: {exc}")


def test_list_shows_the_embedded_terrains(monkeypatch, tmp_path):
    np.save(tmp_path / "crater.npy", np.linspace(0, 1, 16).reshape(4, 4))
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list")
    assert result.exit_code == 0, result.output
    for name in (*EMBEDDED_TERRAINS, "crater"):
        assert name in result.output
    assert "50x50" in result.output
    assert "0.000 to 0.500" in result.output
    assert "0.000 to 1.000" in result.output  # .npy is taken as metres, not rescaled
    assert "18.6" in result.output  # hills: 18.6 % above 0.15 m


def rows(output: str) -> dict[str, list[str]]:
    """Table rows of `terrains list`, name -> cells (the first line of each row)."""
    found: dict[str, list[str]] = {}
    for line in output.splitlines():
        cells = [cell.strip() for cell in line.strip("│ ").split("│")]
        if line.startswith("│") and cells[0]:
            assert cells[0] not in found, f"{cells[0]} listed twice"
            found[cells[0]] = cells
    return found


def test_list_shows_descriptions_tasks_and_routes(monkeypatch):
    monkeypatch.delenv("BIPEDNAV_TERRAIN_PATH", raising=False)
    result = invoke("list")
    assert result.exit_code == 0, result.output
    table = rows(result.output)
    assert set(table) == {*EMBEDDED_TERRAINS, *PAPER_TERRAINS}
    assert "route, feet 0.135 m" in result.output
    hills = table["hills"]
    assert hills[1] == "synthetic, seed 0: many standalone hills" and hills[2] == "(shipped) hills.npy"
    assert hills[6:] == ["(-5, -6) 45 deg -> (6, 6)", "yes"]
    assert table["N17E102"][6:] == ["(-5, -6) 45 deg -> (6, 6)", "yes"]
    assert table["N24W102"][6:] == ["(1.5, -7.5) 67 deg -> (6, 3)", "yes"]
    assert not [line for line in result.output.splitlines() if line.startswith("! ")]


def test_list_flags_a_task_without_a_route(monkeypatch, tmp_path):
    z = np.zeros((50, 50))
    z[:, 24:26] = 0.4  # a wall across the whole map, between the default start and goal
    np.save(tmp_path / "walled.npy", z)
    (tmp_path / "manifest.yaml").write_text(
        "terrains:\n  walled:\n    description: a wall\n    start: [-5.0, 0.0]\n    heading_deg: 0\n"
        "    goal: [5.0, 0.0]\n")
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list")
    assert result.exit_code == 0, result.output
    assert rows(result.output)["walled"][6:] == ["(-5, 0) 0 deg -> (5, 0)", "none !"]
    notes = [line for line in result.output.splitlines() if line.startswith("! ")]
    assert notes == ["! no safe route from start (-5, 0) to goal (5, 0) on terrain 'walled', even "
                     "with the map known: untraversable ground separates them (footprint height <= "
                     "z_safe 0.15 m, foot offset 0.135 m)"]


def test_list_names_a_terrain_once_when_its_image_is_on_the_path(monkeypatch, tmp_path):
    Image.fromarray(np.arange(64, dtype=np.uint8).reshape(8, 8) * 4).save(tmp_path / "N17E102.png")
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list")
    assert result.exit_code == 0, result.output
    assert rows(result.output)["N17E102"][2] == "(shipped) N17E102.npy"  # the shipped folder wins


def walled_terrain(path, gap_rows) -> None:
    """A flat 50 x 50 .npy with a 0.5 m north-south wall at x = 0.2 m, open on `gap_rows`."""
    z = np.zeros((50, 50))
    z[:, 25] = 0.5
    z[gap_rows, 25] = 0.0
    np.save(path, z)


def test_list_route_follows_the_foot_offset(monkeypatch, tmp_path):
    walled_terrain(tmp_path / "slit.npy", [40])  # one node open: too narrow for the feet
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    for flags, route in (([], "none !"), (["--foot-offset", "0"], "yes")):
        result = invoke("list", *flags)
        assert result.exit_code == 0, result.output
        slit = rows(result.output)["slit"]
        assert slit[1] == "-" and slit[6:] == ["(-5, -6) 45 deg -> (6, 6)", route]
        assert ("terrain 'slit'" in result.output) is (route != "yes")


def test_show_prints_the_description_and_the_route(tmp_path):
    result = invoke("show", "N24W102", "--out", str(tmp_path / "n24.png"))
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "N24W102: SRTM N24W102 as the paper renders it: gradual, fewer abrupt changes"
    assert lines[1] == ("default start -> goal (1.5, -7.5) 67 deg -> (6, 3): joined on the true map with room "
                        "for the feet")
    result = invoke("show", "hills", "--out", str(tmp_path / "hills.png"))
    assert result.output.splitlines()[1] == ("default start -> goal (-5, -6) 45 deg -> (6, 6): joined "
                                              "on the true map with room for the feet")


def grey_level_tile(folder) -> None:
    """tile.npy: 50 x 50 elevations 0 .. 255, an 8-bit image saved as an array."""
    np.save(folder / "tile.npy", np.linspace(0.0, 255.0, 2500).reshape(50, 50))


def test_list_flags_an_array_terrain_in_other_units(monkeypatch, tmp_path):
    grey_level_tile(tmp_path)
    Image.fromarray(np.arange(64, dtype=np.uint8).reshape(8, 8) * 4).save(tmp_path / "photo.png")
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list")
    assert result.exit_code == 0, result.output
    assert "0.000 to 255.000 !" in result.output
    notes = [line for line in result.output.splitlines() if line.startswith("! warning: ")]
    assert len(notes) == 1 and "'tile'" in notes[0] and "--rescale-elevation" in notes[0]
    assert "0.000 to 0.500 !" not in result.output  # shipped and image terrains: no marker


def test_list_with_rescale_scales_array_terrains(monkeypatch, tmp_path):
    grey_level_tile(tmp_path)
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list", "--rescale-elevation")
    assert result.exit_code == 0, result.output
    row = next(line for line in result.output.splitlines() if "tile" in line)
    assert "0.000 to 0.500" in row and "warning" not in result.output
    assert " to 255.000" not in result.output and "0.000 to 0.500 !" not in result.output
    assert "70.0" in row  # linear 0 .. 0.5 m: 70 % of the nodes above 0.15 m


def test_show_warns_on_stderr_unless_rescaled(tmp_path):
    grey_level_tile(tmp_path)
    for flags, warned in (([], True), (["--rescale-elevation"], False)):
        result = CliRunner().invoke(terrains.app, ["show", str(tmp_path / "tile.npy"), "--out",
                                                   str(tmp_path / "tile.png"), *flags])
        assert result.exit_code == 0, result.output
        assert result.stderr.startswith("warning: terrain 'tile'") is warned
        assert result.stderr.count("\n") == int(warned)


def test_list_reports_an_unreadable_file_and_goes_on(monkeypatch, tmp_path):
    (tmp_path / "broken.png").write_bytes(b"not a png")
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    result = invoke("list")
    assert result.exit_code == 0, result.output
    assert "broken" in result.output and "unreadable" in result.output
    assert "hills" in result.output


def test_list_z_safe_option(monkeypatch):
    monkeypatch.delenv("BIPEDNAV_TERRAIN_PATH", raising=False)
    result = invoke("list", "--z-safe", "0.6")
    assert result.exit_code == 0, result.output
    assert "above 0.6 m" in result.output and "0.0" in result.output


def test_show_writes_a_png(tmp_path):
    out = tmp_path / "figs" / "hills.png"
    result = invoke("show", "hills", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert str(out) in result.output
    with Image.open(out) as image:
        assert image.format == "PNG"
        image.verify()
    assert os.listdir(out.parent) == ["hills.png"]  # no temporary file left behind


def test_show_accepts_a_file_and_z_safe(tmp_path):
    path = tmp_path / "flat.npy"
    np.save(path, np.zeros((5, 5)))
    out = tmp_path / "flat.png"
    result = invoke("show", str(path), "--out", str(out), "--z-safe", "0.3")
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 0


def test_show_unknown_terrain_raises_a_domain_error(tmp_path):
    result = invoke("show", "atlantis", "--out", str(tmp_path / "x.png"))
    assert result.exit_code != 0
    assert isinstance(result.exception, TerrainError)
    assert "unknown terrain 'atlantis'" in str(result.exception)
    assert not (tmp_path / "x.png").exists()


def test_show_into_an_unwritable_folder_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    result = invoke("show", "hills", "--out", str(blocker / "sub" / "x.png"))
    assert isinstance(result.exception, OutputError)
    result = invoke("show", "hills", "--out", str(tmp_path))  # a folder: a usage error
    assert result.exit_code == 2 and "Invalid value for '--out'" in result.output


def test_show_requires_out():
    result = invoke("show", "hills")
    assert result.exit_code == 2
    assert "--out" in result.output


def test_no_arguments_prints_help():
    result = invoke()
    assert "list" in result.output and "show" in result.output


def run_main(argv: list[str]) -> int:
    """The exit status of `bipednav ARGV` run in-process (main returns normally on success)."""
    main = top_level_main()
    try:
        main(argv)
    except SystemExit as exc:
        return 0 if exc.code is None else int(exc.code)
    return 0


def test_through_bipednav_main(tmp_path, capsys):
    assert run_main(["terrains", "list"]) == 0
    assert "hills" in capsys.readouterr().out
    out = tmp_path / "ridge.png"
    assert run_main(["terrains", "show", "ridge", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_malformed_manifest_through_main_is_one_error_line(tmp_path, capsys, monkeypatch):
    np.save(tmp_path / "mesa.npy", np.zeros((5, 5)))
    (tmp_path / "manifest.yaml").write_text("terrains:\n  mesa: {start: [0, 0]}\n")
    monkeypatch.setenv("BIPEDNAV_TERRAIN_PATH", str(tmp_path))
    assert run_main(["terrains", "show", "mesa", "--out", str(tmp_path / "x.png")]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {tmp_path / 'manifest.yaml'}: malformed terrain manifest")
    assert not (tmp_path / "x.png").exists()


def test_unknown_name_through_main_is_one_error_line(tmp_path, capsys):
    assert run_main(["terrains", "show", "atlantis", "--out", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: unknown terrain 'atlantis'; available: ")
    assert "BIPEDNAV_TERRAIN_PATH" in lines[0]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_an_output_file_is_never_put_in_place_of_a_device_or_pipe_and_a_link_is_written_through(tmp_path):
    from bipednav_cli.outputs import atomic_file

    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    result = invoke("show", "hills", "--out", str(fifo))  # refused as a usage error, before any work
    assert result.exit_code == 2 and "not a regular file" in result.output
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    with pytest.raises(OutputError, match="not a regular file"):
        with atomic_file(fifo) as tmp:
            tmp.write_text("x")
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and [p.name for p in tmp_path.iterdir()] == ["pipe.png"]

    target = tmp_path / "target.png"
    target.write_text("old")
    link = tmp_path / "link.png"
    link.symlink_to(target.name)
    with atomic_file(link) as tmp:
        tmp.write_text("new")
    assert link.is_symlink() and target.read_text() == "new"


@pytest.mark.parametrize("value", ["-1", "0", "nan"])
def test_z_safe_must_be_a_positive_height(tmp_path, value):
    result = invoke("show", "hills", "--out", str(tmp_path / "x.png"), "--z-safe", value)
    assert result.exit_code == 2 and "is not a positive height" in result.output
    assert not (tmp_path / "x.png").exists()
