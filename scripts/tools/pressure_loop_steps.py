"""The pressure loop's small steps against its equivalent lag, for every valve of the study.

For each supply pressure and valve conductance of the valve study
(softmpc.studies.actuation.SUPPLIES, CONDUCTANCES), a PressureLoop (default gain, p_max
150 kPa) around a fixed-volume ValveChamber steps its set-point by 20 kPa about the middle
of the range (65 -> 85 kPa, filling; 85 -> 65 kPa, venting: within the loop's linear
range, the valve not saturated). The time to 63 % of the step is compared with the
equivalent lag's T_up and T_down (softmpc.controllers.pressure_loop.equivalent_lag).
Prints the table (Markdown) of docs/actuation.md. Run from the repository root:

    python scripts/tools/pressure_loop_steps.py
"""

from __future__ import annotations

import math

import numpy as np

import softmpc
from softmpc.controllers.pressure_loop import PressureLoop, equivalent_lag
from softmpc.studies.actuation import CONDUCTANCES, FINGER_P_MAX, SUPPLIES

STEP_AT = 0.2  # [s]
T_FINAL = 0.4  # [s]


class Steps:
    """Pressure commands [Pa]: ``before`` until STEP_AT, then ``after``."""

    def __init__(self, before: float, after: float) -> None:
        self.before, self.after = before, after

    def reset(self) -> None:
        """Nothing to reset."""

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        return np.full(2, self.before if t < STEP_AT else self.after)


def time_to_63(valve: softmpc.ValveChamber, before: float, after: float) -> float:
    """The loop's time from the step to 63 % of it [s]."""
    plant = softmpc.Plant(softmpc.CurvatureDynamics(softmpc.PAPER_ARM), valve)
    loop = PressureLoop(Steps(before, after), plant, p_max=FINGER_P_MAX)
    res = softmpc.simulate(plant, loop, softmpc.constant([0.0, 0.0]), T_FINAL, integrator="dp5")
    assert res.z is not None
    later = res.t >= STEP_AT
    t, p = res.t[later] - STEP_AT, res.z[later, 0]
    return float(np.interp(1.0 - math.exp(-1.0), (p - p[0]) / (after - p[0]), t))


def main() -> None:
    print(
        "| supply [kPa] | C [m³/(s·Pa)] | T_up [ms] | measured [ms] | ratio "
        "| T_down [ms] | measured [ms] | ratio |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for supply in SUPPLIES:
        for conductance in CONDUCTANCES:
            valve = softmpc.ValveChamber(
                gain=1e-6, conductance=conductance, supply_pressure=supply, volume_slope=0.0
            )
            lag = equivalent_lag(valve, p_max=FINGER_P_MAX)
            up, down = (float(np.ravel(v)[0]) for v in (lag.tau_up, lag.tau_down))
            fill = time_to_63(valve, 65e3, 85e3)
            vent = time_to_63(valve, 85e3, 65e3)
            print(
                f"| {supply / 1e3:g} | {conductance:g} | {up * 1e3:.2f} | {fill * 1e3:.2f} "
                f"| {fill / up:.2f} | {down * 1e3:.2f} | {vent * 1e3:.2f} | {vent / down:.2f} |"
            )


if __name__ == "__main__":
    main()
