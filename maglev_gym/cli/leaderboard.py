"""``maglev-bench leaderboard``: every registered baseline (and any agents given) on the suite
of ``configs/leaderboard.yaml``; writes ``leaderboard.md``, ``leaderboard.json`` and ``run.json``,
and with the suite's robustness part ``rejection_curve.png`` and ``rejection_curve.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from maglev_gym.benchmark.agent_spec import AgentSpec, AgentSpecError, registered_baselines
from maglev_gym.benchmark.harness import EpisodeTask, run_episodes
from maglev_gym.benchmark.leaderboard import (
    BASELINES,
    MIN_SEEDS,
    Suite,
    load_suite,
    rank,
    rejection_curve,
    summarize_agent,
)
from maglev_gym.benchmark.leaderboard import __doc__ as RULE_DOC
from maglev_gym.benchmark.scenarios import load_scenario
from maglev_gym.cli._common import (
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
from maglev_gym.common import files as io
from maglev_gym.common.paths import REPO_DIR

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
    parser.add_argument("--robustness", default=None, metavar="A,B",
                        help="override the suite's robustness scenarios ('' for none)")
    parser.add_argument("--curve", default=None, metavar="A,B",
                        help="override the suite's rejection-curve scenarios ('' for none)")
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
        else:  # a suite's policy path is relative to the repository, wherever this runs
            in_repo = REPO_DIR / entry
            names.append(str(in_repo) if not Path(entry).exists() and in_repo.exists() else entry)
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


def robustness_table(entries: list[dict[str, Any]], scenarios: list[str]) -> str:
    head = ["rank", "agent", "information", "robustness score (mm)"] + scenarios + ["failures"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        cells = [str(e["rank"]), f"`{e['agent']}`", e["information"], _fmt(e["score"], 3)]
        cells += [_fmt(e["per_scenario"][s]["peak_gap_deviation_mm"], 2) for s in scenarios]
        cells.append(f"{e['failures']}/{e['episodes']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def curve_table(curve: dict[str, Any]) -> str:
    head = ["agent", "information"] + [f"{f:g} Hz" for f in curve["frequency_hz"]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for agent, c in curve["agents"].items():
        cells = [f"`{agent}`", c["information"]] + [
            f"{v:.2f}" + (" (failed)" if failed else "")
            for v, failed in zip(c["peak_gap_deviation_mm"], c["failed"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def curve_png(curve: dict[str, Any]) -> bytes:
    """Peak gap deviation against load frequency, one line per agent (log-log)."""
    import io as _io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"none": "-", "estimated": "--", "measured": ":"}
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=120)
    f = curve["frequency_hz"]
    for agent, c in curve["agents"].items():
        y = c["peak_gap_deviation_mm"]
        line, = ax.plot(f, y, styles.get(c["information"], "-"), marker="o",
                        label=f"{agent} ({c['information']})")
        bad = [(fi, yi) for fi, yi, failed in zip(f, y, c["failed"]) if failed]
        if bad:
            ax.plot(*zip(*bad), "x", color=line.get_color(), markersize=10)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("load frequency (Hz)")
    ax.set_ylabel("peak gap deviation (mm)")
    ax.set_title("Disturbance rejection: 2 kN harmonic load, nonlinear plant (x: failed)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _names(text: str | None, default: list[str]) -> list[str]:
    if text is None:
        return list(default)
    return [s.strip() for s in text.split(",") if s.strip()]


def _provenance(versions: dict[str, str], hardware: dict[str, Any]) -> str:
    env = env_info()
    pkgs = ", ".join(f"{k} {v}" for k, v in versions.items() if v != "not installed")
    return (f"Env {env['id']} (maglev-gym {env['maglev_gym']}); {pkgs}. Hardware: "
            f"{hardware.get('cpu')} ({hardware.get('cores')} cores, {hardware.get('system')}).")


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite)
    scenario_names = _names(args.scenarios, suite.scenarios)
    robust_names = _names(args.robustness, suite.robustness)
    curve_spec = suite.rejection_curve
    curve_names = _names(args.curve, curve_spec.scenarios if curve_spec else [])
    def load_all(names: list[str]) -> list:
        loaded = [load_scenario(n) for n in names]
        return [s.with_steps(args.steps) for s in loaded] if args.steps else loaded

    scenarios, robust, curve_scenarios = (load_all(scenario_names), load_all(robust_names),
                                          load_all(curve_names))
    frequencies = {}
    for sc in curve_scenarios:
        f = sc.load_kwargs.get("frequency_hz")
        if sc.load != "harmonic" or not isinstance(f, (int, float)):
            raise ValueError(f"rejection-curve scenario {sc.name!r} needs a harmonic load with a "
                             "fixed frequency_hz")
        frequencies[sc.name] = float(f)
    seeds = list(args.seeds) if args.seeds is not None else list(suite.seeds)
    curve_seeds = list(curve_spec.seeds) if curve_spec else [0]
    if args.seeds is not None:
        curve_seeds = seeds[:1]
    specs = _agent_specs(suite, args.agents, args.only)
    for spec in specs:
        check_agent(spec, scenarios[0])

    tasks = [EpisodeTask(spec.label, spec, sc, seed)
             for spec in specs for sc in scenarios + robust for seed in seeds]
    tasks += [EpisodeTask(spec.label, spec, sc, seed)
              for spec in specs for sc in curve_scenarios for seed in curve_seeds]
    advance, bar = progress_bar(len(tasks), "leaderboard")
    with bar:
        results = run_episodes(tasks, args.workers, advance)
    all_rows = [r.row for r in results]
    main_set, robust_set = set(scenario_names), set(robust_names)
    rows = [r for r in all_rows if r["scenario"] in main_set]
    robust_rows = [r for r in all_rows if r["scenario"] in robust_set]
    curve_rows = [r for r in all_rows if r["scenario"] in frequencies]
    entries = rank([summarize_agent([r for r in rows if r["agent"] == s.label], suite.score)
                    for s in specs])
    robust_entries = rank([summarize_agent([r for r in robust_rows if r["agent"] == s.label],
                                           suite.score) for s in specs]) if robust else []
    curve = rejection_curve(curve_rows, frequencies, suite.score) if curve_scenarios else None

    versions, hardware = io.versions(), io.hardware()
    quick = (len(seeds) < MIN_SEEDS or bool(args.steps) or scenario_names != list(suite.scenarios)
             or robust_names != list(suite.robustness)
             or curve_names != (list(curve_spec.scenarios) if curve_spec else []))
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
          "(includes the time the OS gave other processes) and in the thread's CPU time. "
          "Information tiers: `none` (gap and gap rate only), `estimated` (the agent estimates "
          "the load itself, e.g. `mpc-dob`), `measured` (reads the measured load: privileged)."
          "\n\n"
          + table + "\n## Ranking rule\n\n" + " ".join(RULE_DOC.split("\n\n", 1)[1].split())
          + "\n\n## Peak gap deviation per scenario (mm)\n\n" + scenario_table(entries, names))
    if robust_entries:
        md += ("\n## Robustness (beyond the paper)\n\n"
               f"Scenarios: {', '.join(robust_names)}; seeds {seeds}; "
               f"{robust[0].steps} steps per episode. Ranked by the same rule as the main table "
               "(mean peak gap deviation in mm, a failed episode counting "
               f"{suite.score.failure_value:g} mm), separately from it; columns: peak gap "
               "deviation per scenario (mm).\n\n" + robustness_table(robust_entries, robust_names))
    files: dict[str, Any] = {}
    if curve is not None:
        md += ("\n## Disturbance-rejection curve\n\n"
               f"Peak gap deviation (mm) against the frequency of a harmonic load "
               f"({', '.join(curve['scenarios'])}; seeds {curve_seeds}; "
               f"{curve_scenarios[0].steps} steps). ![rejection curve](rejection_curve.png)\n\n"
               + curve_table(curve))
        files["rejection_curve.json"] = {**curve, "seeds": curve_seeds, "env": env_info()}
        files["rejection_curve.png"] = curve_png(curve)
    md += "\n## Provenance\n\n" + _provenance(versions, hardware) + "\n"
    all_scenarios = scenarios + robust + curve_scenarios
    config = {"suite": {"scenarios": names, "robustness": robust_names,
                        "rejection_curve": {"scenarios": curve_names, "seeds": curve_seeds},
                        "seeds": seeds, "agents": [s.spec for s in specs],
                        "score": suite.score, "description": suite.description},
              "scenarios": {s.name: s.as_dict() for s in all_scenarios}, "quick": quick}
    report = {"entries": entries, "rows": rows, "robustness_entries": robust_entries,
              "robustness_rows": robust_rows, "rejection_curve_rows": curve_rows,
              "score_rule": suite.score, "env": env_info(), "versions": versions,
              "hardware": hardware, "run": run_record(config)}
    write_outputs(args.out, {"leaderboard.json": report, "leaderboard.md": md, **files}, config)
    if args.update_readme:
        update_marked_section(args.update_readme, README_MARK, table)
    print(table)
    written = ["leaderboard.md", "leaderboard.json", *files, "run.json"]
    print(f"wrote {args.out}/" + ", ".join(written))
    sys.stdout.flush()
    return 0
