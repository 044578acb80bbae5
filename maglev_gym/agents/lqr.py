"""Discrete LQR on the paper's linear model (Eq. 9): a reference controller the paper lacks.

Model: Eq. 9 discretized by zero-order hold at the control period (exact for a held current;
the linear plant integrates the same way), augmented with the agent's own gap-error integral
q(k+1) = q(k) + T e(k), so the steady 8 kN load leaves no offset. State [e, de/dt, q], input
u = i - i_op [A]; gains u = -K x from ``scipy.linalg.solve_discrete_are``.

Weights (Bryson's rule, the paper has none): Q = diag(1/e_s^2, 1/v_s^2, 1/q_s^2), R = 1/u_s^2
with e_s = 1 mm, v_s = 5 cm/s, q_s = 0.1 mm s, u_s = 10 A. Anti-windup: conditional
integration, as in the PID. ``LQRFd`` adds the static load feed-forward u_ff = f_d / Ki
(the current deviation that balances the measured force, Eq. 7): privileged information.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy.linalg import solve_discrete_are

from maglev_gym.agents.base import (
    BatchState,
    CurrentCommand,
    Information,
    ObservationGuard,
    StateReader,
    finite_or_zero,
    integrator_held,
    measured_disturbance_n,
)
from maglev_gym.agents.settings import check_positive
from maglev_gym.dynamics.integrate import zoh
from maglev_gym.dynamics.magnet import LinearModel
from maglev_gym.envs.spec import ControlSpec


@dataclass(frozen=True)
class LQRSettings:
    """Bryson-rule scales of the LQR weights (the largest acceptable value of each signal)."""

    gap_scale_m: float = 1.0e-3
    rate_scale_m_s: float = 0.05
    integral_scale_m_s: float = 1.0e-4
    current_scale_a: float = 10.0
    integral_action: bool = True

    def __post_init__(self) -> None:
        for name in ("gap_scale_m", "rate_scale_m_s", "integral_scale_m_s", "current_scale_a"):
            check_positive(name, getattr(self, name))


def augmented_model(model: LinearModel, dt_s: float, integral: bool) -> tuple[np.ndarray, np.ndarray]:
    """ZOH model of Eq. 9, with the integral state q(k+1) = q(k) + T e(k) if ``integral``."""
    a1, b1, _, _ = model.continuous()
    ad, bd = zoh(a1, b1, dt_s)
    if not integral:
        return ad, bd
    a = np.zeros((3, 3))
    a[:2, :2], a[2, 0], a[2, 2] = ad, dt_s, 1.0
    return a, np.vstack([bd, [[0.0]]])


def dlqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K of u = -K x minimizing sum x'Qx + u'Ru (discrete algebraic Riccati equation)."""
    p = solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


class LQR:
    """LQR state feedback (with integral action) on the measured gap error and rate."""

    information: ClassVar[Information] = "none"
    settings_type: ClassVar[type] = LQRSettings

    def __init__(self, spec: ControlSpec, settings: LQRSettings | None = None) -> None:
        self.settings = s = settings or LQRSettings()
        self.dt_s = spec.dt_s
        self._read = StateReader(spec)
        self._command = CurrentCommand(spec)
        self.a, self.b = augmented_model(spec.model, spec.dt_s, s.integral_action)
        scales = [s.gap_scale_m, s.rate_scale_m_s] + ([s.integral_scale_m_s] if s.integral_action
                                                       else [])
        self.q = np.diag(1.0 / np.square(scales))
        self.r = np.array([[1.0 / s.current_scale_a**2]])
        self.gain = dlqr_gain(self.a, self.b, self.q, self.r)
        k = self.gain[0]
        self._k = (float(k[0]), float(k[1]), float(k[2]) if s.integral_action else 0.0)
        self._inv_ki = 1.0 / spec.model.ki_n_a
        self._guard = ObservationGuard()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Clear the integral state and the counters."""
        self.integral_m_s = 0.0
        self._guard.reset()
        self._steps = 0
        self._held = 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Current command -K x (plus the feed-forward of ``LQRFd``), clipped."""
        e, rate = self._read(obs)
        feedforward_a = self._feedforward_a(info)
        if self._guard.rejects(e, rate, feedforward_a):
            self.integral_m_s = 0.0
            return self._guard.held()
        k0, k1, k2 = self._k
        base = -k0 * e - k1 * rate + feedforward_a
        du = base - k2 * self.integral_m_s
        limited = self._command.clip(du)
        # Integrate for the next step (q(k+1) = q(k) + T e(k)) unless that winds up: the step
        # moves du by -k2 T e, so it is held if -k2 e drives a saturated du further out.
        if self.settings.integral_action and integrator_held(du, limited, -k2 * e):
            self._held += 1
        else:
            self.integral_m_s += e * self.dt_s
        self._steps += 1
        return self._guard.hold(self._command.action(limited))

    def diagnostics(self, slot: int | None = None) -> dict[str, float | int]:
        """Steps, steps with the integrator held (anti-windup), rejected readings (of a batch's
        ``slot``, or of the single episode)."""
        if slot is not None:
            return self._batch.diagnostics(slot)
        return {"steps": self._steps, "integrator_held_steps": self._held,
                "bad_observations": self._guard.bad_observations}

    def reset_batch(self, seeds: list[int]) -> None:
        """Start ``len(seeds)`` episodes, each cleared as ``reset`` clears one."""
        self._batch = BatchState(len(seeds), ("integral_m_s",), ("steps", "integrator_held_steps"))

    def act_batch(self, obs: np.ndarray, info: Any) -> np.ndarray:
        """``act``'s law for the slots ``info["slot"]`` at once (the same floats)."""
        b = self._batch
        slots = np.asarray(info["slot"])
        e, rate = self._read.batch(obs)
        feedforward_a = self._feedforward_batch_a(info, len(slots))
        bad = b.guard.rejects(slots, e, rate, feedforward_a)
        e, rate, feedforward_a = finite_or_zero(bad, e, rate, feedforward_a)
        good = ~bad
        k0, k1, k2 = self._k
        integral = b.values["integral_m_s"][slots]
        du = (-k0 * e - k1 * rate + feedforward_a) - k2 * integral
        limited = self._command.clip_batch(du)
        held = (integrator_held(du, limited, -k2 * e) & good if self.settings.integral_action
                else np.zeros(len(slots), dtype=bool))
        b.count("integrator_held_steps", slots, held)
        b.values["integral_m_s"][slots] = np.where(bad, 0.0, np.where(held, integral,
                                                                     integral + e * self.dt_s))
        b.count("steps", slots, good)
        return b.guard.hold(slots, self._command.actions(limited), bad)

    def _feedforward_a(self, info: dict[str, Any]) -> float:
        return 0.0

    def _feedforward_batch_a(self, info: Any, n: int) -> np.ndarray:
        return np.zeros(n)


class LQRFd(LQR):
    """LQR plus the static feed-forward f_d / Ki of the measured disturbance (privileged)."""

    information: ClassVar[Information] = "measured"

    def _feedforward_a(self, info: dict[str, Any]) -> float:
        return measured_disturbance_n(info) * self._inv_ki

    def _feedforward_batch_a(self, info: Any, n: int) -> np.ndarray:
        return np.asarray(info["disturbance_n"], dtype=np.float64) * self._inv_ki
