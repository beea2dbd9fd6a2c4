"""One check for every real-number argument and scenario field in rcvsim.

Each caller raises its own error class (PathError, ScenarioError, ...) so that a user's
`except` stays specific, but the messages are the same everywhere:

    <name>: expected a number, got '5'
    <name>: must be finite, got nan
    <name>: must be > 0, got -1.0          (positive=True)
    <name>: must be >= 0, got -1.0         (nonnegative=True, or minimum=0)
    <name>: must be <= 1, got 1.5          (maximum=1)

The offending value is shown as given (repr, cut to SHOWN_CHARS_MAX characters), so a YAML
integer reads back as written.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# The message helpers live in rcvsim.util.text (no numpy); here for the modules that take them from here.
from rcvsim.util.text import MESSAGE_CHARS_MAX, PATH_CHARS_MAX, SHOWN_CHARS_MAX, cut, one_line, shown

__all__ = ["MESSAGE_CHARS_MAX", "PATH_CHARS_MAX", "SHOWN_CHARS_MAX", "cut", "one_line", "real_number", "shown"]


def real_number(value: Any, *, name: str, error: type[Exception], positive: bool = False,
                nonnegative: bool = False, minimum: float | None = None,
                maximum: float | None = None) -> float:
    """float(value) if it is a finite real number within the bounds, else raise error(message).

    Booleans are rejected (YAML reads `yes` as True); numpy scalars are accepted.
    """
    if isinstance(value, (np.integer, np.floating)):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f"{name}: expected a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:   # an integer beyond the float range
        raise error(f"{name}: must be finite, got {shown(value)}") from None
    if not math.isfinite(number):
        raise error(f"{name}: must be finite, got {shown(value)}")
    if positive and number <= 0.0:
        raise error(f"{name}: must be > 0, got {shown(value)}")
    if nonnegative and number < 0.0:
        raise error(f"{name}: must be >= 0, got {shown(value)}")
    if minimum is not None and number < minimum:
        raise error(f"{name}: must be >= {minimum:g}, got {shown(value)}")
    if maximum is not None and number > maximum:
        raise error(f"{name}: must be <= {maximum:g}, got {shown(value)}")
    return number
