"""Shared by the JAX tests: a float64 PID that runs unchanged on Python floats and JAX values,
and the numpy and JAX rollouts of one episode from the same draws (load, mismatch, track,
sensor noise)."""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

import maglev_gym  # noqa: F401

KP_A_M, KI_A_MS, KD_AS_M = 6000.0, 60000.0, 60.0
"""PID gains on the measured gap [A/m, A/(m s), A s/m]: stable on both plants under every
load of the tests."""
LOOP_V_A = 172.0
"""The inner P current loop [V/A] of the pure voltage actuator (about w L(z0) at 200 Hz)."""


def clip(x: Any, lo: float, hi: float) -> Any:
    """clip on floats (conditional expressions) or on JAX values (``jnp.clip``)."""
    if isinstance(x, float):
        return lo if x < lo else (hi if x > hi else x)
    import jax.numpy as jnp

    return jnp.clip(x, lo, hi)


def pid(spec: Any, voltage: bool, gap_m: Any, rate_m_s: Any, current_a: Any,
        integral: Any) -> tuple[Any, Any]:
    """(action, next integral) of a PID on the measured gap: the same operations on floats and
    on JAX values (the numpy and JAX rollouts then differ only by rounding)."""
    e = gap_m - spec.reference_gap_m
    integral = integral + e * spec.dt_s
    target_a = spec.operating_current_a + KP_A_M * e + KI_A_MS * integral + KD_AS_M * rate_m_s
    if voltage:  # a = (R i_op + kv (i* - i) - R i_op) / V_max: the voltage about its operating value
        return clip(LOOP_V_A * (target_a - current_a) / 440.0, -1.0, 1.0), integral
    return clip((target_a - spec.operating_current_a) / spec.action_scale_a, -1.0, 1.0), integral


def numpy_rollout(options: dict, seed: int, steps: int) -> tuple[dict, list[dict], list, Any, list]:
    """(the episode's draws in ``MaglevJaxEnv.numpy_draw`` form, the infos from reset on, the
    rewards, the sensor's standard normals, the observations from reset on) of the numpy env
    under ``pid``."""
    env = gym.make("MaglevEMS-v0", max_episode_steps=steps, **options)
    core = env.unwrapped.core
    rng = seeding.np_random(seed)[0]
    draw = core.draw_episode(rng)  # what reset(seed=seed) draws
    normals = rng.standard_normal(steps) if core.sensor is not None and core.sensor.noisy \
        else None
    obs, info = env.reset(seed=seed)
    observations = [obs]
    spec = env.unwrapped.control_spec
    voltage = options.get("actuator") == "voltage"
    infos, rewards, integral = [info], [], 0.0
    for _ in range(steps):
        a, integral = pid(spec, voltage, info["measured_gap_m"].item(),
                          info["measured_rate_m_s"].item(), info["current_a"].item(), integral)
        obs, r, term, trunc, info = env.step(np.array([a]))
        observations.append(obs)
        infos.append(info)
        rewards.append(r)
        if term or trunc:
            break
    from maglev_gym.jax import MaglevJaxEnv

    return MaglevJaxEnv.numpy_draw(draw), infos, rewards, normals, observations


def jax_rollout(env: Any, params: Any, draw: dict, steps: int, normals: Any) -> tuple:
    """The JAX env's episode from ``draw`` under ``pid`` (a jitted scan of ``transition``):
    (the reset's info, the steps' infos stacked, rewards, terminated flags, observations from
    reset on)."""
    import jax
    import jax.numpy as jnp

    spec = env.control_spec
    voltage = env.options.actuator == "voltage"
    import maglev_gym.jax as mj

    with mj.x64():
        def body(carry: tuple, noise: Any) -> tuple:
            state, info, integral = carry
            a, integral = pid(spec, voltage, info["measured_gap_m"], info["measured_rate_m_s"],
                              info["current_a"], integral)
            obs, state, r, term, info = env.transition(state, a, noise, params)
            return (state, info, integral), (info, r, term, obs)

        @jax.jit
        def run(draw: dict, xs: Any) -> tuple:
            obs0, state = env.start(draw, params)
            info0 = env.reset_info(state, params)
            _, (infos, r, term, obs) = jax.lax.scan(body, (state, info0, jnp.float64(0.0)), xs,
                                                    length=steps)
            return info0, infos, r, term, jnp.concatenate([obs0[None], obs])

        xs = None if normals is None else jnp.asarray(normals)
        info0, infos, r, term, obs = run(draw, xs)
    return info0, infos, np.asarray(r), np.asarray(term), np.asarray(obs)


SCALES = {"gap_m": 1e-3, "velocity_m_s": 1e-2, "acceleration_m_s2": 1.0, "current_a": 1.0,
          "disturbance_n": 1e3, "time_s": 1e-3, "measured_gap_m": 1e-3, "measured_rate_m_s": 1e-2,
          "coil_voltage_v": 1.0, "track_offset_m": 1e-3}
"""Each info quantity's scale (the observation's scales: 1 mm, 1 cm/s, 1 kN; 1 m/s^2, 1 A, 1 V):
the floor of the relative error's denominator, for quantities whose peak is near zero."""


def relative_errors(np_infos: list[dict], info0: dict, infos: dict, keys: Any) -> dict:
    """Per info key: max_t |jax - numpy| / max(max_t |numpy|, its ``SCALES`` entry) over the
    episode (numpy's episode may end before the scan's length: compared up to its end)."""
    n = len(np_infos)
    out = {}
    for k in keys:
        ref = np.array([i[k] for i in np_infos], dtype=float)
        got = np.concatenate([[np.asarray(info0[k])], np.asarray(infos[k])[: n - 1]]).astype(float)
        scale = max(float(np.max(np.abs(ref))), SCALES[k])
        out[k] = float(np.max(np.abs(got - ref)) / scale)
    return out


def copy_options(options: dict) -> dict:
    """A deep copy (the envs keep what they are given)."""
    return copy.deepcopy(options)
