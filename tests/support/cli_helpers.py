"""What the command-line tests share: the one line a refused command prints."""

from __future__ import annotations

import re

import pytest

ERROR_LINE = re.compile(r"softmpc( [a-z-]+)?: error: ")
"""How a refused command's line starts: ``softmpc: error:`` (a SoftMPCError) or
``softmpc <command>: error:`` (a bad option, from argparse)."""


def stderr_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one line ``main()`` wrote to stderr, asserting it is one line, no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one line ``main()`` wrote to stderr for a refused command (:data:`ERROR_LINE`), and
    no "internal error" (docs/errors.md, the command-line contract)."""
    line = stderr_line(capsys)
    assert ERROR_LINE.match(line), line
    assert "internal error" not in line
    return line
