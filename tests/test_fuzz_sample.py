"""A seeded sample of the command-line fuzz run (benchmarks/fuzz_cli.py): 30 inputs, each a command's
base line with a numeric option set to a value no option accepts, must be refused in one line."""

import pytest

from benchmarks.fuzz_cli import INVALID_NUMBERS, classify, generate


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz")
    return [classify(argv, timeout=60.0) for argv in generate(30, 7, tmp, values=INVALID_NUMBERS)]


def test_every_invalid_number_is_refused_in_one_line(outcomes):
    bad = [(" ".join(r["argv"][:1] + r["argv"][-2:]), r["outcome"], r["stderr"]) for r in outcomes if r["outcome"] != "refused"]
    assert not bad
    assert {r["argv"][0] for r in outcomes} == {"evaluate", "map", "tune", "reproduce", "animate"}


def test_each_refusal_names_an_option(outcomes):
    for r in outcomes:
        option = next(t for t in reversed(r["argv"]) if t.startswith("--"))
        assert option in r["stderr"][0] or option.lstrip("-") in r["stderr"][0], (option, r["stderr"])
