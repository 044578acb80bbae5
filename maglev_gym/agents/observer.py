"""A disturbance observer: a Kalman filter on Eq. 9 with the load as a random-walk state.

MPC-fd (paper Section 3) needs the disturbance f_d, which the paper measures perfectly; a real
magnet has no sensor for the share of the primary-suspension force it carries. This observer
estimates it from what a controller does have: the measured gap and the current it applied.

Model: the linear model of Eq. 9 about the env's operating point, augmented with f_d:

    x = [dz, dz', f_d],  x' = [[0, 1, 0], [Kz/m, 0, 1/m], [0, 0, 0]] x + [0, -Ki/m, 0]^T di + w,

discretized exactly over one control period with the current held (zero-order hold, as the env
applies it), the measurement y = dz (+ dz' if ``use_gap_rate``). Process noise w: white, on
the acceleration (``acceleration_noise_std_m_s2``, model error) and on df_d/dt
(``disturbance_rate_std_n_s``, i.e. f_d a random walk); measurement noise
``gap_noise_std_m``. The gain is the steady-state Kalman gain (discrete Riccati equation).

On the nonlinear plant the estimate is the *lumped* disturbance of the linear model: the load
plus the linearization residual of Eq. 4 (about 30 % extra at 4 kN), which is the quantity the
linear MPC-fd prediction needs.

Built from ``env.unwrapped.control_spec`` only (``dt_s``, ``model``, ``operating_current_a``,
``reference_gap_m``, ``observation``), like every agent.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from maglev_gym.common.validate import check_positive
from maglev_gym.dynamics.integrate import zoh
from maglev_gym.envs.spec import ControlSpec


class DisturbanceObserver:
    """Steady-state Kalman filter for x = [dz, dz', f_d] (module docstring).

    Per control period: ``update(current_a, gap_error_m[, gap_rate_m_s])`` with the current
    applied over the period that just ended and the measurement at its end; then
    ``disturbance_n`` (and ``state``) hold the estimate. Works on floats or (N,) arrays.

    Args:
        spec: the env's ``ControlSpec``.
        gap_noise_std_m: gap measurement noise std (default 10 um).
        disturbance_rate_std_n_s: intensity of the random walk of f_d [N/sqrt(s)] (default
            2e3: with the default noise the slowest estimation pole lies near 60 rad/s, and
            the estimate's noise is about 1 % of a 4 kN load).
        acceleration_noise_std_m_s2: model-error intensity on dz'' [m/s^2/sqrt(s)].
        use_gap_rate: also measure dz' (noise ``gap_rate_noise_std_m_s``).
    """

    def __init__(self, spec: ControlSpec, gap_noise_std_m: float = 10e-6,
                 disturbance_rate_std_n_s: float = 2e3,
                 acceleration_noise_std_m_s2: float = 0.1, use_gap_rate: bool = False,
                 gap_rate_noise_std_m_s: float = 1e-3) -> None:
        self.spec = spec
        dt = spec.dt_s
        m = spec.model
        r_gap = check_positive("gap_noise_std_m", gap_noise_std_m)
        q_f = check_positive("disturbance_rate_std_n_s", disturbance_rate_std_n_s)
        q_a = check_positive("acceleration_noise_std_m_s2", acceleration_noise_std_m_s2)
        if not isinstance(use_gap_rate, bool):
            raise ValueError(f"use_gap_rate must be True or False, got {use_gap_rate!r}")
        self.use_gap_rate = use_gap_rate
        a = np.array([[0.0, 1.0, 0.0],
                      [m.kz_n_m / m.mass_kg, 0.0, 1.0 / m.mass_kg],
                      [0.0, 0.0, 0.0]])
        b = np.array([0.0, -m.ki_n_a / m.mass_kg, 0.0])
        ad, bd = zoh(a, b[:, None], dt)
        self.ad, self.bd = ad, bd[:, 0]
        qc = np.diag([0.0, q_a**2, q_f**2])
        # Van Loan: the exact discrete process-noise covariance of the continuous model.
        vl = np.zeros((6, 6))
        vl[:3, :3], vl[:3, 3:], vl[3:, 3:] = -a * dt, qc * dt, a.T * dt
        ev = expm(vl)
        qd = ev[3:, 3:].T @ ev[:3, 3:]
        qd = 0.5 * (qd + qd.T) + 1e-30 * np.eye(3)
        if use_gap_rate:
            rate_std = check_positive("gap_rate_noise_std_m_s", gap_rate_noise_std_m_s)
            c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
            rd = np.diag([r_gap**2, rate_std**2])
        else:
            c = np.array([[1.0, 0.0, 0.0]])
            rd = np.array([[r_gap**2]])
        self.c = c
        p = solve_discrete_are(self.ad.T, c.T, qd, rd)  # a-priori covariance
        self.gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + rd)  # measurement-update gain
        self.state = np.zeros(3)

    @property
    def error_poles(self) -> np.ndarray:
        """Eigenvalues of the estimation-error dynamics (I - K C) A_d (discrete, |z| < 1)."""
        return np.linalg.eigvals((np.eye(3) - self.gain @ self.c) @ self.ad)

    def reset(self, gap_error_m=0.0, gap_rate_m_s=0.0, disturbance_n=0.0) -> None:
        """Start from a known state (default: at rest at the operating point, no load)."""
        self.state = np.array([gap_error_m, gap_rate_m_s, disturbance_n], dtype=float)

    def update(self, current_a, gap_error_m, gap_rate_m_s=None) -> np.ndarray:
        """Predict over the last period with ``current_a`` applied, correct with the reading.

        ``current_a`` is absolute [A] (the operating current is subtracted here). Scalars give
        a (3,) state; (N,) arrays a (3, N) state. Returns the state estimate.
        """
        di = np.asarray(current_a, dtype=float) - self.spec.operating_current_a
        x = self.state
        if di.ndim and x.ndim == 1:
            x = np.repeat(x[:, None], di.shape[0], axis=1)
        bd = self.bd if x.ndim == 1 else self.bd[:, None]
        x = self.ad @ x + bd * di
        y = [np.asarray(gap_error_m, dtype=float)]
        if self.use_gap_rate:
            if gap_rate_m_s is None:
                raise ValueError("use_gap_rate=True needs gap_rate_m_s in update()")
            y.append(np.asarray(gap_rate_m_s, dtype=float))
        innovation = np.stack(y) - self.c @ x
        self.state = x + self.gain @ innovation
        return self.state

    @property
    def disturbance_n(self):
        """The load estimate f_d [N] (float, or (N,) array)."""
        f = self.state[2]
        return float(f) if np.ndim(f) == 0 else f
