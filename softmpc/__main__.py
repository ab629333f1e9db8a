"""``python -m softmpc``: the same as the ``softmpc`` command."""

import sys

from softmpc.cli import main

sys.exit(main())
