"""Speed measurements behind ``maglev-bench bench`` (a script's numbers, never test assertions).

Every throughput runs the env under uniformly random actions drawn before the clock starts
(so the policy costs nothing) and resets ended episodes, as RL collection does; an unstable
magnet under random actions ends an episode every ~40-80 steps, so the reset path is included.
A figure is the best of ``repeats`` timed runs (the least disturbed on a shared machine), and
ratios are taken between figures of the same run.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import maglev_gym
from maglev_gym.common.paths import REPO_DIR
from maglev_gym.envs.core import CONTROL_PERIOD_S

ACTION_BATCHES = 64
"""Pre-drawn random action batches cycled through by the vector-env loops."""

TARGETS = {
    "single_vs_pendulum": 2.0,
    "vector_n256_steps_per_s": 5e6,
    "vector_n4096_steps_per_s": 20e6,
    "vector_vs_sync": 100.0,
    "agent_p99_fraction_of_period": 0.25,
}
"""The issue's targets on the project's 2-core machine."""


@dataclass(frozen=True)
class BenchSettings:
    """How much to measure; ``quick()`` is for smoke runs (seconds, numbers meaningless)."""

    single_steps: int = 30_000
    repeats: int = 3
    vector_sizes: tuple[int, ...] = (16, 256, 4096)
    vector_env_steps: int = 1_000_000
    """Env steps per timed vector run (at least 50 batched steps)."""
    sync_num_envs: int = 64
    sync_env_steps: int = 30_000
    plants: tuple[str, ...] = ("nonlinear", "linear")
    agent_steps: int = 5_000
    agents: bool = True
    reproduce: bool = True
    reproduce_timeout_s: float = 3600.0

    @classmethod
    def quick(cls) -> BenchSettings:
        return cls(single_steps=500, repeats=1, vector_env_steps=20_000, sync_env_steps=640,
                   agent_steps=100, reproduce=False)


def _best_rate(run_once, repeats: int) -> float:
    """Best steps/s of ``repeats`` calls of ``run_once() -> (steps, seconds)``."""
    best = 0.0
    for _ in range(repeats):
        steps, seconds = run_once()
        best = max(best, steps / seconds)
    return best


def single_env_rate(env_id: str, steps: int, repeats: int, seed: int = 0,
                    **kwargs: Any) -> dict[str, Any]:
    """Steps/s of one env built by ``gym.make`` (default wrappers kept) under random actions."""
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1000)]
    env.reset(seed=seed)
    episodes = [0]

    def run_once() -> tuple[int, float]:
        step, reset = env.step, env.reset
        t0 = time.perf_counter()
        for k in range(steps):
            _, _, terminated, truncated, _ = step(actions[k % 1000])
            if terminated or truncated:
                reset()
                episodes[0] += 1
        return steps, time.perf_counter() - t0

    rate = _best_rate(run_once, repeats)
    env.close()
    return {"env": env_id, "kwargs": kwargs, "steps_per_s": rate,
            "steps_per_episode": steps * repeats / max(episodes[0], 1)}


def _vector_rate(envs, num_envs: int, env_steps: int, repeats: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (ACTION_BATCHES, num_envs, 1)).astype(np.float32)
    envs.reset(seed=seed)
    batches = max(50, env_steps // num_envs)
    ended = [0]

    def run_once() -> tuple[int, float]:
        step, flags = envs.step, []
        t0 = time.perf_counter()
        for k in range(batches):
            _, _, terminated, truncated, _ = step(actions[k % ACTION_BATCHES])
            flags.append((terminated, truncated))
        seconds = time.perf_counter() - t0
        ended[0] += sum(int(np.count_nonzero(te | tr)) for te, tr in flags)
        return batches * num_envs, seconds

    rate = _best_rate(run_once, repeats)
    envs.close()
    return {"num_envs": num_envs, "steps_per_s": rate, "batched_steps": batches,
            "steps_per_episode": batches * num_envs * repeats / max(ended[0], 1)}


def vector_env_rate(num_envs: int, env_steps: int, repeats: int, plant: str,
                    seed: int = 0) -> dict[str, Any]:
    """Env steps/s of the native batched env from ``gym.make_vec(..., "vector_entry_point")``."""
    envs = gym.make_vec(maglev_gym.ENV_ID, num_envs=num_envs,
                        vectorization_mode="vector_entry_point", plant=plant)
    return {"plant": plant, "kind": "MaglevEMSVectorEnv",
            **_vector_rate(envs, num_envs, env_steps, repeats, seed)}


def sync_vector_rate(num_envs: int, env_steps: int, repeats: int, plant: str,
                     seed: int = 0) -> dict[str, Any]:
    """Env steps/s of Gymnasium's ``SyncVectorEnv`` over single envs from ``gym.make``."""
    envs = gym.make_vec(maglev_gym.ENV_ID, num_envs=num_envs, vectorization_mode="sync",
                        plant=plant)
    return {"plant": plant, "kind": "SyncVectorEnv",
            **_vector_rate(envs, num_envs, env_steps, repeats, seed)}


def agent_timings(steps: int) -> dict[str, Any]:
    """Per-step compute time of every configured agent (``agents.bench.agent_step_times``) on
    the paper's steady scenario, linear plant; ``{"available": False, ...}`` without agents."""
    try:
        from agents.bench import agent_step_times, paper_env
        from agents.registry import agent_names, make
    except ImportError as exc:
        return {"available": False, "reason": f"agents not importable: {exc}"}
    env = paper_env("steady", "linear")
    out: dict[str, Any] = {"available": True, "scenario": "steady", "plant": "linear",
                           "period_us": CONTROL_PERIOD_S * 1e6, "agents": {}}
    jobs: list[tuple[str, str, dict[str, Any]]] = [
        (n, n, {}) for n in agent_names() if n != "sb3"]
    # the learned agent needs a policy: time the committed ones (results/policies/*)
    for folder in sorted((REPO_DIR / "results" / "policies").glob("*/policy.zip")):
        jobs.append((f"sb3:{folder.parent.name}", "sb3", {"path": str(folder.parent)}))
    for label, name, overrides in jobs:
        try:
            agent = make(name, env, **overrides)
        except Exception as exc:  # e.g. a learned agent without a trained policy
            out["agents"][label] = {"skipped": f"{type(exc).__name__}: {exc}"}
            continue
        out["agents"][label] = agent_step_times(agent, env, steps)
    env.close()
    return out


def reproduce_wall_time(timeout_s: float) -> dict[str, Any]:
    """Wall time of ``maglev-bench reproduce`` in a subprocess, writing into a temporary folder."""
    if importlib.util.find_spec("maglev_gym.cli.reproduce") is None:
        return {"available": False, "reason": "maglev-bench reproduce is not built yet"}
    out_dir = tempfile.mkdtemp(prefix="maglev-bench-reproduce-")
    cmd = [sys.executable, "-m", "maglev_gym.cli.main", "reproduce", "--out", out_dir]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"available": True, "ok": False, "reason": f"timed out after {timeout_s:.0f} s"}
    finally:
        seconds = time.perf_counter() - t0
        shutil.rmtree(out_dir, ignore_errors=True)
    result = {"available": True, "ok": proc.returncode == 0, "wall_s": seconds,
              "command": "maglev-bench reproduce"}
    if proc.returncode != 0:
        result["reason"] = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return result


def tasks(settings: BenchSettings) -> list[tuple[str, Any]]:
    """The measurements as (label, thunk) pairs, in the order they run."""
    s = settings
    out: list[tuple[str, Any]] = [
        ("Pendulum-v1", lambda: single_env_rate("Pendulum-v1", s.single_steps, s.repeats))]
    for plant in s.plants:
        out.append((f"MaglevEMS-v0 {plant}", lambda p=plant: single_env_rate(
            maglev_gym.ENV_ID, s.single_steps, s.repeats, plant=p)))
    for plant in s.plants:
        out.append((f"SyncVectorEnv N={s.sync_num_envs} {plant}", lambda p=plant: sync_vector_rate(
            s.sync_num_envs, s.sync_env_steps, s.repeats, p)))
        for n in s.vector_sizes:
            out.append((f"vector N={n} {plant}", lambda p=plant, n=n: vector_env_rate(
                n, s.vector_env_steps, s.repeats, p)))
    if s.agents:
        out.append(("agents", lambda: agent_timings(s.agent_steps)))
    if s.reproduce:
        out.append(("maglev-bench reproduce", lambda: reproduce_wall_time(s.reproduce_timeout_s)))
    return out


def collect(settings: BenchSettings, progress=None) -> dict[str, Any]:
    """Run every measurement; ``progress(label)`` is called before each."""
    skipped = {"available": False, "reason": "skipped (--quick, --no-agents or --no-reproduce)"}
    results: dict[str, Any] = {"single_env": [], "sync_vector_env": [], "vector_env": [],
                               "agents": dict(skipped), "reproduce": dict(skipped)}
    for label, thunk in tasks(settings):
        if progress is not None:
            progress(label)
        value = thunk()
        if label == "agents":
            results["agents"] = value
        elif label == "maglev-bench reproduce":
            results["reproduce"] = value
        elif label.startswith("SyncVectorEnv"):
            results["sync_vector_env"].append(value)
        elif label.startswith("vector"):
            results["vector_env"].append(value)
        else:
            results["single_env"].append(value)
    results["ratios"] = ratios(results)
    return results


def ratios(results: dict[str, Any]) -> dict[str, Any]:
    """Same-run ratios against the baselines, and which targets they meet."""
    single = {r["kwargs"].get("plant", "pendulum"): r["steps_per_s"]
              for r in results["single_env"]}
    pendulum = single.pop("pendulum", None)
    out: dict[str, Any] = {"single_vs_pendulum": {}, "vector_vs_sync": {}, "targets_met": {}}
    for plant, rate in single.items():
        if pendulum:
            out["single_vs_pendulum"][plant] = rate / pendulum
            out["targets_met"][f"single_{plant}_vs_pendulum"] = (
                rate / pendulum >= TARGETS["single_vs_pendulum"])
    sync = {r["plant"]: r["steps_per_s"] for r in results["sync_vector_env"]}
    for r in results["vector_env"]:
        key = f"{r['plant']}_n{r['num_envs']}"
        if r["plant"] in sync:
            out["vector_vs_sync"][key] = r["steps_per_s"] / sync[r["plant"]]
        target = TARGETS.get(f"vector_n{r['num_envs']}_steps_per_s")
        if target is not None:
            out["targets_met"][f"vector_{key}"] = r["steps_per_s"] >= target
            if r["plant"] in sync:
                out["targets_met"][f"vector_{key}_vs_sync"] = (
                    r["steps_per_s"] / sync[r["plant"]] >= TARGETS["vector_vs_sync"])
    agents = results["agents"]
    if agents.get("available"):
        limit_us = TARGETS["agent_p99_fraction_of_period"] * agents["period_us"]
        for name, r in agents["agents"].items():
            if "p99_us" in r:
                out["targets_met"][f"agent_{name}_p99"] = r["p99_us"] <= limit_us
    return out


def _rate(x: float) -> str:
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.1f} k"


def format_markdown(record: dict[str, Any]) -> str:
    """``benchmarks.md``: the tables, the ratios and the targets."""
    r = record["results"]
    ratio = r["ratios"]
    hw, ver = record["hardware"], record["versions"]
    lines = [
        "# maglev-gym benchmarks", "",
        f"Machine: {hw['cpu']}, {hw['cores']} cores ({hw['system']} {hw['machine']}); Python "
        f"{ver['python']}, gymnasium {ver['gymnasium']}, numpy {ver['numpy']}. "
        f"Command: `{' '.join(record['command'])}`.", "",
        "Random actions drawn before timing; ended episodes are reset (an unstable magnet under "
        "random actions ends an episode every few dozen steps, so resets are included). Each "
        "figure is the best of the repeated runs; ratios come from the same run.", "",
        "## Single env through `gym.make` (default wrappers)", "",
        "| env | steps/s | x Pendulum-v1 | steps/episode |", "|---|---:|---:|---:|"]
    for s in r["single_env"]:
        plant = s["kwargs"].get("plant")
        x = ratio["single_vs_pendulum"].get(plant) if plant else 1.0
        name = f"{s['env']} ({plant})" if plant else s["env"]
        lines.append(f"| {name} | {_rate(s['steps_per_s'])} | "
                     f"{'' if x is None else f'{x:.2f}'} | {s['steps_per_episode']:.0f} |")
    lines += ["", f"Target: >= {TARGETS['single_vs_pendulum']:.0f}x Pendulum-v1.", "",
              "## Vector envs (env steps/s)", "",
              "| plant | kind | N | env steps/s | x SyncVectorEnv | steps/episode |",
              "|---|---|---:|---:|---:|---:|"]
    for s in r["sync_vector_env"] + r["vector_env"]:
        x = ratio["vector_vs_sync"].get(f"{s['plant']}_n{s['num_envs']}")
        lines.append(f"| {s['plant']} | {s['kind']} | {s['num_envs']} | "
                     f"{_rate(s['steps_per_s'])} | {'1.00' if x is None else f'{x:.0f}'} | "
                     f"{s['steps_per_episode']:.0f} |")
    lines += ["", "Targets: >= 5 M env steps/s at N = 256, >= 20 M at N = 4096, >= 100x "
              "SyncVectorEnv.", "", "## Agents: compute time of `act` per step", ""]
    agents = r["agents"]
    if agents.get("available"):
        limit = TARGETS["agent_p99_fraction_of_period"] * agents["period_us"]
        lines += [f"{agents['scenario']} load, {agents['plant']} plant; control period "
                  f"{agents['period_us']:.0f} us, target p99 <= {limit:.0f} us.", "",
                  "| agent | median us | p99 us | max us | p99 / period |",
                  "|---|---:|---:|---:|---:|"]
        for name, a in agents["agents"].items():
            if "p99_us" in a:
                lines.append(f"| {name} | {a['median_us']:.1f} | {a['p99_us']:.1f} | "
                             f"{a['max_us']:.0f} | {a['p99_us'] / agents['period_us']:.1%} |")
            else:
                lines.append(f"| {name} | skipped: {a['skipped']} | | | |")
    else:
        lines.append(f"Not measured: {agents.get('reason')}.")
    rep = r["reproduce"]
    lines += ["", "## `maglev-bench reproduce`", ""]
    if rep.get("available") and "wall_s" in rep:
        lines.append(f"Wall time {rep['wall_s']:.1f} s" + ("" if rep["ok"] else
                                                          f" (failed: {rep.get('reason')})") + ".")
    else:
        lines.append(f"Not measured: {rep.get('reason')}.")
    lines += ["", "## Targets", "", "| target | met |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in ratio["targets_met"].items()]
    return "\n".join(lines) + "\n"
