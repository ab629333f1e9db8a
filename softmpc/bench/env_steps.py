"""The Gymnasium environment's steps per second, against the same loop through simulate.

The commands are the paper's MPC ramp's (eq. (50), :class:`AnalyticMPC` at its paper
settings on the paper's arm, recorded once by :func:`softmpc.simulate`): the same command
sequence is then replayed both through ``softmpc/SoftArm-v0`` (one ``env.step`` per
period, from rest, the ramp as the reference, the action Box wide enough for every
command) and through :func:`softmpc.simulate` (a
controller that returns the recorded command of each period), so both integrate the same
plant along the same path and differ only by the loop around the integrator; the largest
difference of their final bending angles checks that. A second figure steps the
environment with uniformly random actions from its action space (seeded), which make the
error-controlled integrator take more substeps than a smooth policy does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softmpc.bench.scenarios import CONTROL_DT, ramp
from softmpc.bench.settings import BenchSettings
from softmpc.bench.timing import time_runs
from softmpc.model.arm import PAPER_ARM
from softmpc.model.dynamics import CurvatureDynamics
from softmpc.references import paper_ramp
from softmpc.sim.loop import simulate

__all__ = ["bench_env_steps", "env_steps_rows"]

RANDOM_STEPS = 2000
"""Environment steps with random actions (episodes restart at their end)."""


class _Replay:
    """A controller that returns the recorded command of each period."""

    def __init__(self, commands: np.ndarray) -> None:
        self.commands = commands
        self.k = 0

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray, reference: object) -> np.ndarray:
        u: np.ndarray = self.commands[self.k]
        self.k += 1
        return u

    def reset(self) -> None:
        self.k = 0


def _figures(runs: list[tuple[dict[str, Any], Any]], steps: int) -> dict[str, Any]:
    """The median wall and CPU times of single timed runs, and steps per second of each."""
    walls = [timing["wall_s"] for timing, _ in runs]
    cpus = [timing["cpu_s"] for timing, _ in runs]
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    return {
        "wall_s": wall,
        "wall_runs_s": walls,
        "cpu_s": cpu,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / cpu if cpu > 0 else float("inf"),
    }


def bench_env_steps(settings: BenchSettings) -> dict[str, Any]:
    """Environment steps per second (MPC ramp's commands and random actions) and simulate's.

    Returns:
        ``{"steps", "env", "simulate", "env_over_simulate", "final_q_difference_rad",
        "random_actions"}``: ``env`` and ``simulate`` hold ``wall_s``, ``cpu_s``,
        ``steps_per_s`` and ``steps_per_cpu_s`` (medians of ``scenario_repeats`` runs of
        each, the two loops alternated);
        or ``{"skipped": reason}`` without gymnasium.
    """
    try:
        import gymnasium

        import softmpc.envs  # noqa: F401 - registers the environments
    except ImportError as exc:
        return {"skipped": f"{exc}"}
    steps = round(settings.scenario_time / CONTROL_DT)
    dyn = CurvatureDynamics(PAPER_ARM)
    commands = ramp(dyn, settings.scenario_time).tau[:-1].copy()
    env = gymnasium.make(
        "softmpc/SoftArm-v0",
        reference=paper_ramp,
        initial_range=0.0,
        episode_time=settings.scenario_time,
        control_dt=CONTROL_DT,
        torque_limit=float(np.max(np.abs(commands))),  # the Box clips none of them
        disable_env_checker=True,
    ).unwrapped

    def through_env() -> np.ndarray:
        env.reset(seed=0)
        step = env.step
        for u in commands:
            observation = step(u)[0]
        return np.asarray(observation[:2])

    def through_simulate() -> np.ndarray:
        result = simulate(dyn, _Replay(commands), paper_ramp, settings.scenario_time)
        return result.q[-1]

    through_env()  # warm-up, untimed
    # Alternated, so that a change of the machine's load falls on both loops alike.
    env_runs, sim_runs = [], []
    for _ in range(settings.scenario_repeats):
        env_runs.append(time_runs(through_env, 1))
        sim_runs.append(time_runs(through_simulate, 1))
    env_timing, sim_timing = _figures(env_runs, steps), _figures(sim_runs, steps)
    q_env, q_sim = env_runs[-1][1], sim_runs[-1][1]

    env.close()
    # Random actions in the default Box (±0.1 N·m), constant targets drawn per episode.
    random_env = gymnasium.make("softmpc/SoftArm-v0", disable_env_checker=True).unwrapped
    actions = random_env.action_space
    actions.seed(0)
    randoms = [actions.sample() for _ in range(RANDOM_STEPS)]

    def random_steps() -> None:
        random_env.reset(seed=1)
        for u in randoms:
            _, _, terminated, truncated, _ = random_env.step(u)
            if terminated or truncated:
                random_env.reset()

    random_timing = _figures([time_runs(random_steps, 1)], RANDOM_STEPS)
    random_env.close()
    return {
        "steps": steps,
        "t_final_s": settings.scenario_time,
        "env": env_timing,
        "simulate": sim_timing,
        "env_over_simulate": env_timing["steps_per_s"] / sim_timing["steps_per_s"],
        "final_q_difference_rad": float(np.max(np.abs(q_env - q_sim))),
        "random_actions": random_timing,
    }


def env_steps_rows(results: dict[str, Any]) -> list[str]:
    """The bench table's rows of :func:`bench_env_steps`."""
    e = results.get("env_steps", {})
    if "skipped" in e or not e:
        return [f"| Gymnasium env steps | skipped | {e.get('skipped', 'not measured')} |"]
    env, sim, rnd = e["env"], e["simulate"], e["random_actions"]
    return [
        f"| Gymnasium env steps, {e['t_final_s']:g} s MPC ramp's commands | "
        f"{env['steps_per_s']:,.0f} /s | CPU time: {env['steps_per_cpu_s']:,.0f} /s; the same "
        f"commands through simulate(): {sim['steps_per_s']:,.0f} periods/s (env / simulate "
        f"{e['env_over_simulate']:.2f}x); final q differ by {e['final_q_difference_rad']:.1e} "
        "rad |",
        f"| Gymnasium env steps, random actions | {rnd['steps_per_s']:,.0f} /s | CPU time: "
        f"{rnd['steps_per_cpu_s']:,.0f} /s; uniform in the action Box (±0.1 N·m), "
        f"{RANDOM_STEPS} steps |",
    ]
