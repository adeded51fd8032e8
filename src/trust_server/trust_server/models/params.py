"""Declared model parameters and their one-line validation errors.

Each model lists its parameters as ``PARAMS = {name: Number(...) | Choice(...) | Flag(...)}``
(a plugin adds ``default=``); the registry (``models.create_model``) checks a
config section against it, so a
bad value reads e.g. ``config: models.ect.alpha_base must be a number in
[0, 1] (got 2)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mhmr_common.config import ConfigError


@dataclass(frozen=True)
class Number:
    """A finite number (or integer) in an interval; ``None`` bounds are open-ended."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    #: what the parameter is when the config does not set it: required of a
    #: plugin, whose defaults cannot live in our config/models/ (SPEC section 10)
    default: float | None = None

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        if self.lo is not None and self.hi is not None:
            return f"{kind} in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{kind} {'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{kind} {'<' if self.hi_open else '<='} {self.hi:g}"
        return kind

    def ok(self, value: Any) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            return False
        return True


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of strings (e.g. ECT's ``performance_signal``)."""

    choices: tuple[str, ...]
    #: as Number.default: what the parameter is when the config does not set it
    default: str | None = None

    def describe(self) -> str:
        return "one of " + ", ".join(self.choices)

    def ok(self, value: Any) -> bool:
        return isinstance(value, str) and value in self.choices


@dataclass(frozen=True)
class Flag:
    """A boolean switch (e.g. ECT's ``adaptive_rate``). YAML's true/false
    only: 0/1 or "yes" strings are refused, so a typo cannot flip a switch."""

    #: as Number.default: what the parameter is when the config does not set it
    default: bool | None = None

    def describe(self) -> str:
        return "true or false"

    def ok(self, value: Any) -> bool:
        return isinstance(value, bool)


def check_params(model: str, params: Any, spec: dict[str, Number | Choice | Flag]) -> dict[str, Any]:
    """Return ``params`` as a plain dict, or raise ConfigError naming the first problem."""
    where = f"models.{model}"
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise ConfigError(f"config: {where} must be a mapping of parameter -> value (got {params!r})")
    unknown = sorted(set(params) - set(spec))
    if unknown:
        allowed = ", ".join(sorted(spec)) or "none"
        raise ConfigError(f"config: unknown key {where}.{unknown[0]} (allowed: {allowed})")
    for key, rule in spec.items():
        if key not in params:
            raise ConfigError(f"config: missing key {where}.{key} (needs {rule.describe()})")
        if not rule.ok(params[key]):
            raise ConfigError(f"config: {where}.{key} must be {rule.describe()} (got {params[key]!r})")
    return dict(params)
