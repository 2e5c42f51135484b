"""Range checks for config fields, called from `__post_init__`: each raises a ValueError that
names the field, the value and what is allowed, e.g.
`Expect `TD3BCConfig.lr` > 0, actually: -0.001`."""

from __future__ import annotations

import math


def _fail(obj, name: str, allowed: str, value) -> None:
    raise ValueError(f"Expect `{type(obj).__name__}.{name}` {allowed}, actually: {value!r}")


def _number(obj, name: str):
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        _fail(obj, name, "to be a number", value)
    return value


def positive(obj, *names: str) -> None:
    for name in names:
        if not _number(obj, name) > 0:
            _fail(obj, name, "> 0", getattr(obj, name))


def non_negative(obj, *names: str) -> None:
    for name in names:
        if not _number(obj, name) >= 0:
            _fail(obj, name, ">= 0", getattr(obj, name))


def at_least(obj, name: str, low: int) -> None:
    if not _number(obj, name) >= low:
        _fail(obj, name, f">= {low}", getattr(obj, name))


def in_closed(obj, name: str, low: float, high: float) -> None:
    if not low <= _number(obj, name) <= high:
        _fail(obj, name, f"in [{low:g}, {high:g}]", getattr(obj, name))


def in_open(obj, name: str, low: float, high: float) -> None:
    if not low < _number(obj, name) < high:
        _fail(obj, name, f"in ({low:g}, {high:g})", getattr(obj, name))


def in_half_open(obj, name: str, low: float, high: float) -> None:
    """low < value <= high (e.g. a soft-update rate tau in (0, 1])."""
    if not low < _number(obj, name) <= high:
        _fail(obj, name, f"in ({low:g}, {high:g}]", getattr(obj, name))


def one_of(obj, name: str, allowed) -> None:
    value = getattr(obj, name)
    if value not in allowed:
        raise ValueError(f"unknown `{type(obj).__name__}.{name}` {value!r}; "
                         f"known: {', '.join(map(str, allowed))}")


def positive_sizes(obj, name: str) -> None:
    """A tuple of layer widths, each >= 1."""
    value = getattr(obj, name)
    if not isinstance(value, (tuple, list)) or not value or any(
            isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value):
        _fail(obj, name, "to be one or more positive integer widths", value)


def ordered(obj, low_name: str, high_name: str) -> None:
    """Two bounds with low < high (e.g. log_std_min < log_std_max)."""
    low, high = _number(obj, low_name), _number(obj, high_name)
    if not low < high:
        raise ValueError(f"Expect `{type(obj).__name__}.{low_name}` < `{high_name}` ({high!r}), "
                         f"actually: {low!r}")
