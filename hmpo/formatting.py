"""How hmpo writes a number in a report: the evaluation's tables and claims, the closed loop's,
``REPORT.md`` and ``hmpo inspect``'s motion lines all go through :func:`format_number`, so a
missing value reads the same everywhere.
"""

from __future__ import annotations

import math

# What a table shows for a number that is not there (not measured, no samples, NaN).
MISSING = "-"


def format_number(
    value: float | None, digits: int = 2, signed: bool = False, unit: str = ""
) -> str:
    """``value`` with ``digits`` decimals (and its sign when ``signed``), then ``unit``;
    :data:`MISSING`, without the unit, for None, NaN or an infinite value."""
    if value is None or not math.isfinite(value):
        return MISSING
    return f"{value:{'+' if signed else ''}.{digits}f}{unit}"
