"""docs/figures/foxglove_layout.png: the shipped Foxglove layout drawn from a recorded stream.

The Foxglove app is not available offline, so this draws what the layout
(docs/foxglove/softmpc_layout.json) shows from the messages a headless WebSocket client
(softmpc.viz.foxglove_client) received from a FoxgloveViewer streaming the paper's MPC ramp
in real time: the panels where the layout puts them, the 3D panel's markers in its 2D view
of the x-y plane (the arm every 0.5 s, faded, and at the end), each plot's series resolved
from its message path, against the messages' log times.

    python scripts/tools/foxglove_figure.py [--out docs/figures/foxglove_layout.png]
"""

from __future__ import annotations

import argparse
import json
import re
import threading
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import softmpc
from softmpc.io.run_topics import messages, recording_from_result
from softmpc.studies.run import run_scenario
from softmpc.viz.foxglove import FoxgloveViewer
from softmpc.viz.foxglove_client import Stream, collect
from softmpc.viz.foxglove_layout import SHIPPED

ROOT = Path(__file__).resolve().parents[2]
_TOKEN = re.compile(r"(\w+)(?:\[(\d+)\])?")


def record(t_final: float) -> Stream:
    """The paper's MPC ramp streamed by a FoxgloveViewer, as a client received it."""
    arm = softmpc.PAPER_ARM
    result = run_scenario("ramp", "mpc", arm=arm, t_final=t_final)
    count = sum(1 for _ in messages(recording_from_result(result, arm), arm))
    with FoxgloveViewer(arm, port=0) as viewer:
        viewer.advertise(result)
        thread = threading.Thread(target=viewer.play, args=(result,), kwargs={"wait": 1})
        thread.start()
        stream = collect(viewer.url, count, timeout=4 * t_final + 30)
        thread.join()
    print(f"received {len(stream.messages)} of {count} messages on {len(stream.channels)} topics")
    return stream


def resolve(stream: Stream, path: str) -> tuple[list[float], list[float]]:
    """A plot path (``/topic.field[i].sub``) as (log times [s], values); none for a topic
    the stream does not have (a real-time run's latency in a simulated run)."""
    found = [t for t in stream.topics() if path.startswith(t + ".")]
    if not found:
        return [], []
    topic = max(found, key=len)
    times, values = [], []
    for stamp, message in stream.decoded(topic):
        value: Any = message
        for name, index in _TOKEN.findall(path[len(topic) + 1 :]):
            value = getattr(value, name)
            value = value[int(index)] if index else value
        times.append(stamp / 1e9)
        values.append(float(value))
    return times, values


def rectangles(node: Any, box: tuple[float, float, float, float]) -> dict[str, tuple]:
    """Panel id -> (left, bottom, width, height) in the figure, from the mosaic tree."""
    if isinstance(node, str):
        return {node: box}
    left, bottom, width, height = box
    share = node["splitPercentage"] / 100.0
    if node["direction"] == "row":
        first = (left, bottom, width * share, height)
        second = (left + width * share, bottom, width * (1 - share), height)
    else:  # column: first on top
        first = (left, bottom + height * (1 - share), width, height * share)
        second = (left, bottom, width, height * (1 - share))
    return rectangles(node["first"], first) | rectangles(node["second"], second)


def draw_scene(ax: Any, stream: Stream, config: dict[str, Any]) -> None:
    (topic,) = config["topics"]
    frames = stream.decoded(topic)
    end = frames[-1][0]
    shown = [f for f in frames if round(f[0] / 1e9 * 2) == f[0] / 1e9 * 2] + [frames[-1]]
    for stamp, update in shown:
        alpha = 1.0 if stamp == end else 0.25
        for marker in update.markers:
            xs = [p.x for p in marker.points]
            ys = [p.y for p in marker.points]
            rgba = (marker.color.r, marker.color.g, marker.color.b)
            if marker.type == 7:  # SPHERE_LIST: the segment boundaries
                ax.scatter(xs, ys, s=25, color=rgba, alpha=alpha, zorder=3)
            else:
                width = 2.0 if marker.ns == "reference" else 4.0
                ax.plot(xs, ys, color=rgba, lw=width, alpha=alpha * marker.color.a)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (frame world)")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{config.get('foxglovePanelTitle', '3D')}: every 0.5 s, and at the end",
                 fontsize=9)  # fmt: skip


def draw_plot(ax: Any, stream: Stream, config: dict[str, Any]) -> None:
    for series in config["paths"]:
        times, values = resolve(stream, series["value"])
        if not times:
            continue
        style = "--" if series.get("lineStyle") == "dashed" else "-"
        ax.plot(times, values, style, color=series["color"], lw=1.2, label=series["label"])
    ax.set_title(config.get("foxglovePanelTitle", "Plot"), fontsize=9)
    ax.legend(fontsize=6, loc="best", ncol=2)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs/figures/foxglove_layout.png")
    parser.add_argument("--t-final", type=float, default=3.0)
    args = parser.parse_args()
    document = json.loads((ROOT / SHIPPED).read_text(encoding="utf-8"))
    stream = record(args.t_final)
    fig = plt.figure(figsize=(12, 7.5))
    margin = (0.05, 0.06, 0.92, 0.86)
    for panel, (left, bottom, width, height) in rectangles(document["layout"], margin).items():
        ax = fig.add_axes((left + 0.04, bottom + 0.04, width - 0.07, height - 0.07))
        config = document["configById"][panel]
        (draw_scene if panel.startswith("3D") else draw_plot)(ax, stream, config)
    fig.suptitle(
        f"{SHIPPED} drawn from the stream a WebSocket client received from FoxgloveViewer\n"
        "(the paper's MPC ramp, 3 s in real time; matplotlib, not the Foxglove app)",
        fontsize=10,
    )
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
