"""The robustness suite: scenario files, the suite, mpc-dob without privileged information on
the noisy and delayed env, and the rejection curve of a quick leaderboard run."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli import strict_json

from maglev_gym.common.config import ConfigError
from maglev_gym.evaluation.scenarios import load_scenario, scenario_from_mapping
from maglev_gym.leaderboard.suite import load_suite

ROBUST = {"robust-noise-delay": "sensor", "robust-mismatch": "mismatch",
          "robust-voltage": "actuator", "robust-track": "track"}


def test_robustness_scenarios_validate_and_set_their_option():
    suite = load_suite()
    assert set(suite.robustness) == set(ROBUST)
    for name, option in ROBUST.items():
        sc = load_scenario(name)
        assert sc.randomized and option in sc.env_kwargs()
    env = load_scenario("robust-voltage").make_env()
    assert env.unwrapped.core.actuator == "voltage_loop"
    freqs = [load_scenario(n).load_kwargs["frequency_hz"] for n in suite.rejection_curve.scenarios]
    assert freqs == sorted(freqs) and freqs[0] <= 0.5 and freqs[-1] >= 20


def test_bad_robustness_scenario_names_the_file_and_field():
    with pytest.raises(ConfigError, match=r"bad\.yaml.*delay"):
        scenario_from_mapping({"sensor": {"delay_steps": -1}}, "bad", "bad.yaml")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*actuator"):
        scenario_from_mapping({"actuator": "pwm"}, "bad", "bad.yaml")


def test_mpc_dob_runs_on_the_noisy_delayed_env_without_privileged_information():
    pytest.importorskip("agents")
    from maglev_gym import agents

    env = load_scenario("robust-noise-delay").with_steps(2500).make_env()
    agent = agents.make("mpc-dob", env)
    assert agent.information == "estimated"
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    estimates, loads = [], []
    while True:
        # no privileged input: the agent sees the info dict without the measured load
        obs, _, term, trunc, info = env.step(agent.act(obs, {}))
        assert not term
        estimates.append(agent.disturbance_estimate_n)
        loads.append(info["disturbance_n"])
        if trunc:
            break
    # after the step (at 1-2 s), the lumped estimate settles near the load (the nonlinear
    # magnet's linearization residual adds up to about 30 %, see agents.observer)
    assert loads[-1] > 2000.0
    assert np.mean(estimates[-300:]) == pytest.approx(loads[-1], rel=0.35)


def test_quick_leaderboard_writes_the_robustness_table_and_the_rejection_curve(tmp_path, cli):
    r = cli("leaderboard", "--out", str(tmp_path), "--workers", "1", "--only", "--agent",
            "toy_agents:PID", "--agent", "toy_agents:Measured", "--seeds", "0", "--steps", "120",
            "--scenarios", "paper-steady", "--robustness", "robust-noise-delay,robust-track",
            "--curve", "sweep-harmonic-1hz,sweep-harmonic-5hz")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rejection_curve.png").stat().st_size > 1000
    curve = strict_json(tmp_path / "rejection_curve.json")
    assert curve["frequency_hz"] == [1.0, 5.0]
    assert set(curve["agents"]) == {"toy_agents:PID", "toy_agents:Measured"}
    assert all(len(c["peak_gap_deviation_mm"]) == 2 for c in curve["agents"].values())
    board = strict_json(tmp_path / "leaderboard.json")
    assert [e["rank"] for e in board["robustness_entries"]] == [1, 2]
    md = (tmp_path / "leaderboard.md").read_text()
    assert "## Robustness (beyond the paper)" in md and "rejection_curve.png" in md
    assert "Quick run" in md
