"""The evaluation harness: protocol, seeds, parallel = serial, failures, lazy agents import."""

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import toy_agents

from maglev_gym.evaluation.agent_spec import AgentSpec, AgentSpecError
from maglev_gym.evaluation.harness import EpisodeTask, agent_seed, evaluate, run_episodes
from maglev_gym.evaluation.scenarios import load_scenario

TIMING = ("compute_median_us", "compute_p99_us", "compute_max_us", "deadline_misses",
          "compute_cpu_median_us", "deadline_misses_cpu")


def _quick(name: str, steps: int = 300):
    return load_scenario(name).with_steps(steps)


class Recorder(toy_agents.PID):
    """Checks that act gets its tier's view of the env's info on every step."""

    def __init__(self, spec):
        super().__init__(spec)
        self.calls, self.seeds, self.episode_calls = 0, [], 0

    def reset(self, seed=None):
        super().reset(seed)
        self.seeds.append(seed)
        self.episode_calls = 0

    def act(self, obs, info):
        assert set(info) == {"time_s", "measured_gap_m", "measured_rate_m_s", "current_a"}
        assert info["time_s"] == pytest.approx(self.episode_calls * 1e-3)
        self.calls += 1
        self.episode_calls += 1
        return super().act(obs, info)


def test_evaluate_live_agent_rows_and_aggregate():
    sc = _quick("nonlinear-steady")
    agent = Recorder(sc.make_env().unwrapped.control_spec)
    secret = b"k" * 32
    rows, agg = evaluate(agent, sc, [0, 1, 2], label="rec", isolation="in-process", secret=secret)
    # the agent's seeds are derived one-way from the episode and the secret, never the env seeds
    assert agent.seeds == [agent_seed(secret, sc.name, s) for s in (0, 1, 2)]
    assert not set(agent.seeds) & {0, 1, 2} and agent.calls == 3 * 300
    assert all(r["isolation"] == "in-process" for r in rows)
    assert [r["seed"] for r in rows] == [0, 1, 2]
    assert all(r["agent"] == "rec" and r["scenario"] == "nonlinear-steady" and r["steps"] == 300
               and r["information"] == "none" for r in rows)
    assert agg["peak_gap_deviation_mm"]["n"] == 3
    assert agg["peak_gap_deviation_mm"]["mean"] == pytest.approx(
        np.mean([r["peak_gap_deviation_mm"] for r in rows]))
    assert len({r["peak_gap_deviation_mm"] for r in rows}) == 3   # seeds differ here


def test_same_seed_same_episode_and_parallel_equals_serial():
    sc = _quick("nonlinear-harmonic", 200)
    spec = AgentSpec("toy_agents:PID")
    tasks = [EpisodeTask("pid", spec, sc, s) for s in (0, 1, 0)]
    serial = run_episodes(tasks, workers=1)
    parallel = run_episodes(tasks, workers=2)

    def strip(r):  # NaN-safe comparable view, without the timing entries
        return repr({k: v for k, v in r.row.items() if k not in TIMING})

    assert [strip(r) for r in serial] == [strip(r) for r in parallel]
    assert strip(serial[0]) == strip(serial[2])


def test_parallel_needs_factories():
    sc = _quick("paper-steady", 10)
    agent = toy_agents.PID(sc.make_env().unwrapped.control_spec)
    with pytest.raises(ValueError, match="live object"):
        evaluate(agent, sc, [0, 1])  # a live agent only in the in-process debug mode
    with pytest.raises(ValueError, match="AgentSpecs"):
        evaluate(agent, sc, [0, 1], workers=2, isolation="in-process")


def test_failure_is_reported():
    rows, _ = evaluate(AgentSpec("toy_agents:Falls"), _quick("paper-steady", 500), [0])
    r = rows[0]
    assert r["failed"] and r["failure"] == "levitation_lost" and r["steps"] < 500
    assert r["failure_time_s"] == pytest.approx(r["steps"] * 1e-3)


def test_privileged_agent_tier_and_trace():
    sc = _quick("paper-steady", 100)
    (res,) = run_episodes([EpisodeTask("m", AgentSpec("toy_agents:Measured"), sc, 0, True)])
    assert res.row["information"] == "measured" and res.diagnostics == {"kp": 7000.0}
    assert res.trace.gap_m.shape == (101,) and res.trace.time_s[-1] == pytest.approx(0.1)


def test_bad_agent_specs():
    env = _quick("paper-steady", 10).make_env()
    with pytest.raises(ValueError):
        AgentSpec("toy_agents:Nope").build(env)
    with pytest.raises(ValueError):
        AgentSpec("no_such_module_xyz:Agent").build(env)
    with pytest.raises(AgentSpecError, match="no SB3 model"):
        AgentSpec("missing.zip").build(env)


def test_harness_does_not_import_agents():
    code = ("import sys, maglev_gym.evaluation.harness, maglev_gym.cli.evaluate, "
            "maglev_gym.cli.leaderboard, maglev_gym.cli.reproduce; "
            "sys.exit('agents' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_registered_baselines_run():
    pytest.importorskip("agents")
    from maglev_gym.evaluation.agent_spec import registered_baselines

    names = registered_baselines()
    assert {"pid", "mpc", "mpc-fd"} <= set(names)
    sc = _quick("paper-steady", 50)
    tasks = [EpisodeTask(n, AgentSpec(n), sc, 0) for n in names]
    for res in run_episodes(tasks, workers=1):
        assert not res.row["failed"]
        assert res.row["information"] in ("none", "estimated", "measured")


@pytest.mark.parametrize("workers", [1, 2])
def test_non_finite_action_fails_its_episode_and_the_run_goes_on(workers):
    scenario = _quick("paper-steady", 200)
    secret = b"s" * 32
    spec = AgentSpec("toy_agents:NaNAt50OnSeed",
                     {"seed_to_fail": agent_seed(secret, scenario.name, 1)})
    rows, agg = evaluate(spec, scenario, [0, 1, 2], workers=workers, secret=secret)
    bad = rows[1]
    assert bad["failed"] and bad["failure"] == "non-finite action [nan] at step 50"
    assert bad["steps"] == 50 and bad["failure_time_s"] == pytest.approx(0.05)
    good, _ = evaluate(AgentSpec("toy_agents:PID"), scenario, [0, 2])
    for row, ref in zip((rows[0], rows[2]), good):
        assert not row["failed"] and row["steps"] == 200
        assert row["peak_gap_deviation_mm"] == ref["peak_gap_deviation_mm"]
    assert agg["failed"]["mean"] == pytest.approx(1 / 3)


def test_cli_evaluate_reports_the_failed_episode(tmp_path, cli):
    js = tmp_path / "ev.json"
    r = cli("evaluate", "--agent", "toy_agents:NaNAt50OnSeed", "--scenario", "paper-steady",
            "--seeds", "0-2", "--steps", "100", "--workers", "1", "--json", str(js))
    assert r.returncode == 0, r.stderr
    rows = json.loads(js.read_text())["rows"]
    assert [row["failure"] for row in rows] == ["non-finite action [nan] at step 50"] * 3


def _tagged_pids(tag: str) -> list[int]:
    """Processes whose environment carries ``tag`` (the CLI, its forkserver and workers)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if tag.encode() in (entry / "environ").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def _wait(condition, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGKILL, -9)])
def test_a_killed_run_leaves_no_worker_behind(tmp_path, sig, code):
    """SIGTERM stops the workers and exits 143 with nothing half-written; after SIGKILL the
    workers die with their parent (PR_SET_PDEATHSIG) and the forkserver with its pipe."""
    tag = f"MAGLEV_TEST_TAG_{uuid.uuid4().hex}"
    env = {**os.environ, tag: "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "maglev_gym.cli", "evaluate", "--agent", "pid", "--scenario",
         "nonlinear-step", "--seeds", "0-39", "--workers", "2", "--out", str(tmp_path / "out")],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        assert _wait(lambda: len(_tagged_pids(tag)) >= 3, 60.0), "workers never started"
        time.sleep(2.0)  # (and are running episodes)
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == code, proc.stderr.read().decode()[-2000:]
        assert _wait(lambda: not _tagged_pids(tag), 20.0), f"left behind: {_tagged_pids(tag)}"
        assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    finally:
        if proc.poll() is None:
            proc.kill()
