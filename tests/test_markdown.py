"""Markdown tables: escaped cells, one row per row, the header's column count."""

import re

import pytest

from furuta_jax.output.markdown import EMPTY, cell, table


def _cells(line: str) -> list[str]:
    # How GitHub-flavoured Markdown splits a row: at every '|' not preceded by a backslash.
    parts = re.split(r"(?<!\\)\|", line.strip())
    return [p.strip() for p in parts[1:-1]]


def test_pipe_in_a_cell_stays_in_its_cell():
    text = table(["angle", "index", "value"], [["|x|", "IAE", 1.5], ["phi2", "max |u|", None]])
    lines = text.split("\n")
    assert len(lines) == 4  # header, rule, two rows
    assert all(len(_cells(line)) == 3 for line in lines)
    assert _cells(lines[2]) == [r"\|x\|", "IAE", "1.5"]
    assert _cells(lines[3]) == ["phi2", r"max \|u\|", EMPTY]
    assert lines[1] == "|---|---|---|"


def test_cell_escaping():
    assert cell(None) == EMPTY
    assert cell(r"already \| escaped") == r"already \| escaped"
    assert cell("two\nlines") == "two lines"
    assert cell(3) == "3"


def test_row_length_must_match_header():
    with pytest.raises(ValueError, match="row 0 has 2 cells, the header 3"):
        table(["a", "b", "c"], [["1", "2"]])
