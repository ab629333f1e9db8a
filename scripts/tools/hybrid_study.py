"""The hybrid scenarios of docs/hybrid.md: a Panda carrying the paper's finger.

Runs the carry scenario (the hand moves 0.3 m in 1 s while the finger tracks the paper's
ramp, eq. 50) for each finger controller with the hand moving and holding, and the reach
scenario; writes the figures, metrics.json and the replays into OUT, prints the metrics
as markdown tables, and (with --screenshot) renders a replay frame with headless Chromium.
Run from the repository root:

    python scripts/tools/hybrid_study.py --out out/hybrid --figures docs/figures \
        --screenshot docs/figures/hybrid_replay.png
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np

from softmpc.studies.hybrid_report import run_study, write_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--t-final", type=float, default=3.0)
    parser.add_argument("--figures", type=Path, default=None, help="copy the PNGs here")
    parser.add_argument("--screenshot", type=Path, default=None)
    parser.add_argument("--screenshot-time", type=float, default=1.0)
    parser.add_argument("--meshes", default="visual")
    args = parser.parse_args()
    start = time.perf_counter()
    study = run_study(t_final=args.t_final)
    elapsed = time.perf_counter() - start
    files = write_study(study, args.out, meshes=args.meshes, force=True)
    metrics = study.metrics()
    print(f"ran in {elapsed:.1f} s; wrote {', '.join(str(f) for f in files)}")
    print("\n| finger controller | RMS holding [rad] | RMS moving [rad] | max moving [rad] |")
    print("|---|---|---|---|")
    for name, runs in metrics["carry"].items():
        hold, move = runs["holding"], runs["moving"]
        print(
            f"| {name} | {hold['finger_curvature_rms_rad']:.3g} | "
            f"{move['finger_curvature_rms_rad']:.3g} | {move['finger_curvature_max_rad']:.3g} |"
        )
    print("\nreach:", json.dumps(metrics["reach"]))
    if args.figures is not None:
        for f in files:
            if f.suffix == ".png":
                shutil.copy(f, args.figures / f.name)
    if args.screenshot is not None:
        from PIL import Image

        from softmpc.viz.browser import browser_frames

        html = (args.out / "carry.html").read_text(encoding="utf-8")
        frame = browser_frames(html, np.array([args.screenshot_time]), (900, 700))[0]
        Image.fromarray(frame).save(args.screenshot)
        print(f"wrote {args.screenshot}")


if __name__ == "__main__":
    main()
