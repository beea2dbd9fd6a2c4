"""requirements/lock.txt: exact pins, and every dependency pyproject.toml names is pinned at a
version its range allows (a lock outside the ranges would install what a library user cannot)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from tool_modules import load_tool

ROOT = Path(__file__).resolve().parent.parent


LOCK = load_tool("lock")
PINS = LOCK.parse((ROOT / "requirements" / "lock.txt").read_text())
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _requirements() -> list[Requirement]:
    names = list(PROJECT["dependencies"])
    for extra in ("test", "gym", "ray", "qp", "bench"):
        names += PROJECT["optional-dependencies"][extra]
    return [Requirement(text) for text in names]


@pytest.mark.parametrize("requirement", _requirements(), ids=str)
def test_each_dependency_is_pinned_inside_its_range(requirement):
    name = requirement.name.lower().replace("_", "-")
    assert name in PINS, f"{name} is not in requirements/lock.txt (make lock)"
    assert requirement.specifier.contains(PINS[name], prereleases=True), (name, PINS[name], str(requirement.specifier))


def test_the_lock_names_its_python_and_date():
    header = (ROOT / "requirements" / "lock.txt").read_text().splitlines()[:3]
    assert any("Python 3." in line and "make lock" in " ".join(header) for line in header)


def test_a_line_that_is_not_an_exact_pin_is_refused():
    with pytest.raises(SystemExit, match=r"lock: not an exact pin: 'numpy>=2' \(expected name==version\)"):
        LOCK.parse("numpy>=2\n")
