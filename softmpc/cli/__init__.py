"""The command line, ``softmpc`` (layer 8): a thin layer over the library.

One module per subcommand (``reproduce``, ``run``, ``info``, ``urdf``, ``view``,
``sweep``, ``bench``, ``fit``, ``excite``, ``control``, ``device-sim``), each with
``add_parser(subparsers)`` and ``run(args) -> int``; :mod:`softmpc.cli.common` holds the
scenario and simulation options they share, :mod:`softmpc.cli.options` the options
defined once (outputs and ``--force``, inputs, ``--controller``) and the output checks
made before every command, and :mod:`softmpc.cli.app` the parser and the error reporting.
"""

from softmpc.cli.app import get_argument_parser, main

__all__ = ["get_argument_parser", "main"]
