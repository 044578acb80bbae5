"""Information tiers enforced by the harness: an agent sees only its tier's ``info`` keys."""

import re
from pathlib import Path

import numpy as np
import pytest
import toy_agents

from maglev_gym.agents.base import information_tier
from maglev_gym.common.errors import UserInputError
from maglev_gym.envs.options import EnvOptions
from maglev_gym.evaluation.agent_spec import AgentSpec
from maglev_gym.evaluation.harness import EpisodeTask, check_agent, run_episode, run_episodes
from maglev_gym.evaluation.scenarios import Scenario, load_scenario
from maglev_gym.evaluation.tiers import (
    TIER_KEYS,
    ForbiddenInfoKey,
    tier_table_markdown,
    tier_view,
)

README = Path(__file__).resolve().parents[1] / "README.md"
STEPS = 60


class Cheater(toy_agents.PID):
    """The toy PID that also reads ``info[key]`` from step ``at`` on."""

    def __init__(self, env, tier: str, key: str, at: int = 5) -> None:
        super().__init__(env)
        self.information = tier
        self.key, self.at, self.k = key, at, 0

    def reset(self, seed=None):
        super().reset(seed)
        self.k = 0

    def act(self, obs, info):
        if self.k >= self.at:
            _ = info[self.key]
        self.k += 1
        return super().act(obs, info)


class Undeclared:
    """An agent without an ``information`` attribute that reads the true gap."""

    def reset(self, seed=None):
        pass

    def act(self, obs, info):
        return np.array([info["gap_m"] * 0.0], dtype=np.float32)


def _scenario(name: str = "nonlinear-step") -> Scenario:
    return load_scenario(name).with_steps(STEPS)


def _run(agent, scenario: Scenario | None = None):
    isolation = "process" if isinstance(agent, AgentSpec) else "in-process"
    return run_episode(EpisodeTask("a", agent, scenario or _scenario(), 0, isolation=isolation)).row


def _env():
    return _scenario().make_env()


@pytest.mark.parametrize("tier, key", [
    ("none", "gap_m"), ("none", "velocity_m_s"), ("none", "disturbance_n"),
    ("estimated", "disturbance_n"), ("estimated", "gap_m"),
    ("measured", "gap_m"), ("measured", "acceleration_m_s2"),
])
@pytest.mark.parametrize("in_process", [True, False])
def test_a_cheating_agent_fails_its_episode_naming_the_key_and_tier(tier, key, in_process):
    agent = Cheater(_env(), tier, key) if in_process else AgentSpec(
        "test_tiers:Cheater", {"tier": tier, "key": key})
    row = _run(agent)
    assert row["failed"] and row["information"] == tier
    assert row["failure"].startswith(f"read info['{key}'], which tier '{tier}' does not give")
    assert row["failure"].endswith("at step 5")
    assert row["steps"] == 5  # the episode ended at the forbidden read


@pytest.mark.parametrize("tier", list(TIER_KEYS))
def test_an_honest_agent_reads_every_key_of_its_tier(tier):
    for key in TIER_KEYS[tier]:
        row = _run(Cheater(_env(), tier, key, at=0))
        assert not row["failed"] and row["failure"] == "" and row["steps"] == STEPS


def test_undeclared_tier_is_the_most_restrictive():
    assert information_tier(Undeclared()) == "none"
    row = _run(Undeclared())
    assert row["information"] == "none" and row["failed"]
    assert "info['gap_m']" in row["failure"] and "'none'" in row["failure"]


def test_unknown_tier_is_refused_in_one_line():
    agent = Cheater(_env(), "oracle", "gap_m")
    with pytest.raises(UserInputError, match=r"^agent Cheater: attribute 'information' must be "
                                             r"one of \['none', 'estimated', 'measured'\], "
                                             r"got 'oracle'$"):
        _run(agent)


def test_a_rewrapped_key_error_is_still_a_forbidden_read():
    """``maglev_gym.agents.base.measured_disturbance_n`` re-raises its own KeyError ``from None``."""
    pytest.importorskip("agents")
    from maglev_gym.agents.base import measured_disturbance_n

    class Wraps(toy_agents.PID):
        information = "none"

        def act(self, obs, info):
            measured_disturbance_n(info)
            return super().act(obs, info)

    row = _run(Wraps(_env()))
    assert row["failed"] and "info['disturbance_n']" in row["failure"]


def test_an_agent_bug_is_not_turned_into_a_failure():
    class Buggy(toy_agents.PID):
        def act(self, obs, info):
            return {}["oops"]

    with pytest.raises(KeyError, match="oops"):
        _run(Buggy(_env()))


def test_the_view_is_read_only_fresh_and_the_metrics_use_the_truth():
    views = []

    class Keeps(toy_agents.PID):
        def act(self, obs, info):
            views.append(info)
            with pytest.raises(TypeError):
                info["gap_m"] = 0.0  # type: ignore[index]
            assert info.get("gap_m") is None and "gap_m" not in info
            return super().act(obs, info)

    sc = load_scenario("nonlinear-recovery").with_steps(STEPS)
    row = _run(Keeps(sc.make_env()), sc)
    assert len({id(v) for v in views}) == len(views) == STEPS
    assert [float(v["time_s"]) for v in views] == pytest.approx(np.arange(STEPS) * 1e-3)
    # the metrics see the true start gap (0.1 - 0.5 mm off, drawn by the seed), not the view
    first = views[0]["measured_gap_m"]
    assert row["peak_gap_deviation_mm"] >= abs(first - 0.01) * 1e3 > 0.0


def test_the_reading_in_info_is_the_sensors():
    """``measured_gap_m`` / ``measured_rate_m_s`` are what the observation holds (the sensor's
    reading), and the truth without a sensor."""
    for name, sensor in (("nonlinear-step", False), ("robust-noise-delay", True)):
        env = load_scenario(name).make_env()
        pid = toy_agents.PID(env)
        obs, info = env.reset(seed=3)
        for _ in range(1500):  # through the load step at 1-2 s
            obs, _, _, _, info = env.step(pid.act(obs, info))
            # the observation is float32: equal to its precision
            assert info["measured_gap_m"] - 0.01 == pytest.approx(float(obs[0]) * 1e-3,
                                                                  rel=1e-6, abs=1e-10)
            assert info["measured_rate_m_s"] == pytest.approx(float(obs[1]) * 1e-2,
                                                              rel=1e-6, abs=1e-9)
        if sensor:
            assert info["measured_gap_m"] != info["gap_m"]
        else:
            assert info["measured_gap_m"] == info["gap_m"]
            assert info["measured_rate_m_s"] == info["velocity_m_s"]


def test_observing_the_load_needs_tier_measured():
    sc = Scenario("observes", EnvOptions(observe_disturbance=True, initial_gap_offset_m=0.0),
                  steps=STEPS)
    with pytest.raises(UserInputError, match="tier 'none' cannot run an env that observes"):
        _run(toy_agents.PID(sc.make_env()), sc)
    assert not _run(toy_agents.Measured(sc.make_env()), sc)["failed"]


def test_view_keys_and_error():
    view = tier_view("measured")({k: i for i, k in enumerate(
        ["gap_m", "time_s", "measured_gap_m", "measured_rate_m_s", "current_a", "disturbance_n"])})
    assert list(view) == list(TIER_KEYS["measured"])
    with pytest.raises(ForbiddenInfoKey) as exc:
        view["gap_m"]
    assert isinstance(exc.value, KeyError) and exc.value.tier == "measured"


def test_readme_and_docstring_show_the_tier_table():
    import maglev_gym.evaluation.tiers as tiers

    table = tier_table_markdown()
    assert table in (tiers.__doc__ or "")
    text = README.read_text()
    section = text[text.index("### Information tiers"):]
    section = section[:section.index("\n## ")]
    assert table in section
    for tier, keys in TIER_KEYS.items():  # the table itself is right, row by row
        row = re.search(rf"^\| `{tier}` \| (.*) \|$", table, re.M)
        assert row and row.group(1) == ", ".join(f"`{k}`" for k in keys)


def test_every_baseline_and_policy_runs_in_its_tier():
    pytest.importorskip("agents")
    from maglev_gym.evaluation.agent_spec import registered_baselines

    root = Path(__file__).resolve().parents[1]
    specs = [AgentSpec(n) for n in registered_baselines()]
    specs += [AgentSpec(str(p)) for p in sorted((root / "results" / "policies").glob("*"))
              if (p / "policy.zip").is_file()]
    expected = {"pid": "none", "mpc": "none", "lqr": "none", "mpc-dob": "estimated",
                "mpc-fd": "measured", "lqr-fd": "measured", "ppo": "none", "ppo-fd": "measured"}
    sc = _scenario()
    seen = {}
    for res in run_episodes([EpisodeTask(s.label, s, sc, 1) for s in specs], workers=1):
        assert not res.row["failed"], (res.row["agent"], res.row["failure"])
        seen[res.row["agent"]] = res.row["information"]
        assert res.row["information"] == information_tier(check_agent(
            AgentSpec(next(s.spec for s in specs if s.label == res.row["agent"])), sc))
    assert {a: t for a, t in seen.items() if a in expected} == \
        {a: t for a, t in expected.items() if a in seen}
    assert {"lqr-fd", "mpc-fd", "mpc-dob", "pid"} <= set(seen)


def test_cli_evaluate_reports_the_forbidden_read_and_the_enforced_tier(tmp_path, cli):
    """The issue's case: declared ``none``, reads the true gap, on robust-noise-delay."""
    js = tmp_path / "ev.json"
    r = cli("evaluate", "--agent", "toy_agents:ReadsTrueGap", "--scenario", "robust-noise-delay",
            "--seeds", "0-1", "--steps", "50", "--workers", "1", "--json", str(js))
    assert r.returncode == 0, r.stderr
    assert "(information: none)" in r.stdout
    import json

    rows = json.loads(js.read_text())["rows"]
    assert all(row["failed"] and row["information"] == "none" for row in rows)
    assert all(row["failure"].startswith("read info['gap_m'], which tier 'none' does not give")
               for row in rows)


def test_cli_an_undeclared_entry_point_runs_as_tier_none(tmp_path, cli):
    js = tmp_path / "ev.json"
    r = cli("evaluate", "--agent", "toy_agents:Undeclared", "--scenario", "paper-steady",
            "--seeds", "0", "--steps", "20", "--workers", "1", "--json", str(js))
    assert r.returncode == 0, r.stderr
    assert "(information: none)" in r.stdout
