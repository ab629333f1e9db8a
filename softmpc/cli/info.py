"""``softmpc info``: the arm's summary (segments, DOFs, M(0), time constants, stable step)."""

from __future__ import annotations

import argparse

import numpy as np

from softmpc.cli.common import Subparsers, add_command_parser, load_arm_option
from softmpc.model.arm import SoftArm

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc info``."""
    return add_command_parser(
        subparsers,
        "info",
        help="the arm's summary: segments, rigid DOFs, M(0), time constants, stable step",
    )


def run(args: argparse.Namespace) -> int:
    """Print the arm's summary: which backend and integrator run it, and why."""
    from softmpc.model.dynamics import CurvatureDynamics
    from softmpc.sim.integrators.selection import MAX_CONDITION, integration_summary

    arm = load_arm_option(args)
    dyn = CurvatureDynamics(arm)
    summary = integration_summary(dyn)
    source = getattr(args, "arm", None) or "the paper's arm (Table III)"
    print(f"arm: {source}")
    print(f"gravity [m/s²]: {list(arm.gravity)}")
    print(_segment_table(arm))
    for i, seg in enumerate(arm.segments, start=1):
        if seg.viscoelastic:
            branches = ", ".join(
                f"k = {k:.4g} N·m/rad, τ = {tau:.4g} s" for k, tau in seg.viscoelastic
            )
            print(f"segment {i} viscoelastic branches: {branches}")
    if arm.is_spatial:
        print(_spatial_table(arm))
        print(
            f"spatial coordinates n: {dyn.n} ({', '.join(dyn.coordinate_names)}); rigid "
            f"equivalent DOFs (8 per segment, docs/model.md section 10): {dyn.rigid_dof}"
        )
    else:
        print(f"curvature DOFs n: {dyn.n}; rigid RPPR equivalent DOFs (4n): {dyn.rigid_dof}")
    print(_actuator_line(arm))
    print(f"dynamics backend: {summary['backend']} ({summary['backend_reason']})")
    print("M(q = 0) [kg·m²]:")
    for row in dyn.mass_matrix(np.zeros(dyn.n)):
        print("  " + "  ".join(f"{x:12.6e}" for x in row))
    condition = summary["mass_matrix_condition"]
    if summary["integrable"]:
        max_step = summary["dp5_stable_step"]
        print(
            f"fastest time constant of the plant at q = 0: {summary['fastest_time_constant']:.4g} s"
        )
        print(
            f"largest stable Dormand-Prince 5 physics step at q = 0: {max_step:.4g} s"
            f" (the paper's 1 ms step is {'stable' if max_step > 1e-3 else 'unstable'})"
        )
        print(f"DP5 default physics step (integrator='dp5'): {summary['dp5_step']:.4g} s")
        print(f"condition number of M(q = 0): {condition:.3g}")
    else:
        print(
            f"condition number of M(q = 0): {condition:.3g}, above {MAX_CONDITION:g}: "
            "softmpc.simulate refuses this arm, and its time constants and stable steps "
            "cannot be resolved (give the segments rotational inertia, or use fewer, longer "
            "segments of comparable masses and lengths)"
        )
    print(
        f"default integrator of softmpc.simulate: {summary['integrator']} "
        f"({summary['integrator_reason']})"
    )
    return 0


def _spatial_table(arm: SoftArm) -> str:
    rows = [
        "segment  elongation  stiffness_y [N·m/rad]  damping_y [N·m·s/rad]  axial_stiffness "
        "[N·m]  axial_damping [N·m·s]  axial_inertia [kg·m²]"
    ]
    for i, s in enumerate(arm.segments, start=1):
        ky, dy = s.coordinate_stiffness[1], s.coordinate_damping[1]
        rows.append(
            f"{i:>7}  {'yes' if s.elongation else 'no':>10}  {ky:>21.4g}  {dy:>21.4g}  "
            f"{s.axial_stiffness:>21.4g}  {s.axial_damping:>21.4g}  {s.axial_inertia:>21.4g}"
        )
    return "\n".join(rows)


def _segment_table(arm: SoftArm) -> str:
    header = (
        "segment  length [m]  mass [kg]  stiffness [N·m/rad]  damping [N·m·s/rad]  inertia [kg·m²]"
    )
    rows = [header]
    for i, s in enumerate(arm.segments, start=1):
        rows.append(
            f"{i:>7}  {s.length:>10.4g}  {s.mass:>9.4g}  {s.stiffness:>19.4g}  "
            f"{s.damping:>19.4g}  {s.inertia:>15.4g}"
        )
    return "\n".join(rows)


def _actuator_line(arm: SoftArm) -> str:
    """What the arm's commands are: the actuator, its inputs and their box, its states; for
    tendons each one's offsets, μ and limit too."""
    from softmpc.model.actuators import PressureLag, Tendons, ValveChamber

    actuator = arm.actuator
    if actuator is None:
        return "actuator: none (the ideal torque input: one generalized force per coordinate)"
    name = type(actuator).__name__
    unit = {PressureLag: "Pa", ValveChamber: "valve opening", Tendons: "N"}.get(type(actuator), "")
    line = f"actuator: {name}, {actuator.n_inputs} commands"
    if isinstance(actuator, PressureLag | ValveChamber | Tendons):
        low, high = actuator.command_box()
        line += f" in [{float(low.min()):g}, {float(high.max()):g}] [{unit}]"
    line += f", {actuator.n_states} states"
    if isinstance(actuator, Tendons):
        friction = np.broadcast_to(
            np.asarray(actuator.friction, dtype=float), (actuator.n_tendons,)
        )
        rows: tuple[tuple[object, ...], ...] = actuator.offsets  # type: ignore[assignment]
        for j, offsets in enumerate(rows):
            line += f"\n  tendon {j + 1}: offsets {list(offsets)} m, μ = {friction[j]:g}"
    return line
