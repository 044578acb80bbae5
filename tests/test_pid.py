"""The paper's PID (Fig. 3) and its anti-windup."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401
from maglev_gym.agents.pid import PID, PIDSettings


def obs_for(gap_error_m, rate_m_s):
    return np.array([gap_error_m / 1e-3, rate_m_s / 1e-2], dtype=np.float32)


@pytest.fixture
def spec():
    return gym.make("MaglevEMS-v0", plant="linear").unwrapped.control_spec


def test_pid_law(spec):
    pid = PID(spec)
    e, v = 0.0004, -0.01
    obs = obs_for(e, v)
    e, v = float(obs[0]) * 1e-3, float(obs[1]) * 1e-2
    current = spec.action_to_current_a(pid.act(obs, {}))[0]
    expected = 20.0 + 7000 * e + 1000 * e * 0.001 + 800 * v
    assert current == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("anti_windup, grows", [("conditional", False), ("none", True)])
def test_anti_windup(spec, anti_windup, grows):
    pid = PID(spec, PIDSettings(anti_windup=anti_windup))
    for _ in range(10_000):  # +8 mm for 10 s: saturates at 60 A
        action = pid.act(obs_for(0.008, 0.0), {})
    assert spec.action_to_current_a(action)[0] == pytest.approx(60.0)
    assert (pid.integral_m_s > 0.01) == grows
    # Back at small negative error, the clamped PID leaves saturation at once.
    current = spec.action_to_current_a(pid.act(obs_for(-0.001, 0.0), {}))[0]
    assert (current < 60.0) != grows
