"""MaglevVehicle-v0 (maglev_gym.vehicle): Gymnasium's and SB3's env checks, seeding, the batched
env against single envs bit for bit, and one-line refusals of bad options."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import maglev_gym  # noqa: F401 (registers the envs)
from maglev_gym.vehicle.env import MaglevVehicleEnv
from maglev_gym.vehicle.vector import MaglevVehicleVectorEnv

FULL = dict(n_magnets=4, guideway="flexible", n_modes=2, span_m=18.0, n_spans=3, speed_m_s=50.0,
            track={"amplitude_scale": 0.3, "n_components": 40}, actuator="voltage",
            sensor={"gap_noise_std_m": 1e-5, "gap_quantization_m": 1e-6, "delay_steps": 1},
            load="step", load_kwargs={"magnitude_n": (1000.0, 6000.0), "time_s": 0.01},
            initial_gap_offset_m=(-5e-4, 5e-4))
CONFIGS = {"default": {}, "K=1": {"n_magnets": 1}, "standstill flexible": {"guideway": "flexible"},
           "everything": FULL}


def pd_action(info, kp=6000.0, kd=40.0):
    """A per-magnet PD on the measured gap and rate, as a normalized current command."""
    return ((kp * (info["measured_gap_m"] - 0.010) + kd * info["measured_rate_m_s"]) / 40.0
            ).astype(np.float32)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_gymnasium_and_sb3_check_env_without_warnings(name):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("MaglevVehicle-v0", **CONFIGS[name]).unwrapped)
        sb3_checker.check_env(gym.make("MaglevVehicle-v0", **CONFIGS[name]))
    assert not caught, [str(w.message) for w in caught]


def test_spaces_and_a_pd_levitates_through_the_load_step():
    env = gym.make("MaglevVehicle-v0")
    assert env.observation_space.shape == (6,) and env.action_space.shape == (2,)
    assert env.spec.max_episode_steps == 10_000
    _, info = env.reset(seed=0)
    total = 0.0
    for _ in range(1500):  # the 4 kN body step at 1 s
        _, reward, terminated, truncated, info = env.step(pd_action(info))
        assert not terminated and 0.0 <= reward <= 1.0
        total += reward
    assert info["body_load_n"] == 4000.0 and info["body_m"] > 0.02  # the air spring gave
    assert np.all(np.abs(info["gap_m"] - 0.010) < 1e-3) and total > 1200


@pytest.mark.parametrize("name", ["default", "everything"])
def test_same_seed_same_episode(name):
    runs = []
    for _ in range(2):
        env = MaglevVehicleEnv(**CONFIGS[name])
        obs, info = env.reset(seed=7)
        trace = [obs]
        for _ in range(60):
            obs, reward, terminated, _, info = env.step(pd_action(info))
            trace.append(np.append(obs, reward))
            if terminated:
                break
        runs.append(np.concatenate(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    other, _ = MaglevVehicleEnv(**CONFIGS[name]).reset(seed=8)  # the start offset is drawn
    assert not np.array_equal(other, runs[0][:len(other)])


@pytest.mark.parametrize("name, limit", [("default", 50), ("everything", 50), ("default", 3),
                                         ("K=1", 4)])
def test_batched_env_equals_single_envs_bit_for_bit(name, limit):
    # (limit 3: 30 resets per sub-env, past the batched env's read-ahead block of start draws)
    n, seed, steps = 3, 11, 120
    envs = MaglevVehicleVectorEnv(n, max_episode_steps=limit, **CONFIGS[name])
    singles = [gym.make("MaglevVehicle-v0", max_episode_steps=limit, **CONFIGS[name])
               for _ in range(n)]
    obs, _ = envs.reset(seed=seed)
    single_obs = [e.reset(seed=seed + j)[0] for j, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    ended = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        actions = rng.uniform(-0.3, 0.3, envs.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = envs.step(actions)
        for j, env in enumerate(singles):
            if ended[j]:  # the batched env's NEXT_STEP autoreset: the reset observation
                expected, _ = env.reset()
                assert reward[j] == 0.0 and not terminated[j] and not truncated[j]
                resets += 1
            else:
                expected, r, te, tr, single_info = env.step(actions[j])
                assert (reward[j], terminated[j], truncated[j]) == (r, te, tr)
                np.testing.assert_array_equal(info["gap_m"][j], single_info["gap_m"])
            np.testing.assert_array_equal(obs[j], expected)
        ended = terminated | truncated
    assert resets >= n  # the episodes ended and restarted on the way


BAD = [
    ({"n_magnets": 3}, "n_magnets must be one of [1, 2, 4]"),
    ({"speed_m_s": -1.0}, "speed_m_s"),
    ({"guideway": "elastic"}, "guideway must be one of"),
    ({"guideway": "flexible", "n_modes": 0}, "BeamParams.n_modes"),
    ({"guideway": "flexible", "span_m": -24.0}, "BeamParams.span_m"),
    ({"guideway": "flexible", "beam": {"span_m": 12.0}}, "unknown beam field"),
    ({"track": {}}, "track needs speed_m_s > 0"),
    ({"speed_m_s": 10.0, "track": {"speed_m_s": 10.0}}, "must not set speed_m_s"),
    ({"actuator": "voltage_loop"}, "actuator must be one of"),
    ({"load": "gust"}, "unknown load"),
    ({"vehicle": {"magnet_gap_m": 1.0}}, "unknown VehicleParams field"),
    ({"frameskip": 4}, "unknown MaglevVehicle-v0 option"),
    ({"reward_effort_weight": 2.0}, "reward_effort_weight"),
]


@pytest.mark.parametrize("kwargs, words", BAD, ids=[w for _, w in BAD])
def test_bad_options_are_refused_with_one_clear_line(kwargs, words):
    with pytest.raises(ValueError) as info:
        MaglevVehicleEnv(**kwargs)
    assert words in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_bad_actions_are_refused():
    env = MaglevVehicleEnv()
    env.reset(seed=0)
    for action in (np.zeros(3), np.array([np.nan, 0.0]), "up"):
        with pytest.raises(ValueError):
            env.step(action)


def test_importing_the_package_imports_no_pettingzoo():
    code = ("import sys, gymnasium as gym, maglev_gym, maglev_gym.vehicle\n"
            "gym.make('MaglevVehicle-v0').reset(seed=0)\n"
            "assert 'pettingzoo' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
