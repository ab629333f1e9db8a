"""What the viewers' servers share: Ctrl-C during a play, their ports and addresses.

The meshcat live viewer (:mod:`softmpc.viz.live`) and the Foxglove viewer
(:mod:`softmpc.viz.foxglove`) both serve on 127.0.0.1 and play a run until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import ipaddress
import signal
import threading
from collections.abc import Iterator

import numpy as np

from softmpc.errors import InvalidParameterError, SoftMPCTypeError

__all__ = ["LOOPBACK", "check_host", "check_port", "ctrl_c_raises"]

LOOPBACK = "127.0.0.1"
"""The address the viewers' servers listen on unless told otherwise."""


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
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback and not allow_remote:
        raise InvalidParameterError(
            f"the server's host must be a loopback address ({LOOPBACK}) unless remote "
            f"clients are allowed explicitly (allow_remote, --allow-remote), got {host!r}"
        )
    return host
