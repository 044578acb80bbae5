"""``python -m maglev_gym.speed.vehicle``: the batched ``MaglevVehicle-v0`` (K = 2, rigid) against
``MaglevEMS-v0``'s batched env (nonlinear plant), in vehicle steps/s and env steps/s.

Both run under uniformly random actions drawn before the clock starts, with their autoreset
(``speed.bench``'s loop); the runs are interleaved and each figure is the best of ``--repeats``,
so the ratio compares figures of the same run. The issue's target: the vehicle env at least
0.5x ``MaglevEMS-v0``'s batched steps/s, counted in vehicle steps.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import gymnasium as gym
import numpy as np

import maglev_gym
from maglev_gym.speed.bench import ACTION_BATCHES, Throughput, _vector_rate, vector_env_rate

TARGET_RATIO = 0.5
"""The issue's target: vehicle steps/s >= 0.5 x MaglevEMS-v0's batched env steps/s."""


def vehicle_env_rate(num_envs: int, env_steps: int, seed: int = 0, **options: Any) -> Throughput:
    """Vehicle steps/s of ``MaglevVehicle-v0``'s batched env under random actions."""
    envs = gym.make_vec(maglev_gym.VEHICLE_ENV_ID, num_envs=num_envs,
                        vectorization_mode="vector_entry_point", **options)
    shape = envs.single_action_space.shape
    assert shape is not None
    k = shape[0]
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (ACTION_BATCHES, num_envs, k)).astype(np.float32)
    return _vector_rate(f"MaglevVehicleVectorEnv N={num_envs}",
                        {"kind": "MaglevVehicleVectorEnv", "options": options}, envs, num_envs,
                        env_steps, seed, actions)


def measure(sizes: tuple[int, ...], env_steps: int, repeats: int) -> list[dict[str, Any]]:
    """For each N: both envs' best steps/s of ``repeats`` interleaved runs, and their ratio."""
    pairs = [(n, vehicle_env_rate(n, env_steps, n_magnets=2, guideway="rigid"),
              vector_env_rate(n, env_steps, "nonlinear")) for n in sizes]
    try:
        for _ in range(repeats):
            for _, vehicle, single in pairs:
                vehicle.run()
                single.run()
    finally:
        for _, vehicle, single in pairs:
            vehicle.close()
            single.close()
    return [{"num_envs": n, "vehicle_steps_per_s": v.best, "maglev_ems_steps_per_s": s.best,
             "ratio": v.best / s.best, "target_met": v.best / s.best >= TARGET_RATIO}
            for n, v, s in pairs]


def main(argv: list[str] | None = None) -> None:
    """Print the table (and ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 4096])
    parser.add_argument("--env-steps", type=int, default=1_000_000,
                        help="env steps per timed run (at least 50 batched steps)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    rows = measure(tuple(args.sizes), args.env_steps, args.repeats)
    for r in rows:
        print(f"N={r['num_envs']}: MaglevVehicle-v0 (K=2 rigid) {r['vehicle_steps_per_s']:.4g} "
              f"vehicle steps/s, MaglevEMS-v0 {r['maglev_ems_steps_per_s']:.4g} steps/s, ratio "
              f"{r['ratio']:.3f} (target >= {TARGET_RATIO})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
