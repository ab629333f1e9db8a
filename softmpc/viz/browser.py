"""Frames of the HTML replay rendered by meshcat's own renderer in headless Chromium.

The replay page (:func:`~softmpc.viz.replay.replay_html`) is given one more script: once
the page has loaded it pauses the animation, seeks it to each frame's time, renders and
reads the WebGL canvas (meshcat's ``capture_image``) and writes the PNGs into the page.
Chromium runs headless and offline (no host name resolves; a fresh profile in a temporary
folder; WebGL by SwiftShader, in software) with ``--dump-dom``, and the frames are read
back from the page it prints. Long runs are captured in batches of :data:`BATCH` frames,
one Chromium process each; every process is ended, with all its helpers, before
:func:`browser_frames` returns.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from softmpc.errors import MissingDependencyError, SoftMPCError

__all__ = ["BATCH", "CHROMIUM_FLAGS", "browser_frames", "find_chromium"]

BATCH = 150
"""Frames captured per Chromium process (bounds the page Chromium prints)."""

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL without a GPU or display: SwiftShader, which Chromium only uses when asked.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # no host name resolves: no network at all
)
"""How Chromium is started (headless, offline, software WebGL)."""

_TIMEOUT = 120.0  # [s] for one batch
_BUDGET_MS = 2000  # virtual time the page runs before Chromium prints it

_CAPTURE = """<script>
window.addEventListener("load", function () {
  setTimeout(function () {
    var viewer = window.softmpcViewer;
    viewer.animator.pause();
    var times = %s;
    var duration = Math.max.apply(null, viewer.animator.actions.map(function (a) {
      return a._clip.duration; }));
    var out = document.createElement("pre");
    out.id = "softmpc-frames";
    var lines = [];
    times.forEach(function (t) {
      viewer.animator.seek(Math.min(t, duration * (1 - 1e-9)));
      lines.push(viewer.capture_image().split(",")[1]);
    });
    out.textContent = "\\n" + lines.join("\\n") + "\\n";
    document.body.appendChild(out);
  }, 100);
});
</script>
</body>"""

_FRAMES = re.compile(r'<pre id="softmpc-frames">(.*?)</pre>', re.DOTALL)


def find_chromium() -> str | None:
    """The path of the Chromium executable (Debian's ``chromium``), or None."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path is not None:
            return path
    return None


def _run_chromium(chromium: str, page: Path, size: tuple[int, int], profile: Path) -> str:
    command = [
        chromium,
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        f"--window-size={size[0]},{size[1]}",
        f"--virtual-time-budget={_BUDGET_MS}",
        "--dump-dom",
        page.resolve().as_uri(),
    ]
    process = subprocess.Popen(
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group, so all its helpers can be ended
    )
    try:
        output, errors = process.communicate(timeout=_TIMEOUT)
    except subprocess.TimeoutExpired as exc:
        raise SoftMPCError(
            f"chromium did not render the replay within {_TIMEOUT:g} s ({chromium})"
        ) from exc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    if process.returncode != 0 and not output:
        tail = errors.decode(errors="replace")[-1500:]
        raise SoftMPCError(f"chromium exited with {process.returncode}: {tail}")
    return output.decode("utf-8", errors="replace")


def _decode(text: str, count: int, size: tuple[int, int]) -> list[np.ndarray]:
    from PIL import Image

    match = _FRAMES.search(text)
    if match is None:
        raise SoftMPCError(
            "chromium rendered the replay page but it captured no frames (is WebGL "
            "available? chromium needs --use-angle=swiftshader without a GPU)"
        )
    lines = [line for line in match.group(1).split("\n") if line]
    if len(lines) != count:
        raise SoftMPCError(f"chromium captured {len(lines)} frames, expected {count}")
    frames = []
    for line in lines:
        image = Image.open(io.BytesIO(base64.b64decode(line))).convert("RGB")
        if image.size != size:  # a device scale other than 1: back to the asked size
            image = image.resize(size, Image.Resampling.LANCZOS)
        frames.append(np.asarray(image))
    return frames


def browser_frames(
    html: str, times: np.ndarray, size: tuple[int, int], chromium: str | None = None
) -> list[np.ndarray]:
    """Render a replay page at the given times with headless Chromium.

    Args:
        html: a page of :func:`~softmpc.viz.replay.replay_html`.
        times: the frames' times from the start of the animation, shape (m,), [s].
        size: (width, height) of a frame [px].
        chromium: the browser's executable (None: :func:`find_chromium`).

    Returns:
        m frames, each (height, width, 3) uint8 RGB.

    Raises:
        MissingDependencyError: no Chromium, or Pillow missing.
        SoftMPCError: Chromium failed, timed out or captured no frames.
    """
    browser = chromium or find_chromium()
    if browser is None:
        raise MissingDependencyError(
            "rendering with meshcat needs Chromium: apt-get install chromium (or use "
            "renderer='matplotlib')"
        )
    try:
        import PIL.Image  # noqa: F401 - checked here, used by _decode
    except ImportError as exc:
        raise MissingDependencyError("reading frames needs Pillow: pip install pillow") from exc
    end = html.rfind("</body>")
    if end < 0:
        raise SoftMPCError("the replay page has no </body>; it is not a replay_html page")
    frames: list[np.ndarray] = []
    with tempfile.TemporaryDirectory(prefix="softmpc-video-") as folder:
        root = Path(folder)
        for start in range(0, len(times), BATCH):
            batch = [float(t) for t in times[start : start + BATCH]]
            page = root / f"batch{start}.html"
            script: Any = _CAPTURE % json.dumps(batch)
            page.write_text(html[:end] + script + html[end + len("</body>") :], encoding="utf-8")
            text = _run_chromium(browser, page, size, root / f"profile{start}")
            frames += _decode(text, len(batch), size)
    return frames
