"""Episode metrics in physical units, and their aggregation over seeds.

Every function is pure: it takes the arrays of one episode (sampled at reset and after every
control period) and returns a number. ``episode_metrics`` bundles them into the flat row the
harness reports. Definitions where the paper or the issue leave room:

* **gap error** e = gap - 10 mm; "peak gap deviation" = max |e| in mm, the paper's "maximum gap
  fluctuation amplitude".
* **IAE** integrates |e| over time with the trapezoidal rule (mm s).
* **settling time**: from the last load change (the last sample where f_d differs from the one
  before by more than ``LOAD_CHANGE_TOL_N``; the episode start if the load never changes) until
  |e| enters and stays inside +-``SETTLING_BAND_M`` (0.1 mm, 1 % of the nominal gap) for the rest
  of the episode. NaN when it does not apply (the load is still changing at the end, e.g. a
  harmonic load, or the episode failed) or when the gap has not settled by the end of the
  episode; ``settled`` says which (True, False, or None where it does not apply).
* **overshoot** (recovery from a start offset): the largest excursion past 10 mm on the far
  side of the start error, ``max(0, max(-sign(e_0) e))`` in mm; NaN for an episode that starts
  at the reference (|e_0| < ``START_AT_REFERENCE_M``) or fails.
* **coil energy** = R_coil * integral(i^2) dt with ``COIL_RESISTANCE_OHM`` (the paper gives no
  resistance; see that constant). The energy is proportional to R, so rankings do not depend on it.
* **constraint violations**: the gap outside 10 +- 4 mm (``gap_constraint_violated``); the count
  is the number of separate violation intervals, the time is the total time spent outside.
* **compute time**: wall time of ``agent.act`` per step; a "deadline miss" is a step whose act
  took longer than the control period (1 ms). On a shared machine wall time includes the time
  the OS gave to other processes, so the CPU time of the thread is reported beside it
  (``compute_cpu_median_us``, ``deadline_misses_cpu``).
* aggregates over seeds: mean and the half-width of the two-sided 95 % Student-t confidence
  interval of the mean, ``t_{0.975, n-1} * s / sqrt(n)`` (sample standard deviation s); NaN
  values (a metric that did not apply) are left out and the count n says how many remained.
  Beside it the interquartile mean (IQM, the mean of the middle half; robust to a few outlying
  seeds) with a percentile-bootstrap 95 % interval (``iqm_ci95``: 2000 resamples, fixed seed),
  and the paired difference of two agents on the same seeds (``paired_difference_ci95``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from maglev_gym.dynamics.params import MagnetParams

REFERENCE_GAP_M = 0.010
"""The desired gap (paper Section 4)."""

SETTLING_BAND_M = 1.0e-4
"""Settling band: |gap error| <= 0.1 mm (1 % of the 10 mm nominal gap)."""

LOAD_CHANGE_TOL_N = 1.0e-3
"""A sample-to-sample change of f_d above this counts as a load change."""

START_AT_REFERENCE_M = 1.0e-9
"""A start error below this (1 nm) counts as starting at the reference: no overshoot to measure."""

COIL_RESISTANCE_OHM = MagnetParams.coil_resistance_ohm
"""Coil resistance R_coil for the I^2 R energy (not in the paper): the default
``MagnetParams.coil_resistance_ohm`` (1.0 ohm, derived there), the same value that the
voltage-driven coil uses."""

CONTROL_PERIOD_S = 0.001


@dataclass(frozen=True)
class EpisodeArrays:
    """One episode sampled at reset and after each step (n_steps + 1 samples, except
    ``compute_time_s`` which has one entry per step)."""

    time_s: np.ndarray
    gap_m: np.ndarray
    current_a: np.ndarray
    acceleration_m_s2: np.ndarray
    disturbance_n: np.ndarray
    gap_constraint_violated: np.ndarray
    current_saturated: np.ndarray
    compute_time_s: np.ndarray
    compute_cpu_time_s: np.ndarray | None = None
    touchdown: bool = False
    levitation_lost: bool = False
    agent_failure: str = ""
    """Why the agent ended the episode (e.g. a non-finite action), "" if it did not."""


def gap_error_m(gap_m: np.ndarray, reference_gap_m: float = REFERENCE_GAP_M) -> np.ndarray:
    """Gap error e = gap - reference [m]."""
    return np.asarray(gap_m, dtype=float) - reference_gap_m


def peak_abs(x: np.ndarray) -> float:
    """max |x| (NaN for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else math.nan


def rms(x: np.ndarray) -> float:
    """Root mean square of x (NaN for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def integral_abs(time_s: np.ndarray, x: np.ndarray) -> float:
    """Trapezoidal integral of |x| over time."""
    y = np.abs(np.asarray(x, dtype=float))
    t = np.asarray(time_s, dtype=float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if y.size > 1 else 0.0


def coil_energy_j(time_s: np.ndarray, current_a: np.ndarray,
                  coil_resistance_ohm: float = COIL_RESISTANCE_OHM) -> float:
    """Ohmic coil loss R * integral(i^2) dt [J] (trapezoidal rule)."""
    i = np.asarray(current_a, dtype=float)
    return coil_resistance_ohm * integral_abs(time_s, i * i)


def last_load_change_index(disturbance_n: np.ndarray, tol_n: float = LOAD_CHANGE_TOL_N) -> int:
    """Index of the last sample where f_d changed by more than ``tol_n``; 0 if it never did."""
    changed = np.flatnonzero(np.abs(np.diff(np.asarray(disturbance_n, dtype=float))) > tol_n)
    return int(changed[-1]) + 1 if changed.size else 0


def settling_time_s(time_s: np.ndarray, error_m: np.ndarray, disturbance_n: np.ndarray,
                    band_m: float = SETTLING_BAND_M, tol_n: float = LOAD_CHANGE_TOL_N) -> float:
    """Time from the last load change until |error| stays within ``band_m`` (module docstring)."""
    t = np.asarray(time_s, dtype=float)
    e = np.abs(np.asarray(error_m, dtype=float))
    start = last_load_change_index(disturbance_n, tol_n)
    if start >= len(t) - 1 or e[-1] > band_m:
        return math.nan  # load still changing at the end, or not settled
    outside = np.flatnonzero(e[start:] > band_m)
    first_inside = start + (int(outside[-1]) + 1 if outside.size else 0)
    return float(t[first_inside] - t[start])


def overshoot_m(error_m: np.ndarray, start_tol_m: float = START_AT_REFERENCE_M) -> float:
    """The largest excursion past the reference on the far side of the start error [m] (0 if
    the error never changes sign); NaN if the episode starts within ``start_tol_m`` of it."""
    e = np.asarray(error_m, dtype=float)
    if not e.size or abs(e[0]) < start_tol_m:
        return math.nan
    return float(max(0.0, np.max(-np.sign(e[0]) * e)))


def interval_count(flags: np.ndarray) -> int:
    """Number of separate runs of True in ``flags``."""
    f = np.asarray(flags, dtype=bool)
    if not f.size:
        return 0
    return int(f[0]) + int(np.count_nonzero(f[1:] & ~f[:-1]))


def compute_time_stats(compute_time_s: np.ndarray,
                       period_s: float = CONTROL_PERIOD_S) -> dict[str, float | int]:
    """Median, 99th percentile and maximum of act() time [us], and misses of the period."""
    c = np.asarray(compute_time_s, dtype=float)
    if not c.size:
        return {"compute_median_us": math.nan, "compute_p99_us": math.nan,
                "compute_max_us": math.nan, "deadline_misses": 0}
    return {"compute_median_us": float(np.median(c) * 1e6),
            "compute_p99_us": float(np.percentile(c, 99) * 1e6),
            "compute_max_us": float(np.max(c) * 1e6),
            "deadline_misses": int(np.count_nonzero(c > period_s))}


def episode_metrics(ep: EpisodeArrays, *, reference_gap_m: float = REFERENCE_GAP_M,
                    settling_band_m: float = SETTLING_BAND_M, period_s: float = CONTROL_PERIOD_S,
                    coil_resistance_ohm: float = COIL_RESISTANCE_OHM) -> dict[str, Any]:
    """All metrics of one episode as a flat mapping (names carry units)."""
    t = np.asarray(ep.time_s, dtype=float)
    e = gap_error_m(ep.gap_m, reference_gap_m)
    dt = float(np.median(np.diff(t))) if t.size > 1 else period_s
    violated = np.asarray(ep.gap_constraint_violated, dtype=bool)
    saturated = np.asarray(ep.current_saturated, dtype=bool)
    failed = bool(ep.touchdown or ep.levitation_lost or ep.agent_failure)
    settling = math.nan if failed else settling_time_s(t, e, ep.disturbance_n, settling_band_m)
    applies = not failed and last_load_change_index(ep.disturbance_n) < len(t) - 1
    return {
        "peak_gap_deviation_mm": peak_abs(e) * 1e3,
        "start_gap_error_mm": float(e[0]) * 1e3 if e.size else math.nan,
        "rms_gap_error_mm": rms(e) * 1e3,
        "iae_gap_error_mm_s": integral_abs(t, e) * 1e3,
        "settling_time_s": settling,
        "settled": (not math.isnan(settling)) if applies else None,
        "overshoot_mm": math.nan if failed else overshoot_m(e) * 1e3,
        "peak_current_a": peak_abs(ep.current_a),
        "rms_current_a": rms(ep.current_a),
        "coil_energy_j": coil_energy_j(t, ep.current_a, coil_resistance_ohm),
        "peak_acceleration_m_s2": peak_abs(ep.acceleration_m_s2),
        "rms_acceleration_m_s2": rms(ep.acceleration_m_s2),
        "constraint_violations": interval_count(violated),
        "constraint_violation_time_s": float(np.count_nonzero(violated)) * dt,
        "current_saturation_time_s": float(np.count_nonzero(saturated)) * dt,
        "failed": failed,
        "failure": ("touchdown" if ep.touchdown else "levitation_lost" if ep.levitation_lost
                    else ep.agent_failure),
        "failure_time_s": float(t[-1]) if failed else math.nan,
        **compute_time_stats(ep.compute_time_s, period_s),
        **cpu_time_stats(ep.compute_cpu_time_s, period_s),
    }


def cpu_time_stats(compute_cpu_time_s: np.ndarray | None,
                   period_s: float = CONTROL_PERIOD_S) -> dict[str, float | int]:
    """Median act() CPU time [us] and the steps whose CPU time exceeded the period."""
    if compute_cpu_time_s is None:
        return {"compute_cpu_median_us": math.nan, "deadline_misses_cpu": 0}
    stats_ = compute_time_stats(compute_cpu_time_s, period_s)
    return {"compute_cpu_median_us": stats_["compute_median_us"],
            "deadline_misses_cpu": stats_["deadline_misses"]}


# -- aggregation over seeds -----------------------------------------------------------------

@dataclass(frozen=True)
class MeanCI:
    """Mean over seeds and the half-width of its 95 % Student-t confidence interval."""

    mean: float
    ci95: float
    n: int

    def as_dict(self) -> dict[str, float | int]:
        """The fields as a mapping: mean, ci95, n."""
        return {"mean": self.mean, "ci95": self.ci95, "n": self.n}


def mean_ci95(values: Iterable[float | None], confidence: float = 0.95) -> MeanCI:
    """Mean and t-interval half-width ``t_{(1+c)/2, n-1} s / sqrt(n)``; NaNs are dropped.

    With one value the half-width is NaN (undefined); with none, both are NaN.
    """
    x = np.asarray([math.nan if v is None else float(v) for v in values], dtype=float)
    x = x[~np.isnan(x)]
    n = int(x.size)
    if n == 0:
        return MeanCI(math.nan, math.nan, 0)
    mean = float(np.mean(x))
    if n == 1:
        return MeanCI(mean, math.nan, 1)
    s = float(np.std(x, ddof=1))
    from scipy import stats  # here: importing scipy.stats costs every command ~1 s of startup

    return MeanCI(mean, float(stats.t.ppf(0.5 + confidence / 2.0, n - 1) * s / math.sqrt(n)), n)


IQM_RESAMPLES = 2000
"""Bootstrap resamples of the IQM interval."""
IQM_SEED = 0
"""Seed of the bootstrap's RNG: the interval is deterministic."""


@dataclass(frozen=True)
class BootstrapCI:
    """A statistic over seeds and its percentile-bootstrap 95 % interval [low, high]."""

    value: float
    low: float
    high: float
    n: int
    resamples: int
    seed: int

    def as_dict(self) -> dict[str, float | int]:
        """The fields as a mapping."""
        return {"value": self.value, "low": self.low, "high": self.high, "n": self.n,
                "resamples": self.resamples, "seed": self.seed}


def _finite(values: Iterable[float | None]) -> np.ndarray:
    x = np.asarray([math.nan if v is None else float(v) for v in values], dtype=float)
    return x[~np.isnan(x)]


def iqm(values: Iterable[float | None]) -> float:
    """The interquartile mean: the mean of the values left after cutting ``int(n / 4)`` from
    each end of the sorted values (``scipy.stats.trim_mean(x, 0.25)``); NaNs dropped."""
    x = np.sort(_finite(values))
    cut = int(0.25 * x.size)
    return float(np.mean(x[cut:x.size - cut])) if x.size else math.nan


def iqm_ci95(values: Iterable[float | None], resamples: int = IQM_RESAMPLES, seed: int = IQM_SEED,
             confidence: float = 0.95) -> BootstrapCI:
    """The IQM and its percentile-bootstrap interval: the seeds resampled with replacement
    ``resamples`` times (``numpy.random.default_rng(seed)``), the IQM of each resample, and the
    ``(1 -+ confidence) / 2`` percentiles of those; NaN bounds with fewer than two values."""
    x = _finite(values)
    n = int(x.size)
    if n < 2:
        return BootstrapCI(iqm(x), math.nan, math.nan, n, resamples, seed)
    rng = np.random.default_rng(seed)
    samples = np.sort(x[rng.integers(0, n, size=(resamples, n))], axis=1)
    cut = int(0.25 * n)
    stats_ = samples[:, cut:n - cut].mean(axis=1)
    tail = 50.0 * (1.0 - confidence)
    low, high = np.percentile(stats_, [tail, 100.0 - tail])
    return BootstrapCI(iqm(x), float(low), float(high), n, resamples, seed)


def paired_difference_ci95(a: Mapping[int, float], b: Mapping[int, float]) -> MeanCI:
    """Mean and 95 % Student-t CI of ``b[s] - a[s]`` over the seeds s both have (a paired
    comparison on the same seeds; NaN differences dropped)."""
    return mean_ci95(b[s] - a[s] for s in sorted(set(a) & set(b)))


def numeric_fields(row: Mapping[str, Any]) -> list[str]:
    """The names of the numeric (and boolean) entries of a metric row."""
    return [k for k, v in row.items()
            if (v is None or isinstance(v, (int, float, np.number))) and k != "seed"]


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | int]]:
    """Mean and 95 % CI of every numeric metric over the rows (booleans become rates)."""
    if not rows:
        return {}
    names = dict.fromkeys(k for r in rows for k in numeric_fields(r))
    return {k: mean_ci95(r.get(k) for r in rows).as_dict() for k in names}


def metric_names() -> list[str]:
    """The keys of ``episode_metrics`` (for validating configs that name a metric)."""
    z = np.zeros(2)
    ep = EpisodeArrays(np.array([0.0, CONTROL_PERIOD_S]), z + REFERENCE_GAP_M, z, z, z,
                       z.astype(bool), z.astype(bool), np.zeros(1))
    return list(episode_metrics(ep))
