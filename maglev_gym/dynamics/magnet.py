"""Pure physics of the EMS magnet: force, inductance, linearization, equilibrium, dynamics.

Every function here is pure and written with plain arithmetic, so it accepts Python floats
(fast in the single env) and numpy arrays (the batched env, the controllers' models) alike.
Sign convention (paper Eq. 1): the gap z and the disturbance f_d are positive downward, so a
positive load opens the gap and the magnet force F pulls the magnet up (closes the gap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from maglev_gym.dynamics.params import MU0_H_M, MagnetParams

Array = np.ndarray | float


def magnet_force_n(current_a: Array, gap_m: Array, params: MagnetParams) -> Array:
    """Attractive magnet force F(i, z) = mu0 N^2 A i^2 / (4 z^2) [N] (Eq. 4)."""
    return params.force_constant_n_m2_a2 * current_a * current_a / (gap_m * gap_m)


def inductance_h(gap_m: Array, params: MagnetParams) -> Array:
    """Coil inductance L(z) = mu0 N^2 A / (2 z) [H] (Eq. 2)."""
    return MU0_H_M * params.turns**2 * params.pole_area_m2 / (2.0 * gap_m)


def linear_coefficients(params: MagnetParams, current_a: float, gap_m: float) -> tuple[float, float]:
    """Current and gap stiffness (Ki [N/A], Kz [N/m]) of Eq. 4 linearized at (i, z) (Eq. 7).

    Ki = mu0 N^2 A i / (2 z^2) and Kz = mu0 N^2 A i^2 / (2 z^3).
    """
    k = params.force_constant_n_m2_a2
    return 2.0 * k * current_a / gap_m**2, 2.0 * k * current_a**2 / gap_m**3


def equilibrium_current_a(params: MagnetParams, gap_m: float, load_n: float = 0.0) -> float:
    """Current that holds m g + load_n at gap_m with Eq. 4 (Eq. 8 with a load)."""
    total = params.weight_n + load_n
    if total < 0:
        raise ValueError(f"an upward load of {-load_n} N exceeds the weight; no equilibrium")
    return gap_m * math.sqrt(total / params.force_constant_n_m2_a2)


@dataclass(frozen=True)
class LinearModel:
    """The linearized magnet (Eq. 9) about an operating point: m dz'' = -Ki di + Kz dz + f_d.

    State x = [dz, dz'] (m, m/s), input u = di (A), disturbance f_d (N), output y = dz.
    """

    mass_kg: float
    ki_n_a: float
    kz_n_m: float
    operating_current_a: float
    operating_gap_m: float

    @classmethod
    def at(cls, params: MagnetParams, current_a: float, gap_m: float) -> LinearModel:
        ki, kz = linear_coefficients(params, current_a, gap_m)
        return cls(params.mass_kg, ki, kz, current_a, gap_m)

    @property
    def open_loop_pole_rad_s(self) -> float:
        """The unstable real pole +sqrt(Kz / m) [rad/s]."""
        return math.sqrt(self.kz_n_m / self.mass_kg)

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A1, B1, G1, C1) of Eq. 9."""
        m = self.mass_kg
        a1 = np.array([[0.0, 1.0], [self.kz_n_m / m, 0.0]])
        b1 = np.array([[0.0], [-self.ki_n_a / m]])
        g1 = np.array([[0.0], [1.0 / m]])
        c1 = np.array([[1.0, 0.0]])
        return a1, b1, g1, c1

    def euler(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Forward-Euler discretization (Eq. 10): A2 = I + T A1, B2 = T B1, G2 = T G1, C2 = C1.

        The paper prints ``B2 = I + T B1``; that is a typo (forward Euler gives T B1).
        """
        a1, b1, g1, c1 = self.continuous()
        return np.eye(2) + dt_s * a1, dt_s * b1, dt_s * g1, c1

    def acceleration_m_s2(self, dgap_m: Array, dcurrent_a: Array, disturbance_n: Array) -> Array:
        """dz'' of Eq. 7 [m/s^2]."""
        return (-self.ki_n_a * dcurrent_a + self.kz_n_m * dgap_m + disturbance_n) / self.mass_kg


@dataclass(frozen=True)
class LinearStep:
    """Coefficients of one control period of the linear plant.

    Exact zero-order-hold discretization for the current; the disturbance convolution integral
    int_0^T e^{A1 (T - s)} G1 f_d(t + s) ds by Simpson's rule on f_d at t, t + T/2, t + T
    (exact for loads that are quadratic within a period, error O(T^5) otherwise).
    """

    ad: tuple[float, float, float, float]
    bd: tuple[float, float]
    g0: tuple[float, float]
    gm: tuple[float, float]
    g1: tuple[float, float]

    @classmethod
    def from_model(cls, model: LinearModel, dt_s: float) -> LinearStep:
        a1, b1, g1, _ = model.continuous()
        aug = np.zeros((3, 3))
        aug[:2, :2] = a1 * dt_s
        aug[:2, 2:] = b1 * dt_s
        e = expm(aug)
        ad, bd = e[:2, :2], e[:2, 2]
        half = expm(a1 * dt_s / 2.0)
        w0 = dt_s / 6.0 * (ad @ g1)[:, 0]
        wm = 4.0 * dt_s / 6.0 * (half @ g1)[:, 0]
        w1 = dt_s / 6.0 * g1[:, 0]
        def floats(a: np.ndarray) -> tuple:  # plain floats keep the scalar hot path fast
            return tuple(float(x) for x in a.ravel())

        return cls(floats(ad), floats(bd), floats(w0), floats(wm), floats(w1))


def linear_step(
    dgap_m: Array, velocity_m_s: Array, dcurrent_a: Array,
    force0_n: Array, force_mid_n: Array, force1_n: Array, c: LinearStep,
) -> tuple[Array, Array]:
    """Advance the linear plant (Eq. 9) by one control period; returns (dgap_m, velocity_m_s)."""
    a, b = c.ad, c.bd
    z = (a[0] * dgap_m + a[1] * velocity_m_s + b[0] * dcurrent_a
         + c.g0[0] * force0_n + c.gm[0] * force_mid_n + c.g1[0] * force1_n)
    v = (a[2] * dgap_m + a[3] * velocity_m_s + b[1] * dcurrent_a
         + c.g0[1] * force0_n + c.gm[1] * force_mid_n + c.g1[1] * force1_n)
    return z, v


def nonlinear_acceleration_m_s2(
    gap_m: Array, current_a: Array, disturbance_n: Array, params: MagnetParams
) -> Array:
    """z'' of Eq. 1 with Eq. 4: g - F(i, z) / m + f_d / m [m/s^2]."""
    inv_m = 1.0 / params.mass_kg
    return (params.gravity_m_s2 - magnet_force_n(current_a, gap_m, params) * inv_m
            + disturbance_n * inv_m)


def nonlinear_step(
    gap_m: Array, velocity_m_s: Array, current_a: Array, forces_n: list,
    dt_s: float, params: MagnetParams,
) -> tuple[Array, Array]:
    """Advance Eq. 1 by one control period with classical RK4 substeps, current held (ZOH).

    ``forces_n`` holds the disturbance at the 2 n + 1 times t + j dt / (2 n), j = 0..2n, for
    n substeps (each substep needs its start, middle and end). The acceleration of Eq. 1 with
    Eq. 4 is inlined as ``g + f_d / m - c / z^2`` with ``c = k i^2 / m`` fixed over the period
    (the current is held), which keeps both the float path and the array path short.
    """
    n = (len(forces_n) - 1) // 2
    h = dt_s / n
    hh, h6 = 0.5 * h, h / 6.0
    inv_m = 1.0 / params.mass_kg
    g = params.gravity_m_s2
    c = params.force_constant_n_m2_a2 * inv_m * (current_a * current_a)
    z, v = gap_m, velocity_m_s
    for s in range(n):
        a0 = g + forces_n[2 * s] * inv_m
        am = g + forces_n[2 * s + 1] * inv_m
        a1 = g + forces_n[2 * s + 2] * inv_m
        k1 = a0 - c / (z * z)
        z2 = z + hh * v
        v2 = v + hh * k1
        k2 = am - c / (z2 * z2)
        z3 = z + hh * v2
        v3 = v + hh * k2
        k3 = am - c / (z3 * z3)
        z4 = z + h * v3
        v4 = v + h * k3
        k4 = a1 - c / (z4 * z4)
        z = z + h6 * (v + 2.0 * (v2 + v3) + v4)
        v = v + h6 * (k1 + 2.0 * (k2 + k3) + k4)
    return z, v
