"""What the process boundary costs: ``python -m maglev_gym.speed.isolation``.

Two measurements, each interleaved in one run (in-process, process, in-process, ...), with the
best and the median of the repetitions:

* per step: the median act wall time of an episode (``compute_median_us`` of its row: in a
  process the whole round trip through the pipe) of each agent, in-process and in its process;
  the overhead is their difference. The anchor measured in the same run is a plain pipe round
  trip (a Python child echoing 37 bytes).
* a small leaderboard from scratch, through the library calls the leaderboard makes
  (``check_agent`` of every agent, then one ``run_episodes`` over every agent x scenario x seed,
  2 workers): the suite's agents (baselines and committed policies) on its main scenarios with
  seed 0 only, in-process against process.

Writes ``results/benchmarks/isolation.json`` and ``.md`` (``--out``); the numbers are reported,
never asserted (the targets are the issue's: at most 15 us per step, at most 1.3x).
"""

from __future__ import annotations

import argparse
import os
import platform
import select
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.common import files as io
from maglev_gym.evaluation.agent_spec import AgentSpec
from maglev_gym.evaluation.harness import EpisodeTask, check_agent, run_episodes
from maglev_gym.evaluation.scenarios import load_scenario

TARGETS = {"per_step_overhead_us": 15.0, "leaderboard_ratio": 1.3}
"""The issue's targets on these machines."""
ECHO = "import os\nwhile True:\n    b = os.read(0, 64)\n    if not b:\n        break\n    os.write(1, b)\n"


def pipe_round_trip_us(n: int = 5000) -> float:
    """The median round trip [us] of 37 bytes through a pipe to a Python child and back."""
    child = subprocess.Popen([sys.executable, "-c", ECHO], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, bufsize=0)
    assert child.stdin is not None and child.stdout is not None
    w, r = child.stdin.fileno(), child.stdout.fileno()
    poll = select.poll()
    poll.register(r, select.POLLIN)
    times = np.empty(n)
    msg = b"x" * 37
    try:
        for i in range(n):
            t0 = time.perf_counter_ns()
            os.write(w, msg)
            poll.poll(2000)
            os.read(r, 64)
            times[i] = time.perf_counter_ns() - t0
    finally:
        child.stdin.close()
        child.wait()
        child.stdout.close()
    return float(np.median(times) / 1e3)


def _summary(values: Sequence[float]) -> dict[str, float]:
    return {"best": float(np.min(values)), "median": float(np.median(values))}


def per_step(agents: Sequence[str], steps: int, repeats: int) -> dict[str, Any]:
    """Median act wall time [us] per agent and isolation, and the pipe anchor (interleaved)."""
    sc = load_scenario("nonlinear-step").with_steps(steps)
    samples: dict[str, dict[str, list[float]]] = {a: {"in-process": [], "process": []}
                                                 for a in agents}
    anchor: list[float] = []
    for _ in range(repeats):
        anchor.append(pipe_round_trip_us())
        for name in agents:
            spec = AgentSpec(name)
            for isolation in ("in-process", "process"):
                (res,) = run_episodes([EpisodeTask(name, spec, sc, 0, isolation=isolation)], 1)
                samples[name][isolation].append(float(res.row["compute_median_us"]))
    out: dict[str, Any] = {"pipe_round_trip_us": _summary(anchor), "agents": {}}
    for name, by in samples.items():
        overhead = [p - i for p, i in zip(by["process"], by["in-process"])]
        out["agents"][name] = {"in_process_us": _summary(by["in-process"]),
                               "process_us": _summary(by["process"]),
                               "overhead_us": _summary(overhead)}
    return out


def leaderboard(seeds: Sequence[int], repeats: int, workers: int) -> dict[str, Any]:
    """Wall time [s] of the reduced leaderboard from scratch, in-process and in processes."""
    from maglev_gym.leaderboard.suite import agent_specs, load_suite

    suite = load_suite()
    specs = agent_specs(suite)
    scenarios = [load_scenario(n) for n in suite.scenarios]
    times: dict[str, list[float]] = {"in-process": [], "process": []}
    for _ in range(repeats):
        for isolation in ("in-process", "process"):
            t0 = time.perf_counter()
            for spec in specs:
                check_agent(spec, scenarios[0], isolation)
            tasks = [EpisodeTask(s.label, s, sc, seed, isolation=isolation)
                     for s in specs for sc in scenarios for seed in seeds]
            run_episodes(tasks, workers)
            times[isolation].append(time.perf_counter() - t0)
    ratios = [p / i for p, i in zip(times["process"], times["in-process"])]
    return {"agents": [s.label for s in specs], "scenarios": suite.scenarios,
            "seeds": list(seeds), "workers": workers, "episodes": len(specs) * len(scenarios)
            * len(seeds), "in_process_s": _summary(times["in-process"]),
            "process_s": _summary(times["process"]), "ratio": _summary(ratios),
            "ratio_of_best": min(times["process"]) / min(times["in-process"])}


def markdown(report: dict[str, Any]) -> str:
    """The report as a short page."""
    step, board = report["per_step"], report["leaderboard"]
    lines = ["# The cost of running agents in their own process", "",
             f"Machine: {report['machine']}. Command: `{report['command']}`. Best / median of "
             f"{report['repeats']} interleaved repetitions.", "",
             f"Plain pipe round trip (anchor, same run): {step['pipe_round_trip_us']['best']:.1f}"
             f" / {step['pipe_round_trip_us']['median']:.1f} us.", "",
             "| agent | in-process act [us] | process act [us] | overhead per step [us] |",
             "|---|---|---|---|"]
    for name, a in step["agents"].items():
        lines.append(f"| {name} | {a['in_process_us']['best']:.1f} / "
                     f"{a['in_process_us']['median']:.1f} | {a['process_us']['best']:.1f} / "
                     f"{a['process_us']['median']:.1f} | {a['overhead_us']['best']:.1f} / "
                     f"{a['overhead_us']['median']:.1f} |")
    lines += ["", f"Target: at most {TARGETS['per_step_overhead_us']:g} us per step.", "",
              f"Leaderboard from scratch (library calls: check_agent of each of the "
              f"{len(board['agents'])} suite agents, then run_episodes of {board['episodes']} "
              f"episodes: the main scenarios, seeds {board['seeds']}, {board['workers']} "
              f"workers): in-process {board['in_process_s']['best']:.1f} / "
              f"{board['in_process_s']['median']:.1f} s, process {board['process_s']['best']:.1f}"
              f" / {board['process_s']['median']:.1f} s, ratio {board['ratio']['best']:.2f} / "
              f"{board['ratio']['median']:.2f} (of the best times: {board['ratio_of_best']:.2f}; "
              f"target at most {TARGETS['leaderboard_ratio']:g}).", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=5000, help="steps of a per-step episode")
    parser.add_argument("--agents", default="pid,lqr,mpc-fd,ppo")
    parser.add_argument("--seeds", default="0", help="leaderboard seeds, comma-separated")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="results/benchmarks")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    report: dict[str, Any] = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.platform()}, "
                   f"load average {load:.2f} at the start (shared machine)",
        "command": "python -m maglev_gym.speed.isolation " + " ".join(argv or sys.argv[1:]),
        "repeats": args.repeats, "targets": TARGETS,
        "per_step": per_step(args.agents.split(","), args.steps, args.repeats),
        "leaderboard": leaderboard([int(s) for s in args.seeds.split(",")], args.repeats,
                                   args.workers)}
    out = Path(args.out)
    io.atomic_write_json(out / "isolation.json", io.json_safe(report))
    io.atomic_write_text(out / "isolation.md", markdown(report))
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
