"""The randomized batched env (MaglevEMSMixtureVecEnv): each sub-env is the single env with its
variant's options, step for step; group sizes; per-episode draws; bad input; the SB3 adapter."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import maglev_gym
from maglev_gym.envs.mixture import MaglevEMSMixtureVecEnv, group_sizes
from maglev_gym.envs.options import INFO_KEYS

COMMON = {"load": "mixed", "load_kwargs": {"ramp_magnitude_n": (-250.0, 8000.0),
                                           "amplitude_n": (0.0, 2900.0)},
          "initial_gap_offset_m": (-0.0006, 0.0006), "observe_integral": True}
VARIANTS = [
    {"plant": "linear"},
    {"plant": "nonlinear", "load": "step", "load_kwargs": {"magnitude_n": (500.0, 8000.0),
                                                           "time_s": (0.01, 0.05)}},
    {"plant": "nonlinear", "actuator": "voltage_loop", "current_loop_bandwidth_hz": 150.0},
    {"plant": "nonlinear", "sensor": {"gap_noise_std_m": 1e-5, "gap_quantization_m": 5e-6,
                                      "delay_steps": 2}},
    {"plant": "nonlinear", "mismatch": {"mass_factor": (0.85, 1.15), "load_share": (0.8, 1.2)}},
    {"plant": "linear", "mismatch": {"pole_area_factor": (1.0, 1.1)}},
    {"plant": "nonlinear", "track": {"speed_m_s": 70.0, "amplitude_scale": 0.3,
                                     "n_components": 20}},
]


def _actions(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A stabilizing PD on the reading plus noise large enough that some episodes fail."""
    a = 0.7 * obs[:, :1] + 0.03 * obs[:, 1:2] + rng.normal(0.0, 0.6, (len(obs), 1))
    return a.astype(np.float32)


def test_every_sub_env_is_the_single_env_of_its_variant_step_for_step():
    """Sub-env j of variant k equals gym.make(**COMMON, **VARIANTS[k]) seeded 7 + j, across
    autoresets (new episodes draw new load, mismatch, track and start gap)."""
    n, limit = 17, 80
    mix = MaglevEMSMixtureVecEnv(VARIANTS, n, weights=[3, 1, 1, 2, 1, 1, 1],
                                 max_episode_steps=limit, **COMMON)
    assert mix.sizes == group_sizes(n, [3, 1, 1, 2, 1, 1, 1]) and sum(mix.sizes) == n
    options = [{**COMMON, **VARIANTS[mix.variant_of(j)]} for j in range(n)]
    sync = SyncVectorEnv([
        (lambda o=o: gym.make(maglev_gym.ENV_ID, max_episode_steps=limit, **o)) for o in options])
    obs_m, info_m = mix.reset(seed=7)
    obs_s, info_s = sync.reset(seed=7)
    np.testing.assert_array_equal(obs_m, obs_s)
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(260):
        a = _actions(obs_s, rng)
        obs_m, rew_m, term_m, trunc_m, info_m = mix.step(a)
        obs_s, rew_s, term_s, trunc_s, info_s = sync.step(a)
        np.testing.assert_array_equal(obs_m, obs_s, err_msg=f"obs at {t}")
        np.testing.assert_array_equal(rew_m, rew_s, err_msg=f"reward at {t}")
        np.testing.assert_array_equal(term_m, term_s, err_msg=f"terminated at {t}")
        np.testing.assert_array_equal(trunc_m, trunc_s, err_msg=f"truncated at {t}")
        for k in INFO_KEYS:
            mask = info_s["_" + k]
            np.testing.assert_array_equal(np.asarray(info_m[k])[mask], info_s[k][mask],
                                          err_msg=f"info {k} at {t}")
        ended += int(np.count_nonzero(term_s | trunc_s))
    assert ended >= n  # every sub-env went through at least one autoreset on average
    assert term_s.any() or ended > 0


def test_ranges_are_drawn_per_sub_env_and_per_episode():
    mix = MaglevEMSMixtureVecEnv([{"plant": "nonlinear", "mismatch": {"mass_factor": (0.8, 1.2)}}],
                                 6, max_episode_steps=5, initial_gap_offset_m=(-5e-4, 5e-4))
    _, info = mix.reset(seed=0)
    first = np.asarray(info["gap_m"]).copy()
    masses = mix.groups[0].plant.params.mass_kg.copy()
    assert len(set(first.tolist())) == 6 and len(set(masses.tolist())) == 6
    _, info = mix.reset(options={"reset_mask": np.ones(6, dtype=bool)})
    assert not np.isin(np.asarray(info["gap_m"]), first).any()
    assert not np.isin(mix.groups[0].plant.params.mass_kg, masses).any()


def test_group_sizes():
    assert group_sizes(10, [1.0] * 10) == [1] * 10
    assert group_sizes(256, [1.0, 1.0, 2.0]) == [64, 64, 128]
    assert sum(group_sizes(257, [1.0, 2.0, 0.5])) == 257
    with pytest.raises(ValueError, match="at least the number of variants"):
        group_sizes(2, [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="positive finite"):
        group_sizes(4, [1.0, -1.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"variants": []}, "non-empty list of option dicts"),
    ({"variants": [{"observe_integral": True}]}, "must not set the observation options"),
    ({"variants": [{}], "weights": [1.0, 2.0]}, "one number per variant"),
    ({"variants": [{"plant": "warp"}]}, "plant"),
    ({"variants": [{}], "autoreset_mode": "SameStep"}, "NEXT_STEP or DISABLED"),
])
def test_bad_input_is_one_clear_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        MaglevEMSMixtureVecEnv(num_envs=4, **kwargs)
    assert "\n" not in str(err.value)


def test_sb3_adapter_runs_the_mixture():
    pytest.importorskip("stable_baselines3")
    from maglev_gym.envs.sb3_vec import make_sb3_vec_env

    venv = make_sb3_vec_env(6, seed=0, variants=VARIANTS[:3], max_episode_steps=30,
                            monitor=False, **COMMON)
    obs = venv.reset()
    done_seen = False
    for _ in range(40):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 1), dtype=np.float32))
        for j in np.flatnonzero(dones):
            assert infos[j]["terminal_observation"].shape == obs[j].shape
            done_seen = True
    assert done_seen and np.isfinite(obs).all()
