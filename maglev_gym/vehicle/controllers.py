"""Baseline controllers of ``MaglevVehicle-v0`` (current actuator): decentralised PID and LQR per
magnet, and a centralised modal LQR on the frame's heave and pitch (and roll, K = 4).

Each acts on the env's observation (per magnet: gap error [mm], gap rate [cm/s], current; read
back to SI by ``VehicleControlSpec.read``) and returns its action (per magnet ``du / 40 A``, the
current deviation from the balance current i_op). Each is a linear law with an integrator and
conditional-integration anti-windup, written once (``LinearLaw``):

    du = C_e e + C_r e' + C_q q,    q(k+1) = q(k) + T M e(k)

on the K measured gap errors e [m] and rates e' [m/s]; ``integrate_first`` (the PID, as
``agents.pid``) uses q(k+1) in the same step. An integrator step is skipped (held) when a
magnet's command is saturated and the step would drive it further out (``agents.pid``'s rule,
per integrator: ``_held``).

* ``DecentralisedPID``: the seed paper's law and gains per magnet, i = i_op + KP e + KI int e dt
  + KD e' with KP = 7000 A/m, KI = 1000 A/(m s), KD = 800 A s/m (``PAPER_PID_GAINS``, the values
  of ``agents.pid.PIDSettings``; this layer may not import ``agents``, so
  ``tests/test_vehicle_baselines.py`` checks that they and the law agree). The gains were made
  for the Table 1 magnet (Eq. 9 at 20 A: Ki = 273.7 N/A, Kz = 547.4 kN/m, 330 kg). The vehicle's
  magnet (``dynamics.vehicle.WANG_MAGNET``) has Ki = 1319 N/A and Kz = 3.30 MN/m at its balance
  current, 4.8 and 6.0 times more, and in pitch each magnet of the uniform K = 2 frame carries
  m_f / 6 = 155 kg: the derivative gain then acts at KD Ki / (m_f / 6) = 6800 1/s, beyond what a
  1 ms sampled loop tolerates, so the paper's gains are unstable on the vehicle (the sampled
  closed loop's spectral radius is 5.8, ``closed_loop_radius``). ``paper_equivalent_gains`` maps
  them to a magnet and mass share by keeping the paper's closed-loop polynomial per unit mass,
  m s^3 + Ki KD s^2 + (Ki KP - Kz) s + Ki KI (the paper's poles), on the share m_f / K of the
  frame: KP' = (m' / m (Ki KP - Kz) + Kz') / Ki', KD' = m' / m Ki KD / Ki', KI' = m' / m Ki KI /
  Ki' (K = 2: 3966 A/m, 292 A/(m s), 234 A s/m). The rule is maglev-gym's choice (the paper has
  one magnet); it uses the model only, no episodes.
* ``DecentralisedLQR``: per magnet the single magnet's LQR (``agents.lqr``): Eq. 9 of the
  magnet's share (mass m_f / K, Ki and Kz at the balance current), discretised by zero-order
  hold, the gap-error integral appended, Bryson weights of ``agents.lqr.LQRSettings`` (1 mm,
  5 cm/s, 0.1 mm s, 10 A), the gain from the discrete algebraic Riccati equation.
* ``ModalLQR``: centralised. The frame's modal gap errors p = pinv(P) e (heave [m], pitch [rad],
  roll [rad]; P the magnet layout ``VehicleParams.layout``), their rates and integrals. The
  model is ``Vehicle.linearize`` on the rigid guideway restricted to the frame's coordinates
  (the car body held still: the air spring acts on heave as a spring and damper to the body,
  whose slow motion, like the load, enters as a disturbance that the integrals take), the K
  currents its inputs, discretised by ``integrate.zoh``. Bryson weights: the same scales at the
  magnets, each mode's scale the gap scale divided by the largest lever of that mode (heave 1,
  pitch L / 2, roll b / 2) (1 mm -> 0.667 mrad of pitch for L = 3 m), and 10 A per magnet.

The guideway's flexibility and the irregularity are not in the controllers' models.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from scipy.linalg import solve_discrete_are

from maglev_gym.common.validate import check_nonnegative, check_positive
from maglev_gym.dynamics.guideway import Guideway
from maglev_gym.dynamics.integrate import zoh
from maglev_gym.dynamics.magnet import LinearModel
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.vehicle import Vehicle, VehicleParams
from maglev_gym.vehicle.core import MAGNET_FIELDS, VehicleCore


@dataclass(frozen=True)
class PIDGains:
    """A PID's gains on the gap error in metres, output in amperes."""

    kp_a_m: float = 7000.0
    ki_a_m_s: float = 1000.0
    kd_a_s_m: float = 800.0

    def __post_init__(self) -> None:
        for name in ("kp_a_m", "ki_a_m_s", "kd_a_s_m"):
            check_nonnegative(f"PIDGains.{name}", getattr(self, name), maximum=1e9)


PAPER_PID_GAINS = PIDGains()
"""The seed paper's Fig. 3 gains: KP = 7000 A/m, KI = 1000 A/(m s), KD = 800 A s/m."""
PAPER_MODEL = LinearModel.at(MagnetParams(), MagnetParams().nominal_current_a,
                             MagnetParams().nominal_gap_m)
"""The model the paper's gains were made for: Eq. 9 of Table 1 at (20 A, 10 mm), 330 kg."""


@dataclass(frozen=True)
class BrysonScales:
    """The largest acceptable value of each signal, per magnet (Bryson's rule: Q = diag(1 /
    scale^2)); the defaults are ``agents.lqr.LQRSettings``'."""

    gap_scale_m: float = 1.0e-3
    rate_scale_m_s: float = 0.05
    integral_scale_m_s: float = 1.0e-4
    current_scale_a: float = 10.0

    def __post_init__(self) -> None:
        for name in ("gap_scale_m", "rate_scale_m_s", "integral_scale_m_s", "current_scale_a"):
            check_positive(f"BrysonScales.{name}", getattr(self, name), maximum=1e9)


@dataclass(frozen=True)
class VehicleControlSpec:
    """What a controller needs of a ``MaglevVehicle-v0`` with the current actuator: the vehicle,
    the control period, the balance current i_op and the action scale, and the current
    deviations du the action can reach (i_op + 40 A a, a in [-1, 1], within [0, i_max])."""

    vehicle: Vehicle
    dt_s: float
    operating_current_a: float
    action_scale_a: float
    du_min_a: float
    du_max_a: float

    @classmethod
    def of(cls, env: Any) -> VehicleControlSpec:
        """The spec of a ``MaglevVehicle-v0`` (single, wrapped, or its batched env), or of its
        ``VehicleCore``; ``ValueError`` for anything else or the voltage actuator."""
        core = env if isinstance(env, VehicleCore) else getattr(getattr(env, "unwrapped", env),
                                                                "core", None)
        if not isinstance(core, VehicleCore):
            raise ValueError(f"a vehicle controller needs a MaglevVehicle-v0 env, got "
                             f"{type(env).__name__}")
        if core.coil is not None:
            raise ValueError("the vehicle controllers command currents: make the env with "
                             "actuator='current' (got 'voltage')")
        return cls.for_vehicle(core.vehicle, core.dt_s)

    @classmethod
    def for_vehicle(cls, vehicle: Vehicle, dt_s: float = 1e-3) -> VehicleControlSpec:
        """The spec of the current-actuated env of ``vehicle`` (the env's command rules)."""
        m, i_op = vehicle.params.magnet, vehicle.params.balance_current_a
        scale = m.action_scale_a
        return cls(vehicle, check_positive("dt_s", dt_s, maximum=1.0), i_op, scale,
                   max(-scale, -i_op), min(scale, m.current_max_a - i_op))

    @property
    def n_magnets(self) -> int:
        """K."""
        return self.vehicle.params.n_magnets

    def read(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gap errors [m], gap rates [m/s]), each (N, K), of observations (N, 3 K)."""
        k = self.n_magnets
        if obs.ndim != 2 or obs.shape[1] != 3 * k:
            raise ValueError(f"observations must be (N, {3 * k}) for K = {k}, got {obs.shape}")
        x = obs.astype(np.float64).reshape(len(obs), k, 3)
        return x[:, :, 0] * MAGNET_FIELDS[0][1], x[:, :, 1] * MAGNET_FIELDS[1][1]

    def clip(self, du_a: np.ndarray) -> np.ndarray:
        """The current deviations [A] limited to what the action reaches."""
        return np.clip(du_a, self.du_min_a, self.du_max_a)

    def actions(self, du_a: np.ndarray) -> np.ndarray:
        """float32 actions commanding i_op + du (clipped)."""
        return np.clip(self.clip(du_a) / self.action_scale_a, -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class LinearLaw:
    """du = C_e e + C_r e' + C_q q, q(k+1) = q(k) + T M e(k) (module docstring); shapes (K, K),
    (K, K), (K, m), (m, K). ``integrate_first``: the output uses q(k+1) (the PID's form)."""

    c_e: np.ndarray
    c_r: np.ndarray
    c_q: np.ndarray
    m: np.ndarray
    integrate_first: bool = False


class VehicleController:
    """The common interface: ``reset(seed, n_envs)``, ``act(obs, info) -> action``, for one env
    (obs (3 K,) -> action (K,)) or N at once (obs (N, 3 K) -> (N, K)); ``law`` the linear law."""

    name: ClassVar[str] = ""
    law: LinearLaw

    def __init__(self, spec: VehicleControlSpec) -> None:
        self.spec = spec
        self.dt_s = spec.dt_s
        self.law = self.design()
        self.reset()

    def design(self) -> LinearLaw:
        """The controller's linear law (each subclass)."""
        raise NotImplementedError

    @classmethod
    def for_env(cls, env: Any, **settings: Any) -> VehicleController:
        """The controller of ``env`` (``VehicleControlSpec.of``)."""
        return cls(VehicleControlSpec.of(env), **settings)

    def reset(self, seed: int | None = None, n_envs: int = 1) -> None:
        """Start ``n_envs`` episodes: integrators and counters cleared (the laws draw nothing,
        so ``seed`` is unused)."""
        n = int(n_envs)
        if n < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs!r}")
        self.integral = np.zeros((n, self.law.m.shape[0]))
        self.held_steps = np.zeros(n, dtype=np.int64)
        self.saturated_steps = np.zeros(n, dtype=np.int64)

    def act(self, obs: np.ndarray, info: Any = None) -> np.ndarray:
        """The action of each env (module docstring's law), the integrators stepped."""
        obs = np.asarray(obs)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        if len(batch) != len(self.integral):
            raise ValueError(f"{len(batch)} observations for {len(self.integral)} episodes: "
                             f"reset(n_envs={len(batch)}) first")
        if not np.isfinite(batch).all():
            raise ValueError("observations must be finite")
        law, spec = self.law, self.spec
        e, rate = spec.read(batch)
        q = self.integral
        candidate = q + self.dt_s * (e @ law.m.T)
        base = e @ law.c_e.T + rate @ law.c_r.T
        du = base + (candidate if law.integrate_first else q) @ law.c_q.T
        limited = spec.clip(du)
        held = self._held(du, limited, candidate - q)
        if law.integrate_first and held.any():
            du = base + np.where(held, q, candidate) @ law.c_q.T
        self.integral = np.where(held, q, candidate)
        self.held_steps += held.any(axis=1)
        self.saturated_steps += (limited != du).any(axis=1)
        action = spec.actions(du)
        return action[0] if single else action

    def _held(self, du: np.ndarray, limited: np.ndarray, step: np.ndarray) -> np.ndarray:
        """(N, m): integrator i holds if its step moves a saturated magnet's command further
        out: (du_j - lim_j) C_q[j, i] step_i > 0 for some j."""
        out = (du - limited)[:, :, None] * self.law.c_q[None, :, :] * step[:, None, :]
        return (out > 0.0).any(axis=1)


class DecentralisedPID(VehicleController):
    """The paper's PID per magnet (module docstring); ``gains`` default ``PAPER_PID_GAINS``."""

    name = "pid"

    def __init__(self, spec: VehicleControlSpec, gains: PIDGains = PAPER_PID_GAINS) -> None:
        if not isinstance(gains, PIDGains):
            raise ValueError(f"gains must be a PIDGains, got {gains!r}")
        self.gains = gains
        super().__init__(spec)

    def design(self) -> LinearLaw:
        """KP, KD and KI on each magnet's own gap (diagonal), the integral used at once."""
        g, eye = self.gains, np.eye(self.spec.n_magnets)
        return LinearLaw(g.kp_a_m * eye, g.kd_a_s_m * eye, g.ki_a_m_s * eye, eye, True)


def magnet_share_model(params: VehicleParams) -> LinearModel:
    """Eq. 9 of one magnet's share of the frame: mass m_f / K, (Ki, Kz) at the balance current
    and the nominal gap (``magnet.linear_coefficients``)."""
    m = params.magnet
    share = replace(m, mass_kg=params.frame_mass_kg / params.n_magnets)
    return LinearModel.at(share, params.balance_current_a, m.nominal_gap_m)


def paper_equivalent_gains(model: LinearModel, paper: LinearModel = PAPER_MODEL,
                           gains: PIDGains = PAPER_PID_GAINS) -> PIDGains:
    """The gains that give ``model`` (mass m', Ki', Kz') the closed-loop poles ``gains`` give
    ``paper`` (module docstring: the polynomial per unit mass kept)."""
    r = model.mass_kg / paper.mass_kg
    ki, kz = paper.ki_n_a, paper.kz_n_m
    return PIDGains(kp_a_m=(r * (ki * gains.kp_a_m - kz) + model.kz_n_m) / model.ki_n_a,
                    ki_a_m_s=r * ki * gains.ki_a_m_s / model.ki_n_a,
                    kd_a_s_m=r * ki * gains.kd_a_s_m / model.ki_n_a)


def dlqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K of u = -K x minimising sum x'Qx + u'Ru (the discrete algebraic Riccati equation), as
    ``agents.lqr.dlqr_gain``."""
    p = solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def with_integrals(ad: np.ndarray, bd: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the ZOH model with x = (positions p (n), velocities (n)) augmented with the
    integrals q(k+1) = q(k) + T p(k)."""
    n2, k = bd.shape
    n = n2 // 2
    a = np.zeros((n2 + n, n2 + n))
    a[:n2, :n2] = ad
    a[n2:, :n] = dt_s * np.eye(n)
    a[n2:, n2:] = np.eye(n)
    return a, np.vstack([bd, np.zeros((n, k))])


def bryson(scales: list[float]) -> np.ndarray:
    """diag(1 / scale^2)."""
    return np.diag(1.0 / np.square(np.asarray(scales, dtype=float)))


class DecentralisedLQR(VehicleController):
    """The single magnet's LQR on each magnet's share (module docstring)."""

    name = "lqr"

    def __init__(self, spec: VehicleControlSpec, scales: BrysonScales | None = None) -> None:
        self.scales = scales or BrysonScales()
        super().__init__(spec)

    def magnet_gain(self) -> np.ndarray:
        """(1, 3): the one magnet's gain on (e, e', q)."""
        s, model = self.scales, magnet_share_model(self.spec.vehicle.params)
        a1, b1, _, _ = model.continuous()
        a, b = with_integrals(*zoh(a1, b1, self.dt_s), self.dt_s)
        return dlqr_gain(a, b, bryson([s.gap_scale_m, s.rate_scale_m_s, s.integral_scale_m_s]),
                         bryson([s.current_scale_a]))

    def design(self) -> LinearLaw:
        """u_j = -K (e_j, e_j', q_j) on each magnet (diagonal)."""
        k0, k1, k2 = self.magnet_gain()[0]
        eye = np.eye(self.spec.n_magnets)
        return LinearLaw(-k0 * eye, -k1 * eye, -k2 * eye, eye)


class ModalLQR(VehicleController):
    """The centralised LQR on the frame's modal gap errors (module docstring)."""

    name = "modal-lqr"

    def __init__(self, spec: VehicleControlSpec, scales: BrysonScales | None = None) -> None:
        self.scales = scales or BrysonScales()
        super().__init__(spec)

    def modal_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_d, B_d, Q, R): the ZOH frame model with the integrals (``with_integrals``) and its
        Bryson weights."""
        vehicle = self.spec.vehicle.with_guideway(Guideway())
        a, b, _ = vehicle.linearize()
        p, n = vehicle.params, vehicle.n_dof
        nf = p.n_frame_dofs
        rows = np.r_[0:nf, n:n + nf]
        ad, bd = zoh(a[np.ix_(rows, rows)], b[rows], self.dt_s)
        s, gram = self.scales, p.layout.T @ p.layout  # sum_j e_j^2 = p' P'P p
        q = np.zeros((3 * nf, 3 * nf))
        for block, scale in enumerate((s.gap_scale_m, s.rate_scale_m_s, s.integral_scale_m_s)):
            q[block * nf:(block + 1) * nf, block * nf:(block + 1) * nf] = gram / scale**2
        r = bryson([s.current_scale_a] * p.n_magnets)
        return (*with_integrals(ad, bd, self.dt_s), q, r)

    def modal_gain(self) -> np.ndarray:
        """(K, 3 n_f): the gain on (modal errors, their rates, their integrals)."""
        return dlqr_gain(*self.modal_model())

    def design(self) -> LinearLaw:
        """du = -K (p, p', q) with p = pinv(P) e: every magnet's gap in every command."""
        gain, p = self.modal_gain(), self.spec.vehicle.params
        nf = p.n_frame_dofs
        modal = np.linalg.pinv(p.layout)  # (nf, K): the least-squares frame pose of the gaps
        return LinearLaw(-gain[:, :nf] @ modal, -gain[:, nf:2 * nf] @ modal, -gain[:, 2 * nf:],
                         modal)


CONTROLLERS: dict[str, type[VehicleController]] = {
    "pid": DecentralisedPID, "lqr": DecentralisedLQR, "modal-lqr": ModalLQR}
"""The baselines by name."""


def closed_loop(spec: VehicleControlSpec, law: LinearLaw) -> np.ndarray:
    """The one-period map of ``law`` on ``Vehicle.linearize`` of ``spec.vehicle`` (the full
    model: frame, body, guideway modes at standstill), sampled by zero-order hold, the gaps and
    rates measured exactly, no saturation: state (positions, velocities, integrals)."""
    vehicle, dt = spec.vehicle, spec.dt_s
    a, b, _ = vehicle.linearize()
    ad, bd = zoh(a, b, dt)
    n, d = vehicle.n_dof, vehicle.gap_matrix()
    nq = law.m.shape[0]
    c_e = law.c_e + (dt * law.c_q @ law.m if law.integrate_first else 0.0)
    feedback = np.hstack([c_e @ d, law.c_r @ d, law.c_q])  # du of (x, q)
    out = np.zeros((2 * n + nq, 2 * n + nq))
    out[:2 * n, :2 * n] = ad
    out[:2 * n] += bd @ feedback
    out[2 * n:, :n] = dt * law.m @ d
    out[2 * n:, 2 * n:] = np.eye(nq)
    return out


def closed_loop_radius(spec: VehicleControlSpec, law: LinearLaw) -> float:
    """The largest eigenvalue modulus of ``closed_loop`` (< 1: the sampled loop is stable)."""
    return float(np.abs(np.linalg.eigvals(closed_loop(spec, law))).max())
