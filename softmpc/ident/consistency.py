"""Whether a fit's residual is what the measurement noise alone would leave.

A fit's standard errors and intervals assume that the residual r = q_model − q_measured
is white measurement noise. Two checks test it against the data themselves:

- **Level.** The noise σ̂_i of each segment is estimated from the measured curvature
  alone: the third difference d_k = q_{k+3} − 3 q_{k+2} + 3 q_{k+1} − q_k cancels a motion
  that is smooth at the sampling rate (it leaves q''' Δt³) and has variance 20 σ² for
  white noise, so σ̂ = 1.4826 · median|d − median d| / √20 (the median absolute deviation:
  a step in the motion moves a few differences, not the estimate). The residual's RMS per
  segment is compared with it: above :data:`RATIO_LIMIT` σ̂ (and beyond the chance of a
  white residual, :data:`SIGNIFICANCE` standard deviations), the model does not explain the
  data.
- **Stationarity.** Each simulated stretch is cut into :data:`WINDOWS` windows; a window
  whose mean of (r_i / σ̂_i)² exceeds the same limit, and :data:`RATIO_LIMIT`² times that
  of the stretch's median window, is part of a region where the residual is concentrated,
  named as the start of the stretch, its end or a stretch in between, with the likely
  cause and the remedy of each.

Residuals below :data:`RESOLUTION` are immaterial whatever the noise (noise-free data).
A fit that fails either check says so (a ConsistencyWarning and a line in the report) and
flags its intervals as unreliable.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softmpc.ident.data import Record

__all__ = [
    "RATIO_LIMIT",
    "RESOLUTION",
    "SIGNIFICANCE",
    "WINDOWS",
    "Consistency",
    "Region",
    "check_consistency",
    "noise_level",
]

RATIO_LIMIT = 1.2
"""The residual's RMS may exceed the estimated noise by at most this factor."""

SIGNIFICANCE = 5.0
"""...and by more than this many standard deviations of a white residual's mean square
(for short records and windows the limit is this, above :data:`RATIO_LIMIT`)."""

WINDOWS = 20
"""Windows per simulated stretch for the stationarity check (each of >= 10 samples)."""

RESOLUTION = 1e-5
"""A residual RMS below this [rad] passes whatever the estimated noise (noise-free data:
the simulation's own error is far below it, any sensor's resolution far above)."""

_MAD = 1.482602218505602
"""1 / Φ⁻¹(3/4): the median absolute deviation times this estimates σ of a normal."""

_THIRD_DIFFERENCE_VARIANCE = 20.0
"""Var(q_{k+3} − 3 q_{k+2} + 3 q_{k+1} − q_k) / σ² for white noise: 1 + 9 + 9 + 1."""

_MAD_EFFICIENCY = 0.37
"""The median absolute deviation's efficiency for a normal (its variance is that of a
standard deviation from 0.37 N samples)."""


def noise_level(parts: Sequence[np.ndarray]) -> np.ndarray:
    """σ̂ per segment [rad] from the third differences of measured curvature (module
    docstring), pooled over ``parts`` (each (N_j, n), differenced within itself); 0 for
    a segment without four consecutive samples."""
    n = parts[0].shape[1]
    differences = [np.diff(q, 3, axis=0) for q in parts if q.shape[0] >= 4]
    if not differences:
        return np.zeros(n)
    d = np.vstack(differences)
    spread = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    result: np.ndarray = _MAD * spread / math.sqrt(_THIRD_DIFFERENCE_VARIANCE)
    return result


@dataclass(frozen=True)
class Region:
    """A stretch of samples where the residual is concentrated.

    Attributes:
        source: the record's file name.
        start: the region's first sample time [s].
        end: its last sample time [s].
        where: ``"start"`` of its simulated stretch (within the initial state's memory),
            ``"end"`` of its record, or ``"middle"``.
        rms: the residual's RMS there [rad].
        ratio: that RMS over the estimated noise.
        interval: whether the stretch is a shooting interval (else a whole record).
    """

    source: str
    start: float
    end: float
    where: str
    rms: float
    ratio: float
    interval: bool = False

    def describe(self) -> str:
        """``data.csv t = 0-0.35 s (RMS 26 mrad, 26x the noise)``."""
        return (
            f"{self.source} t = {self.start:.4g}-{self.end:.4g} s (RMS "
            f"{1e3 * self.rms:.3g} mrad, {self.ratio:.3g}x the noise)"
        )


@dataclass(frozen=True)
class Consistency:
    """The outcome of :func:`check_consistency`.

    Attributes:
        noise: the noise estimated from the data, per segment, shape (n,), [rad].
        rms: the residual's RMS per segment, shape (n,), [rad].
        limit: the largest ratio rms / noise accepted (for these sample counts).
        regions: where the residual is concentrated.
        notes: what failed, where, the likely cause and the remedy (empty: consistent).
    """

    noise: np.ndarray
    rms: np.ndarray
    limit: float
    regions: tuple[Region, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def ratio(self) -> float:
        """The largest ratio over the segments of the residual's RMS to the noise."""
        return float(np.max(self.rms / np.maximum(self.noise, RESOLUTION)))

    @property
    def reliable(self) -> bool:
        """Whether the residual is consistent with white noise: the intervals hold."""
        return not self.notes

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return {
            "reliable": self.reliable,
            "noise": self.noise.tolist(),
            "rms_residual": self.rms.tolist(),
            "ratio": self.ratio,
            "limit": self.limit,
            "regions": [
                {
                    "source": r.source,
                    "start": r.start,
                    "end": r.end,
                    "where": r.where,
                    "rms": r.rms,
                    "ratio": r.ratio,
                    "shooting_interval": r.interval,
                }
                for r in self.regions
            ],
            "notes": list(self.notes),
        }


def _limit(dof: int) -> float:
    """The largest accepted mean of (r/σ̂)² over ``dof`` residuals."""
    return max(RATIO_LIMIT**2, 1.0 + SIGNIFICANCE * math.sqrt(2.0 / max(dof, 1)))


def check_consistency(
    stretches: Sequence[Record],
    residuals: Sequence[np.ndarray],
    *,
    initial_state: str,
    memory: float,
    shooting: bool = False,
) -> Consistency:
    """Compare the residual of every stretch with the noise the data show.

    Args:
        stretches: the simulated stretches (their measured q gives the noise).
        residuals: r = q_model − q_measured of each, shape as its q, [rad].
        initial_state: how the stretches' initial states were set (for the remedy).
        memory: how long an initial state matters [s]
            (:func:`~softmpc.ident.initial_state.memory`): a region at the start of a
            stretch that ends within it is put down to the initial state.
        shooting: whether the stretches are shooting intervals.

    Returns:
        The :class:`Consistency` (its ``notes`` empty when the residual is consistent).
    """
    noise = noise_level([s.q for s in stretches])
    floor = np.maximum(noise, RESOLUTION)
    stacked = np.vstack(residuals)
    rms = np.sqrt(np.mean(stacked**2, axis=0))
    samples = stacked.shape[0]
    # the noise estimate's own spread (MAD efficiency) widens the limit for short records
    dof = int(samples / (1.0 + 1.0 / _MAD_EFFICIENCY))
    limit = math.sqrt(_limit(dof))
    regions: list[Region] = []
    calm = []  # the normalised squared residual outside the regions
    for s, (stretch, r) in enumerate(zip(stretches, residuals, strict=True)):
        z2 = np.sum((r / floor) ** 2, axis=1) / r.shape[1]
        high = _high_windows(z2, r.shape[1], np.sqrt(np.mean(r**2, axis=1)))
        last = s + 1 == len(stretches) or stretches[s + 1].source != stretch.source
        for run in high:
            a, b = run
            early = stretch.t[b - 1] - stretch.t[0] <= memory
            where = (
                "start" if a == 0 and early else "end" if b == z2.shape[0] and last else "middle"
            )
            part = r[a:b]
            regions.append(
                Region(
                    stretch.source,
                    float(stretch.t[a]),
                    float(stretch.t[b - 1]),
                    where,
                    float(np.sqrt(np.mean(part**2))),
                    float(np.sqrt(np.mean(z2[a:b]))),
                    shooting,
                )
            )
        keep = np.ones(z2.shape[0], bool)
        for a, b in high:
            keep[a:b] = False
        calm.append(z2[keep])
    notes = _region_notes(regions, initial_state, stretches, shooting)
    level = rms / floor
    rest = np.concatenate(calm)
    if np.any(level > limit) and (rest.size == 0 or math.sqrt(float(np.mean(rest))) > limit):
        i = int(np.argmax(level))
        notes.append(
            f"the residual's RMS ({1e3 * rms[i]:.3g} mrad on q{i + 1}) is {level[i]:.3g}x the "
            f"measurement noise estimated from the data ({1e3 * noise[i]:.3g} mrad, from the "
            "differences of the measured curvature), throughout the data: the fitted model "
            "does not explain them, so the standard errors and 95 % intervals are unreliable "
            "(too narrow). Likely cause: a model error (a parameter that is not fitted, e.g. "
            "a mass, an inertia or the actuator's lag; the wrong arm file; an input offset) "
            "or noise that is not white (a filtered sensor). Remedy: fit the missing "
            "parameters (--fit), check the arm file, look at the residual plot"
        )
    return Consistency(noise, rms, limit, tuple(regions), tuple(notes))


def _high_windows(z2: np.ndarray, n: int, rms: np.ndarray) -> list[tuple[int, int]]:
    """Runs [a, b) of consecutive windows whose mean of z² is beyond the limit and beyond
    :data:`RATIO_LIMIT`² times the typical (median) window's: a residual that is high
    everywhere is not concentrated anywhere."""
    size = max(10, math.ceil(z2.shape[0] / WINDOWS))
    edges = [*range(0, z2.shape[0], size), z2.shape[0]]
    if len(edges) > 2 and edges[-1] - edges[-2] < size // 2:  # no short last window
        edges.pop(-2)
    spans = list(itertools.pairwise(edges))
    levels = np.array([float(np.mean(z2[a:b])) for a, b in spans])
    typical = RATIO_LIMIT**2 * float(np.median(levels))
    flags = [
        level > max(_limit((b - a) * n), typical)
        and float(np.sqrt(np.mean(rms[a:b] ** 2))) > RESOLUTION
        for (a, b), level in zip(spans, levels, strict=True)
    ]
    runs: list[tuple[int, int]] = []
    for flagged, group in itertools.groupby(zip(spans, flags, strict=True), key=lambda f: f[1]):
        windows = [span for span, _ in group]
        if flagged:
            runs.append((windows[0][0], windows[-1][1]))
    return runs


def _region_notes(
    regions: list[Region], initial_state: str, stretches: Sequence[Record], shooting: bool
) -> list[str]:
    """One note for the regions at the start of their stretches (the initial state) and
    one for the others (an event, a drift or a model error that shows where the arm moves
    most), each with its likely cause and remedy."""
    notes = []
    unit = "shooting interval" if shooting else "record"
    of = len(stretches)
    starts = [r for r in regions if r.where == "start"]
    others = [r for r in regions if r.where != "start"]
    if starts:
        worst = max(starts, key=lambda r: r.ratio)
        place = f"the {unit}" if of == 1 else f"{len(starts)} of the {of} {unit}s"
        remedy = (
            "fit the initial state (--initial-state estimate, the default), or start the "
            "record at rest"
            if initial_state != "estimate"
            else "cut a bad first sample off or use a robust loss (--loss soft_l1); fit a "
            "missing lag or delay"
        )
        notes.append(
            f"the residual is concentrated at the start of {place} (the worst: "
            f"{worst.describe()}), within the initial state's memory: the standard errors "
            "and 95 % intervals are unreliable. Likely cause: the simulation's initial state "
            "does not match the data (a record that starts with a step or a fast motion"
            + (", which the estimate did not capture" if initial_state == "estimate" else "")
            + "; a bad first sample), or a fast transient the model lacks (an actuator lag "
            "or delay). Remedy: " + remedy
        )
    if others:
        worst = max(others, key=lambda r: r.ratio)
        places = "; ".join(
            f"{'at the end' if r.where == 'end' else 'in the middle'}: {r.describe()}"
            for r in sorted(others, key=lambda r: -r.ratio)[:3]
        )
        more = f" and {len(others) - 3} more" if len(others) > 3 else ""
        notes.append(
            f"the residual is concentrated in {len(others)} stretch(es) of the data "
            f"({places}{more}): the standard errors and 95 % intervals are unreliable. "
            "Likely cause: the model does not explain the data there: a model error that "
            "shows where the arm moves most (a parameter that is not fitted, e.g. a mass or "
            "the actuator's lag; the wrong arm file), a drift (an input offset; an unstable "
            "model) or an event the model lacks (a contact, a disturbance, an outlier burst). "
            "Remedy: fit the missing parameters (--fit) or the input offset and check the arm "
            "file; for an event, cut that stretch out or use a robust loss (--loss soft_l1)"
        )
    return notes
