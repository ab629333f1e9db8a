"""The study's figures: a heatmap over a 2-D grid, histograms of a Monte Carlo study.

Matplotlib is imported by the function that draws (a figure is never needed to run a
study); both return a :class:`matplotlib.figure.Figure` without pyplot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc._validation import unknown_name
from softmpc.errors import ConfigError
from softmpc.studies.sweep.parameters import ParameterValue
from softmpc.studies.sweep.point import STATUS_OK
from softmpc.studies.sweep.summary import format_value
from softmpc.studies.sweep.table import columns

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from softmpc.studies.sweep.study import Study

__all__ = ["DEFAULT_HEATMAP_METRIC", "heatmap_metric", "plot_distributions", "plot_heatmap"]

DEFAULT_HEATMAP_METRIC = "curvature_error_rms_rad"
"""The heatmap's metric when the study names none (and the table has it)."""


def _figure(**kwargs: Any) -> Figure:
    from matplotlib.figure import Figure  # matplotlib only when drawing

    return Figure(layout="constrained", **kwargs)


def heatmap_metric(study: Study, rows: Sequence[Mapping[str, Any]]) -> str | None:
    """The metric the heatmap shows: the study's, else the default, else the first one.

    Raises:
        ConfigError: the study names a metric the table does not have.
    """
    _, metrics = columns(study, rows)
    if study.heatmap_metric is not None:
        if study.heatmap_metric not in metrics and metrics:
            raise ConfigError(
                f"output.heatmap_metric: {unknown_name('metric', study.heatmap_metric, metrics)}"
            )
        return study.heatmap_metric
    if DEFAULT_HEATMAP_METRIC in metrics:
        return DEFAULT_HEATMAP_METRIC
    return metrics[0] if metrics else None


def plot_heatmap(study: Study, rows: Sequence[Mapping[str, Any]], metric: str) -> Figure:
    """Heatmap of ``metric`` over a 2-D grid, one panel per controller, shared colour scale.

    With Monte Carlo samples per cell, a cell shows the worst (largest) value over its
    samples. Cells without a value (failed, or the metric undefined) are grey; failed
    points are marked with a red "x". An axis of names (``sim.integrator``) is drawn at
    evenly spaced positions labelled with the names.

    Raises:
        ConfigError: the study's grid is not 2-D.
    """
    if len(study.grid) != 2:
        raise ConfigError(f"a heatmap needs a 2-D grid, the study has {len(study.grid)} axes")
    (xname, xs), (yname, ys) = study.grid
    panels = {}
    for ctrl in study.controllers:
        z = np.full((len(ys), len(xs)), -np.inf)
        failed = np.zeros_like(z, dtype=bool)
        for r in rows:
            if r["controller"] != ctrl:
                continue
            i, j = ys.index(r[yname]), xs.index(r[xname])
            if r["status"] == STATUS_OK and r.get(metric) is not None:
                z[i, j] = max(z[i, j], r[metric])
            else:
                failed[i, j] = True
        z[np.isinf(z)] = np.nan  # cells with no successful run: drawn as missing, flagged below
        panels[ctrl] = (np.ma.masked_invalid(z), failed)
    finite = [p[0].compressed() for p in panels.values() if p[0].count()]
    vmin, vmax = (min(a.min() for a in finite), max(a.max() for a in finite)) if finite else (0, 1)
    fig = _figure(figsize=(4.2 * len(panels) + 1.0, 3.8))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    x, y = _positions(xs), _positions(ys)
    mesh = None
    for ax, (ctrl, (z, failed)) in zip(axes, panels.items(), strict=True):
        ax.set_facecolor("0.85")
        mesh = ax.pcolormesh(_edges(x), _edges(y), z, vmin=vmin, vmax=vmax, cmap="viridis")
        for i, j in zip(*np.nonzero(failed), strict=True):
            ax.plot(x[j], y[i], "x", color="red", markersize=8)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if not np.ma.is_masked(z[i, j]):
                    ax.text(
                        x[j],
                        y[i],
                        f"{z[i, j]:.3g}",
                        ha="center",
                        va="center",
                        fontsize=6,
                        color="w" if z[i, j] < (vmin + vmax) / 2 else "k",
                    )
        ax.set_xticks(x, [format_value(v) for v in xs])
        ax.set_yticks(y, [format_value(v) for v in ys])
        ax.set_title(ctrl)
        ax.set_xlabel(xname)
        ax.set_ylabel(yname)
    if mesh is not None:
        suffix = " (worst over samples)" if study.samples else ""
        fig.colorbar(mesh, ax=list(axes), label=metric + suffix)
    fig.suptitle(f"{study.name}: {metric}")
    return fig


def _positions(values: Sequence[ParameterValue]) -> np.ndarray:
    """Where an axis's values are drawn: at the numbers, or 0, 1, ... for names."""
    if any(isinstance(v, str) for v in values):
        return np.arange(len(values), dtype=float)
    return np.asarray(values, dtype=float)


def _edges(centres: np.ndarray) -> np.ndarray:
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def plot_distributions(study: Study, rows: Sequence[Mapping[str, Any]]) -> Figure:
    """Histograms of every metric, the controllers overlaid (points where it is defined)."""
    _, metrics = columns(study, rows)
    ncols = min(3, max(len(metrics), 1))
    nrows = max(1, math.ceil(len(metrics) / ncols))
    fig = _figure(figsize=(4.0 * ncols, 3.0 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, m in zip(axes, metrics, strict=False):
        per_ctrl = {
            ctrl: [r[m] for r in rows if r["controller"] == ctrl and r.get(m) is not None]
            for ctrl in study.controllers
        }
        bins = _bins([v for vals in per_ctrl.values() for v in vals])
        for ctrl, vals in per_ctrl.items():
            if vals:
                ax.hist(vals, bins=bins, alpha=0.6, label=f"{ctrl} (n={len(vals)})")
        if bins.size > 1 and bins[0] > 0 and bins[-1] / bins[0] > 100:
            ax.set_xscale("log")
        ax.set_xlabel(m)
        ax.set_ylabel("points")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "undefined at every point", ha="center", transform=ax.transAxes)
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    fig.suptitle(f"{study.name}: distributions over {max(study.samples, 1)} samples")
    return fig


def _bins(values: Sequence[float], n: int = 30) -> np.ndarray:
    """Bin edges shared by every controller: logarithmic when the positive values span
    more than two decades (heavy tails, e.g. a few unstable plants), linear otherwise."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return np.array([0.0, 1.0])
    lo, hi = float(v.min()), float(v.max())
    if lo > 0 and hi / lo > 100:
        return np.geomspace(lo, hi, n + 1)
    if hi == lo:
        half = 0.01 * abs(lo) or 0.5
        return np.array([lo - half, lo + half])
    return np.linspace(lo, hi, n + 1)
