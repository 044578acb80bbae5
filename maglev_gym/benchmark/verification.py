"""Verifying an outside leaderboard entry: re-run a sample of its episodes and compare.

``verify_entry`` takes a validated entry (``maglev_gym.benchmark.entries.load_entry``), checks
that it was made with this env version and these scenarios (their hashes), builds its agent
only if that is safe or allowed (``permitted_spec``), checks the agent's hash, re-runs
``sample`` seeds of every scenario (chosen by ``random.Random(seed)``; on a paper scenario the
traced seed is always among them) and compares every metric of each re-run row with the
stored one within ``REL_TOL`` / ``ABS_TOL`` (``COMPUTE_METRIC`` excepted), and the gap trace.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from maglev_gym.benchmark import entries as stored
from maglev_gym.benchmark.agent_spec import AgentSpec, registered_agents
from maglev_gym.benchmark.harness import EpisodeTask, ProgressFactory, check_agent, run_episodes
from maglev_gym.benchmark.scenarios import Scenario, available_scenarios, load_scenario
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import json_safe

REL_TOL = 1e-6
"""Relative tolerance of a physics metric. The same code gives bit-identical episodes twice and
with any number of workers; entries store 9 significant digits (``json_safe``), a relative
error of at most 5e-10; 1e-6 leaves room for another CPU's or library build's rounding."""
ABS_TOL = 1e-9
"""Absolute tolerance (for metrics that are zero, such as a constraint-violation time)."""
COMPUTE_METRIC = ("compute_", "deadline_misses")
"""Prefixes of the compute-time metrics, which depend on the machine and are not compared."""


class VerificationError(UserInputError):
    """An entry that cannot be verified here (other env version, scenario, or agent)."""


def is_compute_metric(key: str) -> bool:
    """True for a compute-time metric (wall or CPU time of ``act``, deadline misses)."""
    return key.startswith(COMPUTE_METRIC)


def _differs(a: Any, b: Any, rel: float, abs_: float) -> float | None:
    """None if ``a`` and ``b`` agree, else their relative difference (inf if not numbers)."""
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        if math.isclose(a, b, rel_tol=rel, abs_tol=abs_):
            return None
        return abs(a - b) / max(abs(a), abs(b))
    return None if a == b and type(a) is type(b) else math.inf


def _rel(a: Any, b: Any) -> float:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return 0.0 if a == b else abs(a - b) / max(abs(a), abs(b))
    return 0.0


def compare_rows(stored_row: Mapping[str, Any], fresh_row: Mapping[str, Any],
                 rel: float = REL_TOL, abs_: float = ABS_TOL) -> tuple[list[str], float]:
    """(the metrics that differ, each as ``name: stored vs re-run``; the largest relative
    difference over the compared metrics). Compute-time metrics are left out."""
    fresh = json_safe(dict(fresh_row))
    keys = [k for k in dict.fromkeys([*stored_row, *fresh]) if not is_compute_metric(k)]
    bad, worst = [], 0.0
    for k in keys:
        a, b = stored_row.get(k, "<missing>"), fresh.get(k, "<missing>")
        if _differs(a, b, rel, abs_) is not None:
            bad.append(f"{k}: {a!r} stored vs {b!r} re-run")
        worst = max(worst, _rel(a, b))
    return bad, worst


def compare_traces(stored_trace: Mapping[str, Any], fresh_trace: Mapping[str, Any],
                   rel: float = REL_TOL, abs_: float = ABS_TOL) -> list[str]:
    """The differences of a stored gap trace from the re-run one (empty if they agree)."""
    fresh = json_safe(dict(fresh_trace))
    for k in ("time_s", "gap_mm"):
        a, b = stored_trace[k], fresh[k]
        if len(a) != len(b):
            return [f"trace {k}: {len(a)} samples stored vs {len(b)} re-run"]
        for i, (x, y) in enumerate(zip(a, b)):
            if _differs(x, y, rel, abs_) is not None:
                return [f"trace {k}[{i}]: {x!r} stored vs {y!r} re-run"]
    return []


def permitted_spec(entry: Mapping[str, Any], agent: str | None = None,
                   allow_code: bool = False) -> AgentSpec:
    """The agent to re-run, if that is safe or allowed.

    A registered name is the project's own code, a policy folder or ``.zip`` is weights only
    (``agent`` may say where it lies here); an entry point ``module:Class`` or an agent YAML
    file imports code named by the entry, so it runs only when the user passes that very SPEC
    as ``agent`` or ``allow_code``. ``VerificationError`` otherwise.
    """
    a = entry["agent"]
    spec, kind, label = a["spec"], a["kind"], entry["label"]
    overrides = dict(a["overrides"])
    is_code = kind == "entry_point" or (kind == "name" and spec not in registered_agents())
    if is_code:
        if agent is not None and agent != spec:
            raise VerificationError(f"--agent {agent!r} is not the entry's agent {spec!r}")
        if agent is None and not allow_code:
            what = "entry point" if kind == "entry_point" else "agent file"
            raise VerificationError(
                f"the entry's agent is the {what} {spec!r}, which imports and runs code; "
                f"verify it only if you trust that code, with --agent {spec} (or --allow-code)")
        return AgentSpec(spec, overrides, label)
    if kind == "sb3":
        where = spec if agent is None else agent
        if agent is None and AgentSpec(where).kind != "sb3":
            raise VerificationError(f"the entry's policy {spec!r} is not here; pass --agent DIR "
                                    "(the folder of its files)")
        if AgentSpec(where).kind != "sb3":
            raise VerificationError(f"--agent {where!r} is not a policy folder or SB3 .zip, as "
                                    "the entry's agent is")
        return AgentSpec(where, overrides, label)
    if agent is not None and agent != spec:
        raise VerificationError(f"--agent {agent!r} is not the entry's agent {spec!r}")
    return AgentSpec(spec, overrides, label)


def entry_scenarios(entry: Mapping[str, Any]) -> dict[str, Scenario]:
    """This installation's scenarios of the entry (with its episode lengths), each checked
    against the entry's scenario hash."""
    out = {}
    known = available_scenarios()
    for name, steps in entry["suite"]["steps"].items():
        if name not in known:  # a name, never a path to some file
            raise VerificationError(f"unknown scenario {name!r} in the entry; available: {known}")
        scenario = load_scenario(name)
        if scenario.steps != steps:
            scenario = scenario.with_steps(steps)
        if stored.scenario_hash(scenario) != entry["scenario_hashes"][name]:
            raise VerificationError(f"scenario {name!r} here differs from the entry's (its hash "
                                    "does not match): the entry was made with other scenario "
                                    "settings")
        out[name] = scenario
    return out


def sample_episodes(entry: Mapping[str, Any], per_scenario: int = 1, seed: int = 0,
                    ) -> list[tuple[str, str, int]]:
    """(part, scenario, seed) of the episodes to re-run: ``per_scenario`` seeds of each scenario
    of each part, drawn by ``random.Random(seed)``; a traced scenario's traced seed included."""
    rng = random.Random(seed)
    traces = entry["traces"]
    out = []
    for part in stored.PARTS:
        seeds = sorted(stored.part_seeds(entry["suite"], part))
        for name in stored.part_names(entry["suite"])[part]:
            chosen = rng.sample(seeds, min(per_scenario, len(seeds)))
            traced = traces.get(name, {}).get("seed") if part == "main" else None
            if traced is not None and traced not in chosen:
                chosen[0] = traced
            out += [(part, name, s) for s in sorted(chosen)]
    return out


@dataclass
class Verification:
    """The outcome: each episode re-run with its differences, and whether all agreed."""

    label: str
    episodes: list[dict[str, Any]] = field(default_factory=list)
    tolerance: dict[str, Any] = field(default_factory=dict)

    @property
    def accepted(self) -> bool:
        """True if every re-run episode matched."""
        return bool(self.episodes) and not any(e["differences"] for e in self.episodes)

    def record(self) -> dict[str, Any]:
        """The ``verification`` field of an accepted entry."""
        return {"verified": self.accepted, "time": stored.now_utc(),
                "episodes": [{k: e[k] for k in ("part", "scenario", "seed", "max_rel_diff")}
                             for e in self.episodes],
                "tolerance": self.tolerance, "commit": stored.git_commit()}


def verify_entry(entry: Mapping[str, Any], *, agent: str | None = None, allow_code: bool = False,
                 sample: int = 1, seed: int = 0, workers: int | None = None,
                 progress: ProgressFactory | None = None) -> Verification:
    """Re-run a sample of ``entry``'s episodes and compare them (see the module docstring).

    Raises ``VerificationError`` when the entry cannot be checked here (another env version, a
    scenario whose hash differs, an agent that is not permitted or whose hash differs).
    """
    if entry["env_version"] != stored.env_version():
        raise VerificationError(f"the entry was made with env version {entry['env_version']}, "
                                f"this is {stored.env_version()}: re-run it with this version")
    scenarios = entry_scenarios(entry)
    spec = permitted_spec(entry, agent, allow_code)
    first = scenarios[entry["suite"]["scenarios"][0]] if entry["suite"]["scenarios"] \
        else next(iter(scenarios.values()))
    check_agent(spec, first)
    if stored.agent_hash(spec) != entry["agent"]["hash"]:
        raise VerificationError(f"agent {spec.spec!r} here is not the entry's (its hash differs: "
                                "other settings, weights or code)")
    chosen = sample_episodes(entry, sample, seed)
    traces = entry["traces"]
    tasks = [EpisodeTask(spec.label, spec, scenarios[name], s,
                         keep_trace=part == "main" and traces.get(name, {}).get("seed") == s)
             for part, name, s in chosen]
    results = run_episodes(tasks, workers, progress(len(tasks)) if progress else None)
    rows = {(p, r["scenario"], r["seed"]): r for p in stored.PARTS for r in entry["rows"][p]}
    out = Verification(entry["label"], tolerance={
        "rel": REL_TOL, "abs": ABS_TOL, "excluded": [f"{p}*" for p in COMPUTE_METRIC]})
    for (part, name, s), result in zip(chosen, results):
        bad, worst = compare_rows(rows[(part, name, s)], result.row)
        if result.trace is not None:
            bad += compare_traces(traces[name], stored.downsample_trace(result.trace, s,
                                                                        traces[name]["every_s"]))
        out.episodes.append({"part": part, "scenario": name, "seed": s, "max_rel_diff": worst,
                             "differences": bad})
    return out


def summary_table(result: Verification) -> str:
    """The episodes re-run as a Markdown table."""
    lines = ["| part | scenario | seed | max. rel. difference | result |", "|---|---|---|---|---|"]
    for e in result.episodes:
        verdict = "match" if not e["differences"] else "DIFFERS: " + "; ".join(e["differences"][:3])
        lines.append(f"| {e['part']} | {e['scenario']} | {e['seed']} | {e['max_rel_diff']:.2e} | "
                     f"{verdict} |")
    return "\n".join(lines) + "\n"


def first_difference(result: Verification) -> str:
    """One line: the first episode that differs and how (for the refusal)."""
    bad = [e for e in result.episodes if e["differences"]]
    if not bad:
        return ""
    e = bad[0]
    return (f"{len(bad)} of {len(result.episodes)} re-run episodes differ beyond rel {REL_TOL:g} / "
            f"abs {ABS_TOL:g}; first: {e['scenario']} seed {e['seed']}: {e['differences'][0]}")


def check_storable(existing: Mapping[str, Any] | None, entry: Mapping[str, Any]) -> None:
    """Refuse to overwrite a stored entry of another agent under the same label."""
    if existing is not None and existing["agent"]["hash"] != entry["agent"]["hash"]:
        raise VerificationError(f"an entry of another agent is stored as {entry['label']!r} "
                                "(its agent hash differs); remove it first or rename the label")

