"""The realism options of MaglevEMS-v0 (actuator, sensor, mismatch, track) through the env:
limits, statistics, seeding, bad settings, and the batched env's equivalence with each on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_vector_env import RANGED_HARMONIC, run_equivalence

import maglev_gym
from maglev_gym.dynamics.sensors import difference_rate_m_s
from maglev_gym.envs.options import INFO_KEYS
from maglev_gym.envs.single import MaglevEMSEnv
from maglev_gym.envs.vector import MaglevEMSVectorEnv

STEP_LOAD = {"magnitude_n": 2000.0, "time_s": 0.1}


def pd_current_a(env, obs) -> float:
    """A stabilizing PD current law on the observation (paper Fig. 3 P and D gains)."""
    spec = env.control_spec
    return spec.operating_current_a + 7000.0 * float(obs[0]) * 1e-3 + 800.0 * float(obs[1]) * 1e-2


def gaps_under_pd(env: MaglevEMSEnv, steps: int, to_action) -> np.ndarray:
    obs, _ = env.reset(seed=0)
    out = []
    for _ in range(steps):
        obs, _, term, _, info = env.step(to_action(env, pd_current_a(env, obs)))
        assert not term
        out.append(info["gap_m"])
    return np.array(out)


def current_action(env, current_a):
    return env.control_spec.current_to_action(current_a)


def test_default_env_is_unchanged():
    env = MaglevEMSEnv()
    assert not env.core.realistic
    _, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS


def test_voltage_loop_settles_to_current_drive_as_its_bandwidth_grows():
    ref = gaps_under_pd(MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD), 300, current_action)
    errors = []
    for bw in (50.0, 400.0, 3200.0):
        env = MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD, actuator="voltage_loop",
                           current_loop_bandwidth_hz=bw, voltage_max_v=1e5)
        errors.append(np.abs(gaps_under_pd(env, 300, current_action) - ref).max())
    assert errors[0] > 4 * errors[1] > 16 * errors[2]
    assert errors[2] < 2e-6


def test_voltage_drive_settles_to_current_drive_as_l_over_r_vanishes():
    """Raw voltage drive, u = R i*: the coil's L/R -> 0 (R up, limit scaled up) -> current drive."""
    ref = gaps_under_pd(MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD), 300, current_action)
    errors = []
    for r in (20.0, 200.0, 2000.0):  # L(z0)/R: 6.8 ms, 0.68 ms, 68 us
        vmax = 1e7
        env = MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD, actuator="voltage",
                           voltage_max_v=vmax, params={"coil_resistance_ohm": r})

        def volts(env, current_a, r=r, vmax=vmax):
            i = float(env.control_spec.action_to_current_a(  # the current env's clipping
                env.control_spec.current_to_action(current_a)[0]))
            # action a commands u = R i_op + a V_max (core.Core._voltage_command)
            return np.array([r * (i - env.control_spec.operating_current_a) / vmax])
        errors.append(np.abs(gaps_under_pd(env, 300, volts) - ref).max())
    assert errors[0] > 4 * errors[1] > 16 * errors[2]
    assert errors[2] < 5e-6


def test_voltage_action_mapping_and_info():
    env = MaglevEMSEnv(actuator="voltage", load="none", initial_gap_offset_m=0.0)
    _, info = env.reset(seed=0)
    r_iop = env.params.coil_resistance_ohm * env.control_spec.operating_current_a
    assert info["coil_voltage_v"] == pytest.approx(r_iop)
    _, _, _, _, info = env.step(np.array([0.0], np.float32))  # a = 0 holds the equilibrium
    assert info["coil_voltage_v"] == pytest.approx(r_iop)
    assert abs(info["gap_m"] - 0.01) < 1e-12 and not info["current_saturated"]
    _, _, _, _, info = env.step(np.array([1.0], np.float32))
    assert info["coil_voltage_v"] == pytest.approx(440.0) and info["current_saturated"]


def sensor_run(sensor: dict, seed: int, steps: int = 3000):
    env = MaglevEMSEnv(plant="linear", load="harmonic", sensor=sensor)
    obs, info = env.reset(seed=seed)
    gaps, readings, rates = [info["gap_m"]], [info["measured_gap_m"]], [float(obs[1]) * 1e-2]
    for _ in range(steps):
        obs, _, term, _, info = env.step(current_action(env, pd_current_a(env, obs)))
        assert not term
        gaps.append(info["gap_m"])
        readings.append(info["measured_gap_m"])
        rates.append(float(obs[1]) * 1e-2)
    return np.array(gaps), np.array(readings), np.array(rates)


def test_sensor_noise_is_reproducible_and_statistically_right():
    std = 20e-6
    g, y, _ = sensor_run({"gap_noise_std_m": std}, seed=1)
    g2, y2, _ = sensor_run({"gap_noise_std_m": std}, seed=1)
    _, y3, _ = sensor_run({"gap_noise_std_m": std}, seed=2)
    assert np.array_equal(y, y2) and np.array_equal(g, g2) and not np.array_equal(y, y3)
    noise = (y - g)[1:]  # the reset reading is noise-free
    n = len(noise)
    assert abs(noise.mean()) < 4 * std / np.sqrt(n)
    assert noise.std() == pytest.approx(std, rel=0.05)  # sigma of the estimate: 1.3 %
    lag1 = np.corrcoef(noise[1:], noise[:-1])[0, 1]
    assert abs(lag1) < 4 / np.sqrt(n)  # white


def test_delay_quantization_and_observed_rate():
    g, y, r = sensor_run({"delay_steps": 3, "gap_quantization_m": 2e-6}, seed=0, steps=400)
    q = np.round(g[:-3] / 2e-6) * 2e-6
    np.testing.assert_array_equal(y[3:], q)  # y_k = q round(z_{k-3} / q)
    env = MaglevEMSEnv(sensor={})
    alpha = env.core.sensor_options.smoothing(env.dt_s)
    expected = [r[0]]
    for k in range(1, len(y)):
        expected.append(difference_rate_m_s(expected[-1], y[k - 1], y[k], 1e-3, alpha))
    np.testing.assert_allclose(r, np.float32(np.array(expected) / 1e-2) * 1e-2, atol=1e-7)


def test_mismatch_is_drawn_per_episode_and_the_spec_stays_nominal():
    env = MaglevEMSEnv(mismatch={"mass_factor": (0.8, 1.2), "load_share": 1.5}, load="step",
                       load_kwargs={"magnitude_n": 2000.0, "time_s": 0.0})
    masses = set()
    for seed in range(4):
        env.reset(seed=seed)
        masses.add(env.plant.params.mass_kg)
        assert 264.0 <= env.plant.params.mass_kg <= 396.0
    assert len(masses) == 4 and env.control_spec.model.mass_kg == 330.0
    env.reset(seed=0, options={"gap_m": 0.01})
    env.step(np.array([0.0], np.float32))
    _, _, _, _, info = env.step(np.array([0.0], np.float32))
    assert info["disturbance_n"] == 2000.0
    # the magnet feels 1.5 f_d while info reports f_d
    p = env.plant.params
    f = p.force_constant_n_m2_a2 * info["current_a"] ** 2 / info["gap_m"] ** 2
    assert info["acceleration_m_s2"] == pytest.approx(p.gravity_m_s2 + (3000.0 - f) / p.mass_kg)


def test_flat_track_equals_no_track():
    flat = gaps_under_pd(MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD), 200, current_action)
    env = MaglevEMSEnv(load="step", load_kwargs=STEP_LOAD, track={"amplitude_scale": 0.0})
    np.testing.assert_allclose(gaps_under_pd(env, 200, current_action), flat, rtol=1e-12)


def test_track_offset_is_the_drawn_profile_and_the_gap_is_measured_against_it():
    env = MaglevEMSEnv(track={"amplitude_scale": 0.5, "n_components": 40}, load="none")
    obs, info = env.reset(seed=3)
    for _ in range(50):
        obs, _, _, _, info = env.step(current_action(env, pd_current_a(env, obs)))
    w = env._profile.offset_m(info["time_s"])
    assert info["track_offset_m"] == pytest.approx(w, rel=1e-9, abs=1e-15)
    assert abs(w) > 1e-5
    assert float(obs[0]) == pytest.approx((info["gap_m"] - 0.01) * 1e3, abs=1e-6)


BAD = [
    ({"sensor": {"delay_steps": -1}}, "delay"),
    ({"sensor": {"delay_steps": 1.5}}, "delay"),
    ({"sensor": {"gap_noise_std_m": -1e-6}}, "noise std"),
    ({"sensor": {"gap_noise_std_m": [1e-6, 2e-6]}}, "gap_noise_std_m must be one number"),
    ({"sensor": {"gap_noise": 1e-6}}, r"unknown sensor key\(s\) \['gap_noise'\]"),
    ({"sensor": {"rate_filter_hz": 0.0}}, "rate_filter_hz"),
    ({"sensor": 1e-5}, "sensor must be None or a dict"),
    ({"mismatch": {"mass": 1.1}}, r"unknown mismatch key\(s\) \['mass'\]"),
    ({"mismatch": {"mass_factor": 9.0}}, "mass_factor"),
    ({"track": {"speed_kmh": 300}}, r"unknown track key\(s\) \['speed_kmh'\]"),
    ({"track": {"amplitude_scale": -1.0}}, "amplitude_scale"),
    ({"actuator": "pwm"}, r"actuator must be one of \['current', 'voltage', 'voltage_loop'\]"),
    ({"actuator": "voltage", "plant": "linear"}, "needs plant='nonlinear'"),
    ({"current_loop_bandwidth_hz": 0.0}, "current_loop_bandwidth_hz"),
    ({"voltage_max_v": -440.0}, "voltage_max_v"),
]


@pytest.mark.parametrize("kwargs, match", BAD)
def test_bad_settings_raise_one_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MaglevEMSEnv(**kwargs)
    with pytest.raises(ValueError, match=match):
        MaglevEMSVectorEnv(2, **kwargs)


OPTION_CASES = {
    "voltage_loop": {"actuator": "voltage_loop", "load": "step",
                     "load_kwargs": {"time_s": (0.0, 0.05), "magnitude_n": (-2000.0, 3000.0)}},
    "voltage": {"actuator": "voltage", "load": "harmonic"},
    "sensor": {"sensor": {"gap_noise_std_m": 1e-5, "gap_quantization_m": 5e-6,
                          "delay_steps": 2}},
    "sensor-linear": {"plant": "linear", "observe_integral": True, "initial_gap_offset_m": 0.0,
                      "sensor": {"gap_noise_std_m": 1e-5, "delay_steps": 1}},
    "mismatch": {"load": "harmonic", "observe_disturbance": True,
                 "mismatch": {"mass_factor": (0.9, 1.1), "pole_area_factor": 0.95,
                              "load_share": (0.8, 1.2)}},
    "mismatch-linear": {"plant": "linear",
                        "mismatch": {"mass_factor": (0.9, 1.1), "turns_factor": (0.95, 1.05)}},
    "track": {"track": {"amplitude_scale": 0.25, "n_components": 50}},
    "track-linear": {"plant": "linear", "load": "mixed",
                     "track": {"amplitude_scale": 0.25, "n_components": 50}},
    "all": {"actuator": "voltage_loop", "load": "harmonic", "load_kwargs": RANGED_HARMONIC,
            "sensor": {"gap_noise_std_m": 1e-5, "delay_steps": 1},
            "mismatch": {"mass_factor": (0.9, 1.1)},
            "track": {"amplitude_scale": 0.25, "n_components": 50}},
    # (a pre-existing case: a ranged load with a fixed start gap)
    "ranged-load-fixed-gap": {"load": "harmonic", "load_kwargs": RANGED_HARMONIC,
                              "initial_gap_offset_m": 0.0},
}


@pytest.mark.parametrize("name", list(OPTION_CASES))
def test_batched_env_equals_single_envs_with_each_option(name):
    ended = run_equivalence(150, **OPTION_CASES[name])
    assert ended >= 4  # autoresets (and their redraws) were covered


def test_batched_partial_reset_redraws_like_the_single_env():
    kwargs = OPTION_CASES["all"]
    vec = MaglevEMSVectorEnv(2, max_episode_steps=None, **kwargs)
    singles = [gym.make(maglev_gym.ENV_ID, **kwargs) for _ in range(2)]
    obs_v, _ = vec.reset(seed=5)
    for j, e in enumerate(singles):
        e.reset(seed=5 + j)

    def steps(n: int, obs_v):
        for _ in range(n):
            a = np.clip(0.7 * obs_v[:, :1] + 0.03 * obs_v[:, 1:2], -1, 1).astype(np.float32)
            obs_v, _, term, _, info_v = vec.step(a)
            obs_s = [e.step(a[j])[0] for j, e in enumerate(singles)]
            assert not term.any()
        return obs_v, np.array(obs_s), info_v

    obs_v, _, _ = steps(20, obs_v)
    obs_v, info_v = vec.reset(options={"reset_mask": np.array([False, True])})
    obs_1, info_1 = singles[1].reset()
    np.testing.assert_allclose(obs_v[1], obs_1, rtol=1e-12)
    assert info_v["measured_gap_m"][1] == info_1["measured_gap_m"]
    obs_v, obs_s, _ = steps(30, obs_v)
    np.testing.assert_array_equal(obs_v, obs_s)
