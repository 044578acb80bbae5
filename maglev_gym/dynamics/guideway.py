"""The guideway under a levitation frame: rigid, or simply supported Euler-Bernoulli spans.

Beam (one span of length L, bending stiffness EI, mass per length mu, N modes):

    q_n'' + 2 zeta w_n q_n' + w_n^2 q_n = sum_j phi_n(x_j) F_j / M_n,
    phi_n(x) = sin(n pi x / L),  w_n = (n pi / L)^2 sqrt(EI / mu),  M_n = mu L / 2,
    w(x, t) = sum_n phi_n(x) q_n(t),

with F_j the attractive force of magnet j (it pulls the guideway down: w is positive downward,
like the gap of Eq. 1) and x_j its position on the span. The vehicle runs over ``n_spans``
identical spans laid end to end as a closed loop, each with its own N modal coordinates: magnet
j sits at xi_j = xi_0 + v t + x_j along the loop (``speed_m_s`` = 0: it stands still), on span
floor(xi_j / L) (mod ``n_spans``). A span the vehicle has left keeps vibrating until it comes
back round: choose ``n_spans`` so that this takes longer than the run.

Irregularity: the design line's own roughness r(xi), a ``track.TrackProfile`` (the German
spectrum of ``track``); each magnet sees it at its own xi_j, so at speed the rear magnet sees
what the front one saw a spacing / v earlier.

Parameters (``BeamParams``, defaults the 24 m span):

* span L = 24 m: the Shanghai line's standard girder, 24 m and 190 t (Xinhua, 6 Sept. 2002:
  "2,550 guideway girders, each weighing 190 tons and 24 meters long"); 12, 18 and 24 m spans
  (``SPANS_M``) are those of J. Vib. Control 2025, doi 10.1177/10775463251377125, where a 24 m
  span deflects up to 2.7 mm;
* mu = 190 t / 24 m = 7917 kg/m (the same source);
* EI = 2.66e10 N m^2: an ASSUMPTION, chosen so that the first bending mode of the 24 m span is
  5.0 Hz, the frequency of such girders (w_1 = (pi / L)^2 sqrt(EI / mu)). Check: a uniform load
  q deflects the span by 5 q L^4 / (384 EI), so the 2.7 mm of the source correspond to
  q = 16.6 kN/m (1.7 t per metre of vehicle), the order of a loaded maglev train;
* zeta = 0.01: the lower limit of the damping ratio for prestressed concrete spans of 20 m and
  more (EN 1991-2, Table 6.6);
* the 12 and 18 m spans keep the same section (EI, mu): an ASSUMPTION (first modes 20.0 and
  8.9 Hz).

Every function takes numpy arrays (or Python floats) of one magnet layout; no env state.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from maglev_gym.common.validate import check_int, check_nonnegative, check_positive
from maglev_gym.dynamics.track import TrackProfile

SPANS_M: tuple[float, ...] = (12.0, 18.0, 24.0)
"""The girder spans of J. Vib. Control 2025 (doi 10.1177/10775463251377125) [m]."""

SHANGHAI_GIRDER_MASS_KG = 190.0e3
"""One 24 m Shanghai guideway girder (Xinhua, 6 Sept. 2002) [kg]."""


@dataclass(frozen=True)
class BeamParams:
    """One simply supported span (module docstring for the sources and assumptions).

    Attributes:
        span_m: span L [m].
        bending_stiffness_n_m2: EI [N m^2] (ASSUMPTION: first mode 5.0 Hz at 24 m).
        mass_per_length_kg_m: mu [kg/m] (190 t / 24 m).
        damping_ratio: modal damping ratio zeta of every mode (EN 1991-2, Table 6.6).
        n_modes: number of bending modes N kept.
    """

    span_m: float = 24.0
    bending_stiffness_n_m2: float = 2.66e10
    mass_per_length_kg_m: float = SHANGHAI_GIRDER_MASS_KG / 24.0
    damping_ratio: float = 0.01
    n_modes: int = 3

    def __post_init__(self) -> None:
        check_positive("BeamParams.span_m", self.span_m, maximum=1e4)
        check_positive("BeamParams.bending_stiffness_n_m2", self.bending_stiffness_n_m2,
                       maximum=1e15)
        check_positive("BeamParams.mass_per_length_kg_m", self.mass_per_length_kg_m,
                       maximum=1e7)
        check_nonnegative("BeamParams.damping_ratio", self.damping_ratio, maximum=1.0)
        check_int("BeamParams.n_modes", self.n_modes, 1, maximum=100)

    @property
    def omega_rad_s(self) -> np.ndarray:
        """w_n = (n pi / L)^2 sqrt(EI / mu) for n = 1..N [rad/s]."""
        n = np.arange(1, self.n_modes + 1)
        return (n * math.pi / self.span_m) ** 2 * math.sqrt(
            self.bending_stiffness_n_m2 / self.mass_per_length_kg_m)

    @property
    def modal_mass_kg(self) -> float:
        """M_n = mu L / 2 (the same for every mode of a uniform simply supported span) [kg]."""
        return 0.5 * self.mass_per_length_kg_m * self.span_m

    def shapes(self, x_m: Any) -> np.ndarray:
        """phi_n(x) = sin(n pi x / L) at the positions ``x_m`` on the span: shape (..., N)."""
        n = np.arange(1, self.n_modes + 1)
        return np.sin(np.asarray(x_m, dtype=float)[..., None] * (n * math.pi / self.span_m))

    def slopes_1_m(self, x_m: Any) -> np.ndarray:
        """d phi_n / dx = (n pi / L) cos(n pi x / L) at ``x_m``: shape (..., N) [1/m]."""
        k = np.arange(1, self.n_modes + 1) * math.pi / self.span_m
        return k * np.cos(np.asarray(x_m, dtype=float)[..., None] * k)

    def static_deflection_m(self, load_n: float, at_m: float, x_m: Any) -> np.ndarray:
        """The modal (N-term) static deflection at ``x_m`` under a point load at ``at_m``:
        sum_n phi_n(at) phi_n(x) F / (M_n w_n^2) [m]."""
        q = self.shapes(at_m) * load_n / (self.modal_mass_kg * self.omega_rad_s**2)
        return self.shapes(x_m) @ q


@dataclass(frozen=True)
class Guideway:
    """The track a vehicle runs on: its spans (``beam``; None: rigid), its motion and its
    irregularity.

    Attributes:
        beam: the span's parameters, or None for a rigid guideway (the default).
        speed_m_s: vehicle speed v (0: standstill).
        start_position_m: xi_0, the frame centre's position along the loop at t = 0 (default
            12 m: midspan of the 24 m span).
        n_spans: identical spans laid end to end as a loop (module docstring).
        irregularity: the design line's roughness r(xi) (``track.TrackProfile``, its own
            start position and speed as drawn: its speed must equal ``speed_m_s``), or None.
    """

    beam: BeamParams | None = None
    speed_m_s: float = 0.0
    start_position_m: float = 12.0
    n_spans: int = 1
    irregularity: TrackProfile | None = None
    _profiles: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _modal: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.beam is not None and not isinstance(self.beam, BeamParams):
            raise ValueError(f"Guideway.beam must be None (rigid) or a BeamParams, got {self.beam!r}")
        check_nonnegative("Guideway.speed_m_s", self.speed_m_s, maximum=1000.0)
        check_nonnegative("Guideway.start_position_m", self.start_position_m, maximum=1e7)
        check_int("Guideway.n_spans", self.n_spans, 1, maximum=10_000)
        if self.irregularity is not None:
            if not isinstance(self.irregularity, TrackProfile):
                raise ValueError("Guideway.irregularity must be None or a track.TrackProfile, "
                                 f"got {self.irregularity!r}")
            if self.irregularity.omega_rad_m.ndim != 1:
                raise ValueError("Guideway.irregularity must be one env's profile (omega of "
                                 f"shape (K,)), got shape {self.irregularity.omega_rad_m.shape}")
            if self.irregularity.speed_m_s != self.speed_m_s:
                raise ValueError(f"Guideway.irregularity runs at {self.irregularity.speed_m_s} "
                                 f"m/s but the guideway at {self.speed_m_s} m/s: they must agree")
        if self.beam is not None:  # (w^2, 2 zeta w) of every span's modes, computed once
            w = np.tile(self.beam.omega_rad_s, self.n_spans)
            object.__setattr__(self, "_modal", (w * w, 2.0 * self.beam.damping_ratio * w))

    @property
    def n_states(self) -> int:
        """Modal coordinates: n_spans x N (0 when rigid)."""
        return 0 if self.beam is None else self.n_spans * self.beam.n_modes

    def positions_m(self, offsets_m: np.ndarray, t_s: Any) -> np.ndarray:
        """xi_j = xi_0 + v t + x_j of the magnets at longitudinal offsets ``offsets_m`` [m]
        (``t_s`` a float, or an array of per-env times: a leading batch shape)."""
        t = t_s if np.ndim(t_s) == 0 else np.asarray(t_s, dtype=float)[..., None]
        return (self.start_position_m + self.speed_m_s * t) + np.asarray(offsets_m, dtype=float)

    def _span_and_local(self, offsets_m: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        assert self.beam is not None
        span = self.beam.span_m
        xi = np.mod(self.positions_m(offsets_m, t_s), self.n_spans * span)
        index = np.minimum(np.floor(xi / span).astype(int), self.n_spans - 1)
        return index, xi - index * span

    def shape_matrix(self, offsets_m: np.ndarray, t_s: Any) -> np.ndarray:
        """Phi (..., K, n_states): w_j = (Phi q)_j, and the modal loads are Phi^T F / M_n (the
        leading shape that of ``t_s``: per-env times give one matrix per env)."""
        return self._placed(offsets_m, t_s, False)

    def shape_rate_matrix(self, offsets_m: np.ndarray, t_s: Any) -> np.ndarray:
        """d Phi / dt (..., K, n_states) = v d phi / dx at the magnets (the moving load's term
        of the deflection rate) [1/s]."""
        return self._placed(offsets_m, t_s, True)

    def _placed(self, offsets_m: np.ndarray, t_s: Any, rate: bool) -> np.ndarray:
        """Magnet j's N mode shapes (or v times their slopes) in the columns of its span."""
        offsets = np.asarray(offsets_m, dtype=float)
        out = np.zeros(np.shape(t_s) + (offsets.size, self.n_states))
        if self.beam is None or (rate and self.speed_m_s == 0.0):
            return out
        index, local = self._span_and_local(offsets, t_s)
        n = self.beam.n_modes
        values = self.speed_m_s * self.beam.slopes_1_m(local) if rate else self.beam.shapes(local)
        np.put_along_axis(out, index[..., None] * n + np.arange(n), values, axis=-1)
        return out

    def modal_acceleration(self, q: np.ndarray, q_rate: np.ndarray, forces_n: np.ndarray,
                           offsets_m: np.ndarray, t_s: Any, phi: np.ndarray | None = None
                           ) -> np.ndarray:
        """q'' = -2 zeta w q' - w^2 q + Phi^T F / M_n under the magnet forces ``forces_n``
        (..., K) at ``offsets_m`` [1/s^2 x m]; ``phi``: ``shape_matrix`` at t, if known."""
        if self.beam is None:
            return np.zeros(np.shape(q))
        w2, c2 = self._modal
        shape = self.shape_matrix(offsets_m, t_s) if phi is None else phi
        load = modal_load_n(shape, np.asarray(forces_n, dtype=float))
        return load / self.beam.modal_mass_kg - c2 * q_rate - w2 * q

    def modal_stiffness(self) -> tuple[np.ndarray, np.ndarray]:
        """(w^2, 2 zeta w), each (n_states,): the diagonal stiffness and damping per unit modal
        mass (empty when rigid)."""
        if self.beam is None:
            return np.zeros(0), np.zeros(0)
        return self._modal

    def static_modes(self, forces_n: np.ndarray, offsets_m: np.ndarray, t_s: float) -> np.ndarray:
        """The modal coordinates of the static deflection under ``forces_n``: q = Phi^T F /
        (M_n w^2)."""
        if self.beam is None:
            return np.zeros(0)
        w2, _ = self.modal_stiffness()
        load = self.shape_matrix(offsets_m, t_s).T @ np.asarray(forces_n, dtype=float)
        return load / (self.beam.modal_mass_kg * w2)

    def modal_energy_j(self, q: np.ndarray, q_rate: np.ndarray) -> float:
        """sum_n M_n (q_n'^2 + w_n^2 q_n^2) / 2: the beam's kinetic plus strain energy [J]."""
        if self.beam is None:
            return 0.0
        w2, _ = self.modal_stiffness()
        return float(0.5 * self.beam.modal_mass_kg * np.sum(q_rate * q_rate + w2 * q * q))

    def irregularity_profiles(self, offsets_m: Sequence[float] | np.ndarray) -> list[TrackProfile]:
        """The irregularity as each magnet sees it: ``irregularity`` with its start moved by
        the magnet's offset (built once per layout)."""
        if self.irregularity is None:
            return []
        key = tuple(float(x) for x in offsets_m)
        if key not in self._profiles:
            base = self.irregularity
            self._profiles[key] = [dataclasses.replace(base, start_position_m=base.start_position_m
                                                       + x) for x in key]
        return self._profiles[key]

    def irregularity_m(self, offsets_m: Sequence[float] | np.ndarray, t_s: float) -> np.ndarray:
        """r(xi_j(t)) at each magnet (downward, like w) [m]; zeros without an irregularity."""
        profiles = self.irregularity_profiles(offsets_m)
        if not profiles:
            return np.zeros(len(offsets_m))
        return np.array([p.offset_m(t_s) for p in profiles])

    def irregularity_rate_m_s(self, offsets_m: Sequence[float] | np.ndarray, t_s: float) -> np.ndarray:
        """d r(xi_j(t)) / dt at each magnet [m/s]."""
        profiles = self.irregularity_profiles(offsets_m)
        if not profiles:
            return np.zeros(len(offsets_m))
        return np.array([p.rate_m_s(t_s) for p in profiles])


def deflection_m(phi: np.ndarray, q: np.ndarray) -> np.ndarray:
    """w_j = sum_s Phi_js q_s: ``phi`` (..., K, S), ``q`` (..., S) -> (..., K), summed term by
    term in a fixed order (so one env in a batch gets the numbers it gets alone)."""
    out = np.zeros(np.broadcast_shapes(phi.shape[:-1], q.shape[:-1] + (1,)))
    for s in range(phi.shape[-1]):
        out = out + phi[..., s] * q[..., None, s]
    return out


def modal_load_n(phi: np.ndarray, forces_n: np.ndarray) -> np.ndarray:
    """sum_j Phi_js F_j: ``phi`` (..., K, S), ``forces_n`` (..., K) -> (..., S), in a fixed
    order (as ``deflection_m``)."""
    out = np.zeros(np.broadcast_shapes(phi.shape[:-2] + phi.shape[-1:],
                                       forces_n.shape[:-1] + (1,)))
    for j in range(phi.shape[-2]):
        out = out + phi[..., j, :] * forces_n[..., j, None]
    return out
