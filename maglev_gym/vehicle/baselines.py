"""The vehicle's baselines compared (issue 37's target): each controller of ``controllers`` on
``vehicle-load-step``, ``vehicle-irregularity-300`` and ``vehicle-irregularity-430`` over seeds
0..N-1, per-seed metrics, and the paired difference modal LQR minus PID per scenario.

``maglev-bench vehicle baselines [--seeds N] [--out results/vehicle]`` (``write``) writes
``baselines.json`` (every seed's metrics, the summaries, the paired differences and the run
record: command, settings, versions, hardware) and ``baselines.md`` (the tables), each
atomically (``common.files``).

The controllers (``controllers``): ``pid-paper``, the paper's gains as they are; ``pid``, the
paper's gains mapped to the vehicle's magnet and mass share (``paper_equivalent_gains``);
``lqr``, the decentralised LQR; ``modal-lqr``, the centralised modal LQR. None was tuned on any
episode: the gains follow from the model (``controllers``' docstring), so seeds 0..N-1 are a
test set no choice has seen.

Per seed and magnet, from the env's truth (``info["gap_m"]``, ``info["current_a"]`` after each
step): the RMS and the peak of the gap error delta_j - delta_0, and the RMS current and the RMS
of its deviation from the balance current. An episode that ends early (a gap reaching 2 or
20 mm) is a failure; its gap error is taken to stay at its last value for the rest of the
scenario's steps (the magnet stays on the rail or the catcher), its currents are those of the
steps it ran. Gaps are clipped to the mechanical limits (2 and 20 mm), which only the step that
ends a failed episode can pass (the model has no contact). The score of a seed: the RMS gap
error averaged over the magnets (and the peak, the largest over the magnets). Paired
differences (modal LQR minus each PID, and minus the decentralised LQR; the same seeds): mean
and 95 % Student-t interval, mean +- t_{0.975, n-1} s / sqrt(n), as
``evaluation.metrics.paired_difference_ci95``; "beats" when the whole interval lies below 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import (
    atomic_write_json,
    atomic_write_text,
    hardware,
    json_safe,
    versions,
)
from maglev_gym.vehicle.controllers import (
    DecentralisedLQR,
    DecentralisedPID,
    ModalLQR,
    VehicleController,
    VehicleControlSpec,
    magnet_share_model,
    paper_equivalent_gains,
)
from maglev_gym.vehicle.scenarios import VehicleScenario, load_vehicle_scenario
from maglev_gym.vehicle.vector import MaglevVehicleVectorEnv

SCENARIOS: tuple[str, ...] = ("vehicle-load-step", "vehicle-irregularity-300",
                              "vehicle-irregularity-430")
"""The scenarios of the issue's target."""
CONTROLLER_NAMES: tuple[str, ...] = ("pid-paper", "pid", "lqr", "modal-lqr")
"""The controllers compared, in the tables' order."""
PAIRS: tuple[tuple[str, str], ...] = (("modal-lqr", "pid"), ("modal-lqr", "pid-paper"),
                                      ("modal-lqr", "lqr"))
"""The paired differences (first minus second)."""
DEFAULT_SEEDS = 100
"""Seeds 0..99: the three scenarios and four controllers in about four minutes on 2 cores."""
MAX_SEEDS = 10_000


def make_controller(name: str, spec: VehicleControlSpec) -> VehicleController:
    """The controller ``name`` (``CONTROLLER_NAMES``) of ``spec``."""
    if name == "pid-paper":
        return DecentralisedPID(spec)
    if name == "pid":
        return DecentralisedPID(spec, paper_equivalent_gains(magnet_share_model(
            spec.vehicle.params)))
    if name == "lqr":
        return DecentralisedLQR(spec)
    if name == "modal-lqr":
        return ModalLQR(spec)
    raise ValueError(f"unknown controller {name!r}; allowed: {list(CONTROLLER_NAMES)}")


def run_episodes(scenario: VehicleScenario, controller_name: str, seeds: Sequence[int]
                 ) -> list[dict[str, Any]]:
    """One episode per seed (sub-env j of a batched env reset with seed s_j: the single env's
    episode of that seed), the metrics of each (module docstring)."""
    n, steps = len(seeds), scenario.steps
    env = MaglevVehicleVectorEnv(num_envs=n, max_episode_steps=steps, **scenario.options)
    spec = VehicleControlSpec.of(env)
    controller = make_controller(controller_name, spec)
    magnet = spec.vehicle.params.magnet
    k, z0 = spec.n_magnets, magnet.nominal_gap_m
    i_op = spec.operating_current_a
    obs, info = env.reset(seed=[int(s) for s in seeds])
    controller.reset(n_envs=n)
    live = np.ones(n, dtype=bool)
    ran = np.zeros(n, dtype=np.int64)
    failed = np.zeros(n, dtype=bool)
    sq_gap, peak, last = np.zeros((n, k)), np.zeros((n, k)), np.zeros((n, k))
    sq_i, sq_di = np.zeros((n, k)), np.zeros((n, k))
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(controller.act(obs, info))
        error = np.clip(info["gap_m"], magnet.gap_min_m, magnet.gap_max_m) - z0
        w = live[:, None]
        sq_gap += np.where(w, error**2, 0.0)
        peak = np.where(w, np.maximum(peak, np.abs(error)), peak)
        last = np.where(w, error, last)
        sq_i += np.where(w, info["current_a"]**2, 0.0)
        sq_di += np.where(w, (info["current_a"] - i_op)**2, 0.0)
        ran += live
        failed |= live & terminated
        live &= ~(terminated | truncated)
        if not live.any():
            break
    env.close()
    sq_gap += (steps - ran)[:, None] * last**2  # a failed episode stays where it ended
    rows = []
    for j, seed in enumerate(seeds):
        rms = np.sqrt(sq_gap[j] / steps)
        rows.append({"seed": int(seed), "failed": bool(failed[j]), "steps": int(ran[j]),
                     "rms_gap_error_m": rms.tolist(), "peak_gap_error_m": peak[j].tolist(),
                     "rms_current_a": np.sqrt(sq_i[j] / ran[j]).tolist(),
                     "rms_current_deviation_a": np.sqrt(sq_di[j] / ran[j]).tolist(),
                     "score_rms_gap_error_m": float(np.mean(rms)),
                     "score_peak_gap_error_m": float(np.max(peak[j])),
                     "integrator_held_steps": int(controller.held_steps[j]),
                     "saturated_steps": int(controller.saturated_steps[j])})
    return rows


def mean_t_ci95(values: Sequence[float]) -> dict[str, Any]:
    """Mean and 95 % Student-t interval [low, high] (``evaluation.metrics.mean_ci95``'s
    half-width; NaN bounds with fewer than two values)."""
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    mean = float(np.mean(x)) if n else math.nan
    half = math.nan
    if n > 1:
        from scipy import stats

        half = float(stats.t.ppf(0.975, n - 1) * np.std(x, ddof=1) / math.sqrt(n))
    return {"mean": mean, "ci95": half, "low": mean - half, "high": mean + half, "n": n}


SCORES = ("score_rms_gap_error_m", "score_peak_gap_error_m")


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and 95 % t-interval over the seeds of each score and of the mean RMS current
    deviation; the failures."""
    out: dict[str, Any] = {name: mean_t_ci95([r[name] for r in rows]) for name in SCORES}
    out["rms_current_deviation_a"] = mean_t_ci95([float(np.mean(r["rms_current_deviation_a"]))
                                                  for r in rows])
    out["rms_current_a"] = mean_t_ci95([float(np.mean(r["rms_current_a"])) for r in rows])
    out["failures"] = int(sum(r["failed"] for r in rows))
    return out


def paired(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> dict[str, Any]:
    """first - second on each score, seed by seed: mean, 95 % t-interval, whether it excludes 0,
    and on how many seeds first is lower."""
    by_seed = {r["seed"]: r for r in second}
    out = {}
    for name in SCORES:
        diff = [r[name] - by_seed[r["seed"]][name] for r in first if r["seed"] in by_seed]
        ci = mean_t_ci95(diff)
        ci["excludes_zero"] = bool(ci["high"] < 0.0 or ci["low"] > 0.0)
        ci["first_lower_on"] = int(sum(d < 0.0 for d in diff))
        out[name] = ci
    return out


def compare(n_seeds: int = DEFAULT_SEEDS, scenarios: Sequence[str] = SCENARIOS,
            controllers: Sequence[str] = CONTROLLER_NAMES) -> dict[str, Any]:
    """Every controller on every scenario over seeds 0..n_seeds-1: ``{"scenarios": {name:
    {"description", "steps", "controllers": {controller: {"summary", "seeds"}}, "paired":
    {"modal-lqr - pid": ...}}}}``; ``ValueError`` (``ConfigError``) for a bad count or name."""
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, int) or not 2 <= n_seeds <= MAX_SEEDS:
        raise ValueError(f"the number of seeds must be an integer in [2, {MAX_SEEDS}] (a paired "
                         f"interval needs two), got {n_seeds!r}")
    for name in controllers:
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; allowed: {list(CONTROLLER_NAMES)}")
    loaded = [load_vehicle_scenario(name) for name in scenarios]
    seeds = list(range(n_seeds))
    out: dict[str, Any] = {}
    for scenario in loaded:
        runs = {c: run_episodes(scenario, c, seeds) for c in controllers}
        out[scenario.name] = {
            "description": scenario.description, "steps": scenario.steps,
            "controllers": {c: {"summary": summarise(rows), "seeds": rows}
                            for c, rows in runs.items()},
            "paired": {f"{a} - {b}": paired(runs[a], runs[b]) for a, b in PAIRS
                       if a in runs and b in runs}}
    return {"seeds": seeds, "scenarios": out}


def _mm(ci: dict[str, Any]) -> str:
    return f"{1e3 * ci['mean']:.4f} ± {1e3 * ci['ci95']:.4f}"


def markdown(result: dict[str, Any]) -> str:
    """The tables of ``compare``'s result: per scenario and controller the mean scores with
    their 95 % t half-widths, then the paired differences."""
    n = len(result["seeds"])
    lines = [f"Seeds 0..{n - 1} (the test set; no controller was tuned on an episode). Mean ± "
             "95 % Student-t half-width over the seeds. RMS and peak gap error: the truth, "
             "averaged (RMS) or maximised (peak) over the magnets; a failed episode's gap error "
             "stays at its last value.", "",
             "| scenario | controller | RMS gap error [mm] | peak gap error [mm] | RMS current "
             "deviation [A] | failures |", "|---|---|---|---|---|---|"]
    for name, sc in result["scenarios"].items():
        for c, data in sc["controllers"].items():
            s = data["summary"]
            lines.append(f"| {name} | {c} | {_mm(s['score_rms_gap_error_m'])} | "
                         f"{_mm(s['score_peak_gap_error_m'])} | "
                         f"{s['rms_current_deviation_a']['mean']:.3f} ± "
                         f"{s['rms_current_deviation_a']['ci95']:.3f} | {s['failures']}/{n} |")
    lines += ["", "Paired differences (first minus second, the same seeds): mean and 95 % "
              "Student-t interval [mm]; negative: the first is better.", "",
              "| scenario | difference | RMS gap error: mean [low, high] | excludes 0 | first "
              "lower on | peak gap error: mean [low, high] | excludes 0 |",
              "|---|---|---|---|---|---|---|"]
    for name, sc in result["scenarios"].items():
        for pair, d in sc["paired"].items():
            r, p = d["score_rms_gap_error_m"], d["score_peak_gap_error_m"]
            lines.append(f"| {name} | {pair} | {1e3 * r['mean']:.4f} [{1e3 * r['low']:.4f}, "
                         f"{1e3 * r['high']:.4f}] | {'yes' if r['excludes_zero'] else 'no'} | "
                         f"{r['first_lower_on']}/{r['n']} | {1e3 * p['mean']:.4f} "
                         f"[{1e3 * p['low']:.4f}, {1e3 * p['high']:.4f}] | "
                         f"{'yes' if p['excludes_zero'] else 'no'} |")
    return "\n".join(lines) + "\n"


def write(seeds: int, scenarios: Sequence[str], out: str | Path, command: list[str]) -> str:
    """Run ``compare`` and write ``baselines.json`` and ``baselines.md`` to ``out`` (each
    atomically); the markdown. Bad input (a seed count, a scenario) is a ``UserInputError``."""
    try:
        result = compare(seeds, tuple(scenarios))
    except ValueError as exc:
        raise UserInputError(str(exc)) from None
    out = Path(out)
    record = {"command": command, "settings": {"seeds": seeds,
                                               "scenarios": list(result["scenarios"]),
                                               "controllers": list(CONTROLLER_NAMES)},
              "versions": versions(), "hardware": hardware()}
    atomic_write_json(out / "baselines.json", json_safe({"run": record, **result}))
    text = markdown(result)
    atomic_write_text(out / "baselines.md", "# Vehicle baselines\n\n" + text)
    return text
