import math

import numpy as np
import pytest

from mixed_traffic.drivers.data import DecisionData, DecisionDataError, parse_decisions, read_decisions, write_decisions

HEADER = "v_s,v_c,v_f,v_b,d,decision\n"


def test_rows_read_back_with_inf_gap_and_any_column_order(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("decision,d,v_b,v_f,v_c,v_s,episode\nK,10.0,12.5,12.0,5.5,5.0,0\n\nC,inf,12.5,12.5,5.56,5.56,1\n")
    data = read_decisions(path)
    assert len(data) == 2
    assert data.changed.tolist() == [False, True]
    assert data.d[0] == 10.0 and math.isinf(data.d[1])
    assert data.v_s.tolist() == [5.0, 5.56] and data.v_f.tolist() == [12.0, 12.5]


def test_written_decisions_read_back_exactly(tmp_path):
    rng = np.random.default_rng(1)
    d = rng.uniform(0, 60, 50)
    d[::5] = np.inf
    data = DecisionData(*(rng.uniform(0, 20, (4, 50))), d, rng.random(50) < 0.5)
    write_decisions(data, tmp_path / "d.csv", extra={"side": ["left"] * 50})
    back = read_decisions(tmp_path / "d.csv")
    for a, b in zip(data.situations, back.situations, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(back.changed, data.changed)
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "text, message",
    [
        ("v_s,v_c,v_f,d,decision\n1,1,1,1,K\n", "line 1: missing column v_b"),
        (HEADER + "1,1,1,1,1,K\n1,1,1,1,K\n", "line 3: missing column"),
        (HEADER + "1,1,1,1,1,K\n1,fast,1,1,1,K\n", "line 3: non-numeric v_c: 'fast'"),
        (HEADER + "1,1,1,1,1,K\n\n1,1,1,1,-0.5,C\n", "line 4: negative gap: d = -0.5"),
        (HEADER + "1,1,1,1,1,K\n1,1,1,1,2,X\n", "line 3: unknown decision 'X'"),
        (HEADER + "1,1,-2,1,1,K\n", "line 2: negative speed: v_f = -2"),
        (HEADER + "1,1,inf,1,1,K\n", "line 2: v_f must be a finite number"),
        (HEADER + "1,1,1,1,nan,K\n", "line 2: d must be a number >= 0"),
        ("", "line 1: empty file"),
    ],
)
def test_bad_rows_are_rejected_with_line_and_reason(text, message):
    with pytest.raises(DecisionDataError, match=message):
        parse_decisions(text, "x.csv")


def test_decision_with_spaces_is_accepted():
    data = parse_decisions(HEADER + "1,1,1,2, 3 , C\n")
    assert data.changed.tolist() == [True] and data.d.tolist() == [3.0]


def test_missing_file_is_a_data_error(tmp_path):
    with pytest.raises(DecisionDataError, match="cannot read"):
        read_decisions(tmp_path / "none.csv")


def test_a_spreadsheet_export_with_bom_and_crlf_reads(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbfv_s,v_c,v_f,v_b,d,decision\r\n5,5,6,12,10,C\r\n5,5,6,12,inf,K\r\n")
    data = read_decisions(path)
    assert data.changed.tolist() == [True, False] and data.d[0] == 10.0 and math.isinf(data.d[1])
