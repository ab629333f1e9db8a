"""What tests/test_hostile.py needs: running the command in a fresh folder under a time
bound, the contract every outcome must hold, and TOML text of generated values.

:func:`invoke` runs ``softmpc.cli.main(argv)`` in-process in a folder of its own, stopping
it (as Ctrl-C would) when it runs past its bound; :func:`check_contract` checks what
docs/errors.md promises of every command whatever its input.
"""

from __future__ import annotations

import _thread
import contextlib
import io
import json
import math
import os
import threading
import time
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from softmpc.cli import main

PARTIAL_MARKS = (".partial-", ".old-", ".softmpc-probe-")
"""Names of the temporary files and folders softmpc writes beside its outputs."""


@dataclass(frozen=True)
class Outcome:
    """What one command did."""

    argv: tuple[str, ...]
    code: int
    out: str
    err: str
    elapsed: float
    """Wall time [s]."""
    created: frozenset[str]
    """Files and folders in the example's folder that were not there before."""

    def __str__(self) -> str:
        return (
            f"softmpc {' '.join(map(repr, self.argv))} -> exit {self.code} in "
            f"{self.elapsed:.2f} s\nstdout: {self.out[-800:]!r}\nstderr: {self.err!r}"
        )


def _entries(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def invoke(argv: Iterable[str], folder: Path, bound: float) -> Outcome:
    """Run ``softmpc argv`` in ``folder`` (its working folder), interrupted after ``bound``
    seconds (it then ends with exit code 130, as on Ctrl-C)."""
    args = tuple(argv)
    before = _entries(folder)
    out, err = io.StringIO(), io.StringIO()
    done = threading.Event()

    def watchdog() -> None:
        if not done.wait(bound):
            _thread.interrupt_main()

    guard = threading.Thread(target=watchdog, daemon=True)
    start = time.perf_counter()
    with (
        contextlib.chdir(folder),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(),
    ):
        # As on the command line (Python's default filters): a warning is printed, not
        # raised (the suite's "error" filter would turn a library's RuntimeWarning into an
        # internal error here), and deprecations of imported modules are not shown.
        warnings.simplefilter("default")
        for quiet in (
            DeprecationWarning,
            PendingDeprecationWarning,
            ImportWarning,
            ResourceWarning,
        ):
            warnings.filterwarnings("ignore", category=quiet)
        guard.start()
        try:
            code = main(list(args))
        finally:
            done.set()
            guard.join()
    elapsed = time.perf_counter() - start
    created = frozenset(_entries(folder) - before)
    return Outcome(args, code, out.getvalue(), err.getvalue(), elapsed, created)


def check_contract(
    outcome: Outcome, folder: Path, *, names: Iterable[str], bound: float, partial_ok: bool = False
) -> str:
    """Check what every command promises; return ``"refused"`` or ``"accepted"``.

    Exit 0 (or 3: ran, with failures recorded), or exit 2 with one ``softmpc: error:`` line
    that names one of ``names`` (the spoiled input) and nothing written; never exit 1;
    within ``bound`` seconds; no partial output anywhere in ``folder``.
    """
    assert outcome.code != 1, f"internal error:\n{outcome}"
    assert outcome.code != 130, f"ran past its bound of {bound} s:\n{outcome}"
    assert outcome.code in (0, 2, 3), f"unexpected exit code:\n{outcome}"
    assert outcome.elapsed < bound, f"took longer than {bound} s:\n{outcome}"
    leftovers = [e for e in _entries(folder) if any(m in e for m in PARTIAL_MARKS)]
    assert not leftovers, f"partial output {leftovers}:\n{outcome}"
    lines = outcome.err.strip().splitlines()
    if outcome.code == 2:
        assert len(lines) == 1, f"a refusal must be one line:\n{outcome}"
        line = lines[0]
        assert line.startswith("softmpc"), f"not an error line:\n{outcome}"
        assert ": error: " in line, f"not an error line:\n{outcome}"
        assert "internal error" not in line, str(outcome)
        wanted = [n for n in names if n]
        assert any(n in line for n in wanted), f"the error names none of {wanted}:\n{outcome}"
        assert partial_ok or not outcome.created, f"refused, yet wrote {sorted(outcome.created)}"
        return "refused"
    others = [ln for ln in lines if not ln.startswith("softmpc: warning: ")]
    if outcome.code == 3:
        assert len(others) == 1, str(outcome)
        assert "points failed" in others[0], str(outcome)
    else:
        assert not others, f"exit 0 with messages on stderr:\n{outcome}"
    return "accepted"


def metrics_of(stdout: str) -> dict[str, Any]:
    """The JSON metrics ``softmpc run`` prints after its first line."""
    data: dict[str, Any] = json.loads(stdout[stdout.index("{") : stdout.rindex("}") + 1])
    return data


def all_finite(value: object) -> bool:
    """Every number in a JSON value is finite (None, for a metric left undefined, is fine)."""
    if isinstance(value, Mapping):
        return all(all_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(all_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


# ---- TOML text of generated values --------------------------------------------------------


def toml_value(value: object) -> str:
    """``value`` as a TOML value (floats exactly, nan and inf included)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string (JSON's escapes are TOML's)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return (
            "{"
            + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items())
            + "}"
        )
    raise TypeError(f"no TOML for {value!r}")


def toml_table(name: str | None, table: Mapping[str, object], array: bool = False) -> str:
    """``[name]`` (``[[name]]`` with ``array``) and its ``key = value`` lines."""
    head = "" if name is None else (f"[[{name}]]\n" if array else f"[{name}]\n")
    return head + "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in table.items())


def write(folder: Path, name: str, text: str | bytes) -> Path:
    """Write a file of the example; return its path."""
    path = folder / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def new_folder(base: Path, counter: list[int]) -> Path:
    """A fresh, empty folder for one example."""
    counter[0] += 1
    folder = base / f"example{counter[0]}"
    folder.mkdir()
    os.chmod(folder, 0o755)
    return folder
