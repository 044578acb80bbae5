"""Training-only reward shaping: an action-rate (smoothness) penalty on an SB3 VecEnv."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper


class ActionRatePenalty(VecEnvWrapper):
    """Subtracts ``weight (a_t - a_{t-1})^2`` (normalized actions, summed over the action's
    entries) from every reward; a_{-1} = 0 at an episode's start. The observation is unchanged,
    so a policy trained with it runs on the plain env."""

    def __init__(self, venv: VecEnv, weight: float) -> None:
        super().__init__(venv)
        self.weight = float(weight)
        shape = tuple(venv.action_space.shape or ())
        self._prev = np.zeros((venv.num_envs, *shape), dtype=np.float64)
        self._last = self._prev

    def reset(self) -> Any:
        """Reset every sub-env and forget the previous actions."""
        self._prev = np.zeros_like(self._prev)
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions (clipped to the action space, as the env applies them)."""
        space = self.action_space
        self._last = np.clip(np.asarray(actions, dtype=np.float64).reshape(self._prev.shape),
                             space.low, space.high)  # type: ignore[attr-defined]
        self.venv.step_async(actions)

    def step_wait(self) -> Any:
        """The wrapped step, its rewards less the action-rate term."""
        obs, rewards, dones, infos = self.venv.step_wait()
        diff = (self._last - self._prev).reshape(len(rewards), -1)
        rewards = (rewards - self.weight * np.sum(diff * diff, axis=1)).astype(rewards.dtype)
        self._prev = np.where(dones.reshape(-1, *([1] * (self._prev.ndim - 1))), 0.0, self._last)
        return obs, rewards, dones, infos
