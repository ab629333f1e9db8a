"""The ``softmpc`` command: the parser of every subcommand, and how errors are reported.

Each subcommand is one module of :mod:`softmpc.cli` with ``add_parser(subparsers)``
(building its parser with :func:`softmpc.cli.common.add_command_parser`, which adds the
common ``--arm`` and ``--debug`` options) and ``run(args) -> int``; :data:`COMMANDS` lists
them, so adding a command is one module and one entry.

Before a command runs, :func:`softmpc.cli.options.check_paths` refuses the outputs it
could not write or that would destroy something (docs/errors.md, "The command-line
contract").

Exit codes: 0 success; 2 bad usage or bad input (every argparse error and every
:class:`softmpc.SoftMPCError` becomes one line on stderr, no traceback); 3 the command ran
but what it ran failed in part (``control``: the watchdog stopped the run; ``sweep``: points
failed); 1 anything else (one line and a hint to use ``--debug``, which shows the
traceback); 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from softmpc.cli import (
    bench,
    control,
    device_sim,
    excite,
    fit,
    info,
    reproduce,
    run,
    sweep,
    urdf,
    view,
)
from softmpc.cli.common import PROG, ArgumentParser, UsageError
from softmpc.cli.options import check_paths
from softmpc.errors import OutputExistsError, SoftMPCError, SoftMPCWarning

__all__ = ["COMMANDS", "get_argument_parser", "main"]

RunCommand = Callable[[argparse.Namespace], int]

COMMANDS: dict[str, ModuleType] = {
    "reproduce": reproduce,
    "run": run,
    "urdf": urdf,
    "info": info,
    "sweep": sweep,
    "view": view,
    "bench": bench,
    "fit": fit,
    "excite": excite,
    "control": control,
    "device-sim": device_sim,
}
"""Subcommand name -> its module (``add_parser(subparsers)``, ``run(args) -> int``)."""


def get_argument_parser() -> argparse.ArgumentParser:
    """The ``softmpc`` parser with every subcommand of :data:`COMMANDS`."""
    from softmpc import __version__

    parser = ArgumentParser(
        prog=PROG,
        description="softmpc: model-based control of multi-segment soft bending actuators.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    parser.add_argument("--arm", type=Path, metavar="FILE", help="the arm as a TOML file")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS.values():
        command.add_parser(subparsers).set_defaults(run=command.run)
    return parser


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``softmpc`` command.

    Args:
        argv: the arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 success, 2 bad usage or input, 3 ran but failed in part, 1 other
        errors (a bug), 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = get_argument_parser()
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{_one_line(exc)} (see {PROG} --help)", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help and --version exit through argparse
        return exc.code if isinstance(exc.code, int) else 0
    command: RunCommand = args.run
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default", SoftMPCWarning)
            previous = warnings.showwarning
            warnings.showwarning = _show_warning
            try:
                check_paths(args)
                return command(args)
            finally:
                warnings.showwarning = previous
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except OutputExistsError as exc:
        _report(exc, debug)
        hint = "" if getattr(args, "force", True) else " (use --force to replace it)"
        print(f"{PROG}: error: {_one_line(exc)}{hint}", file=sys.stderr)
        return 2
    except SoftMPCError as exc:
        _report(exc, debug)
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        _report(exc, debug)
        print(
            f"{PROG}: internal error: {type(exc).__name__}: {_one_line(exc)}"
            f"{'' if debug else ' (run again with --debug for the traceback)'}",
            file=sys.stderr,
        )
        return 1


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """softmpc's own warnings as one line, ``softmpc: warning: ...``; others as Python's."""
    if issubclass(category, SoftMPCWarning):
        print(f"{PROG}: warning: {_one_line(Exception(str(message)))}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _report(exc: BaseException, debug: bool) -> None:
    if debug:
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
