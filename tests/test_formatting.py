"""The one rule for numbers in tables and summaries (darlei/formatting.py)."""

from __future__ import annotations

import math

from darlei.formatting import duration, number


def test_a_number_that_rounds_to_zero_has_no_sign():
    assert number(-0.0004) == "0.000" and number(-0.0) == "0.000" and number(-1e-12, 1) == "0.0"
    assert number(-0.0005) == "-0.001" and number(-0.1234) == "-0.123" and number(-3, 0) == "-3"
    assert number(0.0004) == "0.000" and number(2.5, 1) == "2.5"


def test_missing_values_and_durations():
    assert number(None) == number(math.nan) == number(math.inf) == "-"
    assert duration(45) == "45 s" and duration(750) == "12.5 min" and duration(None) == "-"
