"""Videos of a run: the file decodes, has the frames and size asked for, and shows the arm."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_shots import CHROMIUM, arm_coloured, force_coloured
from PIL import Image
from viz_helpers import (  # noqa: F401 - no_leftover_processes is a fixture
    ARM,
    BOX_CONTACT,
    WALL_CONTACT,
    WALL_PAIR,
    WALL_X,
    contact_environment,
    make_contact_result,
    make_object_result,
    make_result,
    no_leftover_processes,
    object_pose,
    wall_force,
    wall_point,
)

import softmpc
from softmpc.errors import InvalidParameterError, MissingDependencyError, SoftMPCTypeError
from softmpc.model.contact.shapes import rotation_about
from softmpc.viz.environment import FORCE_CLIP, FORCE_SCALE
from softmpc.viz.frames import PlanarRenderer
from softmpc.viz.video import render_frames, write_video

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="pip install 'softmpc[video]'")

SIZE = (320, 240)


def _mp4_frames(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    """Decode with the ffmpeg executable itself: its log gives the size, stdout the frames."""
    ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    command = [ffmpeg, "-nostdin", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    done = subprocess.run(command, capture_output=True, timeout=60, check=True)
    found = re.search(r"Video: h264.*?, (\d+)x(\d+)", done.stderr.decode(errors="replace"))
    assert found is not None, done.stderr.decode(errors="replace")[-1000:]
    width, height = int(found.group(1)), int(found.group(2))
    frames = np.frombuffer(done.stdout, dtype=np.uint8).reshape(-1, height, width, 3)
    return (width, height), list(frames)


def _gif_frames(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    frames = []
    with Image.open(path) as image:
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
        return image.size, frames


def _check_upright_then_bent(frames: list[np.ndarray]) -> None:
    """The arm shows in the first and last frames: straight first, bent towards +x last."""
    first, last = arm_coloured(frames[0]), arm_coloured(frames[-1])
    for mask in (first, last):
        assert mask.sum() > 300, f"only {mask.sum()} arm-coloured pixels"
    rows, cols = np.nonzero(first)
    assert np.ptp(rows) > 3 * np.ptp(cols)  # straight up at t = 0: a narrow upright bar
    rows, cols = np.nonzero(last)
    top, bottom = rows < np.percentile(rows, 10), rows > np.percentile(rows, 90)
    # Bent by 0.8 rad in all: the tip is right of the base (positive q bends towards +x).
    assert cols[top].mean() > cols[bottom].mean() + 15
    assert not first[: SIZE[1] // 10, : SIZE[0] // 10].any()  # the corner is background


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_matplotlib_video_decodes_with_every_frame(tmp_path: Path, suffix: str) -> None:
    result = make_result(duration=1.0)
    fps = 12.0
    path = write_video(
        result, ARM, tmp_path / f"run{suffix}", fps, renderer="matplotlib", size=SIZE
    )
    assert path == tmp_path / f"run{suffix}"
    size, frames = (_mp4_frames if suffix == ".mp4" else _gif_frames)(path)
    assert size == SIZE
    assert len(frames) == math.ceil(1.0 * fps) + 1  # first and last sample included
    assert frames[0].shape == (SIZE[1], SIZE[0], 3)
    _check_upright_then_bent(frames)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_matplotlib_frames_draw_the_reference_ghost_and_the_trace() -> None:
    result = make_result(duration=1.0)
    with_all = render_frames(result, ARM, 5.0, renderer="matplotlib", size=SIZE)
    bare = render_frames(
        result, ARM, 5.0, renderer="matplotlib", size=SIZE, show_reference=False, show_trace=False
    )
    # The ghost (translucent pale blue) and the tip's path (yellow) change pixels only
    # where they are drawn: around the arm, in blue more than in red.
    a, b = with_all[-1].astype(int), bare[-1].astype(int)
    changed = np.any(np.abs(a - b) > 30, axis=-1) & ~arm_coloured(with_all[-1])
    assert changed.sum() > 200
    bluish = changed & (a[..., 2] > a[..., 0] + 40)
    assert bluish.sum() > 0.5 * changed.sum()
    yellow = np.all(np.abs(with_all[-1].astype(int) - [0xFF, 0xF0, 0x4D]) < 40, axis=-1)
    assert yellow.sum() > 20
    assert not np.all(np.abs(bare[-1].astype(int) - [0xFF, 0xF0, 0x4D]) < 40, axis=-1).any()


def test_the_package_root_exposes_write_video() -> None:
    assert softmpc.write_video is write_video


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"path": "run.avi"}, r"must end in one of \('.mp4', '.gif'\), got '.*run.avi'"),
        ({"renderer": "povray"}, "renderer must be one of .*got 'povray'"),
        ({"size": (321, 240)}, r"two even numbers of pixels >= 16.*\(321, 240\)"),
        ({"fps": 0.0}, "fps must be > 0"),
    ],
)
def test_bad_arguments_are_refused(tmp_path: Path, kwargs: dict, match: str) -> None:
    args = {"path": "run.gif", "renderer": "matplotlib", "size": SIZE, "fps": 10.0, **kwargs}
    args["path"] = tmp_path / args["path"]
    with pytest.raises(InvalidParameterError, match=match):
        write_video(make_result(duration=0.2), ARM, **args)
    assert not list(tmp_path.iterdir())


def test_mp4_without_imageio_ffmpeg_names_the_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import raises ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'softmpc\[video\]'"):
        write_video(make_result(duration=0.2), ARM, tmp_path / "run.mp4", renderer="matplotlib")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
@pytest.mark.timeout(300)
def test_browser_video_is_meshcats_picture(tmp_path: Path) -> None:
    """Headless Chromium renders meshcat's scene: the orange arm on meshcat's blue sky."""
    result = make_result(duration=0.5)
    fps = 10.0
    path = write_video(result, ARM, tmp_path / "run.mp4", fps, renderer="browser", size=SIZE)
    size, frames = _mp4_frames(path)
    assert size == SIZE
    assert len(frames) == math.ceil(0.5 * fps) + 1
    last = frames[-1]
    orange = arm_coloured(last)
    rows, cols = np.nonzero(orange)
    assert orange.sum() > 300, f"only {orange.sum()} arm-coloured pixels"
    assert SIZE[0] * 0.2 < cols.mean() < SIZE[0] * 0.8
    assert np.ptp(rows) > np.ptp(cols)  # upright: the paper's arm bends by less than 1 rad
    # meshcat's sky, not the matplotlib renderer's slate: the top rows are mostly blue.
    top = last[: SIZE[1] // 10].reshape(-1, 3).astype(int)
    assert np.mean(top[:, 2] > top[:, 0] + 40) > 0.9


def test_auto_renders_with_matplotlib_without_chromium(monkeypatch: pytest.MonkeyPatch) -> None:
    import softmpc.viz.browser as browser
    import softmpc.viz.video as video

    monkeypatch.setattr(video, "find_chromium", lambda: None)
    monkeypatch.setattr(browser, "find_chromium", lambda: None)
    frames = render_frames(make_result(duration=0.2), ARM, 10.0, size=SIZE)
    assert len(frames) == 3
    # The matplotlib renderer's slate background (frames.BACKGROUND), not meshcat's sky.
    np.testing.assert_array_equal(frames[0][0, 0], [0x1B, 0x23, 0x33])
    with pytest.raises(MissingDependencyError, match="apt-get install chromium"):
        render_frames(make_result(duration=0.2), ARM, 10.0, renderer="browser", size=SIZE)


# --- a run among obstacles: their cross-sections and the force arrows -------------------

VIEW = np.array([[-0.1, -0.06], [0.1, 0.16]])  # [m] every obstacle of the helpers in view


def outline_points(artists: list) -> np.ndarray:
    """The vertices of an obstacle's outline (its zero-level contour), (m, 2) [m]."""
    solid, outline = artists
    assert solid.hatches == ["///"]  # the solid side is hatched
    (path,) = outline.get_paths()
    return path.vertices[path.codes != Path_CLOSEPOLY] if path.codes is not None else path.vertices


Path_CLOSEPOLY = 79  # matplotlib.path.Path.CLOSEPOLY: its vertex is ignored


def test_matplotlib_frame_draws_each_obstacles_cross_section() -> None:
    plane, sphere, cylinder, box = contact_environment()
    renderer = PlanarRenderer(ARM, SIZE, VIEW, environment=(plane, sphere, cylinder, box))
    try:
        assert len(renderer.obstacles) == 4
        spacing = 2.0 * float(np.max(np.diff(VIEW, axis=0))) * 1.5 / min(SIZE)  # ≥ the grid's
        wall = outline_points(renderer.obstacles[0])
        np.testing.assert_allclose(wall[:, 0], WALL_X, atol=spacing)  # a vertical line...
        assert np.ptp(wall[:, 1]) > 0.2  # ...across the whole view
        ball = outline_points(renderer.obstacles[1])
        distance = np.linalg.norm(ball - np.array(sphere.center[:2]), axis=1)
        np.testing.assert_allclose(distance, sphere.radius, atol=spacing)  # a circle
        # The tilted cylinder (axis (0, 0.6, 0.8)) cuts z = 0 in a strip of its width
        # across x, 2r wide, as long as its length's shadow, 0.6 L.
        strip = outline_points(renderer.obstacles[2])
        assert np.ptp(strip[:, 0]) == pytest.approx(2.0 * cylinder.radius, abs=2 * spacing)
        # The turned box: its corners where the rotation puts them.
        block = outline_points(renderer.obstacles[3])
        corners = np.array(box.center[:2]) + (box.axes[:2, :2] @ (
            np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * box.half_extents[:2]
        ).T).T  # fmt: skip
        for corner in corners:
            assert np.min(np.linalg.norm(block - corner, axis=1)) < 2 * spacing
        frame = renderer.render(np.zeros(2))
        grey = np.all(np.abs(frame.astype(int) - 0xA8) < 40, axis=-1)  # the outline's colour
        assert grey.sum() > 100
    finally:
        renderer.close()


def test_matplotlib_frame_an_obstacle_out_of_view_draws_nothing() -> None:
    far = softmpc.Sphere(center=(5.0, 5.0, 0.0), radius=0.1)
    renderer = PlanarRenderer(ARM, SIZE, VIEW, environment=(far,))
    try:
        assert renderer.obstacles == [[]]
    finally:
        renderer.close()


def test_matplotlib_frame_draws_the_force_arrows_head_at_the_point() -> None:
    renderer = PlanarRenderer(ARM, SIZE, VIEW, environment=contact_environment())
    try:
        assert renderer.arrows is None
        q = np.array([0.4, 0.4])
        force = np.zeros((8, 3))
        point = np.full((8, 3), 9.0)
        force[WALL_PAIR], point[WALL_PAIR] = wall_force(np.array([1.5]))[0], wall_point(
            np.array([1.5])
        )[0]  # fmt: skip
        active = np.zeros(8, dtype=bool)
        active[WALL_PAIR] = True
        frame = renderer.render(q, contacts=(force, point, active))
        arrows = renderer.arrows
        np.testing.assert_allclose(arrows.get_offsets()[WALL_PAIR], point[WALL_PAIR, :2])
        f = force[WALL_PAIR]
        expected = FORCE_SCALE * min(np.linalg.norm(f), FORCE_CLIP) * f[:2] / np.linalg.norm(f)
        np.testing.assert_allclose([arrows.U[WALL_PAIR], arrows.V[WALL_PAIR]], expected, rtol=1e-12)
        assert arrows.pivot == "tip"  # the head at the contact point
        # Hidden where inactive (matplotlib keeps the mask apart, as Umask).
        np.testing.assert_array_equal(np.broadcast_to(arrows.Umask, active.shape), ~active)
        green = force_coloured(frame)
        assert green.sum() > 20
        # The green lies along the arrow, from its tail in the wall to its head at the point.
        head = point[WALL_PAIR, :2]
        tail = head - expected
        to_pixels = arrows.axes.transData.transform
        (hx, hy), (tx, ty) = to_pixels(head), to_pixels(tail)
        rows, cols = np.nonzero(green)
        pixels = np.column_stack((cols + 0.5, SIZE[1] - rows - 0.5))  # display: y up
        along = np.array([tx - hx, ty - hy])
        s = np.clip((pixels - [hx, hy]) @ along / (along @ along), 0.0, 1.0)
        off = np.linalg.norm(pixels - ([hx, hy] + s[:, None] * along), axis=1)
        assert off.max() < 8.0  # within the head's half width of the shaft
        assert s.min() < 0.1  # up to the head...
        assert s.max() > 0.9  # ...from the tail
        assert tail[0] > WALL_X  # the tail in the wall: the wall pushes the arm
        # Nothing touches: no arrow.
        quiet = renderer.render(q, contacts=(np.zeros((8, 3)), point, np.zeros(8, dtype=bool)))
        assert force_coloured(quiet).sum() == 0
        assert renderer.render(q).shape == frame.shape  # no contacts given: none drawn
        assert force_coloured(renderer.render(q)).sum() == 0
    finally:
        renderer.close()


def test_matplotlib_video_of_a_contact_run_shows_the_arrows_while_touching() -> None:
    result = make_contact_result(duration=1.6)
    frames = render_frames(result, ARM, 5.0, renderer="matplotlib", size=SIZE)
    times = np.linspace(0.0, 1.6, len(frames))
    touching = (
        ((times >= BOX_CONTACT[0]) & (times <= BOX_CONTACT[1]))
        | ((times >= WALL_CONTACT[0]) & (times <= WALL_CONTACT[1]))
    )  # fmt: skip
    assert touching.any()
    assert not touching.all()
    green = np.array([force_coloured(f).sum() for f in frames])
    assert np.all(green[touching] > 10), green
    assert np.all(green[~touching] == 0), green
    # A free-space run has no obstacle and no arrow.
    free = render_frames(make_result(duration=1.6), ARM, 5.0, renderer="matplotlib", size=SIZE)
    assert all(force_coloured(f).sum() == 0 for f in free)


def test_matplotlib_renderer_refuses_what_is_not_an_obstacle() -> None:
    with pytest.raises(SoftMPCTypeError, match=r"environment\[0\] must be a Plane.*got dict"):
        PlanarRenderer(ARM, SIZE, VIEW, environment=({"type": "plane"},))


def test_matplotlib_frame_moves_a_free_objects_cross_section() -> None:
    result = make_object_result(duration=1.0)
    environment = result.contacts.environment
    renderer = PlanarRenderer(ARM, SIZE, VIEW, environment=environment)
    try:
        still = renderer.obstacles[0][0].get_transform().transform([[WALL_X, 0.0]])
        start = outline_points(renderer.obstacles[-1])
        pose = object_pose(np.array([1.0]))[0]
        renderer.render(np.zeros(2), objects=pose[None, :])
        to_data = renderer.obstacles[-1][1].axes.transData.inverted()
        moved = to_data.transform(renderer.obstacles[-1][1].get_transform().transform(start))
        centre = np.array(environment[-1].center[:2])
        turn = rotation_about((0.0, 0.0, 1.0), pose[2])[:2, :2]
        expected = (turn @ (start - centre).T).T + pose[:2]
        np.testing.assert_allclose(moved, expected, atol=1e-9)
        # The fixed obstacles stay where they are.
        np.testing.assert_allclose(
            renderer.obstacles[0][0].get_transform().transform([[WALL_X, 0.0]]), still
        )
    finally:
        renderer.close()
