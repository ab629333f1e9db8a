"""The contact model's checks, with numbers and figures for docs/contact.md.

Free objects on an incline (sliding against sticking, creep) and dropped on a floor
(impacts), each beside the same case in MuJoCo (the peer; tests/model/contact/test_contact_mujoco.py
runs these functions too), the pressed arm against the constrained-equilibrium oracle of
tests/support/contact_statics.py, the pressed plant's eigenvalues, and the cost of one
contact evaluation in NumPy and in the compiled core. Run from the repository root:

    python scripts/tools/contact_study.py --figures docs/figures

prints Markdown tables and writes contact_incline.png and contact_impacts.png;
``--cost`` prints the cost table alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import softmpc
from softmpc.model.contact.body import ArmContactModel
from softmpc.model.contact.free_body import FreeBodies, simulate_free_bodies
from softmpc.model.contact.shapes import rotation_about
from softmpc.model.contact.statics import pressed_eigenvalues, pressed_equilibrium

G = 9.81
HALF = (0.02, 0.015, 0.01)  # the box's half extents [m], the short one along the normal
MASS = 0.05  # [kg]
RADIUS = 0.02  # the ball's [m]
MU = 0.5


def incline_normal(alpha: float) -> np.ndarray:
    """The normal of a plane tilted by α about y: downhill is +x, gravity −z."""
    return np.array([np.sin(alpha), 0.0, np.cos(alpha)])


def downhill(alpha: float, centre: np.ndarray) -> np.ndarray:
    """Distance travelled downhill from the first sample [m]."""
    return (centre - centre[0]) @ np.array([np.cos(alpha), 0.0, -np.sin(alpha)])


def mujoco_run(
    alpha: float, mu: float, body: str, t_final: float, height: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo: a box or a ball set on a plane tilted by α about y (or ``height`` above it).

    Soft-constraint contacts with MuJoCo's default solref (0.02 s, critically damped),
    elliptic friction cones, impratio 10, implicitfast at 0.2 ms.

    Returns:
        (t (N,) [s], centre (N, 3) [m]) every millisecond.
    """
    import mujoco

    normal = incline_normal(alpha)
    if body == "box":
        geom = f'<geom type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" friction="{mu} 0 0"'
        start = (HALF[2] + height) * normal
    else:
        geom = f'<geom type="sphere" size="{RADIUS}" friction="{mu} 0 0"'
        start = (RADIUS + height) * normal
    xml = f"""
    <mujoco>
      <compiler angle="radian"/>
      <option timestep="0.0002" gravity="0 0 -{G}" cone="elliptic" impratio="10"
              integrator="implicitfast"/>
      <worldbody>
        <geom type="plane" size="1 1 0.1" euler="0 {alpha} 0" friction="{mu} 0 0"/>
        <body pos="{start[0]} {start[1]} {start[2]}" euler="0 {alpha} 0">
          <freejoint/>
          {geom} mass="{MASS}"/>
        </body>
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    every = round(1e-3 / model.opt.timestep)
    t, centre = [0.0], [data.qpos[:3].copy()]
    while data.time < t_final - 1e-9:
        mujoco.mj_step(model, data, nstep=every)
        t.append(data.time)
        centre.append(data.qpos[:3].copy())
    return np.array(t), np.array(centre)


def softmpc_run(
    alpha: float, mu: float, body: str, t_final: float, height: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same case in softmpc's 6-DOF free-body dynamics (the default contact law).

    Returns:
        (t (N,) [s], centre (N, 3) [m], total energy (N,) [J]) every millisecond.
    """
    normal = incline_normal(alpha)
    plane = softmpc.Plane((0.0, 0.0, 0.0), normal, friction=mu)
    if body == "box":
        centre = (HALF[2] + height) * normal
        shape: softmpc.Box | softmpc.Sphere = softmpc.Box(
            centre, HALF, rotation=rotation_about((0, 1, 0), alpha)
        )
    else:
        shape = softmpc.Sphere((RADIUS + height) * normal, RADIUS)
    world = FreeBodies([softmpc.RigidObject(shape, mass=MASS)], [plane], gravity=(0, 0, -G))
    run = simulate_free_bodies(world, t_final, sample_dt=1e-3)
    return run.t, run.position[:, 0], run.energy


def acceleration(t: np.ndarray, travel: np.ndarray, after: float = 0.15) -> float:
    """The constant acceleration that fits the travel after ``after`` seconds [m/s²]."""
    late = t >= after
    return float(2.0 * np.polyfit(t[late], travel[late], 2)[0])


def incline_table(figures: Path | None) -> None:
    print("\n## A box on an incline (μ = 0.5, 0.4 s)\n")
    print(
        "| tan α / μ | expected | softmpc: travel [mm], accel. or creep | "
        "MuJoCo: travel [mm], accel. |"
    )
    print("| --- | --- | --- | --- |")
    curves = {}
    for ratio in (0.7, 0.9, 1.1, 1.3):
        alpha = float(np.arctan(ratio * MU))
        t, ours, _ = softmpc_run(alpha, MU, "box", 0.4)
        tm, theirs = mujoco_run(alpha, MU, "box", 0.4)
        a, b = downhill(alpha, ours), downhill(alpha, theirs)
        curves[ratio] = (t, a, tm, b)
        if ratio < 1.0:
            creep = 1e-4 * ratio / np.sqrt(1.0 - ratio**2)
            late = t >= 0.2
            rate = np.polyfit(t[late], a[late], 1)[0]
            print(
                f"| {ratio} | sticks (creep {creep * 1e3:.3f} mm/s) | {a[-1] * 1e3:.3f} mm, "
                f"creep {rate * 1e3:.3f} mm/s | {b[-1] * 1e3:.3f} mm |"
            )
        else:
            expected = G * (np.sin(alpha) - MU * np.cos(alpha))
            ours_a, theirs_a = acceleration(t, a), acceleration(tm, b)
            print(
                f"| {ratio} | slides at {expected:.4f} m/s² | {a[-1] * 1e3:.2f} mm, "
                f"{ours_a:.4f} m/s² ({(ours_a / expected - 1) * 100:+.2f} %) | "
                f"{b[-1] * 1e3:.2f} mm, {theirs_a:.4f} m/s² "
                f"({(theirs_a / expected - 1) * 100:+.2f} %) |"
            )
    alpha = np.radians(20.0)
    t, ours, _ = softmpc_run(alpha, 1.0, "ball", 0.4)
    tm, theirs = mujoco_run(alpha, 1.0, "ball", 0.4)
    expected = 5.0 / 7.0 * G * np.sin(alpha)
    ours_a, theirs_a = (
        acceleration(t, downhill(alpha, ours)),
        acceleration(tm, downhill(alpha, theirs)),
    )
    print(
        f"\nA ball rolling down 20° (μ = 1): expected (5/7) g sin α = {expected:.4f} m/s², "
        f"softmpc {ours_a:.4f} ({(ours_a / expected - 1) * 100:+.2f} %), MuJoCo {theirs_a:.4f} "
        f"({(theirs_a / expected - 1) * 100:+.2f} %)."
    )
    t, ours, _ = softmpc_run(0.0, MU, "box", 0.4)
    _, theirs = mujoco_run(0.0, MU, "box", 0.4)
    depth = (MASS * G / 4 / softmpc.Plane((0, 0, 0), (0, 0, 1)).stiffness) ** (2 / 3)
    print(
        f"\nRest on a flat floor (box half height {HALF[2] * 1e3:.1f} mm): softmpc's centre at "
        f"{ours[-1, 2] * 1e3:.4f} mm (expected {(HALF[2] - depth) * 1e3:.4f}: 4 corners, "
        f"δ = (m g / 4k)^(2/3)), MuJoCo's at {theirs[-1, 2] * 1e3:.4f} mm."
    )
    if figures is not None:
        _incline_figure(curves, figures / "contact_incline.png")


def _incline_figure(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ratio, (t, ours, tm, theirs) in curves.items():
        ax = axes[0] if ratio > 1.0 else axes[1]
        (line,) = ax.plot(t, ours * 1e3, label=f"softmpc, tan α = {ratio} μ")
        ax.plot(tm, theirs * 1e3, "--", color=line.get_color(), label=f"MuJoCo, tan α = {ratio} μ")
    axes[0].set_title("sliding (tan α > μ)")
    axes[1].set_title("sticking (tan α < μ)")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.set_ylabel("travel downhill [mm]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def impacts(figures: Path | None) -> None:
    print("\n## A ball dropped 3 cm onto a floor (0.4 s)\n")
    t, ours, energy = softmpc_run(0.0, MU, "ball", 0.4, height=0.03)
    tm, theirs = mujoco_run(0.0, MU, "ball", 0.4, height=0.03)
    height = ours[:, 2] - RADIUS
    touching = height < 0.0
    starts = np.flatnonzero(touching[1:] & ~touching[:-1])
    ends = np.flatnonzero(~touching[1:] & touching[:-1])
    print("| impact | at [s] | energy before [mJ] | after [mJ] | lost |")
    print("| --- | --- | --- | --- | --- |")
    for k, (begin, end) in enumerate(zip(starts, ends, strict=False)):
        before, after = energy[begin], energy[end + 1]
        print(
            f"| {k + 1} | {t[begin]:.3f} | {before * 1e3:.4f} | {after * 1e3:.4f} | "
            f"{(1 - after / before) * 100:.1f} % |"
        )
    print(f"\nLargest rise of the total energy between samples: {np.max(np.diff(energy)):.3g} J.")
    print(
        f"Highest rebound after the first impact: softmpc {1e3 * rebound(t, height):.3f} mm, "
        f"MuJoCo {1e3 * rebound(tm, theirs[:, 2] - RADIUS):.3f} mm."
    )
    if figures is not None:
        _impact_figure(
            t, height, energy, tm, theirs[:, 2] - RADIUS, figures / "contact_impacts.png"
        )


def rebound(t: np.ndarray, height: np.ndarray) -> float:
    """The highest point after the first impact [m] (0 if it never leaves the floor)."""
    first = int(np.argmax(height < 0.0))
    return float(max(height[first:].max(), 0.0))


def _impact_figure(t, height, energy, tm, theirs, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    top.plot(t, height * 1e3, label="softmpc (Hunt–Crossley, d = 5 s/m)")
    top.plot(tm, theirs * 1e3, "--", label="MuJoCo (solref 0.02 s)")
    top.set_ylabel("gap to the floor [mm]")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bottom.plot(t, energy * 1e3)
    bottom.set_ylabel("softmpc total energy [mJ]")
    bottom.set_xlabel("t [s]")
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def pressed_arm() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
    from contact_statics import ArmData, constrained_equilibrium

    arm = softmpc.PAPER_ARM
    data = ArmData(arm.lengths, arm.masses, arm.stiffness, arm.segments[0].radius, G)
    dyn = softmpc.CurvatureDynamics(arm)
    cases = {
        "wall": ((0.07, 0.0), (-1.0, 0.0), (0.06, 0.04)),
        "slanted wall": ((0.09, 0.0), (-1.0, -0.4), (0.07, 0.05)),
        "tip under a ceiling": ((0.0, 0.14), (-0.3, -1.0), (0.04, 0.03)),
    }
    print("\n## The paper's arm pressed against a frictionless plane\n")
    print("| case | k [N/m^1.5] | q [rad] | oracle q | abs(Δq)/abs(q) | force [N] | oracle | Δf |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, (point, normal, tau) in cases.items():
        p, n, t = (np.array(v, dtype=float) for v in (point, normal, tau))
        n /= np.linalg.norm(n)
        oracle = constrained_equilibrium(t, data, p, n, np.zeros(2))
        for k in (1e5, 1e7):
            plane = softmpc.Plane((*p, 0.0), (*n, 0.0), friction=0.0, stiffness=k)
            q, state = pressed_equilibrium(dyn, ArmContactModel(arm, [plane]), t)
            force = float(np.linalg.norm(state.force.sum(axis=0)))
            print(
                f"| {name} | {k:.0e} | {np.round(q, 4).tolist()} | "
                f"{np.round(oracle.q, 4).tolist()} | "
                f"{np.linalg.norm(q - oracle.q) / np.linalg.norm(oracle.q) * 100:.2f} % | "
                f"{force:.4f} | {oracle.normal_force:.4f} | "
                f"{(force / oracle.normal_force - 1) * 100:+.2f} % |"
            )
    print("\nEigenvalues of the pressed plant (wall case, default stiffness and damping) [1/s]:\n")
    print("| friction μ | v_s [m/s] | fastest | contact spring | slowest |")
    print("| --- | --- | --- | --- | --- |")
    p, n, t = np.array([0.07, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.06, 0.04])
    pressed_q, _ = pressed_equilibrium(
        dyn, ArmContactModel(arm, [softmpc.Plane(p, n, friction=0.0)]), t
    )
    free = pressed_eigenvalues(dyn, ArmContactModel(arm, []), t, pressed_q)
    print(f"| no contact, same q | - | {free[0]:.4g} | - | {free[-1]:.4g} |")
    for mu, slip in ((0.0, 1e-4), (0.5, 1e-4), (0.5, 1e-3), (0.5, 1e-2), (0.5, 1e-1)):
        model = ArmContactModel(arm, [softmpc.Plane(p, n, friction=mu, slip_velocity=slip)])
        q, _ = pressed_equilibrium(dyn, model, t)
        ev = pressed_eigenvalues(dyn, model, t, q)
        print(f"| {mu} | {slip:g} | {ev[0]:.4g} | {ev[1]:.4g} | {ev[-1]:.4g} |")


def per_call(fn, batches: int, size: int) -> float:
    """The median over ``batches`` batches of ``size`` calls of fn's time per call [s]."""
    fn()
    times = []
    for _ in range(batches):
        start = time.perf_counter()
        for _ in range(size):
            fn()
        times.append((time.perf_counter() - start) / size)
    return float(np.median(times))


def cost() -> None:
    """Q's cost in NumPy (ArmContactModel) and in the compiled core (its Contacts), per call."""
    from softmpc.model.backends.compiled import core_contacts

    arm = softmpc.PAPER_ARM
    dyn = softmpc.CurvatureDynamics(arm, backend="numpy")
    compiled = softmpc.CurvatureDynamics(arm, backend="compiled")
    q, dq = np.array([0.6, 0.5]), np.array([0.1, 0.2])
    scenes = {
        "no environment": [],
        "a plane, not touching": [softmpc.Plane((0.5, 0, 0), (-1, 0, 0))],
        "a plane, touching": [softmpc.Plane((0.08, 0, 0), (-1, 0, 0))],
        "a box, touching": [softmpc.Box((0.087, 0.11, 0), (0.01, 0.01, 0.01))],
        "4 shapes, one touching": [
            softmpc.Plane((0.08, 0, 0), (-1, 0, 0)),
            softmpc.Sphere((0.5, 0, 0), 0.1),
            softmpc.Box((-0.5, 0, 0), (0.1, 0.1, 0.1)),
            softmpc.Cylinder((0, 0.5, 0), (0, 0, 1), 0.05),
        ],
    }
    tau = np.zeros(2)
    baseline = per_call(lambda: dyn.backend.forward(q, dq, tau, None), 41, 10)
    core_forward = per_call(lambda: compiled.backend.forward(q, dq, tau, None), 201, 200)
    load = os.getloadavg()
    print(
        f"\n## Cost of one contact evaluation (load average {load[0]:.2f}, "
        f"{os.cpu_count()} cores; medians of batches)\n"
    )
    print(
        f"The forward dynamics of the same arm: NumPy backend {baseline * 1e6:.0f} µs, "
        f"compiled backend {core_forward * 1e6:.2f} µs (both called from Python).\n"
    )
    print(
        "| scene | Q(q, q̇), NumPy [µs] | × NumPy forward | Q and its Jacobians, NumPy [µs] "
        "| Q(q, q̇), core [µs] | NumPy / core |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for name, items in scenes.items():
        model = ArmContactModel(arm, items)
        contacts = core_contacts(model)
        force = per_call(lambda model=model: model.generalized_force(q, dq), 41, 5)
        jac = per_call(lambda model=model: model.generalized_force_jacobians(q, dq), 21, 2)
        fast = per_call(lambda c=contacts: c.generalized_force(q, dq), 201, 200)
        print(
            f"| {name} | {force * 1e6:.0f} | {force / baseline:.1f} | {jac * 1e6:.0f} "
            f"| {fast * 1e6:.2f} | {force / fast:.0f} |"
        )
    # Inside the core's plant (no Python in between): one right-hand side of the pressed arm
    # in DP5 stages of a period of 1000 substeps of 1 µs, with and without its Contacts.
    wall = ArmContactModel(arm, [softmpc.Plane((0.07, 0, 0), (-1, 0, 0))])
    contacts = core_contacts(wall)
    x, u = np.array([0.45, 0.45, 0.0, 0.0]), np.array([0.06, 0.04])
    assert wall.contacts(x[:2], x[2:]).active.any()
    core = compiled.backend.core

    def period(with_contacts: bool) -> None:
        core.advance_dp5(
            x, u, 1e-6, 1000, 100.0, 1e4, None, None, None, contacts if with_contacts else None
        )

    plain = per_call(lambda: period(False), 21, 2) / 6000
    pressed = per_call(lambda: period(True), 21, 2) / 6000
    print(
        f"\nIn the core's plant, one right-hand side of the arm pressed against the plane: "
        f"{pressed * 1e6:.2f} µs with its Contacts, {plain * 1e6:.2f} µs without "
        f"(DP5 stages of advance_dp5)."
    )
    print(f"\n(load average after: {os.getloadavg()[0]:.2f})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=None, help="folder for the figures")
    parser.add_argument(
        "--cost", action="store_true", help="print only the cost of one contact evaluation"
    )
    args = parser.parse_args(argv)
    if args.cost:
        cost()
        return 0
    incline_table(args.figures)
    impacts(args.figures)
    pressed_arm()
    cost()
    return 0


if __name__ == "__main__":
    sys.exit(main())
