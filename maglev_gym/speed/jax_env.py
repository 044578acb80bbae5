"""``maglev-bench bench --env-backend jax``: the JAX backend's speed against the field's anchors.

One scan harness for every functional env: ``jit(vmap over N of lax.scan over T steps)`` of
``step(key, state, random action)`` with the env's own auto-reset, random actions drawn inside
the scan (the same cost for every env), timed after compilation (``block_until_ready``). It
rolls out ``maglev_gym.jax`` (both plants, default options and every realism option on) and
gymnax's CartPole-v1 (if gymnax is installed). Beside them, in the same run: Gymnasium's numpy
``CartPoleVectorEnv`` and the ``MaglevJaxVectorEnv`` bridge (one call per step) at the same N.
The measurements are interleaved over ``repeats`` rounds, each figure the best of its rounds,
ratios from the same run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

ALL_REALISM: dict[str, Any] = {
    "load": "step", "load_kwargs": {"magnitude_n": (2000.0, 6000.0), "time_s": (1.0, 2.0)},
    "actuator": "voltage_loop",
    "sensor": {"gap_noise_std_m": 1e-5, "gap_quantization_m": 5e-6, "delay_steps": 1},
    "mismatch": {"mass_factor": (0.85, 1.15), "pole_area_factor": (0.9, 1.1),
                 "turns_factor": (0.95, 1.05), "load_share": (0.8, 1.2)},
    "track": {"amplitude_scale": 0.25, "n_components": 100},
}
"""Every realism option on, each as the robustness suite sets it (its step load, which the
weakest mismatched magnet can hold; the voltage-driven coil under the current loop)."""

def realism(plant: str) -> dict[str, Any]:
    """``ALL_REALISM`` for ``plant``: the linear plant has no coil (the voltage drive needs the
    nonlinear magnet), so it keeps the current actuator and every other option."""
    if plant == "nonlinear":
        return ALL_REALISM
    return {k: v for k, v in ALL_REALISM.items() if k != "actuator"}


TARGETS = {"scan_vs_cartpole_vector_env": 10.0, "scan_vs_gymnax_cartpole": 1.0,
           "bridge_vs_cartpole_vector_env": 3.0}
"""The JAX backend's speed targets at N = 4096."""
DROP_IN_TARGETS = {("nonlinear_default_float32", "cartpole"): 1.5,
                   ("nonlinear_default_float32", "pendulum"): 1.2,
                   ("nonlinear_default", "cartpole"): 1.2}
"""The gymnax drop-in's targets (scan against gymnax's scan, the same keys): float32 at least
1.5x CartPole-v1 and 1.2x Pendulum-v1; float64 at least 1.2x CartPole-v1."""
GYMNAX_ENVS = {"cartpole": "CartPole-v1", "pendulum": "Pendulum-v1"}
"""gymnax's classic-control anchors, by the plant name of their rows."""


@dataclass(frozen=True)
class JaxBenchSettings:
    """Sizes of the runs; ``quick()`` for smoke tests (the numbers mean nothing)."""

    num_envs: int = 4096
    scan_steps: int = 200
    bridge_steps: int = 200
    numpy_env_steps: int = 2_000_000
    repeats: int = 3
    plants: tuple[str, ...] = ("nonlinear", "linear")
    device: str = "cpu"
    realism: bool = True
    """Also the scans with every realism option on."""
    float32: bool = True
    """Also the default options' scans in float32 (the float64 against float32 cost)."""
    cheap_prng: str | None = "unsafe_rbg"
    """Also the default options' scans (and gymnax's) with keys of this ``jax.random``
    implementation instead of threefry, in the harness and the envs alike (the benchmark only:
    the envs' own default stays JAX's): what the step costs without threefry on the CPU."""

    @classmethod
    def quick(cls) -> JaxBenchSettings:
        """Tiny runs of the default options (seconds; the numbers mean nothing)."""
        return cls(num_envs=64, scan_steps=20, bridge_steps=10, numpy_env_steps=5_000,
                   repeats=1, plants=("nonlinear",), realism=False, float32=False,
                   cheap_prng=None)


class Measurement:
    """One figure: ``once()`` times a run and returns env steps/s; the best is kept."""

    def __init__(self, label: str, meta: dict[str, Any], once: Callable[[], float]) -> None:
        self.label, self.meta, self.once, self.best = label, meta, once, 0.0

    def run(self) -> None:
        """Time one more run."""
        self.best = max(self.best, self.once())

    @property
    def result(self) -> dict[str, Any]:
        """The figure's record."""
        return {"label": self.label, **self.meta, "steps_per_s": self.best}


def scan_rollout(reset: Callable, step: Callable, params: Any, sample: Callable, n: int,
                 steps: int, scope: Callable[[], Any], prng: str = "threefry2x32"
                 ) -> Callable[[], float]:
    """A timed run of the scan harness (module docstring), compiled before it returns; its
    keys (and so every draw of the harness and the env) of the ``jax.random`` implementation
    ``prng``."""
    def rollout(key: Any) -> Any:
        obs, state = jax.vmap(reset, in_axes=(0, None))(jax.random.split(key, n), params)

        def body(carry: Any, key: Any) -> tuple:
            state, total = carry
            k_act, k_step = jax.random.split(key)
            actions = sample(k_act, n)
            out = jax.vmap(step, in_axes=(0, 0, 0, None))(  # (gymnax 1.x: 6 outputs)
                jax.random.split(k_step, n), state, actions, params)
            state, reward = out[1], out[2]
            return (state, total + jnp.sum(reward).astype(jnp.float32)), None

        (_, total), _ = jax.lax.scan(body, (state, jnp.zeros((), jnp.float32)),
                                     jax.random.split(key, steps))
        return total

    with scope():
        fn = jax.jit(rollout)
        fn(jax.random.key(0, impl=prng)).block_until_ready()  # compile
    seeds = iter(range(1, 1_000_000))

    def once() -> float:
        with scope():
            key = jax.random.key(next(seeds), impl=prng)
            t0 = time.perf_counter()
            fn(key).block_until_ready()
            return n * steps / (time.perf_counter() - t0)
    return once


def _nothing() -> Any:
    import contextlib

    return contextlib.nullcontext()


def maglev_scan(settings: JaxBenchSettings, plant: str, options: dict[str, Any],
                label: str, dtype: str = "float64", prng: str = "threefry2x32") -> Measurement:
    """The scan harness over ``maglev_gym.jax`` (float64, the default; float32 in JAX's
    default 32-bit mode)."""
    import maglev_gym.jax as mj

    env, params = mj.make(plant=plant, dtype=dtype, **options)

    def sample(key: Any, n: int) -> Any:
        return jax.random.uniform(key, (n, 1), env.dtype, -1.0, 1.0)

    once = scan_rollout(env.reset, env.step, params, sample, settings.num_envs,
                        settings.scan_steps, mj.x64 if dtype == "float64" else _nothing, prng)
    return Measurement(label, {"kind": "maglev_gym.jax scan", "plant": plant,
                               "options": "all realism" if options else "default",
                               "dtype": dtype, "prng": prng, "num_envs": settings.num_envs}, once)


def gymnax_scan(settings: JaxBenchSettings, prng: str = "threefry2x32",
                plant: str = "cartpole") -> Measurement | None:
    """The same harness over gymnax's CartPole-v1 or Pendulum-v1 (``plant``; float32, its own),
    or None without gymnax."""
    try:
        import gymnax
    except ImportError:
        return None
    env, params = gymnax.make(GYMNAX_ENVS[plant])

    def sample(key: Any, n: int) -> Any:
        if plant == "cartpole":
            return jax.random.randint(key, (n,), 0, 2)
        return jax.random.uniform(key, (n, 1), minval=-2.0, maxval=2.0)

    once = scan_rollout(env.reset, env.step, params, sample, settings.num_envs,
                        settings.scan_steps, _nothing, prng)
    label = f"gymnax {GYMNAX_ENVS[plant]} scan" + ("" if prng == "threefry2x32" else f" {prng}")
    return Measurement(label, {
        "kind": "gymnax scan", "plant": plant, "options": "default", "dtype": "float32",
        "prng": prng, "num_envs": settings.num_envs,
        "gymnax": getattr(gymnax, "__version__", "?")}, once)


def _numpy_vector(label: str, meta: dict[str, Any], envs: Any, actions: np.ndarray,
                  batches: int) -> Measurement:
    envs.reset(seed=0)

    def once() -> float:
        step = envs.step
        t0 = time.perf_counter()
        for k in range(batches):
            step(actions[k % len(actions)])
        return batches * envs.num_envs / (time.perf_counter() - t0)
    return Measurement(label, {**meta, "num_envs": envs.num_envs, "batched_steps": batches},
                       once)


def cartpole_vector_env(settings: JaxBenchSettings) -> Measurement:
    """Gymnasium's numpy ``CartPoleVectorEnv`` at N (one call per step; the CPU anchor)."""
    import gymnasium as gym

    n = settings.num_envs
    envs = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    actions = np.random.default_rng(0).integers(0, 2, (16, n))
    return _numpy_vector("CartPoleVectorEnv", {"kind": "CartPoleVectorEnv", "plant": "cartpole"},
                         envs, actions, max(20, settings.numpy_env_steps // n))


def bridge(settings: JaxBenchSettings, plant: str) -> Measurement:
    """The ``MaglevJaxVectorEnv`` bridge at N, numpy actions in, numpy out, one call per step."""
    import gymnasium as gym

    import maglev_gym  # noqa: F401

    n = settings.num_envs
    envs = gym.make_vec("MaglevEMS-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        backend="jax", plant=plant)
    actions = np.random.default_rng(0).uniform(-1, 1, (16, n, 1)).astype(np.float32)
    envs.reset(seed=0)
    envs.step(actions[0])  # compile
    return _numpy_vector(f"bridge {plant}", {"kind": "MaglevJaxVectorEnv", "plant": plant},
                         envs, actions, settings.bridge_steps)


def device_scope(device: str) -> Any:
    """``jax.default_device`` of the first ``device`` ("cpu" or "gpu"); ValueError if none."""
    try:
        devices = jax.devices(device)
    except RuntimeError:
        devices = []
    if not devices:
        raise ValueError(f"--device {device}: JAX sees no {device} (devices: "
                         f"{[str(d) for d in jax.devices()]}); install a CUDA jaxlib on a GPU "
                         f"machine, or use --device cpu")
    return jax.default_device(devices[0])


def collect(settings: JaxBenchSettings, progress: Callable[[str], None] | None = None
            ) -> dict[str, Any]:
    """Build (compile) every measurement, then run them interleaved; the results and ratios."""
    with device_scope(settings.device):
        devices = [str(d) for d in jax.devices(settings.device)]
        scans = [maglev_scan(settings, plant, opts, f"maglev {plant} {name}")
                 for plant in settings.plants
                 for name, opts in (("default", {}), ("all realism", realism(plant)))
                 if opts == {} or settings.realism]
        scans += [maglev_scan(settings, plant, {}, f"maglev {plant} default float32", "float32")
                  for plant in settings.plants if settings.float32]
        cheap = settings.cheap_prng
        scans += [maglev_scan(settings, plant, {}, f"maglev {plant} default {cheap}",
                              prng=cheap) for plant in settings.plants if cheap]
        anchor = gymnax_scan(settings)
        cheap_anchor = gymnax_scan(settings, cheap) if cheap and anchor else None
        pendulum = gymnax_scan(settings, plant="pendulum") if anchor else None
        bridges = [bridge(settings, plant) for plant in settings.plants]
        numpy_anchor = cartpole_vector_env(settings)
        every = [*scans, *(a for a in (anchor, cheap_anchor, pendulum) if a), *bridges,
                 numpy_anchor]
        for r in range(settings.repeats):
            if progress is not None:
                progress(f"round {r + 1}/{settings.repeats}")
            for m in every:
                m.run()
    cartpole = numpy_anchor.best
    ratios: dict[str, Any] = {"scan_vs_cartpole_vector_env": {}, "scan_vs_gymnax_cartpole": {},
                              "scan_vs_gymnax_pendulum": {}, "bridge_vs_cartpole_vector_env": {},
                              "targets_met": {}, "drop_in_targets_met": {}}
    for m in scans:  # (the targets: the envs' own PRNG, threefry)
        key = m.label.removeprefix("maglev ").replace(" ", "_")
        default_prng = m.meta["prng"] == "threefry2x32"
        ratios["scan_vs_cartpole_vector_env"][key] = x = m.best / cartpole
        if default_prng:
            ratios["targets_met"][f"scan_{key}_vs_cartpole_vector_env"] = (
                x >= TARGETS["scan_vs_cartpole_vector_env"])
        same = anchor if default_prng else cheap_anchor  # gymnax with the same keys
        if same is not None:
            ratios["scan_vs_gymnax_cartpole"][key] = y = m.best / same.best
            if default_prng:
                ratios["targets_met"][f"scan_{key}_vs_gymnax"] = (
                    y >= TARGETS["scan_vs_gymnax_cartpole"])
        if default_prng and pendulum is not None:
            ratios["scan_vs_gymnax_pendulum"][key] = m.best / pendulum.best
        for (target_key, gymnax_env), target in DROP_IN_TARGETS.items():
            got = ratios[f"scan_vs_gymnax_{gymnax_env}"].get(key) if key == target_key else None
            if got is not None:
                ratios["drop_in_targets_met"][f"scan_{key}_vs_gymnax_{gymnax_env} >= "
                                              f"{target:g}x"] = got >= target
    for m in bridges:
        key = m.meta["plant"]
        ratios["bridge_vs_cartpole_vector_env"][key] = x = m.best / cartpole
        ratios["targets_met"][f"bridge_{key}_vs_cartpole_vector_env"] = (
            x >= TARGETS["bridge_vs_cartpole_vector_env"])
    return {"devices": devices, "measurements": [m.result for m in every],
            "gymnax": "installed" if anchor else "not installed (pip install gymnax)",
            "ratios": ratios}


def _rate(x: float) -> str:
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.1f} k"


def format_markdown(record: dict[str, Any]) -> str:
    """``jax_benchmarks.md``: the table, the ratios and the targets."""
    r = record["results"]
    hw, ver = record["hardware"], record["versions"]
    lines = [
        "# maglev-gym JAX backend benchmarks", "",
        f"Machine: {hw['cpu']}, {hw['cores']} cores ({hw['system']} {hw['machine']}); JAX "
        f"device {', '.join(r['devices'])}; jax {jax.__version__}, gymnasium "
        f"{ver['gymnasium']}, numpy {ver['numpy']}; gymnax {r['gymnax']}. Command: "
        f"`{' '.join(record['command'])}`.", "",
        "Scan harness: jit(vmap over N of lax.scan over T steps) of step(key, state, random "
        "action) with each env's own auto-reset, timed after compilation; its keys, and so "
        "every draw of the harness and the env, threefry (JAX's default) unless the PRNG column "
        "names another (the benchmark only). Bridge and CartPoleVectorEnv: one Python call per "
        "batched step. Best of the interleaved rounds; ratios from this run (scan against "
        "gymnax: with the same PRNG).", "",
        "| what | plant | options | dtype | PRNG | N | env steps/s |",
        "|---|---|---|---|---|---:|---:|"]
    for m in r["measurements"]:
        lines.append(f"| {m['kind']} | {m['plant']} | {m.get('options', '')} | "
                     f"{m.get('dtype', 'float64' if 'Maglev' in m['kind'] else '')} | "
                     f"{m.get('prng', '')} | {m['num_envs']} | {_rate(m['steps_per_s'])} |")
    ratio = r["ratios"]
    lines += ["", "| ratio | value |", "|---|---:|"]
    for name in ("scan_vs_cartpole_vector_env", "scan_vs_gymnax_cartpole",
                 "scan_vs_gymnax_pendulum", "bridge_vs_cartpole_vector_env"):
        for key, x in ratio.get(name, {}).items():
            lines.append(f"| {name} ({key}) | {x:.2f} |")
    lines += ["", f"Targets (N = 4096): scan >= {TARGETS['scan_vs_cartpole_vector_env']:.0f}x "
              f"CartPoleVectorEnv and >= {TARGETS['scan_vs_gymnax_cartpole']:.0f}x gymnax "
              f"CartPole-v1; bridge >= {TARGETS['bridge_vs_cartpole_vector_env']:.0f}x "
              "CartPoleVectorEnv.", "", "| target | met |", "|---|---|"]
    lines += [f"| {k} | {'yes' if v else 'NO'} |" for k, v in ratio["targets_met"].items()]
    if ratio.get("drop_in_targets_met"):
        lines += ["", "The gymnax drop-in's targets (scan against gymnax's scan, threefry keys):", "",
                  "| target | met |", "|---|---|"]
        lines += [f"| {k} | {'yes' if v else 'NO'} |"
                  for k, v in ratio["drop_in_targets_met"].items()]
    return "\n".join(lines) + "\n"
