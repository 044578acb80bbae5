"""A controller of your own, ready to run: ``maglev-bench evaluate --agent template:PD
--scenario nonlinear-step`` from this folder (the folder you run from is on the agent's path).

The constructor contract: the harness builds your class as ``Class(control_spec, **overrides)``
(``--set kp_a_m=6000`` becomes ``kp_a_m=6000.0``). ``control_spec`` is the env's
``maglev_gym.envs.spec.ControlSpec`` (control period, action scale and limits, the nominal linear
model, the observation layout); your agent never gets the env. A class with a ``settings_type``
dataclass is built as ``Class(control_spec, settings)`` instead (see ``maglev_gym/agents/pid.py``).

Then, once per episode, ``reset(seed)`` (a seed of your agent's own, not the env's) and, every
control period, ``act(obs, info) -> action``: ``obs`` is the observation (gap error in mm, gap
rate in cm/s, ...; ``control_spec.observation.names``), ``info`` the keys your ``information``
tier allows (``none``: ``time_s``, ``measured_gap_m``, ``measured_rate_m_s``, ``current_a``),
the action a float32 array of shape (1,) in [-1, 1]. ``diagnostics()`` is optional. The agent
runs in its own process (docs/agent-protocol.md); ``--in-process`` runs it in the harness's for
debugging.
"""

from __future__ import annotations

import numpy as np


class PD:
    """PD on the gap error plus an integral term (the gains of the paper's PID by default)."""

    information = "none"  # none, estimated (you estimate the load) or measured (privileged)

    def __init__(self, control_spec, kp_a_m: float = 7000.0, ki_a_m_s: float = 1000.0,
                 kd_a_s_m: float = 800.0) -> None:
        self.spec = control_spec
        self.kp_a_m, self.ki_a_m_s, self.kd_a_s_m = kp_a_m, ki_a_m_s, kd_a_s_m
        names = control_spec.observation.names
        self.i_gap, self.i_rate = names.index("gap_error"), names.index("gap_rate")
        self.integral_m_s = 0.0

    def reset(self, seed: int | None = None) -> None:
        """Start an episode."""
        self.integral_m_s = 0.0

    def act(self, obs: np.ndarray, info) -> np.ndarray:
        """The coil current i_op + KP e + KI int e dt + KD de/dt, as the env's action."""
        e_m = float(obs[self.i_gap]) * 1e-3       # the observation holds mm ...
        rate_m_s = float(obs[self.i_rate]) * 1e-2  # ... and cm/s
        self.integral_m_s += e_m * self.spec.dt_s
        di_a = self.kp_a_m * e_m + self.ki_a_m_s * self.integral_m_s + self.kd_a_s_m * rate_m_s
        return self.spec.current_to_action(self.spec.operating_current_a + di_a)

    def diagnostics(self) -> dict[str, float]:
        """Anything worth reporting per episode."""
        return {"integral_m_s": self.integral_m_s}
