"""Reproduce the paper's simulation study (Sec. IV) through the public API.

The same as ``softmpc reproduce``: both references (ramp eq. (50), sine eq. (52)) with
both controllers (the analytic MPC of eq. (51) and the PID) on the paper's arm, 3 s each;
writes the paper's Figs. 4-11, metrics.json, metrics.md and the MPC replays to --out.

    python scripts/reproduce_paper.py --out results
    python scripts/reproduce_paper.py --out /tmp/quick --t-final 0.2 --no-replay
"""

from __future__ import annotations

import argparse
from pathlib import Path

from softmpc.studies.paper import T_FINAL, reproduce


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    parser.add_argument("--t-final", type=float, default=T_FINAL, help="seconds per scenario")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--no-replay", action="store_true", help="skip the HTML replays")
    args = parser.parse_args(argv)

    report = reproduce(args.out, t_final=args.t_final, force=args.force, replays=not args.no_replay)
    print(f"wrote {len(report.files)} files to {report.out} in {report.wall_time:.1f} s")
    for path in report.files:
        print(f"  {path}")
    for note in report.notes:
        print(f"note: {note}")
    print()
    print(report.markdown)


if __name__ == "__main__":
    main()
