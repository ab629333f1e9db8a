"""``softmpc reproduce`` as a library function: every chosen study of the registry, one folder.

:func:`reproduce` runs the studies of :data:`~softmpc.studies.registry.STUDIES` it is given
(by default those tagged :data:`~softmpc.studies.registry.REPRODUCE`, in registration
order: the paper's Sec. IV, the extended comparison, the actuation study, the NonlinearMPC
study) with one :class:`~softmpc.studies.registry.StudySettings` and one record of shared
runs (:class:`~softmpc.studies.grid.ScenarioRuns`), and writes into one output folder:

* each study's figures (PNG) and saved runs (``runs/*.npz``), in study order;
* ``metrics.json``: the union of the studies' documents (each owns its top-level keys);
* ``metrics.md``: the studies' Markdown sections, one after the other;
* the studies' HTML replays, when :mod:`softmpc.viz.replay` is available.

Every chosen study checks the settings first (:meth:`~softmpc.studies.registry.Study.check`),
so an arm a study cannot drive is refused before anything runs, however it was given. The
folder is written under a temporary name next to its destination and renamed into place
only when complete (:func:`softmpc._atomic.staged_directory`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from softmpc._atomic import staged_directory
from softmpc.errors import InvalidParameterError
from softmpc.model.arm import PAPER_ARM, SoftArm
from softmpc.studies.grid import ScenarioRuns
from softmpc.studies.paper.runs import CONTROL_DT, PAPER_INTEGRATOR, T_FINAL
from softmpc.studies.registry import (
    REPRODUCE,
    STUDIES,
    Progress,
    Study,
    StudyContext,
    StudySettings,
)

__all__ = ["ReproductionReport", "chosen_studies", "reproduce", "step_count"]


def _quiet(label: str) -> None:
    """No progress report."""


def chosen_studies(
    studies: Iterable[str] | None = None, options: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, dict[str, Any]]:
    """The studies to run, in registration order, each with its full options.

    Args:
        studies: registered names (None: those tagged
            :data:`~softmpc.studies.registry.REPRODUCE`).
        options: study name -> its options that differ from the defaults.

    Returns:
        Study name -> options (:meth:`~softmpc.studies.registry.StudyRegistry.options`).

    Raises:
        InvalidParameterError: no study, an unknown one, options for a study not chosen, or
            an option a study does not have.
    """
    names = STUDIES.names(REPRODUCE) if studies is None else tuple(studies)
    for name in names:
        STUDIES[name]  # an unknown name fails first
    if not names:
        raise InvalidParameterError(
            f"reproduce needs at least one study of {list(STUDIES)}, got none"
        )
    given = {} if options is None else options
    stray = sorted(set(given) - set(names))
    if stray:
        raise InvalidParameterError(
            f"options given for studies that do not run: {stray} (running {list(names)})"
        )
    return {name: STUDIES.options(name, given.get(name)) for name in STUDIES if name in names}


def step_count(
    studies: Iterable[str] | None = None,
    *,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    replays: bool = True,
) -> int:
    """Progress steps of :func:`reproduce`: each study's runs and its outputs, the metrics,
    the replays.

    Raises:
        InvalidParameterError: as :func:`chosen_studies`.
    """
    chosen = chosen_studies(studies, options)
    steps = sum(STUDIES[name].steps(opts) + 1 for name, opts in chosen.items())
    return steps + 1 + (1 if replays else 0)


@dataclass
class ReproductionReport:
    """What :func:`reproduce` wrote.

    Attributes:
        out: the output folder.
        files: the files written, relative paths under ``out`` made absolute.
        notes: remarks for the user (e.g. replays not written, and why).
        markdown: the content of ``metrics.md``.
        metrics: the content of ``metrics.json``.
        wall_time: total wall time [s].
    """

    out: Path
    files: list[Path]
    notes: list[str]
    markdown: str
    metrics: dict[str, Any]
    wall_time: float


def _claim(owner: dict[str, str], names: Iterable[str], study: str, what: str) -> None:
    """Refuse a key or file another study claimed already (two studies, one name: a bug)."""
    for name in names:
        if name in owner:
            raise RuntimeError(f"the {study} and {owner[name]} studies both write {what} {name!r}")
        owner[name] = study


def _write(
    results: Mapping[str, tuple[Study, Mapping[str, Any], Any]],
    folder: Path,
    *,
    replays: bool,
    progress: Progress,
) -> tuple[list[str], list[str], dict[str, Any], str]:
    """Write every study's outputs into the existing ``folder``.

    Returns:
        (relative file names written, notes, metrics document, metrics Markdown).
    """
    from softmpc.analysis.plots import save_figure  # matplotlib only when writing

    written: list[str] = []
    files: dict[str, str] = {}
    keys: dict[str, str] = {}
    doc: dict[str, Any] = {}
    sections: list[str] = []
    for name, (study, _, result) in results.items():
        saved = study.saved_runs(result)
        figures = study.figures(result)
        _claim(files, [*saved, *figures], name, "the file")
        for fname, run in saved.items():
            (folder / fname).parent.mkdir(parents=True, exist_ok=True)
            run.save_npz(folder / fname)
        for fname, fig in figures.items():
            save_figure(fig, folder / fname)
        written += [*saved, *figures]
        part = study.document(result)
        _claim(keys, part, name, "the metrics.json key")
        doc.update(part)
        sections.append(study.markdown(part))
        progress(f"{name} outputs")
    markdown = "\n".join(sections)
    (folder / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (folder / "metrics.md").write_text(markdown, encoding="utf-8")
    written += ["metrics.json", "metrics.md"]
    progress("metrics")
    notes: list[str] = []
    if replays:
        written += _write_replays(results, folder, files, notes)
        progress("replays")
    return written, notes, doc, markdown


def _write_replays(
    results: Mapping[str, tuple[Study, Mapping[str, Any], Any]],
    folder: Path,
    files: dict[str, str],
    notes: list[str],
) -> list[str]:
    """Write every study's replays into ``folder``; the names written (notes: what they
    show, or why none was written)."""
    chosen = [
        (name, replay)
        for name, (study, opts, result) in results.items()
        for replay in study.replays(result, opts)
    ]
    for name, replay in chosen:
        _claim(files, [replay.name], name, "the file")
    if not chosen:
        return []
    from softmpc.viz.replay import write_replay  # the viewer only when writing replays

    for _, replay in chosen:
        write_replay(replay.result, replay.model, folder / replay.name, **replay.options)
    shows = ", ".join(dict.fromkeys(replay.shows for _, replay in chosen))
    notes.append(f"the HTML replays show {shows} (open them in a browser; no server needed)")
    return [replay.name for _, replay in chosen]


def reproduce(
    out: str | PathLike[str] = "results",
    *,
    arm: SoftArm = PAPER_ARM,
    t_final: float = T_FINAL,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    force: bool = False,
    replays: bool = True,
    progress: Progress | None = None,
    studies: Iterable[str] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> ReproductionReport:
    """Run the chosen studies and write their outputs into the folder ``out`` (module
    docstring).

    The folder is staged: it appears complete or not at all; an existing ``out`` is
    refused before anything runs, unless ``force``, and then replaced only at the end.

    Args:
        out: the output folder.
        arm: the arm (two segments and torque input for the paper's studies).
        t_final: simulated time of each run [s].
        control_dt: control period [s].
        physics_dt: plant step [s] (None: the simulation's default).
        force: replace an existing ``out``.
        replays: write the HTML replays (when the viewer is available).
        progress: called with a label after each step (:func:`step_count` steps).
        studies: the studies to run, registered names (None: those tagged
            :data:`~softmpc.studies.registry.REPRODUCE`); they run in registration order.
        options: study name -> options that differ from its defaults
            (``{"actuation": {"preset": "full"}}``).

    Returns:
        What was written.

    Raises:
        OutputExistsError: ``out`` exists and ``force`` is false.
        InvalidParameterError: ``out`` cannot be written, an unknown study or option, or
            settings a study refuses (an arm with an actuator for the paper's torque
            studies).
        SimulationDiverged, ControllerError: a run failed (nothing is written then).
    """
    start = time.perf_counter()
    step = progress or _quiet
    settings = StudySettings(arm, t_final, control_dt, physics_dt, PAPER_INTEGRATOR)
    runs = ScenarioRuns()
    contexts = {
        name: StudyContext(settings, opts, runs, step)
        for name, opts in chosen_studies(studies, options).items()
    }
    for name, context in contexts.items():
        STUDIES[name].check(context)
    dest = Path(out)
    with staged_directory(dest, force=force) as tmp:
        results = {
            name: (STUDIES[name], context.options, STUDIES[name].run(context))
            for name, context in contexts.items()
        }
        written, notes, doc, markdown = _write(results, tmp, replays=replays, progress=step)
    return ReproductionReport(
        out=dest,
        files=[dest / name for name in written],
        notes=notes,
        markdown=markdown,
        metrics=doc,
        wall_time=time.perf_counter() - start,
    )
