"""The command-line contract of ``softmpc fit`` for every mutation of a data file (hypothesis).

For each CSV or NPZ mutation (rows dropped, copied or swapped, cells replaced by text,
NaN, 1e300 or a stray quote, the file truncated or its bytes flipped, time in other
units, columns or arrays missing, of the wrong shape or type, ...) the command either
exits 0 with a complete, finite, loadable result, or exits 2 with one ``softmpc: error:``
line that names the data file; never exit 1, never a traceback, within a bounded time,
and never a partial output folder. Mutations that only change the form (line endings,
blank and comment lines, extra or reordered columns) give the unmutated file's fit.
Hypothesis runs derandomized without a database: the same examples every run.
"""

from __future__ import annotations

import collections
import contextlib
import io
import json
import math
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir

import softmpc
from softmpc.cli.app import main
from softmpc.ident.excite import excite

TRUE = softmpc.PAPER_ARM.scaled(stiffness=1.2)
FIT = ["--fit", "stiffness:shared", "--holdout", "0", "--max-evaluations", "30"]
BOUND = 60.0
"""The most wall time one run may take [s] (a fit of 0.3 s of data takes about 2 s)."""

PHASES = (Phase.explicit, Phase.generate)
"""No shrinking: each example is a whole command (seconds); a failure shows its draws."""

OUTCOMES: collections.Counter[str] = collections.Counter()
"""What the runs did, per format: generated, refused (exit 2), accepted (exit 0)."""


def _settings(examples: int) -> settings:
    """Derandomised, without a database or deadline, no shrinking, ``examples`` runs."""
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        phases=PHASES,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(autouse=True)
def _hypothesis_home(tmp_path_factory: pytest.TempPathFactory) -> object:
    """Hypothesis keeps its caches (the constants it collects from the source) in a
    temporary folder, not in the checkout it was imported from."""
    set_hypothesis_home_dir(tmp_path_factory.mktemp("hypothesis"))
    yield
    set_hypothesis_home_dir(None)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """0.3 s of steps from an arm 20 % stiffer than the paper's, as CSV and NPZ, and the
    unmutated fit's value."""
    folder = tmp_path_factory.mktemp("base")
    run = excite(TRUE, "steps", 0.3, seed=1, fade_in=0.1)
    csv, npz = run.save_csv(folder / "data.csv"), run.save_npz(folder / "data.npz")
    code, _, _ = _run(csv, folder / "fit")
    assert code == 0
    value = json.loads((folder / "fit" / "fit.json").read_text())
    return {
        "csv": csv.read_bytes(),
        "npz": dict(np.load(npz)),
        "value": value["parameters"]["stiffness:shared"]["value"],
    }


def _run(data: Path, out: Path) -> tuple[int, str, float]:
    err = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["fit", str(data), *FIT, "--out", str(out)])
    return code, err.getvalue(), time.perf_counter() - start


def _check_contract(data: Path, kind: str) -> tuple[int, dict[str, object] | None]:
    """Run the command on ``data`` and assert the contract; the exit code and fit.json."""
    out = data.parent / "out"
    code, err, elapsed = _run(data, out)
    OUTCOMES[f"{kind} generated"] += 1
    assert elapsed < BOUND, f"{elapsed:.1f} s"
    assert code in (0, 2), err
    assert "Traceback" not in err
    assert "internal error" not in err
    errors = [line for line in err.splitlines() if line.startswith("softmpc: error:")]
    leftovers = [p.name for p in data.parent.iterdir() if p.name.startswith(".out.")]
    assert not leftovers, leftovers
    if code == 2:
        OUTCOMES[f"{kind} refused"] += 1
        assert len(errors) == 1, err
        assert err.strip().splitlines()[-1] == errors[0]
        assert data.name in errors[0], errors[0]
        assert not out.exists()
        return code, None
    OUTCOMES[f"{kind} accepted"] += 1
    assert not errors, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["fitted_arm.toml", "fit.json", "report.md", "fit.png", "report.html"]
    )
    summary = json.loads((out / "fit.json").read_text())
    entry = summary["parameters"]["stiffness:shared"]
    assert math.isfinite(entry["value"])
    assert 0.1 <= entry["value"] <= 10.0  # within its bounds
    assert entry["stderr"] is None or entry["stderr"] >= 0.0  # None: unbounded
    assert isinstance(summary["reliable"], bool)
    arm = softmpc.load_arm(out / "fitted_arm.toml")
    np.testing.assert_allclose(arm.segments[0].stiffness, 0.068 * entry["value"], rtol=1e-6)
    shutil.rmtree(out)
    return code, summary


# CSV mutations: each takes the lines (header first) and a draw function.

_CELLS = st.one_of(
    st.sampled_from(["", "nan", "inf", "-inf", "1e300", "-1e300", '"', "x", "1e3", "0x10"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=8),
)


def _drop_row(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(1, len(lines) - 1))
    return lines[:k] + lines[k + 1 :]


def _copy_row(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(1, len(lines) - 1))
    cells = lines[k].split(",")
    with contextlib.suppress(ValueError):
        cells[0] = repr(float(cells[0]) + draw(st.sampled_from([0.0, 5e-6, 1e-9, 5e-4])))
    return [*lines[: k + 1], ",".join(cells), *lines[k + 1 :]]


def _swap_rows(lines: list[str], draw: Callable) -> list[str]:
    i, j = (draw(st.integers(1, len(lines) - 1)) for _ in range(2))
    lines = list(lines)
    lines[i], lines[j] = lines[j], lines[i]
    return lines


def _set_cell(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(0, len(lines) - 1))
    cells = lines[k].split(",")
    cells[draw(st.integers(0, len(cells) - 1))] = draw(_CELLS).replace("\n", " ")
    return [*lines[:k], ",".join(cells), *lines[k + 1 :]]


def _stray_quote(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(0, len(lines) - 1))
    at = draw(st.integers(0, len(lines[k])))
    return [*lines[:k], lines[k][:at] + '"' + lines[k][at:], *lines[k + 1 :]]


def _oversized(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(1, len(lines) - 1))
    return [*lines[:k], lines[k].replace(",", "," + "7" * 200_000, 1), *lines[k + 1 :]]


def _time_unit(lines: list[str], draw: Callable) -> list[str]:
    factor = draw(st.sampled_from([1e3, 1e-3, -1.0, 1e6]))
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        cells[0] = repr(float(cells[0]) * factor)
        rows.append(",".join(cells))
    return [lines[0], *rows]


def _drop_column(lines: list[str], draw: Callable) -> list[str]:
    names = lines[0].split(",")
    c = draw(st.integers(0, len(names) - 1))
    return [",".join(cells[:c] + cells[c + 1 :]) for cells in (line.split(",") for line in lines)]


def _rename_column(lines: list[str], draw: Callable) -> list[str]:
    names = lines[0].split(",")
    names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(["q3", "tau3", "T", "t"]))
    return [",".join(names), *lines[1:]]


def _truncate_rows(lines: list[str], draw: Callable) -> list[str]:
    return lines[: draw(st.integers(0, len(lines)))]


def _cut_line(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(1, len(lines) - 1))
    return [*lines[:k], lines[k][: draw(st.integers(0, len(lines[k])))]]


CSV_DAMAGE = [
    _drop_row,
    _copy_row,
    _swap_rows,
    _set_cell,
    _stray_quote,
    _oversized,
    _time_unit,
    _drop_column,
    _rename_column,
    _truncate_rows,
    _cut_line,
]


def _blank_and_comment_lines(lines: list[str], draw: Callable) -> list[str]:
    k = draw(st.integers(1, len(lines)))
    return [*lines[:k], draw(st.sampled_from(["", "   ", "# a comment", ",,,"])), *lines[k:]]


def _extra_column(lines: list[str], draw: Callable) -> list[str]:
    return [lines[0] + ",note", *(line + ",x" for line in lines[1:])]


def _reorder_columns(lines: list[str], draw: Callable) -> list[str]:
    table = [line.split(",") for line in lines]
    order = draw(st.permutations(range(len(table[0]))))
    return [",".join(row[i] for i in order) for row in table]


CSV_COLUMNS = [_extra_column, _reorder_columns]


def _write_csv(folder: Path, lines: list[str], draw: Callable) -> Path:
    text = "\n".join(lines) + "\n"
    if draw(st.booleans()):
        text = text.replace("\n", "\r\n")
    path = folder / "data.csv"
    path.write_bytes(text.encode("utf-8"))
    return path


@pytest.mark.timeout(900)
def test_every_csv_mutation_keeps_the_contract(
    base: dict[str, object], tmp_path_factory: pytest.TempPathFactory
) -> None:
    lines = bytes(base["csv"]).decode().splitlines()  # type: ignore[arg-type]

    @_settings(32)
    @given(st.data())
    def mutated(data: st.DataObject) -> None:
        ops = data.draw(st.lists(st.sampled_from(CSV_DAMAGE), min_size=1, max_size=3))
        text = lines
        for op in ops:
            text = op(text, data.draw) if len(text) > 1 else text
        folder = tmp_path_factory.mktemp("csv")
        if data.draw(st.booleans(), label="raw bytes"):
            raw = ("\n".join(text) + "\n").encode()
            at = data.draw(st.integers(0, len(raw)))
            path = folder / "data.csv"
            path.write_bytes(raw[:at] + data.draw(st.binary(max_size=6)) + raw[at:])
        else:
            path = _write_csv(folder, text, data.draw)
        _check_contract(path, "CSV")

    mutated()
    assert OUTCOMES["CSV refused"] > 0
    assert OUTCOMES["CSV accepted"] > 0
    print(dict(OUTCOMES))


@pytest.mark.timeout(600)
def test_csv_changes_of_form_give_the_same_fit(
    base: dict[str, object], tmp_path_factory: pytest.TempPathFactory
) -> None:
    lines = bytes(base["csv"]).decode().splitlines()  # type: ignore[arg-type]

    @_settings(4)
    @given(st.data())
    def reformatted(data: st.DataObject) -> None:
        ops = data.draw(st.lists(st.sampled_from(CSV_COLUMNS), max_size=2))
        text = lines
        for op in ops:
            text = op(text, data.draw)
        for _ in range(data.draw(st.integers(0 if ops else 1, 3))):
            text = _blank_and_comment_lines(text, data.draw)
        path = _write_csv(tmp_path_factory.mktemp("form"), text, data.draw)
        code, summary = _check_contract(path, "CSV (form only)")
        assert code == 0
        assert summary is not None
        value = summary["parameters"]["stiffness:shared"]["value"]  # type: ignore[index]
        np.testing.assert_allclose(value, base["value"], rtol=1e-9)

    reformatted()


# NPZ mutations: each takes the arrays and a draw function (or damages the file's bytes).


def _np_drop(arrays: dict[str, np.ndarray], draw: Callable) -> dict[str, np.ndarray]:
    key = draw(st.sampled_from(sorted(arrays)))
    return {k: v for k, v in arrays.items() if k != key}


def _np_reshape(arrays: dict[str, np.ndarray], draw: Callable) -> dict[str, np.ndarray]:
    key = draw(st.sampled_from(["t", "q", "dq", "tau"]))
    value = arrays[key]
    shaped = draw(
        st.sampled_from(
            [value.T, value[:-1], value.ravel(), value[..., None], value[:2], np.zeros((0,))]
        )
    )
    return {**arrays, key: shaped}


def _np_dtype(arrays: dict[str, np.ndarray], draw: Callable) -> dict[str, np.ndarray]:
    key = draw(st.sampled_from(["t", "q", "tau", "dq"]))
    kind = draw(st.sampled_from(["U8", "complex128", "bool", "int64", "float16", "object"]))
    return {**arrays, key: arrays[key].astype(kind)}


def _np_value(arrays: dict[str, np.ndarray], draw: Callable) -> dict[str, np.ndarray]:
    key = draw(st.sampled_from(["t", "q", "tau", "dq"]))
    value = arrays[key].astype(float).copy()
    flat = value.reshape(-1)
    if flat.size:
        flat[draw(st.integers(0, flat.size - 1))] = draw(
            st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 7.0, 0.0])
        )
    return {**arrays, key: value}


def _np_time(arrays: dict[str, np.ndarray], draw: Callable) -> dict[str, np.ndarray]:
    t = arrays["t"]
    changed = draw(st.sampled_from([t * 1e3, t[::-1].copy(), t + 5e-6 * (np.arange(t.size) % 2)]))
    return {**arrays, "t": changed}


NPZ_DAMAGE = [_np_drop, _np_reshape, _np_dtype, _np_value, _np_time]


@pytest.mark.timeout(900)
def test_every_npz_mutation_keeps_the_contract(
    base: dict[str, object], tmp_path_factory: pytest.TempPathFactory
) -> None:
    original: dict[str, np.ndarray] = base["npz"]  # type: ignore[assignment]

    @_settings(24)
    @given(st.data())
    def mutated(data: st.DataObject) -> None:
        arrays = dict(original)
        for op in data.draw(st.lists(st.sampled_from(NPZ_DAMAGE), min_size=0, max_size=2)):
            if arrays:
                arrays = op(arrays, data.draw)
        path = tmp_path_factory.mktemp("npz") / "data.npz"
        with path.open("wb") as fh:
            np.savez(fh, allow_pickle=True, **arrays)
        raw = path.read_bytes()
        damage = data.draw(st.sampled_from(["none", "truncate", "flip", "npy", "text"]))
        if damage == "truncate":
            path.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
        elif damage == "flip":
            at = data.draw(st.integers(0, len(raw) - 1))
            path.write_bytes(raw[:at] + bytes([raw[at] ^ 0xA5]) + raw[at + 1 :])
        elif damage == "npy":
            with path.open("wb") as fh:
                np.save(fh, original["q"])
        elif damage == "text":
            path.write_text("t,q1,q2,tau1,tau2\n0,0,0,0,0\n")
        _check_contract(path, "NPZ")

    mutated()
    assert OUTCOMES["NPZ refused"] > 0
    assert OUTCOMES["NPZ accepted"] > 0
    print(dict(OUTCOMES))
