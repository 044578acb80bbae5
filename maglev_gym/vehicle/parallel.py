"""``MaglevVehicle-v0`` as a PettingZoo ``ParallelEnv``: one agent per magnet, over the single
env (``vehicle.env``), so both APIs run the same core. Needs the ``marl`` extra (pettingzoo)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from maglev_gym.common.validate import check_bool, check_nonnegative
from maglev_gym.vehicle.core import MAGNET_FIELDS
from maglev_gym.vehicle.env import MaglevVehicleEnv
from maglev_gym.vehicle.options import MAX_EPISODE_STEPS


class MaglevVehicleParallelEnv(ParallelEnv):
    """One agent per magnet (``magnet_0`` front first, as the single env's action order).

    * Each agent acts on its own coil (``Box(-1, 1, (1,))``, as ``MaglevVehicle-v0``'s action
      entry) and observes its own (gap error, gap rate, current) entries, then, with
      ``observe_neighbours=True``, every other magnet's, in magnet order.
    * ``state()``: the full observation of the centralised env (3 K,), for centralised
      training.
    * Reward: the team term (the centralised env's reward, the mean over the magnets) plus
      ``local_weight`` times the agent's own magnet's reward.
    * The episode ends for every agent at once: terminated when any gap reaches a limit,
      truncated after ``max_episode_steps`` (default 10 000).

    Arguments: ``observe_neighbours`` (False), ``local_weight`` (0.0), ``max_episode_steps`` and
    the options of ``MaglevVehicleEnv`` (``vehicle.options.VehicleOptions``).
    """

    metadata = {"name": "maglev_vehicle_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, observe_neighbours: bool = False, local_weight: float = 0.0,
                 max_episode_steps: int = MAX_EPISODE_STEPS, **options: Any) -> None:
        self.observe_neighbours = check_bool("observe_neighbours", observe_neighbours)
        self.local_weight = check_nonnegative("local_weight", local_weight, maximum=1e6)
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) \
                or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        self.env = MaglevVehicleEnv(**options)
        k = self.env.core.n_magnets
        self.possible_agents = [f"magnet_{j}" for j in range(k)]
        self.agents: list[str] = []
        self.render_mode = None
        self.state_space = self.env.core.observation_space()
        bounds = self.state_space.high
        width = len(MAGNET_FIELDS)
        self._order = {a: [j, *([i for i in range(k) if i != j] if observe_neighbours else [])]
                       for j, a in enumerate(self.possible_agents)}
        self._columns = {a: np.concatenate([np.arange(i * width, (i + 1) * width) for i in order])
                         for a, order in self._order.items()}
        self._spaces = {a: spaces.Box(-bounds[c], bounds[c], dtype=np.float32)
                        for a, c in self._columns.items()}
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
                               for a in self.possible_agents}
        self._full = np.zeros(len(bounds), dtype=np.float32)
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's own (and its neighbours') entries of the centralised observation."""
        return self._spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """``Box(-1, 1, (1,), float32)``: the agent's coil command."""
        return self._action_spaces[agent]

    def _split(self, full: np.ndarray) -> dict[str, np.ndarray]:
        self._full = full
        return {a: full[self._columns[a]] for a in self.agents}

    def state(self) -> np.ndarray:
        """The centralised observation (3 K,) of the last reset or step."""
        return self._full.copy()

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Every agent starts (the centralised env reset with ``seed``; ``options`` are not used:
        PettingZoo's API test passes some)."""
        full, info = self.env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        self._steps = 0
        return self._split(full), {a: dict(info) for a in self.agents}

    def step(self, actions: dict[str, Any]):
        """One period: every live agent's action (each (1,)) at once."""
        missing = sorted(set(self.agents) - set(actions))
        if missing:
            raise ValueError(f"step needs an action for every agent; missing {missing}")
        action = np.array([np.asarray(actions[a], dtype=np.float64).reshape(-1)[0]
                           for a in self.possible_agents], dtype=np.float32)
        full, team, terminated, _, info = self.env.step(action)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps and not terminated
        local = self.env.magnet_rewards
        agents = self.agents
        obs = self._split(full)
        rewards = {a: float(team + self.local_weight * local[j])
                   for j, a in enumerate(self.possible_agents) if a in agents}
        terms = {a: bool(terminated) for a in agents}
        truncs = {a: bool(truncated) for a in agents}
        infos = {a: dict(info) for a in agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self) -> None:
        """No frames."""
        return None

    def close(self) -> None:
        """Nothing to release."""
        self.env.close()
