"""The hybrid scenarios of docs/hybrid.md: a Panda carrying the paper's finger.

Runs the registry's hybrid study (the hand moves 0.3 m in 1 s while the finger tracks the
paper's ramp, eq. 50, for each finger controller with the hand moving and holding, and the
reach) as ``softmpc reproduce --hybrid`` alone would: writes the figures, metrics.json,
metrics.md and the replays into OUT and prints the study's Markdown; with --screenshot it
renders a frame of the carry's replay with headless Chromium. Run from the repository root:

    python scripts/tools/hybrid_study.py --out out/hybrid --figures docs/figures \
        --screenshot docs/figures/hybrid_replay.png
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from softmpc.studies import reproduce


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--t-final", type=float, default=3.0)
    parser.add_argument("--figures", type=Path, default=None, help="copy the PNGs here")
    parser.add_argument("--screenshot", type=Path, default=None)
    parser.add_argument("--screenshot-time", type=float, default=1.0)
    parser.add_argument("--meshes", default="visual")
    args = parser.parse_args()
    report = reproduce(
        args.out,
        t_final=args.t_final,
        force=True,
        studies=["hybrid"],
        options={"hybrid": {"meshes": args.meshes}},
    )
    print(f"ran in {report.wall_time:.1f} s; wrote {', '.join(str(f) for f in report.files)}")
    print()
    print(report.markdown)
    if args.figures is not None:
        for f in report.files:
            if f.suffix == ".png":
                shutil.copy(f, args.figures / f.name)
    if args.screenshot is not None:
        from PIL import Image

        from softmpc.viz.browser import browser_frames

        html = (args.out / "hybrid_carry.html").read_text(encoding="utf-8")
        frame = browser_frames(html, np.array([args.screenshot_time]), (900, 700))[0]
        Image.fromarray(frame).save(args.screenshot)
        print(f"wrote {args.screenshot}")


if __name__ == "__main__":
    main()
