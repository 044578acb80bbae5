"""The leaderboard suite (``configs/leaderboard.yaml``) and its ranking rule.

Ranking rule (``ScoreRule``, defaults): an episode's score is its peak gap deviation [mm]; an
episode that fails (touch-down or loss of levitation) scores ``failure_value`` = 10 mm instead
(the full clearance to the loss-of-levitation limit), whatever it reached before. For each seed
the episode scores are averaged over the suite's scenarios; an agent's score is the mean of
these per-seed scores, with a 95 % Student-t CI over the seeds. Lower ranks first; ties go to the
lower mean of ``tie_break`` (RMS gap error).

Robustness (beyond the paper): the suite's ``robustness`` scenarios (sensor noise and delay,
plant mismatch, voltage drive, track irregularity) are ranked in a separate table by the same
rule, so the main score stays the paper-comparable one; the ``rejection_curve`` scenarios (one
harmonic load frequency each) give each agent's peak gap deviation against load frequency, shown
as a curve and not ranked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.benchmark.metrics import aggregate, mean_ci95, metric_names
from maglev_gym.common.config import from_dict, load_yaml
from maglev_gym.common.paths import config_dir

MIN_SEEDS = 5
BASELINES = "baselines"
"""The entry of ``agents`` that stands for every registered baseline."""

MAIN_METRICS = ("peak_gap_deviation_mm", "rms_gap_error_mm", "iae_gap_error_mm_s",
                "rms_current_a", "coil_energy_j", "rms_acceleration_m_s2",
                "constraint_violation_time_s")
"""Metrics reported per agent, each averaged over the scenarios per seed, then over seeds."""

_NON_SCORES = ("failure", "settled", "failed")


def default_suite_path() -> Path:
    return config_dir() / "leaderboard.yaml"


@dataclass(frozen=True)
class ScoreRule:
    """How an episode is scored (lower is better); see the module docstring."""

    metric: str = "peak_gap_deviation_mm"
    failure_value: float = 10.0
    tie_break: str = "rms_gap_error_mm"

    def __post_init__(self) -> None:
        allowed = [m for m in metric_names() if m not in _NON_SCORES]
        for name in ("metric", "tie_break"):
            if getattr(self, name) not in allowed:
                raise ValueError(f"score field '{name}' must be one of {allowed}, "
                                 f"got {getattr(self, name)!r}")

    def episode_score(self, row: Mapping[str, Any]) -> float:
        return self.failure_value if row["failed"] else float(row[self.metric])


@dataclass(frozen=True)
class RejectionCurve:
    """The disturbance-rejection curve: harmonic-load scenarios (the frequency is each one's
    ``load_kwargs.frequency_hz``), run with ``seeds`` (deterministic scenarios need one)."""

    scenarios: list[str]
    seeds: list[int] = field(default_factory=lambda: [0])

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValueError("field 'rejection_curve.scenarios' must name at least one scenario")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"field 'rejection_curve.seeds' must hold distinct seeds, "
                             f"got {self.seeds}")


@dataclass(frozen=True)
class Suite:
    """Scenarios x seeds x agents, the score rule, and the robustness part (module docstring)."""

    scenarios: list[str]
    seeds: list[int]
    agents: list[str] = field(default_factory=lambda: [BASELINES])
    score: ScoreRule = field(default_factory=ScoreRule)
    description: str = ""
    robustness: list[str] = field(default_factory=list)
    rejection_curve: RejectionCurve | None = None

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValueError("field 'scenarios' must name at least one scenario")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(f"field 'scenarios' repeats a name: {self.scenarios}")
        if len(set(self.seeds)) != len(self.seeds) or len(self.seeds) < MIN_SEEDS:
            raise ValueError(f"field 'seeds' must hold at least {MIN_SEEDS} distinct seeds, "
                             f"got {self.seeds}")
        if not self.agents:
            raise ValueError("field 'agents' must name at least one agent (or 'baselines')")
        if len(set(self.robustness)) != len(self.robustness):
            raise ValueError(f"field 'robustness' repeats a name: {self.robustness}")


def rejection_curve(rows: Sequence[Mapping[str, Any]], frequencies_hz: Mapping[str, float],
                    rule: ScoreRule) -> dict[str, Any]:
    """Per agent, the mean over seeds of the episode score (peak gap deviation [mm], failures
    at ``failure_value``) at each frequency, ascending; and which frequencies had a failure."""
    order = sorted(frequencies_hz, key=frequencies_hz.get)
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    curves = {}
    for a in agents:
        mine = [r for r in rows if r["agent"] == a]
        curves[a] = {
            "information": mine[0]["information"],
            "peak_gap_deviation_mm": [
                float(np.mean([rule.episode_score(r) for r in mine if r["scenario"] == s]))
                for s in order],
            "failed": [any(r["failed"] for r in mine if r["scenario"] == s) for s in order],
        }
    return {"scenarios": order, "frequency_hz": [frequencies_hz[s] for s in order],
            "metric": rule.metric, "failure_value": rule.failure_value, "agents": curves}


def load_suite(path: str | Path | None = None) -> Suite:
    path = Path(path) if path else default_suite_path()
    return from_dict(Suite, load_yaml(path), str(path))


def _per_seed_mean(rows: Sequence[Mapping[str, Any]], value) -> list[float]:
    """For each seed, the mean over scenarios of ``value(row)`` (NaNs ignored)."""
    by_seed: dict[int, list[float]] = {}
    for r in rows:
        v = value(r)
        by_seed.setdefault(int(r["seed"]), []).append(math.nan if v is None else float(v))
    out = []
    for seed in sorted(by_seed):
        x = np.asarray(by_seed[seed])
        out.append(float(np.mean(x[~np.isnan(x)])) if np.any(~np.isnan(x)) else math.nan)
    return out


def summarize_agent(rows: Sequence[Mapping[str, Any]], rule: ScoreRule) -> dict[str, Any]:
    """One leaderboard entry: score, main metrics (mean and CI over seeds), failures, compute
    time, and the per-scenario aggregates."""
    score = mean_ci95(_per_seed_mean(rows, rule.episode_score))
    tie = mean_ci95(_per_seed_mean(rows, lambda r: r[rule.tie_break]))
    metrics = {m: mean_ci95(_per_seed_mean(rows, lambda r, m=m: r[m])).as_dict()
               for m in MAIN_METRICS}
    scenarios = sorted({r["scenario"] for r in rows}, key=[r["scenario"] for r in rows].index)
    return {
        "agent": rows[0]["agent"],
        "information": rows[0]["information"],
        "privileged": rows[0]["information"] == "measured",
        "score": score.as_dict(),
        "tie_break": tie.as_dict(),
        "metrics": metrics,
        "episodes": len(rows),
        "failures": int(sum(bool(r["failed"]) for r in rows)),
        "compute_us": {
            "median": float(np.median([r["compute_median_us"] for r in rows])),
            "p99": float(np.max([r["compute_p99_us"] for r in rows])),
            "max": float(np.max([r["compute_max_us"] for r in rows])),
            "cpu_median": float(np.median([r["compute_cpu_median_us"] for r in rows])),
        },
        "deadline_misses": int(sum(int(r["deadline_misses"]) for r in rows)),
        "deadline_misses_cpu": int(sum(int(r["deadline_misses_cpu"]) for r in rows)),
        "steps": int(sum(int(r["steps"]) for r in rows)),
        "per_scenario": {s: aggregate([r for r in rows if r["scenario"] == s]) for s in scenarios},
    }


def rank(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Sort by score, then tie-break (NaN last), and number the ranks from 1."""
    def key(e):
        s, t = e["score"]["mean"], e["tie_break"]["mean"]
        return (math.isnan(s), s, math.isnan(t), t)

    ordered = sorted(entries, key=key)
    for i, e in enumerate(ordered, 1):
        e["rank"] = i
    return ordered
