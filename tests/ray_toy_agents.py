"""Toy agents whose worker dies (``os._exit``) mid-episode, for the Ray backend's retry tests
(importable as ``ray_toy_agents:DiesOnce`` with ``tests/`` on the path)."""

from __future__ import annotations

import os
from pathlib import Path

from toy_agents import PID


class DiesOnce(PID):
    """The toy PID, except that the first episode ever run (no ``marker`` file yet) kills its
    worker process at step 10, leaving the marker so that the retry runs normally."""

    def __init__(self, env, marker: str, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self.marker, self.steps = Path(marker), 0

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.steps = 0

    def act(self, obs, info):
        self.steps += 1
        if self.steps == 10 and not self.marker.exists():
            self.marker.write_text(str(os.getpid()))
            os._exit(1)
        return super().act(obs, info)


class AlwaysDies(PID):
    """Kills its worker process at step 10 of every episode, counting the deaths in ``marker``."""

    def __init__(self, env, marker: str, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self.marker, self.steps = Path(marker), 0

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.steps = 0

    def act(self, obs, info):
        self.steps += 1
        if self.steps == 10:
            with self.marker.open("a") as fh:
                fh.write("x")
            os._exit(1)
        return super().act(obs, info)
