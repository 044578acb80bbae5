"""The evaluation harness: run agents on scenarios over a seed list, one flat metric row per
episode, plus the aggregate over seeds.

Any object with ``reset(seed=None)`` and ``act(obs, info) -> action`` is an agent. ``act`` gets
the observation and only what the agent's information tier allows of ``info``
(``maglev_gym.benchmark.tiers``: a fresh read-only view per step); the harness keeps the env's
full ``info`` (the physical truth) for the metrics, and the row's ``information`` is the tier it
enforced. Reading a key the tier does not give fails the episode (``failure`` names the key and
the tier). ``act`` is timed with
``time.perf_counter_ns`` (wall time, the real-time criterion) and ``time.thread_time_ns`` (CPU
time of the thread, which leaves out the time the OS gives to other processes). Seed s resets
both the agent and the env with ``seed=s``, so every agent meets the same initial gaps and load
draws. An action that is not finite ends its episode as a failure (``failure`` says why and
when); the other episodes keep their results. Episodes run in worker processes when
``workers > 1``; the agent must then be given as a picklable factory ``env -> agent`` (such as
``AgentSpec``), which is called in the worker.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from maglev_gym.benchmark.agent_spec import Agent, AgentSpec, diagnostics
from maglev_gym.benchmark.metrics import EpisodeArrays, aggregate, episode_metrics
from maglev_gym.benchmark.scenarios import Scenario
from maglev_gym.benchmark.tiers import forbidden_read, information_tier, tier_view
from maglev_gym.common.errors import UserInputError
from maglev_gym.envs.single import MaglevEMSEnv

AgentFactory = Callable[[Any], Agent]
AgentSource = Agent | AgentFactory
Row = dict[str, Any]


@dataclass(frozen=True)
class Trace:
    """The signals of one episode, for figures: time [s], gap [m], current [A], f_d [N]."""

    time_s: np.ndarray
    gap_m: np.ndarray
    current_a: np.ndarray
    disturbance_n: np.ndarray


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: ``agent`` (factory or agent) on ``scenario`` with ``seed``."""

    label: str
    agent: AgentSource
    scenario: Scenario
    seed: int
    keep_trace: bool = False


@dataclass
class EpisodeResult:
    """One episode's metric row, the agent's diagnostics and (if asked for) its trace."""

    row: Row
    diagnostics: dict[str, Any] = field(default_factory=dict)
    trace: Trace | None = None


def run_episode(task: EpisodeTask) -> EpisodeResult:
    """Run one episode and compute its metrics."""
    scenario = task.scenario
    env = scenario.make_env()
    try:
        agent = task.agent if isinstance(task.agent, Agent) else task.agent(env)
        tier = information_tier(agent)
        check_observation(tier, env)
        view = tier_view(tier)
        agent.reset(seed=task.seed)
        obs, info = env.reset(seed=task.seed)
        n = scenario.steps
        keys = ("time_s", "gap_m", "current_a", "acceleration_m_s2", "disturbance_n",
                "gap_constraint_violated", "current_saturated")
        samples = {k: [info[k]] for k in keys}
        compute_ns = np.empty(n, dtype=np.int64)
        cpu_ns = np.empty(n, dtype=np.int64)
        clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
        act, step = agent.act, env.step
        terminated = truncated = False
        agent_failure = ""
        k = 0
        while k < n and not (terminated or truncated):
            seen = view(info)
            c0 = cpu_clock()
            t0 = clock()
            try:
                action = act(obs, seen)
            except Exception as exc:
                forbidden = forbidden_read(exc)
                if forbidden is None:
                    raise
                agent_failure = f"{forbidden} at step {k}"
                break
            t1 = clock()
            cpu_ns[k] = cpu_clock() - c0
            compute_ns[k] = t1 - t0
            if not np.all(np.isfinite(action)):
                agent_failure = f"non-finite action {np.asarray(action).tolist()} at step {k}"
                break
            obs, _, terminated, truncated, info = step(action)
            for key in keys:
                samples[key].append(info[key])
            k += 1
        arrays = EpisodeArrays(
            **{key: np.asarray(v) for key, v in samples.items()},
            compute_time_s=compute_ns[:k] * 1e-9, compute_cpu_time_s=cpu_ns[:k] * 1e-9,
            touchdown=bool(info["touchdown"]), levitation_lost=bool(info["levitation_lost"]),
            agent_failure=agent_failure)
        core = cast(MaglevEMSEnv, env.unwrapped)
        spec = core.control_spec
        metrics = episode_metrics(arrays, reference_gap_m=spec.reference_gap_m,
                                  settling_band_m=scenario.settling_band_m, period_s=spec.dt_s,
                                  coil_resistance_ohm=core.params.coil_resistance_ohm)
        row: Row = {"agent": task.label, "scenario": scenario.name, "seed": task.seed,
                    "information": tier, "steps": k,
                    "duration_s": float(arrays.time_s[-1]), **metrics}
        trace = Trace(arrays.time_s, arrays.gap_m, arrays.current_a,
                      arrays.disturbance_n) if task.keep_trace else None
        return EpisodeResult(row, diagnostics(agent), trace)
    finally:
        env.close()


def check_observation(tier: str, env: Any) -> None:
    """Refuse (``UserInputError``) an agent below tier ``measured`` on an env whose observation
    holds the load (``observe_disturbance``): the observation would give it what its tier
    forbids."""
    layout = cast(MaglevEMSEnv, env.unwrapped).control_spec.observation
    if tier != "measured" and "disturbance" in layout.names:
        raise UserInputError(f"an agent of information tier {tier!r} cannot run an env that "
                             "observes the disturbance (observe_disturbance: true); only tier "
                             "'measured' may")


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: on Linux, ask the kernel to kill this worker when the process that
    started it dies, even by SIGKILL (``prctl(PR_SET_PDEATHSIG)``), and exit at once if it
    died before this ran; elsewhere nothing. SIGINT is left to the parent, which stops the
    pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform != "linux":
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no prctl: best effort
        return
    if os.getppid() != parent_pid:
        os._exit(1)


def _pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes started by ``spawn``: direct children, so that they die with this
    process (``_die_with_parent``); a forkserver would outlive a killed parent."""
    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_die_with_parent,
                               initargs=(os.getpid(),))


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and kill the workers (an interrupted run ends now)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()


BACKENDS = ("local", "ray")
"""Where ``run_episodes`` runs episodes: local processes, or Ray tasks (``ray_backend``)."""

ProgressFactory = Callable[[int], Callable[[EpisodeResult], None]]
"""Called once with the number of episodes; returns the callback for each finished episode."""


def check_agent(spec: AgentSpec, scenario: Scenario) -> Agent:
    """Build the agent once on ``scenario`` (so bad input fails before any episode runs)."""
    env = scenario.make_env()
    try:
        agent = spec.build(env)
        check_observation(information_tier(agent), env)
        return agent
    finally:
        env.close()


def default_workers(n_tasks: int) -> int:
    """One worker per CPU core, at most one per task."""
    return max(1, min(n_tasks, os.cpu_count() or 1))


def run_episodes(tasks: Sequence[EpisodeTask], workers: int | None = None,
                 progress: Callable[[EpisodeResult], None] | None = None,
                 backend: str = "local", address: str | None = None) -> list[EpisodeResult]:
    """Run ``tasks`` (in parallel processes if ``workers > 1``); results in task order.

    ``progress`` is called once per finished episode (e.g. to advance a progress bar).
    ``backend="ray"`` runs every episode as a Ray task (``ray_backend``), on the cluster at
    ``address`` or on a local Ray with ``workers`` CPUs.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; allowed: {list(BACKENDS)}")
    if backend == "ray":
        from maglev_gym.benchmark.ray_backend import run_episodes_ray

        live = [t.label for t in tasks if isinstance(t.agent, Agent)]
        if live:
            raise ValueError(f"the ray backend needs agent factories, got live agent(s) {live}")
        return run_episodes_ray(tasks, workers, progress, address)
    workers = default_workers(len(tasks)) if workers is None else max(1, workers)
    if workers > 1 and len(tasks) > 1:
        live = [t.label for t in tasks if isinstance(t.agent, Agent)]
        if live:
            raise ValueError(f"parallel runs need agent factories, got live agent(s) {live}; "
                             "pass an AgentSpec or use workers=1")
        pool = _pool(min(workers, len(tasks)))
        try:
            results = []
            for result in pool.map(run_episode, tasks):
                if progress:
                    progress(result)
                results.append(result)
        except BaseException:  # interrupted (SIGINT/SIGTERM) or failed: no worker outlives it
            _stop(pool)
            raise
        pool.shutdown()
        return results
    results = []
    for task in tasks:
        result = run_episode(task)
        if progress:
            progress(result)
        results.append(result)
    return results


def evaluate(agent: AgentSource, scenario: Scenario, seeds: Iterable[int], *,
             label: str | None = None, workers: int = 1,
             progress: Callable[[EpisodeResult], None] | None = None,
             ) -> tuple[list[Row], dict[str, dict[str, float | int]]]:
    """Run ``agent`` on ``scenario`` once per seed: (one metric row per seed, aggregate).

    ``agent`` is an agent object (serial only) or a factory ``env -> agent``; the aggregate maps
    every numeric metric to its mean, 95 % CI half-width and count over the seeds.
    """
    name = label or getattr(agent, "label", None) or type(agent).__name__
    tasks = [EpisodeTask(name, agent, scenario, int(s)) for s in seeds]
    rows = [r.row for r in run_episodes(tasks, workers, progress)]
    return rows, aggregate(rows)
