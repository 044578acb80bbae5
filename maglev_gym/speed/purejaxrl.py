"""``python -m maglev_gym.speed.purejaxrl``: PureJaxRL's PPO on ``MaglevEMS-v0`` against the same
script on gymnax's Pendulum-v1, in the same run.

The script is the copy vendored in a checkout's ``tests/purejaxrl/`` (its env-construction lines
changed only: ``gymnax.make`` behind ``LegacyStepAPIWrapper``; ``tests/purejaxrl/README.md``), so
this runs from a clone, with the jax extra and gymnax installed. Each env's whole ``train`` is
jitted, compiled once, then timed (``block_until_ready``) in interleaved rounds, the best of each
kept: env steps per second of the whole PPO (rollouts and updates), and their ratio.
Writes ``purejaxrl.json`` and ``purejaxrl.md`` (default folder ``results/benchmarks``).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

VENDORED = Path(__file__).resolve().parents[2] / "tests" / "purejaxrl"
"""The vendored PureJaxRL files of a checkout."""
TARGET = 1.0
"""PPO steps/s on ``MaglevEMS-v0`` over those on Pendulum-v1 that the drop-in aims at."""
CONFIG: dict[str, Any] = {
    "LR": 3e-4, "NUM_ENVS": 64, "NUM_STEPS": 64, "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4,
    "GAMMA": 0.99, "GAE_LAMBDA": 0.95, "CLIP_EPS": 0.2, "ENT_COEF": 0.0, "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5, "ACTIVATION": "tanh", "ANNEAL_LR": False, "NORMALIZE_ENV": True,
    "DEBUG": False}
"""PureJaxRL's continuous-action defaults, at 64 envs."""
ENVS: dict[str, dict[str, Any]] = {
    "MaglevEMS-v0": {"ENV_NAME": "MaglevEMS-v0", "ENV_KWARGS": {"max_episode_steps": 1000}},
    "Pendulum-v1": {"ENV_NAME": "Pendulum-v1"}}
"""The two envs (the maglev env float32, gymnax's default; 1000-period episodes)."""


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_ppo(folder: Path = VENDORED) -> ModuleType:
    """The vendored ``ppo_continuous_action.py`` as a module. Its ``wrappers`` (and, where
    distrax does not import, ``distrax_shim.py``) are in ``sys.modules`` only while it imports."""
    if not (folder / "ppo_continuous_action.py").is_file():
        raise SystemExit(f"no vendored PureJaxRL script in {folder} (this runs from a clone)")
    import maglev_gym.jax  # noqa: F401  (registers MaglevEMS-v0 with gymnax)

    saved = {name: sys.modules.get(name) for name in ("wrappers", "distrax")}
    try:
        if importlib.util.find_spec("distrax") is None:
            sys.modules["distrax"] = _load("distrax", folder / "distrax_shim.py")
        sys.modules["wrappers"] = _load("wrappers", folder / "wrappers.py")
        return _load("purejaxrl_ppo_continuous_action", folder / "ppo_continuous_action.py")
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def measure(updates: int, repeats: int) -> dict[str, Any]:
    """Steps/s of the whole PPO on each env (best of ``repeats`` interleaved rounds)."""
    import jax

    ppo = load_ppo()
    steps = updates * CONFIG["NUM_STEPS"] * CONFIG["NUM_ENVS"]
    trains = {}
    for name, env in ENVS.items():
        train = jax.jit(ppo.make_train({**CONFIG, **env, "TOTAL_TIMESTEPS": steps}))
        jax.block_until_ready(train(jax.random.PRNGKey(0)))  # compile
        trains[name] = train
    best = dict.fromkeys(trains, 0.0)
    for r in range(repeats):
        for name, train in trains.items():
            t0 = time.perf_counter()
            jax.block_until_ready(train(jax.random.PRNGKey(r + 1)))
            best[name] = max(best[name], steps / (time.perf_counter() - t0))
    ratio = best["MaglevEMS-v0"] / best["Pendulum-v1"]
    return {"env_steps_per_run": steps, "num_envs": CONFIG["NUM_ENVS"], "repeats": repeats,
            "steps_per_s": best, "ratio_maglev_vs_pendulum": ratio, "target": TARGET,
            "target_met": ratio >= TARGET, "devices": [str(d) for d in jax.devices()]}


def format_markdown(record: dict[str, Any]) -> str:
    """The record as the committed ``purejaxrl.md``."""
    hw = record["hardware"]
    lines = ["# PureJaxRL PPO: MaglevEMS-v0 against gymnax Pendulum-v1", "",
             f"Machine: {hw.get('cpu', '?')}, {hw.get('cores', '?')} cores; JAX devices "
             f"{', '.join(record['devices'])}; load average {record['load_average']} at the start. "
             f"Command: `{record['command']}`.", "",
             f"PureJaxRL's `ppo_continuous_action.py` (vendored, `tests/purejaxrl/`), "
             f"{record['num_envs']} envs, {record['env_steps_per_run']} env steps per run, the "
             f"whole jitted `train` timed after compiling; best of {record['repeats']} "
             "interleaved rounds.", "", "| env | PPO env steps/s |", "|---|---:|"]
    lines += [f"| {name} | {v:,.0f} |" for name, v in record["steps_per_s"].items()]
    lines += ["", f"Ratio MaglevEMS-v0 / Pendulum-v1: **{record['ratio_maglev_vs_pendulum']:.3f}** "
              f"(target {record['target']:.1f}: {'met' if record['target_met'] else 'NOT met'})."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Measure and write ``purejaxrl.json`` / ``purejaxrl.md``."""
    import os

    from maglev_gym.common import files

    parser = argparse.ArgumentParser(prog="python -m maglev_gym.speed.purejaxrl",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks"))
    parser.add_argument("--updates", type=int, default=24, help="PPO updates per run")
    parser.add_argument("--repeats", type=int, default=3, help="timed rounds (best kept)")
    args = parser.parse_args(argv)
    if args.updates < 1 or args.repeats < 1:
        parser.error("--updates and --repeats must be at least 1")
    load = [round(x, 2) for x in os.getloadavg()]
    record = {**measure(args.updates, args.repeats), "hardware": files.hardware(),
              "load_average": load, "created": files.now_utc(),
              "command": "python -m maglev_gym.speed.purejaxrl " + " ".join(argv or sys.argv[1:])}
    args.out.mkdir(parents=True, exist_ok=True)
    files.atomic_write_json(args.out / "purejaxrl.json", record)
    files.atomic_write_text(args.out / "purejaxrl.md", format_markdown(record))
    print(format_markdown(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
