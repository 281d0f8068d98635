"""`--out` on every command: an empty path and, for a file option, a folder are usage errors that
write nothing."""

from __future__ import annotations

import os

import pytest
from cli_helpers import run_cli

COMMANDS = (["plan"], ["simulate"], ["map"], ["train-model-error"], ["benchmark", "--kernel", "rbf"],
            ["terrains", "show", "hills"])


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: a[0] if a[0] != "terrains" else "terrains-show")
@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_out_is_refused_and_nothing_is_written(argv, empty, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli([*argv, "--out", empty], capsys)
    assert code == 2
    assert "Invalid value for '--out': needs a path; got an empty string" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv", [["report", "SWEEP"], ["terrains", "show", "hills"]], ids=["report", "terrains-show"])
def test_a_folder_is_refused_where_out_names_a_file(argv, tmp_path, capsys):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    argv = [str(tmp_path) if a == "SWEEP" else a for a in argv]
    code, _, err = run_cli([*argv, "--out", str(folder)], capsys)
    assert code == 2
    assert f"{folder} is a folder; give a file name" in err
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("argv", [["report", "SWEEP"], ["terrains", "show", "hills"]], ids=["report", "terrains-show"])
def test_a_pipe_is_refused_where_out_names_a_file_and_nothing_is_written_beside_it(argv, tmp_path, capsys):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    pipe = tmp_path / "pipe.png"
    os.mkfifo(pipe)
    argv = [str(sweep) if a == "SWEEP" else a for a in argv]
    code, _, err = run_cli([*argv, "--out", str(pipe)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{pipe} is not a regular file (a device or a pipe); give a file name" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.png", "sweep"]


@pytest.mark.parametrize("name", ["x.jpg", "noext", "x.png.txt"])
def test_terrains_show_takes_only_a_png_name(name, tmp_path, capsys):
    code, _, err = run_cli(["terrains", "show", "hills", "--out", str(tmp_path / name)], capsys)
    assert code == 2 and f"does not end in .png; the figure is written as PNG" in err
    assert list(tmp_path.iterdir()) == []
    code, _, err = run_cli(["terrains", "show", "hills", "--out", str(tmp_path / "x.PNG")], capsys)
    assert code == 0, err
    assert (tmp_path / "x.PNG").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
