"""Agent protocol, registry, configs and closed-loop stability of every agent."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401
from maglev_gym import agents
from maglev_gym.agents.base import Agent, StateReader
from maglev_gym.agents.registry import agent_config_dir
from maglev_gym.common.config import ConfigError
from maglev_gym.common.paths import policy_dir

NAMES = ["lqr", "lqr-fd", "mpc", "mpc-fd", "pid"]
PRIVILEGED = {"lqr-fd", "mpc-fd"}

# load -> (load_kwargs, steps): each episode lasts until the full load has acted for a while.
LOADS = {
    "steady": ({}, 6000),                  # paper: 0 -> 8 kN over 5 s, then held
    "harmonic": ({}, 1500),                # 4 kN, 1 Hz
    "step": ({"time_s": 0.2}, 1500),       # 4 kN at 0.2 s
    "none": ({}, 1000),
}


def make_env(plant="linear", load="steady", **kw):
    return gym.make("MaglevEMS-v0", plant=plant, load=load, **kw)


def test_names_and_information():
    # sb3 needs a trained policy (tests/test_train.py); mpc-dob estimates the load itself.
    assert agents.agent_names() == sorted([*NAMES, "mpc-dob", "sb3"])
    env = make_env()
    for name in [*NAMES, "mpc-dob"]:
        agent = agents.make(name, env)
        assert isinstance(agent, Agent)
        expected = "estimated" if name == "mpc-dob" else (
            "measured" if name in PRIVILEGED else "none")
        assert agent.information == expected
        obs, info = env.reset(seed=0)
        agent.reset(seed=0)
        action = agent.act(obs, info)
        assert action.dtype == np.float32 and action.shape == (1,)
        assert env.action_space.contains(action)
        assert isinstance(agent.diagnostics(), dict)


def test_entry_point_yaml_path_and_overrides():
    env = make_env()
    pid = agents.make("maglev_gym.agents.pid:PID", env, kp_a_m=5000.0)
    assert pid.settings.kp_a_m == 5000.0 and pid.settings.kd_a_s_m == 800.0
    mpc = agents.make(str(agent_config_dir() / "mpc.yaml"), env, horizon=10)
    assert mpc.settings.horizon == 10 and mpc.settings.correction == 0.8
    assert agents.make("mpc", env.unwrapped.control_spec).settings.horizon == 20


@pytest.mark.parametrize("name, overrides, field", [
    ("mpc", {"horizon": 0}, "horizon"),
    ("mpc", {"solver": "gurobi"}, "solver"),
    ("mpc", {"control_weight": -0.1}, "control_weight"),
    ("mpc-fd", {"output_weight": -1.0}, "output_weight"),
    ("mpc", {"horizon": "twenty"}, "horizon"),
    ("pid", {"kp_a_m": -7000.0}, "kp_a_m"),
    ("pid", {"kp": 1.0}, "kp"),
    ("lqr", {"current_scale_a": 0.0}, "current_scale_a"),
])
def test_bad_settings_name_the_field(name, overrides, field):
    with pytest.raises(ConfigError, match=field) as exc:
        agents.make(name, make_env(), **overrides)
    assert f"{name}.yaml" in str(exc.value)


def test_unknown_agent_lists_names():
    with pytest.raises(ValueError, match="unknown agent 'nope'.*mpc-fd"):
        agents.make("nope", make_env())
    with pytest.raises(ValueError, match="no 'Missing'"):
        agents.make("maglev_gym.agents.pid:Missing", make_env())


def test_bad_yaml_file_names_file_and_field(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("entry_point: maglev_gym.agents.mpc:MPC\nsettings:\n  horizn: 20\n")
    with pytest.raises(ConfigError, match=r"mine\.yaml.*horizn"):
        agents.make(str(path), make_env())
    path.write_text("entry_point: maglev_gym.agents.mpc:MPC\ncolour: red\n")
    with pytest.raises(ConfigError, match=r"mine\.yaml.*colour"):
        agents.make(str(path), make_env())


def test_state_reader_matches_decode():
    env = make_env(observe_disturbance=True, observe_integral=True)
    spec = env.unwrapped.control_spec
    obs, info = env.reset(seed=3)
    for _ in range(50):
        obs, *_ , info = env.step(np.array([0.05], dtype=np.float32))
    decoded = spec.observation.decode(obs)
    gap, rate = StateReader(spec)(obs)
    assert gap == pytest.approx(float(decoded["gap_error"]), abs=1e-15)
    assert rate == pytest.approx(float(decoded["gap_rate"]), abs=1e-15)


@pytest.mark.parametrize("name", NAMES)
def test_only_privileged_agents_read_the_disturbance(name):
    env = make_env(observe_disturbance=False)
    obs, info = env.reset(seed=0)
    actions = []
    for force in (0.0, 3000.0):
        agent = agents.make(name, env)
        agent.reset()
        actions.append(agent.act(obs, {**info, "disturbance_n": force})[0])
    assert (actions[0] != actions[1]) == (name in PRIVILEGED)


@pytest.mark.parametrize("plant", ["linear", "nonlinear"])
@pytest.mark.parametrize("load", sorted(LOADS))
@pytest.mark.parametrize("name", NAMES)
def test_agent_stabilizes(name, plant, load):
    load_kwargs, steps = LOADS[load]
    env = make_env(plant, load, load_kwargs=load_kwargs)
    agent = agents.make(name, env)
    obs, info = env.reset(seed=1)
    agent.reset(seed=1)
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        assert not terminated, f"{name} lost the magnet at t = {info['time_s']} s"
    assert agent.diagnostics().get("fallbacks", 0) == 0


@pytest.mark.parametrize("bad", ["obs", "disturbance"])
@pytest.mark.parametrize("name", [*NAMES, "mpc-dob", "sb3"])
def test_agent_recovers_from_one_bad_reading(name, bad):
    """One NaN reading: the agent holds its last action, clears its state, counts it, and acts
    finitely again from the next reading on (privileged agents: an infinite load reading too).
    ``sb3`` is the committed privileged policy ``ppo-fd``."""
    env = make_env("nonlinear", "steady")
    if name == "sb3":
        pytest.importorskip("torch")
        agent = agents.make(name, env, path=str(policy_dir() / "ppo-fd"))
    else:
        agent = agents.make(name, env)
    if bad == "disturbance" and agent.information != "measured":
        pytest.skip("reads no disturbance")
    obs, info = env.reset(seed=1)
    agent.reset(seed=1)
    previous = None
    for k in range(400):
        if k == 200:
            if bad == "obs":
                obs = np.full_like(obs, np.nan)
            else:
                info = {**info, "disturbance_n": float("inf")}
        action = agent.act(obs, info)
        assert np.isfinite(action).all(), f"step {k}"
        if k == 200:
            np.testing.assert_array_equal(action, previous)
        previous = action
        obs, _, terminated, _, info = env.step(action)
        assert not terminated, f"{name} lost the magnet at step {k}"
    assert agent.diagnostics()["bad_observations"] == 1
    agent.reset()
    assert agent.diagnostics()["bad_observations"] == 0
