"""The contact scenarios and scenes on the command line: softmpc run --scenario wall|press,
--scene FILE.toml, and the tools that run in free space refusing them."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from cli_helpers import error_line

from softmpc.cli import main
from softmpc.sim.result import SimulationResult

WALL = """
[[environment]]
type = "plane"
point = [0.045, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
friction = 0.0
"""


def _metrics(out: str) -> dict:
    return json.loads(out[out.index("{") : out.rindex("}") + 1])


def test_run_a_scene_file_blocks_the_ramp(tmp_path: Path, capsys) -> None:
    """The ramp with a frictionless wall from a scene file at x = 60 mm: the tip stops at
    the wall less the body's radius, the metrics give the force and --out keeps the
    contacts and the obstacle."""
    scene = tmp_path / "wall.toml"
    scene.write_text(WALL)
    args = ["run", "--scenario", "ramp", "--controller", "pid", "--tau-limit", "0.05"]
    code = main([*args, "--t-final", "1.5", "--scene", str(scene), "--out", str(tmp_path / "o")])
    assert code == 0
    metrics = _metrics(capsys.readouterr().out)
    assert metrics["contact_force_peak_n"] > 0.05
    assert 0.5 < metrics["first_contact_s"] < 1.5
    result = SimulationResult.load_npz(tmp_path / "o" / "ramp_pid.npz")
    contacts = result.contacts
    assert contacts is not None
    assert len(contacts.environment) == 1
    touching = contacts.active[-1]
    assert touching.any()
    points = contacts.point[-1, touching]
    np.testing.assert_allclose(points[:, 0], 0.045, atol=5e-4)  # at the wall, within δ
    assert result.tip[-1, 0] < 0.045 - 0.007  # the tip's centre stays a radius off


def test_a_scene_with_a_free_object_moves_it(tmp_path: Path, capsys) -> None:
    """A ball resting on a box table beside the arm, from a scene file: the run keeps its
    poses in the NPZ (it rests where it was put, within its contact's compliance)."""
    scene = tmp_path / "ball.toml"
    scene.write_text(
        '[[environment]]\ntype = "box"\ncenter = [0.15, 0.0, 0.0]\n'
        "half_extents = [0.05, 0.05, 0.05]\n"
        '[[environment]]\ntype = "object"\nmass = 0.01\n[environment.shape]\n'
        'type = "sphere"\ncenter = [0.15, 0.06, 0.0]\nradius = 0.01\n'
    )
    out = tmp_path / "o"
    code = main([
        "run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.2",
        "--scene", str(scene), "--out", str(out),
    ])  # fmt: skip
    assert code == 0
    contacts = SimulationResult.load_npz(out / "ramp_pid.npz").contacts
    assert contacts is not None
    assert contacts.objects is not None
    assert contacts.objects.shape[1:] == (1, 3)
    np.testing.assert_allclose(contacts.objects[-1, 0, :2], [0.15, 0.06], atol=1e-4)
    assert contacts.objects[-1, 0, 1] < 0.06  # settled into the table by its compliance


def test_a_bad_scene_file_names_the_field(tmp_path: Path, capsys) -> None:
    scene = tmp_path / "bad.toml"
    scene.write_text('[[environment]]\ntype = "sphere"\ncenter = [0, 0.2, 0]\nradius = -1\n')
    code = main(["run", "--scenario", "ramp", "--controller", "pid", "--scene", str(scene)])
    assert code == 2
    assert "environment[0]: Sphere radius must be > 0" in error_line(capsys)


@pytest.mark.parametrize(
    "argv",
    [
        ["control", "--device", "udp://127.0.0.1:9", "--scenario", "wall", "--t-final", "0.1"],
        ["run", "--scenario", "press", "--controller", "mpc", "--robot", "panda",
         "--mount", "panda_hand"],
    ],
    ids=["control", "robot"],
)  # fmt: skip
def test_the_free_space_tools_refuse_a_contact_scenario(argv: list[str], capsys) -> None:
    assert main(argv) == 2
    assert "runs in free space: the" in error_line(capsys)


def test_an_empty_scene_file_is_named(tmp_path: Path, capsys) -> None:
    scene = tmp_path / "empty.toml"
    scene.write_text("environment = []\n")
    code = main(["run", "--scenario", "ramp", "--controller", "pid", "--scene", str(scene)])
    assert code == 2
    assert f"{scene}: the scene has no [[environment]] items" in error_line(capsys)


def test_run_hold_writes_the_two_fingers_and_the_cylinder(tmp_path: Path, capsys) -> None:
    """``softmpc run --scenario hold``: the metrics name the object, the run's NPZ holds both
    fingers' coordinates and the cylinder's pose, the replay draws the palm's two arms and
    the cylinder, the MCAP log keeps the run; --video (the arm alone's drawing) is refused
    before simulating."""
    html = tmp_path / "hold.html"
    argv = ["run", "--scenario", "hold", "--controller", "mpc", "--tau-limit", "0.02",
            "--t-final", "0.002"]  # fmt: skip
    mcap = tmp_path / "hold.mcap"
    code = main([*argv, "--out", str(tmp_path / "o"), "--html", str(html), "--mcap", str(mcap)])
    out = capsys.readouterr().out
    assert code == 0
    metrics = _metrics(out)
    assert len(metrics["object_displacement_max_mm"]) == 1
    assert metrics["first_contact_s"] <= 0.001  # it starts touching both fingers (gap 0)
    result = SimulationResult.load_npz(tmp_path / "o" / "hold_mpc.npz")
    assert result.q.shape[1] == 4
    assert result.contacts is not None
    assert result.contacts.objects is not None
    page = html.read_text(encoding="utf-8")
    found = re.search(r'id="softmpc-commands">(.*?)</script>', page, re.S)
    assert found is not None
    paths = {
        str(umsgpack.unpackb(base64.b64decode(c)).get("path")) for c in json.loads(found.group(1))
    }
    assert "/softmpc/mount1" in paths  # the second finger's node
    assert "/softmpc/environment/obstacle0" in paths  # the cylinder
    from softmpc.io.mcap_log import read_result

    logged = read_result(mcap)  # each finger's markers drawn, the coordinates kept
    np.testing.assert_allclose(logged.q, result.q)
    assert main([*argv, "--video", str(tmp_path / "hold.gif")]) == 2
    assert "drives 2 fingers" in error_line(capsys)


def test_a_scene_around_a_robot_is_in_its_world_frame(tmp_path: Path, capsys) -> None:
    """``--robot`` with ``--scene``: a ball around the Panda-carried finger's tip (its world
    position at the start) is refused as the arm starting inside it, and one far away runs."""
    import softmpc
    from softmpc.references import paper_ramp
    from softmpc.studies.hybrid.scenarios import start_pose

    robot = softmpc.HybridRobot("panda", "panda_hand", softmpc.PAPER_ARM, backend="numpy")
    q0 = np.r_[start_pose(robot), paper_ramp(0.0)]  # where the run starts
    tip = robot.tip_position(q0).tolist()
    argv = ["run", "--robot", "panda", "--mount", "panda_hand", "--scenario", "ramp",
            "--controller", "mpc", "--t-final", "0.002", "--scene"]  # fmt: skip
    for name, centre, code in (("inside", tip, 2), ("far", [2.0, 2.0, 2.0], 0)):
        scene = tmp_path / f"{name}.toml"
        scene.write_text(f'[[environment]]\ntype = "sphere"\ncenter = {centre}\nradius = 0.01\n')
        assert main([*argv, str(scene)]) == code
        if code:
            assert "the arm starts inside environment[0] (Sphere)" in error_line(capsys)
        else:
            assert _metrics(capsys.readouterr().out)["contact_fraction"] == 0.0


def test_an_arm_file_s_environment_is_the_run_s(tmp_path: Path, capsys) -> None:
    """``[[environment]]`` in the ``--arm`` file: the ramp meets its wall (as the same wall
    in a ``--scene`` file does), ``--scene`` replaces it, and a bad table is named before
    the run."""
    import softmpc
    from softmpc.io.arm_file import arm_to_toml, load_arm

    arm_file = tmp_path / "walled.toml"
    arm_file.write_text(arm_to_toml(softmpc.PAPER_ARM) + WALL)
    assert load_arm(arm_file) == softmpc.PAPER_ARM  # the arm is the same
    argv = ["run", "--arm", str(arm_file), "--scenario", "ramp", "--controller", "pid",
            "--tau-limit", "0.05", "--t-final", "1.5"]  # fmt: skip
    assert main(argv) == 0
    walled = _metrics(capsys.readouterr().out)
    assert walled["contact_force_peak_n"] > 0.05
    scene = tmp_path / "far.toml"
    scene.write_text('[[environment]]\ntype = "sphere"\ncenter = [1.0, 1.0, 0.0]\nradius = 0.01\n')
    assert main([*argv, "--scene", str(scene)]) == 0
    assert _metrics(capsys.readouterr().out)["contact_force_peak_n"] == 0.0
    hold = ["run", "--arm", str(arm_file), "--scenario", "hold", "--controller", "pid"]
    assert main(hold) == 2  # the arm's frame is not the palm's world
    assert "is in the arm's own frame, and this run's world is the hold" in error_line(capsys)
    arm_file.write_text(arm_to_toml(softmpc.PAPER_ARM) + WALL.replace("normal", "normals"))
    assert main(argv) == 2
    assert f"{arm_file}: unknown key 'environment[0].normals'" in error_line(capsys)
