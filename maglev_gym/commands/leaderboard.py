"""``maglev-bench leaderboard``: every registered baseline (and any agents given) on the suite
of ``configs/leaderboard.yaml``; writes ``leaderboard.md``, ``leaderboard.json`` and ``run.json``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from maglev_gym import io
from maglev_gym.agent_spec import AgentSpec, AgentSpecError, registered_baselines
from maglev_gym.commands._common import (
    add_run_options,
    check_agent,
    env_info,
    fmt_ci,
    parse_seeds,
    progress_bar,
    run_record,
    update_marked_section,
    write_outputs,
)
from maglev_gym.harness import EpisodeTask, run_episodes
from maglev_gym.leaderboard import BASELINES, MIN_SEEDS, Suite, load_suite, rank, summarize_agent
from maglev_gym.leaderboard import __doc__ as RULE_DOC
from maglev_gym.scenarios import load_scenario

HELP = "rank every registered baseline (and --agent SPECs) on the leaderboard suite"
README_MARK = "leaderboard-table"

COLUMNS = (("peak_gap_deviation_mm", "peak gap dev. (mm)", 2),
           ("rms_gap_error_mm", "RMS gap error (mm)", 3),
           ("rms_current_a", "RMS current (A)", 2),
           ("coil_energy_j", "coil energy (kJ)", 1),
           ("rms_acceleration_m_s2", "RMS accel. (m/s²)", 3))


def configure(parser: argparse.ArgumentParser) -> None:
    add_run_options(parser, default_out="results/leaderboard")
    parser.add_argument("--suite", metavar="FILE", default=None,
                        help="suite YAML (default: configs/leaderboard.yaml)")
    parser.add_argument("--agent", dest="agents", action="append", default=[], metavar="SPEC",
                        help="also rank this agent (name, module:Class or SB3 .zip); repeatable")
    parser.add_argument("--only", action="store_true",
                        help="rank only the --agent SPECs, not the suite's agents")
    parser.add_argument("--seeds", type=parse_seeds, default=None, metavar="LIST",
                        help=f"override the suite's seeds (fewer than {MIN_SEEDS}: a quick run)")
    parser.add_argument("--scenarios", default=None, metavar="A,B",
                        help="override the suite's scenarios (comma-separated)")
    parser.add_argument("--update-readme", metavar="FILE",
                        help=f"rewrite the '{README_MARK}' marked section of FILE with the table")


def _agent_specs(suite: Suite, extra: list[str], only: bool) -> list[AgentSpec]:
    names: list[str] = []
    for entry in ([] if only else suite.agents):
        if entry == BASELINES:
            baselines = registered_baselines()
            if not baselines:
                raise AgentSpecError("no registered baselines (the 'agents' package has none)")
            names.extend(baselines)
        else:
            names.append(entry)
    names.extend(extra)
    if not names:
        raise AgentSpecError("no agents to rank")
    specs = [AgentSpec(n) for n in dict.fromkeys(names)]
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise AgentSpecError(f"two agents share a label: {labels}")
    return specs


def _fmt(entry_metric: dict[str, Any], digits: int, scale: float = 1.0) -> str:
    mean, ci = entry_metric["mean"], entry_metric["ci95"]
    return fmt_ci(None if mean is None else mean * scale, None if ci is None else ci * scale,
                  digits)


def table_markdown(entries: list[dict[str, Any]]) -> str:
    head = ["rank", "agent", "privileged info", "score (mm)"] + [c[1] for c in COLUMNS] + [
        "failures", "compute median / p99 (µs)", "misses of 1 ms (wall / CPU)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        cells = [str(e["rank"]), f"`{e['agent']}`",
                 f"yes ({e['information']})" if e["privileged"] else f"no ({e['information']})",
                 _fmt(e["score"], 3)]
        cells += [_fmt(e["metrics"][m], d, 1e-3 if m == "coil_energy_j" else 1.0)
                  for m, _, d in COLUMNS]
        cells += [f"{e['failures']}/{e['episodes']}",
                  f"{e['compute_us']['median']:.0f} / {e['compute_us']['p99']:.0f}",
                  f"{e['deadline_misses']} / {e['deadline_misses_cpu']}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def scenario_table(entries: list[dict[str, Any]], scenarios: list[str]) -> str:
    head = ["agent"] + scenarios
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        cells = [f"`{e['agent']}`"] + [
            _fmt(e["per_scenario"][s]["peak_gap_deviation_mm"], 2) for s in scenarios]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _provenance(versions: dict[str, str], hardware: dict[str, Any]) -> str:
    env = env_info()
    pkgs = ", ".join(f"{k} {v}" for k, v in versions.items() if v != "not installed")
    return (f"Env {env['id']} (maglev-gym {env['maglev_gym']}); {pkgs}. Hardware: "
            f"{hardware.get('cpu')} ({hardware.get('cores')} cores, {hardware.get('system')}).")


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite)
    scenario_names = ([s.strip() for s in args.scenarios.split(",") if s.strip()]
                      if args.scenarios else list(suite.scenarios))
    scenarios = [load_scenario(n) for n in scenario_names]
    if args.steps:
        scenarios = [s.with_steps(args.steps) for s in scenarios]
    seeds = list(args.seeds) if args.seeds is not None else list(suite.seeds)
    specs = _agent_specs(suite, args.agents, args.only)
    for spec in specs:
        check_agent(spec, scenarios[0])

    tasks = [EpisodeTask(spec.label, spec, sc, seed)
             for spec in specs for sc in scenarios for seed in seeds]
    advance, bar = progress_bar(len(tasks), "leaderboard")
    with bar:
        results = run_episodes(tasks, args.workers, advance)
    rows = [r.row for r in results]
    entries = rank([summarize_agent([r for r in rows if r["agent"] == s.label], suite.score)
                    for s in specs])

    versions, hardware = io.versions(), io.hardware()
    quick = len(seeds) < MIN_SEEDS or bool(args.steps) or scenario_names != list(suite.scenarios)
    names = [s.name for s in scenarios]
    steps = scenarios[0].steps
    table = table_markdown(entries)
    md = ("# Leaderboard\n\n"
          + ("**Quick run: not the full suite (fewer seeds, scenarios or steps).**\n\n"
             if quick else "")
          + f"Suite: {', '.join(names)}; seeds {seeds}; {steps} steps ({steps / 1000:g} s) per "
          "episode. Generated by `maglev-bench leaderboard`, never edited by hand. Means over "
          "seeds ± the half-width of the 95 % Student-t CI (scenarios averaged per seed first; "
          "deterministic scenarios give the same episode for every seed). Compute: wall time of "
          "`act()` per step, median over episodes of the per-step median, and the worst "
          "episode's 99th percentile; misses count steps over the 1 ms period, in wall time "
          "(includes the time the OS gave other processes) and in the thread's CPU time.\n\n"
          + table + "\n## Ranking rule\n\n" + " ".join(RULE_DOC.split("\n\n", 1)[1].split())
          + "\n\n## Peak gap deviation per scenario (mm)\n\n" + scenario_table(entries, names)
          + "\n## Provenance\n\n" + _provenance(versions, hardware) + "\n")
    config = {"suite": {"scenarios": names, "seeds": seeds, "agents": [s.spec for s in specs],
                        "score": suite.score, "description": suite.description},
              "scenarios": {s.name: s.as_dict() for s in scenarios}, "quick": quick}
    report = {"entries": entries, "rows": rows, "score_rule": suite.score,
              "env": env_info(), "versions": versions, "hardware": hardware,
              "run": run_record(config)}
    write_outputs(args.out, {"leaderboard.json": report, "leaderboard.md": md}, config)
    if args.update_readme:
        update_marked_section(args.update_readme, README_MARK, table)
    print(table)
    print(f"wrote {args.out}/leaderboard.md, leaderboard.json, run.json")
    sys.stdout.flush()
    return 0
