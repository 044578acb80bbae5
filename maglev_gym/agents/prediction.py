"""The condensed output prediction of the paper's MPC (Eq. 10-13).

With the forward-Euler model (Eq. 10) x(k+1) = A2 x(k) + B2 u(k) + G2 f_d(k), y = C2 x, the
outputs over the horizon P (Eq. 11-12) are

    Y_{k+1} = [y(k+1) ... y(k+P)]^T = Phi x(k) + Bbar U_k + Gbar f_d(k),

with U_k = [u(k) ... u(k+P-1)]^T and the disturbance held at its current value over the
horizon (Eq. 13), so Gbar's n-th entry is C2 (A2^{n-1} + ... + I) G2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Prediction:
    """Y = phi @ x + bbar @ U + gbar * f_d (Eq. 12 with Eq. 13), in the model's SI units."""

    phi: np.ndarray   # (P, 2)
    bbar: np.ndarray  # (P, P), lower triangular
    gbar: np.ndarray  # (P,)

    @property
    def horizon(self) -> int:
        """The prediction horizon P."""
        return self.bbar.shape[0]


def condensed_prediction(a2: np.ndarray, b2: np.ndarray, g2: np.ndarray, c2: np.ndarray,
                         horizon: int) -> Prediction:
    """Stack Eq. 11 for n = 1..P into the matrices of Eq. 12 (disturbance as in Eq. 13)."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    n_x = a2.shape[0]
    # markov[j] = C2 A2^j (1 x n_x), j = 0..P
    powers = [np.eye(n_x)]
    for _ in range(horizon):
        powers.append(a2 @ powers[-1])
    c_pow = [(c2 @ p)[0] for p in powers]
    phi = np.array([c_pow[n] for n in range(1, horizon + 1)])
    impulse_u = np.array([c_pow[j] @ b2[:, 0] for j in range(horizon)])   # C2 A2^j B2
    impulse_f = np.array([c_pow[j] @ g2[:, 0] for j in range(horizon)])   # C2 A2^j G2
    bbar = np.zeros((horizon, horizon))
    for n in range(horizon):            # row n predicts y(k+n+1)
        for j in range(n + 1):          # input u(k+j) acts through A2^{n-j}
            bbar[n, j] = impulse_u[n - j]
    gbar = np.cumsum(impulse_f)
    return Prediction(phi, bbar, gbar)
