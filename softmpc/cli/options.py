"""Options several commands share, each defined once: outputs and ``--force``, inputs, the
controller, integer counts and seeds.

A command declares its outputs with :func:`add_output_option` (which also adds the one
``--force``) and its file inputs with :func:`add_input_argument` (``--arm`` is always one);
:func:`check_paths`, which :func:`softmpc.cli.main` calls before the command runs, then
refuses up front, through :func:`softmpc._atomic.check_outputs`, every output that could
not be written as asked or would destroy something: the working folder, an existing
output without ``--force``, a file where a folder is asked for, a folder that cannot be
created or written, two outputs naming one path (or one inside another's folder), and an
output that is or contains an input.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from softmpc._atomic import Output, OutputKind, check_outputs

__all__ = [
    "OutputOption",
    "add_controller_option",
    "add_input_argument",
    "add_output_option",
    "check_paths",
    "non_negative_int",
    "output_path",
    "port_number",
]

_OUTPUTS = "_outputs"
"""The namespace attribute listing a command's :class:`OutputOption` (parser defaults)."""

_INPUTS = "_inputs"
"""The namespace attribute listing a command's input options as (dest, option)."""

_FORCE = "_force_action"
"""The parser default holding the command's ``--force`` action (its help lists the outputs)."""


@dataclass(frozen=True)
class OutputOption:
    """An option naming an output of a command.

    Attributes:
        dest: the attribute of the parsed arguments holding the path.
        option: the option as typed (``--out``), for messages.
        kind: ``"file"`` or ``"folder"``.
        replace: as :attr:`softmpc._atomic.Output.replace`.
        default_from: the path when the option is not given, from the other arguments
            (None: no output then).
    """

    dest: str
    option: str
    kind: OutputKind
    replace: bool = True
    default_from: Callable[[argparse.Namespace], Path] | None = None


def output_path(text: str) -> Path:
    """argparse type: a path that is not empty (``--out ""`` is not the working folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r}")
    return Path(text)


def _integer(text: str, low: int, high: int | None, expected: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = low - 1
    if value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (a seed, a number of workers)."""
    return _integer(text, 0, None, "an integer >= 0")


def port_number(text: str) -> int:
    """argparse type: a UDP or TCP port, an integer in 0-65535 (0: any free port)."""
    return _integer(text, 0, 65535, "a port in 0-65535")


def _append_default(parser: Any, key: str, item: object) -> None:
    # An argument group shares its parser's defaults, so this works on either.
    parser.set_defaults(**{key: (*(parser.get_default(key) or ()), item)})


def add_output_option(
    parser: argparse.ArgumentParser,
    option: str = "--out",
    *,
    kind: OutputKind,
    help: str,
    metavar: str | None = None,
    required: bool = False,
    replace: bool = True,
    default_from: Callable[[argparse.Namespace], Path] | None = None,
    force: bool = True,
) -> None:
    """Add an output option and, with the first one, ``--force``.

    Args:
        parser: the command's parser.
        option: the option (``--out``, ``--html``, ``--log``).
        kind: ``"file"`` or ``"folder"``.
        help: the option's help text.
        metavar: shown in the usage (default ``DIR`` or ``FILE``).
        required: the option must be given.
        replace: as :attr:`softmpc._atomic.Output.replace`.
        default_from: as :attr:`OutputOption.default_from`.
        force: add the shared ``--force`` (False: the command defines its own, e.g. the
            sweep's, which discards a journal).
    """
    action = parser.add_argument(
        option,
        type=output_path,
        metavar=metavar or ("DIR" if kind == "folder" else "FILE"),
        required=required,
        default=None,
        help=help,
    )
    _append_default(
        parser, _OUTPUTS, OutputOption(action.dest, option, kind, replace, default_from)
    )
    if not force:
        return
    forced = parser.get_default(_FORCE)
    if forced is None:
        forced = parser.add_argument("--force", action="store_true")
        parser.set_defaults(**{_FORCE: forced})
    options = [o.option for o in parser.get_default(_OUTPUTS) if o.replace]
    forced.help = f"replace an existing {' or '.join(options)} (only once the new one is complete)"


def add_input_argument(
    parser: argparse.ArgumentParser | Any, *names: str, **kwargs: Any
) -> argparse.Action:
    """``parser.add_argument(*names, **kwargs)`` for a file the command reads.

    :func:`check_paths` refuses an output that is, or contains, such a file. ``parser`` may
    be an argument group of the command's parser.
    """
    action: argparse.Action = parser.add_argument(*names, **kwargs)
    label = action.option_strings[0] if action.option_strings else f"{action.dest} file"
    _append_default(parser, _INPUTS, (action.dest, str(label)))
    return action


def add_controller_option(
    parser: argparse.ArgumentParser, *, required: bool = False, default: str = "mpc"
) -> None:
    """``--controller NAME``: any name of :data:`softmpc.controllers.CONTROLLERS`, with
    each one's description in the help.

    Args:
        parser: the command's parser.
        required: the option must be given (no default).
        default: the controller without the option.
    """
    from softmpc.controllers import CONTROLLERS

    controllers = "; ".join(f"{e.name}: {e.description}" for e in CONTROLLERS.values())
    parser.add_argument(
        "--controller",
        required=required,
        default=None if required else default,
        choices=sorted(CONTROLLERS),
        help=f"a registered controller with its defaults ({controllers})"
        + ("" if required else f" (default: {default})"),
    )


def _paths(value: object) -> Iterator[Path]:
    if isinstance(value, Path):
        yield value
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _paths(item)
    elif isinstance(value, str):
        yield Path(value)


def check_paths(args: argparse.Namespace) -> None:
    """Refuse up front the outputs of a command that could not be written or would destroy
    something (module docstring); fill in the outputs' derived defaults.

    Raises:
        InvalidParameterError, OutputExistsError: from
            :func:`softmpc._atomic.check_outputs`, naming the options.
    """
    outputs = []
    for spec in getattr(args, _OUTPUTS, ()):
        path = getattr(args, spec.dest, None)
        if path is None and spec.default_from is not None:
            path = spec.default_from(args)
            setattr(args, spec.dest, path)
        if path is not None:
            outputs.append(Output(path, spec.kind, spec.option, spec.replace))
    if not outputs:
        return
    inputs = [
        (label, path)
        for dest, label in (("arm", "--arm"), *getattr(args, _INPUTS, ()))
        for path in _paths(getattr(args, dest, None))
    ]
    check_outputs(outputs, force=bool(getattr(args, "force", False)), inputs=inputs)
