"""Env-steps per second of the vectorised soft-arm env against gymnasium's SyncVectorEnv.

:data:`NUM_ENVS` envs of the paper's arm (2 segments), stepped with the same bounded random
actions (uniform in the action Box, seeded) from the same seeds, in one process:

- ``sync_default``: ``gymnasium.vector.SyncVectorEnv`` over the single env as it comes
  (its default integrator, exprb43 under error control, which restarts at every jump of
  the command);
- ``sync_dp5``: the same over single envs with ``integrator="dp5"`` at the batch's DP5 step;
- ``vector_dp5``: ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
  (:class:`~softmpc.envs.vector.SoftArmVectorEnv`) with ``integrator="dp5"`` (env by env
  the same figures as ``sync_dp5``);
- ``vector``: the vector env as it comes (exprb43 with fixed substeps,
  :data:`~softmpc.sim.batch.EXPRB43_SUBSTEPS` a period).

Each figure is env-steps (N × steps) over the median wall time of alternated runs; the load
average is read before and after. ``max_difference`` is the largest difference of the
observations and rewards of ``sync_dp5`` and ``vector_dp5`` (the same plants, integrator and
step); ``default_q_difference_rad`` the largest difference of the joint angles observed last by
``vector`` and ``sync_default`` (the vector env's integration error against the single env's
error-controlled one; one episode, no reset within the run).
"""

from __future__ import annotations

import os
from functools import partial
from typing import Any

import numpy as np

from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_runs

__all__ = ["NUM_ENVS", "batch_rows", "bench_batch"]

NUM_ENVS = 64
"""N, the envs stepped together."""

WARM_UP = 5
"""Untimed steps of each way before the timed runs."""


def _load() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def bench_batch(settings: BenchSettings, num_envs: int = NUM_ENVS) -> dict[str, Any]:
    """Env-steps per second of the four ways (module docstring) with the same actions.

    Returns:
        ``{"num_envs", "steps", "physics_dt_s", "substeps", "threads", "load_before",
        "load_after", "sync_default", "sync_dp5", "vector_dp5", "vector",
        "vector_over_sync_default", "vector_dp5_over_sync_dp5", "vector_over_sync_dp5",
        "max_difference", "default_q_difference_rad"}``, each way ``{"wall_s",
        "env_steps_per_s"}``; or ``{"skipped": reason}`` without gymnasium.
    """
    try:
        import gymnasium

        import softmpc.envs  # noqa: F401 - registers the environments
    except ImportError as exc:
        return {"skipped": f"{exc}"}
    quick = settings.scenario_time < BenchSettings.scenario_time
    steps = 40 if quick else 200
    env_id = "softmpc/SoftArm-v0"
    load_before = _load()

    def vectorised(**kwargs: Any) -> Any:
        return gymnasium.make_vec(
            env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
        )

    vector, vector_dp5 = vectorised(), vectorised(integrator="dp5")
    batch, batch_dp5 = (v.unwrapped.batch for v in (vector, vector_dp5))  # SoftArmVectorEnvs
    h = batch_dp5.step_size

    def sync(**kwargs: Any) -> Any:
        return gymnasium.vector.SyncVectorEnv(
            [
                lambda: gymnasium.make(env_id, disable_env_checker=True, **kwargs)
                for _ in range(num_envs)
            ]
        )

    ways = {
        "sync_default": sync(),
        "sync_dp5": sync(integrator="dp5", physics_dt=h),
        "vector_dp5": vector_dp5,
        "vector": vector,
    }
    space = vector.action_space
    space.seed(0)
    actions = [space.sample() for _ in range(steps)]

    def run(env: Any, count: int = steps) -> tuple[np.ndarray, np.ndarray]:
        observations, _ = env.reset(seed=1)
        rewards = []
        for a in actions[:count]:
            observations, reward, _, _, _ = env.step(a)
            rewards.append(reward)
        return observations, np.array(rewards)

    runs: dict[str, list[tuple[dict[str, Any], Any]]] = {name: [] for name in ways}
    for env in ways.values():
        run(env, WARM_UP)  # untimed
    for _ in range(settings.scenario_repeats):  # alternated: a change of load hits all alike
        for name, env in ways.items():
            runs[name].append(time_runs(partial(run, env), 1))
    figures: dict[str, Any] = {}
    for name, timed in runs.items():
        wall = float(np.median([timing["wall_s"] for timing, _ in timed]))
        figures[name] = {"wall_s": wall, "env_steps_per_s": num_envs * steps / wall}
    (obs_sync, rew_sync), (obs_vec, rew_vec) = runs["sync_dp5"][-1][1], runs["vector_dp5"][-1][1]
    n = batch.plants[0].n
    q_default = runs["sync_default"][-1][1][0][:, :n] - runs["vector"][-1][1][0][:, :n]
    for env in ways.values():
        env.close()
    rate = {name: f["env_steps_per_s"] for name, f in figures.items()}
    return {
        "num_envs": num_envs,
        "steps": steps,
        "physics_dt_s": h,
        "substeps": batch.substeps,
        "threads": batch.threads,
        "load_before": load_before,
        "load_after": _load(),
        **figures,
        "vector_over_sync_default": rate["vector"] / rate["sync_default"],
        "vector_dp5_over_sync_dp5": rate["vector_dp5"] / rate["sync_dp5"],
        "vector_over_sync_dp5": rate["vector"] / rate["sync_dp5"],
        "max_difference": float(
            max(np.max(np.abs(obs_sync - obs_vec)), np.max(np.abs(rew_sync - rew_vec)))
        ),
        "default_q_difference_rad": float(np.max(np.abs(q_default))),
    }


def batch_rows(results: dict[str, Any]) -> list[str]:
    """The bench table's rows of :func:`bench_batch`."""
    b = results.get("batch", {})
    if "skipped" in b or not b:
        return [f"| vector env steps | skipped | {b.get('skipped', 'not measured')} |"]

    def load(value: float | None) -> str:
        return "unknown" if value is None else f"{value:.2f}"

    rate = {
        name: b[name]["env_steps_per_s"]
        for name in ("sync_default", "sync_dp5", "vector_dp5", "vector")
    }
    return [
        f"| vector env (make_vec, vector_entry_point), N = {b['num_envs']}, random actions | "
        f"{rate['vector']:,.0f} env-steps/s | its default, exprb43 with {b['substeps']} fixed "
        f"substep(s), {b['threads']} threads (q within {b['default_q_difference_rad']:.1e} rad "
        f"of the single env's); with integrator='dp5' at {b['physics_dt_s']:.6g} s: "
        f"{rate['vector_dp5']:,.0f} /s; load average {load(b['load_before'])} before, "
        f"{load(b['load_after'])} after |",
        f"| SyncVectorEnv over the single env, N = {b['num_envs']}, same actions | "
        f"{rate['sync_default']:,.0f} env-steps/s | default integrator; with "
        f"integrator='dp5': {rate['sync_dp5']:,.0f} /s; vector / sync "
        f"{b['vector_over_sync_default']:.1f}x (defaults), {b['vector_dp5_over_sync_dp5']:.1f}x "
        f"(both dp5; they differ by {b['max_difference']:.1e}) |",
    ]
