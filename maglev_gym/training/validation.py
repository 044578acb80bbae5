"""The validation score of a policy during training: the one place it is computed.

The validation envs are a training config's ``validation`` list (option dicts; else the single
``eval_env_kwargs``, else ``env_kwargs``) on top of its observation options. They are model- and
config-selection data only: never a leaderboard scenario (the leaderboard's suites are the test
set). Each runs ``n_eval_episodes`` episodes of ``eval_max_episode_steps`` steps, seeded
``eval_seed + j`` (the same episodes at every evaluation), all at once in one
``MaglevEMSMixtureVecEnv`` with deterministic actions.

Score (lower is better), the leaderboard's ranking rule (``evaluation.score.DEFAULT_RULE``): per
episode the peak |gap - z0| in mm, a failed episode (touch-down or loss of levitation) its
``failure_value``; the mean over episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.envs.mixture import MaglevEMSMixtureVecEnv
from maglev_gym.evaluation.score import DEFAULT_RULE

OBSERVATION_OPTIONS = ("observe_disturbance", "observe_integral")


def validation_envs(config: Any) -> list[dict[str, Any]]:
    """The validation envs' options of a ``TrainConfig`` (observation options from env_kwargs)."""
    obs = {k: config.env_kwargs[k] for k in OBSERVATION_OPTIONS if k in config.env_kwargs}
    if config.validation:
        return [{**v, **obs} for v in config.validation]
    base = config.eval_env_kwargs if config.eval_env_kwargs is not None else config.env_kwargs
    return [{**base, **obs}]


def make_validation_env(config: Any) -> MaglevEMSMixtureVecEnv:
    """The batched validation env: ``n_eval_episodes`` sub-envs per validation env."""
    envs = validation_envs(config)
    obs = {k: envs[0][k] for k in OBSERVATION_OPTIONS if k in envs[0]}
    variants = [{k: v for k, v in e.items() if k not in OBSERVATION_OPTIONS} for e in envs]
    return MaglevEMSMixtureVecEnv(variants, config.n_eval_episodes * len(envs),
                                  max_episode_steps=config.eval_max_episode_steps, **obs)


def run_episodes(act: Callable[[np.ndarray], np.ndarray], env: MaglevEMSMixtureVecEnv,
                 seed: int) -> dict[str, np.ndarray]:
    """One episode in every sub-env under ``act`` (observations -> (N, 1) actions): per sub-env
    the peak gap deviation [mm], the mean reward per step of the horizon, and failure flags."""
    n = env.num_envs
    obs, info = env.reset(seed=seed)
    z0 = env.control_spec.reference_gap_m
    alive = np.ones(n, dtype=bool)
    failed = np.zeros(n, dtype=bool)
    peak = np.abs(np.asarray(info["gap_m"]) - z0)
    total = np.zeros(n)
    horizon = env.max_episode_steps or 1
    while alive.any():
        obs, reward, term, trunc, info = env.step(act(obs))
        total += np.where(alive, reward, 0.0)
        peak = np.where(alive, np.maximum(peak, np.abs(np.asarray(info["gap_m"]) - z0)), peak)
        failed |= alive & term
        alive &= ~(term | trunc)
    peak_mm = DEFAULT_RULE.peak_scores(1000.0 * peak, failed)
    return {"peak_mm": peak_mm, "reward_per_step": total / horizon, "failed": failed}


def validation_score(act: Callable[[np.ndarray], np.ndarray], config: Any,
                     env: MaglevEMSMixtureVecEnv | None = None) -> dict[str, Any]:
    """The validation result of a policy ``act`` (raw observations -> actions): ``score`` (mean
    peak gap deviation in mm, failures at the rule's ``failure_value``; lower is better), ``failures``,
    ``mean_reward`` and the score of each validation env."""
    own = env is None
    env = env or make_validation_env(config)
    try:
        res = run_episodes(act, env, config.eval_seed)
    finally:
        if own:
            env.close()
    k = len(env.sizes)
    per_env = [float(res["peak_mm"][env._variant == i].mean()) for i in range(k)]
    return {"score": float(res["peak_mm"].mean()), "failures": int(res["failed"].sum()),
            "mean_reward": float(res["reward_per_step"].mean()), "per_env": per_env}


def normalized_policy(model: Any, norm: dict[str, Any] | None) -> Callable[[np.ndarray], np.ndarray]:
    """``act`` for ``validation_score``: the SB3 model's deterministic action on observations
    normalized as VecNormalize does (``norm``: mean, var, epsilon, clip_obs; None: raw)."""
    if norm is None or not norm.get("norm_obs", False):
        def act(obs: np.ndarray) -> np.ndarray:
            return model.predict(obs, deterministic=True)[0]
        return act
    mean, var = np.asarray(norm["mean"]), np.asarray(norm["var"])
    scale, clip = 1.0 / np.sqrt(var + norm["epsilon"]), norm["clip_obs"]

    def act_normalized(obs: np.ndarray) -> np.ndarray:
        x = np.clip((obs - mean) * scale, -clip, clip).astype(np.float32)
        return model.predict(x, deterministic=True)[0]
    return act_normalized


def policy_folder_act(folder: str | Path, config: Any) -> Callable[[np.ndarray], np.ndarray]:
    """``act`` of an exported policy folder, loaded weights-only (``maglev_gym.agents.sb3_policy``)."""
    import gymnasium as gym

    from maglev_gym import ENV_ID
    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings

    env = gym.make(ENV_ID, **validation_envs(config)[0])
    policy = SB3Policy(env, SB3PolicySettings(path=str(folder)))
    env.close()
    return policy.policy_actions
