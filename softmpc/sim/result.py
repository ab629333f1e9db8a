"""The recorded run of :func:`softmpc.simulate`: arrays sampled every control period (or k-th).

:class:`SimulationResult` is pure data; it writes and reads itself as NPZ (lossless) and
CSV (one row per sample, the format ``softmpc fit`` reads), each atomically, and turns
into a pandas DataFrame with the same columns (:meth:`SimulationResult.to_dataframe`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softmpc._atomic import staged_file
from softmpc.errors import MissingDependencyError

__all__ = ["ContactRecord", "SimulationResult"]


@dataclass
class ContactRecord:
    """The contacts of a run among obstacles, at each of its N + 1 samples.

    One column per contact pair, primitive-major: pair p = j·n + i is obstacle j against
    segment i at the segment's deepest point (docs/contact.md, eqs. (G1)-(G3)); the force
    is eq. (C1)-(C3)'s at the sampled state.

    Attributes:
        force: world-frame force on the arm, shape (N+1, k, 3), [N] (zero where inactive).
        point: contact point in the world, shape (N+1, k, 3), [m] (meaningful where active).
        active: whether the pair is in contact, shape (N+1, k), bool.
        gap: the pair's gap, shape (N+1, k), [m]: negative when penetrating (a lower bound
            where the pair was not searched).
        obstacle: each pair's obstacle, an index into ``environment``, shape (k,).
        segment: each pair's segment, shape (k,), counted over every arm of the plant in
            q's order (arm 0's segments first; for an arm alone, its segment).
        environment: the obstacles (Plane, Sphere, Cylinder, Box) and then each free
            object's shape where it started, for the viewers.
        objects: each free object's pose at each sample: in a planar world (x [m], y [m],
            θ [rad]: its turn about z from its start), shape (N+1, m, 3); in a spatial
            world (x, y, z [m], and the unit quaternion w, x, y, z of its rotation), shape
            (N+1, m, 7); None without free objects. The last m items of ``environment``
            are their shapes.
    """

    force: np.ndarray
    point: np.ndarray
    active: np.ndarray
    gap: np.ndarray
    obstacle: np.ndarray
    segment: np.ndarray
    environment: tuple[Any, ...] = ()
    objects: np.ndarray | None = None

    _ARRAYS = ("force", "point", "active", "gap", "obstacle", "segment")

    @classmethod
    def sampled(
        cls, environment: Any, q: np.ndarray, dq: np.ndarray, o: np.ndarray
    ) -> ContactRecord:
        """The record of the states (q, dq), each shape (N+1, n), and the free objects'
        states o (N+1, n_o) among ``environment`` (a
        :class:`~softmpc.model.contact.environment.PlantEnvironment`)."""
        samples, k = q.shape[0], environment.n_pairs
        force, point = np.zeros((samples, k, 3)), np.zeros((samples, k, 3))
        active, gap = np.zeros((samples, k), dtype=bool), np.zeros((samples, k))
        objects = environment.objects
        poses = None if objects is None else np.array([objects.poses(row) for row in o])
        for s in range(samples):
            state = environment.contacts(q[s], dq[s], o[s])
            force[s], point[s], active[s], gap[s] = (
                state.force,
                state.point,
                state.active,
                state.gap,
            )
        arcs = environment.model.n_arcs
        return cls(
            force, point, active, gap, np.arange(k) // arcs, np.arange(k) % arcs,
            tuple(environment.items), poses,
        )  # fmt: skip

    @property
    def total_force(self) -> np.ndarray:
        """Σ_p |f_p| at each sample, shape (N+1,), [N]: how hard the arm touches everything."""
        result: np.ndarray = np.linalg.norm(self.force, axis=2).sum(axis=1)
        return result


@dataclass
class SimulationResult:
    """A recorded run, sampled every ``record_every`` control periods (N + 1 samples).

    Sample k is the state at t_k, when the controller was called. ``u[k]`` is the command
    held over the period from t_k and ``tau[k]`` the generalized torque the actuator gave
    at t_k (for the ideal torque input the two are equal); the last row of each repeats the
    one before (no controller call is made at the final time), and so does
    ``objective[N]``.

    Attributes:
        t: sample times, shape (N+1,), [s].
        q: bending angles, shape (N+1, n), [rad].
        dq: bending rates, shape (N+1, n), [rad/s].
        q_ref: reference q_d(t_k), shape (N+1, n), [rad].
        tau: generalized input torque at each sample, shape (N+1, n), [N·m].
        tip: tip position, shape (N+1, 2), [m] (of the first arm, in its base frame, for a
            plant of several arms; a spatial arm's (N+1, 3)).
        tip_ref: tip position of q_ref (tip_position(q_ref)), shape (N+1, 2) (a spatial
            arm's (N+1, 3)), [m].
        objective: the controller's ``last_objective`` per step, shape (N+1,), or None.
        controller_time: wall time of the controller call at each sample but the last,
            shape (N,), [s].
        control_dt: the control period Δt [s].
        physics_dt: the plant step [s] (the coarsest substep for exprb43), or None when
            integrated by Radau.
        integrator: the integrator's registry name (``"exprb43"``, ``"dp5"``, ...).
        u: the command held from each sample, shape (N+1, n_u), in the actuator's units
            (None: equal to ``tau``, the ideal torque input).
        z: the actuator state at each sample, shape (N+1, n_z) (None: no actuator state).
        record_every: control periods between two samples.
        n_rigid: number of rigid joints of a robot carrying the arm (0: the arm alone); q,
            dq, q_ref and tau then hold the rigid joints first, then the segments, and
            ``tip``/``tip_ref`` are the soft arm's tip in its own base frame.
        tip_world: the soft arm's tip in the world frame, shape (N+1, 3), [m], on a robot
            (None: the arm alone).
        contacts: the contacts with the plant's environment at each sample
            (:class:`ContactRecord`; None: free space).
        estimates: an estimator's estimate at each sample, its log columns
            (``Estimate.columns()``: ``q_est1..``, ``dq_est1..``, ``z_est1..``, the adapted
            parameters, ``sd_...``) as name -> shape (N+1,), the last repeating the one
            before (None: the controller was given the true state).
        coordinate_names: a spatial arm's name of each column of q (``bx1``, ``by1``,
            ``e1``, ...: :attr:`~softmpc.model.dynamics.RobotDynamics.coordinate_names`);
            None: a planar arm's bending angles, q1..qn.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    tau: np.ndarray
    tip: np.ndarray
    tip_ref: np.ndarray
    objective: np.ndarray | None
    controller_time: np.ndarray
    control_dt: float
    physics_dt: float | None
    integrator: str = "dp5"
    u: np.ndarray | None = None
    z: np.ndarray | None = None
    record_every: int = 1
    n_rigid: int = 0
    tip_world: np.ndarray | None = None
    estimates: dict[str, np.ndarray] | None = None
    contacts: ContactRecord | None = None
    coordinate_names: tuple[str, ...] | None = None

    @property
    def n(self) -> int:
        """Number of generalized coordinates (the segments, and a robot's rigid joints)."""
        return int(self.q.shape[1])

    def soft(self) -> SimulationResult:
        """The soft arm's part of a robot's run: its segments' columns, as an arm alone.

        The metrics, figures and replays of an arm read it unchanged; ``u`` keeps the
        soft actuator's commands (None when they equal τ: an ideal torque input). The arm
        alone's result is itself.
        """
        r = self.n_rigid
        if r == 0:
            return self
        u = None if self.u is None else self.u[:, r:]
        if u is not None and self.z is None and np.array_equal(u, self.tau[:, r:]):
            u = None
        return dataclasses.replace(
            self,
            q=self.q[:, r:],
            dq=self.dq[:, r:],
            q_ref=self.q_ref[:, r:],
            tau=self.tau[:, r:],
            u=u,
            n_rigid=0,
            tip_world=None,
        )

    def rigid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A robot's rigid joints: (q, dq, q_ref), each shape (N+1, n_rigid), [rad] or [m]."""
        r = self.n_rigid
        return self.q[:, :r], self.dq[:, :r], self.q_ref[:, :r]

    _ARRAYS = ("t", "q", "dq", "q_ref", "tau", "tip", "tip_ref", "controller_time")

    def save_npz(self, path: str | os.PathLike[str]) -> Path:
        """Write the result to a ``.npz`` file atomically; returns the path written.

        ``objective``, ``physics_dt``, ``u`` and ``z`` None are stored as empty arrays.
        """
        arrays: dict[str, Any] = {name: getattr(self, name) for name in self._ARRAYS}
        arrays["u"] = np.empty(0) if self.u is None else self.u
        arrays["z"] = np.empty(0) if self.z is None else self.z
        arrays["record_every"] = np.array(self.record_every)
        arrays["objective"] = np.empty(0) if self.objective is None else self.objective
        arrays["control_dt"] = np.array(self.control_dt)
        arrays["physics_dt"] = np.empty(0) if self.physics_dt is None else self.physics_dt
        arrays["integrator"] = np.array(self.integrator)
        arrays["n_rigid"] = np.array(self.n_rigid)
        arrays["tip_world"] = np.empty(0) if self.tip_world is None else self.tip_world
        if self.coordinate_names is not None:
            arrays["coordinate_names"] = np.array(list(self.coordinate_names))
        if self.estimates is not None:
            arrays["estimate_names"] = np.array(list(self.estimates))
            arrays["estimates"] = np.column_stack(list(self.estimates.values()))
        if self.contacts is not None:
            from softmpc.model.contact.shapes import shape_table

            for name in ContactRecord._ARRAYS:
                arrays[f"contact_{name}"] = getattr(self.contacts, name)
            scene = [shape_table(item) for item in self.contacts.environment]
            arrays["contact_scene"] = np.array(json.dumps(scene))
            if self.contacts.objects is not None:
                arrays["contact_objects"] = self.contacts.objects

        def write(fh: Any) -> None:
            np.savez(fh, **arrays)

        return _write_atomic(Path(path), write, binary=True)

    @classmethod
    def load_npz(cls, path: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save_npz`."""
        with np.load(Path(path), allow_pickle=False) as data:
            fields = {name: data[name].copy() for name in cls._ARRAYS}
            objective = data["objective"]
            physics_dt = data["physics_dt"]
            optional: dict[str, Any] = {
                name: (None if data[name].size == 0 else data[name].copy())
                for name in ("u", "z")
                if name in data.files
            }
            every = int(data["record_every"]) if "record_every" in data.files else 1
            if "n_rigid" in data.files:
                optional["n_rigid"] = int(data["n_rigid"])
                world = data["tip_world"]
                optional["tip_world"] = None if world.size == 0 else world.copy()
            if "coordinate_names" in data.files:
                optional["coordinate_names"] = tuple(str(c) for c in data["coordinate_names"])
            if "estimates" in data.files:
                names = [str(name) for name in data["estimate_names"]]
                optional["estimates"] = dict(zip(names, data["estimates"].T.copy(), strict=True))
            if "contact_force" in data.files:
                from softmpc.model.contact.shapes import shape_from_table

                scene = tuple(shape_from_table(t) for t in json.loads(str(data["contact_scene"])))
                optional["contacts"] = ContactRecord(
                    **{name: data[f"contact_{name}"].copy() for name in ContactRecord._ARRAYS},
                    environment=scene,
                    objects=data["contact_objects"].copy()
                    if "contact_objects" in data.files
                    else None,
                )
            return cls(
                **fields,
                objective=None if objective.size == 0 else objective.copy(),
                control_dt=float(data["control_dt"]),
                physics_dt=None if physics_dt.size == 0 else float(physics_dt),
                integrator=str(data["integrator"]),
                record_every=every,
                **optional,
            )

    def _columns(self) -> tuple[list[str], np.ndarray]:
        """The column names and the (N+1, columns) table of :meth:`save_csv`, without
        ``controller_time``."""
        n = self.n
        names = ["t"]
        for prefix in ("q", "dq", "q_ref", "tau"):
            if self.coordinate_names is None:
                names += [f"{prefix}{i + 1}" for i in range(n)]
            else:
                names += [f"{prefix}_{c}" for c in self.coordinate_names]
        columns = [self.t[:, None], self.q, self.dq, self.q_ref, self.tau]
        for prefix, values in (("u", self.u), ("z", self.z)):
            if values is not None and values.shape[1] > 0:
                names += [f"{prefix}{i + 1}" for i in range(values.shape[1])]
                columns.append(values)
        axes = "xyz"[: self.tip.shape[1]]
        names += [f"tip_{a}" for a in axes] + [f"tip_ref_{a}" for a in axes]
        columns += [self.tip, self.tip_ref]
        if self.tip_world is not None:
            names += ["tip_world_x", "tip_world_y", "tip_world_z"]
            columns.append(self.tip_world)
        if self.objective is not None:
            names.append("objective")
            columns.append(self.objective[:, None])
        if self.estimates is not None:
            names += list(self.estimates)
            columns += [values[:, None] for values in self.estimates.values()]
        if self.contacts is not None:
            names.append("contact_force")
            columns.append(self.contacts.total_force[:, None])
        return names, np.hstack(columns)

    def save_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write one row per sample to a CSV file atomically; returns the path written.

        Columns: t, q1..qn, dq1..dqn, q_ref1..q_refn, tau1..taun, [u1..u<n_u> and
        z1..z<n_z> for an actuated plant,] tip_x, tip_y, tip_ref_x, tip_ref_y, then on a
        robot tip_world_x, tip_world_y, tip_world_z (a spatial arm's: q_bx1, q_by1, ... by
        :attr:`coordinate_names`, and tip_z, tip_ref_z), [objective,] [the estimates' columns
        (:attr:`estimates`),] [contact_force (Σ_p |f_p| [N], :attr:`ContactRecord.total_force`)
        among obstacles,] controller_time (empty
        in the last row, where no controller call was made). Units are SI as in the
        attributes.
        """
        names, table = self._columns()
        names.append("controller_time")
        times = self.controller_time

        def write(fh: Any) -> None:
            fh.write(",".join(names) + "\n")
            for k, row in enumerate(table):
                cells = [repr(float(v)) for v in row]
                cells.append(repr(float(times[k])) if k < times.shape[0] else "")
                fh.write(",".join(cells) + "\n")

        return _write_atomic(Path(path), write, binary=False)

    def to_dataframe(self) -> Any:
        """The result as a pandas DataFrame, one row per sample, the columns of :meth:`save_csv`.

        ``controller_time`` is NaN in the last row (no controller call at the final time).
        The index is the sample number; ``t`` [s] is a column.

        Raises:
            MissingDependencyError: pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise MissingDependencyError(
                "SimulationResult.to_dataframe needs pandas: pip install pandas"
            ) from exc
        names, table = self._columns()
        frame = pd.DataFrame(table, columns=names)
        times = np.full(table.shape[0], np.nan)
        times[: self.controller_time.shape[0]] = self.controller_time
        frame["controller_time"] = times
        return frame


def _write_atomic(path: Path, write: Callable[[Any], None], binary: bool) -> Path:
    """Write through :func:`softmpc._atomic.staged_file`: complete or not at all."""
    with (
        staged_file(path) as tmp,
        tmp.open("wb" if binary else "w", newline=None if binary else "") as fh,
    ):
        write(fh)
    return path
