"""Sensor models (maglev_gym.dynamics.sensors): seeding, statistics, delay, quantization, bad settings."""

import numpy as np
import pytest

from maglev_gym.dynamics.sensors import Sensor, acceleration_sensor, gap_sensor


def _readings(sensor: Sensor, values, seed: int):
    rng = np.random.default_rng(seed)
    sensor.reset(values[0])
    return [sensor.measure(v, rng) for v in values[1:]]


def test_reproducible_under_a_seed():
    values = list(np.linspace(0.009, 0.011, 200))
    a = _readings(gap_sensor(10e-6, 1e-6, 2), values, 3)
    b = _readings(gap_sensor(10e-6, 1e-6, 2), values, 3)
    c = _readings(gap_sensor(10e-6, 1e-6, 2), values, 4)
    assert a == b and a != c
    assert all(isinstance(x, float) for x in a)


def test_noise_statistics():
    n, std = 100_000, 20e-6
    s = gap_sensor(std, 0.0, 0)
    rng = np.random.default_rng(0)
    s.reset(np.full(n, 0.01))
    noise = s.measure(np.full(n, 0.01), rng) - 0.01
    assert abs(noise.mean()) < 4 * std / np.sqrt(n)
    assert noise.std() == pytest.approx(std, rel=0.01)  # sigma of std estimate: 0.22 %
    # scalar stream: the same statistics over time
    s1 = gap_sensor(std, 0.0, 0)
    s1.reset(0.01)
    stream = np.array([s1.measure(0.01, rng) for _ in range(20_000)]) - 0.01
    assert stream.std() == pytest.approx(std, rel=0.03)


def test_per_env_noise_std():
    std = np.array([0.0, 1e-5, 1e-4])
    s = gap_sensor(std, 0.0, 0)
    rng = np.random.default_rng(1)
    s.reset(np.zeros(3))
    samples = np.array([s.measure(np.zeros(3), rng) for _ in range(5000)])
    assert np.all(samples[:, 0] == 0.0)
    np.testing.assert_allclose(samples[:, 1:].std(axis=0), std[1:], rtol=0.05)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delay_is_exact(delay):
    s = gap_sensor(0.0, 0.0, delay)
    values = [0.01 + 1e-4 * k for k in range(20)]
    out = _readings(s, values, 0)
    for k in range(1, 20):
        assert out[k - 1] == values[max(k - delay, 0)]


def test_batched_delay_is_exact():
    s = acceleration_sensor(0.0, 0.0, 2)
    rng = np.random.default_rng(0)
    x = [np.array([k, -k, 2.0 * k]) for k in range(6)]
    s.reset(x[0])
    out = [s.measure(v, rng) for v in x[1:]]
    np.testing.assert_array_equal(out[0], x[0])
    np.testing.assert_array_equal(out[4], x[3])


def test_quantization_is_exact():
    s = gap_sensor(0.0, 1e-6, 0)
    rng = np.random.default_rng(0)
    s.reset(0.01)
    assert s.measure(0.0100004, rng) == pytest.approx(0.010000, abs=1e-15)
    assert s.measure(0.0100006, rng) == pytest.approx(0.010001, abs=1e-15)
    s.reset(np.zeros(4))
    q = s.measure(np.array([0.4e-6, -0.6e-6, 2.49e-6, 7.51e-6]), rng)
    np.testing.assert_allclose(q, [0.0, -1e-6, 2e-6, 8e-6], atol=1e-18)


def test_noise_free_sensor_draws_nothing():
    rng = np.random.default_rng(5)
    s = gap_sensor(0.0, 1e-6, 1)
    s.reset(0.01)
    s.measure(0.011, rng)
    assert rng.standard_normal() == np.random.default_rng(5).standard_normal()


@pytest.mark.parametrize("kwargs, match", [
    (dict(delay_steps=-1), "delay of gap_m must be a whole number"),
    (dict(delay_steps=1.5), "delay of gap_m must be a whole number"),
    (dict(noise_std_m=-1e-6), "noise std of gap_m must be a finite number >= 0"),
    (dict(noise_std_m=np.ones((2, 2))), "noise std of gap_m must be a number >= 0 or a 1-D"),
    (dict(noise_std_m=np.array([1e-6, -1e-6])), "noise std of gap_m"),
    (dict(quantization_m=-1e-6), "quantization step of gap_m"),
])
def test_bad_settings_raise_one_clear_line(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        gap_sensor(**kwargs)
    assert "\n" not in str(err.value)


def test_noise_of_the_wrong_shape_raises_at_reset():
    s = gap_sensor(np.full(3, 1e-6))
    with pytest.raises(ValueError, match=r"noise std of gap_m has shape \(3,\).*shape \(4,\)"):
        s.reset(np.zeros(4))
    with pytest.raises(ValueError, match="shape"):
        s.reset(0.01)
    ok = gap_sensor(np.full(4, 1e-6))
    ok.reset(np.zeros(4))
    with pytest.raises(ValueError, match="was reset with shape"):
        ok.measure(np.zeros(3), np.random.default_rng(0))


def test_measure_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        gap_sensor().measure(0.01, np.random.default_rng(0))
