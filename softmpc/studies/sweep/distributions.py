"""The distributions Monte Carlo parameters are drawn from (:data:`DISTRIBUTIONS`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from softmpc._validation import as_real, unknown_name
from softmpc.errors import ConfigError, SoftMPCError

__all__ = ["DISTRIBUTIONS", "Distribution"]


def _draw_truncnormal(rng: np.random.Generator, p: Mapping[str, float]) -> float:
    # Rejection sampling: deterministic given the generator, and exact.
    for _ in range(10_000):
        x = rng.normal(p["mean"], p["std"])
        if p["low"] <= x <= p["high"]:
            return float(x)
    raise ConfigError(
        f"truncnormal(mean={p['mean']}, std={p['std']}, low={p['low']}, high={p['high']}) "
        "rejected 10000 draws; widen [low, high]"
    )


DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], Callable[[np.random.Generator, Any], float]]] = {
    "uniform": (("low", "high"), lambda rng, p: float(rng.uniform(p["low"], p["high"]))),
    "loguniform": (
        ("low", "high"),
        lambda rng, p: float(np.exp(rng.uniform(np.log(p["low"]), np.log(p["high"])))),
    ),
    "normal": (("mean", "std"), lambda rng, p: float(rng.normal(p["mean"], p["std"]))),
    "lognormal": (("mean", "sigma"), lambda rng, p: float(rng.lognormal(p["mean"], p["sigma"]))),
    "truncnormal": (("mean", "std", "low", "high"), _draw_truncnormal),
}
"""Distribution name -> (parameter names, draw function). ``lognormal`` takes the mean and
sigma of the underlying normal (numpy's convention): the median is exp(mean)."""


@dataclass(frozen=True)
class Distribution:
    """A distribution a Monte Carlo parameter is drawn from.

    Attributes:
        kind: a key of :data:`DISTRIBUTIONS`.
        params: its parameters by name (``{"low": 0.7, "high": 1.3}``).
    """

    kind: str
    params: Mapping[str, float]

    def __post_init__(self) -> None:
        if self.kind not in DISTRIBUTIONS:
            raise ConfigError(unknown_name("distribution", self.kind, DISTRIBUTIONS))
        names, _ = DISTRIBUTIONS[self.kind]
        given = set(self.params)
        if given != set(names):
            raise ConfigError(
                f"{self.kind} takes parameters {', '.join(names)}, got {', '.join(sorted(given))}"
            )
        try:
            p = {k: as_real(v, f"{self.kind} {k}") for k, v in self.params.items()}
        except SoftMPCError as exc:
            raise ConfigError(str(exc)) from exc
        if ("std" in p and p["std"] < 0) or ("sigma" in p and p["sigma"] < 0):
            raise ConfigError(f"{self.kind} spread must be >= 0, got {p}")
        if "low" in p and not p["low"] < p["high"]:
            raise ConfigError(f"{self.kind} needs low < high, got low={p['low']}, high={p['high']}")
        if "low" in p and not math.isfinite(p["high"] - p["low"]):
            raise ConfigError(
                f"{self.kind} needs a finite width high - low, got low={p['low']}, high={p['high']}"
            )
        if self.kind == "loguniform" and p["low"] <= 0:
            raise ConfigError(f"loguniform needs low > 0, got low={p['low']}")
        object.__setattr__(self, "params", p)

    def draw(self, rng: np.random.Generator) -> float:
        """One draw from ``rng``."""
        return DISTRIBUTIONS[self.kind][1](rng, self.params)

    def describe(self) -> str:
        """``uniform(low=0.7, high=1.3)``."""
        args = ", ".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"{self.kind}({args})"
