"""What the viewers' servers share: Ctrl-C during a play, their ports and addresses, and
the server processes they own.

The meshcat live viewer (:mod:`softmpc.viz.live`) and the Foxglove viewers
(:mod:`softmpc.viz.foxglove`, :mod:`softmpc.viz.foxglove_live`) serve on 127.0.0.1 and play
until Ctrl-C; the meshcat viewer and the live Foxglove stream run their server in a process
of their own, which announces its address on its output (:func:`read_announced`) and is
ended by :func:`stop_process`.
"""

from __future__ import annotations

import contextlib
import select
import signal
import subprocess
import threading
import time
from collections.abc import Iterator, Sequence
from typing import IO

import numpy as np

from softmpc._validation import is_loopback
from softmpc.errors import InvalidParameterError, SoftMPCError, SoftMPCTypeError

__all__ = [
    "LOOPBACK",
    "STOP_TIMEOUT",
    "check_host",
    "check_port",
    "ctrl_c_raises",
    "read_announced",
    "stop_process",
]

LOOPBACK = "127.0.0.1"
"""The address the viewers' servers listen on unless told otherwise."""

STOP_TIMEOUT = 5.0
"""How long a server process has to end after SIGTERM before it is killed [s]."""


@contextlib.contextmanager
def ctrl_c_raises() -> Iterator[None]:
    """Within the block, Ctrl-C (SIGINT) raises KeyboardInterrupt; the handler is put back after.

    Python raises KeyboardInterrupt only while SIGINT's handler is its own. A process can
    start with SIGINT ignored (a POSIX shell starts a background job ``cmd &`` so, when it
    has no job control, and Python keeps it) or earlier code may have set it to be ignored
    or to the system default: a looping play would then never end on Ctrl-C, or the
    process would die without ending its server. So for these two dispositions Python's
    handler is installed for the block and the previous one restored on leaving it,
    whatever happens inside. A handler installed from Python (someone's own choice of what
    Ctrl-C means) is left alone, and so is everything outside the main thread, where
    handlers cannot be set (the viewers' ``stop`` ends a play from there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous not in (signal.SIG_IGN, signal.SIG_DFL):
        yield
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def check_port(port: int, *, allow_zero: bool = False) -> int:
    """``port`` as an int in [1, 65535] (0 too, "a free one", with ``allow_zero``).

    Raises:
        SoftMPCTypeError: not an integer. InvalidParameterError: out of range.
    """
    if isinstance(port, bool) or not isinstance(port, int | np.integer):
        raise SoftMPCTypeError(f"port must be an integer, got {type(port).__name__} {port!r}")
    low = 0 if allow_zero else 1
    if not low <= int(port) <= 65535:
        raise InvalidParameterError(f"port must be in [{low}, 65535], got {port}")
    return int(port)


def check_host(host: str, *, allow_remote: bool) -> str:
    """``host`` if it is a loopback address (or ``localhost``), any other only with
    ``allow_remote``.

    Raises:
        InvalidParameterError: a non-loopback host without ``allow_remote``.
    """
    if not is_loopback(host) and not allow_remote:
        raise InvalidParameterError(
            f"the server's host must be a loopback address ({LOOPBACK}) unless remote "
            f"clients are allowed explicitly (allow_remote, --allow-remote), got {host!r}"
        )
    return host


def stop_process(process: subprocess.Popen[bytes], log: IO[bytes]) -> None:
    """Terminate a server process and wait for it; close its output and ``log``.

    It is killed if it does not stop within :data:`STOP_TIMEOUT`, or if a second Ctrl-C
    interrupts the wait: this runs once (a finalizer), so it must not return with the
    server still running.
    """
    try:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    except KeyboardInterrupt:
        process.kill()
        process.wait()
        raise
    finally:
        if process.stdout is not None:
            process.stdout.close()
        log.close()


def read_announced(
    process: subprocess.Popen[bytes],
    log: IO[bytes],
    keys: Sequence[str],
    timeout: float,
    what: str,
) -> dict[str, str]:
    """Read ``key=value`` lines for every key of ``keys`` from a server's stdout.

    Args:
        process: the server, started with ``stdout=PIPE`` unbuffered.
        log: the file its stderr goes to (its last lines go into the error).
        keys: the keys to wait for (other lines are skipped).
        timeout: how long to wait for all of them [s].
        what: the server's name in the error ("meshcat server").

    Raises:
        SoftMPCError: the server exited or did not announce them in time.
    """
    stdout = process.stdout
    if stdout is None:  # not reachable: the servers are started with stdout=PIPE
        raise SoftMPCError(f"the {what} has no output to read its address from")
    found: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    while len(found) < len(keys):
        remaining = deadline - time.monotonic()
        ready = remaining > 0 and select.select([stdout], [], [], remaining)[0]
        line = stdout.readline() if ready else b""
        if not line:
            log.seek(0)
            detail = log.read().decode("utf-8", "replace").strip().splitlines()[-5:]
            state = "exited" if process.poll() is not None else f"did not start in {timeout} s"
            raise SoftMPCError(f"the {what} {state}: " + (" | ".join(detail) or "no output"))
        key, _, value = line.decode("utf-8", "replace").strip().partition("=")
        if key in keys:
            found[key] = value
    return found
