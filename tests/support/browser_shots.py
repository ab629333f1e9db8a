"""Screenshots in headless Chromium for the viewer tests, and the pixel masks they count:
the arm's orange, the full-pressure red and the force arrows' green."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
from matplotlib.colors import rgb_to_hsv

from softmpc.viz.browser import CHROMIUM_FLAGS as BROWSER_FLAGS

CHROMIUM = shutil.which("chromium")
WINDOW = (800, 600)

# The library's flags (SwiftShader WebGL without a GPU or display), less its network rule:
# each screenshot here chooses its own, offline or loopback only.
CHROMIUM_FLAGS = tuple(f for f in BROWSER_FLAGS if not f.startswith("--host-resolver-rules"))
OFFLINE = "--host-resolver-rules=MAP * ~NOTFOUND"  # no host name resolves: no network at all
LOOPBACK_ONLY = OFFLINE + ", EXCLUDE 127.0.0.1"  # only the live viewer's own server


def chromium_screenshot(
    url: str, png: Path, profile: Path, *, budget_ms: int = 4000, network: str = OFFLINE
) -> None:
    """Open ``url`` in headless Chromium and save a screenshot of it to ``png``.

    ``--virtual-time-budget`` lets the page run that long (in virtual time) before the
    shot, so the viewer has loaded its commands and the animation has started.
    """
    command = [
        CHROMIUM or "chromium",
        *CHROMIUM_FLAGS,
        network,
        f"--user-data-dir={profile}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--virtual-time-budget={budget_ms}",
        f"--screenshot={png}",
        url,
    ]
    process = subprocess.Popen(
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # its own process group, so all its helpers can be ended
    )
    try:
        # Well within the suite's per-test timeout, so that the group is killed below even
        # when chromium hangs (a run ended by the timeout would leave it running).
        output, _ = process.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert png.exists(), f"chromium wrote no screenshot:\n{output.decode(errors='replace')[-2000:]}"


def arm_coloured(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the arm's saturated orange (scene.ARM_COLOR), lit or seen through the ghost."""
    hsv = rgb_to_hsv(rgb.astype(float) / 255.0)
    hue = hsv[..., 0] * 360.0
    return (hue > 15.0) & (hue < 45.0) & (hsv[..., 1] > 0.5) & (hsv[..., 2] > 0.45)


def pressure_coloured(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the full-pressure red (scene.PRESSURE_COLOR, hue 350°), lit."""
    hsv = rgb_to_hsv(rgb.astype(float) / 255.0)
    hue = hsv[..., 0] * 360.0
    return ((hue > 335.0) | (hue < 5.0)) & (hsv[..., 1] > 0.6) & (hsv[..., 2] > 0.3)


def force_coloured(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the contact force arrows' green (environment.FORCE_COLOR, hue 145°), lit
    or seen through a translucent obstacle."""
    hsv = rgb_to_hsv(rgb.astype(float) / 255.0)
    hue = hsv[..., 0] * 360.0
    return (hue > 120.0) & (hue < 170.0) & (hsv[..., 1] > 0.45) & (hsv[..., 2] > 0.3)
