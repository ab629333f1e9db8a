# Type stub of the compiled core (softmpc/model/_dynamics_core.cpp and the headers of
# softmpc/model/_core/), wrapped by softmpc/model/backends/compiled.py.
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

OK: int
OUT_OF_RANGE: int
NOT_POSITIVE_DEFINITE: int
ABOVE_TOLERANCE: int
NOT_CONVERGED: int
EKF_INPUT: int
EKF_MODEL: int
EKF_NOT_FINITE: int
EKF_INNOVATION: int
EKF_DIVERGED: int
LOOP_OK: int
LOOP_LAW: int
LOOP_INTEGRATOR: int
LOOP_THREW: int

_JointSpec = tuple[
    str,
    npt.ArrayLike,
    int,
    npt.ArrayLike,
    npt.ArrayLike,
    float,
    npt.ArrayLike,
    npt.ArrayLike,
]

def condense(
    Fx: npt.ArrayLike, Fu: npt.ArrayLike, gaps: npt.ArrayLike, c0: npt.ArrayLike
) -> np.ndarray: ...
def phi_functions(
    A: npt.ArrayLike, h: float, augmented: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]: ...

class _BatchAdvance(Protocol):
    # advance_dp5_batch(cores, x, u, h, ...) and advance_exprb43_batch(cores, x, u, dt, ...):
    # the step h of DP5, the period dt of exprb43; (status, substep), each (B,)
    def __call__(
        self,
        cores: Sequence[DynamicsCore],
        x: np.ndarray,
        u: npt.ArrayLike,
        span: float,
        substeps: int,
        q_bound: float,
        dq_bound: float,
        actuators: Sequence[Actuator | None],
        viscoelastic: Sequence[Viscoelastic | None],
        active: npt.ArrayLike,
        threads: int = 0,
        /,
    ) -> tuple[np.ndarray, np.ndarray]: ...

advance_dp5_batch: _BatchAdvance
advance_exprb43_batch: _BatchAdvance

class DynamicsCore:
    def __init__(
        self,
        joints: Sequence[_JointSpec],
        gravity: npt.ArrayLike,
        rigid_joints: int,
        kinds: Sequence[int],
        coordinates: Sequence[int],
        lengths: npt.ArrayLike,
        stiffness: npt.ArrayLike,
        damping: npt.ArrayLike,
        s_series: Sequence[float],
        ds_series: Sequence[float],
        d2s_series: Sequence[float],
        series_threshold: float,
        square_series_threshold: float,
    ) -> None: ...
    @property
    def n(self) -> int: ...
    @property
    def rigid_joints(self) -> int: ...
    def mass_matrix_and_bias(
        self, q: npt.ArrayLike, dq: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]: ...
    def forward(
        self,
        q: npt.ArrayLike,
        dq: npt.ArrayLike,
        tau: npt.ArrayLike,
        f_ext: npt.ArrayLike | None = None,
    ) -> np.ndarray: ...
    def forward_derivatives(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    def node_jacobians(
        self, X: npt.ArrayLike, U: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def plant_jacobians(
        self,
        x: npt.ArrayLike,
        u: npt.ArrayLike,
        actuator: Actuator | None = None,
        viscoelastic: Viscoelastic | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def advance_dp5(
        self,
        x: npt.ArrayLike,
        u: npt.ArrayLike,
        h: float,
        substeps: int,
        q_bound: float,
        dq_bound: float,
        forces: npt.ArrayLike | None = None,
        actuator: Actuator | None = None,
        viscoelastic: Viscoelastic | None = None,
        contacts: Contacts | None = None,
    ) -> tuple[np.ndarray, int, int]: ...
    def advance_exprb43(
        self,
        x: npt.ArrayLike,
        u: npt.ArrayLike,
        dt: float,
        substeps: int,
        tolerance: float,
        max_substeps: int,
        q_bound: float,
        dq_bound: float,
        actuator: Actuator | None = None,
        viscoelastic: Viscoelastic | None = None,
        contacts: Contacts | None = None,
    ) -> tuple[np.ndarray, int, int, int, np.ndarray]: ...
    def rollout_sensitivities(
        self,
        x0: npt.ArrayLike,
        s0: npt.ArrayLike,
        u: npt.ArrayLike,
        du: npt.ArrayLike,
        dt: float,
        substeps: int,
        q_bound: float,
        dq_bound: float,
        actuator: Actuator | None = None,
        fields: Sequence[tuple[Any, ...]] = (),
        linear: Sequence[tuple[Any, ...]] = (),
    ) -> tuple[int, int, np.ndarray, np.ndarray]: ...

class Actuator:
    def __init__(self, kind: str, n: int, parameters: Sequence[npt.ArrayLike]) -> None: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    def torque(self, q: npt.ArrayLike, z: npt.ArrayLike, u: npt.ArrayLike) -> np.ndarray: ...
    def state_derivative(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, z: npt.ArrayLike, u: npt.ArrayLike
    ) -> np.ndarray: ...

class Viscoelastic:
    def __init__(
        self, coordinates: Sequence[int], stiffness: npt.ArrayLike, time_constant: npt.ArrayLike
    ) -> None: ...
    @property
    def n_states(self) -> int: ...
    def torque(self, q: npt.ArrayLike, w: npt.ArrayLike) -> np.ndarray: ...
    def state_derivative(self, q: npt.ArrayLike, w: npt.ArrayLike) -> np.ndarray: ...

_ContactPrimitive = tuple[str, npt.ArrayLike, npt.ArrayLike, npt.ArrayLike, Sequence[float]]

class Contacts:
    def __init__(
        self,
        lengths: npt.ArrayLike,
        radii: npt.ArrayLike,
        primitives: Sequence[_ContactPrimitive],
        s_series: Sequence[float],
        ds_series: Sequence[float],
        d2s_series: Sequence[float],
        series_threshold: float,
    ) -> None: ...
    @property
    def n(self) -> int: ...
    @property
    def n_pairs(self) -> int: ...
    def generalized_force(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> np.ndarray: ...
    def evaluate(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> dict[str, np.ndarray]: ...

class IdealTorqueEkf:
    def __init__(
        self,
        core: DynamicsCore,
        dt: float,
        scale: npt.ArrayLike,
        half_qc: npt.ArrayLike,
        measurement: npt.ArrayLike,
        stiffness: npt.ArrayLike,
        damping: npt.ArrayLike,
        offset: npt.ArrayLike,
        initial: npt.ArrayLike,
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
    ) -> None: ...
    def update(self, s: np.ndarray, P: np.ndarray, y: npt.ArrayLike, u: npt.ArrayLike) -> int: ...
    def set_values(self, values: npt.ArrayLike) -> None: ...
    @property
    def values(self) -> np.ndarray: ...
    @property
    def state(self) -> np.ndarray: ...

class ControlLaw:
    @property
    def n(self) -> int: ...
    @property
    def reference_width(self) -> int: ...
    def step(
        self, q: npt.ArrayLike, dq: npt.ArrayLike, reference: npt.ArrayLike
    ) -> tuple[int, np.ndarray, float]: ...
    def reset(self) -> None: ...

class AnalyticMpcLaw(ControlLaw):
    def __init__(
        self,
        core: DynamicsCore,
        step_times: npt.ArrayLike,
        tracking_hessian: npt.ArrayLike,
        tracking_gain: npt.ArrayLike,
        input_hessian: npt.ArrayLike,
        input_bias: npt.ArrayLike,
        psi_q_acc: npt.ArrayLike,
        psi_q: npt.ArrayLike,
        psi_tau: npt.ArrayLike,
    ) -> None: ...

class PidLaw(ControlLaw):
    def __init__(
        self,
        kp: npt.ArrayLike,
        ki: npt.ArrayLike,
        kd: npt.ArrayLike,
        dt: float,
        limited: bool,
        low: npt.ArrayLike,
        high: npt.ArrayLike,
    ) -> None: ...
    @property
    def started(self) -> bool: ...
    @property
    def integral(self) -> np.ndarray: ...
    @property
    def previous_error(self) -> np.ndarray: ...
    def set_state(self, integral: npt.ArrayLike, previous_error: npt.ArrayLike) -> None: ...

class ComputedTorqueLaw(ControlLaw):
    def __init__(
        self,
        core: DynamicsCore,
        kp: npt.ArrayLike,
        kd: npt.ArrayLike,
        ki: npt.ArrayLike,
        dt: float,
        limited: bool,
        low: npt.ArrayLike,
        high: npt.ArrayLike,
    ) -> None: ...
    @property
    def integral(self) -> np.ndarray: ...
    def set_integral(self, integral: npt.ArrayLike) -> None: ...

def run_closed_loop(
    core: DynamicsCore,
    law: ControlLaw,
    x: np.ndarray,
    k0: int,
    k1: int,
    references: npt.ArrayLike,
    q: np.ndarray,
    dq: np.ndarray,
    z: np.ndarray,
    u: np.ndarray,
    controller_time: np.ndarray,
    objective: np.ndarray | None,
    every: int,
    exprb43: bool,
    dt: float,
    coarse_substeps: int,
    substeps: int,
    tolerance: float,
    max_substeps: int,
    q_bound: float,
    dq_bound: float,
    viscoelastic: Viscoelastic | None = None,
) -> tuple[int, int, int, int, np.ndarray, np.ndarray, float]: ...
def run_closed_loops(
    loops: list[tuple[Any, ...]], threads: int = 0
) -> list[tuple[int, int, int, int, np.ndarray, np.ndarray, float]]: ...
