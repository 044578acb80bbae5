"""The validation score of the JAX trainer's checkpoints on the JAX backend (``validation_backend: jax``).

The same validation as ``training.validation`` (the numpy one, kept as ``validation_backend:
numpy``): the config's validation envs (``validation.validation_envs``: never a leaderboard
scenario), ``n_eval_episodes`` episodes of each, ``eval_max_episode_steps`` steps, the exported
policy's deterministic action, and the same score (per episode the peak |gap - z0| in mm, a failed
episode the rule's ``failure_value``; the mean over episodes). Here each validation env is a float64
``maglev_gym.jax`` env (the numpy envs' precision), the episodes run as one ``lax.scan`` over the
steps of every validation env at once, vmapped over the episodes and over the K seeds, in one
program compiled once per run (``compile_program``, which a run starts in a thread once the
training program has compiled).

The actor is the export's (``agents.sb3_policy.SB3Policy.policy_actions``, step for step: float32
observations, the saved float64 normalization, the result rounded to float32, the float32
weights in float64 arithmetic, the action clipped and rounded to float32), so a checkpoint is
scored as the leaderboard will run its export.

Episode draws: episode j of validation env i is drawn from ``jax.random.fold_in(fold_in(
PRNGKey(eval_seed), i), j)`` (split into the reset draws and the sensor noise of its steps), the
same at every checkpoint and for every seed, so scores compare across checkpoints and seeds. They
are ``jax.random``'s numbers, not numpy's: the numpy validation's episodes (``eval_seed + j``)
are other draws of the same distributions. ``numpy_draws`` gives that validation's own draws;
fed them, the two backends' scores agree to rounding (the test).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import maglev_gym.jax as mj
from maglev_gym.evaluation.score import DEFAULT_RULE
from maglev_gym.training.jax_config import JaxTrainConfig
from maglev_gym.training.jax_ppo import RMS_EPSILON
from maglev_gym.training.validation import validation_envs

Inputs = tuple[tuple[dict[str, Any], Any], ...]
"""Per validation env: (its episodes' reset draws, stacked (E, ...); the sensor's standard
normals (T, E), or None for a noise-free sensor)."""


class JaxValidation:
    """The validation envs of a config on the JAX backend and the program that scores K seeds."""

    def __init__(self, config: JaxTrainConfig) -> None:
        """One float64 ``maglev_gym.jax`` env per validation env (``ValueError`` for a bad option)."""
        self.config = config
        self.steps = config.eval_max_episode_steps
        self.episodes = config.n_eval_episodes
        self.groups = [mj.make(max_episode_steps=self.steps, dtype="float64", **options)
                       for options in validation_envs(config)]

    def inputs(self) -> Inputs:
        """The validation episodes' draws from the fixed validation key (module docstring)."""
        with mj.x64():
            return jax.jit(self._draws)()

    def _draws(self) -> Inputs:
        root = jax.random.PRNGKey(self.config.eval_seed)
        out = []
        for i, (env, p) in enumerate(self.groups):
            keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(jax.random.fold_in(root, i),
                                                                   jnp.arange(self.episodes))
            k_draw, k_noise = jax.vmap(jax.random.split, out_axes=1)(keys)
            draws = jax.vmap(env.draw_episode, in_axes=(0, None))(k_draw, p)
            normals = (jax.vmap(lambda k: jax.random.normal(k, (self.steps,), jnp.float64),
                                out_axes=1)(k_noise) if env._noisy else None)
            out.append((draws, normals))
        return tuple(out)

    def actions(self, actor: list[tuple[Any, Any]], mean: Any, var: Any, obs: Any) -> Any:
        """One seed's deterministic actions (N, 1) float32 for observations (N, n_obs): the
        export's numpy actor (``SB3Policy.policy_actions``) in JAX, float64 (x64 mode)."""
        x = obs.astype(jnp.float32).astype(jnp.float64)
        if self.config.norm_obs:
            std = jnp.sqrt(var.astype(jnp.float64) + RMS_EPSILON)
            c = self.config.clip_obs
            x = jnp.clip((x - mean.astype(jnp.float64)) / std, -c, c)
            x = x.astype(jnp.float32).astype(jnp.float64)
        act = {"tanh": jnp.tanh, "relu": lambda v: jnp.maximum(v, 0.0)}[self.config.activation]
        for i, (w, b) in enumerate(actor):
            x = x @ w.astype(jnp.float64) + b.astype(jnp.float64)
            if i < len(actor) - 1:
                x = act(x)
        return jnp.clip(x, -1.0, 1.0).astype(jnp.float32)

    def run(self, actor: list[tuple[Any, Any]], mean: Any, var: Any, inputs: Inputs
            ) -> dict[str, Any]:
        """Every seed's episodes (the leading axis of ``actor``, ``mean``, ``var``: the seed):
        per seed and episode (validation envs in order, then episodes) the peak |gap - z0| [mm]
        (failures at the rule's ``failure_value``), the mean reward per step of the horizon, failure flags."""
        n_seeds = mean.shape[0]
        z0 = self.groups[0][0].control_spec.reference_gap_m
        tree = jax.tree_util.tree_map
        states, obs = [], []
        for (env, p), (draws, _) in zip(self.groups, inputs):
            # one episode after the other: a linear env's start computes its expm, and vmapped
            # starts of several groups would be batched LAPACK calls that can deadlock XLA's CPU
            # thread pool (jax_ppo.jitted_init)
            o, s = jax.lax.map(lambda d, env=env, p=p: env.start(d, p), draws)
            states.append(tree(lambda a: jnp.broadcast_to(a, (n_seeds, *a.shape)), s))
            obs.append(jnp.broadcast_to(o, (n_seeds, *o.shape)))
        sizes = [o.shape[1] for o in obs]
        gap0 = jnp.concatenate([s.gap_m for s in states], axis=1)
        total = sum(sizes)
        carry0 = (tuple(states), tuple(obs), jnp.ones((n_seeds, total), bool),
                  jnp.zeros((n_seeds, total), bool), jnp.abs(gap0 - z0),
                  jnp.zeros((n_seeds, total), jnp.float64))
        policy = jax.vmap(self.actions, in_axes=(0, 0, 0, 0))

        def body(carry: tuple, noise: tuple) -> tuple[tuple, None]:
            states, obs, alive, failed, peak, reward_sum = carry
            actions = policy(actor, mean, var, jnp.concatenate(obs, axis=1))
            new_states, new_obs, gaps, rewards, terms = [], [], [], [], []
            offset = 0
            for (env, p), s, n, z in zip(self.groups, states, sizes, noise):
                a = actions[:, offset:offset + n, 0]
                offset += n
                one = jax.vmap(env.transition, in_axes=(0, 0, None if z is None else 0, None))
                o, s2, r, term, info = jax.vmap(one, in_axes=(0, 0, None, None))(s, a, z, p)
                new_states.append(s2)
                new_obs.append(o)
                gaps.append(info["gap_m"])
                rewards.append(r)
                terms.append(term)
            gap, term = jnp.concatenate(gaps, axis=1), jnp.concatenate(terms, axis=1)
            reward_sum = reward_sum + jnp.where(alive, jnp.concatenate(rewards, axis=1), 0.0)
            peak = jnp.where(alive, jnp.maximum(peak, jnp.abs(gap - z0)), peak)
            failed = failed | (alive & term)
            alive = alive & ~term
            return (tuple(new_states), tuple(new_obs), alive, failed, peak, reward_sum), None

        noise = tuple(z for _, z in inputs)
        (_, _, _, failed, peak, reward_sum), _ = jax.lax.scan(body, carry0, noise, self.steps)
        return {"peak_mm": DEFAULT_RULE.peak_scores(1000.0 * peak, failed, jnp.where),
                "reward_per_step": reward_sum / self.steps, "failed": failed}

    def compile_program(self, actor: Any, mean: Any, var: Any, inputs: Inputs
                        ) -> Callable[[Any, Any, Any, Inputs], dict[str, Any]]:
        """``run`` compiled for arguments shaped as these (arrays or ``jax.ShapeDtypeStruct``s:
        the seeds' count, the networks), to be called with such arrays (in x64 mode by itself)."""
        shapes = jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype),
                                        (actor, mean, var, inputs))
        with mj.x64():
            compiled = jax.jit(self.run).lower(*shapes).compile()

        def program(actor: Any, mean: Any, var: Any, inputs: Inputs) -> dict[str, Any]:
            with mj.x64():
                return compiled(actor, mean, var, inputs)
        return program


def summarize(result: dict[str, Any], n_groups: int) -> list[dict[str, Any]]:
    """Per seed, ``validation.validation_score``'s dict (``score``, ``failures``,
    ``mean_reward``, ``per_env``) from ``JaxValidation.run``'s arrays (numpy means, in the
    numpy validation's order)."""
    peak = np.asarray(result["peak_mm"])
    reward = np.asarray(result["reward_per_step"])
    failed = np.asarray(result["failed"])
    out = []
    for k in range(peak.shape[0]):
        per_env = [float(x.mean()) for x in np.split(peak[k], n_groups)]
        out.append({"score": float(peak[k].mean()), "failures": int(failed[k].sum()),
                    "mean_reward": float(reward[k].mean()), "per_env": per_env})
    return out


def numpy_draws(validation: JaxValidation) -> Inputs:
    """The numpy validation's own episodes (``validation.make_validation_env`` reset with
    ``eval_seed``: sub-env j seeded ``eval_seed + j``) as ``Inputs``: its reset draws and its
    sensor's normals, for the parity test."""
    import gymnasium as gym
    from gymnasium.utils import seeding

    from maglev_gym import ENV_ID

    out = []
    j = validation.config.eval_seed
    for options, (env, _) in zip(validation_envs(validation.config), validation.groups):
        numpy_env = gym.make(ENV_ID, **options)
        core = numpy_env.unwrapped.core  # type: ignore[attr-defined]
        numpy_env.close()
        draws, normals = [], []
        for _ in range(validation.episodes):
            rng = seeding.np_random(j)[0]
            j += 1
            draws.append(mj.MaglevJaxEnv.numpy_draw(core.draw_episode(rng)))
            if env._noisy:
                normals.append(rng.standard_normal(validation.steps))
        stacked = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, np.float64)
                                                                for x in xs]), *draws)
        out.append((stacked, np.stack(normals, axis=1) if normals else None))
    return tuple(out)
