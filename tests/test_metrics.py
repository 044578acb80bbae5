"""Metrics on synthetic signals with known answers, and the CI against a hand computation."""

import math

import numpy as np
import pytest

from maglev_gym.evaluation import metrics as m

DT = 1e-3


def _t(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s / DT) + 1) * DT


def test_sine_peak_rms_iae():
    t = _t(1.0)
    e = 2e-3 * np.sin(2 * np.pi * t)  # 2 mm amplitude, one period
    assert m.peak_abs(e) == pytest.approx(2e-3, rel=1e-6)
    assert m.rms(e) == pytest.approx(2e-3 / math.sqrt(2), rel=1e-3)
    assert m.integral_abs(t, e) == pytest.approx(2 * 2e-3 / math.pi, rel=1e-5)


def test_coil_energy_constant_current():
    t = _t(10.0)
    i = np.full_like(t, 20.0)
    assert m.coil_energy_j(t, i, coil_resistance_ohm=1.0) == pytest.approx(4000.0)
    assert m.coil_energy_j(t, i, coil_resistance_ohm=0.5) == pytest.approx(2000.0)


def test_settling_after_ramp_exponential_decay():
    t = _t(10.0)
    f = np.minimum(t / 5.0, 1.0) * 8000.0          # load changes until t = 5 s
    tau = 0.5
    e = np.where(t < 5.0, 1e-3, 1e-3 * np.exp(-(t - 5.0) / tau))
    expected = tau * math.log(10.0)                 # 1 mm -> 0.1 mm band
    assert m.last_load_change_index(f) == 5000
    assert m.settling_time_s(t, e, f, band_m=1e-4) == pytest.approx(expected, abs=2 * DT)


def test_settling_special_cases():
    t = _t(2.0)
    harmonic = np.sin(2 * np.pi * t)
    assert math.isnan(m.settling_time_s(t, np.zeros_like(t), harmonic))   # still changing
    constant = np.zeros_like(t)
    assert m.settling_time_s(t, np.zeros_like(t), constant) == 0.0         # always inside
    assert math.isnan(m.settling_time_s(t, np.full_like(t, 1e-3), constant))  # never settles
    e = np.where(t < 0.3, 1e-3, 0.0)                                       # from the start
    assert m.settling_time_s(t, e, constant) == pytest.approx(0.3, abs=DT)


def test_interval_count_and_compute_stats():
    assert m.interval_count(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == 3
    assert m.interval_count(np.array([], bool)) == 0
    c = np.array([1e-5] * 98 + [2e-3, 5e-3])
    s = m.compute_time_stats(c, period_s=1e-3)
    assert s["compute_median_us"] == pytest.approx(10.0)
    assert s["compute_max_us"] == pytest.approx(5000.0)
    assert s["deadline_misses"] == 2
    assert s["compute_p99_us"] == pytest.approx(np.percentile(c, 99) * 1e6)


def _episode(n: int = 1000, failed: bool = False) -> m.EpisodeArrays:
    t = np.arange(n + 1) * DT
    gap = 0.010 + 5e-3 * (t > 0.5)          # leaves the 10 +- 4 mm band at 0.5 s
    z = np.zeros(n + 1)
    return m.EpisodeArrays(t, gap, z + 20.0, z + 3.0, z, np.abs(gap - 0.01) > 0.004,
                           np.zeros(n + 1, bool), np.full(n, 2e-5), np.full(n, 1e-5),
                           levitation_lost=failed)


def test_episode_metrics_known_values():
    row = m.episode_metrics(_episode())
    assert row["peak_gap_deviation_mm"] == pytest.approx(5.0)
    assert row["peak_current_a"] == 20.0 and row["rms_current_a"] == pytest.approx(20.0)
    assert row["coil_energy_j"] == pytest.approx(400.0 * m.COIL_RESISTANCE_OHM)
    assert row["peak_acceleration_m_s2"] == 3.0 and row["rms_acceleration_m_s2"] == 3.0
    assert row["constraint_violations"] == 1
    assert row["constraint_violation_time_s"] == pytest.approx(0.5)
    assert not row["failed"] and math.isnan(row["failure_time_s"])
    assert row["compute_median_us"] == pytest.approx(20.0)
    assert row["compute_cpu_median_us"] == pytest.approx(10.0)
    failed = m.episode_metrics(_episode(failed=True))
    assert failed["failed"] and failed["failure"] == "levitation_lost"
    assert failed["failure_time_s"] == pytest.approx(1.0)
    assert math.isnan(failed["settling_time_s"]) and failed["settled"] is None


def test_mean_ci95_hand_computation():
    x = [1.0, 2.0, 3.0, 4.0, 5.0]
    # s = sqrt(2.5) = 1.58114; t_{0.975, 4} = 2.776445; half-width = t s / sqrt(5)
    ci = m.mean_ci95(x)
    assert ci.mean == 3.0 and ci.n == 5
    assert ci.ci95 == pytest.approx(2.776445 * math.sqrt(2.5) / math.sqrt(5), rel=1e-6)
    assert m.mean_ci95([2.0] * 5).ci95 == 0.0           # deterministic scenario
    one = m.mean_ci95([1.0, math.nan, None])
    assert one.mean == 1.0 and one.n == 1 and math.isnan(one.ci95)
    assert m.mean_ci95([]).n == 0


def test_aggregate_rates_and_nan():
    rows = [{"agent": "a", "seed": 0, "failed": True, "x": 1.0, "settled": None},
            {"agent": "a", "seed": 1, "failed": False, "x": 3.0, "settled": True}]
    agg = m.aggregate(rows)
    assert set(agg) == {"failed", "x", "settled"}
    assert agg["failed"]["mean"] == 0.5 and agg["x"]["mean"] == 2.0
    assert agg["settled"] == {"mean": 1.0, "ci95": agg["settled"]["ci95"], "n": 1}
