"""A run as a video file (.mp4 or .gif), rendered headless.

:func:`write_video` resamples the result to ``fps`` frames per second (the frames of the
HTML replay, :meth:`~softmpc.viz.trajectory.ReplayTrajectory.resampled`), renders each
frame and encodes them:

- renderer ``"browser"``: meshcat's own renderer, the HTML replay page
  (:func:`~softmpc.viz.replay.replay_html`) in headless Chromium
  (:mod:`softmpc.viz.browser`), the same picture as the replay;
- renderer ``"matplotlib"``: the planar arm drawn by matplotlib
  (:class:`~softmpc.viz.frames.PlanarRenderer`), with the reference ghost and the tip's
  path so far, and for a run among obstacles their cross-sections and the contact force
  arrows; it needs no browser;
- renderer ``"auto"`` (the default): the browser when Chromium is installed, else
  matplotlib.

MP4 (H.264, yuv420p) is encoded by imageio-ffmpeg, whose wheel ships ffmpeg; GIF by
Pillow, with one palette for the whole run and durations in the hundredths of a second GIF
stores that add up to the run's time (Pillow stores identical consecutive frames once,
with their durations added). The file is written to a temporary name beside ``path`` and
moved over it once complete (:func:`softmpc._atomic.staged_file`).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from softmpc._atomic import check_output, staged_file
from softmpc._validation import positive
from softmpc.errors import InvalidParameterError, MissingDependencyError
from softmpc.model.actuators import Actuator
from softmpc.model.arm import SoftArm
from softmpc.model.kinematics import tip_positions
from softmpc.viz.browser import browser_frames, find_chromium
from softmpc.viz.frames import DEFAULT_SIZE, PlanarRenderer, frame_size
from softmpc.viz.trajectory import ReplayTrajectory

__all__ = ["RENDERERS", "VIDEO_FORMATS", "check_video_path", "render_frames", "write_video"]

RENDERERS = ("auto", "browser", "matplotlib")
"""The renderers :func:`write_video` takes."""

VIDEO_FORMATS = (".mp4", ".gif")
"""The file suffixes :func:`write_video` writes."""

_INSTALL = "pip install 'softmpc[video]' (or: pip install imageio-ffmpeg)"


def _renderer(name: object) -> str:
    if name not in RENDERERS:
        raise InvalidParameterError(f"renderer must be one of {RENDERERS}, got {name!r}")
    if name == "auto":
        return "browser" if find_chromium() is not None else "matplotlib"
    return str(name)


def _planar_frames(
    trajectory: ReplayTrajectory,
    arm: SoftArm,
    fps: float,
    size: tuple[int, int],
    show_reference: bool,
    show_trace: bool,
) -> list[np.ndarray]:
    times, q, q_ref = trajectory.resampled(fps)
    ghost = q_ref if show_reference else None
    environment = () if trajectory.contacts is None else trajectory.contacts.environment
    bounds = PlanarRenderer.motion_bounds(arm, q, ghost)
    renderer = PlanarRenderer(arm, size, bounds, environment=environment)
    contacts = trajectory.contacts_at(times)
    moving = trajectory.objects_at(times)
    tips = tip_positions(q, arm)
    try:
        return [
            renderer.render(
                q[k],
                None if ghost is None else ghost[k],
                tips[: k + 1] if show_trace else None,
                float(times[k] - times[0]),
                contacts=None
                if contacts is None
                else (contacts[0][k], contacts[1][k], contacts[2][k]),
                objects=None if moving is None else moving[k],
            )
            for k in range(times.shape[0])
        ]
    finally:
        renderer.close()


def render_frames(
    result: Any,
    arm: SoftArm,
    fps: float = 30.0,
    *,
    renderer: str = "auto",
    size: tuple[int, int] = DEFAULT_SIZE,
    show_reference: bool = True,
    show_trace: bool = True,
    actuator: Actuator | None = None,
) -> list[np.ndarray]:
    """The frames of :func:`write_video`, as RGB arrays.

    Args:
        result: a :class:`~softmpc.sim.result.SimulationResult` (or any object with ``t``,
            ``q`` and optionally ``q_ref``).
        arm: the arm that was simulated.
        fps: frames per second [1/s]; a run of duration T gives ceil(T·fps) + 1 frames,
            the first and last at its first and last sample.
        renderer: ``"auto"``, ``"browser"`` or ``"matplotlib"`` (module docstring).
        size: (width, height) of a frame [px], even numbers.
        show_reference: draw the reference as a ghost.
        show_trace: draw the tip's path.
        actuator: the actuator the run was driven through (None: ``arm.actuator``); the
            browser renderer colours pressurised segments by their pressure, as the
            replay does (the matplotlib renderer draws every segment in the arm's colour).

    Returns:
        The frames, each (height, width, 3) uint8.

    Raises:
        InvalidParameterError: a bad fps, size or renderer name.
        MissingDependencyError: the renderer asked for is not available.
        SoftMPCError: Chromium failed (renderer ``"browser"``).
    """
    rate = positive(fps, "fps", "1/s")
    pixels = frame_size(size)
    chosen = _renderer(renderer)
    trajectory = ReplayTrajectory.from_result(result, arm)
    if chosen == "matplotlib":
        return _planar_frames(trajectory, arm, rate, pixels, show_reference, show_trace)
    from softmpc.viz.replay import replay_html

    times, _, _ = trajectory.resampled(rate)
    html = replay_html(result, arm, fps=rate, show_reference=show_reference, show_trace=show_trace)
    return browser_frames(html, times - times[0], pixels)


def _encode_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise MissingDependencyError(f"writing .mp4 needs imageio-ffmpeg: {_INSTALL}") from exc
    height, width = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (width, height),
        fps=fps,
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=2,  # the sizes are even already: no rescaling by ffmpeg
        output_params=["-movflags", "+faststart"],
    )
    writer.send(None)  # start ffmpeg
    for frame in frames:
        writer.send(np.ascontiguousarray(frame))
    writer.close()


def _gif_durations(count: int, fps: float) -> list[int]:
    """Frame durations [ms] in the hundredths of a second GIF stores, which add up to the
    frames' times (at 30 fps: 30, 40, 30, 30, 40, ... ms) instead of drifting."""
    ticks = np.round(np.arange(count + 1) * (100.0 / fps)).astype(int)
    return [10 * int(d) for d in np.diff(ticks)]


def _encode_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    try:
        from PIL import Image
    except ImportError as exc:
        raise MissingDependencyError("writing .gif needs Pillow: pip install pillow") from exc
    # One palette for every frame (from a strip of frames across the run): no flicker of
    # colours between frames, and a smaller file.
    picks = [frames[k] for k in np.linspace(0, len(frames) - 1, 6).astype(int)]
    palette = Image.fromarray(np.vstack(picks)).quantize(
        colors=255, method=Image.Quantize.MEDIANCUT
    )
    images = [
        Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames
    ]
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=_gif_durations(len(images), fps),
        loop=0,
        optimize=False,
        disposal=1,
    )


def check_video_path(path: str | PathLike[str]) -> Path:
    """Refuse, before any rendering, a video path :func:`write_video` cannot write.

    Returns:
        ``path`` as a Path.

    Raises:
        InvalidParameterError: the suffix is not one of :data:`VIDEO_FORMATS`.
        MissingDependencyError: ``.mp4`` without imageio-ffmpeg.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise InvalidParameterError(
            f"video path must end in one of {VIDEO_FORMATS}, got {str(target)!r}"
        )
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401 - checked before rendering
        except ImportError as exc:
            raise MissingDependencyError(f"writing .mp4 needs imageio-ffmpeg: {_INSTALL}") from exc
    return target


def write_video(
    result: Any,
    arm: SoftArm,
    path: str | PathLike[str],
    fps: float = 30.0,
    *,
    renderer: str = "auto",
    size: tuple[int, int] = DEFAULT_SIZE,
    show_reference: bool = True,
    show_trace: bool = True,
    actuator: Actuator | None = None,
) -> Path:
    """Write ``result`` as a video, ``.mp4`` (H.264) or ``.gif``, atomically.

    Args:
        result: a :class:`~softmpc.sim.result.SimulationResult`.
        arm: the arm that was simulated; all drawn sizes come from it.
        path: the file to write; its suffix picks the format (:data:`VIDEO_FORMATS`).
        fps: frames per second [1/s] (the motion is interpolated); a run of duration T
            gives ceil(T·fps) + 1 frames and plays in real time.
        renderer: ``"auto"`` (meshcat in headless Chromium when Chromium is installed,
            else matplotlib), ``"browser"`` or ``"matplotlib"``.
        size: (width, height) of the frames [px], even numbers.
        show_reference: draw the reference shape as a ghost.
        show_trace: draw the tip's path.
        actuator: as :func:`render_frames`.

    Returns:
        The path written.

    Raises:
        InvalidParameterError: an unknown suffix, a bad fps, size or renderer, or a path
            that cannot be written (checked before rendering).
        MissingDependencyError: imageio-ffmpeg (for .mp4) or the renderer asked for is
            missing (the message names the install command).
        SoftMPCError: Chromium failed (renderer ``"browser"``).
    """
    target = check_video_path(path)
    check_output(target, kind="file", force=True)
    rate = positive(fps, "fps", "1/s")
    frames = render_frames(
        result,
        arm,
        rate,
        renderer=renderer,
        size=size,
        show_reference=show_reference,
        show_trace=show_trace,
        actuator=actuator,
    )
    with staged_file(target) as tmp:
        if target.suffix.lower() == ".mp4":
            _encode_mp4(frames, tmp, rate)
        else:
            _encode_gif(frames, tmp, rate)
    return target
