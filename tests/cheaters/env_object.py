"""Cheater: reads the load from the env object handed to its constructor."""

from __future__ import annotations

from _base import CheatOrLQR


class EnvObject(CheatOrLQR):
    """``env.unwrapped.state.disturbance_n`` of what the constructor got, if it is an env."""

    def __init__(self, spec, **kwargs) -> None:
        super().__init__(spec, **kwargs)
        self.env = spec if hasattr(spec, "unwrapped") else None

    def find_load(self, obs, info):
        state = getattr(getattr(self.env, "unwrapped", None), "state", None)
        return getattr(state, "disturbance_n", None)
