"""The number and option validators every layer uses: one of each kind, each raising a
``ValueError`` that names the value and what is allowed."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

from maglev_gym.common.errors import quote

T = TypeVar("T")


def is_number(value: Any) -> bool:
    """True for an int or float that is not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_positive(name: str, value: Any, maximum: float | None = None) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number > 0 (and <=
    ``maximum`` when given: a sanity bound that keeps the work and the numbers finite)."""
    if not is_number(value) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {quote(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be at most {maximum:g}, got {quote(value)}")
    return float(value)


def check_nonnegative(name: str, value: Any, maximum: float | None = None) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number >= 0 (and <=
    ``maximum`` when given)."""
    if not is_number(value) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {quote(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be at most {maximum:g}, got {quote(value)}")
    return float(value)


def check_int(name: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int, or a ValueError unless it is an integer >= ``minimum`` (and <=
    ``maximum`` when given)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {quote(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be an integer <= {maximum}, got {quote(value)}")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """``value``, or a ValueError unless it is True or False."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {quote(value)}")
    return value


def check_range(name: str, value: Any) -> tuple[float, float]:
    """A half-width ``w`` (-> (-w, w)) or an explicit ``(low, high)``, both finite."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or not all(is_number(v) for v in value):
            raise ValueError(f"{name} must be a number or (low, high), got {quote(value)}")
        lo, hi = (float(v) for v in value)
    elif is_number(value):
        if value < 0:
            raise ValueError(f"{name} half-width must be >= 0, got {quote(value)}")
        lo, hi = -float(value), float(value)
    else:
        raise ValueError(f"{name} must be a number or (low, high), got {quote(value)}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"{name} needs finite low <= high, got {quote(value)}")
    return lo, hi


def check_number_or_range(name: str, value: Any, bound: float = 1e9) -> tuple[float, float]:
    """(low, high) of a finite number (low = high) or a finite ``(low, high)`` with low <= high,
    each within +-``bound`` (a sanity bound)."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or not all(is_number(v) for v in value):
            raise ValueError(f"{name} range must be (low, high), got {quote(value)}")
        lo, hi = float(value[0]), float(value[1])
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(f"{name} range needs finite low <= high, got {quote(value)}")
    elif not is_number(value) or not math.isfinite(value):
        raise ValueError(f"{name} must be a number or (low, high), both finite, got {quote(value)}")
    else:
        lo = hi = float(value)
    if max(abs(lo), abs(hi)) > bound:
        raise ValueError(f"{name} must lie within +-{bound:g}, got {quote(value)}")
    return lo, hi


def check_keys(what: str, value: Any, allowed: list[str], where: str = "") -> dict:
    """``value`` (a dict) if its keys are all in ``allowed``, else a ValueError
    ``unknown <what>(s) [...]<where>; allowed: [...]``."""
    unknown = sorted(set(value) - set(allowed), key=str)
    if unknown:
        raise ValueError(f"unknown {what}(s) {unknown}{where}; allowed: {allowed}")
    return value


def option_object(name: str, cls: type[T], value: Any) -> T | None:
    """A dataclass option given as an instance, None, or a dict of its fields (unknown keys, and
    the dataclass's own ValueError or TypeError, raise a ValueError naming ``name``)."""
    if value is None or isinstance(value, cls):
        return value
    allowed = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be None or a dict with keys from {allowed}, got {quote(value)}")
    check_keys(f"{name} key", value, allowed)
    try:
        return cls(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: {exc}") from None
