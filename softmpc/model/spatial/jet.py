"""Truncated Taylor arithmetic (jets): a value and its derivatives by a few variables.

A :class:`Jet` holds f, ∇f, ∇²f and ∇³f (the last two optional) of a function of k
variables, for every element of an array of such functions (the segments of an arm). Sums,
products and univariate functions propagate them by the product rule and the chain rule
(Faà di Bruno's formula to third order), so a composition of polynomials and a few
functions (the half-sinc, atan2, arcsin) yields its derivatives exactly, with no finite
differences. The spatial segment's kinematics and its chain's joint values ξ(q) are built
this way (:mod:`softmpc.model.spatial.chain`): the gradients are J = ∂ξ/∂q, the Hessians
give J̇ q̇ = q̇ᵀ (∇²ξ) q̇ and ∂J/∂q, the third derivatives ∂(J̇ q̇)/∂q.

For f(u) with derivatives f', f'', f''' at u (indices are variables, sym the sum over the
three placements of the lone index):

    ∇f(u)  = f' ∇u
    ∇²f(u) = f'' ∇u ∇uᵀ + f' ∇²u
    ∇³f(u) = f''' ∇u ⊗ ∇u ⊗ ∇u + f'' sym(∇²u ⊗ ∇u) + f' ∇³u

and for a product, ∇³(uv) = u ∇³v + v ∇³u + sym(∇²u ⊗ ∇v) + sym(∇²v ⊗ ∇u).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Union

import numpy as np
import numpy.typing as npt

__all__ = ["Jet", "arcsin", "arctan2", "log", "stack"]

_Operand = Union["Jet", float, complex, np.ndarray]


def _outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., :, None] * b[..., None, :]


def _cube(g: np.ndarray) -> np.ndarray:
    """(i, j, k) -> g_i g_j g_k."""
    return g[..., :, None, None] * g[..., None, :, None] * g[..., None, None, :]


def _sym(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(i, j, k) -> h_ij g_k + h_ik g_j + h_jk g_i."""
    return (
        h[..., :, :, None] * g[..., None, None, :]
        + h[..., :, None, :] * g[..., None, :, None]
        + h[..., None, :, :] * g[..., :, None, None]
    )


class Jet:
    """Value, gradient, Hessian and third derivative of an array of functions of k variables.

    Jets are values: no operation writes into its operands (they may share arrays). Combining
    jets of two orders gives the lower one.

    Attributes:
        value: the functions' values, shape S.
        grad: their gradients, shape S + (k,).
        hess: their Hessians, shape S + (k, k), or None (a first-order jet).
        third: their third derivatives, shape S + (k, k, k), or None (order below three).
    """

    __slots__ = ("grad", "hess", "third", "value")

    def __init__(
        self,
        value: np.ndarray,
        grad: np.ndarray,
        hess: np.ndarray | None = None,
        third: np.ndarray | None = None,
    ) -> None:
        self.value = value
        self.grad = grad
        self.hess = hess
        self.third = third

    @classmethod
    def variables(cls, x: npt.ArrayLike, order: int) -> tuple[Jet, ...]:
        """The k independent variables x[..., 0], ..., x[..., k−1] as jets of ``order`` (1-3).

        Args:
            x: the variables' values, shape S + (k,).
            order: the highest derivative carried (1, 2 or 3).
        """
        x = np.asarray(x)
        k = x.shape[-1]
        shape = x.shape[:-1]
        eye = np.broadcast_to(np.eye(k), (*shape, k, k))
        hess = np.zeros((*shape, k, k)) if order >= 2 else None
        third = np.zeros((*shape, k, k, k)) if order >= 3 else None
        return tuple(cls(x[..., i], eye[..., i, :], hess, third) for i in range(k))

    @property
    def order(self) -> int:
        """The highest derivative carried (1, 2 or 3)."""
        return 1 + (self.hess is not None) + (self.third is not None)

    def __add__(self, other: _Operand) -> Jet:
        if not isinstance(other, Jet):  # a constant moves the value only
            return Jet(self.value + other, self.grad, self.hess, self.third)
        return Jet(
            self.value + other.value,
            self.grad + other.grad,
            None if self.hess is None or other.hess is None else self.hess + other.hess,
            None if self.third is None or other.third is None else self.third + other.third,
        )

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(
            -self.value,
            -self.grad,
            None if self.hess is None else -self.hess,
            None if self.third is None else -self.third,
        )

    def __sub__(self, other: _Operand) -> Jet:
        return self + (-other)

    def __rsub__(self, other: _Operand) -> Jet:
        return (-self) + other

    def __mul__(self, other: _Operand) -> Jet:
        if not isinstance(other, Jet):  # a constant scales every derivative
            c = np.asarray(other)
            if c.ndim == 0:
                return Jet(
                    self.value * c,
                    self.grad * c,
                    None if self.hess is None else self.hess * c,
                    None if self.third is None else self.third * c,
                )
            return Jet(
                self.value * c,
                self.grad * c[..., None],
                None if self.hess is None else self.hess * c[..., None, None],
                None if self.third is None else self.third * c[..., None, None, None],
            )
        u, v = self, other
        hess = third = None
        if u.hess is not None and v.hess is not None:
            hess = (
                u.value[..., None, None] * v.hess
                + v.value[..., None, None] * u.hess
                + _outer(u.grad, v.grad)
                + _outer(v.grad, u.grad)
            )
            if u.third is not None and v.third is not None:
                third = (
                    u.value[..., None, None, None] * v.third
                    + v.value[..., None, None, None] * u.third
                    + _sym(u.hess, v.grad)
                    + _sym(v.hess, u.grad)
                )
        return Jet(
            u.value * v.value,
            u.value[..., None] * v.grad + v.value[..., None] * u.grad,
            hess,
            third,
        )

    __rmul__ = __mul__

    def compose(
        self,
        f0: np.ndarray,
        f1: np.ndarray,
        f2: np.ndarray | None = None,
        f3: np.ndarray | None = None,
    ) -> Jet:
        """f(self), given f and its derivatives f', f'', f''' at ``self.value`` (shape S).

        ``f2`` and ``f3`` are needed only as far as the jet's order reaches.
        """
        g = self.grad
        hess = third = None
        if self.hess is not None:
            if f2 is None:
                raise ValueError("a second-order jet needs f''")  # a caller's bug
            hess = f2[..., None, None] * _outer(g, g) + f1[..., None, None] * self.hess
            if self.third is not None:
                if f3 is None:
                    raise ValueError("a third-order jet needs f'''")  # a caller's bug
                third = (
                    f3[..., None, None, None] * _cube(g)
                    + f2[..., None, None, None] * _sym(self.hess, g)
                    + f1[..., None, None, None] * self.third
                )
        return Jet(np.asarray(f0), f1[..., None] * g, hess, third)

    @property
    def real(self) -> Jet:
        """The real part of a complex jet."""
        return self.map(np.real)

    @property
    def imag(self) -> Jet:
        """The imaginary part of a complex jet."""
        return self.map(np.imag)

    def map(self, part: Callable[[np.ndarray], np.ndarray]) -> Jet:
        """A linear map applied to the value and to every derivative alike."""
        return Jet(
            part(self.value),
            part(self.grad),
            None if self.hess is None else part(self.hess),
            None if self.third is None else part(self.third),
        )


def stack(jets: Sequence[Jet]) -> Jet:
    """Jets of shape S (and one order) stacked into one of shape S + (m,), a new last axis."""
    axis = jets[0].value.ndim
    return Jet(
        np.stack([j.value for j in jets], axis=axis),
        np.stack([j.grad for j in jets], axis=axis),
        _stack_present([j.hess for j in jets], axis),
        _stack_present([j.third for j in jets], axis),
    )


def _stack_present(arrays: list[np.ndarray | None], axis: int) -> np.ndarray | None:
    present = [a for a in arrays if a is not None]
    return np.stack(present, axis=axis) if len(present) == len(arrays) else None


def log(z: Jet) -> Jet:
    """The principal logarithm of a (complex) jet: log|z| + i·arg z."""
    inv = 1.0 / z.value
    return z.compose(np.log(z.value), inv, -(inv**2), 2.0 * inv**3)


def arctan2(y: Jet, x: Jet) -> Jet:
    """atan2(y, x) [rad] as a jet: the imaginary part of log(x + i y).

    Smooth wherever (x, y) ≠ (0, 0) and off the branch cut (x < 0, y = 0), where the
    value jumps by 2π and the derivatives stay continuous.
    """
    return log(x + 1j * y).imag


def arcsin(x: Jet) -> Jet:
    """arcsin(x) [rad] as a jet, for |x| < 1."""
    v = x.value
    r = 1.0 / (1.0 - v * v)
    root = np.sqrt(r)
    return x.compose(np.arcsin(v), root, v * r * root, (1.0 + 2.0 * v * v) * r * r * root)
