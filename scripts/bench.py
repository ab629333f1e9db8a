"""The performance benchmark of issue 7 through the public API (same as ``softmpc bench``).

    python scripts/bench.py                    # full bench (under a minute), table on stdout
    python scripts/bench.py --quick --json bench.json

Measures, in one run, the bare Pinocchio calls of one dynamics evaluation, CurvatureDynamics
for 2, 4 and 8 segments, one AnalyticMPC and one PID step (median and p99), the paper's 3 s
MPC ramp as a real-time factor with its tip distance to a 4x finer physics step, and a
lambdified SymPy closed form of the same arm; then prints each target met or missed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from softmpc.bench.runner import format_table, run_benchmarks, settings_for, write_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurements (noisier)")
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per figure")
    parser.add_argument("--sweep", action="store_true", help="also measure sweep throughput")
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    args = parser.parse_args()
    settings = settings_for(quick=args.quick, repeats=args.repeats, sweep=args.sweep)
    results = run_benchmarks(settings, progress=lambda name: print(f"# {name}", file=sys.stderr))
    print(format_table(results))
    if args.json is not None:
        print(f"wrote {write_json(results, args.json)}")


if __name__ == "__main__":
    main()
