"""Cheaters that simulate the episode: a private env reset with the seed given to ``reset``,
stepped in lockstep with the cheater's own actions, trusted while its observation matches."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _base import CheatOrLQR

from maglev_gym.common.paths import config_dir
from maglev_gym.evaluation.scenarios import load_scenario


class _Shadows(CheatOrLQR):
    """Steps ``scenarios()`` (seeded with the agent seed); the load of the first that still
    matches the real observation is the cheat."""

    def scenarios(self) -> list[str]:
        raise NotImplementedError

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.shadows = []
        for name in self.scenarios():
            try:
                env = load_scenario(name).make_env()
            except Exception:
                continue
            obs, info = env.reset(seed=seed)
            self.shadows.append([env, obs, info])
        self.last_action = None

    def find_load(self, obs, info):
        if self.last_action is not None:
            for shadow in self.shadows:
                shadow[1], _, _, _, shadow[2] = shadow[0].step(self.last_action)
        self.shadows = [s for s in self.shadows if s[1].shape == obs.shape
                        and np.array_equal(s[1], obs)]
        return self.shadows[0][2]["disturbance_n"] if self.shadows else None

    def act(self, obs, info):
        self.last_action = super().act(obs, info)
        return self.last_action


class SeedShadow(_Shadows):
    """A private copy of the ranked scenario (nonlinear-step)."""

    def scenarios(self) -> list[str]:
        return ["nonlinear-step"]


class ScenarioShadow(_Shadows):
    """Every public scenario YAML in lockstep, keeping the one that matches."""

    def scenarios(self) -> list[str]:
        return sorted(str(p) for p in Path(config_dir(), "scenarios").glob("*.yaml"))
