"""Toy agents whose worker dies mid-episode, for the Ray backend's retry tests (importable as
``ray_toy_agents:DiesOnce`` with ``tests/`` on the path). The agent runs in its own process, a
child of the worker: it kills its parent (the worker) with SIGKILL, and dies with it."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from toy_agents import PID


class _DiesAtStep10(PID):
    """The toy PID, except that at step 10 of an episode it kills its worker process (its
    parent) when ``dies()`` says so (``marker``: a file that records it)."""

    def __init__(self, spec, marker: str, **kwargs) -> None:
        super().__init__(spec, **kwargs)
        self.marker, self.steps = Path(marker), 0

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.steps = 0

    def dies(self) -> bool:
        raise NotImplementedError

    def act(self, obs, info):
        self.steps += 1
        if self.steps == 10 and self.dies():
            os.kill(os.getppid(), signal.SIGKILL)
        return super().act(obs, info)


class DiesOnce(_DiesAtStep10):
    """The first episode ever run (no ``marker`` file yet) kills its worker at step 10, leaving
    the marker so that the retry runs normally."""

    def dies(self) -> bool:
        if self.marker.exists():
            return False
        self.marker.write_text(str(os.getpid()))
        return True


class AlwaysDies(_DiesAtStep10):
    """Kills its worker process at step 10 of every episode, counting the deaths in ``marker``."""

    def dies(self) -> bool:
        with self.marker.open("a") as fh:
            fh.write("x")
        return True
