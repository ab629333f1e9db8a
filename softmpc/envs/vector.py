"""The vectorised soft-arm environments: N envs stepped together by a :class:`PlantBatch`.

``gymnasium.make_vec("softmpc/SoftArm-v0", num_envs=N, vectorization_mode=
"vector_entry_point")`` (and the same for ``softmpc/SoftArmReach-v0``) builds a
:class:`SoftArmVectorEnv`: a :class:`gymnasium.vector.VectorEnv` whose N sub-environments
are ordinary :class:`~softmpc.envs.soft_arm.SoftArmEnv` (or
:class:`~softmpc.envs.reach.SoftArmReachEnv`) objects for everything but the simulation:
their generators, spaces, episode draws (:meth:`SoftArmEnv._start`), rewards and
observations (one implementation, evaluated on all rows at once). Their plants are
advanced together by one :class:`~softmpc.sim.batch.PlantBatch` (the compiled core, the
envs split across threads), so a step costs one call of the core for all N envs.

As gymnasium specifies: the spaces are the sub-env's batched (``batch_space``); ``reset(seed=s)``
seeds env i with s + i (a list seeds each env), as ``SyncVectorEnv`` does; the autoreset
mode is ``NEXT_STEP``: the step after an env's episode ended resets it (its action is
ignored; reward 0, neither terminated nor truncated), and ``reset(options={"reset_mask":
mask})`` resets only the envs of the mask. Rewards, terminations (divergence) and truncations
(``episode_time``) are the single env's.

The integrator is the batch's (:mod:`softmpc.sim.batch`), by default exprb43 with
:data:`~softmpc.sim.batch.EXPRB43_SUBSTEPS` fixed substeps a period and no error control:
NOT the single env's default (exprb43 under error control), a period of bounded cost under
random actions, its q within about 2e-4 rad of a converged integration (docs/batch.md).
``integrator="dp5"`` gives the same observations and rewards as a ``SyncVectorEnv`` of single
envs with ``integrator="dp5"`` and the same ``physics_dt``; the default, as single envs
whose session holds a :class:`~softmpc.realtime.fixed_step.FixedStep` of the same substeps
(tests/envs/test_vector.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from softmpc._validation import positive_int
from softmpc.envs.reach import SoftArmReachEnv
from softmpc.envs.soft_arm import ArmLike, SoftArmEnv, _arm_of
from softmpc.errors import InvalidParameterError, ShapeError
from softmpc.sim.batch import PlantBatch, batch_arms

__all__ = ["SoftArmReachVectorEnv", "SoftArmVectorEnv"]


class SoftArmVectorEnv(gym.vector.VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """N soft-arm envs stepped as one batch (module docstring).

    Args:
        num_envs: N.
        arm: the arm of every env (as :class:`SoftArmEnv`'s ``arm``).
        stiffness: K per env and segment, shape (N, n) [N·m/rad], or None (the arm's).
        damping: D per env and segment, shape (N, n) [N·m·s/rad], or None (the arm's).
        threads: the threads the batch uses (None: the machine's cores).
        integrator: the batch's integrator, a name of
            :data:`~softmpc.sim.batch.BATCH_INTEGRATORS` (fixed substeps a period).
        substeps: its substeps a period (None: physics_dt, or the integrator's default).
        physics_dt: its step [s] (None: substeps, or
            :class:`~softmpc.sim.batch.PlantBatch`'s default).
        autoreset_mode: gymnasium's autoreset mode; only ``NEXT_STEP`` (the default).
        **env_kwargs: the single env's other arguments (control_dt, episode_time,
            torque_limit, ...); not ``render_mode``.

    Attributes:
        envs: the N sub-environments (their ``session`` is not used).
        batch: the :class:`~softmpc.sim.batch.PlantBatch` of their plants.

    Raises:
        InvalidParameterError: num_envs < 1, a render mode given, another autoreset mode, or
            what the single env and the batch refuse (an unknown integrator, both substeps
            and physics_dt).
    """

    env_class: type[SoftArmEnv] = SoftArmEnv
    """The single env this vectorises."""

    def __init__(
        self,
        num_envs: int,
        arm: ArmLike = None,
        *,
        stiffness: npt.ArrayLike | None = None,
        damping: npt.ArrayLike | None = None,
        threads: int | None = None,
        integrator: str = "exprb43",
        substeps: int | None = None,
        physics_dt: float | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        count = positive_int(num_envs, "num_envs")
        for key in ("render_mode", "max_episode_steps"):
            if env_kwargs.get(key) is not None:
                raise InvalidParameterError(
                    f"the vector env takes no {key} (no rendering, episodes of episode_time), "
                    f"got {key} = {env_kwargs[key]!r}"
                )
            env_kwargs.pop(key, None)
        mode = AutoresetMode(autoreset_mode)
        if mode != AutoresetMode.NEXT_STEP:
            raise InvalidParameterError(
                f"the vector env resets in gymnasium's NEXT_STEP mode only, got {mode.value!r}"
            )
        arms = batch_arms(_arm_of(arm), count, stiffness=stiffness, damping=damping)
        # the sub-envs' sessions are not stepped: the cheapest integrator to build
        self.envs: list[SoftArmEnv] = [
            self.env_class(a, integrator="dp5", **env_kwargs) for a in arms
        ]
        first = self.envs[0]
        control_dt = first.control_dt
        self.batch = PlantBatch(
            [env.plant for env in self.envs],
            control_dt,
            physics_dt,
            integrator=integrator,
            substeps=substeps,
            threads=threads,
        )
        self.num_envs = count
        self.metadata = dict(first.metadata)
        self.metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP
        self.render_mode = None
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = batch_space(first.action_space, count)
        self.observation_space = batch_space(first.observation_space, count)
        self._control_dt = control_dt
        self._max_steps = first.max_steps
        self._penalty = first.divergence_penalty
        self._low, self._high = first._low, first._high
        self._constant = first.constant_target
        self._targets = np.zeros((count, first._target_length()))
        self._k = np.zeros(count, dtype=int)
        self._autoreset = np.zeros(count, dtype=bool)

    def _targets_at(self, k: np.ndarray) -> np.ndarray:
        """Each env's target at its time k Δt, shape (N, n_target)."""
        if self._constant:
            return self._targets
        return np.array(
            [
                env._target_now(float(ki) * self._control_dt)
                for env, ki in zip(self.envs, k, strict=True)
            ]
        )

    def _reset_envs(
        self, mask: np.ndarray, seeds: Sequence[int | None], options: dict[str, Any] | None
    ) -> None:
        x0 = np.zeros_like(self.batch.x)
        for i in np.flatnonzero(mask):
            x0[i], self._targets[i] = self.envs[i]._start(seeds[int(i)], options)
        self.batch.reset(x0, mask)
        self._k[mask] = 0
        self._autoreset[mask] = False

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every env (or those of ``options["reset_mask"]``).

        Args:
            seed: None, an int s (env i gets s + i) or one seed per env.
            options: the single env's options (the same for every env), and
                ``"reset_mask"``: a boolean array of shape (N,).

        Returns:
            (observations (N, obs), info); info holds ``"t"`` (N,) [s].

        Raises:
            ShapeError: a seed list or a reset mask of another length.
        """
        if seed is None or isinstance(seed, int):
            seeds: Sequence[int | None] = [
                None if seed is None else seed + i for i in range(self.num_envs)
            ]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ShapeError(
                    f"seed must be None, an int or {self.num_envs} seeds, got {len(seeds)}"
                )
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif (
            not isinstance(mask, np.ndarray) or mask.shape != (self.num_envs,) or mask.dtype != bool
        ):
            raise ShapeError(
                f"options['reset_mask'] must be a boolean array of shape ({self.num_envs},)"
            )
        self._reset_envs(mask, seeds, opts or None)
        obs = self.envs[0]._observations(self.batch.x, self._targets_at(self._k))
        return obs, {"t": self._k * self._control_dt, "_t": np.ones(self.num_envs, dtype=bool)}

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control period of every env (the ones whose episode ended are reset instead).

        Returns:
            (observations (N, obs), rewards (N,), terminated (N,), truncated (N,), info);
            info holds ``"t"`` (N,) [s] and, for envs that diverged, ``"diverged"`` (their
            messages, with the mask ``"_diverged"``).

        Raises:
            ShapeError: actions of another shape than (N, n_u).
        """
        u = np.asarray(actions, dtype=float)
        if u.shape != (self.num_envs, *self._low.shape):
            raise ShapeError(
                f"actions must have shape {(self.num_envs, *self._low.shape)}, got {u.shape}"
            )
        u = np.minimum(np.maximum(u, self._low), self._high)  # NaN stays NaN: diverges
        restart = self._autoreset.copy()
        if restart.any():
            self._reset_envs(restart, [None] * self.num_envs, None)
        # a non-finite action diverges its env without a period (as the single env's step)
        unusable = ~restart & ~np.isfinite(u).all(axis=1)
        stepping = ~restart & ~unusable
        t0 = self._k * self._control_dt
        x = self.batch.step(np.where(unusable[:, None], 0.0, u), t0, stepping)
        failed = (stepping & self.batch.diverged) | unusable
        advanced = stepping & ~failed
        self._k[advanced] += 1
        targets = self._targets_at(self._k)
        obs = self.envs[0]._observations(x, targets)
        rewards = np.where(advanced, self.envs[0]._rewards(x, targets, u), 0.0)
        rewards[failed] = -self._penalty
        terminated = failed
        truncated = advanced & (self._k >= self._max_steps)
        self._autoreset = terminated | truncated
        info: dict[str, Any] = {
            "t": self._k * self._control_dt,
            "_t": np.ones(self.num_envs, dtype=bool),
        }
        if failed.any():
            info["diverged"] = np.array(
                [
                    None if not f else (m or f"the action is not finite: {a.tolist()}")
                    for m, f, a in zip(self.batch.messages, failed, u, strict=True)
                ],
                dtype=object,
            )
            info["_diverged"] = failed
        return obs, rewards, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Close the sub-environments (nothing to free beyond them)."""
        for env in self.envs:
            env.close()


class SoftArmReachVectorEnv(SoftArmVectorEnv):
    """The vectorised :class:`~softmpc.envs.reach.SoftArmReachEnv` (module docstring)."""

    env_class = SoftArmReachEnv
