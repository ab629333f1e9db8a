"""Disturbances of the plant: a planar force at the tip, in the world frame.

A tip force f enters eq. (2) as the generalized torque J_tipᵀ f (J_tip the tip position's
Jacobian, :func:`softmpc.model.kinematics.tip_jacobian`). :func:`softmpc.simulate` takes
it as ``f_ext``: a constant, or any function of time such as :class:`ContactForce`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from softmpc._validation import as_real, as_vector, positive
from softmpc.errors import ControllerError
from softmpc.sim.integrators.base import Force

__all__ = ["ContactForce", "tip_force"]


class ContactForce:
    """A tip contact f(t) [N]: zero, then a smooth (raised-cosine) rise to ``force``, held.

    f(t) = 0 for t ≤ t_on; force · (1 − cos(π (t − t_on) / rise)) / 2 for
    t_on < t < t_on + rise; force after.

    Args:
        force: the contact force (f_x, f_y) in the world frame, shape (2,), [N].
        t_on: when the contact begins [s].
        rise: how long it takes to build up [s], > 0.
    """

    def __init__(self, force: npt.ArrayLike, t_on: float, rise: float) -> None:
        self.force = as_vector(force, "force", 2)
        self.t_on = as_real(t_on, "t_on")
        self.rise = positive(rise, "rise", "s")

    def __call__(self, t: float) -> np.ndarray:
        """f(t), shape (2,), [N]."""
        s = (as_real(t, "t") - self.t_on) / self.rise
        weight = 0.0 if s <= 0.0 else 1.0 if s >= 1.0 else 0.5 * (1.0 - math.cos(math.pi * s))
        result: np.ndarray = weight * self.force
        return result

    def __repr__(self) -> str:
        return f"ContactForce(force={self.force.tolist()}, t_on={self.t_on}, rise={self.rise})"


def tip_force(f_ext: object, size: int = 2) -> Force | None:
    """``simulate``'s f_ext as a function of time returning a checked force [N].

    Args:
        f_ext: None, a constant force [N] (f_x, f_y) (a spatial arm's (f_x, f_y, f_z)), or
            a function t -> that force.
        size: the force's size: 2 for a planar arm, 3 for a spatial one.

    Returns:
        None for None, else t [s] -> the force, shape (size,), [N].

    Raises:
        ShapeError, NonFiniteError: a constant force of the wrong shape or not finite.
        ControllerError: (when called) the function returned a wrong shape or non-finite
            value.
    """
    if f_ext is None:
        return None
    if callable(f_ext):
        fn = f_ext

        def force(t: float) -> np.ndarray:
            value = np.asarray(fn(t), dtype=float)
            if value.shape != (size,) or not np.isfinite(value).all():
                raise ControllerError(
                    f"f_ext(t) must return a finite force of shape ({size},) [N], got "
                    f"{value.tolist()} (shape {value.shape}) at t = {t} s"
                )
            return value

        return force
    constant = as_vector(f_ext, "f_ext", size)  # type: ignore[arg-type]
    return lambda t: constant
