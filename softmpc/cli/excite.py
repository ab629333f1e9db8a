"""``softmpc excite``: data for identification from a controlled run on a rich reference."""

from __future__ import annotations

import argparse

from softmpc.cli.common import (
    Subparsers,
    add_command_parser,
    finite_float,
    load_arm_option,
    non_negative_float,
    positive_float,
)
from softmpc.cli.options import add_controller_option, add_output_option, non_negative_int
from softmpc.errors import InvalidParameterError

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add ``softmpc excite`` and its options."""
    from softmpc.ident.excite import SIGNALS

    parser = add_command_parser(
        subparsers,
        "excite",
        help="generate identification data: a controlled run on a chirp, multisine or steps",
    )
    parser.add_argument("--signal", choices=SIGNALS, default="steps", help="(default: steps)")
    parser.add_argument(
        "--t-final", type=positive_float, default=10.0, metavar="S", help="duration [s] (10)"
    )
    parser.add_argument(
        "--noise",
        type=non_negative_float,
        default=1e-3,
        metavar="RAD",
        help="σ of the noise on q [rad]",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the noise and the steps"
    )
    add_controller_option(parser)
    parser.add_argument(
        "--amplitude", type=positive_float, default=0.25, metavar="RAD", help="(0.25)"
    )
    parser.add_argument("--offset", type=finite_float, default=0.2, metavar="RAD", help="(0.2)")
    parser.add_argument("--f-min", type=positive_float, default=0.1, metavar="HZ", help="(0.1)")
    parser.add_argument("--f-max", type=positive_float, default=4.0, metavar="HZ", help="(4)")
    parser.add_argument(
        "--fade-in",
        type=non_negative_float,
        default=1.0,
        metavar="S",
        help="the reference fades in from rest over S seconds; 0: it starts with a step (1)",
    )
    add_output_option(parser, "--out", kind="file", required=True, help=".csv or .npz")
    return parser


def run(args: argparse.Namespace) -> int:
    """Simulate and write the CSV (or NPZ)."""
    from softmpc.ident.excite import excite

    arm = load_arm_option(args)
    suffix = args.out.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise InvalidParameterError(f"--out must end in .csv or .npz, got {args.out}")
    result = excite(
        arm,
        args.signal,
        args.t_final,
        noise=args.noise,
        seed=args.seed,
        controller=args.controller,
        amplitude=args.amplitude,
        offset=args.offset,
        f_min=args.f_min,
        f_max=args.f_max,
        fade_in=args.fade_in,
    )
    path = result.save_csv(args.out) if suffix == ".csv" else result.save_npz(args.out)
    print(f"wrote {path} ({result.t.shape[0]} samples, {args.signal}, σ = {args.noise:g} rad)")
    return 0
