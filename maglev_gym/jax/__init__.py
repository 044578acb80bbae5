"""``maglev_gym.jax``: ``MaglevEMS-v0`` as pure JAX functions (the optional extra ``jax``).

``env, params = maglev_gym.jax.make(**options)`` takes the options of
``gym.make("MaglevEMS-v0", ...)`` (``EnvOptions``) plus ``max_episode_steps`` and ``dtype``
(``"float64"``, the default, or ``"float32"``); ``from_scenario(name_or_path)`` builds one from a
scenario YAML. ``env.reset(key, params) -> (obs, state)``, ``env.step(key, state, action,
params) -> (obs, state, reward, done, info)`` with auto-reset (``env.MaglevJaxEnv``); both
work under ``jax.jit``, ``jax.vmap``, ``jax.lax.scan`` and ``jax.grad`` (a float64 env's
transformations inside ``with maglev_gym.jax.x64():``, see ``MaglevJaxEnv``). The step is the numpy
envs' own ``envs.core.Core.step`` run with JAX ops (see ``docs/jax.md``).

Importing ``maglev_gym`` never imports this package (nor JAX).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from maglev_gym.envs.options import MAX_EPISODE_STEPS, EnvOptions
from maglev_gym.jax.env import EnvParams, EnvState, MaglevJaxEnv

__all__ = ["EnvParams", "EnvState", "MaglevJaxEnv", "from_scenario", "make", "x64"]


def x64() -> Any:
    """A context manager: JAX's 64-bit mode inside the block only (``jax.enable_x64(True)``);
    run the jit, scan, vmap or grad of a float64 env's functions inside it."""
    import jax

    return jax.enable_x64(True)


def make(max_episode_steps: int = MAX_EPISODE_STEPS, dtype: Any = "float64",
         **options: Any) -> tuple[MaglevJaxEnv, EnvParams]:
    """(the env, its default ``EnvParams``) for ``options`` (``ValueError`` for a bad one)."""
    env = MaglevJaxEnv(EnvOptions.from_kwargs(options), max_episode_steps, dtype)
    return env, env.default_params()


def from_scenario(name_or_path: str | Path, dtype: Any = "float64") -> tuple[MaglevJaxEnv,
                                                                               EnvParams]:
    """``make`` for a scenario (a name in ``configs/scenarios`` or a YAML path): its options,
    its episode length as ``max_episode_steps``."""
    from maglev_gym.evaluation.scenarios import load_scenario

    scenario = load_scenario(name_or_path)
    env = MaglevJaxEnv(scenario.options, scenario.steps, dtype)
    return env, env.default_params()
