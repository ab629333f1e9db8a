"""The Foxglove layout of softmpc's topics, built with foxglove-sdk's layout types.

:func:`layout` arranges, for an arm (or robot), a 3D panel of the scene
(``/softmpc/scene``, seen from above its x-y plane, where a planar arm bends) beside four
plots: each coordinate against its reference, the commands, the tip against its
reference's, and the controller's timing. :func:`layout_json` writes it as a layout file
for Foxglove's Layouts → Import from file...; ``docs/foxglove/softmpc_layout.json`` is the
paper arm's (:data:`SHIPPED`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from softmpc._atomic import staged_file
from softmpc.errors import MissingDependencyError
from softmpc.ident.data import input_columns
from softmpc.io import run_topics as topics
from softmpc.model.arm import SoftArm

try:
    import foxglove.layouts as fl
except ImportError as exc:
    raise MissingDependencyError(
        "the Foxglove layout needs the foxglove-sdk package: pip install 'softmpc[ros]'"
    ) from exc

__all__ = ["SHIPPED", "layout", "layout_json", "write_layout"]

SHIPPED = "docs/foxglove/softmpc_layout.json"
"""Where the repository keeps the layout of the paper's arm."""

_PANEL_TYPES = {"ThreeDee": "3D"}  # the app's panel type where the SDK's name differs
_COLORS = ("#ff7a00", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


def _series(path: str, label: str, color: int, dashed: bool = False) -> Any:
    return fl.PlotSeries(
        value=path,
        label=label,
        color=_COLORS[color % len(_COLORS)],
        enabled=True,
        timestamp_method="receiveTime",  # the log time, the sample's (module run_topics)
        line_style="dashed" if dashed else None,
    )


def _plot(title: str, series: list[Any]) -> Any:
    config = fl.PlotConfig(paths=series, show_legend=True, x_axis_val="timestamp")
    return fl.PlotPanel(title=title, config=config)


def layout(model: Any) -> Any:
    """The layout (a ``foxglove.layouts.Layout``) of ``model``'s topics (module docstring)."""
    names = topics.coordinate_names(model)
    arm = model if isinstance(model, SoftArm) else model.arms[0]
    prefix, inputs = input_columns(arm)
    n_command = len(names) if prefix == "tau" else inputs
    extent = float(sum(arm.lengths))
    coordinates = []
    for i, name in enumerate(names):
        coordinates.append(_series(f"{topics.JOINT_STATES}.position[{i}]", name, i))
        coordinates.append(
            _series(f"{topics.REFERENCE}.position[{i}]", f"{name} reference", i, dashed=True)
        )
    commands = [
        _series(f"{topics.COMMAND}.data[{j}]", f"{prefix}{j + 1}", j) for j in range(n_command)
    ]
    tip = []
    for j, axis in enumerate("xy"):
        tip.append(_series(f"{topics.TIP}.point.{axis}", f"tip {axis} [m]", j))
        tip.append(
            _series(f"{topics.TIP_REFERENCE}.point.{axis}", f"reference {axis}", j, dashed=True)
        )
    timing = [
        _series(topics.TIMING + name + ".data", f"{name} [s]", j)
        for j, name in enumerate(("controller_time", "latency", "jitter"))
    ]
    scene = fl.ThreeDeePanel(
        title="the arm (/softmpc/scene)",
        config=fl.ThreeDeeConfig(
            follow_tf=topics.WORLD,
            fixed_frame=topics.WORLD,
            camera_state=fl.ThreeDeeCameraState(
                perspective=False,  # 2D: looks down z at the x-y plane, where the arm bends
                distance=round(2.5 * extent, 3),
                target_offset=(0.0, round(0.6 * extent, 3), 0.0),
            ),
            topics={topics.SCENE: fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        ),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=_plot("coordinates [rad] (dashed: reference)", coordinates)),
            fl.SplitItem(content=_plot(f"command ({prefix})", commands)),
            fl.SplitItem(content=_plot("tip [m] (dashed: reference)", tip)),
            fl.SplitItem(content=_plot("timing [s]", timing)),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=1.0, content=scene), fl.SplitItem(content=plots)],
        )
    )


def layout_json(model: Any) -> str:
    """:func:`layout` as a layout file: the format Foxglove's "Export..." writes and "Import
    from file..." reads (``configById``, the panels' configurations by panel id, and
    ``layout``, the tree of splits), as indented JSON."""
    tree = json.loads(layout(model).to_json())
    panels: dict[str, Any] = {}
    document = {
        "configById": panels,
        "globalVariables": tree.get("variables") or {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": _mosaic(tree["content"], panels),
    }
    return json.dumps(document, indent=2) + "\n"


def _mosaic(node: dict[str, Any], panels: dict[str, Any]) -> Any:
    """A layout tree node as the app's mosaic: a panel id, or {first, second, direction,
    splitPercentage} (a split of k items becomes k - 1 nested halves)."""
    if node["type"] == "panel":
        kind = _PANEL_TYPES.get(node["panelType"], node["panelType"])
        panel_id = f"{kind}!softmpc{len(panels) + 1}"
        config = dict(node.get("config") or {})
        if node.get("title"):
            config["foxglovePanelTitle"] = node["title"]
        panels[panel_id] = config
        return panel_id
    items = [
        (_mosaic(item["content"], panels), float(item["proportion"])) for item in node["items"]
    ]

    def split(rest: list[tuple[Any, float]]) -> Any:
        if len(rest) == 1:
            return rest[0][0]
        total = sum(weight for _, weight in rest)
        return {
            "first": rest[0][0],
            "second": split(rest[1:]),
            "direction": node["direction"],
            "splitPercentage": round(100.0 * rest[0][1] / total, 3),
        }

    return split(items)


def write_layout(model: Any, path: str | os.PathLike[str], *, force: bool = True) -> Path:
    """Write :func:`layout_json` to ``path`` atomically; returns the path.

    Raises:
        OutputExistsError: the file exists and ``force`` is false.
    """
    target = Path(path)
    with staged_file(target, force=force) as tmp:
        tmp.write_text(layout_json(model), encoding="utf-8")
    return target
