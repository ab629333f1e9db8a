"""What the tests that start a process share: ending it, whatever state it is in."""

from __future__ import annotations

import signal
import subprocess


def stop_process(process: subprocess.Popen[str], timeout: float = 20.0) -> tuple[str, str]:
    """SIGTERM (a device prints its counters and ends), then the process's remaining
    (stdout, stderr); killed if it has not ended within ``timeout`` [s], so no test leaves
    it running."""
    process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return out or "", err or ""
