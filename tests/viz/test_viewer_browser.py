"""A real browser plays the HTML replay: headless Chromium, offline, and the arm is visible."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from browser_shots import (
    CHROMIUM,
    LOOPBACK_ONLY,
    WINDOW,
    arm_coloured,
    chromium_screenshot,
    force_coloured,
    pressure_coloured,
)
from PIL import Image
from viz_helpers import (  # noqa: F401 - no_leftover_processes is a fixture
    ARM,
    make_contact_result,
    make_result,
    no_leftover_processes,
)

from softmpc.model.actuators import PressureLag
from softmpc.viz.browser import browser_frames
from softmpc.viz.live import LiveViewer
from softmpc.viz.replay import replay_html, write_replay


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
def test_replay_shows_the_force_arrows_only_while_touching() -> None:
    # meshcat's renderer seeks the replay's animation: the arrows' .visible and .scale
    # tracks must play in three.js, not just be in the page.
    html = replay_html(make_contact_result(duration=2.0), ARM, show_reference=False)
    times = np.array([0.3, 0.6, 1.5])  # nothing touches; the box pair; the wall pair
    before, box, wall = browser_frames(html, times, WINDOW)
    assert force_coloured(before).sum() == 0
    for shot in (box, wall):
        assert force_coloured(shot).sum() > 100, force_coloured(shot).sum()
        assert arm_coloured(shot).sum() > 3000
    # The wall's arrow (|f| = 1.1 N, 11 cm) is longer than the box's (0.3 N, 3 cm).
    assert force_coloured(wall).sum() > 2 * force_coloured(box).sum()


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
