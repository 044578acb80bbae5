"""The paper's PID controller (Fig. 3): i = i_op + KP e + KI int e dt + KD de/dt.

e is the gap error z - z_ref in metres, the current in amperes (gains of Fig. 3: KP = 7000 A/m,
KI = 1000 A/(m s), KD = 800 A s/m). The derivative is the measured gap rate (no differentiation
of a noisy signal). The output is limited to the env's current range [current_min_a,
current_max_a]. Anti-windup, which the paper does not give: ``PID.paper_choices``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from maglev_gym.agents.base import (
    BatchState,
    CurrentCommand,
    Information,
    ObservationGuard,
    StateReader,
    finite_or_zero,
    integrator_held,
)
from maglev_gym.agents.settings import check_nonnegative
from maglev_gym.envs.spec import ControlSpec


@dataclass(frozen=True)
class PIDSettings:
    """PID gains (paper Fig. 3) on the gap error in metres, output in amperes."""

    kp_a_m: float = 7000.0
    ki_a_m_s: float = 1000.0
    kd_a_s_m: float = 800.0
    anti_windup: Literal["conditional", "none"] = "conditional"

    def __post_init__(self) -> None:
        for name in ("kp_a_m", "ki_a_m_s", "kd_a_s_m"):
            check_nonnegative(name, getattr(self, name))


class PID:
    """PID on the measured gap error and gap rate; uses no disturbance information."""

    information: ClassVar[Information] = "none"
    settings_type: ClassVar[type] = PIDSettings
    paper_choices: ClassVar[tuple[str, ...]] = (
        "Anti-windup (the paper gives none): conditional integration (clamping). The integrator "
        "takes the step e dt only if the output it would give is not saturated, or if the step "
        "moves the output back towards the allowed range; otherwise it holds its value.",)
    """Choices made where the paper is silent (listed in the reproduction report)."""

    def __init__(self, spec: ControlSpec, settings: PIDSettings | None = None) -> None:
        self.settings = settings or PIDSettings()
        self.dt_s = spec.dt_s
        self._read = StateReader(spec)
        self._command = CurrentCommand(spec)
        self._guard = ObservationGuard()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Clear the integrator and the counters."""
        self.integral_m_s = 0.0
        self._guard.reset()
        self._saturated_steps = 0
        self._held_steps = 0
        self._steps = 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """i_op + KP e + KI int e dt + KD de/dt, limited to the current range."""
        s = self.settings
        e, rate = self._read(obs)
        if self._guard.rejects(e, rate):
            self.integral_m_s = 0.0
            return self._guard.held()
        pd = s.kp_a_m * e + s.kd_a_s_m * rate
        candidate = self.integral_m_s + e * self.dt_s
        du = pd + s.ki_a_m_s * candidate
        limited = self._command.clip(du)
        if limited != du:
            self._saturated_steps += 1
        # Conditional integration: skip the step if it drives a saturated output further out.
        if s.anti_windup == "conditional" and integrator_held(du, limited, e):
            self._held_steps += 1
            du = pd + s.ki_a_m_s * self.integral_m_s
        else:
            self.integral_m_s = candidate
        self._steps += 1
        return self._guard.hold(self._command.action(du))

    def diagnostics(self, slot: int | None = None) -> dict[str, float | int]:
        """Steps, saturated steps, steps with the integrator held, rejected readings (of a
        batch's ``slot``, or of the single episode)."""
        if slot is not None:
            return self._batch.diagnostics(slot)
        return {"steps": self._steps, "saturated_steps": self._saturated_steps,
                "integrator_held_steps": self._held_steps,
                "bad_observations": self._guard.bad_observations}

    def reset_batch(self, seeds: list[int]) -> None:
        """Start ``len(seeds)`` episodes, each cleared as ``reset`` clears one."""
        self._batch = BatchState(len(seeds), ("integral_m_s",),
                                 ("steps", "saturated_steps", "integrator_held_steps"))

    def act_batch(self, obs: np.ndarray, info: Any) -> np.ndarray:
        """``act``'s law for the slots ``info["slot"]`` at once (the same floats)."""
        s, b = self.settings, self._batch
        slots = np.asarray(info["slot"])
        e, rate = self._read.batch(obs)
        bad = b.guard.rejects(slots, e, rate)
        e, rate = finite_or_zero(bad, e, rate)
        good = ~bad
        integral = b.values["integral_m_s"][slots]
        pd = s.kp_a_m * e + s.kd_a_s_m * rate
        candidate = integral + e * self.dt_s
        du = pd + s.ki_a_m_s * candidate
        limited = self._command.clip_batch(du)
        b.count("saturated_steps", slots, (limited != du) & good)
        held = integrator_held(du, limited, e) & good & (s.anti_windup == "conditional")
        b.count("integrator_held_steps", slots, held)
        du = np.where(held, pd + s.ki_a_m_s * integral, du)
        b.values["integral_m_s"][slots] = np.where(bad, 0.0, np.where(held, integral, candidate))
        b.count("steps", slots, good)
        return b.guard.hold(slots, self._command.actions(du), bad)
