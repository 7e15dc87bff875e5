"""The one number formatter of every report."""

from __future__ import annotations

import math

import numpy as np

from hmpo.formatting import MISSING, format_number


def test_a_number_has_its_digits_sign_and_unit():
    assert format_number(3.14159) == "3.14"
    assert format_number(2.5, 0) == "2" and format_number(np.float32(0.125), 3) == "0.125"
    assert format_number(4.21, 1, signed=True, unit="%") == "+4.2%"
    assert format_number(-0.5, 1, signed=True, unit=" m") == "-0.5 m"


def test_a_missing_number_is_a_dash_without_its_unit():
    for value in (None, math.nan, math.inf, -math.inf, np.float64("nan")):
        assert format_number(value, 1, signed=True, unit="%") == MISSING == "-"
