"""Random spatial arms and states for the spatial tests (not a test file)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from spatial_lagrangian import SegmentParameters, SpatialReference, spatial_reference

from softmpc.model.arm import Segment, SoftArm


def spatial_segment(*args: object, **fields: object) -> Segment:
    """A spatial :class:`~softmpc.model.arm.Segment` (``spatial=True``) of these fields."""
    return Segment(*args, spatial=True, **fields)  # type: ignore[arg-type]


ELONGATION = ("none", "all", "mixed")
"""Which segments of a random arm elongate: none, all, or every other one (from the first)."""


def random_arm(
    rng: np.random.Generator, n: int, elongation: str = "none", *, inertia: bool = True
) -> SoftArm:
    """An arm of n random segments (anisotropic ones among them) under a random gravity."""
    segments = []
    for i in range(n):
        elongates = elongation == "all" or (elongation == "mixed" and i % 2 == 0)
        stiffness = float(rng.uniform(0.01, 0.1))
        segments.append(
            spatial_segment(
                length=float(rng.uniform(0.03, 0.12)),
                mass=float(rng.uniform(0.005, 0.05)),
                stiffness=stiffness,
                damping=float(rng.uniform(0.001, 0.01)),
                stiffness_y=stiffness * float(rng.uniform(0.5, 2.0)) if i % 2 else None,
                elongation=elongates,
                axial_stiffness=float(rng.uniform(0.5, 5.0)) if elongates else 0.0,
                axial_damping=float(rng.uniform(0.01, 0.1)) if elongates else 0.0,
                inertia=float(rng.uniform(1e-6, 1e-5)) if inertia else 0.0,
                axial_inertia=float(rng.uniform(1e-7, 1e-6)) if inertia else 0.0,
            )
        )
    direction = rng.normal(size=3)
    gravity = 9.81 * direction / np.linalg.norm(direction)
    return SoftArm(segments=tuple(segments), gravity=tuple(float(g) for g in gravity))


def bending(theta: float, phi: float) -> np.ndarray:
    """The bending vector of angle θ [rad] towards direction φ [rad]."""
    return theta * np.array([math.cos(phi), math.sin(phi)])


def random_state(
    rng: np.random.Generator, arm: SoftArm, theta_max: float = 2.5
) -> tuple[np.ndarray, np.ndarray]:
    """q with bending angles in [0, theta_max) in random directions and e in ±0.3, and q̇."""
    q, dq = [], []
    for seg in arm.segments:
        q.extend(bending(rng.uniform(0.0, theta_max), rng.uniform(-math.pi, math.pi)))
        dq.extend(rng.uniform(-3.0, 3.0, 2))
        if seg.elongation:
            q.append(rng.uniform(-0.3, 0.3))
            dq.append(rng.uniform(-1.0, 1.0))
    return np.array(q), np.array(dq)


def reference(arm: SoftArm, q: np.ndarray, dq: np.ndarray) -> SpatialReference:
    """The independent Lagrangian of tests/support/spatial_lagrangian.py for the arm."""
    segments = [
        SegmentParameters(s.length, s.mass, s.inertia, s.axial_inertia, s.elongation)
        for s in arm.segments
    ]
    return spatial_reference(q, dq, segments, arm.gravity)


def scales(arm: SoftArm, dq: np.ndarray) -> tuple[float, float, float]:
    """Natural sizes of M [kg·m²], C q̇ and g [N·m]: the total mass at the arm's full reach."""
    m, length = float(arm.masses.sum()), arm.total_length * 1.3  # e up to 0.3
    inertia = m * length**2 + sum(s.inertia + s.axial_inertia for s in arm.segments)
    weight = m * float(np.linalg.norm(arm.gravity))
    return inertia, inertia * (float(dq @ dq) + 1.0), weight * length


def jacobian_by_differences(
    f: Callable[[np.ndarray], np.ndarray], q: np.ndarray, step: float = 1e-6
) -> np.ndarray:
    """∂f/∂q by central differences, the derivative by q_k on the last axis.

    The default step [rad] gives truncation ~1e-12 and round-off ~1e-10 of f's size.
    """
    columns = []
    for k in range(q.shape[0]):
        shift = np.zeros_like(q)
        shift[k] = step
        columns.append((f(q + shift) - f(q - shift)) / (2 * step))
    return np.stack(columns, axis=-1)
