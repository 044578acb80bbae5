"""The batch forms of the agents (``reset_batch`` / ``act_batch`` / ``diagnostics(slot)``):
the same actions and counters as ``act`` episode by episode, bit for bit, through saturation,
anti-windup, non-finite readings and slots that leave the batch early."""

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym
from maglev_gym.agents import make as make_agent
from maglev_gym.common.paths import policy_dir
from maglev_gym.evaluation.tiers import batch_view, tier_view

N_SLOTS, N_STEPS = 5, 300

AGENTS = [("pid", {}), ("pid", {"anti_windup": "none"}), ("lqr", {}), ("lqr-fd", {}),
          ("lqr", {"integral_action": False})]
POLICIES = ["ppo", "ppo-fd", "sac", "td3", "ppo-jax", "ppo-jax-fd"]


def _readings(n_obs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations (steps, slots, n_obs) that wander, saturate and drop out (NaN, inf), and
    loads [N] with a dropout of their own."""
    rng = np.random.default_rng(seed)
    obs = np.cumsum(rng.normal(0.0, 0.3, (N_STEPS, N_SLOTS, n_obs)), axis=0).astype(np.float32)
    obs[40:60, 1] *= 40.0  # far out: the current saturates, the integrator is held
    obs[100, 2, 0] = np.nan
    obs[101:103, 2, 1] = np.inf
    obs[150, 3] = -np.inf
    load_n = rng.normal(4000.0, 500.0, (N_STEPS, N_SLOTS))
    load_n[200, 4] = np.nan
    return obs, load_n


def _compare(agent, env, seed: int) -> None:
    spec = env.unwrapped.control_spec
    tier = agent.information
    n_obs = env.observation_space.shape[0]
    obs, load_n = _readings(n_obs, seed)
    ends = [N_STEPS, N_STEPS, 120, N_STEPS, 250]  # slot 2 and 4 end early: no act is asked
    singles = []
    for slot in range(N_SLOTS):
        agent.reset(seed=slot)
        actions = []
        for k in range(ends[slot]):
            info = tier_view(tier)(_info(spec, k, load_n[k, slot]))
            actions.append(float(agent.act(obs[k, slot], info)[0]))
        singles.append((actions, agent.diagnostics()))
    agent.reset_batch(list(range(N_SLOTS)))
    batched: list[list[float]] = [[] for _ in range(N_SLOTS)]
    for k in range(N_STEPS):
        slots = np.array([j for j in range(N_SLOTS) if k < ends[j]])
        values = {key: np.array([_info(spec, k, load_n[k, j])[key] for j in slots])
                  for key in _info(spec, k, 0.0)}
        out = agent.act_batch(obs[k, slots], batch_view(tier, values, slots))
        assert out.shape == (len(slots),)
        for j, a in zip(slots, out):
            batched[j].append(float(a))
    for slot, (actions, diagnostics) in enumerate(singles):
        assert np.array(batched[slot]).tobytes() == np.array(actions).tobytes(), slot
        assert agent.diagnostics(slot) == diagnostics, slot
    assert sum(agent.diagnostics(j)["bad_observations"] for j in range(N_SLOTS)) > 0


def _info(spec, k: int, load_n: float) -> dict:
    return {"time_s": k * spec.dt_s, "measured_gap_m": 0.01, "measured_rate_m_s": 0.0,
            "current_a": 20.0, "disturbance_n": load_n}


@pytest.mark.parametrize("name,overrides", AGENTS, ids=lambda x: str(x))
def test_a_controllers_batch_form_equals_its_act(name, overrides):
    env = gym.make(maglev_gym.ENV_ID)
    agent = make_agent(name, env, **overrides)
    _compare(agent, env, seed=len(name))
    assert agent.diagnostics(1).get("saturated_steps", 1) > 0


@pytest.mark.parametrize("name", POLICIES)
def test_a_policys_batch_form_equals_its_act(name):
    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings

    folder = policy_dir() / name
    env = gym.make(maglev_gym.ENV_ID)
    agent = SB3Policy(env, SB3PolicySettings(path=str(folder)))
    _compare(agent, env, seed=3)


def test_the_policys_actor_gives_each_row_the_same_floats_whatever_the_batch():
    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings

    env = gym.make(maglev_gym.ENV_ID)
    policy = SB3Policy(env, SB3PolicySettings(path=str(policy_dir() / "ppo-fd")))
    x = np.random.default_rng(0).normal(size=(37, len(policy.names))).astype(np.float32)
    rows = np.concatenate([policy.policy_actions(x[j:j + 1]) for j in range(len(x))])
    assert policy.policy_actions(x).tobytes() == rows.tobytes()
