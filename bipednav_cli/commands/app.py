"""The `bipednav` command: a thin typer shell over the library, with one error boundary."""

from __future__ import annotations

import sys
from typing import Annotated, Optional

import typer

from .. import __version__
from ..errors import BipednavError

INTERRUPTED = 130
"""The exit code of an interrupted command (128 + SIGINT, as a shell reports it)."""

app = typer.Typer(
    name="bipednav",
    help="Compare terrain-mapping Gaussian processes and locomotion-aware planners for a biped.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"bipednav {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """Compare terrain-mapping Gaussian processes and locomotion-aware planners for a biped."""


def _register() -> None:
    from . import benchmark_cmd, map_cmd, plan_cmd, report_cmd, simulate_cmd, terrains

    app.add_typer(terrains.app, name="terrains")
    app.command("map")(map_cmd.map_command)
    app.command("plan")(plan_cmd.plan_command)
    app.command("simulate")(simulate_cmd.simulate_command)
    app.command("benchmark")(benchmark_cmd.benchmark_command)
    app.command("report")(report_cmd.report_command)
    from . import train_cmd

    app.command("train-model-error")(train_cmd.train_model_error_command)


_register()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: domain errors become `error: ...` on stderr and exit code 1; usage
    errors one such line (naming the command's --help) and exit code 2."""
    from ..runtime import enable_compilation_cache, enable_float64, keep_freed_memory

    keep_freed_memory()
    enable_float64()
    enable_compilation_cache()
    try:
        # Outside standalone mode typer returns an exit code rather than raising it: an explicit
        # typer.Exit(code), and 130 for a KeyboardInterrupt, which it turns into Exit(130).
        code = app(args=argv, prog_name="bipednav", standalone_mode=False)
    except BipednavError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except KeyboardInterrupt:  # one raised outside typer's own handling
        code = INTERRUPTED
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        sys.exit(1)
    except typer.TyperException as exc:  # usage errors arrive here in non-standalone mode
        message = getattr(exc, "format_message", None)
        if message is None:
            raise
        text = message()  # empty where click printed the help itself (a group without arguments)
        text = _numbers_message(exc, argv) or text
        if text:
            typer.echo(f"error: {text} (see '{_command_path(exc, argv)} --help')", err=True)
        sys.exit(getattr(exc, "exit_code", 2))
    if isinstance(code, int) and code != 0:
        if code == INTERRUPTED:
            typer.echo("error: interrupted", err=True)
        sys.exit(code)


def _numbers_message(exc, argv: list[str] | None) -> str | None:
    """For an option of several numbers (`--start X Y THETA`, `--goal X Y`) whose values did not
    parse, a message that says how many it takes and shows what it got (the parser's own names
    neither, and one value too few takes the next option's name as a number); None otherwise."""
    param = getattr(exc, "param", None)
    nargs = getattr(param, "nargs", 1)
    if not isinstance(nargs, int) or nargs < 2 or "valid number" not in exc.format_message():
        return None
    words = sys.argv[1:] if argv is None else argv
    flags = [w for w in getattr(param, "opts", ()) if w in words]
    if not flags:
        return None
    at = len(words) - 1 - words[::-1].index(flags[0])
    got = " ".join(words[at + 1:at + 1 + nargs])
    return f"Invalid value for '{flags[0]}': it takes {nargs} numbers; got '{got}'"


def _command_path(exc, argv: list[str] | None) -> str:
    """"bipednav SUBCOMMAND" of the command a usage error arose in: its context's, or, where the
    parser failed before making one (an option missing its value), the subcommands named first
    on the command line."""
    ctx = getattr(exc, "ctx", None)
    if ctx is not None:
        return ctx.command_path
    words, command = ["bipednav"], typer.main.get_command(app)
    for arg in sys.argv[1:] if argv is None else argv:
        sub = getattr(command, "commands", {}).get(arg)
        if sub is None:
            break
        words.append(arg)
        command = sub
    return " ".join(words)
