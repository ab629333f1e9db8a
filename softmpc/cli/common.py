"""What the ``softmpc`` subcommands share: the parser, the common options, progress.

:func:`add_command_parser` adds a subcommand with the options every command takes
(``--arm FILE``, ``--debug``); :func:`add_simulation_options` the simulated time and plant
step; :func:`add_scenario_command` adds a subcommand that simulates one run (``run``,
``view``) with those and :func:`add_scenario_options` (the scenario, the controller, any
registered one, input limits and the integrator), and :func:`run_scenario_options` runs
what they name. :class:`Progress` is the progress bar on a terminal.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from softmpc.cli.options import add_controller_option
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import PAPER_ARM, SoftArm

if TYPE_CHECKING:
    from softmpc.sim.result import SimulationResult

__all__ = [
    "FAILED_EXIT",
    "PROG",
    "ArgumentParser",
    "Progress",
    "Subparsers",
    "UsageError",
    "add_command_parser",
    "add_hand_path_option",
    "add_scenario_command",
    "add_scenario_options",
    "add_simulation_options",
    "finite_float",
    "hand_path_option",
    "load_arm_option",
    "non_negative_float",
    "positive_float",
    "progress_wanted",
    "run_scenario_options",
    "scenario_hand",
]

PROG = "softmpc"
"""The command's name, at the start of its usage lines and one-line errors."""

FAILED_EXIT = 3
"""The exit code of a command that ran to its end while what it ran failed in part (a
sweep's points that failed; ``control``'s watchdog stopping the run has the same code)."""

Subparsers = Any  # argparse's _SubParsersAction is private; this is what add_parser is called on
"""The type of the object each command's ``add_parser`` registers its subcommand on."""


class UsageError(Exception):
    """A command-line usage error (raised by the parser instead of exiting)."""


class ArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are exceptions, so main() prints one line."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: error: {message}")


def _common_options() -> argparse.ArgumentParser:
    # default=SUPPRESS: a subcommand's option must not overwrite the same option given
    # before the subcommand (softmpc --debug info == softmpc info --debug).
    common = ArgumentParser(add_help=False)
    common.add_argument(
        "--arm",
        type=Path,
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="the arm as a TOML file (default: the paper's Table III arm)",
    )
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show the full traceback on errors",
    )
    return common


def add_command_parser(
    subparsers: Subparsers, name: str, help: str, description: str | None = None
) -> argparse.ArgumentParser:
    """Add a subcommand with the common options (``--arm FILE``, ``--debug``).

    Args:
        subparsers: what ``parser.add_subparsers()`` returned.
        name: the subcommand's name.
        help: one line for ``softmpc --help``.
        description: the subcommand's ``--help`` text (default: ``help``).

    Returns:
        The subcommand's parser, to add its own options to.
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=help,
        description=description or help,
        parents=[_common_options()],
    )
    return parser


def load_arm_option(args: argparse.Namespace) -> SoftArm:
    """The arm named by ``--arm FILE``, or the paper's arm when the option is absent."""
    path = getattr(args, "arm", None)
    if path is None:
        return PAPER_ARM
    from softmpc.io.arm_file import load_arm

    return load_arm(path)


def add_hand_path_option(parser: argparse.ArgumentParser) -> None:
    """``--hand-path DX,DY,DZ``: with ``--robot``, move the mount frame along a line."""
    parser.add_argument(
        "--hand-path",
        metavar="DX,DY,DZ",
        default=None,
        help="with --robot: move the mount frame along this straight line [m] (world "
        "frame) over 0.5-1.5 s (minimum jerk) while the arm tracks the scenario (default: "
        "hold it)",
    )


def hand_path_option(args: argparse.Namespace) -> list[float] | None:
    """The three numbers of ``--hand-path``, or None.

    Raises:
        InvalidParameterError: not three comma-separated finite numbers.
    """
    text = getattr(args, "hand_path", None)
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not np.isfinite(values).all():
        raise InvalidParameterError(
            f"--hand-path must be 3 comma-separated numbers [m], got {text!r}"
        )
    return values


def _real(text: str, accept: Callable[[float], bool], expected: str) -> float:
    """``text`` as a finite float that ``accept`` takes, else an ArgumentTypeError."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or not accept(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    return _real(text, lambda v: v > 0.0, "a finite number > 0")


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _real(text, lambda v: v >= 0.0, "a finite number >= 0")


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    return _real(text, lambda v: True, "a finite number")


def add_simulation_options(parser: argparse.ArgumentParser, t_final_help: str) -> None:
    """``--t-final S`` (default 3) and ``--physics-dt S`` (default: the arm's)."""
    parser.add_argument(
        "--t-final",
        type=positive_float,
        default=3.0,
        metavar="S",
        help=f"{t_final_help} (default: 3)",
    )
    parser.add_argument(
        "--physics-dt",
        type=positive_float,
        default=None,
        metavar="S",
        help="plant integration step [s], dividing the 1 ms control period (default: the "
        "integrator's own: exprb43's coarsest substep is the period, DP5's comes from the "
        "arm's stiffness; `softmpc info` shows it)",
    )


def add_scenario_options(parser: argparse.ArgumentParser, *, required: bool) -> None:
    """``--scenario``, ``--controller``, ``--tau-limit``, ``--integrator`` and the
    simulation options, for the commands that simulate one run.

    Args:
        parser: the subcommand's parser.
        required: ``--scenario`` and ``--controller`` are required (``run``), or default
            to ``ramp`` and ``mpc`` (``view``).
    """
    from softmpc.controllers import CONTROLLERS
    from softmpc.references import SCENARIOS
    from softmpc.sim.integrators import INTEGRATORS

    scenarios = ", ".join(
        f"{s.name} (eq. {s.equation})" if s.environment is None else f"{s.name} (contact)"
        for s in SCENARIOS.values()
    )
    needs_limits = ", ".join(e.name for e in CONTROLLERS.values() if "needs-limits" in e.tags)
    parser.add_argument(
        "--scenario",
        required=required,
        default=None if required else "ramp",
        choices=sorted(SCENARIOS),
        help=f"the reference: {scenarios}" + ("" if required else " (default: ramp)"),
    )
    add_controller_option(parser, required=required)
    parser.add_argument(
        "--tau-limit",
        type=positive_float,
        default=None,
        metavar="LIMIT",
        help="limit every input to |τ_i| <= LIMIT [N·m] (controllers without native limits are "
        f"clipped); required by {needs_limits} on an arm without an actuator; an arm with "
        "pressure chambers gives them the chambers' torque box (default: no limits)",
    )
    parser.add_argument(
        "--integrator",
        choices=list(INTEGRATORS),
        default=None,
        help="the plant integrator (default: softmpc.simulate's)",
    )
    parser.add_argument(
        "--scene",
        type=Path,
        default=None,
        metavar="FILE",
        help="obstacles and free objects from a TOML scene file ([[environment]] tables: plane, "
        "sphere, cylinder, box, object; docs/contact.md) the arm's body touches, in the arm's "
        "frame (with --robot: the robot's world, fixed shapes only; hold: its palm's world); "
        "with a contact scenario "
        "(press, push, wall, hold) they replace its own (default: the --arm file's "
        "[[environment]] tables, else the scenario's, none for ramp and sine)",
    )
    add_simulation_options(parser, "simulated time [s]")


def add_scenario_command(
    subparsers: Subparsers, name: str, help: str, *, required: bool
) -> argparse.ArgumentParser:
    """:func:`add_command_parser` with :func:`add_scenario_options`: a command that
    simulates one run, which :func:`run_scenario_options` runs.

    ``subparsers``, ``name`` and ``help`` are those of :func:`add_command_parser`,
    ``required`` that of :func:`add_scenario_options`; returns the subcommand's parser,
    to add its own options to.
    """
    parser = add_command_parser(subparsers, name, help=help)
    add_scenario_options(parser, required=required)
    return parser


def scenario_hand(scenario: str, arm: SoftArm) -> Any:
    """The fixed base carrying copies of ``arm`` that ``scenario`` drives (``hold``'s
    palm, :attr:`softmpc.references.Scenario.hand`), or None: the arm alone (an unknown
    name too, which :func:`run_scenario_options` refuses)."""
    from softmpc.references import SCENARIOS

    spec = SCENARIOS.get(scenario)
    return None if spec is None or spec.hand is None else spec.hand(arm)


def run_scenario_options(
    args: argparse.Namespace, arm: SoftArm, robot: Any = None
) -> SimulationResult:
    """Simulate the run the options of :func:`add_scenario_options` name.

    With ``robot`` (:func:`softmpc.cli.robot_options.hybrid_from_args`) the arm is carried
    by it: the controller drives the arm inside a
    :class:`~softmpc.controllers.hybrid.HybridController` (computed torque on the rigid
    joints) and the mount follows ``--hand-path``. The run's environment is ``--scene``'s,
    else the ``--arm`` file's ``[[environment]]`` tables, else the scenario's own.

    Returns:
        The :class:`~softmpc.SimulationResult`.

    Raises:
        InvalidParameterError: a controller that needs limits without ``--tau-limit`` on
            an arm without an actuator (an actuator's controller is given the chambers'
            torque box, :func:`softmpc.controllers.plant_controller`).
        SoftMPCError: from :func:`softmpc.studies.run.run_scenario` (or
            :func:`softmpc.studies.hybrid.run_robot`).
    """
    from softmpc.controllers import CONTROLLERS
    from softmpc.studies import run as single

    limit = args.tau_limit
    scene = getattr(args, "scene", None)
    environment = None
    if scene is None and getattr(args, "arm", None) is not None:
        from softmpc.io.arm_file import load_arm_environment
        from softmpc.references import SCENARIOS

        environment = load_arm_environment(args.arm) or None  # the arm file's [[environment]]
        spec = SCENARIOS.get(args.scenario)
        if environment is not None and (robot is not None or (spec and spec.hand)):
            where = "--robot's" if robot is not None else f"the {args.scenario} scenario's palm's"
            raise InvalidParameterError(
                f"{args.arm}: the arm file's [[environment]] is in the arm's own frame, and this "
                f"run's world is {where}: give its obstacles in that world with --scene"
            )
    if scene is not None:
        from softmpc.io.scene_file import load_scene

        environment = load_scene(scene)
        if not environment:
            raise InvalidParameterError(
                f"{scene}: the scene has no [[environment]] items; give one with obstacles or "
                "objects, or leave out --scene for free space"
            )
    ideal = arm.actuator is None
    if limit is None and ideal and "needs-limits" in CONTROLLERS[args.controller].tags:
        raise InvalidParameterError(
            f"--controller {args.controller} needs input limits: give --tau-limit LIMIT "
            "(|τ_i| <= LIMIT [N·m])"
        )
    if robot is not None:
        from softmpc.references import free_space_scenario
        from softmpc.studies.hybrid import run_robot

        return run_robot(
            robot,
            args.controller,
            free_space_scenario(args.scenario, "a run with --robot").planar_reference,
            displacement=hand_path_option(args),
            t_final=args.t_final,
            tau_min=None if limit is None else -limit,
            tau_max=limit,
            environment=environment,
        )
    return single.run_scenario(
        args.scenario,
        args.controller,
        arm=arm,
        t_final=args.t_final,
        physics_dt=args.physics_dt,
        integrator=args.integrator,
        tau_min=None if limit is None else -limit,
        tau_max=limit,
        environment=environment,
    )


def progress_wanted() -> bool:
    """True when both stdout and stderr are terminals (a progress bar is welcome)."""
    return sys.stderr.isatty() and sys.stdout.isatty()


class Progress:
    """A tqdm bar on a terminal, nothing otherwise; ``step(label)`` advances it."""

    def __init__(self, *, enabled: bool, total: int) -> None:
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="step", file=sys.stderr, leave=False)

    def step(self, label: str) -> None:
        """Advance the bar by one, showing ``label``."""
        if self._bar is not None:
            self._bar.set_description(label)
            self._bar.update(1)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.close()
