"""The paper's MPC as a baseline policy in the Gymnasium environment, against simple ones.

``softmpc/SoftArm-v0`` (after ``import softmpc.envs``; ``pip install 'softmpc[gym]'``)
is here the paper's arm tracking the paper's ramp, eq. (50), from a start drawn from the
seed, with torques limited to the action Box (±0.1 N·m). Four policies play the same
seeded episodes and their returns (the sum of the rewards, −‖q − q_d‖² − a small effort
term per step) are compared:

- the paper's MPC with the Box as its torque limits (:class:`softmpc.ConstrainedMPC`),
  called with the episode's time, state and reference (``env.unwrapped.time``,
  ``env.unwrapped.reference``);
- the paper's unconstrained MPC (:class:`softmpc.AnalyticMPC`), its torques clipped to
  the Box by the environment (it asks for several N·m when the ramp starts);
- gravity and elastic compensation at the reference, τ = g(q_d) + K q_d (a feed-forward
  that knows the model but does not feed back);
- uniformly random actions from the action space.

A learning agent is one more policy in this loop: its observation is
``(q, q̇, q_d, z)`` and its action the torque [N·m] within ``env.action_space``.

    python scripts/examples/gym_mpc_baseline.py
    python scripts/examples/gym_mpc_baseline.py --episodes 2 --episode-time 0.3
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import softmpc
import softmpc.envs  # registers softmpc/SoftArm-v0

Policy = Callable[[np.ndarray], np.ndarray]


def play(env: gym.Env, policy: Policy, seed: int) -> float:
    """One episode from ``reset(seed=seed)``; returns the sum of its rewards."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        done = terminated or truncated
    return total


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="episodes per policy")
    parser.add_argument("--episode-time", type=float, default=3.0, help="episode length [s]")
    args = parser.parse_args(argv)

    env = gym.make(
        "softmpc/SoftArm-v0", episode_time=args.episode_time, reference=softmpc.paper_ramp
    )
    arm_env = env.unwrapped
    n = arm_env.plant.n
    dyn = softmpc.CurvatureDynamics(arm_env.arm)
    box = env.action_space

    def model_based(controller: softmpc.Controller) -> Policy:
        def policy(obs: np.ndarray) -> np.ndarray:
            if arm_env.time == 0.0:  # a new episode
                controller.reset()
            q, dq = obs[:n], obs[n : 2 * n]
            return np.asarray(controller(arm_env.time, q, dq, arm_env.reference), dtype=float)

        return policy

    constrained = softmpc.ConstrainedMPC(
        dyn, dt=arm_env.control_dt, tau_min=box.low, tau_max=box.high
    )
    unconstrained = softmpc.AnalyticMPC(dyn, dt=arm_env.control_dt)

    def feed_forward(obs: np.ndarray) -> np.ndarray:
        q_d = obs[2 * n : 3 * n]
        return np.asarray(dyn.gravity(q_d) + arm_env.arm.stiffness * q_d, dtype=float)

    box.seed(0)

    def random_policy(obs: np.ndarray) -> np.ndarray:
        return np.asarray(box.sample(), dtype=float)

    seeds = list(range(args.episodes))
    print(
        f"softmpc/SoftArm-v0, paper's arm and ramp, |tau| <= {box.high[0]:g} N·m, "
        f"{args.episodes} episodes of {args.episode_time:g} s (seeds {seeds[0]}-{seeds[-1]})"
    )
    policies = (
        ("paper's MPC, constrained to the Box", model_based(constrained)),
        ("paper's MPC, unconstrained, clipped", model_based(unconstrained)),
        ("gravity + elastic feed-forward", feed_forward),
        ("random actions", random_policy),
    )
    for name, policy in policies:
        returns = [play(env, policy, seed) for seed in seeds]
        per_episode = ", ".join(f"{r:.4g}" for r in returns)
        print(f"{name}: mean return {np.mean(returns):.4g} [{per_episode}]")
    env.close()


if __name__ == "__main__":
    main()
