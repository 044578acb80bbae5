"""Load profiles (paper Section 4 and maglev-gym's documented choices), draws and seeding."""

import math

import numpy as np
import pytest

from maglev_gym.dynamics.loads import LOADS, HarmonicLoad, SteadyLoad, StepLoad, make_load
from maglev_gym.envs.single import MaglevEMSEnv


def test_registry_names():
    assert sorted(LOADS) == ["harmonic", "mixed", "none", "steady", "step"]


def test_mixed_load_is_ramp_plus_harmonic():
    load = make_load("mixed", ramp_magnitude_n=5000.0, ramp_time_s=2.0, amplitude_n=1000.0,
                     frequency_hz=3.0, phase_rad=0.25)
    p = load.draw(np.random.default_rng(0))
    t = np.linspace(0, 4, 41)
    expected = 5000.0 * np.clip(t / 2.0, 0, 1) + 1000.0 * np.sin(6 * math.pi * t + 0.25)
    np.testing.assert_allclose(load.force_n(t, p), expected)
    assert load.max_abs_force_n() == (6000.0, 1000.0)


def test_steady_load_is_the_papers_ramp():
    load = SteadyLoad()
    p = load.draw(np.random.default_rng(0))
    t = np.array([0.0, 1.0, 2.5, 5.0, 7.0, 10.0])
    np.testing.assert_allclose(load.force_n(t, p), [0.0, 1600.0, 4000.0, 8000.0, 8000.0, 8000.0])


def test_harmonic_load_closed_form():
    load = HarmonicLoad(amplitude_n=2000.0, frequency_hz=2.0, phase_rad=0.5, mean_n=100.0)
    p = load.draw(np.random.default_rng(0))
    t = np.linspace(0, 3, 301)
    np.testing.assert_allclose(load.force_n(t, p), 100.0 + 2000.0 * np.sin(4 * math.pi * t + 0.5))


def test_step_and_none():
    step = StepLoad(magnitude_n=-500.0, time_s=0.2)
    p = step.draw(np.random.default_rng(0))
    np.testing.assert_array_equal(step.force_n(np.array([0.1, 0.2, 0.3]), p), [0.0, -500.0, -500.0])
    none = make_load("none")
    assert np.all(none.force_n(np.linspace(0, 1, 5), none.draw(np.random.default_rng(0))) == 0)


def test_ranged_parameters_are_drawn_within_bounds_and_seeded():
    load = HarmonicLoad(amplitude_n=(1000.0, 2000.0), frequency_hz=(0.5, 4.0), phase_rad=(0, 6.0))
    draws = [load.draw(np.random.default_rng(s)) for s in range(200)]
    amps = np.array([d["amplitude_n"] for d in draws])
    assert amps.min() >= 1000 and amps.max() <= 2000 and amps.std() > 200
    assert load.draw(np.random.default_rng(3)) == load.draw(np.random.default_rng(3))
    assert load.draw(np.random.default_rng(3)) != load.draw(np.random.default_rng(4))
    assert HarmonicLoad().draw(np.random.default_rng(0))["amplitude_n"] == 3000.0


def test_harmonic_phase_is_drawn_once_per_episode():
    env = MaglevEMSEnv(plant="linear", load="harmonic", observe_disturbance=True,
                       load_kwargs={"phase_rad": (0.0, 2 * math.pi)}, initial_gap_offset_m=0.0)
    _, info = env.reset(seed=11)
    phase = math.asin(info["disturbance_n"] / 3000.0)
    forces = [info["disturbance_n"]]
    for _ in range(500):
        _, _, _, _, info = env.step(np.zeros(1, np.float32))
        forces.append(info["disturbance_n"])
    t = np.arange(501) * 1e-3
    fitted = [3000.0 * np.sin(2 * math.pi * t + ph) for ph in (phase, math.pi - phase)]
    assert min(np.max(np.abs(f - forces)) for f in fitted) < 1e-6  # one phase, all episode


def test_positive_load_opens_the_gap():
    env = MaglevEMSEnv(plant="linear", load="step", load_kwargs={"time_s": 0.0},
                       initial_gap_offset_m=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(1, np.float32))
    assert info["gap_m"] > 0.01 and info["acceleration_m_s2"] > 0


@pytest.mark.parametrize("kwargs", [{"magnitude_n": float("inf")}, {"magnitude_n": (1.0,)},
                                    {"ramp_time_s": -1.0}, {"magnitude_n": True}])
def test_bad_load_parameters(kwargs):
    with pytest.raises(ValueError, match="SteadyLoad"):
        SteadyLoad(**kwargs)


def test_load_instance_with_kwargs_is_rejected():
    with pytest.raises(ValueError, match="Load instance"):
        make_load(SteadyLoad(), magnitude_n=1.0)


@pytest.mark.parametrize("load_kwargs", [None, {"amplitude_n": (1000.0, 3000.0)}])
def test_reused_env_gives_the_same_episode_as_a_fresh_one(load_kwargs):
    """Resets reuse cached load samples when the draw repeats; episodes must not change."""
    def episode(env, seed):
        _, info = env.reset(seed=seed)
        out = [info["disturbance_n"]]
        for _ in range(1500):  # past the first load chunk
            _, _, _, _, info = env.step(np.zeros(1, np.float32))
            out.append((info["gap_m"], info["disturbance_n"]))
        return out

    kw = dict(plant="linear", load="harmonic", load_kwargs=load_kwargs, observe_disturbance=True)
    reused = MaglevEMSEnv(**kw)
    a, b, a_again = episode(reused, 1), episode(reused, 2), episode(reused, 1)
    assert a == a_again == episode(MaglevEMSEnv(**kw), 1)
    assert a != b  # another seed: another start gap (and another load draw when ranged)
