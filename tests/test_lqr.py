"""LQR reference: Riccati gains against an independent computation, and its model."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401
from maglev_gym import agents
from maglev_gym.agents.lqr import LQR, LQRSettings


def riccati_iteration(a, b, q, r, tol=1e-13, max_iter=1_000_000):
    """Iterate P <- Q + A'PA - A'PB (R + B'PB)^-1 B'PA to convergence; return K."""
    p = q.copy()
    for _ in range(max_iter):
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p_next = q + a.T @ p @ (a - b @ k)
        if np.max(np.abs(p_next - p)) <= tol * np.max(np.abs(p_next)):
            return np.linalg.solve(r + b.T @ p_next @ b, b.T @ p_next @ a)
        p = p_next
    raise AssertionError("Riccati iteration did not converge")


@pytest.fixture(params=["linear", "nonlinear"])
def spec(request):
    return gym.make("MaglevEMS-v0", plant=request.param).unwrapped.control_spec


@pytest.mark.parametrize("integral", [True, False])
def test_gain_matches_riccati_iteration(spec, integral):
    agent = LQR(spec, LQRSettings(integral_action=integral))
    k = riccati_iteration(agent.a, agent.b, agent.q, agent.r)
    assert np.allclose(agent.gain, k, rtol=1e-6, atol=0)
    assert np.max(np.abs(np.linalg.eigvals(agent.a - agent.b @ agent.gain))) < 1.0


def test_zoh_model_matches_plant_discretization(spec):
    agent = LQR(spec, LQRSettings(integral_action=False))
    step = spec.model.zoh(spec.dt_s)
    assert np.allclose(agent.a.ravel(), step.ad, rtol=1e-12)
    assert np.allclose(agent.b[:, 0], step.bd, rtol=1e-12)


def test_feedforward_is_static_force_balance(spec):
    env = gym.make("MaglevEMS-v0", plant="linear")
    obs, info = env.reset(seed=0)
    spec = env.unwrapped.control_spec
    lqr, lqr_fd = agents.make("lqr", env), agents.make("lqr-fd", env)
    info = {**info, "disturbance_n": 2000.0}
    du = (spec.action_to_current_a(lqr_fd.act(obs, info))
          - spec.action_to_current_a(lqr.act(obs, info)))[0]
    assert du == pytest.approx(2000.0 / spec.model.ki_n_a, abs=1e-4)


def test_integral_action_removes_steady_offset():
    env = gym.make("MaglevEMS-v0", plant="nonlinear", load="step", load_kwargs={"time_s": 0.1})
    agent = agents.make("lqr", env)
    obs, info = env.reset(seed=0)
    for _ in range(2500):
        obs, *_, info = env.step(agent.act(obs, info))
    assert abs(info["gap_m"] - 0.01) < 1e-5


def test_anti_windup_holds_only_the_steps_that_drive_a_saturated_command_further_out(spec):
    """The integral moves the command by -k2 T e (k2 < 0 here, so like a PID's positive KI): a
    saturated command is held against e that pushes it further out, and integrates e that
    brings it back."""
    lqr = LQR(spec)
    assert lqr._k[2] < 0
    spans = spec.observation
    obs = np.zeros(len(spans.names), dtype=np.float32)
    i_gap, i_rate = spans.index("gap_error"), spans.index("gap_rate")
    obs[i_gap] = 5.0  # +5 mm: the command saturates high, and integrating pushes it higher
    lqr.act(obs, {})
    assert lqr.integral_m_s == 0.0 and lqr.diagnostics()["integrator_held_steps"] == 1
    lqr.reset()
    obs[i_gap], obs[i_rate] = -0.1, 100.0  # -0.1 mm at +1 m/s: saturated high, e brings it back
    lqr.act(obs, {})
    assert lqr.integral_m_s == pytest.approx(-1e-4 * spec.dt_s)
    assert lqr.diagnostics()["integrator_held_steps"] == 0
