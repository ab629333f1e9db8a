"""A study: base scenario, grid axes and Monte Carlo distributions, validated, and its points.

Point indices run over grid cells (row-major, axes in the order given), then Monte Carlo
samples, then controllers innermost, so the controllers of one plant are adjacent. A
sample's draws depend only on (seed, sample index, parameter name), never on scheduling
or on the order of the parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softmpc._validation import check_allocation, check_keys, positive, unknown_name
from softmpc.controllers import CONTROLLERS
from softmpc.errors import ConfigError, InvalidParameterError, SoftMPCError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.references import SCENARIOS, free_space_scenario
from softmpc.studies.sweep.controllers import build_controller, controller_settings, settable_keys
from softmpc.studies.sweep.distributions import Distribution
from softmpc.studies.sweep.parameters import ParameterValue, integrator_name, sweep_parameter

__all__ = ["POINT_BYTES", "Study", "StudyPoint", "check_point_count"]

POINT_BYTES = 8192
"""The memory one point takes while a study runs [bytes], with a margin: its
:class:`StudyPoint`, its row (every row is kept for the table), its task on a Dask
cluster, and its share of the table being written (docs/sweeps.md, "Validation")."""


def check_point_count(count: int, where: str) -> None:
    """Refuse a study of ``count`` points whose bookkeeping would not fit in memory.

    Raises:
        ConfigError: ``count`` x :data:`POINT_BYTES` is more than half the available
            memory (the message gives both, and names ``where`` the count comes from).
    """
    try:
        check_allocation(
            count * POINT_BYTES,
            f"{where}: {count} points",
            "A study keeps every point and row in memory: split it into smaller studies "
            "(fewer grid values or Monte Carlo samples)",
        )
    except SoftMPCError as exc:
        raise ConfigError(str(exc)) from exc


@dataclass(frozen=True)
class StudyPoint:
    """One simulation of a study.

    Attributes:
        index: position in the study's table (0-based); rows are sorted by it.
        controller: a name of :data:`softmpc.controllers.CONTROLLERS`.
        sample: Monte Carlo sample index, or None for a pure grid.
        values: the swept and drawn parameter values, by name, in column order.
    """

    index: int
    controller: str
    sample: int | None
    values: tuple[tuple[str, ParameterValue], ...]


@dataclass(frozen=True)
class Study:
    """A sweep: base scenario, grid axes and Monte Carlo distributions.

    Attributes:
        name: the study's name (titles, summary).
        arm: the nominal arm; the controllers' model is built from it.
        scenario: reference trajectory, a key of :data:`softmpc.references.SCENARIOS`
            (``ramp``: eq. (50), ``sine``: eq. (52)).
        controllers: names of :data:`softmpc.controllers.CONTROLLERS` (default: those
            tagged ``paper``), compared point by point on the same plants.
        t_final: simulated time per point [s].
        control_dt: control period [s].
        physics_dt: the integrator's step [s] (exprb43: its coarsest substep), or None
            for the integrator's default.
        integrator: a name of :data:`softmpc.sim.integrators.INTEGRATORS`, or None for
            :func:`softmpc.simulate`'s default.
        seed: seed of the Monte Carlo draws.
        controller_settings: per controller, settings overriding its registry defaults
            (keys of its defaults, and ``tau_min``/``tau_max`` [N·m]).
        fixed: parameters set on every point, by name.
        grid: axes as (parameter name, values); the grid is their Cartesian product.
        samples: number of Monte Carlo samples (0: no Monte Carlo).
        distributions: Monte Carlo parameters as (name, distribution).
        heatmap_metric: metric shown in the heatmap, or None for the default.

    Raises:
        ConfigError: any field is invalid; the message names it (``grid.pid.kp``).
    """

    name: str = "study"
    arm: SoftArm = PAPER_ARM
    scenario: str = "ramp"
    controllers: tuple[str, ...] = CONTROLLERS.names("paper")
    t_final: float = 3.0
    control_dt: float = 1e-3
    physics_dt: float | None = None
    integrator: str | None = None
    seed: int = 0
    controller_settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    fixed: Mapping[str, ParameterValue] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[ParameterValue, ...]], ...] = ()
    samples: int = 0
    distributions: tuple[tuple[str, Distribution], ...] = ()
    heatmap_metric: str | None = None

    def __post_init__(self) -> None:
        from softmpc.sim.budget import control_periods

        if self.scenario not in SCENARIOS:
            raise ConfigError(
                f"study.scenario: {unknown_name('scenario', self.scenario, SCENARIOS)}"
            )
        if not isinstance(self.arm, SoftArm):
            raise ConfigError(f"study.arm must be a SoftArm, got {type(self.arm).__name__}")
        try:
            spec = free_space_scenario(self.scenario, "a sweep")
        except InvalidParameterError as exc:
            raise ConfigError(f"study.scenario: {exc}") from None
        size = int(np.shape(spec.planar_reference(0.0))[0])
        if size != self.arm.n_segments:
            raise ConfigError(
                f"study.scenario: the {self.scenario} scenario, eq. {spec.equation}, is for "
                f"{size} segments, got an arm with {self.arm.n_segments}"
            )
        self._check_controllers()
        for key in ("t_final", "control_dt", "physics_dt"):
            value = getattr(self, key)
            if value is not None:
                _as_config_error(positive, value, f"study.{key}", "s")
        try:
            control_periods(self.t_final, self.control_dt)
        except SoftMPCError as exc:
            raise ConfigError(f"study.t_final: {exc}") from exc
        if self.integrator is not None:
            integrator_name(self.integrator, "study.integrator")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"study.seed must be an integer >= 0, got {self.seed!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise ConfigError(f"monte_carlo.samples must be an integer >= 0, got {self.samples!r}")
        if bool(self.samples) != bool(self.distributions):
            raise ConfigError(
                "monte_carlo needs both samples >= 1 and at least one distribution, got "
                f"samples={self.samples} and {len(self.distributions)} distributions"
            )
        self._check_parameters()

    def _check_controllers(self) -> None:
        if not self.controllers:
            raise ConfigError(
                "study.controllers is empty: name at least one of " + ", ".join(CONTROLLERS)
            )
        for name in self.controllers:
            _registered(name, "study.controllers")
            if "actuator" in CONTROLLERS[name].tags:
                raise ConfigError(
                    f"study.controllers: {name!r} commands an actuator (pressures), but a sweep "
                    "runs the paper's torque-input arm; sweep a torque controller, or run "
                    f"`softmpc run --arm models/pneumatic_finger.toml --controller {name}`"
                )
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"study.controllers lists a name twice: {list(self.controllers)}")
        for name, table in self.controller_settings.items():
            _registered(name, f"[controllers.{name}]")
            if name not in self.controllers:
                raise ConfigError(
                    f"[controllers.{name}] is set but '{name}' is not in study.controllers"
                )
            check_keys(table, settable_keys(name), f"controllers.{name}.")

    def _check_parameters(self) -> None:
        sections = (
            [("grid", n) for n, _ in self.grid]
            + [("monte_carlo.parameters", n) for n, _ in self.distributions]
            + [("fixed", n) for n in self.fixed]
        )
        for where, name in sections:
            param = sweep_parameter(name, where)
            if param.target not in ("plant", "sim") and param.target not in self.controllers:
                raise ConfigError(
                    f"{where}: parameter {name} applies to controller '{param.target}', but "
                    f"the study runs {list(self.controllers)}"
                )
            if where == "monte_carlo.parameters" and not param.numeric:
                raise ConfigError(f"{where}.{name}: only numeric parameters can be drawn")
            if where == "monte_carlo.parameters" and param.target == "sim":
                raise ConfigError(
                    f"{where}.{name}: only plant and controller parameters can be drawn (a "
                    "drawn physics step would not divide control_dt): put it in [grid]"
                )
        names = [name for _, name in sections]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ConfigError(
                f"parameter {dup[0]} is given more than once (grid/monte_carlo/fixed)"
            )
        grid = []
        for name, values in self.grid:
            if not values:
                raise ConfigError(f"grid.{name} is empty: an axis needs at least one value")
            check = sweep_parameter(name, "grid").check
            grid.append((name, tuple(_as_config_error(check, v, f"grid.{name}") for v in values)))
        fixed = {
            name: _as_config_error(sweep_parameter(name, "fixed").check, v, f"fixed.{name}")
            for name, v in self.fixed.items()
        }
        # Numbers as floats (an axis written [1, 2] is 1.0, 2.0), as the table records them.
        object.__setattr__(self, "grid", tuple(grid))
        object.__setattr__(self, "fixed", fixed)
        check_point_count(self.n_points, "the study")

    # ---- points ---------------------------------------------------------------------

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Columns of swept and drawn parameters: grid axes, then Monte Carlo ones."""
        return tuple(n for n, _ in self.grid) + tuple(n for n, _ in self.distributions)

    @property
    def n_points(self) -> int:
        """Number of simulations: controllers x grid cells x Monte Carlo samples."""
        cells = math.prod(len(v) for _, v in self.grid)
        return cells * max(self.samples, 1) * len(self.controllers)

    def draws(self, sample: int) -> dict[str, float]:
        """The Monte Carlo values of one sample.

        Each parameter's draw comes from its own stream, seeded by (seed, sample, a CRC of
        the parameter's name): independent of scheduling, of the other parameters and of
        their order in the file.
        """
        return {name: self._draw(sample, name, dist) for name, dist in self.distributions}

    def _draw(self, sample: int, name: str, dist: Distribution) -> float:
        seq = np.random.SeedSequence(self.seed, spawn_key=(sample, zlib.crc32(name.encode())))
        return dist.draw(np.random.default_rng(seq))

    def check_draws(self) -> None:
        """Draw every Monte Carlo sample once and refuse a draw its parameter refuses.

        Raises:
            ConfigError: a drawn value is not finite or out of its parameter's range
                (``monte_carlo.parameters.plant.mass_scale: sample 7 drew -0.2 from
                normal(...)``), or a truncated normal rejects too many draws; so no point
                runs with such a value.
        """
        for name, dist in self.distributions:
            where = f"monte_carlo.parameters.{name}"
            check = sweep_parameter(name, "monte_carlo.parameters").check
            for sample in range(self.samples):
                try:
                    value = self._draw(sample, name, dist)
                except ConfigError as exc:
                    raise ConfigError(f"{where}: sample {sample}: {exc}") from exc
                try:
                    check(value, name)
                except SoftMPCError as exc:
                    raise ConfigError(
                        f"{where}: sample {sample} drew {value!r} from {dist.describe()}, "
                        f"which the parameter refuses ({exc}); draw from a distribution "
                        "within its range (truncnormal, lognormal, loguniform)"
                    ) from exc

    def points(self) -> list[StudyPoint]:
        """Every point, by index (module docstring)."""
        cells = list(itertools.product(*(values for _, values in self.grid)))
        samples: list[int | None] = list(range(self.samples)) if self.samples else [None]
        grid_names = [n for n, _ in self.grid]
        pts: list[StudyPoint] = []
        for cell in cells:
            for sample in samples:
                values: dict[str, ParameterValue] = dict(zip(grid_names, cell, strict=True))
                if sample is not None:
                    values.update(self.draws(sample))
                items = tuple((n, values[n]) for n in self.parameter_names)
                for ctrl in self.controllers:
                    pts.append(StudyPoint(len(pts), ctrl, sample, items))
        return pts

    def settings_of(self, controller: str) -> Mapping[str, Any]:
        """The study's ``[controllers.<name>]`` settings of ``controller`` (may be empty)."""
        return self.controller_settings.get(controller, {})

    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the table (not output options)."""
        data = {
            "arm": dataclasses.asdict(self.arm),
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "t_final": self.t_final,
            "control_dt": self.control_dt,
            "physics_dt": self.physics_dt,
            "integrator": self.integrator,
            "seed": self.seed,
            "controller_settings": {  # the effective settings, registry defaults included
                c: controller_settings(c, self.settings_of(c), {}) for c in self.controllers
            },
            "fixed": dict(self.fixed),
            "grid": [[n, list(v)] for n, v in self.grid],
            "samples": self.samples,
            "distributions": [[n, d.kind, dict(d.params)] for n, d in self.distributions],
        }
        text = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()

    # ---- checks that build things ---------------------------------------------------

    def check_buildable(self) -> None:
        """Build every controller and integrator the study uses once, before any point runs.

        Each controller is built with its settings and the fixed parameters, then once
        per value of each of its grid axes; the integrator with each ``physics_dt`` it
        will get (study, fixed or grid values; a physics step cannot be drawn).

        Then the points' simulations are checked as :func:`softmpc.simulate` checks them,
        once for every plant they share: the mass matrix's conditioning, and each run's
        estimated wall time (within simulate's default budget, and at most
        :data:`softmpc.sim.budget.MAX_PERIOD_TIME` per control period); and every Monte
        Carlo draw is checked against its parameter (:meth:`check_draws`). So a study
        whose points would all fail for one reason is refused before any point runs.

        Raises:
            ConfigError: a controller rejects its settings (``[controllers.<name>]: ...``,
                or ``grid.<parameter> = value: ...``), an integrator its step, the arm is
                not integrable or not torque-driven, a run would take too long, or a draw
                is out of its parameter's range.
        """
        from softmpc.controllers.registry import require_torque_input
        from softmpc.model.dynamics import CurvatureDynamics

        try:
            require_torque_input(self.arm)
            dyn = CurvatureDynamics(self.arm)
        except ConfigError:
            raise
        except SoftMPCError as exc:
            raise ConfigError(f"study.arm: {exc}") from exc
        for ctrl in self.controllers:
            axes: list[tuple[str, dict[str, ParameterValue]]] = [
                (f"grid.{name} = {value!r}", {name: value})
                for name, values in self.grid
                if sweep_parameter(name, "grid").target == ctrl
                for value in values
            ]
            for where, values in [(f"[controllers.{ctrl}]", {}), *axes]:
                try:
                    build_controller(
                        ctrl,
                        dyn,
                        control_dt=self.control_dt,
                        overrides=self.settings_of(ctrl),
                        values={**self.fixed, **values},
                    )
                except SoftMPCError as exc:
                    raise ConfigError(f"{where}: {exc}") from exc
                except (TypeError, KeyError, ValueError) as exc:
                    raise ConfigError(f"{where}: bad settings: {exc}") from exc
        self._check_integration(dyn)
        self.check_draws()

    def _values_of(self, name: str, default: ParameterValue | None) -> tuple[Any, ...]:
        """The values parameter ``name`` takes on the grid or as fixed, else ``default``."""
        axes = dict(self.grid)
        if name in axes:
            return axes[name]
        return (self.fixed.get(name, default),)

    def _check_integration(self, dyn: object) -> None:
        from softmpc.model.plant import as_plant
        from softmpc.sim.budget import check_recording, check_run_cost, control_periods, run_cost
        from softmpc.sim.integrators import default_integrator, integrator_class
        from softmpc.sim.integrators.selection import check_integrable
        from softmpc.sim.loop import MAX_WALL_TIME

        plant = as_plant(dyn)
        q0 = np.zeros(plant.n)
        x0 = plant.initial_state(q0, q0)
        try:
            check_integrable(plant, q0)
        except SoftMPCError as exc:
            raise ConfigError(f"study.arm: {exc}") from exc
        periods = control_periods(self.t_final, self.control_dt)
        try:
            check_recording(plant, periods)
        except SoftMPCError as exc:
            raise ConfigError(f"study.t_final: {exc}") from exc
        for name in self._values_of("sim.integrator", self.integrator):
            chosen = default_integrator(plant, self.control_dt, q0) if name is None else name
            for step in self._values_of("sim.physics_dt", self.physics_dt):
                try:
                    stepper = integrator_class(chosen)(plant, self.control_dt, step, x0)
                    cost = run_cost(plant, stepper, periods, x0)
                    check_run_cost(
                        cost, MAX_WALL_TIME, "Remedy: a shorter t_final or a larger physics_dt"
                    )
                except SoftMPCError as exc:
                    raise ConfigError(f"integrator {chosen!r}: {exc}") from exc


def _registered(name: str, where: str) -> None:
    """Refuse a controller name the registry does not know, with the registry's message."""
    try:
        CONTROLLERS[name]
    except SoftMPCError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _as_config_error(check: Any, *args: Any) -> Any:
    """``check(*args)``, a validator of softmpc._validation, its errors as ConfigError."""
    try:
        return check(*args)
    except ConfigError:
        raise
    except SoftMPCError as exc:
        raise ConfigError(str(exc)) from exc
