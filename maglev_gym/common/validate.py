"""The number and option validators every layer uses: one of each kind, each raising a
``ValueError`` that names the value and what is allowed."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

from maglev_gym.common.errors import quote

T = TypeVar("T")


SEED_LIMIT = 2**32
"""Seeds are integers 0 <= seed < 2**32 (what numpy's seeding takes)."""


def is_number(value: Any) -> bool:
    """True for an int or float that is not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite_float(value: Any) -> float | None:
    """``value`` as a float if it is a number (not a bool) that a float holds finitely, else
    None: NaN, the infinities and an int too large for a float (``10**400``) are not."""
    if not is_number(value):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def check_positive(name: str, value: Any, maximum: float | None = None) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number > 0 (and <=
    ``maximum`` when given: a sanity bound that keeps the work and the numbers finite)."""
    x = finite_float(value)
    if x is None or x <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {quote(value)}")
    if maximum is not None and x > maximum:
        raise ValueError(f"{name} must be at most {maximum:g}, got {quote(value)}")
    return x


def check_nonnegative(name: str, value: Any, maximum: float | None = None) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number >= 0 (and <=
    ``maximum`` when given)."""
    x = finite_float(value)
    if x is None or x < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {quote(value)}")
    if maximum is not None and x > maximum:
        raise ValueError(f"{name} must be at most {maximum:g}, got {quote(value)}")
    return x


def check_between(name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a float, or a ValueError unless it is a number with ``low <= value <=
    high`` (both finite)."""
    x = finite_float(value)
    if x is None or not low <= x <= high:
        raise ValueError(f"{name} must be a number in [{low:g}, {high:g}], got {quote(value)}")
    return x


def check_seed(name: str, value: Any) -> int:
    """``value``, or a ValueError unless it is an integer seed, 0 <= seed < ``SEED_LIMIT``."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < SEED_LIMIT:
        raise ValueError(f"{name} must be an integer from 0 to {SEED_LIMIT - 1} (0 <= seed < "
                         f"2**32), got {quote(value)}")
    return value


def check_seeds(name: str, value: Any, least: int = 1, most: int | None = None) -> list[int]:
    """``value`` as a list of distinct seeds (each as ``check_seed`` allows), at least ``least``
    and at most ``most`` of them; a ValueError naming ``name`` (and the bad item) if not."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{name} must be a list of seeds, got {quote(value)}")
    seeds = [check_seed(f"{name}[{i}]", s) for i, s in enumerate(value)]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{name} must hold distinct seeds, got {quote(value)}")
    if len(seeds) < least or (most is not None and len(seeds) > most):
        count = f"at least {least}" if most is None else f"{least} to {most}"
        raise ValueError(f"{name} must hold {count} distinct seeds, got {quote(value)}")
    return seeds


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
        bounds = [finite_float(v) for v in value]
    elif is_number(value):
        if value < 0:
            raise ValueError(f"{name} half-width must be >= 0, got {quote(value)}")
        half = finite_float(value)
        bounds = [None if half is None else -half, half]
    else:
        raise ValueError(f"{name} must be a number or (low, high), got {quote(value)}")
    lo, hi = bounds
    if lo is None or hi is None or lo > hi:
        raise ValueError(f"{name} needs finite low <= high, got {quote(value)}")
    return lo, hi


def check_number_or_range(name: str, value: Any, bound: float = 1e9) -> tuple[float, float]:
    """(low, high) of a finite number (low = high) or a finite ``(low, high)`` with low <= high,
    each within +-``bound`` (a sanity bound)."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or not all(is_number(v) for v in value):
            raise ValueError(f"{name} range must be (low, high), got {quote(value)}")
        low, high = finite_float(value[0]), finite_float(value[1])
        if low is None or high is None or low > high:
            raise ValueError(f"{name} range needs finite low <= high, got {quote(value)}")
        lo, hi = low, high
    else:
        x = finite_float(value)
        if x is None:
            raise ValueError(f"{name} must be a number or (low, high), both finite, got "
                             f"{quote(value)}")
        lo = hi = x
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


def check_string_keys(name: str, value: dict) -> dict:
    """``value`` if every key is a string (a keyword-argument name), else a ValueError naming
    the keys that are not."""
    bad = sorted((k for k in value if not isinstance(k, str)), key=repr)
    if bad:
        raise ValueError(f"{name} keys must be strings (parameter names), got non-string key(s) "
                         f"{quote(bad)} in {quote(value)}")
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
