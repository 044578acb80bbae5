"""Subprocess smoke run of ``maglev-bench bench --quick`` (no timing assertions)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_quick_writes_its_outputs(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run(
        [sys.executable, "-m", "maglev_gym.cli.main", "bench", "--quick", "--sizes", "4,16",
         "--no-agents", "--out", str(out)],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "benchmarks.json").read_text())
    assert {"hardware", "versions", "settings", "results", "command"} <= set(record)
    results = record["results"]
    assert [r["env"] for r in results["single_env"]] == ["Pendulum-v1", "MaglevEMS-v0",
                                                         "MaglevEMS-v0"]
    assert {(r["plant"], r["num_envs"]) for r in results["vector_env"]} == {
        (p, n) for p in ("nonlinear", "linear") for n in (4, 16)}
    assert all(r["steps_per_s"] > 0 for r in results["vector_env"] + results["sync_vector_env"])
    assert set(results["ratios"]["single_vs_pendulum"]) == {"nonlinear", "linear"}
    assert results["reproduce"]["available"] is False
    text = (out / "benchmarks.md").read_text()
    assert "Pendulum-v1" in text and "SyncVectorEnv" in text and "## Targets" in text
    assert (out / "run.json").exists()
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporary files


def test_bench_rejects_bad_sizes(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "maglev_gym.cli.main", "bench", "--quick", "--sizes", "0",
         "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "sizes" in proc.stderr
