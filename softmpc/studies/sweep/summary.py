"""The study's summary: per controller, failures and the quantiles and worst case of each
metric (every metric of :data:`~softmpc.studies.sweep.point.SWEEP_METRICS` is an error or
an effort, so larger is worse)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from softmpc.studies.sweep.point import STATUS_FAILED, STATUS_OK
from softmpc.studies.sweep.table import columns

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study

__all__ = ["format_value", "summarize", "summary_markdown"]


def summarize(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Worst case and quantiles of each metric, per controller.

    The worst case is the largest value; it comes with the index and parameters of that
    point. Quantiles are over the successful points where the metric is defined;
    ``n_undefined`` counts the others (e.g. a settling time of a run that never settled,
    which is worse than any defined one).

    Returns:
        ``{"study", "n_points", "controllers": {name: {"n_ok", "n_failed", "failures":
        [first errors], "metrics": {metric: {"n_undefined", "min", "p50", "p90", "p95",
        "max", "mean", "worst_index", "worst_parameters"}}}}}``.
    """
    _, metric_names = columns(study, rows)
    summary: dict[str, Any] = {"study": study.name, "n_points": len(rows), "controllers": {}}
    for ctrl in study.controllers:
        mine = [r for r in rows if r["controller"] == ctrl]
        ok = [r for r in mine if r["status"] == STATUS_OK]
        failed = [r for r in mine if r["status"] == STATUS_FAILED]
        entry: dict[str, Any] = {
            "n_ok": len(ok),
            "n_failed": len(failed),
            "failures": [{"index": r["index"], "error": r["error"]} for r in failed[:5]],
            "metrics": {},
        }
        for m in metric_names:
            defined = [r for r in ok if r.get(m) is not None]
            vals = np.array([r[m] for r in defined], dtype=float)
            if vals.size == 0:
                continue
            worst = defined[int(np.argmax(vals))]
            entry["metrics"][m] = {
                "n_undefined": len(ok) - len(defined),
                "min": float(vals.min()),
                "p50": float(np.quantile(vals, 0.5)),
                "p90": float(np.quantile(vals, 0.9)),
                "p95": float(np.quantile(vals, 0.95)),
                "max": float(vals.max()),
                "mean": float(vals.mean()),
                "worst_index": int(worst["index"]),
                "worst_parameters": {n: worst[n] for n in study.parameter_names},
            }
        summary["controllers"][ctrl] = entry
    return summary


def format_value(value: object) -> str:
    """A parameter value for a table or a plot: 4 significant digits, or the name."""
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown: one table per controller."""
    lines = [f"# Sweep summary: {summary['study']}", "", f"{summary['n_points']} points.", ""]
    for ctrl, entry in summary["controllers"].items():
        lines += [f"## {ctrl}: {entry['n_ok']} ok, {entry['n_failed']} failed", ""]
        for f in entry["failures"]:
            lines.append(f"- point {f['index']} failed: {f['error']}")
        if entry["failures"]:
            lines.append("")
        if not entry["metrics"]:
            continue
        lines += [
            "| metric | min | median | p90 | p95 | worst | worst at | undefined |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m, s in entry["metrics"].items():
            where = ", ".join(f"{k}={format_value(v)}" for k, v in s["worst_parameters"].items())
            cells = " | ".join(f"{s[k]:.4g}" for k in ("min", "p50", "p90", "p95", "max"))
            lines.append(f"| {m} | {cells} | #{s['worst_index']} {where} | {s['n_undefined']} |")
        lines.append("")
    return "\n".join(lines)
