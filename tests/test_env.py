"""MaglevEMS-v0: API conformance, seeding, action/observation contract, bad input."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import maglev_gym  # noqa: F401  (registers MaglevEMS-v0)
from maglev_gym.envs.single import MaglevEMSEnv
from maglev_gym.envs.vector import MaglevEMSVectorEnv

INFO_KEYS = {"gap_m", "velocity_m_s", "acceleration_m_s2", "current_a", "disturbance_n", "time_s",
             "gap_constraint_violated", "current_saturated", "touchdown", "levitation_lost",
             "measured_gap_m", "measured_rate_m_s"}
VARIANTS = [dict(plant=p, load=ld, observe_disturbance=d, observe_integral=i)
            for p in ("linear", "nonlinear") for ld in ("steady", "harmonic", "step", "none")
            for d, i in ((False, False), (True, True))]


@pytest.mark.parametrize("kwargs", VARIANTS[::3] + [VARIANTS[-1]])
def test_gymnasium_check_env_without_warnings(kwargs):
    env = gym.make("MaglevEMS-v0", **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)


@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_sb3_check_env_without_warnings(plant):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("MaglevEMS-v0", plant=plant, observe_disturbance=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env, warn=True)


def test_registered_with_time_limit_of_10_s():
    spec = gym.spec("MaglevEMS-v0")
    assert spec.entry_point == "maglev_gym:MaglevEMSEnv"
    assert spec.max_episode_steps == 10_000
    env = gym.make("MaglevEMS-v0", plant="linear", load="none", initial_gap_offset_m=0.0)
    env.reset(seed=0)
    spec_ = env.unwrapped.control_spec
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(spec_.current_to_action(spec_.operating_current_a))
        assert not terminated
        steps += 1
    assert steps == 10_000 and info["time_s"] == pytest.approx(10.0)


def _rollout(env, seed, n=300):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.05, 0.05, 1).astype(np.float32))
        out.append(np.concatenate([obs, [r, info["gap_m"], info["disturbance_n"]]]))
        if term:
            break
    return out


@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
def test_same_seed_bit_identical(plant):
    kw = dict(plant=plant, load="harmonic", observe_disturbance=True,
              load_kwargs={"amplitude_n": (1000.0, 3000.0), "phase_rad": (0.0, 6.28)})
    a = _rollout(gym.make("MaglevEMS-v0", **kw), seed=7)
    b = _rollout(gym.make("MaglevEMS-v0", **kw), seed=7)
    c = _rollout(gym.make("MaglevEMS-v0", **kw), seed=8)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_reset_info_and_step_info_carry_physical_truth():
    env = gym.make("MaglevEMS-v0", plant="nonlinear", load="steady", initial_gap_offset_m=0.0)
    obs, info = env.reset(seed=0)
    assert set(info) == INFO_KEYS
    assert info["gap_m"] == 0.01 and info["time_s"] == 0.0 and info["disturbance_n"] == 0.0
    assert info["current_a"] == pytest.approx(21.7505, abs=1e-3)
    assert info["acceleration_m_s2"] == pytest.approx(0.0, abs=1e-9)  # equilibrium
    np.testing.assert_array_equal(obs, [0.0, 0.0])
    obs, _, _, _, info = env.step(np.zeros(1, np.float32))
    assert set(info) == INFO_KEYS
    assert info["time_s"] == pytest.approx(1e-3)
    assert info["disturbance_n"] == pytest.approx(8000.0 * 1e-3 / 5.0)  # the ramp, Section 4
    assert obs[0] == pytest.approx((info["gap_m"] - 0.01) / 1e-3, rel=1e-6)
    assert obs[1] == pytest.approx(info["velocity_m_s"] / 1e-2, rel=1e-6)
    assert info["velocity_m_s"] > 0  # the load pushes the magnet down: the gap opens


def test_action_mapping_clipping_and_current_limits():
    env = MaglevEMSEnv(plant="linear", load="none", initial_gap_offset_m=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.25], np.float32))
    assert info["current_a"] == pytest.approx(20.0 + 0.25 * 40.0) and not info["current_saturated"]
    env.reset(seed=0)
    _, _, _, _, hi = env.step(np.array([5.0], np.float32))  # clipped to a = 1
    env.reset(seed=0)
    _, _, _, _, one = env.step(np.array([1.0], np.float32))
    assert hi["current_a"] == one["current_a"] == 60.0
    env.reset(seed=0)
    _, _, _, _, lo = env.step(np.array([-1.0], np.float32))
    assert lo["current_a"] == 0.0 and lo["current_saturated"]  # never negative
    spec = env.control_spec
    assert spec.current_to_action(20.0)[0] == 0.0
    assert spec.action_to_current_a(spec.current_to_action(37.0))[0] == pytest.approx(37.0, rel=1e-6)


@pytest.mark.parametrize("bad", [np.array([np.nan], np.float32), np.array([np.inf], np.float32)])
def test_non_finite_action_raises(bad):
    env = MaglevEMSEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)


def test_wrong_action_shape_raises():
    env = MaglevEMSEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))


BAD_ACTIONS = [0.5, np.float32(0.5), np.array(0.5), np.zeros((1, 1)), np.zeros(0), None, "0.5",
               ["0.5"], np.array([True]), True, {"a": 1}, [[0.1], [0.2, 0.3]], (0.1, 0.2)]


@pytest.mark.parametrize("bad", BAD_ACTIONS, ids=[repr(b)[:20] for b in BAD_ACTIONS])
def test_every_wrong_action_form_raises_the_documented_value_error(bad):
    env = MaglevEMSEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must (be|have shape)"):
        env.step(bad)
    _, _, _, _, info = env.step([0.1])  # a list of one number is a (1,) action
    assert info["time_s"] == pytest.approx(1e-3)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((3, 2)), [["a"], ["b"], ["c"]],
                                 np.array([[True], [False], [True]]), None, 0.5])
def test_batched_env_refuses_wrong_actions(bad):
    envs = MaglevEMSVectorEnv(num_envs=3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must (be|have shape)"):
        envs.step(bad)


def test_step_before_reset_is_a_clear_error():
    with pytest.raises(RuntimeError, match="reset"):
        MaglevEMSEnv().step(np.zeros(1, np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        MaglevEMSVectorEnv(num_envs=2).step(np.zeros((2, 1), np.float32))


def test_info_values_are_numpy_scalars_of_stable_dtypes():
    """float64 and bool in both envs (TorchRL's info reader reads ``.dtype``)."""
    env = MaglevEMSEnv(sensor={"gap_noise_std_m": 1e-5}, actuator="voltage_loop",
                       track={"amplitude_scale": 0.1, "n_components": 10})
    envs = MaglevEMSVectorEnv(num_envs=2, sensor={"gap_noise_std_m": 1e-5},
                              actuator="voltage_loop", track={"amplitude_scale": 0.1,
                                                              "n_components": 10})
    for info in (env.reset(seed=0)[1], env.step(np.zeros(1, np.float32))[4],
                 envs.reset(seed=0)[1], envs.step(np.zeros((2, 1), np.float32))[4]):
        for key, value in info.items():
            if key.startswith("_"):
                continue
            kind = "b" if key in ("gap_constraint_violated", "current_saturated", "touchdown",
                                  "levitation_lost") else "f"
            assert value.dtype == (np.bool_ if kind == "b" else np.float64), key


@pytest.mark.parametrize("kwargs,match", [
    (dict(plant="quadratic"), "unknown plant"),
    (dict(load="gust"), "unknown load"),
    (dict(params={"mass_kg": -330.0}), "mass_kg"),
    (dict(params={"mass": 330.0}), "unknown magnet parameter"),
    (dict(load="steady", load_kwargs={"magnitude_n": 30_000.0}), "holds at most"),
    (dict(plant="linear", load="steady", load_kwargs={"magnitude_n": 11_000.0}), "holds at most"),
    (dict(plant="nonlinear", load="harmonic", load_kwargs={"amplitude_n": 4000.0}), "up"),
    (dict(load="steady", load_kwargs={"magnitude": 1.0}), "unknown parameter"),
    (dict(load="harmonic", load_kwargs={"frequency_hz": 0.0}), "frequency_hz"),
    (dict(load="harmonic", load_kwargs={"phase_rad": (2.0, 1.0)}), "low <= high"),
    (dict(load="steady", load_kwargs={"ramp_time_s": "5"}), "ramp_time_s"),
    (dict(load_kwargs=[1, 2]), "load_kwargs"),
    (dict(substeps=0), "substeps"),
    (dict(dt_s=-1e-3), "dt_s"),
    (dict(initial_gap_offset_m=-1.0), "initial_gap_offset_m"),
    (dict(initial_gap_offset_m=(0.0, 0.02)), "mechanical limits"),
    (dict(observe_disturbance="yes"), "observe_disturbance"),
    (dict(reward_effort_weight=2.0), "reward_effort_weight"),
    (dict(render_mode="svg"), "render_mode"),
])
def test_bad_constructor_arguments_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MaglevEMSEnv(**kwargs)


def test_bad_reset_options():
    env = MaglevEMSEnv()
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"gap": 0.01})
    with pytest.raises(ValueError, match="gap_m"):
        env.reset(options={"gap_m": 0.5})


def test_touchdown_and_levitation_loss_terminate():
    env = MaglevEMSEnv(plant="nonlinear", load="none", initial_gap_offset_m=0.0)
    env.reset(seed=0)
    for _ in range(2000):
        _, r, term, _, info = env.step(np.array([1.0], np.float32))  # full current: pulled up
        if term:
            break
    assert term and info["touchdown"] and info["gap_m"] <= 0.002 and 0.0 <= r <= 1.0
    env.reset(seed=0)
    for _ in range(2000):
        _, _, term, _, info = env.step(np.array([-1.0], np.float32))  # no current: drops
        if term:
            break
    assert term and info["levitation_lost"] and info["gap_m"] >= 0.020


def test_render_rgb_array_shows_the_gap():
    env = gym.make("MaglevEMS-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"gap_m": 0.008})
    a = env.render()
    env.reset(seed=0, options={"gap_m": 0.014})
    b = env.render()
    assert a.shape == b.shape == (240, 320, 3) and a.dtype == np.uint8
    assert not np.array_equal(a, b)
    plain = gym.make("MaglevEMS-v0")
    plain.reset(seed=0)
    assert plain.render() is None


def test_observation_bounds_clip():
    env = MaglevEMSEnv(observe_disturbance=True)
    obs, _ = env.reset(seed=0, options={"velocity_m_s": 3.0})
    assert obs[1] == 50.0 and env.observation_space.contains(obs)


@settings(max_examples=25, deadline=None)
@given(plant=st.sampled_from(["linear", "nonlinear"]),
       load=st.sampled_from(["steady", "harmonic", "step", "none"]),
       actions=st.lists(st.floats(-3.0, 3.0, allow_nan=False, width=32), min_size=1, max_size=400),
       seed=st.integers(0, 2**31 - 1))
def test_random_actions_never_produce_non_finite_values(plant, load, actions, seed):
    env = gym.make("MaglevEMS-v0", plant=plant, load=load, observe_disturbance=True,
                   observe_integral=True)
    obs, info = env.reset(seed=seed)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a], np.float32))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert math.isfinite(reward) and 0.0 <= reward <= 1.0
        assert all(math.isfinite(v) for v in info.values() if isinstance(v, float))
        assert not truncated  # fewer steps than the time limit
        assert terminated == (info["touchdown"] or info["levitation_lost"])
        assert terminated == (not 0.002 < info["gap_m"] < 0.020)
        if terminated:
            break


def test_reward_bounds_are_exact_at_the_extremes():
    env = MaglevEMSEnv(plant="linear", load="none")
    env.reset(seed=0, options={"gap_m": 0.0135})  # 3.5 mm error: past the 2 mm reward scale
    _, worst, _, _, _ = env.step(np.array([1.0], np.float32))  # full effort: (60 - 20) / 40 A
    assert worst == 0.0
    env.reset(seed=0, options={"gap_m": 0.01})
    _, best, _, _, _ = env.step(spec_action(env, 20.0))
    assert 0.99 < best <= 1.0


def spec_action(env, current_a):
    return env.control_spec.current_to_action(current_a)


def _all_finite(obs, reward, info) -> bool:
    return bool(np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
                and all(np.all(np.isfinite(v)) for k, v in info.items() if not k.startswith("_")))


@settings(max_examples=30, deadline=None)
@given(plant=st.sampled_from(["linear", "nonlinear"]),
       actuator=st.sampled_from(["current", "voltage", "voltage_loop"]),
       sensor=st.none() | st.fixed_dictionaries({
           "gap_noise_std_m": st.floats(0.0, 1e-4), "delay_steps": st.integers(0, 5),
           "rate_filter_hz": st.floats(10.0, 1000.0)}),
       mismatch=st.none() | st.fixed_dictionaries({
           "mass_factor": st.floats(0.7, 1.3), "load_share": st.floats(0.8, 1.2)}),
       track=st.none() | st.fixed_dictionaries({"amplitude_scale": st.floats(0.0, 2.0),
                                                "n_components": st.integers(1, 20)}),
       load=st.sampled_from(["steady", "harmonic", "step", "mixed", "none"]),
       actions=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=300),
       seed=st.integers(0, 2**16))
def test_fuzz_every_value_stays_finite_even_after_termination(plant, actuator, sensor, mismatch,
                                                              track, load, actions, seed):
    """Any options and actions, stepped on past termination: obs, reward and info stay finite,
    the observation inside its space and the reward in [0, 1], in both envs."""
    if actuator != "current":
        plant = "nonlinear"  # (the coil's L(z) needs the nonlinear magnet)
    kwargs = dict(plant=plant, actuator=actuator, sensor=sensor, mismatch=mismatch, track=track,
                  load=load)
    try:
        env = MaglevEMSEnv(**kwargs)
    except ValueError:  # refused with a clear message (e.g. a load the weakest magnet drops)
        assume(False)
    envs = MaglevEMSVectorEnv(num_envs=2, max_episode_steps=None, **kwargs)
    obs, info = env.reset(seed=seed)
    obs_v, info_v = envs.reset(seed=seed)
    assert _all_finite(obs, 0.0, info) and _all_finite(obs_v, 0.0, info_v)
    for a in actions:
        obs, reward, _, truncated, info = env.step(np.array([a], np.float32))
        assert _all_finite(obs, reward, info) and env.observation_space.contains(obs)
        assert 0.0 <= reward <= 1.0 and not truncated
        obs_v, reward_v, _, _, info_v = envs.step(np.full((2, 1), a, np.float32))
        assert _all_finite(obs_v, reward_v, info_v) and envs.observation_space.contains(obs_v)


ENV_BAD_INPUT = [  # the hardening issue's probe cases: each a ValueError naming the limit, at once
    (dict(dt_s=1e308), "dt_s must be a number in"),
    (dict(dt_s=1e-320), "dt_s must be a number in"),
    (dict(dt_s=1e3, actuator="voltage"), "dt_s must be a number in"),
    (dict(substeps=10**9), "substeps must be an integer <= 100"),
    (dict(substeps="abc", plant="linear"), "substeps must be an integer"),
    (dict(initial_gap_offset_m=[None, 1]), "initial_gap_offset_m"),
    (dict(initial_gap_offset_m=None), "initial_gap_offset_m"),
    (dict(params={"turns": 1e200}), r"MagnetParams.turns must lie in"),
    (dict(params={"mass_kg": 1e-320}), r"MagnetParams.mass_kg must lie in"),
    (dict(load_kwargs={"magnitude_n": 1e308}), "must lie within"),
    (dict(load_kwargs={"ramp_time_s": 1e-320}), "ramp_time_s must be >="),
    (dict(load="harmonic", load_kwargs={"frequency_hz": 1e5}), "frequency_hz must be <="),
    (dict(sensor={"delay_steps": 10**9}), "delay_steps must be an integer <= 10000"),
    (dict(sensor={"gap_noise_std_m": 1e308}), "gap_noise_std_m must be at most"),
    (dict(track={"n_components": 10**8}), "n_components must be an integer <= 10000"),
    (dict(track={"speed_m_s": 1e308}), "speed_m_s must be at most"),
    (dict(actuator="voltage_loop", current_loop_bandwidth_hz=1e308), "bandwidth_hz must be at most"),
    (dict(actuator="voltage_loop", current_loop_bandwidth_hz=1e5), "RK4 substeps"),
    (dict(voltage_max_v=1e308, actuator="voltage"), "voltage_max_v must be at most"),
    (dict(mismatch={"mass_factor": [None, 2]}), "range must be"),
    (dict(mismatch={"mass_factor": 3.0, "pole_area_factor": 0.5}), "holds at most"),
    (dict(params=[1, 2]), "params must be"), (dict(sensor=[1]), "sensor must be"),
    (dict(track=42), "track must be"), (dict(load=None), "load must be"),
    (dict(plant=None), "unknown plant"), (dict(speed=1), "unknown MaglevEMS-v0 option"),
]


@pytest.mark.parametrize("kwargs, match", ENV_BAD_INPUT, ids=[str(k)[:40] for k, _ in ENV_BAD_INPUT])
def test_env_bad_input_is_one_clear_value_error(kwargs, match):
    for make in (lambda: MaglevEMSEnv(**kwargs), lambda: MaglevEMSVectorEnv(num_envs=2, **kwargs)):
        with pytest.raises(ValueError, match=match):
            make()


@pytest.mark.parametrize("options, match", [
    (42, "reset options must be None or a dict"), ([1], "reset options must be None or a dict"),
    ({"gap_m": None}, r"options\['gap_m'\] must be a number"),
    ({"gap_m": "x"}, r"options\['gap_m'\] must be a number"),
    ({"velocity_m_s": 1e308}, r"options\['velocity_m_s'\] must be a number in"),
])
def test_bad_reset_options_are_one_clear_value_error(options, match):
    with pytest.raises(ValueError, match=match):
        MaglevEMSEnv().reset(seed=0, options=options)
