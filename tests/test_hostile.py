"""Hostile input on the command line: the contract of docs/errors.md holds for every input.

Hypothesis generates arm files, study files, option values and output paths, each
spoiling one thing of a known-good baseline (or none), and runs the command in-process
(``softmpc.cli.main``) in a fresh folder under a time bound. Whatever came in, the outcome
is exit 0 with a correct result (checked against the input: the arm's table, finite
metrics, the table's rows, the outputs written and the inputs intact), or exit 2 with one
``softmpc: error:`` line naming the spoiled input and nothing written (or, for a sweep,
exit 3 with its failed points in the table); never exit 1, never past the bound, never a
partial output. None of the issue's example inputs is written here: the values come from
strategies over every magnitude, sign, type and path shape. Each test checks its generator
produced both refused and accepted examples, and prints the counts (``pytest -s``).

Hypothesis runs derandomized without a database, so CI sees the same examples each time.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from hostile_inputs import (
    all_finite,
    check_contract,
    invoke,
    metrics_of,
    new_folder,
    toml_table,
    write,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softmpc.controllers import CONTROLLERS
from softmpc.io.arm_file import ACTUATORS
from softmpc.references import SCENARIOS
from softmpc.sim.integrators import INTEGRATORS
from softmpc.studies.sweep import DISTRIBUTIONS, PARAMETERS

HOSTILE = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

SCALE = float(os.environ.get("SOFTMPC_HOSTILE_SCALE", "1"))
"""Examples per test are this many times the default (a deeper search than CI's, by hand)."""


def examples(count: int) -> int:
    """``count`` examples, scaled by :data:`SCALE`."""
    return max(1, round(count * SCALE))


BOUND = 60.0
"""The longest one example may take [s]: they take 0.01-2 s, up to 10 s on a loaded machine."""

PAPER_SEGMENTS = (
    {"length": 0.067, "mass": 0.020, "stiffness": 0.068, "damping": 0.0029},
    {"length": 0.077, "mass": 0.0251, "stiffness": 0.070, "damping": 0.0029},
)


def _report(name: str, stats: Counter[str]) -> None:
    print(
        f"\n{name}: {sum(stats.values())} inputs, {stats['refused']} refused clearly, "
        f"{stats['accepted']} accepted correctly"
    )
    assert stats["refused"] >= 3, stats
    assert stats["accepted"] >= 3, stats


# ---- values of every kind ----------------------------------------------------------------

EDGE_FLOATS = (
    0.0,
    -0.0,
    -1.0,
    1e-300,
    5e-324,
    1e-12,
    1e-9,
    1e300,
    1.7976931348623157e308,
    -1e308,
    math.nan,
    math.inf,
    -math.inf,
)

numbers = st.one_of(
    st.sampled_from(EDGE_FLOATS),
    st.floats(-14.0, 14.0).map(lambda u: 10.0**u),  # every magnitude, positive
    st.floats(-14.0, 14.0).map(lambda u: -(10.0**u)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**30), 10**30),
)
"""Numbers of every magnitude, sign and kind (subnormal, NaN, inf, integers beyond float)."""

values = st.one_of(
    numbers,
    numbers,
    st.booleans(),
    st.sampled_from(["67 mm", "0.067", "", "nan", "1e3", "paper", "0x10"]),
    st.text(max_size=6),
    st.lists(numbers, max_size=3),
    st.dictionaries(st.sampled_from(["a", "length", "type"]), numbers, max_size=2),
)
"""A value for a field: numbers mostly, and every other TOML type."""

plausible = st.floats(-4.0, 0.5).map(lambda u: 10.0**u)
"""A positive value a physical field may well have (1e-4 to 3)."""

field_values = st.one_of(plausible, values)
"""Half plausible, half hostile."""

option_texts = st.one_of(
    st.sampled_from(
        [
            "",
            " ",
            "nan",
            "inf",
            "-inf",
            "-1",
            "0",
            "-0",
            "1e-300",
            "1e300",
            "abc",
            "1,2",
            "0x10",
            "1_000",
            "--",
            "\u22121",
            "\u0661",
            "0.0105",
            "1e-9",
        ]
    ),
    numbers.map(lambda x: repr(float(x)) if not isinstance(x, int) else str(x)),
    st.text(max_size=5),
)
"""The text of a command-line option's value."""


# ---- arm files ---------------------------------------------------------------------------

ACTUATOR_FIELDS = {
    kind: tuple(f for f in cls.__dataclass_fields__ if f not in ("n", "_arrays", "_instantaneous"))
    for kind, cls in ACTUATORS.items()
}


@st.composite
def arm_cases(draw: st.DrawFn) -> tuple[str | bytes, tuple[str, ...], list[dict[str, Any]] | None]:
    """(the arm file's text, the names a refusal must mention, the segments as written or
    None when the file cannot describe an arm)."""
    count = draw(st.integers(1, 4))
    segments: list[dict[str, Any]] = [dict(PAPER_SEGMENTS[i % 2]) for i in range(count)]
    gravity: object = [0.0, -9.81, 0.0]
    top: dict[str, Any] = {}
    kind = draw(
        st.sampled_from(
            [
                "set",
                "set",
                "set",
                "drop",
                "typo",
                "gravity",
                "actuator",
                "extra",
                "none",
                "garbage",
                "bytes",
                "segments",
            ]
        )
    )
    i = draw(st.integers(0, count - 1))
    names: tuple[str, ...] = ()
    actuator: dict[str, Any] | None = None
    if kind == "set":
        field = draw(
            st.sampled_from(["length", "mass", "stiffness", "damping", "inertia", "radius"])
        )
        segments[i][field] = draw(field_values)
        names = (field,)
    elif kind == "drop":
        field = draw(st.sampled_from(["length", "mass", "stiffness", "damping"]))
        del segments[i][field]
        names = (field,)
    elif kind == "typo":
        field = draw(st.sampled_from(["length", "mass", "stiffness", "damping"]))
        segments[i][field + draw(st.sampled_from(["s", "_", "X"]))] = 0.1
        names = (field,)
    elif kind == "gravity":
        gravity = draw(
            st.one_of(
                values,
                st.lists(numbers, min_size=3, max_size=3),
                st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
            )
        )
        names = ("gravity",)
    elif kind == "actuator":
        actuator_kind = draw(st.sampled_from([*ACTUATORS, "piston"]))
        actuator = {"type": actuator_kind}
        if actuator_kind in ACTUATOR_FIELDS:
            field = draw(st.sampled_from(ACTUATOR_FIELDS[actuator_kind]))
            actuator[field] = draw(field_values)
            names = (field, "actuator")
        else:
            names = ("type", "actuator")
    elif kind == "extra":
        top[draw(st.sampled_from(["gravity_vector", "segment", "name"]))] = 1.0
        names = ("unknown key",)
    elif kind == "segments":
        top["segments"] = draw(st.sampled_from([[], 0.1, "two", [1.0, 2.0]]))
        names = ("segments",)
    if kind == "garbage":
        return (
            draw(st.sampled_from(["[[segments]\nlength = ", "length = 0.067 m", "= 1"])),
            ("invalid TOML",),
            None,
        )
    if kind == "bytes":
        return b"\xff\xfe[[segments]]\n\x80", ("UTF-8",), None
    text = toml_table(None, {"gravity": gravity, **top})
    if "segments" not in top:
        for segment in segments:
            text += toml_table("segments", segment, array=True)
            if actuator is not None:
                text += toml_table("segments.actuator", actuator)
    described = None if "segments" in top else segments
    return text, names, described


def _table_rows(stdout: str) -> list[list[float]]:
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("segment  length"))
    rows = []
    for line in lines[start + 1 :]:
        if not re.match(r"^\s+\d+\s", line):
            break
        rows.append([float(x) for x in line.split()[1:]])
    return rows


def test_arm_files_hold_the_contract(tmp_path: Path) -> None:
    """``softmpc info --arm FILE``: the file is refused naming its field, or its table is
    the file's values and M(0) is finite."""
    stats: Counter[str] = Counter()
    counter = [0]

    @settings(HOSTILE, max_examples=examples(100))
    @given(arm_cases())
    def check(case: tuple[str | bytes, tuple[str, ...], list[dict[str, Any]] | None]) -> None:
        text, names, segments = case
        folder = new_folder(tmp_path, counter)
        write(folder, "arm.toml", text)
        outcome = invoke(["info", "--arm", "arm.toml"], folder, BOUND)
        verdict = check_contract(outcome, folder, names=(*names, "arm.toml"), bound=BOUND)
        stats[verdict] += 1
        if verdict == "accepted":
            assert segments is not None, str(outcome)
            rows = _table_rows(outcome.out)
            assert len(rows) == len(segments), str(outcome)
            for row, written in zip(rows, segments, strict=True):
                np.testing.assert_allclose(row[0], float(written["length"]), rtol=5e-4)
                np.testing.assert_allclose(row[1], float(written["mass"]), rtol=5e-4)
            matrix = outcome.out.split("M(q = 0) [kg·m²]:\n")[1].splitlines()[: len(rows)]
            assert np.isfinite([float(x) for line in matrix for x in line.split()]).all()

    check()
    _report("arm files (softmpc info)", stats)


# ---- study files -------------------------------------------------------------------------

STUDY_BASE: dict[str, Any] = {"name": "h", "controllers": ["pid"], "t_final": 0.01}


def either(valid: list[object], hostile: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """A valid value half of the time (cheap to run when accepted), else a hostile one."""
    return st.one_of(st.sampled_from(valid), hostile)


study_times = either(
    [0.01, 0.005, 0.002, 0.02],
    st.sampled_from([0.0105, 0.0, -0.01, math.nan, math.inf, 1e300, 1e9, 1e-300, "0.01", True]),
)
"""Simulated times [s]: cheap valid ones, and absurd ones (none that would run for long)."""

study_steps = either(
    [2e-4, 1e-4, 5e-4, 1e-3],
    st.sampled_from([3e-4, 0.0, -1e-3, math.nan, math.inf, 1e-300, 1e-12, 1e300, "dp5", False]),
)
"""Physics and control steps [s]: dividing the period or not, and absurd ones."""

VALID_DISTRIBUTIONS = [
    {"distribution": "uniform", "low": 0.8, "high": 1.2},
    {"distribution": "loguniform", "low": 0.5, "high": 2.0},
    {"distribution": "normal", "mean": 1.0, "std": 0.05},
    {"distribution": "lognormal", "mean": 0.0, "sigma": 0.2},
    {"distribution": "truncnormal", "mean": 1.0, "std": 0.2, "low": 0.5, "high": 1.5},
]


@st.composite
def hostile_distributions(draw: st.DrawFn) -> dict[str, object]:
    """A distribution table with any name and parameters of any value."""
    distribution = draw(st.sampled_from([*DISTRIBUTIONS, "beta"]))
    spec: dict[str, object] = {"distribution": distribution}
    for param in DISTRIBUTIONS.get(distribution, (("low", "high"), None))[0]:
        spec[param] = draw(st.one_of(st.sampled_from([0.5, 0.9, 1.1, 1.5, 0.1]), values))
    return spec


sweepable = sorted(name for name in PARAMETERS if not name.startswith(("constrained", "nonlinear")))

STUDY_KEYS = {
    "t_final": study_times,
    "control_dt": study_steps,
    "physics_dt": study_steps,
    "integrator": either([*INTEGRATORS], st.one_of(st.sampled_from(["dp4", "Euler"]), values)),
    "seed": st.one_of(st.integers(0, 10**25), st.integers(-5, -1), values),
    "scenario": either([*SCENARIOS], st.one_of(st.sampled_from(["Ramp", "step"]), values)),
    "name": st.one_of(st.text(max_size=8), values),
    "arm": either(["paper"], st.one_of(st.sampled_from(["missing.toml", ""]), values)),
}


@st.composite
def study_cases(draw: st.DrawFn) -> tuple[str, tuple[str, ...]]:
    """(a study file's text, the names a refusal must mention)."""
    head = dict(STUDY_BASE)
    grid: dict[str, Any] = {"plant.mass_scale": [0.9, 1.1]}
    extra = ""
    kinds = ["study", "study", "grid", "num", "mc", "mc", "fixed", "controllers", "unknown"]
    kind = draw(st.sampled_from([*kinds, "none"]))
    names: tuple[str, ...] = ()
    if kind == "study":
        key = draw(st.sampled_from(sorted(STUDY_KEYS)))
        head[key] = draw(STUDY_KEYS[key])
        names = (key, "control period", "integrator")
    elif kind == "grid":
        name = draw(either(sweepable, st.sampled_from(["plant.mas_scale", "x"])))
        axis = draw(st.lists(st.one_of(st.floats(0.5, 2.0), values), max_size=3))
        if name.startswith("sim.physics_dt"):  # valid but slow steps would run for long
            axis = [v if not isinstance(v, float) or not 0 < v < 1e-5 else 2e-4 for v in axis]
        grid = {name: axis}
        names = (name, "grid")
    elif kind == "num":
        num = draw(either([1, 2, 3], st.sampled_from([-1, 0, 10**9, 10**30, 2.5, True])))
        bounds = [(0.8, 1.2), (1.2, 0.8), (0.0, 1.0), (math.nan, 1.0), (-1e308, 1e308), ("a", 1.0)]
        start, stop = draw(either([(0.8, 1.2)], st.sampled_from(bounds)))
        grid = {"plant.stiffness_scale": {"start": start, "stop": stop, "num": num}}
        names = ("plant.stiffness_scale", "grid")
    elif kind == "mc":
        spec = draw(either(VALID_DISTRIBUTIONS, hostile_distributions()))
        samples = draw(either([1, 2, 3], st.sampled_from([-2, 0, 10**12, 2.0, "3"])))
        target = draw(
            either(["plant.damping_scale", "pid.kp"], st.sampled_from(["sim.physics_dt", "x"]))
        )
        extra = toml_table("monte_carlo", {"samples": samples}) + toml_table(
            "monte_carlo.parameters", {target: spec}
        )
        names = ("monte_carlo", target, "samples", str(spec.get("distribution")))
    elif kind == "fixed":
        name = draw(st.sampled_from(sweepable))
        extra = toml_table("fixed", {name: draw(field_values)})
        names = (name, "fixed")
    elif kind == "controllers":
        head["controllers"] = draw(
            either(
                [["pid", "mpc"], ["computed-torque"], ["integral-mpc", "pid"]],
                st.one_of(
                    st.lists(st.sampled_from([*CONTROLLERS, "lqr", "PID"]), max_size=3), values
                ),
            )
        )
        names = ("controllers", "controller", "tau_min")
    elif kind == "unknown":
        extra = toml_table(draw(st.sampled_from(["studdy", "output", "grids"])), {"x": 1})
        names = ("unknown key", "x")
    if "radau" in (head.get("integrator"), *grid.get("sim.integrator", ())):
        head["t_final"] = 0.002  # Radau takes ~0.3-2 s a period on the paper's arm
    return toml_table("study", head) + toml_table("grid", grid) + extra, names


def test_study_files_hold_the_contract(tmp_path: Path) -> None:
    """``softmpc sweep STUDY --serial``: refused naming the field, or run with one row per
    point (exit 0 every row ok, exit 3 the failed ones recorded with their error)."""
    stats: Counter[str] = Counter()
    counter = [0]

    @settings(HOSTILE, max_examples=examples(45))
    @given(study_cases())
    def check(case: tuple[str, tuple[str, ...]]) -> None:
        text, names = case
        folder = new_folder(tmp_path, counter)
        write(folder, "study.toml", text)
        outcome = invoke(["sweep", "study.toml", "--serial", "--out", "out"], folder, BOUND)
        verdict = check_contract(outcome, folder, names=(*names, "study.toml"), bound=BOUND)
        stats[verdict] += 1
        if verdict == "accepted":
            import csv

            table = (folder / "out" / "table.csv").read_text(encoding="utf-8")
            rows = list(csv.DictReader(table.splitlines()))
            header = (folder / "out" / "journal.jsonl").read_text().splitlines()[0]
            assert len(rows) == int(re.search(r'"n_points": (\d+)', header).group(1))  # type: ignore[union-attr]
            statuses = {r["status"] for r in rows}
            assert statuses <= {"ok", "failed"}
            assert ("failed" in statuses) == (outcome.code == 3), str(outcome)
            for row in rows:
                if row["status"] == "failed":
                    assert row["error"], row
                else:
                    assert all(math.isfinite(float(row[k])) for k in row if k.startswith("tau"))

    check()
    _report("study files (softmpc sweep)", stats)


# ---- option values -----------------------------------------------------------------------

RUN = ("run", "--scenario", "ramp", "--controller", "pid", "--t-final", "0.01")

cheap_times = st.one_of(
    st.floats(1e-4, 0.02).map(repr),
    st.sampled_from(["0.001", "0.01", "1e-3", "0.0105", "1e300", "1e9", "-0.01", "0", "nan"]),
    option_texts.filter(lambda t: _not_long(t)),
)
"""``--t-final`` values that are cheap when accepted."""


def _not_long(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return True
    return not (0.05 < value < 1e8)


def _not_slow_step(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return True
    return not (0 < value < 1e-5) or value < 1e-10


@st.composite
def option_cases(draw: st.DrawFn) -> tuple[list[str], tuple[str, ...], dict[str, str]]:
    """(argv, the names a refusal must mention, what an accepted run must show)."""
    command = draw(st.sampled_from(["run", "run", "run", "sweep", "urdf", "info"]))
    if command == "run":
        option = draw(
            st.sampled_from(
                [
                    "--t-final",
                    "--physics-dt",
                    "--tau-limit",
                    "--integrator",
                    "--controller",
                    "--scenario",
                    "--hand-path",
                    "--video-renderer",
                    "--placement",
                    "--mount",
                    "--bogus",
                ]
            )
        )
        strategy = {
            "--t-final": either(["0.01", "0.005", "0.002", "0.02"], cheap_times),
            "--physics-dt": either(
                ["1e-4", "2e-4", "5e-4", "1e-3", "2.5e-4"], option_texts.filter(_not_slow_step)
            ),
            "--tau-limit": either(["0.5", "1", "1e3", "0.01"], option_texts),
            "--integrator": either(list(INTEGRATORS), option_texts),
            "--controller": either(list(CONTROLLERS), option_texts),
            "--scenario": either(list(SCENARIOS), option_texts),
            "--video-renderer": either(["auto", "matplotlib", "browser"], option_texts),
        }.get(option, option_texts)
        value = draw(strategy)
        argv = [*RUN, option, value] if option != "--placement" else [*RUN, option, *[value] * 6]
        if (
            option == "--controller"
            and value in CONTROLLERS
            and "needs-limits" in CONTROLLERS[value].tags
        ):
            argv += draw(st.sampled_from([[], ["--tau-limit", "0.5"]]))
        slow = (
            ("--controller", "nonlinear-mpc"),
            ("--integrator", "radau"),
            ("--scenario", "hold"),
        )
        if (option, value) in slow:
            # ~10 ms (SQP), ~0.3-2 s (Radau) and ~1 s (hold's two fingers and free cylinder
            # on the NumPy path) a period
            argv[argv.index("0.01")] = "0.002"
        names = (option, option.lstrip("-").replace("-", "_"), value, "tau-limit", "robot")
        return argv, names, {"option": option, "value": value}
    if command == "sweep":
        option = draw(st.sampled_from(["--workers", "--scheduler"]))
        value = draw(
            st.one_of(
                option_texts,
                st.sampled_from(["tcp://h", "tcp://:1", "x:0", "tcp://127.0.0.1:70000"]),
            )
        )
        if option == "--workers" and value.strip().isdigit() and 0 < int(value) <= 64:
            value = "0"  # a cluster start is not what this checks
        argv = ["sweep", "study.toml", "--out", "out", option, value]
        return argv, (option, option.lstrip("-"), value, "address", "workers"), {"option": option}
    if command == "urdf":
        return (
            [
                "urdf",
                draw(st.sampled_from(["--placement", "--robot", "--mount", "--out"])),
                draw(option_texts),
            ],
            ("--placement", "--robot", "--mount", "--out", "robot", "path"),
            {},
        )
    return (
        ["info", draw(st.sampled_from(["--arm", "--debug", "--bogus"])), draw(option_texts)],
        ("--arm", "arguments", "arm file", "unrecognized"),
        {},
    )


def test_option_values_hold_the_contract(tmp_path: Path) -> None:
    """Options of run, sweep, urdf and info: refused naming the option, or the run's metrics
    are finite and report the value given."""
    stats: Counter[str] = Counter()
    counter = [0]

    @settings(HOSTILE, max_examples=examples(60))
    @given(option_cases())
    def check(case: tuple[list[str], tuple[str, ...], dict[str, str]]) -> None:
        argv, names, given_ = case
        folder = new_folder(tmp_path, counter)
        write(folder, "study.toml", toml_table("study", STUDY_BASE))
        outcome = invoke(argv, folder, BOUND)
        verdict = check_contract(outcome, folder, names=names, bound=BOUND)
        stats[verdict] += 1
        if verdict == "accepted" and argv[0] == "run":
            metrics = metrics_of(outcome.out)
            assert all_finite(metrics), str(outcome)
            if given_["option"] == "--t-final":
                np.testing.assert_allclose(metrics["t_final_s"], float(given_["value"]), rtol=1e-9)
            if given_["option"] == "--physics-dt" and metrics.get("physics_dt_s") is not None:
                assert metrics["physics_dt_s"] <= float(given_["value"]) * (1 + 1e-9)
            if given_["option"] == "--tau-limit":
                limit = float(given_["value"])
                assert max(metrics["tau_max_abs"]) <= limit * (1 + 1e-9) + 1e-12, str(outcome)

    check()
    _report("option values (run, sweep, urdf, info)", stats)


# ---- output paths ------------------------------------------------------------------------

PATHS = (
    "",
    ".",
    "..",
    "/",
    "out",
    "out/deep/er",
    "existing.txt",
    "existing_dir",
    "arm.toml",
    "existing.txt/sub",
    "/proc/softmpc-no/x",
    "fifo",
    "link_to_arm",
    "x.gif",
    "a" * 300,
    "new\nline",
    " ",
    "~",
    "-",
)
"""Output paths of every shape: the working folder and above it, existing files, folders,
the input itself, under a file, unwritable, not a regular file, a symlink to the input."""


def _prepare(folder: Path) -> dict[str, bytes]:
    write(
        folder,
        "arm.toml",
        toml_table("segments", PAPER_SEGMENTS[0], array=True)
        + toml_table("segments", PAPER_SEGMENTS[1], array=True),
    )
    write(folder, "existing.txt", "keep me")
    (folder / "existing_dir").mkdir()
    write(folder / "existing_dir", "inside.txt", "keep me too")
    os.mkfifo(folder / "fifo")
    (folder / "link_to_arm").symlink_to("arm.toml")
    write(
        folder,
        "study.toml",
        toml_table("study", STUDY_BASE) + toml_table("grid", {"plant.mass_scale": [1.0]}),
    )
    return {name: (folder / name).read_bytes() for name in ("arm.toml", "study.toml")}


@st.composite
def path_cases(draw: st.DrawFn) -> tuple[list[str], list[str]]:
    """(argv, the output options given)."""
    command = draw(st.sampled_from(["urdf", "urdf", "run", "sweep"]))
    force = draw(st.booleans())
    if command == "urdf":
        argv, options = (
            ["urdf", "--arm", "arm.toml", "--out", draw(st.sampled_from(PATHS))],
            ["--out"],
        )
    elif command == "sweep":
        # Not "/" nor "..": a sweep writes into an existing folder it is given, wherever it is.
        where = [p for p in PATHS if p not in ("/", "..")]
        argv = ["sweep", "study.toml", "--serial", "--out", draw(st.sampled_from(where))]
        options = ["--out"]
        force = False  # the sweep's --force discards a journal; its folder is written into
    else:
        options = draw(
            st.lists(
                st.sampled_from(["--out", "--html", "--video"]), min_size=1, max_size=2, unique=True
            )
        )
        argv = [
            "run",
            "--arm",
            "arm.toml",
            "--scenario",
            "ramp",
            "--controller",
            "pid",
            "--t-final",
            "0.005",
            "--video-renderer",
            "matplotlib",
        ]
        for option in options:
            path = draw(st.sampled_from(PATHS))
            if option == "--video" and draw(st.booleans()):
                path = path.rstrip("/") + ".gif"
            argv += [option, path]
    return argv + (["--force"] if force else []), options


def test_output_paths_hold_the_contract(tmp_path: Path) -> None:
    """Every output path: refused naming the option before any work, or written whole, of
    the kind asked for, with every input and unrelated file left as it was."""
    stats: Counter[str] = Counter()
    counter = [0]

    @settings(HOSTILE, max_examples=examples(50))
    @given(path_cases())
    def check(case: tuple[list[str], list[str]]) -> None:
        argv, options = case
        folder = new_folder(tmp_path, counter)
        inputs = _prepare(folder)
        outcome = invoke(argv, folder, BOUND)
        names = (*options, "argument", "path", "working folder")
        verdict = check_contract(outcome, folder, names=names, bound=BOUND)
        stats[verdict] += 1
        for name, content in inputs.items():
            assert (folder / name).read_bytes() == content, f"input {name} changed:\n{outcome}"
        if "--force" not in argv:
            assert (folder / "existing.txt").read_text() == "keep me", str(outcome)
            assert (folder / "existing_dir" / "inside.txt").read_text() == "keep me too"
        if verdict == "accepted":
            for option in options:
                target = folder / argv[argv.index(option) + 1]
                kind_is_folder = option == "--out" and argv[0] != "urdf"
                assert target.is_dir() if kind_is_folder else target.is_file(), str(outcome)

    check()
    _report("output paths (urdf, run, sweep)", stats)
