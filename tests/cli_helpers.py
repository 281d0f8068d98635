"""Running the real `bipednav` entry point inside a test."""

from __future__ import annotations

import pytest

from bipednav_cli.commands.app import main


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of `bipednav ARGV` through `main`, as a user would see them."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    out = capsys.readouterr()
    return exc.value.code or 0, out.out, out.err
