"""The compiled backend against the NumPy backend, through the backend seam.

``CurvatureDynamics(arm, backend="compiled")`` evaluates M, h and q̈ in the C++ core,
``backend="numpy"`` in NumPy around Pinocchio's Python bindings
(:mod:`softmpc.model.backends`). tests/model/test_dynamics.py checks the default backend against
a hand-derived Lagrangian; here the two backends are checked against each other, entry
point by entry point, and both against the failures they must report rather than return.
"""

from __future__ import annotations

import pickle

import numpy as np
import pinocchio as pin
import pytest

from softmpc import PAPER_ARM, CurvatureDynamics, Segment, SoftArm
from softmpc.errors import InvalidParameterError
from softmpc.model.backends import BACKENDS, DynamicsBackend, backend_status, make_backend
from softmpc.model.half_sinc import SERIES_THRESHOLD
from softmpc.model.layout import CoordinateLayout
from softmpc.sim.integrators.base import DQ_BOUND, Q_BOUND

pytestmark = pytest.mark.skipif(
    not backend_status()[0], reason="the compiled core is not built (NumPy backend only)"
)

# The backends perform the same floating-point operations in different orders (Eigen's and
# NumPy's summation, Pinocchio's C++ and its Python bindings), so they differ by round-off:
# a few ulps of each quantity's size (2.2e-16 each); 1e-13 leaves room for a few hundred.
RTOL = 1e-13


def random_arm(rng: np.random.Generator, n: int) -> SoftArm:
    """Random lengths, masses, stiffness, damping, rotational inertia and 3-D gravity."""
    segments = tuple(
        Segment(
            length=rng.uniform(0.03, 0.12),
            mass=rng.uniform(0.005, 0.05),
            stiffness=rng.uniform(0.0, 0.2),
            damping=rng.uniform(0.0, 0.01),
            inertia=rng.uniform(0.0, 1e-5),
        )
        for _ in range(n)
    )
    return SoftArm(segments=segments, gravity=tuple(rng.uniform(-10.0, 10.0, 3)))


def both(arm: SoftArm) -> tuple[CurvatureDynamics, CurvatureDynamics]:
    """The arm's dynamics on the compiled and on the NumPy backend."""
    return CurvatureDynamics(arm, backend="compiled"), CurvatureDynamics(arm, backend="numpy")


def assert_close(actual: np.ndarray, desired: np.ndarray, condition: float = 1.0) -> None:
    """Equal to RTOL of the quantity's size; a solve with M amplifies round-off by up to
    M's condition number, so q̈ is compared to RTOL times that (``condition``)."""
    scale = float(np.abs(desired).max()) if desired.size else 0.0
    rtol = RTOL * condition
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


def states(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The straight arm, q = ±1e-12, both sides of the series switch, and random states."""
    cases = [(np.zeros(n), np.zeros(n))]
    for edge in (
        1e-12,
        -1e-12,
        SERIES_THRESHOLD * (1 - 1e-9),
        SERIES_THRESHOLD * (1 + 1e-9),
        -SERIES_THRESHOLD * (1 - 1e-9),
        -SERIES_THRESHOLD * (1 + 1e-9),
    ):
        cases.append((np.full(n, edge), rng.uniform(-5.0, 5.0, n)))
    cases += [(rng.uniform(-6.0, 6.0, n), rng.uniform(-50.0, 50.0, n)) for _ in range(5)]
    return cases


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_mass_matrix_bias_and_forward_agree(rng: np.random.Generator, n: int) -> None:
    arm = PAPER_ARM if n == 2 else random_arm(rng, n)
    compiled, numpy_dyn = both(arm)
    assert (compiled.backend.name, numpy_dyn.backend.name) == ("compiled", "numpy")
    for q, dq in states(rng, n):
        tau = rng.uniform(-1.0, 1.0, n)
        M, h = compiled.mass_matrix_and_bias(q, dq)
        M_ref, h_ref = numpy_dyn.mass_matrix_and_bias(q, dq)
        assert_close(M, M_ref)
        np.testing.assert_array_equal(M, M.T)  # the core fills M_ab and M_ba from one sum
        assert_close(h, h_ref)
        assert_close(compiled.mass_matrix(q), M_ref)
        assert_close(compiled.bias(q, dq), h_ref)
        condition = float(np.linalg.cond(M_ref))
        expected = numpy_dyn.forward(q, dq, tau)
        assert_close(compiled.forward(q, dq, tau), expected, condition)
        # The backend's own entry point (what the plant calls), unchecked floats.
        assert_close(compiled.backend.forward(q, dq, tau), expected, condition)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_forward_with_a_tip_force_agrees(rng: np.random.Generator, n: int) -> None:
    """J_tipᵀ f from Pinocchio's joint Jacobian in the core vs kinematics.tip_jacobian."""
    arm = PAPER_ARM if n == 2 else random_arm(rng, n)
    compiled, numpy_dyn = both(arm)
    for q, dq in states(rng, n):
        tau, force = rng.uniform(-0.1, 0.1, n), rng.uniform(-1.0, 1.0, 2)
        M = numpy_dyn.mass_matrix(q)
        condition = float(np.linalg.cond(M))
        expected = numpy_dyn.forward(q, dq, tau, force)
        assert_close(compiled.forward(q, dq, tau, force), expected, condition)
        assert_close(compiled.backend.forward(q, dq, tau, force), expected, condition)
        # The force's own effect, M⁻¹ J_tipᵀ f, not only the total: the difference of two
        # q̈ of size |q̈| loses |q̈| / |effect| of its relative accuracy to cancellation.
        effect = compiled.forward(q, dq, tau, force) - compiled.forward(q, dq, tau)
        desired = np.linalg.solve(M, numpy_dyn.external_torque(q, force))
        total = float(np.abs(expected).max())
        np.testing.assert_allclose(effect, desired, rtol=0.0, atol=RTOL * condition * total)


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_pickling_keeps_the_backend(name: str) -> None:
    dyn = CurvatureDynamics(PAPER_ARM, backend=name)
    copy = pickle.loads(pickle.dumps(dyn))
    assert copy.backend.name == name
    assert isinstance(copy.backend, DynamicsBackend)
    q, dq = np.array([0.4, -0.3]), np.array([1.0, 2.0])
    np.testing.assert_array_equal(copy.bias(q, dq), dyn.bias(q, dq))


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(
        InvalidParameterError, match=r"backend must be one of \['auto', .*'numpy'\], got 'fast'"
    ):
        CurvatureDynamics(PAPER_ARM, backend="fast")


# ---- what the core refuses ------------------------------------------------------------


def chain(kinds: tuple[str, ...], mass: float) -> pin.Model:
    """A serial Pinocchio model of the given joints, each carrying a point mass [kg]."""
    joints = {
        "RZ": pin.JointModelRZ,
        "PY": pin.JointModelPY,
        "Spherical": pin.JointModelSpherical,
    }
    model = pin.Model()
    parent = 0
    for i, kind in enumerate(kinds):
        parent = model.addJoint(parent, joints[kind](), pin.SE3.Identity(), f"joint_{i}")
        model.appendBodyToJoint(parent, pin.Inertia.FromSphere(mass, 0.0), pin.SE3.Identity())
    return model


ONE_SEGMENT = SoftArm(segments=(PAPER_ARM.segments[0],))
ONE_SEGMENT_LAYOUT = CoordinateLayout([ONE_SEGMENT], [""])


def test_core_refuses_an_unsupported_joint() -> None:
    model = chain(("Spherical", "PY", "PY", "RZ"), 0.01)
    with pytest.raises(
        ValueError,
        match=r"joint type must be a 1-DOF revolute or prismatic joint, got JointModelSpherical",
    ):
        make_backend("compiled", model, ONE_SEGMENT_LAYOUT)


def test_core_refuses_a_model_of_another_size() -> None:
    model = chain(("PY",), 1.0)
    with pytest.raises(
        ValueError,
        match=r"must have 4 joints \(0 rigid joints, then 4 per planar and 8 per spatial segment "
        r"of its 1\), got 1",
    ):
        make_backend("compiled", model, ONE_SEGMENT_LAYOUT)


def test_core_refuses_a_segment_kind_it_does_not_know() -> None:
    """The core dispatches on a segment's kind in one place (_core/layout.hpp); a kind the
    Python side might add before the core has it is refused with its code."""
    from softmpc.model import _dynamics_core
    from softmpc.model.backends.compiled import joint_specs
    from softmpc.model.half_sinc import SERIES_THRESHOLD, series_coefficients
    from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD

    model = CurvatureDynamics(ONE_SEGMENT, backend="numpy").model

    def core(kind: int, coordinates: int) -> object:
        return _dynamics_core.DynamicsCore(
            joint_specs(model),
            np.zeros(3),
            0,
            [kind],
            [coordinates],
            ONE_SEGMENT.lengths,
            ONE_SEGMENT.stiffness,
            ONE_SEGMENT.damping,
            *series_coefficients(),
            SERIES_THRESHOLD,
            SQUARE_SERIES_THRESHOLD,
        )

    with pytest.raises(
        ValueError, match=r"segment kind must be 0 \(planar PCC\) or 1 \(spatial PCC\), got 7"
    ):
        core(7, 1)
    with pytest.raises(ValueError, match=r"a planar segment has 1 coordinate, got 2"):
        core(0, 2)
    with pytest.raises(ValueError, match=r"a spatial segment has 2 or 3 coordinates, got 1"):
        core(1, 1)


def test_core_refuses_wrong_sizes() -> None:
    backend = CurvatureDynamics(PAPER_ARM, backend="compiled").backend
    with pytest.raises(ValueError, match=r"q must have shape \(2,\)"):
        backend.mass_matrix_and_bias(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match=r"dq must have shape \(2,\)"):
        backend.mass_matrix_and_bias(np.zeros(2), np.zeros(1))
    with pytest.raises(ValueError, match=r"tau must have shape \(2,\)"):
        backend.forward(np.zeros(2), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match=r"f_ext must have shape \(2,\)"):
        backend.forward(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(3))
    core = backend.core  # type: ignore[attr-defined]  # the compiled backend's period integrators
    with pytest.raises(ValueError, match=r"x must have shape \(4,\)"):
        core.advance_dp5(np.zeros(2), np.zeros(2), 1e-4, 1, Q_BOUND, DQ_BOUND)
    with pytest.raises(ValueError, match=r"forces must have shape \(48, 2\)"):
        core.advance_dp5(np.zeros(4), np.zeros(2), 1e-4, 8, Q_BOUND, DQ_BOUND, np.zeros((47, 2)))
    with pytest.raises(ValueError, match=r"x must have shape \(4,\)"):
        core.advance_exprb43(np.zeros(5), np.zeros(2), 1e-3, 1, 1e-8, 4, Q_BOUND, DQ_BOUND)


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_singular_mass_matrix_is_an_error_not_nan(name: str) -> None:
    """A massless RPPR chain has M = 0: both backends raise instead of returning NaN."""
    backend = make_backend(name, chain(("RZ", "PY", "PY", "RZ"), 0.0), ONE_SEGMENT_LAYOUT)
    with pytest.raises(np.linalg.LinAlgError, match=r"^M\(q\) is not positive definite$"):
        backend.forward(np.zeros(1), np.zeros(1), np.ones(1))
    with pytest.raises(np.linalg.LinAlgError, match=r"^M\(q\) is not positive definite$"):
        backend.forward(np.zeros(1), np.zeros(1), np.ones(1), np.ones(2))


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_public_forward_names_the_configuration_of_a_singular_mass_matrix(name: str) -> None:
    dyn = CurvatureDynamics(ONE_SEGMENT, backend=name)
    dyn.backend = make_backend(name, chain(("RZ", "PY", "PY", "RZ"), 0.0), ONE_SEGMENT_LAYOUT)
    with pytest.raises(
        np.linalg.LinAlgError, match=r"^M\(q\) is not positive definite, at q = \[0\.5\]$"
    ):
        dyn.forward([0.5], [0.0], [1.0])


# ---- spatial segments ------------------------------------------------------------------


def spatial_states(rng: np.random.Generator, arm: SoftArm) -> list[tuple[np.ndarray, np.ndarray]]:
    """The straight arm, |b| = 1e-12 and 1e-9, both sides of σ's series switch (|b| =
    SQUARE_SERIES_THRESHOLD) and of κ's (σ(θ²/4): |b| = 2 SQUARE_SERIES_THRESHOLD), and
    random states, each with random directions, elongations and rates."""
    from spatial_helpers import bending, random_state

    from softmpc.model.spatial.half_angle import SQUARE_SERIES_THRESHOLD

    cases = [(np.zeros(arm.n_coordinates), np.zeros(arm.n_coordinates))]
    switch = SQUARE_SERIES_THRESHOLD
    angles = [1e-12, 1e-9, switch * (1 - 1e-9), switch * (1 + 1e-9)]
    angles += [2 * switch * (1 - 1e-9), 2 * switch * (1 + 1e-9)]
    for theta in angles:
        q, dq = random_state(rng, arm)
        for i, column in enumerate(np.cumsum([0, *(s.n_coordinates for s in arm.segments)])[:-1]):
            q[column : column + 2] = bending(theta, rng.uniform(-np.pi, np.pi))
            if i == 0:  # one segment on an axis (b_y = 0)
                q[column : column + 2] = (theta, 0.0)
        cases.append((q, dq))
    cases += [random_state(rng, arm, theta_max=5.0) for _ in range(4)]
    return cases


@pytest.mark.parametrize("elongation", ["none", "all", "mixed"])
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_spatial_dynamics_and_derivatives_agree(
    rng: np.random.Generator, n: int, elongation: str
) -> None:
    """M, h, q̈ and ∂q̈/∂(q, q̇, τ) of a spatial arm on the core equal the NumPy reference's
    (spatial/chain.py's jets), at b = 0, near the series switches and at random states."""
    from spatial_helpers import random_arm as random_spatial_arm

    arm = random_spatial_arm(rng, n, elongation)
    compiled, numpy_dyn = both(arm)
    assert CurvatureDynamics(arm).backend.name == "compiled"  # "auto" takes the core
    for q, dq in spatial_states(rng, arm):
        tau = rng.uniform(-0.05, 0.05, arm.n_coordinates)
        M, h = compiled.mass_matrix_and_bias(q, dq)
        M_ref, h_ref = numpy_dyn.mass_matrix_and_bias(q, dq)
        assert_close(M, M_ref)
        np.testing.assert_array_equal(M, M.T)
        assert_close(h, h_ref)
        condition = float(np.linalg.cond(M_ref))
        assert_close(compiled.forward(q, dq, tau), numpy_dyn.forward(q, dq, tau), condition)
        actual = compiled.backend.forward_derivatives(q, dq, tau)
        desired = numpy_dyn.backend.forward_derivatives(q, dq, tau)
        for got, want in zip(actual, desired, strict=True):
            assert_close(got, want, condition)


def test_spatial_tip_force_agrees(rng: np.random.Generator) -> None:
    """J_tipᵀ f of a 3-D tip force from the core's joint Jacobian vs the spatial kinematics."""
    from spatial_helpers import random_arm as random_spatial_arm

    arm = random_spatial_arm(rng, 3, "mixed")
    compiled, numpy_dyn = both(arm)
    for q, dq in spatial_states(rng, arm):
        tau, force = rng.uniform(-0.05, 0.05, arm.n_coordinates), rng.uniform(-1.0, 1.0, 3)
        condition = float(np.linalg.cond(numpy_dyn.mass_matrix(q)))
        expected = numpy_dyn.forward(q, dq, tau, force)
        assert_close(compiled.forward(q, dq, tau, force), expected, condition)
    with pytest.raises(ValueError, match=r"f_ext must have shape \(3,\)"):
        compiled.backend.forward(q, dq, tau, np.zeros(2))


def test_spatial_plant_derivative_and_jacobians_agree(rng: np.random.Generator) -> None:
    """Plant.derivative and derivative_jacobians of a spatial arm, and one DP5 period of the
    core's plant (its fast path) against the NumPy plant's steps."""
    from spatial_helpers import random_arm as random_spatial_arm

    from softmpc import IdealTorque, Plant
    from softmpc.sim.integrators.dp5 import DP5_NODES, dormand_prince5_step

    arm = random_spatial_arm(rng, 2, "mixed")
    compiled, numpy_dyn = (Plant(dyn, IdealTorque()) for dyn in both(arm))
    for q, dq in spatial_states(rng, arm):
        x, u = np.concatenate([q, dq]), rng.uniform(-0.05, 0.05, arm.n_coordinates)
        condition = float(np.linalg.cond(numpy_dyn.dynamics.mass_matrix(q)))
        assert_close(compiled.derivative(x, u), numpy_dyn.derivative(x, u), condition)
        for got, want in zip(
            compiled.derivative_jacobians(x, u), numpy_dyn.derivative_jacobians(x, u), strict=True
        ):
            assert_close(got, want, condition)
    core = compiled.dynamics.backend.core  # type: ignore[attr-defined]
    h, substeps = 1e-4, 4
    y, status, _ = core.advance_dp5(x, u, h, substeps, Q_BOUND, DQ_BOUND)
    expected = x
    for j in range(substeps):
        expected = dormand_prince5_step(lambda t, s: numpy_dyn.derivative(s, u), j * h, expected, h)
    assert status == 0
    assert_close(y, expected, condition)
    # The same period under a 3-D tip force per stage (the DP5 fast path's forces).
    force = rng.uniform(-0.2, 0.2, 3)  # growing in time: f(t) = force t / h
    forces = np.array([force * (j + c) for j in range(substeps) for c in DP5_NODES])
    y, status, _ = core.advance_dp5(x, u, h, substeps, Q_BOUND, DQ_BOUND, forces)
    expected = x
    for j in range(substeps):
        expected = dormand_prince5_step(
            lambda t, s: numpy_dyn.derivative(s, u, force * t / h), j * h, expected, h
        )
    assert status == 0
    assert_close(y, expected, condition)
    with pytest.raises(ValueError, match=r"forces must have shape \(24, 3\)"):
        core.advance_dp5(x, u, h, substeps, Q_BOUND, DQ_BOUND, forces[:, :2])


def test_robot_carrying_a_planar_and_a_spatial_arm_agrees(rng: np.random.Generator) -> None:
    """Rigid joints, a planar arm and a spatial one in one layout: the core's mixed blocks
    (identity, 4-vectors, 8 x 2 and 8 x 3 blocks and their couplings) against NumPy's."""
    from spatial_helpers import random_arm as random_spatial_arm

    from softmpc import HybridRobot

    arms = [
        ("link2", PAPER_ARM, None),
        ("link1", random_spatial_arm(rng, 2, "mixed"), ([0.0, 0.0, 0.2], [0.0, 0.0, 0.0])),
    ]
    compiled, numpy_robot = (
        HybridRobot.with_arms("double_pendulum", arms, backend=name)
        for name in ("compiled", "numpy")
    )
    assert (compiled.backend.name, compiled.n) == ("compiled", 2 + 2 + 5)
    for _ in range(5):
        q, dq = rng.uniform(-1.0, 1.0, compiled.n), rng.uniform(-2.0, 2.0, compiled.n)
        tau = rng.uniform(-0.1, 0.1, compiled.n)
        M_ref, h_ref = numpy_robot.mass_matrix_and_bias(q, dq)
        M, h = compiled.mass_matrix_and_bias(q, dq)
        assert_close(M, M_ref)
        assert_close(h, h_ref)
        condition = float(np.linalg.cond(M_ref))
        actual = compiled.backend.forward_derivatives(q, dq, tau)
        desired = numpy_robot.backend.forward_derivatives(q, dq, tau)
        for got, want in zip(actual, desired, strict=True):
            assert_close(got, want, condition)
