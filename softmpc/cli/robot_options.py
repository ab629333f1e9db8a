"""The options that mount the arm on a rigid robot: ``--robot``, ``--mount``, ``--placement``.

Shared by the commands that build a :class:`~softmpc.model.hybrid.HybridRobot` (``softmpc
urdf`` and ``softmpc run``): ``--robot`` is an example-robot-data name or a URDF file,
``--mount`` a frame of it, ``--placement`` the finger's base in that frame as six numbers
``x y z roll pitch yaw`` [m, rad].
"""

from __future__ import annotations

import argparse
from typing import Any

from softmpc.cli.options import add_input_argument
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import SoftArm

__all__ = ["add_robot_options", "hybrid_from_args"]


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot``, ``--mount`` and ``--placement`` to a command's parser."""
    group = parser.add_argument_group("rigid robot carrying the arm")
    add_input_argument(
        group,
        "--robot",
        metavar="NAME|URDF",
        help="mount the arm on this robot: an example-robot-data name (panda, ur5, ...) or a "
        "URDF file",
    )
    group.add_argument("--mount", metavar="FRAME", help="the robot's frame the arm sits on")
    group.add_argument(
        "--placement",
        type=float,
        nargs=6,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="the arm's base in the mount frame [m, rad] (default: the frame itself; the "
        "arm extends along its +y and bends in its x-y plane)",
    )


def hybrid_from_args(args: argparse.Namespace, arm: SoftArm, *, backend: str = "auto") -> Any:
    """The HybridRobot the options describe, or None without ``--robot``.

    Raises:
        InvalidParameterError: ``--mount`` or ``--placement`` without ``--robot``, or
            ``--robot`` without ``--mount``.
    """
    if args.robot is None:
        if args.mount is not None or args.placement is not None:
            raise InvalidParameterError("--mount and --placement need --robot")
        return None
    if args.mount is None:
        raise InvalidParameterError(f"--robot {args.robot} needs --mount FRAME")
    from softmpc.model.hybrid import HybridRobot

    placement = None if args.placement is None else (args.placement[:3], args.placement[3:])
    return HybridRobot(args.robot, args.mount, arm, placement, backend=backend)
