"""A real browser plays the HTML replay: headless Chromium, offline, and the arm is visible."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import rgb_to_hsv
from PIL import Image
from viz_helpers import ARM, make_result, no_leftover_processes  # noqa: F401 - a fixture

from softmpc.model.actuators import PressureLag
from softmpc.viz.browser import CHROMIUM_FLAGS as BROWSER_FLAGS
from softmpc.viz.live import LiveViewer
from softmpc.viz.replay import write_replay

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


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_replay_shows_the_arm_in_chromium(tmp_path: Path) -> None:
    page = write_replay(make_result(), ARM, tmp_path / "replay.html")
    png = tmp_path / "shot.png"
    chromium_screenshot(page.resolve().as_uri(), png, tmp_path / "profile")
    rgb = np.asarray(Image.open(png).convert("RGB"))
    assert rgb.shape == (WINDOW[1], WINDOW[0], 3)
    orange = arm_coloured(rgb)
    rows, cols = np.nonzero(orange)
    # The arm (a 144 mm arm framed to fill the view) covers thousands of pixels...
    assert orange.sum() > 3000, f"only {orange.sum()} arm-coloured pixels"
    # ...in the middle of the picture, where the framing puts the motion...
    assert WINDOW[0] * 0.25 < cols.mean() < WINDOW[0] * 0.75
    assert WINDOW[1] * 0.15 < rows.mean() < WINDOW[1] * 0.85
    # ...standing upright: taller than wide, as the paper's arm bends by less than 1 rad.
    assert np.ptp(rows) > np.ptp(cols)
    # The sky has none of it (the colour test does not match meshcat's background).
    assert not orange[: WINDOW[1] // 8, : WINDOW[0] // 8].any()
    # An ideal-torque run is all orange: no pressure colour.
    assert pressure_coloured(rgb).sum() < 50, f"{pressure_coloured(rgb).sum()} red pixels"


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_replay_shows_a_pressurised_segment_in_its_pressure_colour(tmp_path: Path) -> None:
    result = make_result(duration=1.0)
    z = np.zeros((result.t.shape[0], ARM.n_segments))
    z[:, 0] = 150e3  # the base segment's chamber at p_max, the tip's at the atmosphere
    arm = dataclasses.replace(ARM, actuator=PressureLag(p_max=150e3))
    page = write_replay(
        dataclasses.replace(result, z=z), arm, tmp_path / "replay.html", show_reference=False
    )
    png = tmp_path / "shot.png"
    chromium_screenshot(page.resolve().as_uri(), png, tmp_path / "profile")
    rgb = np.asarray(Image.open(png).convert("RGB"))
    red, orange = pressure_coloured(rgb), arm_coloured(rgb)
    assert red.sum() > 1500, f"only {red.sum()} pressure-coloured pixels"
    assert orange.sum() > 1500, f"only {orange.sum()} rest-coloured pixels"
    # The red is the base segment, below the orange tip segment (rows grow downwards)...
    assert np.nonzero(red)[0].mean() > np.nonzero(orange)[0].mean() + 50
    # ...and nowhere in the sky.
    assert not red[: WINDOW[1] // 8, : WINDOW[0] // 8].any()


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_live_viewer_shows_the_arm_in_chromium(tmp_path: Path) -> None:
    png = tmp_path / "live.png"
    with LiveViewer(ARM) as live:
        live.show([0.5, 0.6], [0.35, 0.45])
        chromium_screenshot(
            live.url, png, tmp_path / "profile", budget_ms=3000, network=LOOPBACK_ONLY
        )
    orange = arm_coloured(np.asarray(Image.open(png).convert("RGB")))
    rows, cols = np.nonzero(orange)
    # The live view frames the whole reach of the arm, so the arm is smaller than in a replay.
    assert orange.sum() > 1500, f"only {orange.sum()} arm-coloured pixels"
    # Bent by 1.1 rad in all towards +x: the top of the arm is right of its base.
    top, bottom = rows < np.percentile(rows, 10), rows > np.percentile(rows, 90)
    assert cols[top].mean() > cols[bottom].mean() + 20


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_live_viewer_shows_a_pressurised_segment_in_its_pressure_colour(tmp_path: Path) -> None:
    result = make_result(duration=0.2)
    z = np.zeros((result.t.shape[0], ARM.n_segments))
    z[:, 1] = 150e3  # the tip segment's chamber at p_max, the base's at the atmosphere
    arm = dataclasses.replace(ARM, actuator=PressureLag(p_max=150e3))
    png = tmp_path / "live.png"
    with LiveViewer(arm, show_reference=False) as live:
        live.play(dataclasses.replace(result, z=z))  # ends on its last frame, colours kept
        chromium_screenshot(
            live.url, png, tmp_path / "profile", budget_ms=3000, network=LOOPBACK_ONLY
        )
    rgb = np.asarray(Image.open(png).convert("RGB"))
    red, orange = pressure_coloured(rgb), arm_coloured(rgb)
    assert red.sum() > 500, f"only {red.sum()} pressure-coloured pixels"
    assert orange.sum() > 500, f"only {orange.sum()} rest-coloured pixels"
    # The red is the tip segment, above the orange base segment (rows grow downwards).
    assert np.nonzero(red)[0].mean() < np.nonzero(orange)[0].mean() - 50
