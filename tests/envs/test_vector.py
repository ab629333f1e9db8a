"""The vector entry point of the soft-arm envs: the same observations, rewards, terminations
and truncations as gymnasium's SyncVectorEnv over single envs (autoresets, divergence and
seeding included), batched spaces, per-env parameters and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

import softmpc
from softmpc.errors import InvalidParameterError, ShapeError
from softmpc.realtime.fixed_step import FixedStep
from softmpc.sim.batch import EXPRB43_SUBSTEPS, batch_arms
from softmpc.sim.session import PlantSession

gym = pytest.importorskip("gymnasium", reason="pip install 'softmpc[gym]'")
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv  # noqa: E402
from gymnasium.vector.utils import batch_space  # noqa: E402

import softmpc.envs  # noqa: E402 - registers the environments
from softmpc.envs import SoftArmEnv  # noqa: E402

IDS = ["softmpc/SoftArm-v0", "softmpc/SoftArmReach-v0"]
N = 4
SHORT = {"episode_time": 0.04}  # 40 steps: autoresets in a run
# the vector env's integrators and the single env stepping like each
INTEGRATORS = {
    "dp5": ({"integrator": "dp5", "physics_dt": 1.25e-4}, {"physics_dt": 1.25e-4}),
    "exprb43 (default)": ({}, {"substeps": EXPRB43_SUBSTEPS}),
    "exprb43, 2 substeps": ({"substeps": 2}, {"substeps": 2}),
}


def vector(env_id: str, **kwargs: object) -> VectorEnv:
    return gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)


def single(env_id: str, substeps: int | None = None, **kwargs: object) -> gym.Env:
    """The single env with DP5 (``physics_dt`` in kwargs) or, given substeps, a session
    holding FixedStep: exprb43 substeps without error control, the vector env's exprb43."""
    if substeps is None:
        return gym.make(env_id, integrator="dp5", **kwargs)
    env = gym.make(env_id, **kwargs)
    inner = env.unwrapped
    fixed = FixedStep(inner.plant, inner.control_dt, substeps)
    inner.session = PlantSession(inner.plant, fixed, inner.control_dt)
    return env


def sync(env_id: str, **kwargs: object) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: single(env_id, **kwargs) for _ in range(N)])


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("env_id", IDS)
def test_the_vector_env_steps_like_sync_vector_env(env_id: str, integrator: str) -> None:
    """300 steps of random actions (a jump every period) with episodes of 40 steps, so that
    every env autoresets several times, and a non-finite action that terminates env 2."""
    ours_kwargs, theirs_kwargs = INTEGRATORS[integrator]
    ours = vector(env_id, **SHORT, **ours_kwargs)
    theirs = sync(env_id, **SHORT, **theirs_kwargs)
    try:
        assert isinstance(ours, VectorEnv)
        assert ours.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        obs, _ = ours.reset(seed=11)
        expected, _ = theirs.reset(seed=11)
        np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-10)
        rng = np.random.default_rng(5)
        ended = np.zeros(N, dtype=int)
        for k in range(300):
            actions = rng.uniform(-0.15, 0.15, (N, 2))  # beyond the Box: clipped alike
            if k == 57:
                actions[2] = np.nan
            obs, rewards, terminated, truncated, info = ours.step(actions)
            e_obs, e_rewards, e_terminated, e_truncated, _ = theirs.step(actions)
            np.testing.assert_allclose(obs, e_obs, rtol=0, atol=1e-10)
            np.testing.assert_allclose(rewards, e_rewards, rtol=0, atol=1e-10)
            np.testing.assert_array_equal(terminated, e_terminated)
            np.testing.assert_array_equal(truncated, e_truncated)
            ended += terminated | truncated
            if k == 57:
                assert terminated.tolist() == [False, False, True, False]
                assert "not finite" in info["diverged"][2]
                assert rewards[2] == -100.0
        assert (ended >= 6).all()
    finally:
        ours.close()
        theirs.close()


def test_spaces_seeding_and_a_reset_mask_follow_gymnasium() -> None:
    envs = vector("softmpc/SoftArm-v0")
    try:
        batch = envs.unwrapped.batch  # the default: exprb43, fixed substeps
        assert (batch.integrator, batch.substeps) == ("exprb43", EXPRB43_SUBSTEPS)
        single = SoftArmEnv()
        assert envs.single_observation_space == single.observation_space
        assert envs.single_action_space == single.action_space
        assert envs.observation_space == batch_space(single.observation_space, N)
        assert envs.action_space == batch_space(single.action_space, N)
        obs, info = envs.reset(seed=40)
        assert obs.shape == (N, 6)
        for i in range(N):  # env i is seeded with 40 + i, as SyncVectorEnv seeds
            np.testing.assert_array_equal(obs[i], single.reset(seed=40 + i)[0])
        np.testing.assert_array_equal(info["t"], np.zeros(N))
        envs.step(np.zeros((N, 2)))
        mask = np.array([False, True, False, False])
        again, _ = envs.reset(seed=[None, 7, None, None], options={"reset_mask": mask})
        np.testing.assert_array_equal(again[1], single.reset(seed=7)[0])
        assert not np.array_equal(again[0], obs[0])  # env 0 went on from its step
        with pytest.raises(ShapeError, match="reset_mask"):
            envs.reset(options={"reset_mask": np.ones(3, dtype=bool)})
        with pytest.raises(ShapeError, match=r"seed must be None, an int or 4 seeds, got 2"):
            envs.reset(seed=[1, 2])
        with pytest.raises(ShapeError, match=r"actions must have shape \(4, 2\), got \(2,\)"):
            envs.step(np.zeros(2))
    finally:
        envs.close()


def test_a_sub_env_passes_the_checker_and_per_env_parameters_matter() -> None:
    stiffness = np.array([[0.068, 0.068], [0.2, 0.2], [0.068, 0.068], [0.5, 0.5]])
    envs = vector(
        "softmpc/SoftArm-v0", stiffness=stiffness, threads=2, integrator="dp5", physics_dt=1.25e-4
    )
    try:
        check_env(envs.unwrapped.envs[0], skip_render_check=True)
        np.testing.assert_array_equal(envs.unwrapped.envs[3].arm.stiffness, [0.5, 0.5])
        envs.reset(seed=0, options={"q0": [0.3, -0.2], "target": [0.0, 0.0]})
        for _ in range(100):
            obs, *_ = envs.step(np.zeros((N, 2)))
        np.testing.assert_allclose(obs[0], obs[2], rtol=0, atol=1e-15)  # the same arm
        assert np.abs(obs[3] - obs[0]).max() > 1e-3  # another arm
        for i in (1, 3):  # each env is the single env of its own arm
            single = SoftArmEnv(
                batch_arms(softmpc.PAPER_ARM, 1, stiffness=stiffness[i : i + 1])[0],
                integrator="dp5",
                physics_dt=envs.unwrapped.batch.step_size,
            )
            single.reset(seed=0, options={"q0": [0.3, -0.2], "target": [0.0, 0.0]})
            for _ in range(100):
                expected, *_ = single.step(np.zeros(2))
            np.testing.assert_allclose(obs[i], expected, rtol=0, atol=1e-12)
    finally:
        envs.close()


def test_the_vector_env_refuses_what_it_does_not_do() -> None:
    with pytest.raises(InvalidParameterError, match=r"integrator must be one of .*'radau'"):
        vector("softmpc/SoftArm-v0", integrator="radau")
    with pytest.raises(InvalidParameterError, match="physics_dt or substeps, not both"):
        vector("softmpc/SoftArm-v0", substeps=2, physics_dt=5e-4)
    with pytest.raises(InvalidParameterError, match="no render_mode"):
        vector("softmpc/SoftArm-v0", render_mode="rgb_array")
    with pytest.raises(InvalidParameterError, match="NEXT_STEP mode only, got 'SameStep'"):
        vector("softmpc/SoftArm-v0", autoreset_mode=AutoresetMode.SAME_STEP)
    with pytest.raises(ShapeError, match=r"damping must have shape \(4, 2\)"):
        vector("softmpc/SoftArm-v0", damping=[0.1, 0.1])
    assert softmpc.PAPER_ARM.n_segments == 2
