"""``softmpc fit``: identify an arm's (and actuator's) parameters from measured data."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from softmpc.cli.common import (
    PROG,
    Progress,
    Subparsers,
    add_command_parser,
    load_arm_option,
    positive_float,
    progress_wanted,
)
from softmpc.cli.options import add_input_argument, add_output_option, non_negative_int
from softmpc.errors import InvalidParameterError
from softmpc.io import is_recording
from softmpc.model.arm import SoftArm

__all__ = ["add_parser", "run"]


def _bound(text: str) -> tuple[str, tuple[float, float]]:
    """argparse type: ``NAME=LOWER:UPPER``."""
    name, _, span = text.partition("=")
    lower, _, upper = span.partition(":")
    try:
        return name.strip(), (float(lower), float(upper))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=LOWER:UPPER (e.g. stiffness=0.01:1), got {text!r}"
        ) from None


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}")
    return value


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc fit`` and its options."""
    from softmpc.ident.fit import MAX_WALL_TIME
    from softmpc.ident.initial_state import INITIAL_STATES
    from softmpc.ident.parameters import PARAMETERS
    from softmpc.ident.problem import JACOBIANS

    parser = add_command_parser(
        subparsers,
        "fit",
        help="identify the arm's parameters from measured data (CSV or NPZ)",
        description="Output-error least squares: the measured input replayed into the arm "
        "given by --arm (the initial guess), its simulated curvature fitted to the measured "
        "one. docs/identification.md describes the data format and the method.",
    )
    add_input_argument(
        parser, "data", type=Path, nargs="+", metavar="DATA",
        help="CSV or NPZ files, MCAP files or ROS 2 bag folders",
    )  # fmt: skip
    parser.add_argument(
        "--joint-topic", metavar="TOPIC", default=None,
        help="in MCAP files and bags, the sensor_msgs/JointState topic (default: /joint_states, "
        "or the only JointState topic)",
    )  # fmt: skip
    parser.add_argument(
        "--input-topic", metavar="TOPIC", default=None,
        help="in MCAP files and bags, the input: a Float64MultiArray or the efforts of a "
        "JointState (default: /softmpc/command)",
    )  # fmt: skip
    parser.add_argument(
        "--fit",
        default="stiffness,damping,mass",
        metavar="NAMES",
        help=f"comma-separated parameters: {', '.join(PARAMETERS)}; NAME:shared for one "
        "factor on every segment (default: stiffness,damping,mass)",
    )
    add_input_argument(
        parser, "--validate", type=Path, nargs="+", metavar="FILE", help="held-out data files"
    )
    parser.add_argument(
        "--holdout",
        type=_fraction,
        default=0.3,
        metavar="F",
        help="without --validate, hold out the last F of every record (default: 0.3)",
    )
    parser.add_argument(
        "--bound",
        type=_bound,
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="bounds on a parameter's value (a factor for NAME:shared); repeatable",
    )
    parser.add_argument(
        "--shooting",
        type=positive_float,
        metavar="S",
        help="multiple shooting: restart the simulation every S seconds, each interval "
        "from its own initial state",
    )
    parser.add_argument(
        "--initial-state",
        choices=INITIAL_STATES,
        default="estimate",
        help="each simulated stretch's initial state: estimate (fitted with the parameters, "
        "the default), rest (at rest at the first samples) or data (from the first samples)",
    )
    parser.add_argument(
        "--jacobian",
        choices=JACOBIANS,
        default="sensitivity",
        help="sensitivity (the rollout's forward sensitivities, the default) or fd "
        "(finite differences of the simulation)",
    )
    parser.add_argument(
        "--loss",
        default="linear",
        choices=("linear", "soft_l1", "huber", "cauchy", "arctan"),
        help="least-squares loss; soft_l1/huber/cauchy are robust to outliers (default: linear)",
    )
    parser.add_argument("--starts", type=int, default=1, metavar="K", help="multi-start count")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the random starts"
    )
    parser.add_argument(
        "--workers", type=int, default=1, metavar="P", help="processes for the Jacobian"
    )
    parser.add_argument(
        "--max-evaluations", type=int, default=60, metavar="K", help="per start (default: 60)"
    )
    parser.add_argument(
        "--max-wall-time",
        type=positive_float,
        default=MAX_WALL_TIME,
        metavar="S",
        help=f"the fit's wall-time budget [s] (default: {MAX_WALL_TIME:g})",
    )
    add_output_option(parser, "--out", kind="folder", help="write the fit's files here")
    return parser


def run(args: argparse.Namespace) -> int:
    """Fit, print the parameter table, and write ``--out``."""
    from softmpc.ident.fit import fit
    from softmpc.ident.report import report_markdown, write_fit

    arm = load_arm_option(args)
    inputs = [*args.data, *(args.validate or [])]
    out = args.out
    names = [name.strip() for name in args.fit.split(",") if name.strip()]
    if not names:
        raise InvalidParameterError(f"--fit must name at least one parameter, got {args.fit!r}")
    topics = args.joint_topic is not None or args.input_topic is not None
    if topics and not any(map(is_recording, [*args.data, *(args.validate or [])])):
        raise InvalidParameterError(
            "--joint-topic and --input-topic apply to MCAP files and ROS 2 bag folders; none "
            "was given"
        )
    measured = _recordings(args.data, args, arm)
    held_out = _recordings(args.validate, args, arm)
    with Progress(enabled=progress_wanted(), total=args.max_evaluations * args.starts) as bar:
        result = fit(
            measured,
            arm,
            names,
            bounds=dict(args.bound),
            validation=held_out or args.holdout,
            shooting=args.shooting,
            initial_state=args.initial_state,
            jacobian=args.jacobian,
            loss=args.loss,
            starts=args.starts,
            seed=args.seed,
            workers=args.workers,
            max_evaluations=args.max_evaluations,
            max_wall_time=args.max_wall_time,
            progress=bar.step,
        )
    command = " ".join([PROG, *map(shlex.quote, sys.argv[1:])]) if sys.argv else PROG
    data = [p.name for p in inputs]
    text = report_markdown(result, data)
    print(text.split("## Correlation")[0].rstrip())
    if out is not None:
        files = write_fit(result, out, data=data, command=command, force=args.force)
        print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _recordings(paths: list[Path] | None, args: argparse.Namespace, arm: SoftArm) -> list[object]:
    """The data files as ``fit`` takes them: MCAP files and bag folders read with the topic
    options (:func:`softmpc.io.ros_record.read_record`), other files as paths."""
    out: list[object] = []
    for path in paths or []:
        if is_recording(path):
            from softmpc.io.ros_record import read_record

            out.append(
                read_record(path, arm, joint_topic=args.joint_topic, input_topic=args.input_topic)
            )
        else:
            out.append(str(path))
    return out
