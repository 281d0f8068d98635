"""Options of several numbers (`--start X Y THETA`, `--goal X Y`): a value that is not a number,
or one too few, is a one-line usage error that says how many the option takes and what it got."""

from __future__ import annotations

import pytest
from cli_helpers import run_cli


@pytest.mark.parametrize("command", ["plan", "simulate"])
@pytest.mark.parametrize("given, expected", [
    (["--start", "1", "2"], "Invalid value for '--start': it takes 3 numbers; got '1 2 --out'"),
    (["--start", "1", "x", "0"], "Invalid value for '--start': it takes 3 numbers; got '1 x 0'"),
    (["--goal", "4"], "Invalid value for '--goal': it takes 2 numbers; got '4 --out'"),
    (["--start", "9", "9", "9", "--start", "1", "y", "0"], "Invalid value for '--start': it takes 3 numbers; got '1 y 0'"),
])
def test_a_short_or_wrong_number_list_says_what_it_takes(command, given, expected, tmp_path, capsys):
    out = tmp_path / "o"
    code, _, err = run_cli([command, *given, "--out", str(out)], capsys)
    assert code == 2
    assert err.strip() == f"error: {expected} (see 'bipednav {command} --help')"
    assert not out.exists()


def test_a_non_finite_position_keeps_its_own_message(tmp_path, capsys):
    code, _, err = run_cli(["plan", "--goal", "1", "inf", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "1.0 inf is not a finite position" in err
