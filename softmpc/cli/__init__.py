"""The command line, ``softmpc`` (layer 8): a thin layer over the library."""

from softmpc.cli.commands import get_argument_parser, main

__all__ = ["get_argument_parser", "main"]
