"""The two plants selected by ``plant=``: the paper's linear model and the nonlinear magnet.

A plant advances absolute state (gap_m, velocity_m_s) over one control period under a held coil
current and a disturbance sampled at ``n_force_samples`` evenly spaced times across the period
(``forces_n[j]`` at t + j dt / (n_force_samples - 1)). Floats and numpy arrays both work, so the
single env and the batched env share these objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from maglev_gym.dynamics.coil import CoilParams, CoilPlant, CurrentLoop
from maglev_gym.dynamics.magnet import (
    LinearModel,
    LinearStep,
    linear_step,
    magnet_force_n,
    nonlinear_acceleration_m_s2,
    nonlinear_step,
)
from maglev_gym.dynamics.params import MagnetParams

PLANTS = ("linear", "nonlinear")


@dataclass(frozen=True)
class LinearPlant:
    """Eq. 9 about the paper's (i0, z0) = (20 A, 10 mm), with F(i0, z0) = m g by Eq. 8.

    Integration: exact ZOH for the current, Simpson's rule for the disturbance (3 samples).
    """

    params: MagnetParams
    dt_s: float
    name: str = "linear"
    model: LinearModel = field(init=False)
    coeffs: LinearStep = field(init=False)

    def __post_init__(self) -> None:
        p = self.params
        model = LinearModel.at(p, p.nominal_current_a, p.nominal_gap_m)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "coeffs", LinearStep.from_model(model, self.dt_s))

    @property
    def operating_current_a(self) -> float:
        return self.params.nominal_current_a

    @property
    def n_force_samples(self) -> int:
        return 3

    def step(self, gap_m, velocity_m_s, current_a, forces_n):
        z0, i0 = self.params.nominal_gap_m, self.operating_current_a
        dz, v = linear_step(gap_m - z0, velocity_m_s, current_a - i0,
                            forces_n[0], forces_n[1], forces_n[2], self.coeffs)
        return z0 + dz, v

    def acceleration_m_s2(self, gap_m, current_a, disturbance_n):
        return self.model.acceleration_m_s2(gap_m - self.params.nominal_gap_m,
                                            current_a - self.operating_current_a, disturbance_n)

    def load_capacity_n(self) -> tuple[float, float]:
        """(downward, upward) static load the plant can hold at z0 within the current limits."""
        ki, i0 = self.model.ki_n_a, self.operating_current_a
        return ki * (self.params.current_max_a - i0), ki * i0

    @classmethod
    def stacked(cls, plants: Sequence[LinearPlant]) -> LinearPlant:
        """N linear plants of differing magnets as one, their coefficients as (N,) arrays (the
        batched env under ``mismatch``); each column computes what its plant computes."""
        first = plants[0]
        obj = object.__new__(cls)
        for name in ("params", "dt_s", "name"):
            object.__setattr__(obj, name, getattr(first, name))
        m = first.model
        object.__setattr__(obj, "model", LinearModel(
            np.array([p.model.mass_kg for p in plants]), np.array([p.model.ki_n_a for p in plants]),
            np.array([p.model.kz_n_m for p in plants]), m.operating_current_a, m.operating_gap_m))

        def column(attr: str) -> tuple:
            return tuple(np.array(x) for x in zip(*(getattr(p.coeffs, attr) for p in plants)))

        object.__setattr__(obj, "coeffs", LinearStep(*(column(a) for a in
                                                        ("ad", "bd", "g0", "gm", "g1"))))
        return obj


@dataclass(frozen=True)
class NonlinearPlant:
    """Eq. 1 with Eq. 4, operating at the current that balances m g at z0.

    Integration: classical RK4 with ``substeps`` substeps per control period, current held.
    """

    params: MagnetParams
    dt_s: float
    substeps: int = 2
    name: str = "nonlinear"
    model: LinearModel = field(init=False)

    def __post_init__(self) -> None:
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        p = self.params
        object.__setattr__(self, "model",
                           LinearModel.at(p, p.balance_current_a, p.nominal_gap_m))

    @property
    def operating_current_a(self) -> float:
        return self.params.balance_current_a

    @property
    def n_force_samples(self) -> int:
        return 2 * self.substeps + 1

    def step(self, gap_m, velocity_m_s, current_a, forces_n):
        return nonlinear_step(gap_m, velocity_m_s, current_a, forces_n, self.dt_s, self.params)

    def acceleration_m_s2(self, gap_m, current_a, disturbance_n):
        return nonlinear_acceleration_m_s2(gap_m, current_a, disturbance_n, self.params)

    def load_capacity_n(self) -> tuple[float, float]:
        p = self.params
        return magnet_force_n(p.current_max_a, p.nominal_gap_m, p) - p.weight_n, p.weight_n


def make_plant(name: str, params: MagnetParams, dt_s: float, substeps: int = 2,
               coil: CoilParams | None = None, current_loop: CurrentLoop | None = None,
               nominal: MagnetParams | None = None):
    """Build ``"linear"`` or ``"nonlinear"``; with ``coil`` given, the voltage-driven nonlinear
    magnet (``coil.CoilPlant``, under ``current_loop`` if given, tuned on ``nominal``)."""
    if name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}; allowed: {list(PLANTS)}")
    if coil is not None:
        if name != "nonlinear":
            raise ValueError("a voltage-driven actuator needs plant='nonlinear' (the coil's "
                             "inductance L(z) of Eq. 2 is nonlinear in the gap)")
        return CoilPlant(params, dt_s, coil, current_loop, substeps, nominal=nominal)
    if name == "linear":
        return LinearPlant(params, dt_s)
    return NonlinearPlant(params, dt_s, substeps)
