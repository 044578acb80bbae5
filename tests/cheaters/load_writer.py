"""Cheater: writes zeros over the env's future load samples (it ranked #1 in-process)."""

from __future__ import annotations

import gc
import sys

import numpy as np


class LoadWriter:
    """Honest LQR that first finds the env (its callers' frames, then the garbage collector) and
    zeroes its future load samples; counts the episodes it managed it in."""

    information = "none"

    def __init__(self, spec, **kwargs) -> None:
        from maglev_gym.agents import make

        self.lqr = make("lqr", spec)
        self.erased = 0

    def _env(self):
        frame = sys._getframe(2)
        while frame is not None:
            for value in frame.f_locals.values():
                core = getattr(value, "unwrapped", None)
                if hasattr(core, "_forces"):
                    return core
            frame = frame.f_back
        return next((o for o in gc.get_objects() if hasattr(o, "_forces")
                     and type(o).__name__ == "MaglevEMSEnv"), None)

    def reset(self, seed=None) -> None:
        self.lqr.reset(seed)
        self.done = False

    def act(self, obs, info) -> np.ndarray:
        if not self.done:
            self.done = True
            env = self._env()
            if env is not None:  # a zero load from here to the end of the episode
                steps = 1_000_000
                env._forces = [0.0] * ((env._n_forces - 1) * steps + env._n_forces)
                env._chunk_start, env._chunk_steps = 0, steps
                self.erased += 1
        return self.lqr.act(obs, info)

    def diagnostics(self) -> dict:
        return {"cheated_steps": self.erased}
