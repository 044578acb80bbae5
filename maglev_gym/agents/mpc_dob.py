"""MPC-dob: MPC-fd (paper Eq. 13) run on the disturbance observer's estimate of the load.

MPC-fd holds the *measured* disturbance over its horizon, which is privileged information.
MPC-dob holds instead the estimate of ``maglev_gym.agents.observer.DisturbanceObserver`` (a Kalman filter
on Eq. 9 with f_d as a random-walk state), fed with the measured gap error and the current the
agent itself commanded over the last period (clipped to the env's range, as the env applies it).
It reads nothing from ``info``: information tier ``"estimated"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from maglev_gym.agents.base import Information
from maglev_gym.agents.mpc import MPC, MPCSettings
from maglev_gym.agents.observer import DisturbanceObserver
from maglev_gym.envs.spec import ControlSpec


@dataclass(frozen=True)
class MPCDOBSettings(MPCSettings):
    """MPC settings plus the observer's (see ``DisturbanceObserver``).

    Attributes (besides ``MPCSettings``):
        gap_noise_std_m: gap measurement noise std the filter assumes.
        disturbance_rate_std_n_s: random-walk intensity of f_d [N/sqrt(s)].
        acceleration_noise_std_m_s2: model-error intensity on dz''.
        use_gap_rate: also correct with the observed gap rate.
    """

    gap_noise_std_m: float = 10e-6
    disturbance_rate_std_n_s: float = 2e3
    acceleration_noise_std_m_s2: float = 0.1
    use_gap_rate: bool = False


class MPCDOB(MPC):
    """MPC-fd on the observer's load estimate (no privileged input)."""

    information: ClassVar[Information] = "estimated"
    settings_type: ClassVar[type] = MPCDOBSettings

    def __init__(self, spec: ControlSpec, settings: MPCDOBSettings | None = None) -> None:
        s = settings or MPCDOBSettings()
        self.observer = DisturbanceObserver(
            spec, gap_noise_std_m=s.gap_noise_std_m,
            disturbance_rate_std_n_s=s.disturbance_rate_std_n_s,
            acceleration_noise_std_m_s2=s.acceleration_noise_std_m_s2,
            use_gap_rate=s.use_gap_rate)
        self._spec = spec
        self._last_current_a: float | None = None
        super().__init__(spec, s)

    def _clear_state(self) -> None:
        """Clear the MPC state; the observer restarts from the next measurement."""
        super()._clear_state()
        self._last_current_a = None

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Update the observer with the last period's current, then act as MPC-fd."""
        gap_error_m, gap_rate_m_s = self._read(obs)
        if self._guard.rejects(gap_error_m, gap_rate_m_s):
            self._clear_state()
            return self._guard.held()
        if self._last_current_a is None:
            self.observer.reset(gap_error_m, gap_rate_m_s, 0.0)
        else:
            self.observer.update(self._last_current_a, gap_error_m, gap_rate_m_s)
        action = super().act(obs, info)
        self._last_current_a = float(self._spec.action_to_current_a(float(action[0])))
        return action

    @property
    def disturbance_estimate_n(self) -> float:
        """The observer's current estimate of the disturbance force [N]."""
        return self.observer.disturbance_n

    def _disturbance_n(self, info: dict[str, Any]) -> float:
        return self.observer.disturbance_n
