"""The studies' one number formatter and table writer (softmpc.analysis.markdown)."""

from __future__ import annotations

import math

import pytest

from softmpc.analysis.markdown import number, table
from softmpc.errors import InvalidParameterError


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.0, "0.000"),
        (0.0246546, "0.025"),
        (1e-3, "0.001"),
        (-3.0005, "-3.001"),
        (141.3966691, "141.397"),  # the paper's target tip [mm]: decimals up to 10^4
        (9999.0, "9999.000"),
        (2.3589820e-4, "2.36e-04"),
        (-6.1553657e-05, "-6.16e-05"),
        (25000.0, "2.50e+04"),
        (None, "n/a"),
        (math.nan, "nan"),
        (-math.inf, "-inf"),
        ([0.0246546, 2.3589820e-4], "0.025, 2.36e-04"),
        ((), ""),
    ],
)
def test_auto_notation(value: object, text: str) -> None:
    assert number(value) == text


def test_fixed_and_significant_notations() -> None:
    assert number(0.31419, "fixed") == "0.314"
    assert number(38.287689, "fixed", 2) == "38.29"
    assert number([150000.0 / 1e3, 44089.7 / 1e3], "fixed", 0) == "150, 44"
    assert number(669.924, "significant") == "670"
    assert number(1.5097659e-05, "significant") == "1.51e-05"
    assert number([39.33000028, 136.70952144], "significant", 4) == "39.33, 136.7"
    assert number(1e-6, "significant", 6) == f"{1e-6:g}"  # 6 digits: Python's g
    assert number(math.inf, "fixed") == "inf"
    with pytest.raises(InvalidParameterError, match="notation must be one of 'auto'"):
        number(1.0, "engineering")  # type: ignore[arg-type]


def test_table_lines() -> None:
    lines = table(
        ["controller", "RMS [rad]", "stable"], [["MPC", "0.046", "yes"], ["PID", "", "no"]], "lrl"
    )
    assert lines == [
        "| controller | RMS [rad] | stable |",
        "|---|---:|---|",
        "| MPC | 0.046 | yes |",
        "| PID | | no |",  # an empty cell stays one space wide
    ]
    assert table(["a", "b"], [])[1] == "|---|---|"
    with pytest.raises(InvalidParameterError, match="align must be 2 letters l or r"):
        table(["a", "b"], [], "lc")
    with pytest.raises(InvalidParameterError, match=r"a table row must have 2 cells, got 1"):
        table(["a", "b"], [["x"]])
