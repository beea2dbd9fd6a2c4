"""Strict readers for YAML mappings: every error names the field and what is allowed."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rcvsim.util.errors import InputError
from rcvsim.util.numbers import cut, real_number, shown


class ScenarioError(InputError):
    """A scenario file, override or value is invalid; str(error) is a one-line message."""


class UnknownKeyError(ScenarioError):
    """A mapping holds a key its section does not have (a typo, or a key of another section)."""


class Fields:
    """Reads one mapping; call `done()` to reject keys nobody asked for."""

    def __init__(self, data: Any, where: str, *, accepted: Sequence[str]) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{where}: expected a mapping with keys {', '.join(accepted)}")
        unknown = [k for k in data if k not in accepted]
        if unknown:
            raise UnknownKeyError(f"{_join(where, cut(str(unknown[0])))}: unknown key; accepted: {', '.join(accepted)}")
        self._data = data
        self.where = where

    def has(self, key: str) -> bool:
        return key in self._data

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self._data:
            if default is ...:
                raise ScenarioError(f"{_join(self.where, key)}: missing")
            return default
        return self._data[key]

    def at(self, key: str) -> str:
        return _join(self.where, key)

    def number(self, key: str, default: Any = ..., *, minimum: float | None = None,
               maximum: float | None = None, positive: bool = False) -> float:
        return check_number(self.raw(key, default), self.at(key), minimum=minimum,
                            maximum=maximum, positive=positive)

    def integer(self, key: str, default: Any = ..., *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{self.at(key)}: expected an integer, got {shown(value)}")
        if minimum is not None and value < minimum:
            raise ScenarioError(f"{self.at(key)}: must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise ScenarioError(f"{self.at(key)}: must be <= {maximum}, got {value}")
        return value

    def string(self, key: str, default: Any = ..., *, choices: Sequence[str] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise ScenarioError(f"{self.at(key)}: expected a string, got {shown(value)}")
        if choices is not None and value not in choices:
            raise ScenarioError(f"{self.at(key)}: unknown {shown(value)}; accepted: {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise ScenarioError(f"{self.at(key)}: expected true or false, got {shown(value)}")
        return value

    def numbers(self, key: str, default: Any = ..., *, positive: bool = False) -> tuple[float, ...]:
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, (list, tuple)) or not value:
            raise ScenarioError(f"{self.at(key)}: expected a list of numbers, got {shown(value)}")
        return tuple(check_number(v, f"{self.at(key)}[{i}]", positive=positive) for i, v in enumerate(value))

    def section(self, key: str, *, accepted: Sequence[str], default: Any = ...) -> Fields:
        return Fields(self.raw(key, default), self.at(key), accepted=accepted)


def check_number(value: Any, where: str, *, minimum: float | None = None,
                 maximum: float | None = None, positive: bool = False) -> float:
    return real_number(value, name=where, error=ScenarioError, positive=positive,
                       minimum=minimum, maximum=maximum)


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key
