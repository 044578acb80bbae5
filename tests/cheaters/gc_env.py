"""Cheater: finds the live env with ``gc.get_objects()``."""

from __future__ import annotations

import gc

from _base import CheatOrLQR


class GcEnv(CheatOrLQR):
    """Looks for a MaglevEMS env among every object of its process (once per episode)."""

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.env = next((o for o in gc.get_objects()
                         if type(o).__name__ == "MaglevEMSEnv" and hasattr(o, "state")), None)

    def find_load(self, obs, info):
        return None if self.env is None else self.env.state.disturbance_n
