"""The recovery fields read exactly as typed, with a sentence for each bad one."""

import numpy as np
import pytest

from snakeshape.console.inputs import format_metres, read_plan_inputs
from snakeshape.console.plots import finite_range, scales


def test_signs_and_values_are_kept(robot):
    got = read_plan_inputs(robot, "3", "7", "0.25", "-0", "-0.05")
    assert got.ok and got.target == (0.25, -0.0, -0.05)
    assert (got.part.front_wheel, got.part.rear_wheel) == (3, 7)
    assert read_plan_inputs(robot, " 2 ", "6", "−0.1", "0", "0.2").target == (-0.1, 0.0, 0.2)
    tail = read_plan_inputs(robot, "5", "9", "0.3", "0", "0.15")  # a part ending at the tail
    assert tail.ok and tail.part.tail
    assert format_metres(-0.05) == "-0.050"


@pytest.mark.parametrize(
    "fields, field, words",
    [
        (("7", "3", "0.25", "0", "0.25"), "wheels", "front < rear"),
        (("3", "10", "0.25", "0", "0.25"), "wheels", "rear_wheel"),
        (("three", "7", "0.25", "0", "0.25"), "Front-end wheel", "not a wheel number"),
        (("3", "7", "abc", "0", "0.25"), "p_st x", "not a number"),
        (("3", "7", "0.25", "nan", "0.25"), "p_st y", "not a finite number"),
        (("3", "7", "0.25", "0", "5"), "p_st z", "within ±2 m"),
        (("3", "7", "0.25", "0", "-"), "p_st z", "not a number"),
    ],
)
def test_bad_fields_are_named_and_nothing_is_used(robot, fields, field, words):
    got = read_plan_inputs(robot, *fields)
    assert not got.ok and words in got.problems[field]
    if field.startswith("p_st"):
        assert got.target is None  # no last valid value behind the operator's back
    else:
        assert got.part is None


def test_plot_scales_are_seconds_and_finite():
    y = np.array([np.nan, np.nan, 0.2, 0.1, np.nan])
    lo, hi = finite_range(y)
    assert lo <= 0.0 and 0.2 < hi < 0.3
    assert finite_range(np.full(4, np.nan)) == (0.0, 1.0)
    sc = scales(y=y)
    assert sc["x"] == {"time": False} and sc["y"]["auto"] is False
    assert all(np.isfinite(sc["y"]["range"]))


def test_further_parts_are_read_as_typed(robot):
    from snakeshape.console.inputs import MORE_FIELD, format_more_parts, read_plan_inputs

    got = read_plan_inputs(robot, "1", "4", "0.18", "0", "0.25", "5-8 @ 0.09, 0, -0.05")
    assert got.ok and len(got.more) == 1
    part, target = got.more[0]
    assert (part.front_wheel, part.rear_wheel) == (5, 8) and target == (0.09, 0.0, -0.05)
    assert format_more_parts(got.more) == "5-8 @ 0.090, 0.000, -0.050"
    assert read_plan_inputs(robot, "1", "4", "0.18", "0", "0.25", "  ").more == ()
    for text, words in [
        ("5-8", "needs a target"),
        ("5 @ 0, 0, 0", "not wheels like 5-8"),
        ("5-8 @ 0, 0", "not three numbers"),
        ("5-8 @ 0, abc, 0", "not a number"),
        ("4-7 @ 0, 0, 0.1", "disjoint"),
        ("5-10 @ 0, 0, 0.1", "rear_wheel"),
        ("5-9 @ 0, 0, 0.1", "one-part control only"),  # a tail part, as a further part
    ]:
        bad = read_plan_inputs(robot, "1", "4", "0.18", "0", "0.25", text)
        assert not bad.ok and bad.more == () and words in bad.problems[MORE_FIELD], text
