"""The hysteresis sweep and creep of softmpc/analysis/viscoelastic.py: the loop a
viscoelastic segment traces encloses the energy its dampers dissipate over the cycle."""

from __future__ import annotations

import numpy as np
import pytest

from softmpc.analysis.viscoelastic import creep, hysteresis_sweep
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import Segment, SoftArm
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.model.plant import Plant

K, D = 0.068, 0.0029


def segment_arm(branches: tuple[tuple[float, float], ...]) -> SoftArm:
    """One segment in zero gravity (the loop is the material's alone)."""
    return SoftArm(
        segments=(Segment(0.067, 0.02, K, D, viscoelastic=branches),), gravity=(0.0, 0.0, 0.0)
    )


def test_the_loop_encloses_the_energy_dissipated_over_the_cycle() -> None:
    plant = Plant(CurvatureDynamics(segment_arm(((0.04, 0.5),))))
    sweep = hysteresis_sweep(plant, [0.02], period=4.0, cycles=3)
    run, cycle = sweep.run, sweep.last_cycle
    assert plant.viscoelastic is not None
    assert run.z is not None
    power = np.array(
        [
            D * dq[0] ** 2 + plant.viscoelastic.dissipation(q, w)
            for q, dq, w in zip(run.q[cycle], run.dq[cycle], run.z[cycle], strict=True)
        ]
    )
    dissipated = np.trapezoid(power, run.t[cycle])
    assert sweep.loop_work[0] > 0.0
    np.testing.assert_allclose(sweep.loop_work[0], dissipated, rtol=0.02)
    elastic = hysteresis_sweep(segment_arm(()), [0.02], period=4.0, cycles=3)
    assert sweep.loop_work[0] > 2 * elastic.loop_work[0] > 0.0


def test_creep_approaches_the_elastic_equilibrium_slowly() -> None:
    run = creep(segment_arm(((0.04, 0.5),)), [0.02], t_final=6.0)
    final = 0.02 / K
    assert run.q[500, 0] < 0.9 * final  # 0.5 s: the branch still carries torque
    np.testing.assert_allclose(run.q[-1, 0], final, rtol=2e-3)
    assert np.all(np.diff(run.q[300:, 0]) > 0.0)  # creeping monotonically after the transient


def test_a_period_off_the_control_grid_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match="period must be a whole number"):
        hysteresis_sweep(segment_arm(()), [0.01], period=1.0005)
