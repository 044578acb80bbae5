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

    @cached_property
    def _columns(self) -> tuple[np.ndarray, ...]:
        """P's pitch (and roll) columns, each (K, 1) (the heave column is all ones)."""
        layout = self.params.layout
        return tuple(layout[:, d, None].copy() for d in range(1, layout.shape[1]))

    def zero_state(self) -> State:
        """All deviations 0 (rigid guideway: the balanced state; see ``balanced_state``)."""
        return np.zeros(self.n_dof), np.zeros(self.n_dof)

    # -- the rows layout: the one core ----------------------------------------------------
    # Every computation below runs on "rows": a state entry of shape (n_dof, M), one row per
    # coordinate and one column per vehicle (M vehicles; per-magnet values (K, M), loads
    # (K + 1, M)), so that each coordinate is a contiguous array and each term one ufunc call
    # over all vehicles. The public methods take a leading batch axis (..., n_dof) and go
    # through ``_rows``; the envs step rows directly (``step_rows``). Sums run term by term in
    # a fixed order, so a vehicle's column gets the same numbers whatever M.

    def _frame_gaps_rows(self, rows: np.ndarray) -> np.ndarray:
        """(P p)_j (K, M) for the frame poses in ``rows[:nf]``, term by term (P's heave column
        is ones: z_f + x_j theta (+ y_j phi))."""
        columns = self._columns
        if not columns:
            return rows[:1].copy()
        out = np.multiply(columns[0], rows[1])
        np.add(rows[0], out, out)
        for d, column in enumerate(columns[1:], start=2):
            np.add(out, column * rows[d], out)
        return out

    def _kinematics_rows(self, q: np.ndarray, v: np.ndarray, t_s: Any,
                         irregularity: Irregularity | None, rates: bool
                         ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(gaps, gap rates (None unless ``rates``), the guideway's shape matrix or None when
        rigid), each (K, M), at the rows state (q, v)."""
        p, g = self.params, self.guideway
        if irregularity is None and g.irregularity is not None:
            k = p.n_magnets
            irregularity = (np.reshape(g.irregularity_m(self._x, t_s), (k, -1)),
                            np.reshape(g.irregularity_rate_m_s(self._x, t_s), (k, -1)))
        gap = self._frame_gaps_rows(q)
        np.add(p.magnet.nominal_gap_m, gap, gap)
        rate = self._frame_gaps_rows(v) if rates else None
        if irregularity is not None:
            np.subtract(gap, irregularity[0], gap)
            if rate is not None:
                np.subtract(rate, irregularity[1], rate)
        phi = None
        if g.n_states:
            b = self.body_index + 1
            phi = g.shape_matrix(self._x, t_s)
            np.subtract(gap, deflection_m(phi, q[b:].T).T, gap)
            if rate is not None:
                np.subtract(rate, deflection_m(phi, v[b:].T).T, rate)
                if g.speed_m_s:
                    np.subtract(rate, deflection_m(g.shape_rate_matrix(self._x, t_s), q[b:].T).T,
                                rate)
        return gap, rate, phi

    def _rates_rows(self, q: np.ndarray, v: np.ndarray, forces: Any, loads: np.ndarray,
                    t_s: Any, irregularity: Irregularity | None, rates: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(the accelerations (n_dof, M), the gaps, the gap rates (None unless ``rates``)) at
        the rows state (q, v) under the loads (K + 1, M), or (M,): the body's alone (no force
        at the magnets: the same numbers as zeros there, to the sign of a zero). ``forces``
        gives the magnets' Eq. 4 forces from the gaps: a (K, M) array F(i, 1 m) (the current
        held: F(i, delta) = F(i, 1 m) / delta^2 to the last bit, ``magnet.magnet_force_n``'s
        operations) or ("current", i) for ``magnet_force_n`` itself."""
        p, g = self.params, self.guideway
        k, b = p.n_magnets, self.body_index
        gap, rate, phi = self._kinematics_rows(q, v, t_s, irregularity, rates)
        if type(forces) is tuple:
            force = np.asarray(magnet_force_n(forces[1], gap, p.magnet))
        else:
            force = np.multiply(gap, gap)
            np.divide(forces, force, force)
        net = np.subtract(force, p.static_share_n)  # dF, or with loads at the magnets f - dF
        body_load, sign = loads, -1.0
        if loads.ndim > 1:
            np.subtract(loads[:k], net, net)
            body_load, sign = loads[k], 1.0
        spring = np.subtract(q[b], q[0])
        np.multiply(p.air_spring_stiffness_n_m, spring, spring)
        damper = np.subtract(v[b], v[0])
        np.multiply(p.air_spring_damping_n_s_m, damper, damper)
        np.add(spring, damper, spring)
        acc = np.empty(q.shape)
        inertia = p.frame_inertia
        heave = acc[0]  # P^T (f - dF), term by term (the heave column is ones)
        if k > 1:
            np.add(net[0], net[1], heave)
        else:
            np.copyto(heave, net[0])
        for j in range(2, k):
            np.add(heave, net[j], heave)
        if sign > 0:
            np.add(heave, spring, heave)
        else:  # -(dF_0 + dF_1 + ...) + spring, as spring - (...): the same rounding
            np.subtract(spring, heave, heave)
        np.divide(heave, inertia[0], heave)
        for d, column in enumerate(self._columns, start=1):
            moment = np.multiply(column, net)
            row = acc[d]
            np.add(moment[0], moment[1], row)
            for j in range(2, k):
                np.add(row, moment[j], row)
            np.divide(row, sign * inertia[d], row)
        np.subtract(body_load, spring, acc[b])
        np.divide(acc[b], p.body_mass_kg, acc[b])
        if g.n_states:
            acc[b + 1:] = g.modal_acceleration(q[b + 1:].T, v[b + 1:].T, force.T, self._x, t_s,
                                               phi).T
        return acc, gap, rate

    def _coil_rates_rows(self, state: CoilState, voltages: np.ndarray, loads: np.ndarray,
                         t_s: Any, irregularity: Irregularity | None) -> CoilState:
        """(positions', velocities', currents') in rows under the voltage drive."""
        q, v, currents = state
        current = np.maximum(currents, 0.0)
        acc, gap, rate = self._rates_rows(q, v, ("current", current), loads, t_s, irregularity,
                                          True)
        m = self.params.magnet
        assert rate is not None
        di = current_rate_a_s(gap, rate, current, voltages, m.coil_resistance_ohm, m)
        return v, acc, np.asarray(di)

    def gaps_and_rates_rows(self, q: np.ndarray, v: np.ndarray, t_s: Any,
                            irregularity: Irregularity | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
        """``gaps_and_rates`` in rows: (gaps, gap rates), each (K, M)."""
        gap, rate, _ = self._kinematics_rows(q, v, t_s, irregularity, True)
        assert rate is not None
        return gap, rate

    def step_rows(self, state: State, currents_a: np.ndarray, forces_n: Sequence[np.ndarray],
                  t_s: Any, dt_s: float, irregularity: Sequence[Irregularity] | None = None
                  ) -> State:
        """``step`` in rows: ``state`` (n_dof, M) each, the currents (K, M), each load sample
        (K + 1, M) or (M,) (the body's alone: ``_rates_rows``), each irregularity sample
        (r, r') (K, M), ``t_s`` a float or (M,)."""
        coefficient = np.asarray(magnet_force_n(currents_a, 1.0, self.params.magnet))
        return rk4(lambda s, x: (s[1], self._rates_rows(s[0], s[1], coefficient, x[1], x[0],
                                                        x[2])[0]),
                   state, self._samples(forces_n, t_s, dt_s, irregularity), dt_s)

    def coil_step_rows(self, state: State, currents_a: np.ndarray, voltages_v: np.ndarray,
                       forces_n: Sequence[np.ndarray], t_s: Any, dt_s: float,
                       irregularity: Sequence[Irregularity] | None = None
                       ) -> tuple[State, np.ndarray]:
        """``coil_step`` in rows (``step_rows``' layout; the currents (K, M))."""
        q, v, i = rk4(lambda s, x: self._coil_rates_rows(s, voltages_v, x[1], x[0], x[2]),
                      (state[0], state[1], currents_a),
                      self._samples(forces_n, t_s, dt_s, irregularity), dt_s,
                      lambda s: (s[0], s[1], np.maximum(s[2], 0.0)))
        return (q, v), i

    # -- the public methods: a leading batch axis ----------------------------------------
    def _rows(self, state: Sequence[Any], t_s: Any, irregularity: Sequence[Irregularity] | None,
              inputs: Sequence[Any] = (), samples: Sequence[Any] = ()
              ) -> tuple[tuple[int, ...], list, Any, list | None, list, list]:
        """(the batch shape, ``state`` as rows, ``t_s`` a float or (M,), the irregularity
        samples, the ``inputs`` (..., K) and the load ``samples`` (..., K + 1) as rows), all
        broadcast to one batch shape."""
        arrays = [np.asarray(x, dtype=float) for x in (*state, *inputs, *samples)]
        irr = [[np.asarray(x, dtype=float) for x in pair] for pair in irregularity or ()]
        batch = np.broadcast_shapes(np.shape(t_s), *(a.shape[:-1] for a in arrays),
                                    *(a.shape[:-1] for pair in irr for a in pair))

        def rows(a: np.ndarray) -> np.ndarray:
            return np.broadcast_to(a, batch + a.shape[-1:]).reshape(-1, a.shape[-1]).T

        t = t_s if np.ndim(t_s) == 0 else np.broadcast_to(t_s, batch).reshape(-1)
        out = [rows(a) for a in arrays]
        n_state, n_inputs = len(state), len(inputs)
        return (batch, out[:n_state], t,
                None if irregularity is None else [(rows(r), rows(dr)) for r, dr in irr],
                out[n_state:n_state + n_inputs], out[n_state + n_inputs:])

    @staticmethod
    def _unrows(rows: np.ndarray, batch: tuple[int, ...]) -> np.ndarray:
        """Rows (w, M) back to ``batch + (w,)``."""
        return rows.T.reshape(batch + rows.shape[:1])

    def gaps_and_rates(self, state: State, t_s: Any, irregularity: Irregularity | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(``gaps_m``, ``gap_rates_m_s``) at once."""
        batch, (q, v), t, irr, _, _ = self._rows(state, t_s, None if irregularity is None
                                                 else [irregularity])
        gap, rate = self.gaps_and_rates_rows(q, v, t, None if irr is None else irr[0])
        return self._unrows(gap, batch), self._unrows(rate, batch)

    def gaps_m(self, state: State, t_s: Any, irregularity: Irregularity | None = None
               ) -> np.ndarray:
        """delta_j = delta_0 + (P p)_j - w(xi_j, t) - r(xi_j) of each magnet [m]: (..., K)
        for states (..., n_dof); ``irregularity`` (r, r') of each magnet (None: the
        guideway's own)."""
        return self.gaps_and_rates(state, t_s, irregularity)[0]

    def gap_rates_m_s(self, state: State, t_s: Any, irregularity: Irregularity | None = None
                      ) -> np.ndarray:
        """d delta_j / dt [m/s] (with the moving load's term v phi' q of a flexible span)."""
        return self.gaps_and_rates(state, t_s, irregularity)[1]

    def magnet_forces_n(self, state: State, currents_a: Any, t_s: Any,
                        irregularity: Irregularity | None = None) -> np.ndarray:
        """F(i_j, delta_j) of Eq. 4 (``magnet.magnet_force_n``) of each magnet [N]."""
        return np.asarray(magnet_force_n(np.asarray(currents_a, dtype=float),
                                         self.gaps_m(state, t_s, irregularity), self.params.magnet))

    def derivatives(self, state: State, currents_a: Any, forces_n: Loads, t_s: Any,
                    irregularity: Irregularity | None = None) -> State:
        """(positions', velocities') at ``state`` under the coil currents (..., K) and the
        loads ``forces_n`` (..., K + 1: the K magnets' then the body's) at time ``t_s``."""
        batch, (q, v), t, irr, (i,), (loads,) = self._rows(
            state, t_s, None if irregularity is None else [irregularity], [currents_a], [forces_n])
        acc = self._rates_rows(q, v, ("current", i), loads, t, None if irr is None else irr[0])[0]
        return self._unrows(v, batch), self._unrows(acc, batch)

    def coil_derivatives(self, state: CoilState, voltages_v: Any, forces_n: Loads, t_s: Any,
                         irregularity: Irregularity | None = None) -> CoilState:
        """(positions', velocities', currents') with each magnet's coil driven by its voltage
        (..., K) through L(z) (``coil.current_rate_a_s``, Eq. 2; currents held >= 0)."""
        batch, rows, t, irr, (u,), (loads,) = self._rows(
            state, t_s, None if irregularity is None else [irregularity], [voltages_v],
            [forces_n])
        out = self._coil_rates_rows((rows[0], rows[1], rows[2]), u, loads, t,
                                    None if irr is None else irr[0])
        return tuple(self._unrows(x, batch) for x in out)  # type: ignore[return-value]

    def step(self, state: State, currents_a: Any, forces_n: Sequence[Loads], t_s: Any,
             dt_s: float, irregularity: Sequence[Irregularity] | None = None) -> State:
        """``state`` after ``dt_s`` with the currents held, by (len(forces_n) - 1) / 2 RK4
        substeps (``integrate.rk4``), the loads (and ``irregularity``, one (r, r') a sample;
        None: the guideway's own) sampled at t + j dt / (2 n), j = 0..2n."""
        batch, (q, v), t, irr, (i,), loads = self._rows(state, t_s, irregularity, [currents_a],
                                                        list(forces_n))
        q, v = self.step_rows((q, v), i, loads, t, dt_s, irr)
        return self._unrows(q, batch), self._unrows(v, batch)

    def coil_step(self, state: State, currents_a: Any, voltages_v: Any,
                  forces_n: Sequence[Loads], t_s: Any, dt_s: float,
                  irregularity: Sequence[Irregularity] | None = None) -> tuple[State, np.ndarray]:
        """(``state``, the currents) after ``dt_s`` with the coil voltages held (the voltage
        drive: ``coil_derivatives``; samples as ``step``)."""
        batch, (q, v, i), t, irr, (u,), loads = self._rows(
            (*state, currents_a), t_s, irregularity, [voltages_v], list(forces_n))
        (q, v), i = self.coil_step_rows((q, v), i, u, loads, t, dt_s, irr)
        return (self._unrows(q, batch), self._unrows(v, batch)), self._unrows(i, batch)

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
        batch, (v,), _, _, _, _ = self._rows([state[1]], 0.0, None)
        return self._unrows(self._frame_gaps_rows(v), batch)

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
