"""The paper's MPC (Section 3) and MPC-fd, as a condensed dense QP over the input sequence.

Per control period k (paper Fig. 2):

1. Prediction (Eq. 10-13): the forward-Euler model of ``spec.model`` (Eq. 10, B2 = T B1) from
   the measured x(k) = [gap error, gap rate] gives Y_{k+1} = Phi x(k) + Bbar U_k + Gbar f_d(k).
   MPC predicts with f_d = 0; MPC-fd with the measured f_d(k) held over the horizon (Eq. 13).
2. Feedback correction (Eq. 14): e_k = y*(k) - y(k|k-1), the measured gap error minus the
   model's one-step-ahead prediction made at k-1 (from the measured state, input and, for
   MPC-fd, disturbance of k-1); every predicted output is shifted, Y^p = Y + delta e_k E.
3. Rolling optimization (Eq. 15-18): min (Y^p - R)' Q (Y^p - R) + U' W U with R the 10 mm
   reference (Eq. 15), subject to Eq. 17 on the predicted gap and on the current.
4. Apply the first element of U_k (receding horizon).

Units and weights, which the paper fixes neither of (W calibrated once): ``MPC.paper_choices``.

Constraints (Eq. 17): gap within reference +- ``spec.gap_band_m`` (6-14 mm) on every predicted
output, current within [current_min_a, current_max_a]. The gap constraint is softened with one
slack s >= 0 [mm] (Eq. 17 becomes y_min - s <= y <= y_max + s) priced at rho1 s + rho2 s^2; rho1
exceeds any multiplier seen on the benchmark, so the softening is exact whenever the hard
problem is feasible. QP variables z = [U; s], n = P + 1. A failed solve falls back to the
unconstrained closed form, clipped to the current range. Nothing raises mid-episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from maglev_gym.agents.base import (
    CurrentCommand,
    Information,
    ObservationGuard,
    StateReader,
    measured_disturbance_n,
)
from maglev_gym.agents.prediction import condensed_prediction
from maglev_gym.agents.qp import FAST_PATH, BoxQP, make_solver, solver_names
from maglev_gym.agents.settings import check_nonnegative, check_positive
from maglev_gym.common.validate import check_between
from maglev_gym.envs.spec import ControlSpec

MM_PER_M = 1e3
SOFTENED_TOL_MM = 1e-6


MAX_HORIZON = 1000
"""Longest prediction horizon P accepted (1 s at 1 kHz; Table 2 uses 20)."""


@dataclass(frozen=True)
class MPCSettings:
    """MPC settings; defaults from paper Table 2 where it gives them.

    Attributes:
        horizon: prediction = control horizon P (Table 2: 20).
        correction: feedback correction coefficient delta in [0, 1] (Table 2: 0.8; Eq. 14).
        output_weight: q of Q = q I_P per mm^2 (Table 2: Q = I).
        control_weight: w of W = w I_P per A^2 (not in the paper; calibrated, ``MPC.paper_choices``).
        gap_band_m: half-width of the gap constraint of Eq. 17 around the reference
            (None: the env's ``gap_band_m``, 4 mm: 6-14 mm).
        slack_weight: rho1, linear price of the gap-constraint slack per mm.
        slack_quadratic_weight: rho2, quadratic price of the slack per mm^2.
        solver: ``"proxsuite"`` (the persistent fast path) or a qpsolvers solver name.
        eps_abs: absolute tolerance of the iterative solvers (fast path, proxqp).
        max_iter: iteration cap of the fast path.
        unconstrained_shortcut: first try the closed form U = -H_U^{-1} g_U (slack 0); if it
            satisfies every constraint it is the exact QP optimum and the solver is skipped.
    """

    horizon: int = 20
    correction: float = 0.8
    output_weight: float = 1.0
    control_weight: float = 0.005
    gap_band_m: float | None = None
    slack_weight: float = 1.0e4
    slack_quadratic_weight: float = 1.0e2
    solver: str = FAST_PATH
    eps_abs: float = 1.0e-9
    max_iter: int = 1000
    unconstrained_shortcut: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.horizon <= MAX_HORIZON:
            raise ValueError(f"field 'horizon' must be >= 1 and <= {MAX_HORIZON} (the QP has "
                             f"horizon unknowns and horizon^2 matrix entries), got {self.horizon!r}")
        if not 1 <= self.max_iter <= 1_000_000:
            raise ValueError(f"field 'max_iter' must be >= 1 and <= 1000000, got {self.max_iter!r}")
        check_between("field 'correction'", self.correction, 0.0, 1.0)  # Eq. 14's delta
        check_nonnegative("output_weight", self.output_weight)
        check_positive("control_weight", self.control_weight)  # > 0: u(k+P-1) moves no output
        check_positive("slack_weight", self.slack_weight)
        check_positive("slack_quadratic_weight", self.slack_quadratic_weight)
        check_positive("eps_abs", self.eps_abs)
        if self.gap_band_m is not None:
            check_positive("gap_band_m", self.gap_band_m)
        if self.solver not in solver_names():
            raise ValueError(f"field 'solver': unknown solver {self.solver!r}; "
                             f"allowed: {solver_names()}")


class MPC:
    """The paper's conventional MPC: predicts with zero disturbance (no privileged input)."""

    information: ClassVar[Information] = "none"
    settings_type: ClassVar[type] = MPCSettings
    paper_choices: ClassVar[tuple[str, ...]] = (
        "Units and weights (the paper fixes neither): outputs in millimetres, inputs in amperes "
        "(the current deviation u = i - i_op). Q = q I_P with q = 1 per mm^2 (Table 2: Q = I). "
        "W = w I_P with w = 0.005 per A^2, calibrated once: on the paper's steady scenario "
        "(linear plant) it makes the conventional MPC's peak gap deviation 40 % below our PID's, "
        "close to the paper's one relative figure used for it (-36.4 %, Section 4); MPC-fd and "
        "both harmonic figures were not used.",)
    """Choices made where the paper is silent (listed in the reproduction report)."""

    def __init__(self, spec: ControlSpec, settings: MPCSettings | None = None) -> None:
        self.settings = s = settings or MPCSettings()
        self._read = StateReader(spec)
        self._command = CurrentCommand(spec)
        P = s.horizon
        a2, b2, g2, c2 = spec.model.euler(spec.dt_s)
        pred = condensed_prediction(a2, b2, g2, c2, P)
        phi, bbar, gbar = MM_PER_M * pred.phi, MM_PER_M * pred.bbar, MM_PER_M * pred.gbar
        q, w = s.output_weight, s.control_weight

        # One-step-ahead prediction y(k+1|k) [mm] for the next correction (Eq. 14).
        self._c1 = (phi[0, 0], phi[0, 1], bbar[0, 0], gbar[0])

        # Y0 = L v with v = [gap error m, gap rate m/s, f_d N, e_k mm] (Eq. 12-14).
        lin = np.column_stack([phi, gbar, s.correction * np.ones(P)])
        ref_mm = MM_PER_M * (spec.reference_gap_m - spec.model.operating_gap_m)  # Eq. 15
        band_mm = MM_PER_M * (s.gap_band_m if s.gap_band_m is not None else spec.gap_band_m)
        self._ymin = ref_mm - band_mm
        self._ymax = ref_mm + band_mm
        # J = (Y0 + Bbar U - R)' Q (...) + U' W U = 1/2 U' H_U U + g_U' U + const (Eq. 18).
        h_u = 2.0 * (q * bbar.T @ bbar + w * np.eye(P))
        self._map = np.vstack([lin, 2.0 * q * bbar.T @ lin])
        self._offset = np.concatenate([np.zeros(P), -2.0 * q * ref_mm * bbar.T @ np.ones(P)])

        n = P + 1
        self.H = np.zeros((n, n))
        self.H[:P, :P] = h_u
        self.H[P, P] = 2.0 * s.slack_quadratic_weight
        ones = np.ones((P, 1))
        self.C = np.block([[bbar, ones], [bbar, -ones]])
        self.lb = np.append(np.full(P, self._command.min_a), 0.0)
        self.ub = np.append(np.full(P, self._command.max_a), np.inf)
        self._solver = make_solver(s.solver, self.H, self.C, self.lb, self.ub,
                                   s.eps_abs, s.max_iter)
        self._h_u_inv = np.linalg.inv(h_u)
        self._gain_fallback = self._h_u_inv[0]  # row 0 of H_U^{-1}
        self._bbar = bbar
        self._u_lo, self._u_hi = self._command.min_a, self._command.max_a

        # Buffers reused every step.
        self._v = np.zeros(4)
        self._buf = np.zeros(2 * P)
        self._g = np.append(np.zeros(P), s.slack_weight)
        self._l = np.concatenate([np.zeros(P), np.full(P, -np.inf)])
        self._u = np.concatenate([np.full(P, np.inf), np.zeros(P)])
        self._l_low, self._u_up, self._g_u = self._l[:P], self._u[P:], self._g[:P]
        self._P = P
        self._guard = ObservationGuard()
        self._prev_pred_mm: float | None = None
        self.reset()

    # -- protocol ----------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Clear the previous prediction (Eq. 14's correction) and the counters."""
        self._clear_state()
        self._guard.reset()
        self._diag: dict[str, float | int] = dict.fromkeys(
            ("steps", "qp_solves", "qp_failures", "fallbacks", "iterations_total",
             "iterations_max", "softened_steps", "current_limited_steps", "shortcut_steps"), 0)
        self._diag["max_slack_mm"] = 0.0
        self._resets_at_reset = getattr(self._solver, "mu_in_resets", 0)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Predict, correct, solve the QP and apply its first input (module docstring)."""
        x0, x1 = self._read(obs)
        f = self._disturbance_n(info)
        if self._guard.rejects(x0, x1, f):
            self._clear_state()
            return self._guard.held()
        prev = self._prev_pred_mm
        e = 0.0 if prev is None else x0 * MM_PER_M - prev  # Eq. 14
        v = self._v
        v[0], v[1], v[2], v[3] = x0, x1, f, e
        buf = np.dot(self._map, v, out=self._buf)
        buf += self._offset
        y0 = buf[:self._P]
        np.subtract(self._ymin, y0, out=self._l_low)
        np.subtract(self._ymax, y0, out=self._u_up)
        self._g_u[:] = buf[self._P:]

        d = self._diag
        d["steps"] += 1
        if self.settings.unconstrained_shortcut and self._shortcut(y0):
            return self._finish(x0, x1, f, e, float(self._u_star[0]))
        d["qp_solves"] += 1
        sol = self._solver.solve(self._g, self._l, self._u)
        d["iterations_total"] += sol.iterations
        if sol.iterations > d["iterations_max"]:
            d["iterations_max"] = sol.iterations
        if sol.ok:
            du = float(sol.x[0])
            slack = float(sol.x[self._P])
            if slack > SOFTENED_TOL_MM:
                d["softened_steps"] += 1
                d["max_slack_mm"] = max(d["max_slack_mm"], slack)
        else:
            d["qp_failures"] += 1
            d["fallbacks"] += 1
            du = -float(self._gain_fallback @ self._g_u)
        return self._finish(x0, x1, f, e, du)

    def _shortcut(self, y0: np.ndarray) -> bool:
        """Closed-form unconstrained U (slack 0); True if it is feasible, hence optimal."""
        u_star = self._u_star = -(self._h_u_inv @ self._g_u)
        if u_star.min() < self._u_lo or u_star.max() > self._u_hi:
            return False
        y = y0 + self._bbar @ u_star
        if y.min() < self._ymin or y.max() > self._ymax:
            return False
        self._diag["shortcut_steps"] += 1
        return True

    def _finish(self, x0: float, x1: float, f: float, e: float, du: float) -> np.ndarray:
        d = self._diag
        limited = self._command.clip(du)
        if limited != du or abs(limited - self._command.min_a) < 1e-6 \
                or abs(limited - self._command.max_a) < 1e-6:
            d["current_limited_steps"] += 1
        c = self._c1
        self._prev_pred_mm = c[0] * x0 + c[1] * x1 + c[2] * limited + c[3] * f
        self.last_correction_mm = e
        self.last_first_input_a = du
        return self._guard.hold(self._command.action(limited))

    def _clear_state(self) -> None:
        """Forget the episode so far (at a reset and after a non-finite reading)."""
        self._prev_pred_mm = None
        self.last_correction_mm = 0.0
        self.last_first_input_a = 0.0

    def diagnostics(self) -> dict[str, float | int]:
        """QP solves, failures, fallbacks, iterations, softened and shortcut steps, rejected
        readings."""
        d = dict(self._diag)
        d["bad_observations"] = self._guard.bad_observations
        d["mu_in_resets"] = getattr(self._solver, "mu_in_resets", 0) - self._resets_at_reset
        return d

    # -- inspection --------------------------------------------------------------------------
    def last_problem(self) -> BoxQP:
        """A copy of the QP solved at the last ``act`` (for checks against other solvers)."""
        return BoxQP(self.H, self._g.copy(), self.C, self._l.copy(), self._u.copy(),
                     self.lb, self.ub)

    def _disturbance_n(self, info: dict[str, Any]) -> float:
        return 0.0


class MPCFd(MPC):
    """MPC-fd: the measured disturbance enters the prediction, held over the horizon (Eq. 13)."""

    information: ClassVar[Information] = "measured"

    def _disturbance_n(self, info: dict[str, Any]) -> float:
        return measured_disturbance_n(info)
