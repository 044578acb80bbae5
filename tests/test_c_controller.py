"""The C controller of agents/c/ (the paper's PID speaking the agent protocol), built with the
system compiler and run with --agent exec:PATH, equals the Python PID."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from maglev_gym.evaluation.agent_spec import AgentSpec
from maglev_gym.evaluation.harness import EpisodeTask, run_episodes
from maglev_gym.evaluation.scenarios import load_scenario

SOURCE = Path(__file__).resolve().parents[1] / "agents" / "c" / "pid.c"
TIMING = ("agent", "compute_median_us", "compute_p99_us", "compute_max_us", "deadline_misses",
          "compute_cpu_median_us", "deadline_misses_cpu")


@pytest.fixture(scope="module")
def c_pid(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("c") / "pid"
    subprocess.run([cc, "-O2", "-std=c99", "-Wall", "-Werror", "-ffp-contract=off", "-o",
                    str(exe), str(SOURCE), "-lm"], check=True)
    return exe


@pytest.mark.parametrize("scenario, steps", [("nonlinear-step", 3000), ("paper-harmonic", 2000),
                                             ("robust-noise-delay", 2000)])
def test_the_c_pid_equals_the_python_pid(c_pid, scenario, steps):
    """Tolerance: none. Same law, same float64 operations in the same order (no FMA), the
    action rounded to float32 as the Python agent does: every metric equal bit for bit."""
    sc = load_scenario(scenario).with_steps(steps)
    tasks = [EpisodeTask(label, AgentSpec(spec), sc, s)
             for s in (0, 3) for label, spec in (("c", f"exec:{c_pid}"), ("py", "pid"))]
    results = run_episodes(tasks, workers=1)
    rows = [{k: v for k, v in r.row.items() if k not in TIMING} for r in results]
    assert not rows[0]["failed"]
    assert repr(rows[0]) == repr(rows[1]) and repr(rows[2]) == repr(rows[3])
    assert results[0].diagnostics == results[1].diagnostics  # same counters, from C's JSON
    assert rows[0]["information"] == "none" and results[0].row["compute_cpu_median_us"] != \
        results[0].row["compute_cpu_median_us"]  # NaN: the C agent reports no CPU time


def test_the_cli_runs_the_c_pid(c_pid, tmp_path):
    out = tmp_path / "ev.json"
    r = subprocess.run([sys.executable, "-m", "maglev_gym.cli", "evaluate", "--agent",
                        f"exec:{c_pid}", "--scenario", "nonlinear-step", "--seeds", "0-1",
                        "--steps", "500", "--json", str(out)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    assert report["agent"] == "pid" and report["information"] == "none"
    assert not any(row["failed"] for row in report["rows"])
