"""The Gymnasium environments: the API checker, the same physics as simulate, rewards,
seeding, episodes, vector environments and rendering."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_shots import arm_coloured
from viz_helpers import no_leftover_processes  # noqa: F401 - a fixture

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError, SoftMPCError, SoftMPCTypeError
from softmpc.model.actuators import PressureLag, ValveChamber
from softmpc.references import paper_ramp

gym = pytest.importorskip("gymnasium", reason="pip install 'softmpc[gym]'")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import softmpc.envs  # noqa: E402 - registers the environments
from softmpc.envs import SoftArmEnv, SoftArmReachEnv  # noqa: E402

MODELS = Path(__file__).resolve().parents[2] / "models"
FINGER = MODELS / "pneumatic_finger.toml"
VALVE_ARM = dataclasses.replace(softmpc.PAPER_ARM, actuator=ValveChamber())
LAGGED_ARM = dataclasses.replace(
    softmpc.PAPER_ARM, actuator=PressureLag(gain=1e-6, p_max=150e3, delay=3e-3)
)


class Replay:
    """A controller that returns a recorded command each period."""

    def __init__(self, commands: np.ndarray) -> None:
        self.commands, self.k = commands, 0

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        u = self.commands[self.k]
        self.k += 1
        return u

    def reset(self) -> None:
        self.k = 0


@pytest.mark.parametrize("env_id", ["softmpc/SoftArm-v0", "softmpc/SoftArmReach-v0"])
def test_registered_torque_envs_pass_the_checker(env_id: str) -> None:
    """Gymnasium's own checker, every render mode included ("human" starts and ends the
    live viewer's server: no display needed)."""
    env = gym.make(env_id)
    check_env(env.unwrapped)
    env.close()
    assert env.unwrapped.spec.id == env_id


@pytest.mark.parametrize(
    ("arm", "low", "high"),
    [(str(FINGER), 0.0, 150e3), (VALVE_ARM, -1.0, 1.0)],
    ids=["pressure-lag", "valve-chamber"],
)
def test_actuated_envs_pass_the_checker_in_the_actuators_units(arm, low, high) -> None:
    env = gym.make("softmpc/SoftArm-v0", arm=arm).unwrapped
    np.testing.assert_array_equal(env.action_space.low, [low, low])
    np.testing.assert_array_equal(env.action_space.high, [high, high])
    assert env.observation_space.shape == (8,)  # q, dq, q_d and two chamber pressures
    if high > 1.0:  # pressures [Pa] are not the [-1, 1] range learning libraries prefer
        with pytest.warns(UserWarning, match="symmetric and normalized"):
            check_env(env, skip_render_check=True)
    else:
        check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize(
    ("arm", "integrator"),
    [(softmpc.PAPER_ARM, None), (softmpc.PAPER_ARM, "dp5"), (LAGGED_ARM, None)],
    ids=["torque", "torque-dp5", "delayed-pressure"],
)
def test_steps_follow_simulate_exactly(arm, integrator) -> None:
    """The same commands through env.step and through simulate give the same states (the
    same integrator, and the actuator's transport delay as a queue of periods)."""
    env = SoftArmEnv(arm, reference=paper_ramp, episode_time=0.2, integrator=integrator)
    rng = np.random.default_rng(3)
    high = env.action_space.high
    commands = np.cumsum(rng.uniform(-0.02, 0.02, (200, 2)), axis=0) * high + 0.3 * high
    commands = np.clip(commands, env.action_space.low, high)
    q0 = np.array([0.05, -0.03])
    obs, _ = env.reset(options={"q0": q0})
    states = [obs]
    for u in commands:
        obs, _, terminated, truncated, _ = env.step(u)
        states.append(obs)
    assert truncated
    assert not terminated
    result = softmpc.simulate(
        softmpc.Plant(softmpc.CurvatureDynamics(arm)),
        Replay(commands),
        paper_ramp,
        0.2,
        q0=q0,
        integrator=integrator,
    )
    assert result.integrator == (integrator or "exprb43")
    states_arr = np.array(states)
    np.testing.assert_allclose(states_arr[:, :2], result.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(states_arr[:, 2:4], result.dq, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states_arr[:, 4:6], result.q_ref, rtol=0, atol=0)
    if result.z is not None:
        np.testing.assert_allclose(states_arr[:, 6:], result.z, rtol=1e-12, atol=1e-6)


def test_reward_is_the_documented_one() -> None:
    env = SoftArmEnv(effort_weight=0.01, torque_limit=0.2)
    obs, _ = env.reset(seed=4)
    target = obs[4:6]
    action = np.array([0.05, -0.1])
    obs, reward, *_ = env.step(action)
    e = obs[:2] - target
    a = action / 0.2  # scaled to [-1, 1] over the Box
    np.testing.assert_allclose(reward, -(e @ e) - 0.01 * (a @ a), rtol=1e-12)


def test_reach_reward_and_target() -> None:
    env = SoftArmReachEnv(target_range=0.4, effort_weight=0.0)
    obs, _ = env.reset(seed=5)
    target = obs[4:6]
    length = softmpc.PAPER_ARM.total_length
    assert np.linalg.norm(target) <= length  # drawn as the tip of some bending angles
    obs, reward, *_ = env.step(np.zeros(2))
    tip = softmpc.tip_position(obs[:2], softmpc.PAPER_ARM)
    np.testing.assert_allclose(reward, -np.sum((tip - target) ** 2) / length**2, rtol=1e-12)
    obs, _ = env.reset(options={"target": [0.03, 0.13], "q0": [0.0, 0.0]})
    np.testing.assert_array_equal(obs[4:6], [0.03, 0.13])


def test_seeding_draws_the_start_and_the_target() -> None:
    env = SoftArmEnv(initial_range=0.1, target_range=0.5)
    first, _ = env.reset(seed=11)
    again, _ = env.reset(seed=11)
    other, _ = env.reset(seed=12)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    starts = np.array([env.reset(seed=s)[0] for s in range(40)])
    assert np.all(np.abs(starts[:, :2]) <= 0.1)
    assert np.all(starts[:, 2:4] == 0.0)
    assert np.all(np.abs(starts[:, 4:6]) <= 0.5)
    assert np.ptp(starts[:, 4]) > 0.5  # spread over the range, not one value


def test_episode_is_truncated_at_its_time_and_then_refuses_steps() -> None:
    env = SoftArmEnv(episode_time=0.01)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(10)]
    assert flags == [(False, False)] * 9 + [(False, True)]
    np.testing.assert_allclose(env.time, 0.01, rtol=1e-12)
    with pytest.raises(SoftMPCError, match=r"call reset\(\) first"):
        env.step(np.zeros(2))


def test_divergence_terminates_with_the_penalty() -> None:
    env = SoftArmEnv(torque_limit=50.0, divergence_penalty=7.0)
    env.reset(seed=0)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.array([50.0, -50.0]))
        if terminated:
            break
    assert terminated
    assert not truncated
    assert reward == -7.0
    assert "simulation diverged" in info["diverged"]
    assert env.observation_space.contains(obs)


def test_actions_are_clipped_and_checked() -> None:
    env = SoftArmEnv(VALVE_ARM)
    env.reset(seed=0)
    env.step(np.array([3.0, -3.0]))  # outside [-1, 1]: clipped (the valve would refuse it)
    with pytest.raises(ShapeError, match=r"action must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3))


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="episode_time must be a whole number"):
        SoftArmEnv(episode_time=0.0105)
    with pytest.raises(InvalidParameterError, match="render_mode must be None or one of"):
        SoftArmEnv(render_mode="ascii")
    with pytest.raises(InvalidParameterError, match="physics_dt must divide control_dt"):
        SoftArmEnv(integrator="dp5", physics_dt=3e-4)
    with pytest.raises(InvalidParameterError, match="integrator must be one of"):
        SoftArmEnv(integrator="euler")
    with pytest.raises(SoftMPCTypeError, match="arm must be a SoftArm"):
        SoftArmEnv(arm=42)  # type: ignore[arg-type]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_step_like_single_ones(mode: str) -> None:
    envs = gym.make_vec("softmpc/SoftArm-v0", num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = envs.reset(seed=[1, 2])
        actions = np.array([[0.02, 0.01], [-0.01, 0.03]])
        for _ in range(5):
            obs, rewards, terminated, truncated, _ = envs.step(actions)
    finally:
        envs.close()
    assert obs.shape == (2, 6)
    assert rewards.shape == (2,)
    assert not terminated.any()
    assert not truncated.any()
    for i, seed in enumerate((1, 2)):
        single = SoftArmEnv()
        expected, _ = single.reset(seed=seed)
        for _ in range(5):
            expected, reward, *_ = single.step(actions[i])
        np.testing.assert_allclose(obs[i], expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rewards[i], reward, rtol=1e-12)


def test_rgb_array_frames_show_the_arm() -> None:
    env = gym.make("softmpc/SoftArm-v0", render_mode="rgb_array")
    env.reset(options={"q0": [0.0, 0.0], "target": [0.4, 0.5]})
    straight = env.render()
    for _ in range(300):
        env.step(np.array([0.06, 0.04]))
    bent = env.render()
    env.close()
    assert straight.shape == bent.shape == (480, 640, 3)
    assert straight.dtype == np.uint8
    for frame in (straight, bent):
        assert arm_coloured(frame).sum() > 1000
    rows, cols = np.nonzero(arm_coloured(straight))
    assert np.ptp(rows) > 4 * np.ptp(cols)
    rows, cols = np.nonzero(arm_coloured(bent))
    top, bottom = rows < np.percentile(rows, 10), rows > np.percentile(rows, 90)
    assert cols[top].mean() > cols[bottom].mean() + 20  # bent towards +x


def test_import_softmpc_envs_registers_both() -> None:
    assert set(softmpc.envs.ENVIRONMENTS) <= set(gym.registry)
    env = gym.make("softmpc/SoftArm-v0", arm=str(MODELS / "three_segment_arm.toml"))
    assert env.observation_space.shape == (9,)
    env.close()


def test_without_gymnasium_the_error_names_the_install() -> None:
    code = "import sys; sys.modules['gymnasium'] = None; import softmpc.envs"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 1
    assert "MissingDependencyError" in done.stderr
    assert "pip install 'softmpc[gym]'" in done.stderr
