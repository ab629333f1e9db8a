"""The self-contained HTML replay (softmpc.viz.replay): offline, animated, small, atomic.

The browser test (headless Chromium) is in test_viewer_browser.py.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import os
import re
import types
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack
from viz_helpers import (
    ARM,
    OBJECT_START,
    WALL_CONTACT,
    WALL_PAIR,
    make_contact_result,
    make_object_result,
    make_result,
    object_pose,
    wall_force,
    wall_point,
)

from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag
from softmpc.model.kinematics import segment_frames, tip_position
from softmpc.viz.environment import FORCE_CLIP, FORCE_SCALE, force_legend
from softmpc.viz.replay import DEFAULT_FPS, replay_html, write_replay
from softmpc.viz.scene import (
    ARM_COLOR,
    COUNTER_PRESSURE_COLOR,
    PIECES_PER_SEGMENT,
    PRESSURE_COLOR,
)

MAX_REPLAY_BYTES = 5 * 1024 * 1024


# --- helpers ---------------------------------------------------------------------------


def embedded_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands a replay page feeds its viewer, decoded."""
    match = re.search(
        r'<script type="application/json" id="softmpc-commands">(.*?)</script>', html, re.S
    )
    assert match is not None, "the replay has no embedded command list"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def animation_of(commands: list[dict[str, Any]]) -> dict[str, Any]:
    found = [c for c in commands if c["type"] == "set_animation"]
    assert len(found) == 1, f"expected one set_animation command, got {len(found)}"
    return found[0]


def clips_by_path(animation: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {a["path"]: a["clip"] for a in animation["animations"]}


def track(clip: dict[str, Any], name: str) -> list[dict[str, Any]]:
    (found,) = [t for t in clip["tracks"] if t["name"] == name]
    return found["keys"]


class ReferenceCollector(HTMLParser):
    """Every attribute and every piece of style text of an HTML document."""

    def __init__(self) -> None:
        super().__init__()
        self.attributes: list[tuple[str, str, str]] = []
        self.styles: list[str] = []
        self.scripts_with_src = 0
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            self.attributes.append((tag, name, value or ""))
            if name == "style":
                self.styles.append(value or "")
        if tag == "script" and any(name == "src" for name, _ in attrs):
            self.scripts_with_src += 1
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self.styles.append(data)


@pytest.fixture(scope="module")
def result() -> Any:
    return make_result()


@pytest.fixture(scope="module")
def replay(result: Any) -> str:
    return replay_html(result, ARM)


# --- the page: self-contained, animated, small --------------------------------------------


def test_replay_is_self_contained(replay: str) -> None:
    collector = ReferenceCollector()
    collector.feed(replay)
    collector.close()
    assert collector.scripts_with_src == 0
    external = re.compile(r"^\s*(https?:|//)", re.I)
    linking = {"src", "href", "action", "data", "poster", "srcset", "xlink:href"}
    assert [
        (tag, name, value)
        for tag, name, value in collector.attributes
        if name in linking and external.match(value)
    ] == []
    assert "<link" not in replay.lower()
    for style in collector.styles:
        assert not re.search(r"url\(\s*['\"]?\s*(https?:|//)", style, re.I), style
        assert "@import" not in style
    # The only absolute URLs anywhere (meshcat's bundle included) are XML namespace names,
    # which browsers never fetch.
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", replay))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}, urls
    # meshcat's bundle is inlined.
    assert "MeshCat.Viewer" in replay
    assert "handle_command_bytearray" in replay


def test_replay_animation_has_every_frame_and_loops(replay: str, result: Any) -> None:
    fps = DEFAULT_FPS
    frames = math.ceil(3.0 * fps) + 1  # 91: both ends of [0, 3] s
    animation = animation_of(embedded_commands(replay))
    assert animation["options"]["play"] is True
    assert animation["options"]["repetitions"] == math.inf
    clips = clips_by_path(animation)
    n = ARM.n_segments
    moving = n * PIECES_PER_SEGMENT + n + 1  # arc pieces and boundaries, per chain
    assert sum(p.startswith("/softmpc/arm/") for p in clips) == moving
    assert sum(p.startswith("/softmpc/reference/") for p in clips) == moving
    assert len(clips) == 2 * moving
    for clip in clips.values():
        assert {t["name"] for t in clip["tracks"]} == {".position", ".quaternion"}
        keys = track(clip, ".position")
        assert [k["time"] for k in keys] == list(range(frames))
        # Real time: the last key is at 3 s.
        np.testing.assert_allclose(keys[-1]["time"] / clip["fps"], 3.0, rtol=1e-12)
    # The tip boundary follows the arm's tip, the reference tip the reference's.
    tip_keys = track(clips[f"/softmpc/arm/boundary{n}"], ".position")
    ref_keys = track(clips[f"/softmpc/reference/boundary{n}"], ".position")
    times = np.linspace(0.0, 3.0, frames)
    for k in (0, 30, frames - 1):
        q_k = [np.interp(times[k], result.t, result.q[:, i]) for i in range(n)]
        q_ref_k = [np.interp(times[k], result.t, result.q_ref[:, i]) for i in range(n)]
        np.testing.assert_allclose(tip_keys[k]["value"][:2], tip_position(q_k, ARM), atol=1e-7)
        np.testing.assert_allclose(ref_keys[k]["value"][:2], tip_position(q_ref_k, ARM), atol=1e-7)
    # The tip collar turns with the tip tangent: clockwise by the sum of the angles.
    quat = track(clips[f"/softmpc/arm/boundary{n}"], ".quaternion")[-1]["value"]
    total = float(np.sum(result.q[-1]))
    np.testing.assert_allclose(
        quat, [0.0, 0.0, -math.sin(total / 2), math.cos(total / 2)], atol=1e-6
    )


def test_replay_first_pose_is_set_before_playing(replay: str, result: Any) -> None:
    commands = embedded_commands(replay)
    transforms = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    n = ARM.n_segments
    for i, frame in enumerate(segment_frames(result.q[0], ARM)):
        matrix = np.array(transforms[f"/softmpc/arm/boundary{i}"]).reshape(4, 4).T
        np.testing.assert_allclose(matrix[:2, 3], frame[:2, 2], atol=1e-7)
    assert f"/softmpc/arm/boundary{n}" in transforms
    # The set_animation command comes after every object it animates.
    order = [c["type"] for c in commands]
    assert order.index("set_animation") == len(order) - 1


def test_replay_size_within_5_mb_for_3_s(replay: str) -> None:
    size = len(replay.encode("utf-8"))  # 3 s at the default 30 fps: about 1.4 MB
    assert size < MAX_REPLAY_BYTES, f"{size} bytes"
    clip = next(iter(clips_by_path(animation_of(embedded_commands(replay))).values()))
    assert len(track(clip, ".position")) == math.ceil(3.0 * DEFAULT_FPS) + 1


def test_replay_options_drop_what_they_say(result: Any) -> None:
    html = replay_html(result, ARM, show_reference=False, show_trace=False, fps=5.0)
    paths = {c["path"] for c in embedded_commands(html)}
    assert not any(p.startswith("/softmpc/reference") for p in paths)
    assert not any(p.startswith("/softmpc/trace") for p in paths)
    # A result without a reference: no ghost is animated.
    bare = types.SimpleNamespace(t=result.t, q=result.q)
    clips = clips_by_path(animation_of(embedded_commands(replay_html(bare, ARM, fps=5.0))))
    assert clips
    assert not any(p.startswith("/softmpc/reference") for p in clips)


def test_replay_rigid_equivalent_through_pinocchio(result: Any) -> None:
    html = replay_html(result, ARM, show_rigid=True, fps=10.0)
    commands = embedded_commands(html)
    clips = clips_by_path(animation_of(commands))
    q_end = result.q[-1]
    frames = segment_frames(q_end, ARM)[:, :2, 2]
    # The point-mass spheres of the URDF sit at the chord midpoints of the arcs.
    for i in range(ARM.n_segments):
        path = f"/softmpc/rigid/rppr/visuals/seg{i}_mass_0"
        value = track(clips[path], ".position")[-1]["value"]
        np.testing.assert_allclose(value[:2], 0.5 * (frames[i] + frames[i + 1]), atol=1e-6)
    spheres = [
        c
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith("/softmpc/rigid/rppr/visuals/seg")
    ]
    assert len(spheres) == 3 * ARM.n_segments  # two chord rods and a mass per segment


def test_replay_rejects_bad_input() -> None:
    # The result is checked by ReplayTrajectory (test_trajectory.py), before anything else.
    good = make_result(duration=0.1)
    with pytest.raises(SoftMPCTypeError, match="result must have attribute 'q'"):
        replay_html(types.SimpleNamespace(t=good.t), ARM)
    with pytest.raises(InvalidParameterError, match=r"fps must be > 0 \[1/s\], got -1.0"):
        replay_html(good, ARM, fps=-1.0)
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm"):
        replay_html(good, "paper")


# --- atomic write ---------------------------------------------------------------------------


def test_write_replay_writes_the_page(tmp_path: Path, result: Any, replay: str) -> None:
    path = write_replay(result, ARM, tmp_path / "sub" / "replay.html")
    assert path == tmp_path / "sub" / "replay.html"
    written = path.read_text(encoding="utf-8")
    # Same page as replay_html, up to meshcat's random object uuids.
    uuid = re.compile(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    assert len(written) == len(replay)
    written_cmds = embedded_commands(written)
    replay_cmds = embedded_commands(replay)
    assert [c["type"] for c in written_cmds] == [c["type"] for c in replay_cmds]
    assert uuid.sub(b"", umsgpack.packb(written_cmds[-1])) == uuid.sub(
        b"", umsgpack.packb(replay_cmds[-1])
    )
    assert sorted(p.name for p in path.parent.iterdir()) == ["replay.html"]


def test_write_replay_replaces_only_when_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "replay.html"
    target.write_text("old replay", encoding="utf-8")
    real_replace = os.replace
    seen: list[str] = []

    def checking_replace(src: Any, dst: Any) -> None:
        # At the moment of the move the new page is complete and the old one untouched.
        seen.append(Path(dst).read_text(encoding="utf-8"))
        assert Path(src).read_text(encoding="utf-8").rstrip().endswith("</html>")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", checking_replace)
    write_replay(make_result(duration=0.1), ARM, target, fps=10.0)
    assert seen == ["old replay"]
    assert target.read_text(encoding="utf-8").rstrip().endswith("</html>")


def test_write_replay_failure_midway_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "replay.html"
    target.write_text("old replay", encoding="utf-8")

    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(InvalidParameterError, match=r"cannot write replay .*No space left"):
        write_replay(make_result(duration=0.1), ARM, target, fps=10.0)
    assert target.read_text(encoding="utf-8") == "old replay"
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html"]  # no partial file left


def test_write_replay_bad_result_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "replay.html"
    with pytest.raises(SoftMPCTypeError):
        write_replay(object(), ARM, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


# --- pressures: each segment's colour ------------------------------------------------------


def rgb_of(color: int) -> np.ndarray:
    return np.array([color >> 16, (color >> 8) & 0xFF, color & 0xFF]) / 255.0


def pressurised_result(duration: float = 3.0) -> Any:
    """The viewer's result with a chamber state: the base segment's pressure ramps from 0 to
    p_max (150 kPa) over the run, the tip's stays at 0 (the atmosphere)."""
    base = make_result(duration=duration)
    z = np.zeros((base.t.shape[0], ARM.n_segments))
    z[:, 0] = 150e3 * base.t / base.t[-1]
    return dataclasses.replace(base, z=z, u=z.copy())


CHAMBERS = dataclasses.replace(ARM, actuator=PressureLag(p_max=150e3))


def test_replay_colours_each_segment_by_its_pressure() -> None:
    result = pressurised_result()
    html = replay_html(result, CHAMBERS)
    clips = clips_by_path(animation_of(embedded_commands(html)))
    frames = math.ceil(3.0 * DEFAULT_FPS) + 1
    times = np.linspace(0.0, 3.0, frames)
    load = np.interp(times, result.t, result.z[:, 0]) / 150e3
    rest, high = rgb_of(ARM_COLOR), rgb_of(PRESSURE_COLOR)
    n_pieces = ARM.n_segments * PIECES_PER_SEGMENT
    coloured = [p for p in clips if p.endswith("/<object>")]
    assert coloured == [f"/softmpc/arm/piece{j:03d}/<object>" for j in range(n_pieces)]
    for j in range(n_pieces):
        keys = track(clips[f"/softmpc/arm/piece{j:03d}/<object>"], ".material.color")
        assert [k["time"] for k in keys] == list(range(frames))
        values = np.array([k["value"] for k in keys])
        # float32 in the page: 1e-7 of a colour component.
        expected = rest + load[:, None] * (high - rest) if j < PIECES_PER_SEGMENT else rest
        np.testing.assert_allclose(values, np.broadcast_to(expected, values.shape), atol=1e-6)
    base = np.array(
        [k["value"] for k in track(clips["/softmpc/arm/piece000/<object>"], ".material.color")]
    )
    # A high-pressure frame is redder than a rest frame: less green for its red.
    green_per_red = base[:, 1] / base[:, 0]
    assert green_per_red[-1] < 0.25 * green_per_red[0]
    assert np.all(np.diff(green_per_red) < 0.0)
    # The legend names the scale; an ideal-torque page has none.
    assert re.search(r'id="softmpc-legend">[^<]*chamber pressure[^<]*0 kPa<span', html)
    assert "150 kPa</div>" in html
    assert 'id="softmpc-legend"' not in replay_html(result, ARM, fps=5.0)


def test_replay_colours_antagonistic_chambers_by_the_net_pressure() -> None:
    base = make_result(duration=1.0)
    z = np.zeros((base.t.shape[0], 2 * ARM.n_segments))
    z[:, 0] = 100e3  # segment 1: +100 kPa net, towards +q
    z[:, 3] = 50e3  # segment 2: -50 kPa net, the second chamber
    arm = dataclasses.replace(ARM, actuator=PressureLag(p_max=100e3, antagonistic=True))
    html = replay_html(dataclasses.replace(base, z=z), arm, fps=5.0)
    clips = clips_by_path(animation_of(embedded_commands(html)))
    first = track(clips["/softmpc/arm/piece000/<object>"], ".material.color")[0]["value"]
    last = f"/softmpc/arm/piece{ARM.n_segments * PIECES_PER_SEGMENT - 1:03d}/<object>"
    tip = track(clips[last], ".material.color")[0]["value"]
    np.testing.assert_allclose(first, rgb_of(PRESSURE_COLOR), atol=1e-6)
    expected = 0.5 * rgb_of(ARM_COLOR) + 0.5 * rgb_of(COUNTER_PRESSURE_COLOR)
    np.testing.assert_allclose(tip, expected, atol=1e-6)
    assert "net chamber pressure" in html
    assert "−100 kPa<span" in html


def test_replay_sets_the_first_frame_colours_before_playing() -> None:
    commands = embedded_commands(replay_html(pressurised_result(1.0), CHAMBERS, fps=5.0))
    colours = {c["path"]: c["value"] for c in commands if c.get("property") == "color"}
    assert len(colours) == ARM.n_segments * PIECES_PER_SEGMENT
    np.testing.assert_allclose(
        colours["/softmpc/arm/piece000"], [*rgb_of(ARM_COLOR), 1.0], atol=1e-6
    )


# --- a run among obstacles: the obstacles and the force arrows ---------------------------


@pytest.fixture(scope="module")
def contact_result() -> Any:
    return make_contact_result()


@pytest.fixture(scope="module")
def contact_replay(contact_result: Any) -> str:
    return replay_html(contact_result, ARM)


def without_uuids(value: Any) -> Any:
    """A lowered meshcat command without its random identifiers (meshcat draws a fresh
    uuid for every geometry, material and object)."""
    if isinstance(value, dict):
        return {
            k: without_uuids(v)
            for k, v in value.items()
            if k not in ("uuid", "geometry", "material")
        }
    if isinstance(value, list):
        return [without_uuids(v) for v in value]
    return value


def rotate(quaternion: list[float], v: np.ndarray) -> np.ndarray:
    """v turned by the unit quaternion (x, y, z, w), three.js's order."""
    x, y, z, w = quaternion
    u = np.array([x, y, z])
    return 2.0 * (u @ v) * u + (w * w - u @ u) * v + 2.0 * w * np.cross(u, v)


def test_replay_of_a_contact_run_draws_the_obstacles_under_the_turned_root(
    contact_replay: str, contact_result: Any
) -> None:
    commands = embedded_commands(contact_replay)
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    transforms = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    environment = contact_result.contacts.environment
    kinds = ["BoxGeometry", "SphereGeometry", "CylinderGeometry", "BoxGeometry"]
    for j, kind in enumerate(kinds):
        (geometry,) = objects[f"/softmpc/environment/obstacle{j}"]["geometries"]
        assert geometry["type"] == kind
    root = transforms["/softmpc"]
    np.testing.assert_allclose(root[:3, :3] @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-7)
    # The sphere in meshcat's world: its arm-y is meshcat's height, its arm-z is -y.
    sphere = root @ transforms["/softmpc/environment/obstacle1"]
    centre = np.array(environment[1].center)
    np.testing.assert_allclose(
        sphere[:3, 3] - root[:3, 3], centre[[0, 2, 1]] * [1, -1, 1], atol=1e-7
    )
    # The box keeps its turn about the arm's z (meshcat's -y).
    box = root @ transforms["/softmpc/environment/obstacle3"]
    np.testing.assert_allclose(box[:3, :3], root[:3, :3] @ environment[3].axes, atol=1e-7)
    # The obstacles are fixed: not animated.
    clips = clips_by_path(animation_of(commands))
    assert not any(p.startswith("/softmpc/environment") for p in clips)
    # The legend states the arrows' scale.
    assert force_legend() in contact_replay


def test_replay_arrows_follow_the_force_at_the_stated_scale_hidden_where_inactive(
    contact_replay: str, contact_result: Any
) -> None:
    clips = clips_by_path(animation_of(embedded_commands(contact_replay)))
    k = contact_result.contacts.force.shape[1]
    arrows = [f"/softmpc/contact/force{p:02d}" for p in range(k)]
    assert set(arrows) <= set(clips)
    times = np.linspace(0.0, 3.0, math.ceil(3.0 * DEFAULT_FPS) + 1)
    nearest = np.rint(times / 1e-3).astype(int)  # the samples are 1 ms apart
    for p, path in enumerate(arrows):
        clip = clips[path]
        assert {t["name"] for t in clip["tracks"]} == {
            ".position", ".quaternion", ".scale", ".visible"
        }  # fmt: skip
        visible = [key["value"] for key in track(clip, ".visible")]
        np.testing.assert_array_equal(visible, contact_result.contacts.active[nearest, p])
        # Nothing of an inactive pair's meaningless point reaches the page.
        positions = np.array([key["value"] for key in track(clip, ".position")])
        assert np.all(np.abs(positions) < 1.0), positions.max()
    shown = np.array([key["value"] for key in track(clips[arrows[WALL_PAIR]], ".visible")])
    on = np.flatnonzero(shown)
    assert times[on[0]] > WALL_CONTACT[0]
    assert times[on[-1]] < WALL_CONTACT[1] + 0.02
    force, point = wall_force(times[on]), wall_point(times[on])
    clip = clips[arrows[WALL_PAIR]]
    positions = np.array([key["value"] for key in track(clip, ".position")])[on]
    scales = np.array([key["value"] for key in track(clip, ".scale")])[on]
    quaternions = [key["value"] for key in track(clip, ".quaternion")]
    magnitude = np.linalg.norm(force, axis=1)
    np.testing.assert_allclose(positions, point, atol=1e-7)  # the head at the contact point
    np.testing.assert_allclose(
        scales[:, 1], FORCE_SCALE * np.minimum(magnitude, FORCE_CLIP), rtol=1e-6
    )
    np.testing.assert_allclose(scales[:, [0, 2]], 1.0)
    assert magnitude.min() < FORCE_CLIP < magnitude.max()  # both sides of the clip
    for i, frame in enumerate(on):
        along = rotate(quaternions[frame], np.array([0.0, 1.0, 0.0]))
        np.testing.assert_allclose(along, force[i] / magnitude[i], atol=1e-6)
    # After the contact the arrow stays where it was last shown, shrunk: hidden in place.
    after = on[-1] + 1
    last = np.array(track(clip, ".position")[on[-1]]["value"])
    np.testing.assert_allclose(track(clip, ".position")[after]["value"], last, atol=0.0)
    assert track(clip, ".scale")[after]["value"][1] <= 1e-6


def test_replay_first_frame_hides_the_inactive_arrows(contact_replay: str) -> None:
    commands = embedded_commands(contact_replay)
    end = [c["type"] for c in commands].index("set_animation")
    visible: dict[str, bool] = {}
    for c in commands[:end]:
        if c["type"] == "set_property" and c["property"] == "visible":
            visible[c["path"]] = c["value"]
    arrows = {p for p in visible if p.startswith("/softmpc/contact/")}
    assert len(arrows) == 8
    assert not any(visible[p] for p in arrows)  # nothing touches at t = 0


def test_a_free_space_replay_is_the_contact_replay_without_its_obstacles(
    replay: str, contact_replay: str
) -> None:
    def contact_part(path: str) -> bool:
        return path.startswith(("/softmpc/environment", "/softmpc/contact"))

    free = [without_uuids(c) for c in embedded_commands(replay)]
    kept = []
    for c in embedded_commands(contact_replay):
        if contact_part(c["path"]):
            continue
        if c["type"] == "set_animation":
            c["animations"] = [a for a in c["animations"] if not contact_part(a["path"])]
        kept.append(without_uuids(c))
    assert free == kept
    assert not any(contact_part(c["path"]) for c in free)
    assert 'id="softmpc-legend"' not in replay
    assert "contact force" not in replay


def test_replay_refuses_a_bad_contact_record(contact_result: Any) -> None:
    contacts = contact_result.contacts
    short = dataclasses.replace(contacts, active=contacts.active[:-1])
    with pytest.raises(ShapeError, match=r"result\.contacts\.active must have shape \(N\+1, k\)"):
        replay_html(dataclasses.replace(contact_result, contacts=short), ARM)
    odd = dataclasses.replace(contacts, environment=("a wall",))
    with pytest.raises(SoftMPCTypeError, match=r"environment\[0\] must be a Plane.*got str"):
        replay_html(dataclasses.replace(contact_result, contacts=odd), ARM)


def test_replay_moves_a_free_object_with_its_poses() -> None:
    result = make_object_result(duration=1.0)
    commands = embedded_commands(replay_html(result, ARM, fps=10.0))
    clips = clips_by_path(animation_of(commands))
    moving = "/softmpc/environment/obstacle4"  # the free box, after the four obstacles
    assert not any(p.startswith("/softmpc/environment/obstacle") and p != moving for p in clips)
    times = np.linspace(0.0, 1.0, 11)
    pose = object_pose(times)
    positions = np.array([key["value"] for key in track(clips[moving], ".position")])
    np.testing.assert_allclose(positions[:, :2], pose[:, :2], atol=1e-7)
    np.testing.assert_allclose(positions[:, 2], OBJECT_START[2], atol=1e-7)
    # Turned about z by θ from its start's own 0.4 rad: the quaternion about z by 0.4 + θ.
    for key, theta in zip(track(clips[moving], ".quaternion"), pose[:, 2], strict=True):
        half = 0.5 * (0.4 + theta)
        np.testing.assert_allclose(
            key["value"], [0.0, 0.0, math.sin(half), math.cos(half)], atol=1e-6
        )
