"""Spatial arms on the command line: softmpc info, urdf and run with models/spatial_trunk.toml."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import umsgpack
from cli_helpers import error_line

from softmpc.cli import main
from softmpc.sim.result import SimulationResult

TRUNK = Path(__file__).resolve().parents[2] / "models" / "spatial_trunk.toml"


def test_info_and_urdf_describe_the_trunk(tmp_path: Path, capsys) -> None:
    assert main(["info", "--arm", str(TRUNK)]) == 0
    out = capsys.readouterr().out
    assert "spatial coordinates n: 9 (bx1, by1, e1, bx2, by2, e2, bx3, by3, e3)" in out
    assert "rigid equivalent DOFs (8 per segment" in out
    assert main(["urdf", "--arm", str(TRUNK), "--out", str(tmp_path / "trunk.urdf")]) == 0
    model = pin.buildModelFromXML((tmp_path / "trunk.urdf").read_text())
    assert model.nq == 24


def test_run_the_circle_on_the_trunk(tmp_path: Path, capsys) -> None:
    out, html = tmp_path / "o", tmp_path / "replay.html"
    args = ["run", "--arm", str(TRUNK), "--scenario", "circle", "--controller", "pid"]
    assert main([*args, "--t-final", "0.05", "--out", str(out), "--html", str(html)]) == 0
    text = capsys.readouterr().out
    metrics = json.loads(text[text.index("{") : text.rindex("}") + 1])
    assert len(metrics["settling_time_s"]) == 9
    result = SimulationResult.load_npz(out / "circle_pid.npz")
    assert result.tip.shape == (51, 3)
    assert (out / "coordinate_e3.png").stat().st_size > 0
    assert (out / "tip_path.png").exists()
    assert not (out / "curvature_segment1.png").exists()
    page = html.read_text()
    found = re.search(r'id="softmpc-commands">(.*?)</script>', page, re.S)
    assert found is not None
    commands = [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(found.group(1))]
    paths = {str(c.get("path")) for c in commands}
    assert "/softmpc/arm/piece000" in paths
    assert "/softmpc/arm/boundary3" in paths
    np.testing.assert_allclose(result.q[0], 0.0, atol=0)


def test_a_planar_scenario_on_the_trunk_is_refused(capsys) -> None:
    code = main(["run", "--arm", str(TRUNK), "--scenario", "ramp", "--controller", "mpc"])
    assert code == 2
    assert error_line(capsys) == (
        "softmpc: error: the ramp scenario is for planar arms, got a spatial arm; its "
        "scenarios are ['circle', 'figure8']"
    )


def test_run_the_circle_into_an_mcap_file(tmp_path: Path, capsys) -> None:
    """--mcap of a spatial run: the joints named per coordinate, the backbone markers in
    3-D, and the MCAP read back into the run's coordinates."""
    from softmpc.io.mcap_log import read_result

    mcap = tmp_path / "trunk.mcap"
    args = ["run", "--arm", str(TRUNK), "--scenario", "circle", "--controller", "pid"]
    assert (
        main([*args, "--t-final", "0.05", "--mcap", str(mcap), "--out", str(tmp_path / "o")]) == 0
    )
    capsys.readouterr()
    logged = read_result(mcap)
    result = SimulationResult.load_npz(tmp_path / "o" / "circle_pid.npz")
    np.testing.assert_allclose(logged.q, result.q)
