"""The shared helpers behind error lines and JSON outputs (rcvsim.util.numbers.one_line,
rcvsim.util.files.jsonable)."""

from __future__ import annotations

import json
import math

import numpy as np

from rcvsim.util.files import jsonable
from rcvsim.util.numbers import MESSAGE_CHARS_MAX, one_line


def test_one_line_joins_whitespace_and_cuts_with_an_ellipsis():
    assert one_line("a\n  b\tc ") == "a b c"
    assert one_line("x" * MESSAGE_CHARS_MAX) == "x" * MESSAGE_CHARS_MAX
    cut = one_line("x" * (MESSAGE_CHARS_MAX + 1))
    assert len(cut) == MESSAGE_CHARS_MAX and cut.endswith("…")
    assert one_line("   ") == ""


def test_jsonable_gives_plain_json_data():
    value = {"a": math.nan, "b": (1, np.int64(2), np.float64(0.5), math.inf), 3: {"c": [np.bool_(True)]}}
    assert jsonable(value) == {"a": None, "b": [1, 2, 0.5, None], "3": {"c": [True]}}
    assert json.dumps(jsonable({"x": np.float64(0.1)})) == json.dumps({"x": 0.1})
