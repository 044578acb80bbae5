"""The evidence behind the ranks: IQM with a bootstrap interval, the paired comparison of
neighbouring ranks, the tables that show them, and validation envs apart from the leaderboard."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from maglev_gym.envs.options import EnvOptions
from maglev_gym.evaluation.metrics import iqm, iqm_ci95, metric_names, paired_difference_ci95
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.leaderboard import report
from maglev_gym.leaderboard.suite import (
    ScoreRule,
    load_suite,
    paired_comparison,
    rank,
    summarize_agent,
)
from maglev_gym.training.jax_config import load_any_train_config
from maglev_gym.training.validation import validation_envs

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 20, 21])
def test_iqm_is_the_25_percent_trimmed_mean(n):
    x = np.random.default_rng(n).standard_normal(n) ** 3
    assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-12)


def test_iqm_ignores_nan_and_outliers():
    assert iqm([1.0, 2.0, 3.0, 4.0, math.nan]) == 2.5
    assert iqm([0.0, 1.0, 1.0, 1e9]) == 1.0  # a wild seed moves the mean, not the IQM
    assert math.isnan(iqm([]))


def test_iqm_interval_matches_scipy_bootstrap():
    """The percentile bootstrap of the IQM against scipy's, both with many resamples."""
    x = np.random.default_rng(7).gamma(2.0, 0.2, size=20)
    ours = iqm_ci95(x, resamples=40_000, seed=1)
    ref = stats.bootstrap((x,), lambda v, axis: stats.trim_mean(v, 0.25, axis=axis),
                          n_resamples=40_000, method="percentile", confidence_level=0.95,
                          random_state=np.random.default_rng(2)).confidence_interval
    width = ref.high - ref.low
    assert ours.value == pytest.approx(stats.trim_mean(x, 0.25))
    assert ours.low == pytest.approx(ref.low, abs=0.05 * width)
    assert ours.high == pytest.approx(ref.high, abs=0.05 * width)
    assert ours.low < ours.value < ours.high


def test_iqm_interval_is_deterministic_and_degenerates_properly():
    x = np.random.default_rng(3).random(20)
    a, b = iqm_ci95(x), iqm_ci95(x)
    assert a == b and a.resamples == 2000 and a.seed == 0 and a.n == 20
    same = iqm_ci95([0.3] * 20)
    assert same.low == same.value == same.high == pytest.approx(0.3)
    one = iqm_ci95([0.3])
    assert one.value == 0.3 and math.isnan(one.low) and math.isnan(one.high)


def test_paired_difference_matches_the_paired_t_test():
    rng = np.random.default_rng(5)
    a = rng.random(20)
    b = a + 0.05 + 0.02 * rng.standard_normal(20)
    ours = paired_difference_ci95(dict(enumerate(a)), dict(enumerate(b)))
    ci = stats.ttest_rel(b, a).confidence_interval(0.95)
    assert ours.mean == pytest.approx(np.mean(b - a))
    assert ours.mean - ours.ci95 == pytest.approx(ci.low)
    assert ours.mean + ours.ci95 == pytest.approx(ci.high)
    # only the common seeds count
    assert paired_difference_ci95({0: 1.0, 1: 2.0, 2: 5.0}, {1: 3.0, 2: 6.0, 3: 0.0}).n == 2


def _entry(agent: str, scores: list[float]) -> dict:
    return {"agent": agent, "score": {"mean": float(np.mean(scores))},
            "tie_break": {"mean": 0.0}, "seeds": list(range(len(scores))),
            "seed_scores": scores}


def test_neighbours_are_tied_where_the_paired_interval_covers_zero():
    rng = np.random.default_rng(0)
    base = list(rng.random(20) + 1.0)  # seeds vary a lot: the unpaired CIs overlap
    shifted = [s + 0.05 for s in base]   # always 0.05 worse on the same seed
    noisy = [s + 0.05 + 0.5 * rng.standard_normal() for s in shifted]
    ranked = rank([_entry("noisy", noisy), _entry("shifted", shifted), _entry("base", base)])
    by = {e["agent"]: e for e in ranked}
    assert [e["agent"] for e in ranked][0] == "base" and by["base"]["vs_above"] is None
    cmp = by["shifted"]["vs_above"]
    assert cmp["agent"] == "base" and cmp["rank"] == 1
    assert cmp["difference"]["mean"] == pytest.approx(0.05) and cmp["tied"] is False
    assert by["noisy"]["vs_above"]["tied"] is True
    assert by["noisy"]["vs_above"]["agent"] == ranked[by["noisy"]["rank"] - 2]["agent"]
    assert report.vs_above(by["noisy"]).startswith(f"= #{by['noisy']['rank'] - 1} (tied: ")
    assert report.vs_above(by["shifted"]) == "+0.050 ± 0.000"
    assert report.vs_above(by["base"]) == "—"


def test_one_common_seed_cannot_tie_or_separate():
    cmp = paired_comparison({**_entry("a", [1.0]), "rank": 1}, _entry("b", [2.0]))
    assert cmp["tied"] is None and cmp["difference"]["n"] == 1


def _rows(agent: str, per_seed: dict[int, float], scenarios=("s1", "s2")) -> list[dict]:
    zero = {m: 0.0 for m in metric_names()}
    rows = []
    for seed, score in per_seed.items():
        for i, sc in enumerate(scenarios):  # scenario scores score -+ 0.1: the mean is score
            rows.append({**zero, "agent": agent, "scenario": sc, "seed": seed,
                         "information": "none", "steps": 10, "failed": False, "failure": "",
                         "settled": None, "peak_gap_deviation_mm": score + (0.1 if i else -0.1)})
    return rows


def test_summary_and_table_carry_iqm_and_the_comparison():
    scores_a = {s: 1.0 + 0.01 * s for s in range(8)}
    scores_b = {s: 1.0 + 0.01 * s + (5.0 if s == 7 else 0.2) for s in range(8)}
    rule = ScoreRule()
    a, b = (summarize_agent(_rows(n, sc), rule) for n, sc in (("a", scores_a), ("b", scores_b)))
    assert a["seeds"] == list(range(8)) and a["seed_scores"] == pytest.approx(list(scores_a.values()))
    assert b["score_iqm"]["value"] == pytest.approx(iqm(list(scores_b.values())))
    assert b["score_iqm"]["value"] < b["score"]["mean"]  # the outlying seed 7 is trimmed
    table = report.leaderboard_table(rank([b, a]))
    head, _, first, second = table.splitlines()[:4]
    assert "IQM [95 % bootstrap] (mm)" in head and "vs rank above (mm)" in head
    assert "`a`" in first and "—" in first
    ci = iqm_ci95(list(scores_b.values()))
    assert f"{ci.value:.3f} [{ci.low:.3f}, {ci.high:.3f}]" in second


def _dynamics(options: EnvOptions) -> EnvOptions:
    """The options that decide the episodes (not what is observed or rewarded), normalised:
    an empty mapping is the option left off."""
    values = {}
    for f in dataclasses.fields(EnvOptions):
        v = getattr(options, f.name)
        if f.name in ("load_kwargs", "params"):
            v = dict(v or {})
        elif f.name in ("sensor", "mismatch", "track"):
            v = dict(v) if v else None
        values[f.name] = v
    neutral = {"observe_disturbance": False, "observe_integral": False,
               "reward_gap_scale_m": 0.002, "reward_effort_weight": 0.1}
    return EnvOptions(**{**values, **neutral})


def _scalars(kwargs: dict) -> dict:
    """A validation env's options for ``EnvOptions``: ranges (drawn per episode by the batched
    validation env) kept as given; ``EnvOptions`` compares them as values."""
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in kwargs.items()}


def test_no_validation_env_is_a_leaderboard_scenario():
    suite = load_suite()
    names = [*suite.scenarios, *suite.robustness, *suite.recovery,
             *(suite.rejection_curve.scenarios if suite.rejection_curve else [])]
    assert "nonlinear-recovery" in names and len(names) >= 15
    board = {n: _dynamics(load_scenario(n).options) for n in names}
    configs = sorted((ROOT / "configs" / "train").rglob("*.yaml"))  # tried/ included
    assert len(configs) >= 8
    assert any(p.name == "ppo-jax.yaml" for p in configs)  # the JAX backend's configs too
    checked = 0
    for path in configs:
        config = load_any_train_config(path)  # SB3's or the JAX backend's (backend: jax)
        for kwargs in validation_envs(config):  # what the pipeline validates on
            val = _dynamics(EnvOptions.from_kwargs(_scalars(kwargs)))
            same = [n for n, opts in board.items() if opts == val]
            assert not same, f"{path.name}: validation env coincides with {same}"
            checked += 1
    assert checked >= 2 * len(configs)  # the batched configs list several validation envs
    # the comparison can see a coincidence: a scenario's own kwargs, observed differently
    sc = load_scenario("nonlinear-step")
    clone = _dynamics(EnvOptions.from_kwargs({**sc.env_kwargs(), "observe_integral": True}))
    assert [n for n, opts in board.items() if opts == clone] == ["nonlinear-step"]


def test_suite_has_20_seeds_and_ranked_scenarios_start_at_equilibrium():
    suite = load_suite()
    assert suite.seeds == list(range(20))
    for name in [*suite.scenarios, *suite.robustness]:
        assert load_scenario(name).options.initial_gap_offset_m == 0.0, name
    recovery = load_scenario("nonlinear-recovery")
    assert recovery.options.initial_gap_offset_m == 0.0005 and recovery.load == "none"
