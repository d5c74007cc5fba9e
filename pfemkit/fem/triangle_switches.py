"""Triangle's command-line switches written so that Triangle cannot misread them.

Triangle reads the number after `a` (area) and `q` (angle) as the longest run of digits and
dots only: `a5e-05` is read as `a5` (then `e` is taken as another switch), so a 5e-5 m²
constraint would mesh at 5 m². Numbers are therefore written in plain fixed-point form,
with every digit of the float's shortest round-trip representation.
"""

from __future__ import annotations

import math
from decimal import Decimal


def fixed_point(value: float) -> str:
    """`value` (finite, > 0) in fixed-point notation: 5e-05 -> '0.00005', 1e16 -> '10000000000000000'."""
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"a Triangle switch needs a finite positive number, got {value!r}")
    # repr is the shortest string that reads back as the same float; Decimal keeps all of its digits
    text = format(Decimal(repr(float(value))), "f")
    return text.rstrip("0").rstrip(".") if "." in text else text


def quality_switches(min_angle: float, max_area: float) -> str:
    """`q<min_angle>a<max_area>`: the quality and area constraints of a mesh."""
    return f"q{fixed_point(min_angle)}a{fixed_point(max_area)}"
