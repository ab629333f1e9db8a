"""What :func:`softmpc.fit` returns: the fitted arm, its uncertainty and its curves."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softmpc.ident.consistency import Consistency
from softmpc.model.arm import SoftArm

__all__ = ["Curve", "FitResult"]


@dataclass(frozen=True)
class Curve:
    """A record and the fitted model's simulation of it, for figures.

    Attributes:
        source: the record's file name.
        t: sample times, shape (N,), [s].
        q_measured: measured curvature, shape (N, n), [rad].
        q_model: the fitted model's curvature, shape (N, n), [rad] (NaN if it diverged).
        split: samples before this index trained the fit, the rest validated it.
    """

    source: str
    t: np.ndarray
    q_measured: np.ndarray
    q_model: np.ndarray
    split: int


@dataclass
class FitResult:
    """The outcome of :func:`fit`.

    Attributes:
        arm: the fitted arm (its actuator's delay rounded to whole sample periods).
        values: label -> fitted value (``stiffness1``, ``mass:shared`` a factor, ``delay``).
        stderr: label -> standard error of the value (same unit; inf: not determined).
        intervals: label -> 95 % confidence interval (lower, upper).
        initial: label -> value at the start (the initial arm).
        units: label -> unit of the value.
        labels: the parameters in order (rows and columns of ``correlation``).
        correlation: correlation matrix of the estimates, shape (p, p) (NaN for a
            parameter the data do not determine).
        nrmse: ``{"training": (n,), "validation": (n,)}``: RMSE of the curvature per
            segment over the standard deviation of the measured curvature (validation
            absent without held-out data).
        cost: the final cost ½ Σ ρ(r²) [rad²].
        rms_residual: root mean square training residual [rad].
        evaluations: residual evaluations (each one simulation per stretch).
        jacobians: Jacobian evaluations (each p more, and one simulation of its stretch
            per initial-state value).
        elapsed: wall time of the fit [s].
        message: the optimiser's termination message.
        starts: the final cost of every start.
        warnings: identifiability and consistency warnings (also issued as
            IdentifiabilityWarning and ConsistencyWarning).
        curves: the records with the fitted model's simulation of them.
        offset: the fitted input offset, shape (m,) (zeros when not fitted).
        initial_state: how the stretches' initial states were set (``"estimate"``,
            ``"rest"``, ``"data"``).
        initial_states: per training stretch: its source, first time [s], q0 [rad],
            q̇0 [rad/s] and z0, and whether they were estimated.
        consistency: the residual against the noise the data show; when it is not
            ``reliable`` the standard errors and intervals are not to be trusted.
    """

    arm: SoftArm
    values: dict[str, float]
    stderr: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    initial: dict[str, float]
    units: dict[str, str]
    labels: list[str]
    correlation: np.ndarray
    nrmse: dict[str, np.ndarray]
    cost: float
    rms_residual: float
    evaluations: int
    jacobians: int
    elapsed: float
    message: str
    starts: list[float]
    warnings: list[str] = field(default_factory=list)
    curves: list[Curve] = field(default_factory=list, repr=False)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    initial_state: str = "estimate"
    initial_states: list[dict[str, Any]] = field(default_factory=list, repr=False)
    consistency: Consistency | None = None

    @property
    def reliable(self) -> bool:
        """Whether the residual is consistent with the noise, so the intervals hold."""
        return self.consistency is None or self.consistency.reliable

    def to_dict(self) -> dict[str, Any]:
        """Everything but the arm and the curves, as JSON-ready Python values."""
        return {
            "parameters": {
                label: {
                    "value": self.values[label],
                    "stderr": self.stderr[label],
                    "ci95": list(self.intervals[label]),
                    "ci95_reliable": self.reliable,
                    "initial": self.initial[label],
                    "unit": self.units[label],
                }
                for label in self.labels
            },
            "correlation": {"labels": self.labels, "matrix": self.correlation.tolist()},
            "nrmse": {k: v.tolist() for k, v in self.nrmse.items()},
            "cost": self.cost,
            "rms_residual": self.rms_residual,
            "reliable": self.reliable,
            "consistency": None if self.consistency is None else self.consistency.to_dict(),
            "evaluations": self.evaluations,
            "jacobians": self.jacobians,
            "time": self.elapsed,
            "message": self.message,
            "starts": self.starts,
            "warnings": self.warnings,
            "offset": self.offset.tolist(),
            "initial_state": {"mode": self.initial_state, "stretches": self.initial_states},
        }
