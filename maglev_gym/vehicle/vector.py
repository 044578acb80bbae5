"""``MaglevVehicle-v0`` batched in numpy: N vehicles stepped as (N, ...) arrays by the single
env's core (``vehicle.core``), with one generator per sub-env: with the same seeds and actions
sub-env j gives, bit for bit, what ``gym.make("MaglevVehicle-v0")`` reset with seed s + j gives.

``gym.make_vec("MaglevVehicle-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. Autoreset: ``NEXT_STEP`` (Gymnasium's default; the step after an episode ends
ignores that sub-env's action and returns its reset observation, reward 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from maglev_gym.envs.backend import all_finite
from maglev_gym.envs.core import checked_actions, indices, read_only
from maglev_gym.envs.reset_args import sub_env_seeds
from maglev_gym.envs.samples import UNIFORM_BLOCK, draws_nothing
from maglev_gym.envs.vector import vector_arguments
from maglev_gym.vehicle.core import Episodes, VehicleCore, VehicleState
from maglev_gym.vehicle.env import uniform_or_nan
from maglev_gym.vehicle.options import MAX_EPISODE_STEPS, VehicleOptions


class MaglevVehicleVectorEnv(VectorEnv):
    """N copies of ``MaglevVehicleEnv`` (its docstring: physics, spaces, reward).

    Arguments: ``num_envs``, ``max_episode_steps`` (default 10 000; None: none), and the options
    of ``MaglevVehicleEnv`` (``vehicle.options.VehicleOptions``). ``reset(seed=s)`` seeds
    sub-env j with s + j (a list: one each). ``info`` holds the single env's keys as arrays with
    a leading N, each with its ``"_key"`` mask.

    >>> import gymnasium as gym, maglev_gym
    >>> envs = gym.make_vec("MaglevVehicle-v0", num_envs=256, vectorization_mode="vector_entry_point")
    >>> obs, info = envs.reset(seed=0)
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **options: Any) -> None:
        n, self.max_episode_steps, mode = vector_arguments(num_envs, max_episode_steps,
                                                           autoreset_mode)
        if mode is not AutoresetMode.NEXT_STEP:
            raise ValueError(f"autoreset_mode must be {AutoresetMode.NEXT_STEP.value!r} (the only "
                             f"one MaglevVehicle-v0's batched env has), got {mode.value!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode must be None, got {render_mode!r}")
        self.render_mode = render_mode
        self.num_envs = n
        self.options = VehicleOptions.from_kwargs(options)
        self.core = core = VehicleCore(self.options)
        self.single_observation_space = core.observation_space()
        self.single_action_space = core.action_space()
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.state: VehicleState = core.rest_state(n)
        self.episodes = Episodes(core, n)
        self._rngs: list[np.random.Generator] | None = None
        self._autoreset = np.zeros(n, dtype=bool)
        self._uniforms = np.zeros(n)
        # a reset's only draw is the start offset's uniform (no load parameter, track or
        # sensor noise draws from the generator): read UNIFORM_BLOCK of them ahead at once
        self._offset_only = draws_nothing(core.load) and core.track is None and not core.noisy
        self._ahead = np.zeros((n, UNIFORM_BLOCK))
        self._ahead_used = np.full(n, UNIFORM_BLOCK)
        self._masks: dict[str, np.ndarray] | None = None

    def _draw(self, idx: np.ndarray) -> None:
        """New episodes' draws for sub-envs ``idx``, each from its own generator."""
        assert self._rngs is not None
        if self._offset_only:
            lo, hi = self.core.initial_gap_range_m
            self._uniforms[idx] = self._offset_uniforms(idx) if hi > lo else np.nan
            return
        for j in idx.tolist():
            draw = self.core.draw_episode(self._rngs[j])
            self.episodes.set(j, draw)
            self._uniforms[j] = uniform_or_nan(draw.gap_uniform)

    def _offset_uniforms(self, idx: np.ndarray) -> np.ndarray:
        """Each sub-env's next ``rng.random()`` for ``idx``: ``rng.random(UNIFORM_BLOCK)`` gives
        the numbers that many single-env resets draw one by one, so they are read ahead."""
        assert self._rngs is not None
        taken = self._ahead_used[idx]
        for m in np.flatnonzero(taken == UNIFORM_BLOCK).tolist():
            j = int(idx[m])
            self._ahead[j], taken[m] = self._rngs[j].random(UNIFORM_BLOCK), 0
        self._ahead_used[idx] = taken + 1
        return self._ahead[idx, taken]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        """Reset every sub-env (``seed``: class docstring; no options)."""
        if options:
            raise ValueError(f"MaglevVehicle-v0's reset takes no options, got {options!r}")
        n = self.num_envs
        seeds = sub_env_seeds(seed, n)
        if self._rngs is None:
            self._rngs = [None] * n  # type: ignore[list-item]
        for j in range(n):
            if seeds[j] is not None or self._rngs[j] is None:
                self._rngs[j], _ = seeding.np_random(seeds[j])
                self._ahead_used[j] = UNIFORM_BLOCK
        idx = np.arange(n)
        self._draw(idx)
        self.core.start(self.state, idx, self._uniforms[idx], self.episodes)
        self._autoreset[:] = False
        false = np.zeros(n, dtype=bool)
        return self.core.observation(self.state), self._info(false, false, false)

    def step(self, actions):
        """One period of every sub-env, with the NEXT_STEP autoreset (class docstring)."""
        core, s = self.core, self.state
        a = checked_actions(actions, (self.num_envs, core.n_magnets))
        if not all_finite(a.ravel()):
            raise ValueError("actions must be finite")
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        restart = self._autoreset
        idx = indices(restart) if restart.any() else None
        if idx is not None:  # new episodes: stepped with the others from rest, then started
            self._draw(idx)
            core.rest(s, idx)
        noise = None
        if core.noisy:
            noise = np.zeros((self.num_envs, core.n_magnets))
            for j in indices(~restart).tolist():
                noise[j] = self._rngs[j].standard_normal(core.n_magnets)
        reward, _, touchdown, lost, saturated = core.step(s, a, self.episodes.samples(s.steps),
                                                          noise)
        if idx is not None:
            core.start(s, idx, self._uniforms[idx], self.episodes)
            reward[idx] = 0.0
            touchdown[idx] = lost[idx] = saturated[idx] = False
        terminated = touchdown | lost
        truncated = np.zeros(self.num_envs, dtype=bool) if self.max_episode_steps is None \
            else s.steps >= self.max_episode_steps
        self._autoreset = terminated | truncated
        return (core.observation(s), reward, terminated, truncated,
                self._info(touchdown, lost, saturated))

    def _info(self, touchdown: np.ndarray, lost: np.ndarray, saturated: np.ndarray
              ) -> dict[str, Any]:
        info: dict[str, Any] = self.core.info(self.state, touchdown, lost, saturated)
        if self._masks is None:
            mask = read_only(np.ones(self.num_envs, dtype=bool))
            self._masks = {"_" + k: mask for k in info}
        info.update(self._masks)
        return info
