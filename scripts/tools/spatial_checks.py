"""The figures of the spatial prototype's checks (docs/model.md, section 11).

0. σ = sin(θ/2)/θ and its w-derivatives (softmpc/model/spatial/half_angle.py) against
   60-digit mpmath, at and around the series switch θ = 1 and elsewhere.
1. Against the independent Lagrangian (tests/support/spatial_lagrangian.py, 60 digits): for 1-4
   segments without, with and with mixed elongation, at random states, at the straight
   pose and across the series switches (θ = 0, 1e-12, 1e-8, 0.25·(1 ± 1e-9), 1 ± 1e-9,
   2 − 1e-9), and near 2π in the worst direction (φ = 45°): the largest error of M, h and
   the tip relative to their natural sizes (total mass at full reach), and the largest
   entrywise relative error over the entries above 1e-8 of that size.
2. The planar restriction (by = 0, no elongation, gravity in x-z) against CurvatureDynamics:
   the largest relative difference of M and h on the in-plane coordinates.
3. Energy along 1 s of free motion (the arm and state of tests/model/spatial/test_spatial_energy.py,
   DOP853 at rtol 1e-9): its drift without damping; with damping, its largest rise and
   the largest mismatch of the energy balance E(t) + dissipated work = E(0).

Run from the repository root (a few minutes):

    OPENBLAS_NUM_THREADS=1 python scripts/tools/spatial_checks.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

from spatial_helpers import ELONGATION, bending, random_arm, random_state, reference, scales
from test_spatial_energy import arm as energy_arm
from test_spatial_energy import run as energy_run
from test_spatial_jet import sigma_exact
from test_spatial_planar import in_plane, twin_arms

import softmpc
from softmpc.model.spatial.half_angle import half_sinc_of_square
from softmpc.model.spatial.kinematics import tip_position

SWITCHES = (0.0, 1e-12, 1e-8, 0.25 * (1 - 1e-9), 0.25 * (1 + 1e-9), 1 - 1e-9, 1 + 1e-9, 2 - 1e-9)


def errors(dyn: softmpc.CurvatureDynamics, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """(M, h, tip) errors relative to their sizes, and the largest entrywise relative error."""
    arm = dyn.arm
    ref = reference(arm, q, dq)
    m_size, c_size, g_size = scales(arm, dq)
    M, h = dyn.mass_matrix_and_bias(q, dq)
    h_ref = ref.coriolis + ref.gravity + arm.damping * dq + arm.stiffness * q
    entrywise = []
    for mine, theirs, size in ((M, ref.mass_matrix, m_size), (h, h_ref, c_size + g_size)):
        big = np.abs(theirs) > 1e-8 * size
        entrywise.append(np.max(np.abs(mine - theirs)[big] / np.abs(theirs[big]), initial=0.0))
    return np.array(
        [
            np.abs(M - ref.mass_matrix).max() / m_size,
            np.abs(h - h_ref).max() / (c_size + g_size),
            np.abs(tip_position(q, arm) - ref.tip).max() / arm.total_length,
            max(entrywise),
        ]
    )


def main() -> None:
    rng = np.random.default_rng(2026)
    print("| θ [rad] | σ | σ_w | σ_ww | σ_www |")
    print("|---|---|---|---|---|")
    for theta in (1e-8, 0.25, 0.25 * (1 + 1e-9), 0.5, 1 - 1e-9, 1 + 1e-9, 2.0, 4.0, 6.2):
        values = half_sinc_of_square(theta * theta)
        cells = []
        for k, value in enumerate(values):
            exact = float(sigma_exact(theta * theta, k))
            cells.append(f"{abs(value - exact) / abs(exact):.1e}")
        print(f"| {theta:.10g} | " + " | ".join(cells) + " |")
    print()
    print("| arm | states | M / size | h / size | tip / length | largest relative |")
    print("|---|---|---|---|---|---|")
    for n in (1, 2, 3, 4):
        for elongation in ELONGATION:
            arm = random_arm(rng, n, elongation)
            dyn = softmpc.CurvatureDynamics(arm)
            worst = np.zeros(4)
            count = 0
            for theta in (None, None, None, *SWITCHES):
                q, dq = random_state(rng, arm)
                if theta is not None:
                    q[0:2] = bending(theta, rng.uniform(-math.pi, math.pi))
                worst = np.maximum(worst, errors(dyn, q, dq))
                count += 1
            print(
                f"| n={n}, elongation {elongation} | {count} | "
                + " | ".join(f"{e:.1e}" for e in worst)
                + " |"
            )
    print()
    print("| θ [rad], φ = 45° | M / size | h / size | tip / length | largest relative |")
    print("|---|---|---|---|---|")
    arm = random_arm(rng, 2, "mixed")
    dyn = softmpc.CurvatureDynamics(arm)
    for theta in (5.5, 6.0, 6.2, 6.25, 6.27, 6.28):
        worst = np.zeros(4)
        for _ in range(3):
            q, dq = random_state(rng, arm)
            q[0:2] = bending(theta, math.pi / 4)
            worst = np.maximum(worst, errors(dyn, q, dq))
        print(f"| {theta} | " + " | ".join(f"{e:.1e}" for e in worst) + " |")
    print()
    worst_m = worst_h = 0.0
    for n in (1, 2, 3, 4):
        planar, spatial = twin_arms(rng, n, inertia=n % 2 == 0)
        pdyn, sdyn = softmpc.CurvatureDynamics(planar), softmpc.CurvatureDynamics(spatial)
        for q in rng.uniform(-2.5, 2.5, (5, n)):
            dq = rng.uniform(-3.0, 3.0, n)
            Mp, hp = pdyn.mass_matrix_and_bias(q, dq)
            Ms, hs = sdyn.mass_matrix_and_bias(in_plane(q), in_plane(dq))
            worst_m = max(worst_m, np.abs(Ms[::2, ::2] - Mp).max() / np.abs(Mp).max())
            worst_h = max(worst_h, np.abs(hs[::2] - hp).max() / np.abs(hp).max())
    print(f"planar restriction, n = 1-4, 20 states: M {worst_m:.1e}, h {worst_h:.1e} (relative)")
    for damped in (False, True):
        _, energy, work = energy_run(softmpc.CurvatureDynamics(energy_arm(damped)))
        drift = np.abs(energy - energy[0]).max()
        balance = np.abs(energy + work - energy[0]).max()
        print(
            f"energy, {'damped' if damped else 'free'}: E(0) = {energy[0]:.6f} J, "
            f"E(1 s) = {energy[-1]:.6f} J, max |E - E(0)| = {drift:.1e} J, "
            f"largest rise {np.diff(energy).max():.1e} J, balance {balance:.1e} J"
        )


if __name__ == "__main__":
    main()
