"""softmpc.ident.data: malformed, hostile and irregular data files are refused with one
clear DataError naming the file, or read exactly as docs/identification.md promises."""

from __future__ import annotations

import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import softmpc
from softmpc.errors import DataError, SoftMPCWarning
from softmpc.ident import fit, load_records
from softmpc.ident.data import JITTER, check_sampling_period

ARM = softmpc.PAPER_ARM
HEADER = "t,q1,q2,tau1,tau2"


def _rows(n: int = 60, period: float = 1e-3) -> list[str]:
    rng = np.random.default_rng(7)
    return [
        f"{k * period!r},{0.1 * np.sin(k / 9):.9g},{rng.normal(0, 1e-3):.9g},{0.01:g},{0.0:g}"
        for k in range(n)
    ]


def _write(tmp_path: Path, lines: list[str], name: str = "log.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_well_formed_csv_is_read_exactly(tmp_path: Path) -> None:
    rows = _rows()
    (record,) = load_records(_write(tmp_path, [HEADER, *rows]), ARM)
    expected = np.array([[float(c) for c in row.split(",")] for row in rows])
    np.testing.assert_array_equal(record.t, expected[:, 0])
    np.testing.assert_array_equal(record.q, expected[:, 1:3])
    np.testing.assert_array_equal(record.u, expected[:, 3:5])
    np.testing.assert_allclose(record.period, 1e-3, rtol=1e-12)


def test_byte_order_mark_blank_lines_and_quoted_names_change_nothing(tmp_path: Path) -> None:
    rows = _rows()
    plain = load_records(_write(tmp_path, [HEADER, *rows], "plain.csv"), ARM)[0]
    quoted = '"t","q1","q2","tau1","tau2"'
    lines = ["\ufeff" + quoted, "", *rows[:30], "   ", *rows[30:], "", ""]
    (other,) = load_records(_write(tmp_path, lines, "messy.csv"), ARM)
    np.testing.assert_array_equal(other.q, plain.q)
    np.testing.assert_array_equal(other.t, plain.t)


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda r: [*r[:5], '"' + r[5], *r[6:]], r"log.csv: malformed CSV at row 7: a quoted"),
        (
            lambda r: [*r[:5], r[5].replace(",", "," + "9" * 200_000, 1), *r[6:]],
            r"log.csv: malformed CSV at row 7 .*field larger than field limit",
        ),
        (lambda r: [*r[:5], r[5].replace(",", ",1e3\x00", 1), *r[6:]], r"log.csv: .*row 7"),
        (lambda r: [*r[:5], "0.005,x,0,0,0", *r[6:]], r"row 7, column q1: expected a number"),
    ],
    ids=["stray quote", "oversized cell", "NUL byte", "text"],
)
def test_malformed_cells_are_refused_naming_the_row(tmp_path: Path, mutate, match) -> None:
    with pytest.raises(DataError, match=match):
        load_records(_write(tmp_path, [HEADER, *mutate(_rows())]), ARM)


def test_a_column_named_twice_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="column q1 appears twice"):
        load_records(_write(tmp_path, ["t,q1,q1,q2,tau1,tau2", "0,0,0,0,0,0"]), ARM)


def test_a_row_copied_5_us_later_is_refused_as_a_near_duplicate(tmp_path: Path) -> None:
    """A copied row passed the interval check as jitter and shifted the replay by a period
    from there on (issue 32); an interval below half a period is never jitter."""
    rows = _rows()
    cells = rows[40].split(",")
    copy = ",".join([repr(float(cells[0]) + 5e-6), *cells[1:]])
    with pytest.raises(
        DataError, match=r"near-duplicate time stamps: the interval after t = 0.04 s"
    ):
        load_records(_write(tmp_path, [HEADER, *rows[:41], copy, *rows[41:]]), ARM)


def test_times_that_drift_off_a_uniform_grid_are_refused(tmp_path: Path) -> None:
    """Every interval is within 1 % of the median, but the clock slows halfway: the later
    samples are several periods off the grid the replay uses."""
    intervals = np.r_[np.full(200, 1e-3), np.full(200, 1.009e-3)]
    t = np.concatenate(([0.0], np.cumsum(intervals)))
    rows = [f"{float(tk)!r},0,0,0,0" for tk in t]
    with pytest.raises(DataError, match=r"drift off a uniform grid"):
        load_records(_write(tmp_path, [HEADER, *rows]), ARM)


def test_jitter_around_the_grid_is_accepted_and_replayed_on_it(tmp_path: Path) -> None:
    k = np.arange(400)
    t = k * 1e-3 + 0.4 * JITTER * 1e-3 * np.sin(k)
    rows = [f"{float(tk)!r},0,0,0,0" for tk in t]
    (record,) = load_records(_write(tmp_path, [HEADER, *rows]), ARM)
    np.testing.assert_allclose(record.period, 1e-3, rtol=1e-4)


def test_a_lone_sample_between_gaps_is_left_out_with_a_warning(tmp_path: Path) -> None:
    rows = [*_rows(), "1e300,0,0,0,0"]
    with pytest.warns(SoftMPCWarning, match=r"log.csv: 1 stretch\(es\) of fewer than 3 samples"):
        (record,) = load_records(_write(tmp_path, [HEADER, *rows]), ARM)
    assert record.t.shape[0] == 60


@pytest.mark.parametrize(
    ("header", "cell", "match"),
    [
        (HEADER, (30, 1, "1e300"), r"q1 = 1e\+300 rad at sample 30 .* beyond a full circle"),
        (HEADER, (30, 2, "20"), r"q2 = 20 rad .*angles in degrees"),
        (f"{HEADER},dq1,dq2", (3, 5, "1e300"), r"dq1 = 1e\+300 rad/s .*full circle in one"),
        (HEADER, (30, 0, "inf"), "time must be finite"),
        (HEADER, (30, 3, "nan"), r"tau1 is not finite"),
    ],
)
def test_implausible_and_non_finite_values_are_refused(
    tmp_path: Path, header: str, cell: tuple[int, int, str], match: str
) -> None:
    extra = header.count(",") - HEADER.count(",")
    table = [row.split(",") + ["0"] * extra for row in _rows()]
    row, column, value = cell
    table[row][column] = value
    with pytest.raises(DataError, match=match):
        load_records(_write(tmp_path, [header, *(",".join(r) for r in table)]), ARM)


def test_time_in_milliseconds_is_refused_before_any_simulation(tmp_path: Path) -> None:
    """Read as seconds, a 1 kHz log in milliseconds is a 1000 s replay per evaluation."""
    rows = [f"{k!r},0,0,0.01,0" for k in range(2000)]
    start = time.perf_counter()
    with pytest.raises(DataError, match=r"sampling period is 1 s, .*times in milliseconds"):
        fit(_write(tmp_path, [HEADER, *rows]), ARM, ("stiffness:shared",))
    assert time.perf_counter() - start < 10.0
    records = load_records(_write(tmp_path, [HEADER, *_rows()], "ok.csv"), ARM)
    check_sampling_period(records, ARM)  # 1 ms: fine


# NPZ archives


@pytest.fixture
def archive(tmp_path: Path) -> Path:
    return softmpc.simulate(
        softmpc.CurvatureDynamics(ARM),
        softmpc.PID(dt=1e-3),
        lambda t: np.array([0.1, 0.0]),
        t_final=0.05,
    ).save_npz(tmp_path / "run.npz")


def test_an_npz_of_any_writer_with_t_q_and_tau_is_read(archive: Path, tmp_path: Path) -> None:
    (record,) = load_records(archive, ARM)
    own = tmp_path / "own.npz"
    np.savez(own, t=record.t, q=record.q, tau=record.u)
    (again,) = load_records(own, ARM)
    np.testing.assert_array_equal(again.q, record.q)
    assert again.dq is None
    assert record.dq is not None


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda p: p.write_bytes(p.read_bytes()[:300]), r"run.npz: not a readable NPZ archive"),
        (lambda p: p.write_bytes(b"hello, world"), r"run.npz: not a readable NPZ archive"),
        (
            lambda p: (
                np.save(p.with_suffix(".npy"), np.zeros(3)) or p.with_suffix(".npy").replace(p)
            ),
            r"run.npz: a single NPY array, not an NPZ archive",
        ),
        (
            lambda p: np.savez(p, t=np.arange(5.0), q=np.zeros((3, 7)), tau=np.zeros(5)),
            r"run.npz: expected t \(N,\), q \(N, 2\)",
        ),
        (lambda p: np.savez(p, t=np.arange(5.0), q=np.zeros((5, 2))), r"missing array\(s\) tau"),
        (
            lambda p: np.savez(p, t=np.array(["a", "b"]), q=np.zeros((2, 2)), tau=np.zeros((2, 2))),
            r"array t must hold real numbers, got <U1",
        ),
        (
            lambda p: np.savez(
                p, t=np.arange(3.0), q=np.zeros((3, 2), complex), tau=np.zeros((3, 2))
            ),
            r"array q must hold real numbers, got complex128",
        ),
    ],
    ids=["truncated", "not a zip", "an NPY", "wrong shapes", "no input", "text", "complex"],
)
def test_damaged_or_foreign_npz_archives_are_refused(archive: Path, damage, match) -> None:
    damage(archive)
    with pytest.raises(DataError, match=match):
        load_records(archive, ARM)


def test_an_npz_with_a_bad_checksum_is_refused(archive: Path, tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.npz"
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(corrupt, "w") as target:
        for info in source.infolist():
            data = bytearray(source.read(info))
            if info.filename == "q.npy":
                data[-1] ^= 0xFF
            target.writestr(info, bytes(data))
        target.getinfo("q.npy").CRC ^= 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DataError, match=r"corrupt.npz: .*q"):
            load_records(corrupt, ARM)
