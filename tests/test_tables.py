"""The one CSV table reader: each bad input is one line naming the file and the problem."""
import pytest

from ftlab.errors import InputError
from ftlab.tables import read_table


@pytest.mark.parametrize("content, match", [
    (None, "a heights table not found"),
    ("", "not a readable CSV table"),
    ("time_s,h_grain_mm\n", "a heights table has no rows"),
    ("time_s, h_water_mm\n0,1\n", "column 'h_grain_mm' is missing for a heights table; "
                                  "expected time_s, h_grain_mm; columns found: time_s, h_water_mm"),
])
def test_bad_tables_say_what(tmp_path, content, match):
    p = tmp_path / "heights.csv"
    if content is not None:
        p.write_text(content)
    with pytest.raises(InputError, match=match) as exc:
        read_table(p, ("time_s", "h_grain_mm"), "a heights table")
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)


def test_folder_and_good_table(tmp_path):
    with pytest.raises(InputError, match="is a folder"):
        read_table(tmp_path, ("a",), "a table")
    p = tmp_path / "t.csv"
    p.write_text(" a , b\n1,2\n3,4\n")
    df = read_table(p, ("a", "b"), "a table")
    assert list(df.columns) == ["a", "b"] and df["b"].sum() == 6
