"""bench.tune.space: the search space comes from the firmware's own parameter table."""
from __future__ import annotations

import math

import pytest

from bench.hil.paper import PAPER
from bench.tune.space import WHAT, SpaceError, TableRow, dimension, firmware_table, search_space


@pytest.fixture(scope="module")
def table():
    return firmware_table()


def test_every_tuned_parameter_is_in_the_firmware_table(table):
    missing = [n for n in WHAT["all"] if n not in table]
    assert not missing, f"parameters bench tune searches but the firmware does not have: {missing}"


def test_the_space_holds_the_firmware_default_and_the_paper_value(table):
    references = {n: PAPER[n] for n in WHAT["all"] if n in PAPER}
    for dim in search_space(WHAT["all"], references, table=table):
        row = table[dim.name]
        assert row.low <= dim.low <= dim.high <= row.high, f"{dim} leaves the firmware's range {row}"
        for value in (row.default, references.get(dim.name, row.default)):
            assert dim.low <= value <= dim.high, f"{dim.name}: {value} outside the searched {dim.low}..{dim.high}"


def test_parameters_spanning_decades_are_searched_on_a_log_scale(table):
    space = {d.name: d for d in search_space(WHAT["all"], {n: PAPER[n] for n in WHAT["all"] if n in PAPER},
                                             table=table)}
    for name in ("Q_ANGLE", "Q_GYRO", "R_ANGLE", "PID_P", "PID_I", "PID_D"):
        assert space[name].log, f"{name} spans decades in the firmware's table but is searched linearly"
    for name in ("TRIM_RATE", "TRIM_BRAKE"):
        assert not space[name].log, f"{name} (0..{space[name].high}) is searched on a log scale"
        assert (space[name].low, space[name].high) == (table[name].low, table[name].high), (
            f"{name} is not searched over the firmware's whole range: {space[name]}")


def test_a_gain_from_zero_is_searched_from_the_references_over_the_span_to_times_it():
    row = TableRow("GAIN", "", 9, default=10.0, low=0.0, high=1e6)
    dim = dimension(row, references=(40.0,), span=100.0)
    assert dim.log and math.isclose(dim.low, 0.1) and math.isclose(dim.high, 4000.0), f"{dim}"
    capped = dimension(TableRow("GAIN", "", 9, default=10.0, low=0.0, high=200.0), span=100.0)
    assert capped.log and capped.high == 200.0, f"the table's upper bound does not cap the range: {capped}"


def test_a_positive_range_over_decades_is_searched_whole():
    dim = dimension(TableRow("Q", "", 9, default=1e-3, low=1e-7, high=10.0), references=(0.05,))
    assert dim.log and (dim.low, dim.high) == (1e-7, 10.0), f"not the table's whole range: {dim}"


def test_integer_parameters_stay_integers():
    dim = dimension(TableRow("N", "", 1, default=16.0, low=1.0, high=64.0))
    assert dim.integer and not dim.log, f"a UINT8 parameter of 1..64 became {dim}"


def test_unknown_and_repeated_names_are_refused_with_what_there_is(table):
    with pytest.raises(SpaceError, match="unknown parameter 'Q_ANGEL': the firmware has .*Q_ANGLE"):
        search_space(("Q_ANGEL",), table=table)
    with pytest.raises(SpaceError, match="named twice"):
        search_space(("Q_ANGLE", "Q_ANGLE"), table=table)


def test_a_range_with_nothing_to_search_is_refused():
    with pytest.raises(SpaceError, match="leaves nothing to search"):
        dimension(TableRow("FIXED", "", 9, default=1.0, low=1.0, high=1.0))
    with pytest.raises(SpaceError, match="span"):
        dimension(TableRow("Q", "", 9, default=1.0, low=1e-6, high=1.0), span=float("nan"))
