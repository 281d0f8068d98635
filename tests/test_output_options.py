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
