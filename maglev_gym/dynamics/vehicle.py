"""A levitation frame on K magnets, an air spring and a car body, over a guideway.

Model (signs as Eq. 1 of the single magnet: gaps, displacements and loads positive downward;
z_f, theta, phi and z_b are deviations from the static equilibrium, so gravity appears only as
the magnets' static shares):

    gap      delta_j = delta_0 + z_f + x_j theta (+ y_j phi) - w(xi_j, t) - r(xi_j)
    frame    m_f z_f''   = -sum_j dF_j + sum_j f_j + k_s (z_b - z_f) + c_s (z_b' - z_f')
             J_f theta'' = -sum_j x_j dF_j + sum_j x_j f_j
             J_r phi''   = -sum_j y_j dF_j + sum_j y_j f_j           (K = 4 only)
    body     m_b z_b''   = -k_s (z_b - z_f) - c_s (z_b' - z_f') + f_b
    guideway q'' = -2 zeta w q' - w^2 q + Phi^T F / M_n                ( ``guideway`` )

with F_j = F(i_j, delta_j) the force of magnet j by Eq. 4 (``magnet.magnet_force_n``, the single
magnet's one definition), dF_j = F_j - (m_f + m_b) g / K its deviation from its static share
(the air spring's preload carries the body's weight), f_j a downward disturbance at magnet j and
f_b the load on the car body (passengers). Magnets sit at x_j = +-L/2 (front first) and, for
K = 4, y_j = +-b/2; K = 1 is the single magnet on a frame of its own. The coil currents are the
inputs (current-driven, as ``plants.NonlinearPlant``: ``step``), or each coil is driven by its
voltage through L(z) (``coil_step``: ``coil.current_rate_a_s``, Eq. 2, one more state per
magnet). The step is the project's one RK4 (``integrate.rk4``) with the loads sampled as
``integrate`` says. Every method takes a leading batch axis (N vehicles, per-env times).

Parameters (``VehicleParams``; two-point unit of Wang, Xu, Ni et al., J. Vibration Engineering
39(5), 2026, Eq. 3, as reproduced in the open MaglevCoupledDynamics project):

* magnet 300 kg per point, bracket 330 kg (the source's range: 330-450 kg), car-body share
  2437.5 kg per two-point unit: m_f = 2 x 300 + 330 = 930 kg, m_b = 2437.5 kg. The source joins
  magnet and bracket by 2e7 N/m and 5e3 N s/m: a 41 Hz mode (sqrt(2e7 / 300) / 2 pi), which the
  rigid frame here leaves out;
* the magnet: the source's N = 270 turns, A = 0.115 m^2, i0 = 25 A, delta_0 = 10 mm, currents
  up to 100 A (``WANG_MAGNET``). Its Eq. 4 force at (25 A, 10 mm) is 16.46 kN, the static share
  (930 + 2437.5) g / 2 = 16.52 kN; the balance current is 25.05 A. (The Table 1 magnet of the
  single-magnet env could not carry this share: 49 A of its 60 A.)

ASSUMPTIONS (no public source gives these for TR08):

* air spring: natural frequency 1 Hz on the body mass, k_s = m_b (2 pi 1 Hz)^2 = 96.2 kN/m, and
  damping ratio 0.2, c_s = 2 x 0.2 sqrt(k_s m_b) = 6.13 kN s/m (the usual ride-comfort range of a
  secondary suspension);
* magnet spacing L = 3.0 m (magnets at +-1.5 m) and, for K = 4, lateral spacing b = 2.0 m;
* pitch (and roll) inertia of a uniform frame: J_f = m_f L^2 / 12 (J_r = m_f b^2 / 12). With
  the air spring removed, pitch then diverges sqrt(3) times faster than heave.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Any

import numpy as np

from maglev_gym.common.validate import check_int, check_nonnegative, check_positive
from maglev_gym.dynamics.coil import current_rate_a_s, inductance_constant_h_m
from maglev_gym.dynamics.guideway import Guideway, deflection_m
from maglev_gym.dynamics.integrate import rk4
from maglev_gym.dynamics.magnet import equilibrium_current_a, linear_coefficients, magnet_force_n
from maglev_gym.dynamics.params import MagnetParams

WANG_MAGNET = MagnetParams(mass_kg=300.0, pole_area_m2=0.115, turns=270, nominal_current_a=25.0,
                           current_max_a=100.0)
"""The two-point unit's magnet (Wang et al. 2026): 300 kg, N = 270, A = 0.115 m^2, i0 = 25 A,
currents to 100 A; the other fields are ``MagnetParams``' defaults (gap 10 mm, limits)."""

WANG_MAGNET_KG = 300.0
"""Magnet mass per levitation point (Wang et al. 2026) [kg]."""
WANG_BRACKET_KG = 330.0
"""Bracket (frame) mass per two-point unit (Wang et al. 2026: 330-450 kg) [kg]."""
WANG_BODY_KG = 2437.5
"""Car-body share per two-point unit (Wang et al. 2026) [kg]."""
AIR_SPRING_HZ = 1.0
"""ASSUMPTION: the air spring's natural frequency on the body mass [Hz]."""
AIR_SPRING_DAMPING_RATIO = 0.2
"""ASSUMPTION: the air spring's damping ratio."""

Loads = Any
"""Loads at one time: an array of shape (K + 1,), the downward forces at the K magnets then the
downward load on the car body [N]."""

State = tuple[np.ndarray, np.ndarray]
"""(positions, velocities), each of shape (n_dof,), or (N, n_dof) for N vehicles (every method
takes a leading batch axis): the frame's (z_f[, theta[, phi]]), the body's z_b, then the
guideway's modal coordinates (SI: m, rad, m)."""

CoilState = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(positions, velocities, coil currents (..., K) [A]): the state under the voltage drive."""

Irregularity = tuple[Any, Any]
"""(r, r'): each magnet's irregularity [m] and its rate [m/s] at one time, (..., K)."""


def _air_spring(body_kg: float) -> tuple[float, float]:
    k = body_kg * (2.0 * math.pi * AIR_SPRING_HZ) ** 2
    return k, 2.0 * AIR_SPRING_DAMPING_RATIO * math.sqrt(k * body_kg)


_K_S, _C_S = _air_spring(WANG_BODY_KG)


@dataclass(frozen=True)
class VehicleParams:
    """One levitation frame with its magnets, air spring and car body (module docstring for
    the sources; ``for_magnets`` scales the defaults to K = 1 or 4).

    Attributes:
        magnet: each magnet's Eq. 4 parameters (``params.MagnetParams``; its ``mass_kg`` is
            not used: the frame's mass is ``frame_mass_kg``).
        n_magnets: K = 1, 2 (heave, pitch) or 4 (two per side: heave, pitch, roll).
        frame_mass_kg: m_f, the magnets and the bracket (930 kg).
        body_mass_kg: m_b, the car body's share (2437.5 kg).
        air_spring_stiffness_n_m: k_s (ASSUMPTION: 1 Hz on m_b; 0: a constant-force support).
        air_spring_damping_n_s_m: c_s (ASSUMPTION: damping ratio 0.2).
        magnet_spacing_m: L, the longitudinal distance of the front and rear magnets
            (ASSUMPTION: 3.0 m).
        lateral_spacing_m: b, the distance of the left and right magnets, K = 4 (ASSUMPTION).
        pitch_inertia_kg_m2: J_f; None: a uniform frame's m_f L^2 / 12 (ASSUMPTION).
        roll_inertia_kg_m2: J_r (K = 4); None: m_f b^2 / 12 (ASSUMPTION).
    """

    magnet: MagnetParams = WANG_MAGNET
    n_magnets: int = 2
    frame_mass_kg: float = 2 * WANG_MAGNET_KG + WANG_BRACKET_KG
    body_mass_kg: float = WANG_BODY_KG
    air_spring_stiffness_n_m: float = _K_S
    air_spring_damping_n_s_m: float = _C_S
    magnet_spacing_m: float = 3.0
    lateral_spacing_m: float = 2.0
    pitch_inertia_kg_m2: float | None = None
    roll_inertia_kg_m2: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.magnet, MagnetParams):
            raise ValueError(f"VehicleParams.magnet must be a MagnetParams, got {self.magnet!r}")
        check_int("VehicleParams.n_magnets", self.n_magnets, 1, maximum=4)
        if self.n_magnets not in (1, 2, 4):
            raise ValueError(f"VehicleParams.n_magnets must be 1, 2 or 4, got {self.n_magnets!r}")
        for name in ("frame_mass_kg", "body_mass_kg", "magnet_spacing_m", "lateral_spacing_m"):
            check_positive(f"VehicleParams.{name}", getattr(self, name), maximum=1e9)
        for name in ("air_spring_stiffness_n_m", "air_spring_damping_n_s_m"):
            check_nonnegative(f"VehicleParams.{name}", getattr(self, name), maximum=1e12)
        for name in ("pitch_inertia_kg_m2", "roll_inertia_kg_m2"):
            if getattr(self, name) is not None:
                check_positive(f"VehicleParams.{name}", getattr(self, name), maximum=1e12)
        top = magnet_force_n(self.magnet.current_max_a, self.magnet.nominal_gap_m, self.magnet)
        if top <= self.static_share_n:
            raise ValueError(f"VehicleParams: each magnet's static share {self.static_share_n:.6g} N "
                             f"exceeds what it holds at {self.magnet.current_max_a} A and the "
                             f"nominal gap ({top:.6g} N)")

    @classmethod
    def for_magnets(cls, n_magnets: int, **overrides: Any) -> VehicleParams:
        """The defaults scaled to ``n_magnets`` (K / 2 two-point units: masses, air spring),
        with ``overrides`` (field names; unknown ones raise ``ValueError``)."""
        check_int("n_magnets", n_magnets, 1, maximum=4)
        unknown = sorted(set(overrides) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"unknown VehicleParams field(s) {unknown}; allowed: "
                             f"{[f.name for f in fields(cls)]}")
        units = n_magnets / 2.0
        k, c = _air_spring(WANG_BODY_KG * units)
        base = dict(n_magnets=n_magnets,
                    frame_mass_kg=n_magnets * WANG_MAGNET_KG + units * WANG_BRACKET_KG,
                    body_mass_kg=units * WANG_BODY_KG, air_spring_stiffness_n_m=k,
                    air_spring_damping_n_s_m=c)
        return cls(**{**base, **overrides})

    @cached_property
    def weight_n(self) -> float:
        """(m_f + m_b) g: what the magnets carry statically [N]."""
        return (self.frame_mass_kg + self.body_mass_kg) * self.magnet.gravity_m_s2

    @cached_property
    def static_share_n(self) -> float:
        """Each magnet's static force, (m_f + m_b) g / K (the layout is symmetric) [N]."""
        return self.weight_n / self.n_magnets

    @property
    def balance_current_a(self) -> float:
        """The current that holds the static share at the nominal gap (Eq. 4 and 8) [A]."""
        m = self.magnet
        return equilibrium_current_a(m, m.nominal_gap_m, self.static_share_n - m.weight_n)

    @cached_property
    def n_frame_dofs(self) -> int:
        """1 (heave) for K = 1, 2 (heave, pitch) for K = 2, 3 (and roll) for K = 4."""
        return {1: 1, 2: 2, 4: 3}[self.n_magnets]

    @cached_property
    def offsets_m(self) -> np.ndarray:
        """(x_j, y_j) of each magnet relative to the frame's centre, shape (K, 2), front first."""
        half_l, half_b = 0.5 * self.magnet_spacing_m, 0.5 * self.lateral_spacing_m
        return np.array({1: [(0.0, 0.0)],
                         2: [(half_l, 0.0), (-half_l, 0.0)],
                         4: [(half_l, half_b), (half_l, -half_b), (-half_l, half_b),
                             (-half_l, -half_b)]}[self.n_magnets])

    @cached_property
    def pitch_inertia(self) -> float:
        """J_f [kg m^2]: the given one, else a uniform frame's m_f L^2 / 12."""
        if self.pitch_inertia_kg_m2 is not None:
            return self.pitch_inertia_kg_m2
        return self.frame_mass_kg * self.magnet_spacing_m**2 / 12.0

    @cached_property
    def roll_inertia(self) -> float:
        """J_r [kg m^2]: the given one, else m_f b^2 / 12."""
        if self.roll_inertia_kg_m2 is not None:
            return self.roll_inertia_kg_m2
        return self.frame_mass_kg * self.lateral_spacing_m**2 / 12.0

    @cached_property
    def frame_inertia(self) -> np.ndarray:
        """(m_f[, J_f[, J_r]]): the frame's generalized masses."""
        return np.array([self.frame_mass_kg, self.pitch_inertia, self.roll_inertia]
                        [:self.n_frame_dofs])

    @cached_property
    def layout(self) -> np.ndarray:
        """P (K, frame dofs): magnet j's gap moves by (P p)_j for the frame pose p."""
        xy = self.offsets_m
        return np.column_stack([np.ones(self.n_magnets), xy[:, 0], xy[:, 1]])[:, :self.n_frame_dofs]


@dataclass(frozen=True)
class Vehicle:
    """The frame, air spring and body of ``params`` on ``guideway``: state layout, the pure
    ``derivatives``, the RK4 ``step`` and the linearization ``linearize``."""

    params: VehicleParams = field(default_factory=VehicleParams)
    guideway: Guideway = field(default_factory=Guideway)

    def __post_init__(self) -> None:
        if not isinstance(self.params, VehicleParams):
            raise ValueError(f"Vehicle.params must be a VehicleParams, got {self.params!r}")
        if not isinstance(self.guideway, Guideway):
            raise ValueError(f"Vehicle.guideway must be a Guideway, got {self.guideway!r}")

    @property
    def n_dof(self) -> int:
        """Generalized coordinates: frame dofs + 1 (body) + the guideway's modes."""
        return self.params.n_frame_dofs + 1 + self.guideway.n_states

    @property
    def body_index(self) -> int:
        """The car body's index in the positions."""
        return self.params.n_frame_dofs

    @cached_property
    def _x(self) -> np.ndarray:
        return self.params.offsets_m[:, 0]

    def zero_state(self) -> State:
        """All deviations 0 (rigid guideway: the balanced state; see ``balanced_state``)."""
        return np.zeros(self.n_dof), np.zeros(self.n_dof)

    def _split(self, q: np.ndarray) -> tuple[np.ndarray, Any, np.ndarray]:
        nf = self.params.n_frame_dofs
        return q[..., :nf], q[..., nf], q[..., nf + 1:]

    def _frame_gaps(self, frame: np.ndarray) -> np.ndarray:
        """(P p)_j for the frame poses ``frame`` (..., nf) -> (..., K), term by term."""
        layout = self.params.layout
        out = layout[:, 0] * frame[..., 0, None]
        for d in range(1, layout.shape[1]):
            out = out + layout[:, d] * frame[..., d, None]
        return out

    def _kinematics(self, state: State, t_s: Any, irregularity: Irregularity | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(gaps, gap rates, the guideway's shape matrix or None when rigid) at ``state``."""
        frame, _, modes = self._split(state[0])
        frame_v, _, modes_v = self._split(state[1])
        p, g = self.params, self.guideway
        if irregularity is None and g.irregularity is not None:
            irregularity = g.irregularity_m(self._x, t_s), g.irregularity_rate_m_s(self._x, t_s)
        gap = p.magnet.nominal_gap_m + self._frame_gaps(frame)
        rate = self._frame_gaps(frame_v)
        if irregularity is not None:
            gap, rate = gap - irregularity[0], rate - irregularity[1]
        phi = None
        if g.n_states:
            phi = g.shape_matrix(self._x, t_s)
            gap = gap - deflection_m(phi, modes)
            rate = rate - deflection_m(phi, modes_v)
            if g.speed_m_s:
                rate = rate - deflection_m(g.shape_rate_matrix(self._x, t_s), modes)
        return gap, rate, phi

    def gaps_and_rates(self, state: State, t_s: Any, irregularity: Irregularity | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(``gaps_m``, ``gap_rates_m_s``) at once."""
        gap, rate, _ = self._kinematics(state, t_s, irregularity)
        return gap, rate

    def gaps_m(self, state: State, t_s: Any, irregularity: Irregularity | None = None
               ) -> np.ndarray:
        """delta_j = delta_0 + (P p)_j - w(xi_j, t) - r(xi_j) of each magnet [m]: (..., K)
        for states (..., n_dof); ``irregularity`` (r, r') of each magnet (None: the
        guideway's own)."""
        return self._kinematics(state, t_s, irregularity)[0]

    def gap_rates_m_s(self, state: State, t_s: Any, irregularity: Irregularity | None = None
                      ) -> np.ndarray:
        """d delta_j / dt [m/s] (with the moving load's term v phi' q of a flexible span)."""
        return self._kinematics(state, t_s, irregularity)[1]

    def magnet_forces_n(self, state: State, currents_a: Any, t_s: Any,
                        irregularity: Irregularity | None = None) -> np.ndarray:
        """F(i_j, delta_j) of Eq. 4 (``magnet.magnet_force_n``) of each magnet [N]."""
        return np.asarray(magnet_force_n(np.asarray(currents_a, dtype=float),
                                         self.gaps_m(state, t_s, irregularity), self.params.magnet))

    def derivatives(self, state: State, currents_a: Any, forces_n: Loads, t_s: Any,
                    irregularity: Irregularity | None = None) -> State:
        """(positions', velocities') at ``state`` under the coil currents (..., K) and the
        loads ``forces_n`` (..., K + 1: the K magnets' then the body's) at time ``t_s``."""
        return self._derivatives(state, currents_a, forces_n, t_s, irregularity)[0]

    def _derivatives(self, state: State, currents_a: Any, forces_n: Loads, t_s: Any,
                     irregularity: Irregularity | None) -> tuple[State, np.ndarray, np.ndarray]:
        """(``derivatives``, the gaps, the gap rates)."""
        p, g = self.params, self.guideway
        positions, velocities = state
        frame, body, modes = self._split(positions)
        frame_v, body_v, modes_v = self._split(velocities)
        loads = np.asarray(forces_n, dtype=float)
        gap, rate, phi = self._kinematics(state, t_s, irregularity)
        force = np.asarray(magnet_force_n(np.asarray(currents_a, dtype=float), gap, p.magnet))
        spring = p.air_spring_stiffness_n_m * (body - frame[..., 0]) \
            + p.air_spring_damping_n_s_m * (body_v - frame_v[..., 0])
        net = loads[..., :-1] - (force - p.static_share_n)
        acc = np.empty(np.shape(positions))
        layout, inertia = p.layout, p.frame_inertia
        for d in range(p.n_frame_dofs):  # P^T (f - dF), term by term
            generalized = layout[0, d] * net[..., 0]
            for j in range(1, p.n_magnets):
                generalized = generalized + layout[j, d] * net[..., j]
            if d == 0:
                generalized = generalized + spring
            acc[..., d] = generalized / inertia[d]
        acc[..., self.body_index] = (loads[..., -1] - spring) / p.body_mass_kg
        if g.n_states:
            acc[..., self.body_index + 1:] = g.modal_acceleration(modes, modes_v, force, self._x,
                                                                  t_s, phi)
        return (velocities, acc), gap, rate

    def coil_derivatives(self, state: CoilState, voltages_v: Any, forces_n: Loads, t_s: Any,
                         irregularity: Irregularity | None = None) -> CoilState:
        """(positions', velocities', currents') with each magnet's coil driven by its voltage
        (..., K) through L(z) (``coil.current_rate_a_s``, Eq. 2; currents held >= 0)."""
        positions, velocities, currents = state
        current = np.maximum(currents, 0.0)
        (dq, dv), gap, rate = self._derivatives((positions, velocities), current, forces_n, t_s,
                                                irregularity)
        m = self.params.magnet
        di = current_rate_a_s(gap, rate, current, voltages_v, m.coil_resistance_ohm, m)
        return dq, dv, np.asarray(di)

    def step(self, state: State, currents_a: Any, forces_n: Sequence[Loads], t_s: Any,
             dt_s: float, irregularity: Sequence[Irregularity] | None = None) -> State:
        """``state`` after ``dt_s`` with the currents held, by (len(forces_n) - 1) / 2 RK4
        substeps (``integrate.rk4``), the loads (and ``irregularity``, one (r, r') a sample;
        None: the guideway's own) sampled at t + j dt / (2 n), j = 0..2n."""
        currents = np.asarray(currents_a, dtype=float)
        return rk4(lambda s, x: self.derivatives(s, currents, x[1], x[0], x[2]), state,
                   self._samples(forces_n, t_s, dt_s, irregularity), dt_s)

    def coil_step(self, state: State, currents_a: Any, voltages_v: Any,
                  forces_n: Sequence[Loads], t_s: Any, dt_s: float,
                  irregularity: Sequence[Irregularity] | None = None) -> tuple[State, np.ndarray]:
        """(``state``, the currents) after ``dt_s`` with the coil voltages held (the voltage
        drive: ``coil_derivatives``; samples as ``step``)."""
        voltages = np.asarray(voltages_v, dtype=float)
        q, v, i = rk4(lambda s, x: self.coil_derivatives(s, voltages, x[1], x[0], x[2]),
                      (state[0], state[1], np.asarray(currents_a, dtype=float)),
                      self._samples(forces_n, t_s, dt_s, irregularity), dt_s,
                      lambda s: (s[0], s[1], np.maximum(s[2], 0.0)))
        return (q, v), i

    @staticmethod
    def _samples(forces_n: Sequence[Loads], t_s: Any, dt_s: float,
                 irregularity: Sequence[Irregularity] | None) -> list[tuple]:
        n = (len(forces_n) - 1) // 2
        if n < 1 or len(forces_n) != 2 * n + 1:
            raise ValueError(f"a step needs 2 n + 1 load samples (n >= 1), got {len(forces_n)}")
        if irregularity is not None and len(irregularity) != len(forces_n):
            raise ValueError(f"a step needs as many irregularity samples as load samples "
                             f"({len(forces_n)}), got {len(irregularity)}")
        half = dt_s / (2 * n)
        return [(t_s + j * half, f, None if irregularity is None else irregularity[j])
                for j, f in enumerate(forces_n)]

    def balanced_state(self, t_s: float = 0.0) -> State:
        """The static equilibrium at the nominal gap and the balance current, at rest: the
        guideway deflected by the static shares at the magnets' positions at ``t_s``, the frame
        following it (irregularity left out)."""
        p, g = self.params, self.guideway
        positions = np.zeros(self.n_dof)
        if g.n_states:
            shares = np.full(p.n_magnets, p.static_share_n)
            modes = g.static_modes(shares, self._x, t_s)
            deflection = g.shape_matrix(self._x, t_s) @ modes
            frame, *_ = np.linalg.lstsq(p.layout, deflection, rcond=None)
            positions[:p.n_frame_dofs] = frame
            positions[self.body_index] = frame[0]
            positions[self.body_index + 1:] = modes
        return positions, np.zeros(self.n_dof)

    def linearize(self, t_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, G) of x' = A x + B di + G f about ``balanced_state(t_s)``, x = (positions,
        velocities) as deviations, di the K current deviations from the balance current, f the
        K + 1 loads. Each magnet: dF_j = Ki di_j - Kz d delta_j with (Ki, Kz) =
        ``magnet.linear_coefficients`` at (balance current, nominal gap) (Eq. 7). Exact at
        standstill; at speed the guideway's shapes are frozen at ``t_s``."""
        p, g = self.params, self.guideway
        ki, kz = linear_coefficients(p.magnet, p.balance_current_a, p.magnet.nominal_gap_m)
        nf, n, k = p.n_frame_dofs, self.n_dof, p.n_magnets
        d = self.gap_matrix(t_s)
        # generalized force of the magnets' dF: frame -P^T dF, guideway +Phi^T dF / M_n
        e = np.zeros((n, k))
        e[:nf] = -p.layout.T / p.frame_inertia[:, None]
        if g.n_states:
            assert g.beam is not None
            e[self.body_index + 1:] = g.shape_matrix(self._x, t_s).T / g.beam.modal_mass_kg
        stiffness = e @ (-kz * d)  # acceleration per position
        damping = np.zeros((n, n))
        ks, cs = p.air_spring_stiffness_n_m, p.air_spring_damping_n_s_m
        b = self.body_index
        for mat, coef in ((stiffness, ks), (damping, cs)):
            mat[0, 0] -= coef / p.frame_mass_kg
            mat[0, b] += coef / p.frame_mass_kg
            mat[b, b] -= coef / p.body_mass_kg
            mat[b, 0] += coef / p.body_mass_kg
        if g.n_states:
            w2, c2 = g.modal_stiffness()
            stiffness[b + 1:, b + 1:] -= np.diag(w2)
            damping[b + 1:, b + 1:] -= np.diag(c2)
        a = np.block([[np.zeros((n, n)), np.eye(n)], [stiffness, damping]])
        bmat = np.vstack([np.zeros((n, k)), e * ki])
        gmat = np.zeros((2 * n, k + 1))
        gmat[n:n + nf, :k] = p.layout.T / p.frame_inertia[:, None]
        gmat[n + b, k] = 1.0 / p.body_mass_kg
        return a, bmat, gmat

    def gap_matrix(self, t_s: float = 0.0) -> np.ndarray:
        """D (K, n_dof): d delta = D dq, the gaps' change with the positions at ``t_s`` (the
        frame's layout, minus the guideway's shapes; irregularity excluded)."""
        p = self.params
        d = np.zeros((p.n_magnets, self.n_dof))
        d[:, :p.n_frame_dofs] = p.layout
        d[:, self.body_index + 1:] = -self.guideway.shape_matrix(self._x, t_s)
        return d

    def magnet_velocities_m_s(self, state: State) -> np.ndarray:
        """Each magnet's inertial (absolute) vertical velocity (P p')_j [m/s], downward
        positive: what an accelerometer on the magnet gives once integrated, (..., K)."""
        return self._frame_gaps(self._split(state[1])[0])

    def linearize_coil(self, t_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of x' = A x + B du under the voltage drive (``coil_derivatives``) about
        ``balanced_state(t_s)`` and the balance current: x = (positions, velocities, the K
        current deviations), du the K voltage deviations from R i_op. The mechanics are
        ``linearize``'s; each coil, from di/dt = (u - R i) delta / c + i delta' / delta,
        is di' = (du - R di) / L(delta_0) + (i_op / delta_0) d delta' (the back-EMF term; at
        balance u - R i = 0, so the gap itself drops out)."""
        a, b, _ = self.linearize(t_s)
        m, k, n2 = self.params.magnet, self.params.n_magnets, 2 * self.n_dof
        inductance_h = float(inductance_constant_h_m(m)) / m.nominal_gap_m
        out = np.zeros((n2 + k, n2 + k))
        out[:n2, :n2], out[:n2, n2:] = a, b
        out[n2:, self.n_dof:n2] = self.params.balance_current_a / m.nominal_gap_m \
            * self.gap_matrix(t_s)
        out[n2:, n2:] = -m.coil_resistance_ohm / inductance_h * np.eye(k)
        return out, np.vstack([np.zeros((n2, k)), np.eye(k) / inductance_h])

    def with_guideway(self, guideway: Guideway) -> Vehicle:
        """This vehicle on another guideway."""
        return replace(self, guideway=guideway)
