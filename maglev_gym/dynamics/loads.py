"""Disturbance loads f_d(t) [N], positive downward as in the paper (a positive load opens the gap).

A load is a small frozen dataclass. Every parameter is either a number or a ``(low, high)``
range; ranged parameters are drawn uniformly once per episode in ``draw(rng)`` from the env's
``np_random`` (never re-drawn during an episode). ``force_n(t, p)`` is vectorized: ``t`` and the
drawn parameters ``p`` may be floats or arrays of one shape (the batched env uses per-env arrays);
``force_n(t, p, xp=jax.numpy)`` computes the same with JAX (``maglev_gym.jax``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from maglev_gym.common.validate import check_keys, check_number_or_range

Param = float | tuple[float, float]

MIN_POSITIVE = 1e-6
"""Smallest value of a positive load parameter (a ramp time [s], a frequency [Hz])."""

MAX_FREQUENCY_HZ = 1e4
"""Largest load frequency: 10 kHz, far above the 500 Hz Nyquist rate of the 1 ms control period."""


def _bounds(value: Param) -> tuple[float, float]:
    if isinstance(value, (list, tuple)):
        return float(value[0]), float(value[1])
    return float(value), float(value)


@dataclass(frozen=True)
class Load:
    """Base class: parameter validation, per-episode drawing and the capacity bound."""

    name: ClassVar[str] = "base"
    positive: ClassVar[tuple[str, ...]] = ()  # parameters that must be > 0
    paper_choice: ClassVar[str] = ""
    """Where the load comes from in the paper, or what maglev-gym chose where it is silent
    (the reproduction report prints it)."""

    def __post_init__(self) -> None:
        cls = type(self).__name__
        for f in fields(self):
            value = getattr(self, f.name)
            check_number_or_range(f"{cls}.{f.name}", value)
            if f.name in self.positive and _bounds(value)[0] < MIN_POSITIVE:
                raise ValueError(f"{cls}.{f.name} must be >= {MIN_POSITIVE:g}, got {value!r}")
            if f.name == "frequency_hz" and _bounds(value)[1] > MAX_FREQUENCY_HZ:
                raise ValueError(f"{cls}.{f.name} must be <= {MAX_FREQUENCY_HZ:g} Hz, got {value!r}")
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(value))
            if f.name in self.positive and _bounds(value)[0] <= 0:
                raise ValueError(f"{cls}.{f.name} must be > 0, got {value!r}")

    @functools.cached_property
    def ranges(self) -> tuple[tuple[str, float, float], ...]:
        """(name, low, high) of each parameter in field order (equal ends: fixed)."""
        return tuple((f.name, *_bounds(getattr(self, f.name))) for f in fields(self))

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """The episode's parameters: fixed ones as given, ranged ones drawn uniformly."""
        return {name: float(rng.uniform(lo, hi)) if hi > lo else lo
                for name, lo, hi in self.ranges}

    def force_n(self, t_s, p: dict, xp=np):  # pragma: no cover - abstract
        """The force [N] at times ``t_s`` for the drawn parameters ``p`` (array module ``xp``)."""
        raise NotImplementedError

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        raise NotImplementedError


@dataclass(frozen=True)
class NoLoad(Load):
    """No disturbance: f_d = 0."""

    name: ClassVar[str] = "none"
    paper_choice: ClassVar[str] = "No disturbance (not a paper scenario)."

    def force_n(self, t_s, p: dict, xp=np):
        """The force [N] at times ``t_s`` for the drawn parameters ``p``."""
        return 0.0 * xp.asarray(t_s)

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        return 0.0, 0.0


@dataclass(frozen=True)
class SteadyLoad(Load):
    """The paper's steady load (Section 4): ramped linearly from 0 to ``magnitude_n`` over
    ``ramp_time_s`` starting at ``start_time_s``, then held (defaults: 8 kN over 0-5 s)."""

    name: ClassVar[str] = "steady"
    positive: ClassVar[tuple[str, ...]] = ("ramp_time_s",)
    paper_choice: ClassVar[str] = ("The paper's steady load (Section 4): 0 -> 8 kN linearly over "
                                   "0-5 s, then held.")
    magnitude_n: Param = 8000.0
    ramp_time_s: Param = 5.0
    start_time_s: Param = 0.0

    def force_n(self, t_s, p: dict, xp=np):
        """The force [N] at times ``t_s`` for the drawn parameters ``p``."""
        frac = xp.clip((xp.asarray(t_s) - p["start_time_s"]) / p["ramp_time_s"], 0.0, 1.0)
        return p["magnitude_n"] * frac

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        lo, hi = _bounds(self.magnitude_n)
        return max(hi, 0.0), max(-lo, 0.0)


@dataclass(frozen=True)
class HarmonicLoad(Load):
    """Harmonic load mean + amplitude sin(2 pi f t + phase). The paper gives no numbers.

    Defaults (maglev-gym's choice): amplitude 3 kN (about 37 % of the paper's 8 kN steady load,
    and below the magnet's own weight of 3.24 kN, so that the nonlinear magnet can hold the
    upward half-wave with a positive current), 1 Hz (the vertical car-body mode on the secondary
    suspension of maglev vehicles lies near 1 Hz, the band where the primary-suspension force on
    a magnet swings most), zero mean and phase, so the force starts at 0 like the steady load.
    """

    name: ClassVar[str] = "harmonic"
    positive: ClassVar[tuple[str, ...]] = ("frequency_hz",)
    paper_choice: ClassVar[str] = (
        "The paper gives no amplitude or frequency. maglev-gym's choice: 3 kN (about 37 % of the "
        "8 kN steady load, below the magnet's 3.24 kN weight so that the nonlinear magnet holds "
        "the upward half-wave with a positive current) at 1 Hz (the car-body mode band of maglev "
        "vehicles), zero mean and phase.")
    amplitude_n: Param = 3000.0
    frequency_hz: Param = 1.0
    phase_rad: Param = 0.0
    mean_n: Param = 0.0

    def force_n(self, t_s, p: dict, xp=np):
        """The force [N] at times ``t_s`` for the drawn parameters ``p``."""
        omega = 2.0 * math.pi * xp.asarray(p["frequency_hz"])
        return p["mean_n"] + p["amplitude_n"] * xp.sin(omega * xp.asarray(t_s) + p["phase_rad"])

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        mlo, mhi = _bounds(self.mean_n)
        alo, ahi = _bounds(self.amplitude_n)
        amp = max(abs(alo), abs(ahi))
        return max(mhi + amp, 0.0), max(-(mlo - amp), 0.0)


@dataclass(frozen=True)
class StepLoad(Load):
    """A step of ``magnitude_n`` at ``time_s`` (defaults: 4 kN at 1 s)."""

    name: ClassVar[str] = "step"
    paper_choice: ClassVar[str] = "Not a paper scenario: a 4 kN step at 1 s (maglev-gym's)."
    magnitude_n: Param = 4000.0
    time_s: Param = 1.0

    def force_n(self, t_s, p: dict, xp=np):
        """The force [N] at times ``t_s`` for the drawn parameters ``p``."""
        return xp.where(xp.asarray(t_s) >= p["time_s"], p["magnitude_n"], 0.0)

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        lo, hi = _bounds(self.magnitude_n)
        return max(hi, 0.0), max(-lo, 0.0)


@dataclass(frozen=True)
class MixedLoad(Load):
    """A ramp-and-hold plus a harmonic, for training on varied loads (not a paper scenario).

    ``ramp_magnitude_n`` reached over ``ramp_time_s`` from t = 0, held, plus
    ``amplitude_n sin(2 pi frequency_hz t + phase_rad)``. Give ranges to vary them per episode;
    the defaults span the paper's steady load and most of maglev-gym's harmonic load (the
    harmonic part is capped at 2.5 kN so that 8 kN + 2.5 kN stays within the linear plant's
    10.9 kN capacity).
    """

    name: ClassVar[str] = "mixed"
    paper_choice: ClassVar[str] = "Not a paper scenario: varied loads for training."
    positive: ClassVar[tuple[str, ...]] = ("ramp_time_s", "frequency_hz")
    ramp_magnitude_n: Param = (0.0, 8000.0)
    ramp_time_s: Param = (0.5, 5.0)
    amplitude_n: Param = (0.0, 2500.0)
    frequency_hz: Param = (0.2, 5.0)
    phase_rad: Param = (0.0, 2.0 * math.pi)

    def force_n(self, t_s, p: dict, xp=np):
        """The force [N] at times ``t_s`` for the drawn parameters ``p``."""
        t = xp.asarray(t_s)
        ramp = p["ramp_magnitude_n"] * xp.clip(t / p["ramp_time_s"], 0.0, 1.0)
        omega = 2.0 * math.pi * xp.asarray(p["frequency_hz"])
        return ramp + p["amplitude_n"] * xp.sin(omega * t + p["phase_rad"])

    def max_abs_force_n(self) -> tuple[float, float]:
        """(largest downward, largest upward) force magnitude over all parameter draws."""
        rlo, rhi = _bounds(self.ramp_magnitude_n)
        amp = max(abs(a) for a in _bounds(self.amplitude_n))
        return max(rhi, 0.0) + amp, max(-rlo, 0.0) + amp


LOADS: dict[str, type[Load]] = {
    c.name: c for c in (NoLoad, SteadyLoad, HarmonicLoad, StepLoad, MixedLoad)}


def make_load(name: str | Load, **kwargs) -> Load:
    """Build a load by name (``"steady"``, ``"harmonic"``, ``"step"``, ``"mixed"``, ``"none"``)."""
    if isinstance(name, Load):
        if kwargs:
            raise ValueError("load_kwargs cannot be given with a Load instance")
        return name
    if name not in LOADS:
        raise ValueError(f"unknown load {name!r}; allowed: {sorted(LOADS)}")
    cls = LOADS[name]
    check_keys("parameter", kwargs, [f.name for f in fields(cls)], where=f" for load {name!r}")
    return cls(**kwargs)
