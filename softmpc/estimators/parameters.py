"""The parameters an estimator may adapt online, and where each enters the plant.

An adapted parameter is one of :data:`ADAPTABLE`, named as ``softmpc fit`` names it
(:mod:`softmpc.ident.parameters`, whose :class:`~softmpc.ident.parameters.Parametrisation`
maps the values back to an arm): ``stiffness``, ``damping`` (per segment, labels
``stiffness1``, ``stiffness2``, ...), ``gain`` (a :class:`~softmpc.model.actuators.PressureLag`
chamber's torque per pressure, per segment) and ``offset`` (added to every command, per
input: ``offset1``, ...), each also as ``NAME:shared`` (one factor on every segment's value,
one offset on every input). Each enters the plant's right-hand side linearly:

    τ = τ_act(q, z, u + o) + Δg ∘ p(z, u + o) − ΔK ∘ q − ΔD ∘ q̇

with ΔK, ΔD and Δg the adapted values' departures from the model's own (eq. (2): h holds
K q + D q̇; PressureLag: τ = (g + g_q q) p, p₁ − p₂ for antagonistic chambers) and o the
offset. :class:`Adaptation` holds the directions W of these terms, so that
ΔK = W_K (v − v₀), ΔD = W_D (v − v₀), Δg = W_g (v − v₀) and o = W_o v for the vector v of
adapted values (a segment's value [SI], a shared factor [1] or an offset [command units]).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from softmpc.errors import InvalidParameterError
from softmpc.ident.parameters import Parameter, Parametrisation, parametrise
from softmpc.model.actuators import PressureLag
from softmpc.model.arm import SoftArm
from softmpc.model.plant import Plant

__all__ = ["ADAPTABLE", "Adaptation", "adaptation", "parse_adapt"]

ADAPTABLE = ("stiffness", "damping", "gain", "offset")
"""The parameters an estimator can adapt (each also as ``NAME:shared``)."""


def parse_adapt(names: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"stiffness,gain"`` (the command line's form) or a sequence of names, as a tuple.

    Raises:
        InvalidParameterError: a name that is not adaptable (naming the closest one).
    """
    if names is None:
        return ()
    items = names.split(",") if isinstance(names, str) else list(names)
    parsed = tuple(str(item).strip() for item in items if str(item).strip())
    for item in parsed:
        base = item.partition(":")[0]
        if base not in ADAPTABLE:
            from softmpc._validation import did_you_mean

            raise InvalidParameterError(
                f"adapt: {item!r} is not an adaptable parameter{did_you_mean(base, ADAPTABLE)} "
                f"(adaptable: {', '.join(ADAPTABLE)}, each also as NAME:shared)"
            )
    return parsed


def plant_arm(plant: Plant) -> SoftArm:
    """The plant's arm carrying the plant's own actuator (None for the ideal torque), so that
    its parametrisation sees the actuator a ``Plant(dyn, actuator)`` was given."""
    actuator = None if plant.ideal_torque else plant.soft_actuator
    return dataclasses.replace(plant.arm, actuator=actuator)


@dataclass(frozen=True)
class Adaptation:
    """The adapted parameters of a plant and the directions in which each moves it.

    Attributes:
        parametrisation: the parameters as ``softmpc fit`` has them (labels, bounds,
            the map back to an arm).
        initial: v₀, the model's own values, shape (p,) (a shared factor: 1; an offset: 0).
        lower: the lowest value each may take, shape (p,) (the fit's default bounds: a
            positive value within ÷/× 10 of its initial one; an offset unbounded).
        upper: the highest, shape (p,).
        stiffness: W_K, shape (n, p): ΔK = W_K (v − v₀) [N·m/rad] per coordinate.
        damping: W_D, shape (n, p): ΔD per coordinate [N·m·s/rad].
        gain: W_g, shape (n, p): Δg per coordinate [N·m/Pa].
        offset: W_o, shape (n_u, p): the command offset o = W_o v.
        units: each value's unit.
    """

    parametrisation: Parametrisation
    initial: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    gain: np.ndarray
    offset: np.ndarray
    units: tuple[str, ...]

    @property
    def labels(self) -> tuple[str, ...]:
        """``stiffness1``, ``stiffness:shared``, ``offset2``, ... in the order of v."""
        return tuple(self.parametrisation.labels)

    @property
    def size(self) -> int:
        """p, the number of adapted values."""
        return int(self.initial.shape[0])

    def uses(self, name: str) -> bool:
        """Whether a parameter called ``name`` (``"gain"``, ...) is adapted."""
        return any(p.name == name for p in self.parametrisation.parameters)

    def arm(self, values: np.ndarray) -> SoftArm:
        """The arm whose parameters are ``values`` (the offset is not part of an arm)."""
        par = self.parametrisation
        pairs = zip(par.parameters, values, strict=True)
        theta = np.array([p.to_theta(float(v)) for p, v in pairs])
        arm, _, _ = par.build(theta)
        return arm


def adaptation(plant: Plant, names: Sequence[str]) -> Adaptation:
    """The :class:`Adaptation` of ``names`` (:func:`parse_adapt`) for ``plant``.

    Raises:
        InvalidParameterError: a name that is not adaptable, a parameter the plant does not
            have (a gain without a PressureLag), a robot's plant (adaptation acts on an arm
            alone), or an arm with more coordinates than segments.
    """
    names = parse_adapt(names)
    if not names:
        raise InvalidParameterError("adapt must name at least one parameter, got none")
    if plant.n_rigid:
        raise InvalidParameterError(
            f"adaptation needs an arm alone, got a robot with {plant.n_rigid} rigid joints"
        )
    n, n_u = plant.n, plant.n_u
    if n != plant.arm.n_segments:
        raise InvalidParameterError(
            f"adaptation needs one coordinate per segment, got {n} coordinates for "
            f"{plant.arm.n_segments} segments"
        )
    arm = plant_arm(plant)
    par = parametrise(arm, names)
    if any(p.name == "gain" for p in par.parameters) and not isinstance(
        plant.soft_actuator, PressureLag
    ):  # parametrise checks the arm's actuator; a Plant may carry another
        raise InvalidParameterError("gain is a PressureLag's parameter; the plant has none")
    p = len(par.parameters)
    weights = {name: np.zeros((n, p)) for name in ("stiffness", "damping", "gain")}
    offset = np.zeros((n_u, p))
    nominal = {
        "stiffness": arm.stiffness,
        "damping": arm.damping,
        "gain": _gains(plant, n),
    }
    for j, prm in enumerate(par.parameters):
        if prm.name == "offset":
            offset[:, j] = _direction(prm, n_u, np.ones(n_u))
        else:
            weights[prm.name][:, j] = _direction(prm, n, nominal[prm.name])
    lower, upper = par.bounds()
    logs = np.array([prm.log for prm in par.parameters])
    return Adaptation(
        parametrisation=par,
        initial=np.array([prm.initial for prm in par.parameters]),
        lower=np.where(logs, np.exp(lower), lower),
        upper=np.where(logs, np.exp(upper), upper),
        stiffness=weights["stiffness"],
        damping=weights["damping"],
        gain=weights["gain"],
        offset=offset,
        units=tuple(prm.unit for prm in par.parameters),
    )


def _gains(plant: Plant, n: int) -> np.ndarray:
    actuator = plant.soft_actuator
    if not isinstance(actuator, PressureLag):
        return np.zeros(n)
    gain = actuator.static_map_parameters()[0]
    return np.broadcast_to(gain, (n,)).astype(float)


def _direction(prm: Parameter, size: int, nominal: np.ndarray) -> np.ndarray:
    """How one unit of the parameter's value moves its quantity: a segment's own entry, or
    (shared) every entry by its nominal value (a factor) or by one (an offset)."""
    if prm.index is not None:
        return np.eye(size)[prm.index]
    return np.asarray(nominal, dtype=float).copy()
