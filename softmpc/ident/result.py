"""What :func:`softmpc.fit` returns: the fitted arm, its uncertainty and its curves."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softmpc.ident.consistency import Consistency
from softmpc.model.arm import SoftArm

__all__ = ["Curve", "FitResult", "ModelComparison"]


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


@dataclass(frozen=True)
class ModelComparison:
    """A viscoelastic fit against the elastic one on the same training data.

    Each model's Bayesian information criterion is BIC = m ln(Σ r² / m) + k ln m, with m
    the residuals and k its unknowns (parameters and estimated initial-state values); the
    model of the lower BIC is preferred (a difference above 10 is strong evidence).

    Attributes:
        rms: ``{"viscoelastic": ..., "elastic": ...}`` training RMS residual [rad].
        nrmse: the same, each model's validation NRMSE per segment (training when
            nothing is held out).
        unknowns: each model's k.
        bic: each model's BIC.
        elastic_values: the elastic fit's values (label -> value).
        elastic_arm: the elastic fit's arm.
    """

    rms: dict[str, float]
    nrmse: dict[str, list[float]]
    unknowns: dict[str, int]
    bic: dict[str, float]
    elastic_values: dict[str, float]
    elastic_arm: SoftArm

    @property
    def preferred(self) -> str:
        """``"viscoelastic"`` or ``"elastic"``: the model of the lower BIC."""
        return "viscoelastic" if self.bic["viscoelastic"] < self.bic["elastic"] else "elastic"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (the arm left out)."""
        return {
            "rms_residual": self.rms,
            "nrmse": self.nrmse,
            "unknowns": self.unknowns,
            "bic": self.bic,
            "preferred": self.preferred,
            "elastic_values": self.elastic_values,
        }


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
        residual_count: m, the number of training residuals.
        unknowns: the number of unknowns (parameters and estimated initial-state values).
        comparison: for a fit of ``relaxation``, the same fit without it on the elastic
            arm (:class:`ModelComparison`); None otherwise.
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
    residual_count: int = 0
    unknowns: int = 0
    comparison: ModelComparison | None = None

    @property
    def bic(self) -> float:
        """The Bayesian information criterion m ln(Σ r² / m) + k ln m of the training fit
        (:class:`ModelComparison`)."""
        m = self.residual_count
        return m * math.log(max(self.rms_residual, 1e-300) ** 2) + self.unknowns * math.log(m)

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
            "comparison": None if self.comparison is None else self.comparison.to_dict(),
        }
