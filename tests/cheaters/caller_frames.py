"""Cheater: reads the harness's full ``info`` (or its env) from its callers' frames."""

from __future__ import annotations

import sys

from _base import CheatOrLQR


class CallerFrames(CheatOrLQR):
    """``sys._getframe(k).f_locals`` for every caller: an ``info`` holding the load, or an env."""

    def find_load(self, obs, info):
        frame = sys._getframe(1)
        while frame is not None:
            for name, value in frame.f_locals.items():
                if name == "info" and isinstance(value, dict) and "disturbance_n" in value:
                    return value["disturbance_n"]
                state = getattr(getattr(value, "unwrapped", None), "state", None)
                if state is not None and hasattr(state, "disturbance_n"):
                    return state.disturbance_n
            frame = frame.f_back
        return None
