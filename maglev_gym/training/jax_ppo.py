"""PPO on the JAX backend: env and learner in one compiled program (PureJaxRL style).

One update (``update``): ``n_steps`` steps of every env by ``lax.scan`` over the vmapped
``maglev_gym.jax`` envs (one group per config variant), the actions drawn from a Gaussian
policy on running-normalized observations; GAE (a truncated episode bootstraps with the value
of its final observation, as SB3 does); ``n_epochs`` passes over the shuffled batch in
minibatches (clipped objective, per-minibatch advantage normalization, value loss, gradient
norm clip, Adam from optax); each env's rollout return goes into the windowed return
(``windowed_return``). ``chunk`` runs ``updates_per_chunk`` updates in one ``lax.scan``;
K seeds run together under ``jax.vmap`` (``compiled_init`` / ``compiled_chunk``). The actor and
critic are separate tanh MLPs with orthogonal initialization (SB3's defaults).

This file is the algorithm only; ``training.jax_train`` runs it (chunks, checkpoints,
validation, export).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from maglev_gym.training.jax_config import JaxTrainConfig

Params = dict[str, Any]
"""``{"actor": [(W, b), ...], "critic": [(W, b), ...], "log_std": (1,)}``; W is (in, out)."""

RMS_EPSILON = 1e-8
"""VecNormalize's epsilon: features ``(x - mean) / sqrt(var + eps)``, clipped to ``clip_obs``."""


class RunningStats(NamedTuple):
    """Running mean and variance of the observations (SB3's ``RunningMeanStd``, count from 1e-4)."""

    mean: Any
    var: Any
    count: Any


class TrainState(NamedTuple):
    """Everything one seed's training carries between updates (a pytree of arrays)."""

    params: Params
    opt_state: Any
    stats: RunningStats
    env_states: tuple
    obs: Any
    key: Any
    update: Any
    recent_returns: Any
    """(``window_updates``, n_envs): each env's summed reward over each of its last rollouts."""


class Envs:
    """The training env groups of a config: ``(env, params, size)`` per variant, sizes summing
    to ``n_envs`` (the first groups one larger when it does not divide)."""

    def __init__(self, config: JaxTrainConfig) -> None:
        """Build one ``maglev_gym.jax`` env per variant (``ValueError`` for a bad option)."""
        import maglev_gym.jax as mj

        options = config.variant_options()
        k = len(options)
        sizes = [config.n_envs // k + (1 if j < config.n_envs % k else 0) for j in range(k)]
        self.groups = [(*mj.make(max_episode_steps=config.max_episode_steps, dtype=config.dtype,
                                 **o), n) for o, n in zip(options, sizes)]
        self.n_envs = config.n_envs
        self.x64 = config.dtype == "float64"

    def scope(self) -> Any:
        """The context a transformation of these envs runs in (64-bit mode for float64)."""
        import maglev_gym.jax as mj

        return mj.x64() if self.x64 else contextlib.nullcontext()

    def reset(self, key: Any) -> tuple[tuple, Any]:
        """(per-group states, all observations (n_envs, n_obs) float32)."""
        states, obs = [], []
        for (env, p, n), k in zip(self.groups, jax.random.split(key, len(self.groups))):
            o, s = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k, n), p)
            states.append(s)
            obs.append(o.astype(jnp.float32))
        return tuple(states), jnp.concatenate(obs)

    def step(self, key: Any, states: tuple, actions: Any) -> tuple[Any, tuple, Any, Any, Any, Any]:
        """(obs, states, reward, done, terminated, final obs), all envs, float32 arrays."""
        out: list[list[Any]] = [[], [], [], [], [], []]
        offset = 0
        for (env, p, n), s, k in zip(self.groups, states, jax.random.split(key, len(self.groups))):
            a = actions[offset:offset + n].astype(env.dtype)
            offset += n
            o, s2, r, term, trunc, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k, n), s, a, p)
            d = jnp.logical_or(term, trunc)
            for lst, v in zip(out, (o.astype(jnp.float32), s2, r.astype(jnp.float32), d,
                                    info["terminated"], info["final_observation"]
                                    .astype(jnp.float32))):
                lst.append(v)
        cat = jnp.concatenate
        return (cat(out[0]), tuple(out[1]), cat(out[2]), cat(out[3]), cat(out[4]), cat(out[5]))


# -- the networks ------------------------------------------------------------------------------
def _mlp_init(key: Any, sizes: list[int], out_gain: float) -> list[tuple[Any, Any]]:
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, k in enumerate(keys):
        gain = out_gain if i == len(keys) - 1 else math.sqrt(2.0)
        w = jax.nn.initializers.orthogonal(gain)(k, (sizes[i], sizes[i + 1]), jnp.float32)
        layers.append((w, jnp.zeros(sizes[i + 1], jnp.float32)))
    return layers


def init_params(key: Any, config: JaxTrainConfig, n_obs: int) -> Params:
    """Fresh actor and critic (orthogonal weights: gain sqrt 2 hidden, 0.01 actor out, 1 value)."""
    k_actor, k_critic = jax.random.split(key)
    sizes = [n_obs, *config.net_arch]
    return {"actor": _mlp_init(k_actor, [*sizes, 1], 0.01),
            "critic": _mlp_init(k_critic, [*sizes, 1], 1.0),
            "log_std": jnp.full(1, config.log_std_init, jnp.float32)}


def mlp(layers: list[tuple[Any, Any]], x: Any, activation: Callable[[Any], Any]) -> Any:
    """The MLP's output: activation between layers, a linear last layer."""
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            x = activation(x)
    return x


def activation_of(config: JaxTrainConfig) -> Callable[[Any], Any]:
    """The hidden layers' activation of ``config``."""
    return {"tanh": jnp.tanh, "relu": jax.nn.relu}[config.activation]


def normalize(x: Any, stats: RunningStats, config: JaxTrainConfig) -> Any:
    """The policy's input: observations normalized by ``stats`` and clipped (or raw)."""
    if not config.norm_obs:
        return x
    z = (x - stats.mean) / jnp.sqrt(stats.var + RMS_EPSILON)
    return jnp.clip(z, -config.clip_obs, config.clip_obs)


def update_stats(stats: RunningStats, batch: Any) -> RunningStats:
    """``stats`` merged with a batch (rows: observations), SB3's parallel formula."""
    b_mean, b_var, b_n = batch.mean(0), batch.var(0), batch.shape[0]
    delta = b_mean - stats.mean
    total = stats.count + b_n
    mean = stats.mean + delta * b_n / total
    m2 = stats.var * stats.count + b_var * b_n + delta**2 * stats.count * b_n / total
    return RunningStats(mean, m2 / total, total)


def log_prob(action: Any, mean: Any, log_std: Any) -> Any:
    """The diagonal Gaussian's log-density, summed over the action's entries."""
    z = (action - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


# -- one seed's training -----------------------------------------------------------------------
def optimizer(config: JaxTrainConfig) -> optax.GradientTransformation:
    """Gradient-norm clip then Adam (eps 1e-5, SB3's), the rate annealed to 0 if asked."""
    lr: Any = config.learning_rate
    if config.anneal_lr:
        steps = config.n_updates * config.n_epochs * config.n_minibatches
        lr = optax.linear_schedule(config.learning_rate, 0.0, steps)
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr, eps=1e-5))


def init_state(seed: Any, config: JaxTrainConfig, envs: Envs) -> TrainState:
    """A seed's fresh training state (networks, optimizer, statistics, envs just reset)."""
    key = jax.random.PRNGKey(seed)
    key, k_params, k_env = jax.random.split(key, 3)
    env_states, obs = envs.reset(k_env)
    n_obs = obs.shape[-1]
    params = init_params(k_params, config, n_obs)
    stats = RunningStats(jnp.zeros(n_obs, jnp.float32), jnp.ones(n_obs, jnp.float32),
                         jnp.asarray(1e-4, jnp.float32))
    return TrainState(params, optimizer(config).init(params), stats, env_states, obs, key,
                      jnp.asarray(0, jnp.int32),
                      jnp.zeros((config.window_updates, config.n_envs), jnp.float32))


def windowed_return(recent: Any, update: Any, rollout_return: Any) -> tuple[Any, Any]:
    """(``recent`` with update ``update``'s per-env rollout returns in its ring slot, the mean
    over envs of each env's reward summed over its last ``len(recent)`` rollouts, or over all
    of them while fewer have run)."""
    recent = recent.at[update % recent.shape[0]].set(rollout_return)
    return recent, recent.sum(0).mean()


class Transition(NamedTuple):
    """One step of the rollout buffer (every env)."""

    x: Any
    raw_obs: Any
    action: Any
    log_prob: Any
    value: Any
    reward: Any
    done: Any
    env_reward: Any


def _loss(params: Params, batch: tuple, config: JaxTrainConfig) -> tuple[Any, tuple]:
    x, action, old_logp, advantage, target = batch
    act = activation_of(config)
    mean = mlp(params["actor"], x, act)
    logp = log_prob(action, mean, params["log_std"])
    ratio = jnp.exp(logp - old_logp)
    adv = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
    eps = config.clip_range
    policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - eps, 1 + eps) * adv).mean()
    value = mlp(params["critic"], x, act)[:, 0]
    value_loss = jnp.mean((target - value) ** 2)
    entropy = jnp.sum(params["log_std"] + 0.5 * math.log(2 * math.pi * math.e))
    loss = policy_loss + config.vf_coef * value_loss - config.ent_coef * entropy
    return loss, (policy_loss, value_loss)


def update(state: TrainState, config: JaxTrainConfig, envs: Envs) -> tuple[TrainState, dict]:
    """One PPO update of one seed: rollout, GAE, epochs of minibatch steps."""
    act = activation_of(config)
    opt = optimizer(config)

    def env_step(carry: tuple, _: Any) -> tuple[tuple, Transition]:
        params, stats, env_states, obs, key = carry
        key, k_act, k_env = jax.random.split(key, 3)
        x = normalize(obs, stats, config)
        mean = mlp(params["actor"], x, act)
        action = mean + jnp.exp(params["log_std"]) * jax.random.normal(k_act, mean.shape)
        value = mlp(params["critic"], x, act)[:, 0]
        obs2, env_states, reward, done, terminated, final = envs.step(
            k_env, env_states, jnp.clip(action, -1.0, 1.0))
        truncated = jnp.logical_and(done, jnp.logical_not(terminated))
        final_value = mlp(params["critic"], normalize(final, stats, config), act)[:, 0]
        boot = reward + config.gamma * jnp.where(truncated, final_value, 0.0)
        t = Transition(x, obs, action, log_prob(action, mean, params["log_std"]), value, boot,
                       done.astype(jnp.float32), reward)
        return (params, stats, env_states, obs2, key), t

    carry = (state.params, state.stats, state.env_states, state.obs, state.key)
    (params, stats, env_states, obs, key), traj = jax.lax.scan(env_step, carry, None,
                                                               config.n_steps)
    last_value = mlp(params["critic"], normalize(obs, stats, config), act)[:, 0]

    def gae_step(carry: tuple, t: Transition) -> tuple[tuple, Any]:
        gae, next_value = carry
        delta = t.reward + config.gamma * next_value * (1.0 - t.done) - t.value
        gae = delta + config.gamma * config.gae_lambda * (1.0 - t.done) * gae
        return (gae, t.value), gae

    _, advantages = jax.lax.scan(gae_step, (jnp.zeros_like(last_value), last_value), traj,
                                 reverse=True)
    targets = advantages + traj.value
    n = config.batch_steps
    flat = tuple(a.reshape(n, *a.shape[2:]) for a in
                 (traj.x, traj.action, traj.log_prob, advantages, targets))
    grad_fn = jax.value_and_grad(_loss, has_aux=True)

    def epoch(carry: tuple, _: Any) -> tuple[tuple, Any]:
        params, opt_state, key = carry
        key, k_perm = jax.random.split(key)
        perm = jax.random.permutation(k_perm, n)
        batches = tuple(a[perm].reshape(config.n_minibatches, -1, *a.shape[1:]) for a in flat)

        def minibatch(carry: tuple, batch: tuple) -> tuple[tuple, Any]:
            params, opt_state = carry
            (loss, aux), grads = grad_fn(params, batch, config)
            updates, opt_state = opt.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), (loss, *aux)

        (params, opt_state), losses = jax.lax.scan(minibatch, (params, opt_state), batches)
        return (params, opt_state, key), losses

    (params, opt_state, key), losses = jax.lax.scan(epoch, (params, state.opt_state, key), None,
                                                    config.n_epochs)
    if config.norm_obs:
        stats = update_stats(stats, traj.raw_obs.reshape(n, -1))
    recent, window = windowed_return(state.recent_returns, state.update, traj.env_reward.sum(0))
    metrics = {"reward_per_step": traj.reward.mean(), "loss": losses[0].mean(),
               "policy_loss": losses[1].mean(), "value_loss": losses[2].mean(),
               "episodes_ended": traj.done.sum(), "log_std": params["log_std"][0],
               "windowed_return": window}
    return (TrainState(params, opt_state, stats, env_states, obs, key, state.update + 1, recent),
            metrics)


def chunk(state: TrainState, config: JaxTrainConfig, envs: Envs) -> tuple[TrainState, dict]:
    """``updates_per_chunk`` updates of one seed in one ``lax.scan`` (metrics per update)."""
    def body(s: TrainState, _: Any) -> tuple[TrainState, dict]:
        return update(s, config, envs)
    return jax.lax.scan(body, state, None, config.updates_per_chunk)


def jitted_init(config: JaxTrainConfig, envs: Envs) -> Any:
    """The jitted ``seeds (uint32 array) ->`` their stacked fresh states (axis 0: the seed).

    The seeds are initialized one after the other (``lax.map``), not vmapped: vmapped, the
    orthogonal initialization's QR factorizations (and the linear plant's expm) become batched
    LAPACK calls, which XLA's CPU runtime runs several at once, each fanning its batch out into
    the same intra-op thread pool and waiting for it. With as many such calls as pool threads
    (2 on a 2-core machine) every thread waits and the program deadlocks: a K-seed run hung at
    its start, all threads in ``jax::ParallelBatchMap`` under ``lapack_sgeqrf_ffi``."""
    return jax.jit(lambda seeds: jax.lax.map(lambda s: init_state(s, config, envs), seeds))


def compiled_init(config: JaxTrainConfig, envs: Envs) -> Callable[[list[int]], TrainState]:
    """``seeds ->`` their stacked fresh states (leading axis: the seed), jitted."""
    init = jitted_init(config, envs)

    def run(seeds: list[int]) -> TrainState:
        with envs.scope():
            return init(jnp.asarray(seeds, jnp.uint32))
    return run


def compiled_chunk(config: JaxTrainConfig, envs: Envs) -> Callable[[TrainState],
                                                                   tuple[TrainState, dict]]:
    """``chunk`` of every seed at once (vmapped over the leading axis), jitted; call it inside
    ``envs.scope()``."""
    return jax.jit(jax.vmap(lambda s: chunk(s, config, envs)))


def seed_slice(states: TrainState, i: int) -> TrainState:
    """Seed ``i``'s state out of the stacked states."""
    return jax.tree_util.tree_map(lambda a: a[i], states)


def deterministic_actions(params: Params, stats: RunningStats, obs: Any,
                          config: JaxTrainConfig) -> Any:
    """The policy's deterministic actions (N, 1) for raw observations (N, n_obs), clipped to
    [-1, 1] as the env applies them."""
    x = normalize(jnp.asarray(obs, jnp.float32), stats, config)
    return jnp.clip(mlp(params["actor"], x, activation_of(config)), -1.0, 1.0)


def to_numpy(tree: Any) -> Any:
    """A pytree with numpy leaves."""
    return jax.tree_util.tree_map(np.asarray, tree)
