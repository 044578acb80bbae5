"""Recovery from a start offset: its metric, its scenario and its own table (not the score)."""

import math

import numpy as np
import pytest
import toy_agents

from maglev_gym.evaluation.harness import EpisodeTask, run_episode
from maglev_gym.evaluation.metrics import overshoot_m
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.leaderboard import report
from maglev_gym.leaderboard.suite import Suite, run_leaderboard


@pytest.mark.parametrize("error_mm, expected_mm", [
    ([0.3, 0.1, -0.05, -0.02, 0.0], 0.05),   # from above: the dip below 10 mm
    ([-0.4, -0.1, 0.07, 0.12, 0.01], 0.12),  # from below: the rise above
    ([0.3, 0.2, 0.1, 0.0], 0.0),             # monotone: no overshoot
])
def test_overshoot_closed_form(error_mm, expected_mm):
    assert overshoot_m(np.array(error_mm) * 1e-3) * 1e3 == pytest.approx(expected_mm)


def test_overshoot_needs_a_start_offset():
    assert math.isnan(overshoot_m(np.array([0.0, 1e-4, -1e-4])))
    assert math.isnan(overshoot_m(np.array([])))


def test_recovery_episode_of_the_toy_pid():
    sc = load_scenario("nonlinear-recovery")
    assert sc.randomized and sc.load == "none"
    row = run_episode(EpisodeTask("pid", toy_agents.PID(sc.make_env()), sc, 4,
                                  isolation="in-process")).row
    env = sc.make_env()
    _, info = env.reset(seed=4)
    start_mm = (info["gap_m"] - 0.01) * 1e3
    assert row["start_gap_error_mm"] == pytest.approx(start_mm) and abs(start_mm) > 0.1
    # the peak is the start gap itself: why the ranked scenarios start at the equilibrium
    assert row["peak_gap_deviation_mm"] == pytest.approx(abs(start_mm))
    assert row["settled"] is True and 0.0 < row["settling_time_s"] < 3.0
    assert 0.0 <= row["overshoot_mm"] < abs(start_mm)


def test_the_leaderboard_reports_recovery_in_its_own_table():
    suite = Suite(scenarios=["paper-steady"], seeds=[0, 1, 2, 3, 4], agents=["toy_agents:PID"],
                  recovery=["nonlinear-recovery"])
    result = run_leaderboard(suite, seeds=[0, 1], steps=400, workers=1)
    assert {r["scenario"] for r in result.rows} == {"paper-steady"}  # not in the score
    assert {r["scenario"] for r in result.recovery_rows} == {"nonlinear-recovery"}
    (entry,) = result.recovery_entries
    overshoot = [r["overshoot_mm"] for r in result.recovery_rows]
    assert entry["metrics"]["overshoot_mm"]["mean"] == pytest.approx(np.mean(overshoot))
    assert entry["start_error_mm"]["mean"] == pytest.approx(
        np.mean([abs(r["start_gap_error_mm"]) for r in result.recovery_rows]))
    md = report.leaderboard_markdown(result)
    assert "## Recovery from a start offset (not ranked)" in md
    assert f"| `toy_agents:PID` | none | {entry['metrics']['overshoot_mm']['mean']:.3f}" in md
    files = report.leaderboard_files(result, {})
    assert files["leaderboard.json"]["recovery_entries"] == result.recovery_entries


def test_cli_leaderboard_recovery_option(tmp_path, cli):
    base = ["leaderboard", "--only", "--agent", "toy_agents:PID", "--scenarios", "paper-steady",
            "--robustness", "", "--curve", "", "--seeds", "0-1", "--steps", "100",
            "--workers", "1"]
    r = cli(*base, "--recovery", "nonlinear-recovery", "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "a" / "leaderboard.md").read_text()
    assert "## Recovery from a start offset (not ranked)" in md
    r = cli(*base, "--recovery", "", "--out", str(tmp_path / "b"))
    assert r.returncode == 0, r.stderr
    assert "## Recovery" not in (tmp_path / "b" / "leaderboard.md").read_text()
    r = cli(*base, "--recovery", "no-such-scenario", "--out", str(tmp_path / "c"))
    assert r.returncode == 2 and "unknown scenario 'no-such-scenario'" in r.stderr
