"""``maglev-bench reproduce``: the paper's experiment (Section 4, Figs. 4-5) beside its numbers.

PID, MPC and MPC-fd on the paper's steady and harmonic loads (scenarios ``paper-steady`` and
``paper-harmonic``: linear model, start at equilibrium, 10 s at 1 kHz, seed 0). Writes
``report.md`` (the table of peak gap deviations and reductions against PID, paper beside ours,
what agrees and what does not, and the choices made where the paper is silent), the figures
``fig4_steady.png`` and ``fig5_harmonic.png``, ``reproduce.json`` (the data behind them) and
``run.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import io as _io
import math
import sys
from typing import Any

import numpy as np

from maglev_gym.benchmark.agent_spec import AgentSpec, information_tier
from maglev_gym.benchmark.harness import EpisodeResult, EpisodeTask, run_episodes
from maglev_gym.benchmark.scenarios import Scenario, load_scenario
from maglev_gym.cli._common import (
    add_run_options,
    check_agent,
    progress_bar,
    run_record,
    update_marked_section,
    write_outputs,
)

HELP = "reproduce the paper's PID / MPC / MPC-fd comparison (table, Figs. 4-5, JSON)"

CONTROLLERS = ("pid", "mpc", "mpc-fd")
DISPLAY = {"pid": "PID", "mpc": "MPC", "mpc-fd": "MPC-fd"}
LOADS = {"steady": "paper-steady", "harmonic": "paper-harmonic"}
FIGURES = {"steady": ("fig4_steady.png", "Fig. 4"), "harmonic": ("fig5_harmonic.png", "Fig. 5")}
SEED = 0
TRACE_EVERY = 10
"""Figures and JSON keep every 10th sample (10 ms); the table uses the full 1 kHz signal."""

PAPER_PEAK_MM = {
    "steady": {"pid": 2.09, "mpc": 1.33, "mpc-fd": 0.71},
    "harmonic": {"pid": 2.78, "mpc": 1.80, "mpc-fd": 0.94},
}
"""Maximum gap fluctuation amplitude [mm], paper Section 4."""

PEAK_TOLERANCE = 0.25
"""Our peak 'agrees in size' with the paper's when within +-25 % of it ..."""
REDUCTION_TOLERANCE_PP = 10.0
"""... and a reduction against PID when within 10 percentage points."""

README_MARK = "paper-table"


def configure(parser: argparse.ArgumentParser) -> None:
    add_run_options(parser, default_out="results/paper")
    parser.add_argument("--controller", dest="controllers", action="append", default=[],
                        metavar="NAME=SPEC",
                        help="replace a controller (pid, mpc, mpc-fd) by another agent SPEC")
    parser.add_argument("--update-readme", metavar="FILE",
                        help=f"rewrite the '{README_MARK}' marked section of FILE with the table")


def _specs(overrides: list[str]) -> dict[str, AgentSpec]:
    specs = {name: AgentSpec(name) for name in CONTROLLERS}
    for item in overrides:
        name, sep, spec = item.partition("=")
        if not sep or name not in specs or not spec:
            raise ValueError(f"--controller expects NAME=SPEC with NAME in {list(CONTROLLERS)}, "
                             f"got {item!r}")
        specs[name] = AgentSpec(spec, label=name)
    return specs


def reduction_pct(peak_mm: float, pid_peak_mm: float) -> float:
    """Change of the peak against PID in % (negative = smaller than PID)."""
    return 100.0 * (peak_mm - pid_peak_mm) / pid_peak_mm


def _ordering(peaks: dict[str, float]) -> list[str]:
    return sorted(peaks, key=lambda c: -peaks[c])


def findings(ours: dict[str, dict[str, float]]) -> list[str]:
    """Plain statements of where our peaks agree with the paper's and where they do not."""
    lines = []
    for load, peaks in ours.items():
        paper = PAPER_PEAK_MM[load]
        order_paper = " > ".join(DISPLAY[c] for c in _ordering(paper))
        order_ours = " > ".join(DISPLAY[c] for c in _ordering(peaks))
        if order_ours == order_paper:
            lines.append(f"{load} load: the ordering matches the paper ({order_ours}, by peak "
                         "gap deviation).")
        else:
            lines.append(f"{load} load: the ordering DIFFERS from the paper: ours {order_ours}, "
                         f"the paper's {order_paper}.")
        off = []
        for c in CONTROLLERS:
            ratio = peaks[c] / paper[c] - 1.0
            if not math.isfinite(ratio) or abs(ratio) > PEAK_TOLERANCE:
                off.append(f"{DISPLAY[c]} peak {peaks[c]:.2f} mm vs {paper[c]:.2f} mm "
                           f"({100 * ratio:+.0f} %)")
            if c != "pid":
                ours_red = reduction_pct(peaks[c], peaks["pid"])
                paper_red = reduction_pct(paper[c], paper["pid"])
                if not abs(ours_red - paper_red) <= REDUCTION_TOLERANCE_PP:
                    off.append(f"{DISPLAY[c]} reduction {ours_red:+.1f} % vs {paper_red:+.1f} % "
                               f"({ours_red - paper_red:+.1f} points)")
        if off:
            lines.append(f"{load} load: the sizes DIFFER from the paper (beyond +-"
                         f"{100 * PEAK_TOLERANCE:.0f} % on a peak or {REDUCTION_TOLERANCE_PP:.0f} "
                         f"points on a reduction): " + "; ".join(off) + ".")
        else:
            lines.append(f"{load} load: every peak is within +-{100 * PEAK_TOLERANCE:.0f} % of "
                         f"the paper's and every reduction within {REDUCTION_TOLERANCE_PP:.0f} "
                         "points.")
    return lines


def table_markdown(ours: dict[str, dict[str, float]], information: dict[str, str]) -> str:
    head = ("| Load | Controller | Disturbance info | Peak, paper (mm) | Peak, ours (mm) "
            "| vs PID, paper | vs PID, ours |\n|---|---|---|---:|---:|---:|---:|\n")
    rows = []
    for load, peaks in ours.items():
        paper = PAPER_PEAK_MM[load]
        for c in CONTROLLERS:
            red_p = "—" if c == "pid" else f"{reduction_pct(paper[c], paper['pid']):+.1f} %"
            red_o = "—" if c == "pid" else f"{reduction_pct(peaks[c], peaks['pid']):+.1f} %"
            rows.append(f"| {load} | {DISPLAY[c]} | {information[c]} | {paper[c]:.2f} | "
                        f"{peaks[c]:.2f} | {red_p} | {red_o} |")
    return head + "\n".join(rows) + "\n"


def _doc_choices(obj: Any) -> list[str]:
    """Paragraphs of an agent's module docstring that state choices the paper leaves open."""
    module = inspect.getmodule(type(obj))
    doc = inspect.getdoc(module) or ""
    keys = ("paper fixes", "not in the paper", "paper gives no", "the paper gives none",
            "not given", "calibrat")
    paras = [" ".join(p.split()) for p in doc.split("\n\n")]
    return [p for p in paras if any(k in p.lower() for k in keys)]


def choices(agents: dict[str, Any], scenarios: dict[str, Scenario]) -> dict[str, Any]:
    """The settings of the three controllers and the loads, with their documentation."""
    out: dict[str, Any] = {"controllers": {}, "loads": {}}
    for c, agent in agents.items():
        settings = getattr(agent, "settings", None)
        out["controllers"][c] = {
            "class": f"{type(agent).__module__}:{type(agent).__qualname__}",
            "information": information_tier(agent),
            "settings": dataclasses.asdict(settings) if dataclasses.is_dataclass(settings) else {},
            "documented_choices": _doc_choices(agent)}
    for load, sc in scenarios.items():
        env = sc.make_env()
        load_obj = env.unwrapped.load
        out["loads"][load] = {"scenario": sc.name, "load": repr(load_obj),
                              "doc": " ".join((inspect.getdoc(type(load_obj)) or "").split())}
        env.close()
    return out


def _choices_markdown(ch: dict[str, Any]) -> str:
    lines = ["## Choices where the paper is silent", ""]
    for load, info in ch["loads"].items():
        lines.append(f"- **{load} load** (`{info['scenario']}`): `{info['load']}`. {info['doc']}")
    seen: set[str] = set()
    for c, info in ch["controllers"].items():
        settings = ", ".join(f"{k} = {v}" for k, v in info["settings"].items())
        lines.append(f"- **{DISPLAY[c]}** (`{info['class']}`, disturbance information: "
                     f"{info['information']}): {settings or 'no settings reported'}.")
        for para in info["documented_choices"]:
            if para not in seen:
                seen.add(para)
                lines.append(f"  - {para}")
    return "\n".join(lines) + "\n"


def _figure(load: str, traces: dict[str, dict[str, list[float]]], time_s: list[float],
            force_kn: list[float]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axf) = plt.subplots(2, 1, figsize=(8.0, 4.8), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1]})
    for c, style in zip(CONTROLLERS, ("-", "--", "-.")):
        ax.plot(time_s, traces[c], style, lw=1.2, label=DISPLAY[c])
    ax.axhline(10.0, color="0.6", lw=0.8)
    ax.set_ylabel("gap (mm)")
    ax.set_title(f"{load} load: gap of the three controllers (analogue of paper "
                 f"{FIGURES[load][1]})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    axf.plot(time_s, force_kn, color="0.3", lw=1.0)
    axf.set_ylabel("load (kN)")
    axf.set_xlabel("time (s)")
    axf.grid(alpha=0.3)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def run(args: argparse.Namespace) -> int:
    scenarios = {load: load_scenario(name) for load, name in LOADS.items()}
    if args.steps:
        scenarios = {k: s.with_steps(args.steps) for k, s in scenarios.items()}
    specs = _specs(args.controllers)
    agents = {c: check_agent(spec, scenarios["steady"]) for c, spec in specs.items()}
    information = {c: information_tier(a) for c, a in agents.items()}

    tasks = [EpisodeTask(c, specs[c], sc, SEED, keep_trace=True)
             for sc in scenarios.values() for c in CONTROLLERS]
    advance, bar = progress_bar(len(tasks), "reproduce")
    with bar:
        results = run_episodes(tasks, args.workers, advance)
    by_key: dict[tuple[str, str], EpisodeResult] = {
        (r.row["scenario"], r.row["agent"]): r for r in results}

    ours: dict[str, dict[str, float]] = {}
    rows, traces = {}, {}
    for load, sc in scenarios.items():
        res = {c: by_key[(sc.name, c)] for c in CONTROLLERS}
        ours[load] = {c: float(r.row["peak_gap_deviation_mm"]) for c, r in res.items()}
        rows[load] = {c: r.row for c, r in res.items()}
        first = res["pid"].trace
        traces[load] = {
            "time_s": first.time_s[::TRACE_EVERY],
            "disturbance_kn": np.asarray(first.disturbance_n[::TRACE_EVERY]) / 1e3,
            "gap_mm": {c: np.round(np.asarray(r.trace.gap_m[::TRACE_EVERY]) * 1e3, 6)
                       for c, r in res.items()}}

    found = findings(ours)
    ch = choices(agents, scenarios)
    table = table_markdown(ours, information)
    steps = next(iter(scenarios.values())).steps
    report_md = (
        "# Paper reproduction: PID, MPC and MPC-fd\n\n"
        "Maximum gap fluctuation amplitude (peak |gap - 10 mm|) over "
        f"{steps / 1000:g} s at 1 kHz, seed {SEED}; generated by `maglev-bench reproduce`, "
        "never edited by hand. \"vs PID\" is the change of the peak against PID.\n\n"
        + table + "\n## Agreement with the paper\n\n" + "".join(f"- {f}\n" for f in found)
        + "\n" + _choices_markdown(ch)
        + "\n## Figures\n\n" + "".join(f"![{load}]({FIGURES[load][0]})\n" for load in LOADS))
    config = {"scenarios": {k: s.as_dict() for k, s in scenarios.items()},
              "controllers": {c: {"spec": s.spec, "overrides": dict(s.overrides)}
                              for c, s in specs.items()}, "seed": SEED}
    report = {"paper_peak_mm": PAPER_PEAK_MM, "ours_peak_mm": ours,
              "reduction_vs_pid_pct": {
                  load: {"paper": {c: reduction_pct(PAPER_PEAK_MM[load][c],
                                                    PAPER_PEAK_MM[load]["pid"])
                                   for c in CONTROLLERS[1:]},
                         "ours": {c: reduction_pct(p[c], p["pid"]) for c in CONTROLLERS[1:]}}
                  for load, p in ours.items()},
              "information": information, "findings": found, "choices": ch, "rows": rows,
              "diagnostics": {r.row["scenario"] + "/" + r.row["agent"]: r.diagnostics
                              for r in results},
              "traces": traces, "run": run_record(config)}
    files: dict[str, Any] = {
        FIGURES[load][0]: _figure(load, traces[load]["gap_mm"], traces[load]["time_s"],
                                  traces[load]["disturbance_kn"]) for load in LOADS}
    files["reproduce.json"] = report
    files["report.md"] = report_md
    write_outputs(args.out, files, config)
    if args.update_readme:
        update_marked_section(args.update_readme, README_MARK, table + "\n"
                              + "".join(f"- {f}\n" for f in found))
    print(table + "\n" + "\n".join(found))
    print(f"wrote {args.out}/report.md, reproduce.json, {FIGURES['steady'][0]}, "
          f"{FIGURES['harmonic'][0]}, run.json")
    sys.stdout.flush()
    return 0
