"""The one study registry: every study by name, with tags; ``softmpc reproduce`` iterates it.

A study is one folder of :mod:`softmpc.studies` (``studies/<name>/``): what it simulates,
its report (document, Markdown, figures) and, in its ``study.py``, a class implementing
:class:`Study` whose instance it registers next to the definition::

    class ContactStudy(Study):
        name = "contact"
        description = "the contact study (the tip pressing on a plane, every controller)"
        tags = frozenset({REPRODUCE})
        ...

    STUDIES.add(ContactStudy())

``softmpc/studies/__init__.py`` imports every study folder, in the order ``softmpc
reproduce`` runs them and ``metrics.md`` shows them, so the registry is complete as soon
as any part of :mod:`softmpc.studies` is imported; adding a study is its folder and that
import. Subsets are tags, never second registries: ``STUDIES.names(REPRODUCE)`` are the
studies ``softmpc reproduce`` runs unless told to skip one (``--no-<name>``); the others
run when asked for (``--<name>``).

What a study writes into the reproduction's folder: its :meth:`Study.document`, the
``metrics.json`` keys it owns; its :meth:`Study.markdown`, its section of ``metrics.md``;
its :meth:`Study.figures` (PNG), :meth:`Study.saved_runs` (NPZ) and :meth:`Study.replays`
(HTML); :func:`softmpc.studies.reproduce` writes them and refuses two studies that claim
the same key or file.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Protocol

from softmpc._registry import Registry
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import SoftArm
from softmpc.sim.result import SimulationResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from softmpc.model.hybrid import HybridRobot
    from softmpc.studies.grid import ScenarioRuns

__all__ = [
    "REPRODUCE",
    "STUDIES",
    "Progress",
    "Replay",
    "Study",
    "StudyContext",
    "StudyRegistry",
    "StudySettings",
    "Switch",
]

REPRODUCE = "reproduce"
"""The tag of the studies ``softmpc reproduce`` runs unless told to skip them."""

Progress = Callable[[str], None]
"""Called with a label after each step of a study (e.g. to advance a progress bar)."""

_NAME = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")
"""A study's name: lowercase words joined by hyphens (it becomes ``--no-<name>``)."""


@dataclass(frozen=True)
class StudySettings:
    """What the studies of one reproduction share; each records in its document what it used.

    Attributes:
        arm: the arm.
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the integrator's default).
        integrator: the plant integrator's name.
    """

    arm: SoftArm
    t_final: float
    control_dt: float
    physics_dt: float | None
    integrator: str

    def keywords(self) -> dict[str, Any]:
        """The settings as keywords of a study's run function (``arm=``, ``t_final=``, ...)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class StudyContext:
    """What a study is checked and run with.

    Attributes:
        settings: the shared settings.
        options: its options, every key of :attr:`Study.options` given.
        runs: the reproduction's runs of :func:`~softmpc.studies.run.run_scenario`, shared
            by its studies: one another study made is taken from there instead of run
            again.
        progress: called with a label after each run.
    """

    settings: StudySettings
    options: Mapping[str, Any]
    runs: ScenarioRuns
    progress: Progress


@dataclass(frozen=True)
class Switch:
    """A command-line switch of a study: ``softmpc reproduce --<flag>`` runs it with ``options``.

    Attributes:
        help: the switch's line in ``softmpc reproduce --help``.
        options: the study's options it sets (:attr:`Study.options`).
    """

    help: str
    options: Mapping[str, Any]


@dataclass(frozen=True)
class Replay:
    """An HTML replay a study writes (:func:`softmpc.viz.replay.write_replay`).

    Attributes:
        name: its file name in the output folder.
        result: the run.
        model: what ran it (the arm, or the robot that carried it).
        shows: what it shows, for the note to the user (``"the MPC runs"``).
        options: more keywords of ``write_replay`` (``meshes``).
    """

    name: str
    result: SimulationResult
    model: SoftArm | HybridRobot
    shows: str
    options: Mapping[str, Any] = field(default_factory=dict)


class Study(Protocol):
    """A study: what it runs, its runs, and what it writes.

    Attributes:
        name: the registry key, its folder, the ``--no-<name>`` (or ``--<name>``) switch
            of ``softmpc reproduce`` and, usually, its key of ``metrics.json``.
        description: what it runs, one line for ``softmpc reproduce --help`` and the docs
            (``"the NonlinearMPC study (...)"``).
        tags: the subsets it belongs to (:data:`REPRODUCE`: run by default).
        options: its own settings beyond :class:`StudySettings`, name -> default
            (``{"preset": "quick"}``).
        switches: more ``softmpc reproduce`` switches, flag (without ``--``) -> the options
            it sets (``{"full-actuation": Switch(..., {"preset": "full"})}``).
    """

    name: str
    description: str
    tags: frozenset[str]
    options: Mapping[str, Any] = {}
    switches: Mapping[str, Switch] = {}

    def check(self, context: StudyContext) -> None:
        """Refuse settings or options the study cannot run, before any study runs.

        Raises:
            SoftMPCError: what the study refuses (an arm it cannot drive, a bad option).
        """
        return None  # the default: nothing refused

    def steps(self, options: Mapping[str, Any]) -> int:
        """The number of times :meth:`run` calls its ``progress`` (one per run)."""
        ...

    def run(self, context: StudyContext) -> Any:
        """Run the study (calling ``context.progress`` after each run).

        Returns:
            Its runs, as :meth:`document`, :meth:`figures`, :meth:`saved_runs` and
            :meth:`replays` take them.
        """
        ...

    def document(self, result: Any) -> dict[str, Any]:
        """Its part of ``metrics.json``, JSON-ready: the top-level keys it owns."""
        ...

    def markdown(self, document: Mapping[str, Any]) -> str:
        """Its section of ``metrics.md``, from the output of :meth:`document`."""
        ...

    def figures(self, result: Any) -> dict[str, Figure]:
        """File name -> figure, written as PNG into the output folder."""
        ...

    def saved_runs(self, result: Any) -> dict[str, SimulationResult]:
        """File name (``runs/ramp_mpc.npz``) -> a run to save as NPZ (default: none)."""
        return {}

    def replays(self, result: Any, options: Mapping[str, Any]) -> list[Replay]:
        """The HTML replays to write, for the options it ran with (default: none)."""
        return []


class StudyRegistry(Registry[Study]):
    """Name -> :class:`Study`, in registration order, with tag subsets."""

    def __init__(self) -> None:
        super().__init__("study")

    def add(self, study: Study) -> Study:
        """Register ``study`` under its name (a name is registered once); returns it."""
        if not _NAME.fullmatch(study.name):  # code bugs, not user input
            raise RuntimeError(f"a study's name must be lowercase-hyphenated, got {study.name!r}")
        self._register(study.name, study)
        return study

    def names(self, tag: str | None = None) -> tuple[str, ...]:
        """The registered names, in registration order, optionally only those tagged ``tag``."""
        return tuple(n for n, s in self._entries.items() if tag is None or tag in s.tags)

    def options(self, name: str, given: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The study's options: its defaults (:attr:`Study.options`) updated by ``given``.

        Raises:
            InvalidParameterError: an unknown study, or an option it does not have.
        """
        study = self[name]
        given = {} if given is None else given
        unknown = sorted(set(given) - set(study.options))
        if unknown:
            raise InvalidParameterError(
                f"the {name} study's options are {sorted(study.options)}, got {unknown}"
            )
        return {**study.options, **given}


STUDIES = StudyRegistry()
"""Every study softmpc ships, registered by its own folder (``studies/<name>/study.py``)."""
