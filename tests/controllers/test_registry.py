"""The controller registry (softmpc.controllers.registry): one builder signature, tags,
defaults read from the constructors, clear errors, keyword-only constructors."""

from __future__ import annotations

import re
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

import softmpc
from softmpc.controllers import (
    CONTROLLERS,
    PID,
    AnalyticMPC,
    ComputedTorque,
    ConstrainedMPC,
    ControllerRegistry,
    IntegralMPC,
    Saturated,
)
from softmpc.errors import InvalidParameterError

DT = 1e-3
LIMIT = 0.05


@pytest.fixture(scope="module")
def dyn() -> softmpc.CurvatureDynamics:
    return softmpc.CurvatureDynamics(softmpc.PAPER_ARM)


def _limits(name: str) -> dict[str, Any]:
    """No limits, unless the controller needs them."""
    if "needs-limits" in CONTROLLERS[name].tags:
        return {"tau_min": -LIMIT, "tau_max": LIMIT}
    return {}


def test_every_controller_softmpc_ships_is_registered() -> None:
    assert set(CONTROLLERS) == {
        "mpc",
        "pid",
        "constrained-mpc",
        "integral-mpc",
        "computed-torque",
        "actuator-mpc",
        "pressure-pid",
        "nonlinear-mpc",
    }
    assert len(CONTROLLERS) == 8
    for name, entry in CONTROLLERS.items():
        assert entry.name == name
        assert "_" not in name  # CLI names use hyphens
        assert entry.label
        assert entry.description


def test_every_controller_is_shown_in_a_colour_of_its_own() -> None:
    """A controller's colour and class name are fields of its entry: one colour per
    controller in every figure of every study."""
    colours = [entry.color for entry in CONTROLLERS.values()]
    assert None not in colours
    assert len(set(colours)) == len(colours)
    assert CONTROLLERS["mpc"].class_name == "AnalyticMPC"
    assert CONTROLLERS["pid"].class_name == "PID"
    fresh = ControllerRegistry()
    fresh.add("plain", label="Plain", limits="native", build=CONTROLLERS["pid"].build)
    assert fresh["plain"].color is None  # the colour cycle's next
    assert fresh["plain"].class_name == "Plain"  # no class given: the label


def test_the_registry_is_complete_whatever_is_imported_first() -> None:
    """Importing any part of softmpc.controllers registers every controller."""
    code = "from softmpc.controllers.registry import CONTROLLERS; print(sorted(CONTROLLERS))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == str(sorted(CONTROLLERS))


def _model(dyn: softmpc.CurvatureDynamics, name: str) -> Any:
    """The plant with pressure chambers for an "actuator" controller, else the dynamics."""
    if "actuator" in CONTROLLERS[name].tags:
        return softmpc.Plant(dyn, softmpc.PressureLag(tau_up=0.01, tau_down=0.01))
    return dyn


@pytest.mark.parametrize("name", CONTROLLERS.names())
def test_every_controller_builds_and_runs(dyn, name: str) -> None:
    """The uniform signature build(model, *, dt, tau_min, tau_max) for every controller, and
    a short closed-loop run from it (an "actuator" controller on a plant with chambers)."""
    model = _model(dyn, name)
    controller = CONTROLLERS.build(name, model, dt=DT, **_limits(name))
    assert isinstance(controller, softmpc.Controller)
    result = softmpc.simulate(model, controller, softmpc.paper_ramp, 0.02, control_dt=DT)
    assert result.tau.shape == (21, 2)
    assert np.all(np.isfinite(result.q))
    # The ramp starts at 0.1 rad: every controller pushes the arm towards it.
    assert np.all(result.q[-1] > 0.0), name


@pytest.mark.parametrize("name", CONTROLLERS.names("actuator"))
def test_every_actuator_controller_keeps_the_pressure_box(dyn, name: str) -> None:
    plant = _model(dyn, name)
    result = softmpc.simulate(plant, CONTROLLERS.build(name, plant, dt=DT), softmpc.paper_ramp, 0.3)
    assert result.u is not None
    assert result.u.min() >= 0.0
    assert result.u.max() <= 150e3
    assert np.all(result.q[-1] > 0.05), name
    with pytest.raises(InvalidParameterError, match="torque limits do not apply"):
        CONTROLLERS.build(name, plant, dt=DT, tau_min=-LIMIT, tau_max=LIMIT)


@pytest.mark.parametrize(
    "name", [n for n in CONTROLLERS.names() if "actuator" not in CONTROLLERS[n].tags]
)
def test_every_controller_keeps_given_limits(dyn, name: str) -> None:
    controller = CONTROLLERS.build(name, dyn, dt=DT, tau_min=-LIMIT, tau_max=LIMIT)
    result = softmpc.simulate(dyn, controller, softmpc.paper_ramp, 0.02, control_dt=DT)
    assert np.max(np.abs(result.tau)) <= LIMIT, name


def test_a_controller_without_native_limits_is_saturated(dyn, rng) -> None:
    clipped = CONTROLLERS.build("mpc", dyn, dt=DT, tau_min=-LIMIT, tau_max=LIMIT)
    assert isinstance(clipped, Saturated)
    assert isinstance(clipped.controller, AnalyticMPC)
    assert isinstance(CONTROLLERS.build("mpc", dyn, dt=DT), AnalyticMPC)
    q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
    free = AnalyticMPC(dyn)(0.0, q, dq, softmpc.paper_ramp)
    np.testing.assert_array_equal(
        clipped(0.0, q, dq, softmpc.paper_ramp), np.clip(free, -LIMIT, LIMIT)
    )


def test_tags() -> None:
    assert CONTROLLERS.names("paper") == ("mpc", "pid")
    assert set(CONTROLLERS.names("model-based")) == {
        "mpc",
        "constrained-mpc",
        "integral-mpc",
        "computed-torque",
        "actuator-mpc",
        "nonlinear-mpc",
    }
    assert set(CONTROLLERS.names("actuator")) == {"actuator-mpc", "pressure-pid", "nonlinear-mpc"}
    assert CONTROLLERS.names("needs-limits") == ("constrained-mpc",)
    assert CONTROLLERS.names("no-such-tag") == ()
    assert CONTROLLERS.names() == tuple(CONTROLLERS)


def test_defaults_are_the_constructors_and_the_paper_s_settings() -> None:
    """The paper's settings are written once, as the constructor defaults; the registry
    reads them from there (eq. (51): p = m = 2, Ψ_q = (800, 100), Ψ_τ = (5, 0.1); Table II:
    K_p = 4, K_i = 1, K_d = 0)."""
    mpc = {"horizon": 2, "control_horizon": 2, "psi_q": (800.0, 100.0), "psi_tau": (5.0, 0.1)}
    assert CONTROLLERS["mpc"].defaults == mpc
    assert CONTROLLERS["pid"].defaults == {"kp": 4.0, "ki": 1.0, "kd": 0.0}
    assert CONTROLLERS["integral-mpc"].defaults == {**mpc, "ki": 10.0}
    assert CONTROLLERS["constrained-mpc"].defaults == {**mpc, "eps_abs": 1e-9, "max_iter": 1000}
    assert CONTROLLERS["computed-torque"].defaults == {"kp": 1.0e4, "kd": 200.0, "ki": 0.0}


def test_a_build_without_settings_is_the_default_construction(dyn, rng) -> None:
    q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
    pairs = [
        (CONTROLLERS.build("mpc", dyn, dt=DT), AnalyticMPC(dyn)),
        (CONTROLLERS.build("pid", dyn, dt=DT), PID()),
        (CONTROLLERS.build("integral-mpc", dyn, dt=DT), IntegralMPC(dyn)),
        (CONTROLLERS.build("computed-torque", dyn, dt=DT), ComputedTorque(dyn)),
        (
            CONTROLLERS.build("constrained-mpc", dyn, dt=DT, tau_min=-LIMIT, tau_max=LIMIT),
            ConstrainedMPC(dyn, tau_min=-LIMIT, tau_max=LIMIT),
        ),
    ]
    for built, direct in pairs:
        assert type(built) is type(direct)
        np.testing.assert_allclose(
            built(0.1, q, dq, softmpc.paper_ramp),
            direct(0.1, q, dq, softmpc.paper_ramp),
            rtol=1e-12,
            atol=1e-15,
        )


def test_settings_override_the_defaults(dyn) -> None:
    pid = CONTROLLERS.build("pid", None, dt=2e-3, kp=2.0, kd=0.5)
    assert isinstance(pid, PID)
    np.testing.assert_array_equal(pid.kp, [2.0])
    np.testing.assert_array_equal(pid.kd, [0.5])
    assert pid.dt == 2e-3
    mpc = CONTROLLERS.build("mpc", dyn, dt=DT, horizon=3, psi_q=(1.0, 1.0, 1.0))
    assert isinstance(mpc, AnalyticMPC)
    assert mpc.prediction.horizon == 3
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'gain'"):
        CONTROLLERS.build("pid", None, dt=DT, gain=1.0)


def test_unknown_name_lists_the_known_ones_with_a_suggestion(dyn) -> None:
    known = str(list(CONTROLLERS))
    with pytest.raises(
        InvalidParameterError,
        match=rf"^controller must be one of {re.escape(known)}, got 'constraint-mpc'; "
        r"did you mean 'constrained-mpc'\?$",
    ):
        CONTROLLERS.build("constraint-mpc", dyn, dt=DT)
    with pytest.raises(InvalidParameterError, match=r"got 'lqr'$"):
        CONTROLLERS["lqr"]
    assert "lqr" not in CONTROLLERS


def test_constrained_mpc_refuses_to_build_without_limits(dyn) -> None:
    with pytest.raises(
        InvalidParameterError,
        match=r"^constrained-mpc needs input limits: give tau_min and tau_max \[N·m\] .*"
        r"got tau_min = None and tau_max = None$",
    ):
        CONTROLLERS.build("constrained-mpc", dyn, dt=DT)
    with pytest.raises(InvalidParameterError, match=r"give both tau_min and tau_max or neither"):
        CONTROLLERS.build("constrained-mpc", dyn, dt=DT, tau_max=LIMIT)
    with pytest.raises(TypeError, match=r"missing 2 required keyword-only arguments"):
        ConstrainedMPC(dyn)  # type: ignore[call-arg]


@pytest.mark.parametrize(
    "make",
    [
        lambda dyn: AnalyticMPC(dyn, 1e-3),
        lambda dyn: ConstrainedMPC(dyn, 1e-3, tau_min=-0.1, tau_max=0.1),
        lambda dyn: IntegralMPC(dyn, 1e-3),
        lambda dyn: ComputedTorque(dyn, 1e4, 200.0),
        lambda dyn: PID(4.0),
    ],
    ids=["AnalyticMPC", "ConstrainedMPC", "IntegralMPC", "ComputedTorque", "PID"],
)
def test_positional_arguments_after_the_model_are_refused(dyn, make) -> None:
    with pytest.raises(TypeError, match=r"positional argument"):
        make(dyn)


def test_a_name_is_registered_once() -> None:
    registry = ControllerRegistry()

    registry.add(
        "mine", label="Mine", controller=PID, limits="native", takes_model=False, tags=("test",)
    )
    assert registry.names("test") == ("mine",)
    assert registry["mine"].defaults == {"kp": 4.0, "ki": 1.0, "kd": 0.0}
    with pytest.raises(RuntimeError, match=r"controller 'mine' is registered twice"):
        registry.add("mine", label="Again", controller=PID, limits="native")


def test_the_limit_policy_is_a_field_of_every_entry() -> None:
    """How a controller treats tau_min/tau_max is declared in its entry, and the one
    builder reads it; the policy required is the needs-limits tag."""
    policies = {name: entry.limits for name, entry in CONTROLLERS.items()}
    assert policies == {
        "actuator-mpc": "refuse",
        "mpc": "clip",
        "computed-torque": "native",
        "constrained-mpc": "required",
        "integral-mpc": "native",
        "nonlinear-mpc": "native",
        "pid": "native",
        "pressure-pid": "refuse",
    }
    required = tuple(n for n, p in policies.items() if p == "required")
    assert CONTROLLERS.names("needs-limits") == required
    assert CONTROLLERS["pid"].takes_model is False
    assert [n for n, e in CONTROLLERS.items() if e.builder is not None] == ["nonlinear-mpc"]


class _Recorder:
    """A controller that records what its constructor was given."""

    def __init__(self, model: Any = None, **kwargs: Any) -> None:
        self.model, self.kwargs = model, kwargs

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: Any) -> np.ndarray:
        return np.full(2, 1.0)

    def reset(self) -> None:
        """Nothing to reset."""


@pytest.mark.parametrize(
    ("policy", "given", "passed", "saturated"),
    [
        ("clip", {}, {}, False),
        ("clip", {"tau_min": -0.5, "tau_max": 0.5}, {}, True),
        ("native", {}, {"tau_min": None, "tau_max": None}, False),
        ("native", {"tau_max": 0.5}, {"tau_min": None, "tau_max": 0.5}, False),
        ("required", {"tau_min": -0.5, "tau_max": 0.5}, {"tau_min": -0.5, "tau_max": 0.5}, False),
        ("refuse", {}, {}, False),
    ],
)
def test_the_one_builder_treats_limits_as_the_policy_says(
    policy: Any, given: dict[str, Any], passed: dict[str, Any], saturated: bool
) -> None:
    registry = ControllerRegistry()
    registry.add("rec", label="Rec", controller=_Recorder, limits=policy)
    built = registry.build("rec", "the model", dt=2e-3, gain=3.0, **given)
    inner = built.controller if saturated else built
    assert isinstance(built, Saturated) is saturated
    assert isinstance(inner, _Recorder)
    assert inner.model == "the model"
    assert inner.kwargs == {"dt": 2e-3, "gain": 3.0, **passed}
    if saturated:
        np.testing.assert_array_equal(built(0.0, np.zeros(2), np.zeros(2), None), [0.5, 0.5])


def test_the_policies_refuse_what_they_must_name_the_controller() -> None:
    registry = ControllerRegistry()
    registry.add("needy", label="Needy", controller=_Recorder, limits="required")
    registry.add("pressures", label="Pressures", controller=_Recorder, limits="refuse")
    registry.add("clipped", label="Clipped", controller=_Recorder, limits="clip")
    registry.add("free", label="Free", controller=_Recorder, limits="native", takes_model=False)
    with pytest.raises(
        InvalidParameterError,
        match=r"^needy needs input limits: give tau_min and tau_max \[N·m\] \(_Recorder keeps "
        r"τ within them\), got tau_min = None and tau_max = None$",
    ):
        registry.build("needy", None, dt=DT)
    with pytest.raises(
        InvalidParameterError,
        match=r"^pressures commands the actuator within its own box; torque limits do not "
        r"apply, got tau_min = -0.1 and tau_max = None$",
    ):
        registry.build("pressures", None, dt=DT, tau_min=-0.1)
    with pytest.raises(InvalidParameterError, match=r"give both tau_min and tau_max or neither"):
        registry.build("clipped", None, dt=DT, tau_min=-0.1)
    free = registry.build("free", "ignored", dt=DT)
    assert isinstance(free, _Recorder)
    assert free.model is None  # model-free: built without the model


def test_a_registration_names_a_known_policy_and_a_class_or_a_builder() -> None:
    registry = ControllerRegistry()
    with pytest.raises(
        RuntimeError,
        match=r"controller 'odd': limits must be one of \['clip', 'native', 'required', "
        r"'refuse'\], got 'soft'",
    ):
        registry.add("odd", label="Odd", controller=PID, limits="soft")  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match=r"controller 'none': give the controller class"):
        registry.add("none", label="None", limits="clip")
    assert len(registry) == 0
