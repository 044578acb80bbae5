"""Scenario files: the shipped ones load, and bad files name the file and the field."""

import pytest

from maglev_gym.common.config import ConfigError
from maglev_gym.evaluation.scenarios import available_scenarios, load_scenario
from maglev_gym.leaderboard.suite import load_suite

PAPER = {"paper-steady": "steady", "paper-harmonic": "harmonic"}
NONLINEAR = ("nonlinear-steady", "nonlinear-harmonic", "nonlinear-step")


def test_shipped_scenarios():
    assert set(PAPER) | set(NONLINEAR) <= set(available_scenarios())
    for name, load in PAPER.items():
        sc = load_scenario(name)
        assert (sc.plant, sc.load, sc.initial_gap_offset_m, sc.load_kwargs) == \
            ("linear", load, 0.0, {})
        assert sc.steps == 10_000 and not sc.randomized
    for name in NONLINEAR:
        sc = load_scenario(name)
        assert sc.plant == "nonlinear" and sc.randomized


def test_make_env_applies_the_scenario():
    sc = load_scenario("nonlinear-harmonic").with_steps(7)
    env = sc.make_env()
    assert env.unwrapped.plant.name == "nonlinear"
    assert env.spec.max_episode_steps == 7
    _, info0 = env.reset(seed=3)
    assert info0["gap_m"] == 0.01                  # the ranked scenarios start at equilibrium
    recovery = load_scenario("nonlinear-recovery").make_env()
    g3 = recovery.reset(seed=3)[1]["gap_m"]
    assert g3 != recovery.reset(seed=4)[1]["gap_m"]  # the recovery's start gap is drawn per seed
    assert recovery.reset(seed=3)[1]["gap_m"] == g3
    assert abs(g3 - 0.01) <= 0.0005


def test_suite_is_valid():
    suite = load_suite()
    assert len(suite.seeds) >= 5
    for name in suite.scenarios:
        load_scenario(name)


@pytest.mark.parametrize("text, needle", [
    ("plant: linear\nloud: steady\n", "unknown field(s) ['loud']"),
    ("plant: linear\nsteps: ten\n", "field 'steps'"),
    ("plant: diesel\n", "field 'plant'"),
    ("load: steady\nload_kwargs: {magnitude: 1.0}\n", "magnitude"),
    ("load: steady\nload_kwargs: {magnitude_n: 90000.0}\n", "holds at most"),
    ("plant: linear\nsteps: 0\n", "steps"),
    ("plant: [linear\n", "malformed YAML"),
    ("name: other\n", "field 'name'"),
])
def test_bad_scenario_files(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value) and needle in str(exc.value)


def test_unknown_scenario_lists_the_available_ones():
    with pytest.raises(ConfigError, match="paper-steady"):
        load_scenario("no-such-scenario")


def test_scenario_length_is_bounded(tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text("plant: linear\nsteps: 1000000000\n")
    with pytest.raises(ConfigError, match=r"steps.*<= 1000000"):
        load_scenario(path)
