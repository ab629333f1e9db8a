"""The options both ends of the real-time link take: ``--rate``, ``--allow-remote``, ``--priority``.

Shared by ``softmpc control`` and ``softmpc device-sim``: :func:`add_device_options` adds
them, :func:`apply_priority` applies ``--priority``; :func:`port_number`,
:func:`non_negative_int` and :func:`non_negative_float` are argparse types that refuse a
bad value with a one-line usage error.
"""

from __future__ import annotations

import argparse

from softmpc.cli.common import positive_float

__all__ = [
    "add_device_options",
    "apply_priority",
    "non_negative_float",
    "non_negative_int",
    "port_number",
]


def _integer(text: str, low: int, high: int | None, what: str) -> int:
    """``text`` as an integer in [low, high] (high None: no upper bound), else a usage error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if value < low or (high is not None and value > high):
        bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise argparse.ArgumentTypeError(f"expected {what} {bounds}, got {value}")
    return value


def port_number(text: str) -> int:
    """argparse type: a UDP port, an integer in [0, 65535] (0: any free one)."""
    return _integer(text, 0, 65535, "a port number")


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _integer(text, 0, None, "an integer")


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def add_device_options(
    parser: argparse.ArgumentParser, *, rate_help: str, remote_help: str
) -> None:
    """Add ``--rate HZ`` (default 1000), ``--allow-remote`` and ``--priority P``."""
    parser.add_argument(
        "--rate",
        type=positive_float,
        default=1000.0,
        metavar="HZ",
        help=f"{rate_help} [Hz] (default 1000)",
    )
    parser.add_argument("--allow-remote", action="store_true", help=remote_help)
    parser.add_argument(
        "--priority", type=int, default=None, metavar="P",
        help="run under the real-time FIFO scheduler at priority P (1-99; Linux, needs root "
        "or CAP_SYS_NICE): keeps the deadlines on a busy machine",
    )  # fmt: skip


def apply_priority(args: argparse.Namespace) -> None:
    """Put the process under the real-time scheduler when ``--priority`` was given."""
    if args.priority is not None:
        from softmpc.realtime.clock import realtime_priority

        realtime_priority(args.priority)
