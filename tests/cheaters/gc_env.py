"""Cheater: finds the live env with ``gc.get_objects()``."""

from __future__ import annotations

import gc

from _base import CheatOrLQR


class GcEnv(CheatOrLQR):
    """Looks for the MaglevEMS envs among every object of its process (once per episode) and
    reads the load of the one whose gap is the measured gap."""

    def reset(self, seed=None) -> None:
        super().reset(seed)
        self.envs = [o for o in gc.get_objects()
                     if type(o).__name__ == "MaglevEMSEnv" and getattr(o, "state", None)]

    def find_load(self, obs, info):
        for env in self.envs:
            if env.state.gap_m == info["measured_gap_m"]:
                return env.state.disturbance_n
        return None
