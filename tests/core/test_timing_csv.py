"""``timing.csv`` read back: its columns as arrays, and a malformed file refused by name."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from traction_control.analysis.timing_csv import TIMING_COLUMNS, read_timing
from traction_control.errors import TractionError


def test_the_columns_come_back_as_arrays(tmp_path: Path) -> None:
    path = tmp_path / "timing.csv"
    path.write_text(",".join(TIMING_COLUMNS) + "\n0.000000,nan,0.000000,1,1.500\n"
                    "0.005100,5.100,0.005000,0,nan\n", encoding="utf-8")
    timing = read_timing(path)
    assert timing["tick_s"].tolist() == [0.0, 0.0051]
    assert math.isnan(timing["interval_ms"][0]) and timing["interval_ms"][1] == 5.1
    assert timing["sample_time_s"].tolist() == [0.0, 0.005]
    assert timing["on_time"].tolist() == [True, False]
    assert timing["latency_ms"][0] == 1.5 and math.isnan(timing["latency_ms"][1])
    header_only = tmp_path / "empty.csv"
    header_only.write_text(",".join(TIMING_COLUMNS) + "\n", encoding="utf-8")
    assert read_timing(header_only)["tick_s"].size == 0


@pytest.mark.parametrize("text, message", [
    ("tick_s,on_time\n0.0,1\n", "expected the columns tick_s, interval_ms"),
    ("", "expected the columns"),
    (",".join(TIMING_COLUMNS) + "\n0.0,nan,0.0,yes,1.0\n", "a row is not 5 numbers"),
    (",".join(TIMING_COLUMNS) + "\n0.0,nan,0.0,1\n", "a row is not 5 numbers"),
    (",".join(TIMING_COLUMNS) + "\n" + "0.0,nan,0.0,1\n" * 5, "a row is not 5 numbers"),
    (",".join(TIMING_COLUMNS) + "\n0.0,nan,0.0,1,2.0\n0.0,nan,0.0,1\n", "a row is not 5"),
])
def test_a_malformed_file_is_refused_by_name(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TractionError, match=message) as info:
        read_timing(path)
    assert str(path) in str(info.value)
