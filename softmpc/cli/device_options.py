"""The options both ends of the real-time link take: ``--rate``, ``--allow-remote``, ``--priority``.

Shared by ``softmpc control`` and ``softmpc device-sim``: :func:`add_device_options` adds
them, :func:`apply_priority` applies ``--priority``.
"""

from __future__ import annotations

import argparse

from softmpc.cli.common import positive_float

__all__ = [
    "add_device_options",
    "apply_priority",
]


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
