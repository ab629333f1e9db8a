"""The command line, ``softmpc`` (layer 8): a thin layer over the library.

One module per subcommand (``reproduce``, ``run``, ``info``, ``urdf``, ``view``,
``sweep``, ``bench``), each with ``add_parser(subparsers)`` and ``run(args) -> int``;
:mod:`softmpc.cli.common` holds what they share and :mod:`softmpc.cli.app` the parser
and the error reporting.
"""

from softmpc.cli.app import get_argument_parser, main

__all__ = ["get_argument_parser", "main"]
