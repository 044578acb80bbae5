"""The functional core of ``MaglevVehicle-v0``: one step over N vehicles as (N, ...) arrays.

``VehicleCore(options)`` chooses the stages once: the actuator (each magnet's current, or its
coil voltage through L(z)), the guideway and the sensor. ``step(state, actions, samples,
noise)`` advances a ``VehicleState`` by one control period: actuator -> ``dynamics.vehicle``
(RK4) -> finite guard -> each magnet's sensor -> reward and episode-end flags. The single env
runs it with N = 1, the batched env with N, the PettingZoo env through the single env; each
vehicle's row computes the same numbers whatever N (the dynamics sum term by term).

Per magnet, the single magnet's objects: the action maps to the command as ``MaglevEMS-v0``'s
(``envs.backend.ARRAYS.command``), the sensor reads as its sensor (``sensors.noisy_quantized``,
``sensors.difference_rate_m_s``, the backend's delay line), the reward is its reward
(``envs.core.gap_effort_reward``) averaged over the magnets.

``Episodes`` holds what N episodes drew (``draw_episode``: the start offset, the body load's
parameters, the track profile, in that order) and gives each period's samples, at the times of
``envs.samples.load_sample_times_s`` (``MaglevEMS-v0``'s; a load that draws nothing is read from
one ``envs.samples.FixedLoadTable`` shared by the N episodes).

The dynamics run in ``dynamics.vehicle``'s rows layout (one row per coordinate, one column per
vehicle: ``Vehicle.step_rows``); ``VehicleState`` keeps (N, ...) arrays that are transposed views
of those rows (column-major), so the two layouts convert without copies.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from maglev_gym.dynamics.sensors import difference_rate_m_s, noisy_quantized
from maglev_gym.dynamics.track import TrackProfile
from maglev_gym.envs.backend import ARRAYS
from maglev_gym.envs.core import gap_effort_reward
from maglev_gym.envs.samples import FixedLoadTable, draws_nothing, load_sample_times_s
from maglev_gym.envs.spec import OBSERVATION_FIELDS
from maglev_gym.vehicle.options import VehicleOptions

MAGNET_FIELDS: tuple[tuple[str, float, float], ...] = (
    ("gap_error", *OBSERVATION_FIELDS["gap_error"]),
    ("gap_rate", *OBSERVATION_FIELDS["gap_rate"]),
    ("current_error", 40.0, 3.0),
)
"""Each magnet's observation entries: (name, SI per unit, bound): the gap error [mm] and rate
[cm/s] as ``MaglevEMS-v0``'s, and the current's deviation from the balance current in units of
the action scale (40 A)."""


class VehicleState:
    """N vehicles between two periods: ``positions``/``velocities`` (N, n_dof), each magnet's
    ``current_a``, sensor ``reading_m`` and ``observed_rate_m_s`` (N, K), the ``steps`` (N,)
    and the sensor's delay line (() without a delay). Rewritten in place by ``step``."""

    __slots__ = ("positions", "velocities", "current_a", "reading_m", "observed_rate_m_s",
                 "gap_m", "gap_rate_m_s", "steps", "body_load_n", "sensor_line")
    positions: np.ndarray
    velocities: np.ndarray
    current_a: np.ndarray
    reading_m: np.ndarray
    observed_rate_m_s: np.ndarray
    gap_m: np.ndarray
    gap_rate_m_s: np.ndarray
    steps: np.ndarray
    body_load_n: np.ndarray
    sensor_line: Any

    def __init__(self, **values: Any) -> None:
        """The slots by name."""
        for name in self.__slots__:
            setattr(self, name, values[name])


class EpisodeDraw(NamedTuple):
    """What one reset draws from an env's generator, in this order."""

    gap_uniform: float | None
    load_params: dict[str, float]
    profile: TrackProfile | None


class VehicleCore:
    """The stages of validated ``VehicleOptions`` and the rules of the step (module docstring)."""

    def __init__(self, options: VehicleOptions) -> None:
        """Choose the stages of ``options``."""
        self.options = options
        v = options.validated
        self.vehicle = vehicle = v.vehicle
        self.params = p = vehicle.params
        self.magnet = m = p.magnet
        self.n_magnets = k = p.n_magnets
        self.dt_s, self.substeps, self.load, self.track = v.dt_s, v.substeps, v.load, v.track
        self.n_samples = 2 * v.substeps + 1
        self.initial_gap_range_m = v.initial_gap_range_m
        self.reward_gap_scale_m, self.reward_effort_weight = v.reward_gap_scale_m, \
            v.reward_effort_weight
        self.operating_current_a = i_op = p.balance_current_a
        self.coil = v.coil
        if v.coil is None:  # the current command: i_op + 40 A a, in [0, i_max]
            self._command = (i_op, m.action_scale_a, 0.0, m.current_max_a)
        else:  # the coil voltage: R i_op + a V_max, in [-V_max, V_max]
            vmax = v.coil.voltage_max_v
            self._command = (m.coil_resistance_ohm * i_op, vmax, -vmax, vmax)
        g = vehicle.guideway
        self._timed = g.n_states > 0 and g.speed_m_s > 0.0  # (else time enters only the samples)
        self.sensor_options = v.sensor
        self.sensor = None if v.sensor is None else v.sensor.gap_sensor()
        self.delay_steps = 0 if self.sensor is None else self.sensor.delay_steps
        self.noisy = self.sensor is not None and self.sensor.noisy
        self._alpha = 0.0 if v.sensor is None else v.sensor.smoothing(self.dt_s)
        self._scales = np.tile([f[1] for f in MAGNET_FIELDS], k)
        self._bounds = np.tile([f[2] for f in MAGNET_FIELDS], k).astype(np.float32)
        self._obs_columns = (self._scales[:, None], -self._bounds.astype(float)[:, None],
                             self._bounds.astype(float)[:, None])
        self._balanced = vehicle.balanced_state()
        self.half_period_s = self.dt_s / (2 * self.substeps)

    # -- spaces ----------------------------------------------------------------------------
    def observation_space(self) -> spaces.Box:
        """(3 K,) float32: each magnet's gap error, gap rate and current (``MAGNET_FIELDS``)."""
        return spaces.Box(-self._bounds, self._bounds, dtype=np.float32)

    def action_space(self) -> spaces.Box:
        """(K,) float32 in [-1, 1]: each magnet's coil command."""
        return spaces.Box(-1.0, 1.0, (self.n_magnets,), dtype=np.float32)

    # -- episodes --------------------------------------------------------------------------
    def draw_episode(self, rng: np.random.Generator) -> EpisodeDraw:
        """One reset's draws from ``rng`` in the order of ``EpisodeDraw``."""
        lo, hi = self.initial_gap_range_m
        u = rng.random() if hi > lo else None
        load_params = self.load.draw(rng)
        profile = None if self.track is None else self.track.draw(rng)
        return EpisodeDraw(u, load_params, profile)

    def rest_state(self, n: int) -> VehicleState:
        """N vehicles balanced at rest (before the first reset)."""
        k, n_dof = self.n_magnets, self.vehicle.n_dof
        z0 = np.full((n, k), self.magnet.nominal_gap_m)
        line = ARRAYS.delay_line(z0, self.delay_steps) if self.delay_steps else ()
        return VehicleState(positions=np.repeat(self._balanced[0][:, None], n, axis=1).T,
                            velocities=np.zeros((n_dof, n)).T,
                            current_a=np.full((k, n), self.operating_current_a).T,
                            reading_m=z0.copy(), observed_rate_m_s=np.zeros((n, k)),
                            gap_m=z0.copy(), gap_rate_m_s=np.zeros((n, k)),
                            steps=np.zeros(n, dtype=np.int64), body_load_n=np.zeros(n),
                            sensor_line=line)

    def start(self, s: VehicleState, idx: np.ndarray, uniforms: np.ndarray,
              episodes: Episodes) -> None:
        """Begin the episodes of vehicles ``idx`` (written into ``s``): the balanced state with
        the frame's heave offset at quantile ``uniforms`` of ``initial_gap_offset_m`` (NaN:
        the fixed offset), at rest, under the balance current."""
        lo, hi = self.initial_gap_range_m
        offset = np.where(np.isnan(uniforms), lo, lo + (hi - lo) * np.nan_to_num(uniforms))
        balanced = self._balanced[0]
        q = np.repeat(balanced[:, None], len(idx), axis=1)  # rows (n_dof, len(idx))
        q[0] = balanced[0] + offset
        s.positions[idx] = q.T
        s.velocities[idx] = 0.0
        s.current_a[idx] = self.operating_current_a
        s.steps[idx] = 0
        body, irregularity = episodes.first(idx)
        s.body_load_n[idx] = body
        gap_rows, rate_rows = self.vehicle.gaps_and_rates_rows(q, np.zeros_like(q), 0.0,
                                                               irregularity)
        gap, rate = gap_rows.T, rate_rows.T
        s.gap_m[idx], s.gap_rate_m_s[idx] = gap, rate
        s.reading_m[idx], s.observed_rate_m_s[idx] = gap, rate
        if self.delay_steps:
            s.sensor_line = ARRAYS.restart_line(s.sensor_line, idx, gap)

    def rest(self, s: VehicleState, idx: np.ndarray) -> None:
        """Vehicles ``idx`` balanced at rest at step 0 (in new arrays: the last ``info`` keeps
        its values): the batched env steps restarting vehicles with the others from here,
        then ``start``s them."""
        s.positions = s.positions.copy(order="F")
        s.positions[idx] = self._balanced[0]
        s.velocities = s.velocities.copy(order="F")
        s.velocities[idx] = 0.0
        if self.coil is not None:
            s.current_a = s.current_a.copy(order="F")
            s.current_a[idx] = self.operating_current_a
        s.steps = s.steps.copy()
        s.steps[idx] = 0

    # -- the step --------------------------------------------------------------------------
    def step(self, s: VehicleState, actions: np.ndarray, samples: tuple, noise: Any
             ) -> tuple[Any, Any, Any, Any, Any]:
        """One period of every vehicle under ``actions`` (N, K) in [-1, 1] (clipped), the
        ``samples`` of ``Episodes.samples`` and the sensor's standard normals (N, K) (None
        without noise); written into ``s``. Returns (reward (N,), each magnet's reward (N, K),
        touchdown, levitation_lost, current_saturated (N,))."""
        vehicle, dt = self.vehicle, self.dt_s
        # column-major (N, K): the transposed view of rows (K, N), the layout of every (N, K)
        # array of the state (mixed layouts make numpy loop over K in its inner loop)
        actions = np.asfortranarray(actions)
        command, applied = ARRAYS.command(*self._command, actions)
        forces, irregularity = samples
        t = s.steps * dt if self._timed else 0.0
        state = (np.ascontiguousarray(s.positions.T), np.ascontiguousarray(s.velocities.T))
        drive = np.ascontiguousarray(applied.T)  # rows (K, N)
        if self.coil is None:
            q, v = vehicle.step_rows(state, drive, forces, t, dt, irregularity)
            current = applied
        else:
            (q, v), current_rows = vehicle.coil_step_rows(
                state, np.ascontiguousarray(s.current_a.T), drive, forces, t, dt, irregularity)
            current = current_rows.T
        if not math.isfinite(q.sum() + v.sum()):  # (else all are finite)
            bad = ~(np.isfinite(q).all(axis=0) & np.isfinite(v).all(axis=0))
            q[:, bad], v[:, bad] = self._balanced[0][:, None], 0.0
            q[0, bad] = self.magnet.gap_max_m  # (rests past the catcher: ended)
        gap_rows, rate_rows = vehicle.gaps_and_rates_rows(
            q, v, t + dt if self._timed else 0.0, None if irregularity is None else irregularity[-1])
        gap, rate = gap_rows.T, rate_rows.T
        positions, velocities = q.T, v.T
        m = self.magnet
        touchdown, lost = (gap <= m.gap_min_m).any(axis=1), (gap >= m.gap_max_m).any(axis=1)
        if self.sensor is None:
            reading, observed = gap, rate
        else:
            value = gap
            if self.delay_steps:
                s.sensor_line, value = ARRAYS.delayed(s.sensor_line, gap)
            reading = np.asarray(noisy_quantized(value, self.sensor.noise_std if self.noisy
                                                 else 0.0, noise, self.sensor.quantization_step))
            observed = np.asarray(difference_rate_m_s(s.observed_rate_m_s, s.reading_m, reading,
                                                      dt, self._alpha))
        s.positions, s.velocities, s.current_a = positions, velocities, current
        s.gap_m, s.gap_rate_m_s, s.reading_m, s.observed_rate_m_s = gap, rate, reading, observed
        s.steps = s.steps + 1
        s.body_load_n = forces[-1]
        each = gap_effort_reward(gap - m.nominal_gap_m, current, self.operating_current_a,
                                 m.action_scale_a, self.reward_gap_scale_m,
                                 self.reward_effort_weight, ARRAYS.cap1)
        reward = each[:, 0]
        for j in range(1, self.n_magnets):  # the mean over the magnets, term by term
            reward = reward + each[:, j]
        saturated = (command != applied).any(axis=1)
        return reward / self.n_magnets, each, touchdown, lost, saturated

    # -- what a state shows ----------------------------------------------------------------
    def observation(self, s: VehicleState) -> np.ndarray:
        """(N, 3 K) float32: each magnet's (reading - z0, observed rate, current - i_op), SI /
        scale, clipped to the bounds (``MAGNET_FIELDS``)."""
        n, k = s.reading_m.shape
        rows = np.empty((k, 3, n))  # (3 K, N) rows, built from the state's (K, N) rows
        np.subtract(s.reading_m.T, self.magnet.nominal_gap_m, rows[:, 0])
        rows[:, 1] = s.observed_rate_m_s.T
        np.subtract(s.current_a.T, self.operating_current_a, rows[:, 2])
        x = rows.reshape(3 * k, n)
        scales, low, high = self._obs_columns
        np.divide(x, scales, x)
        np.maximum(x, low, out=x)  # (np.clip's result, in fewer calls)
        np.minimum(x, high, out=x)
        out = np.empty((n, 3 * k), dtype=np.float32)
        for j, row in enumerate(x):  # (a column at a time: faster than a transposing cast)
            out[:, j] = row
        return out

    def info(self, s: VehicleState, touchdown: np.ndarray, lost: np.ndarray,
             saturated: np.ndarray) -> dict[str, np.ndarray]:
        """The physical truth (arrays with a leading N)."""
        p, nf = self.params, self.params.n_frame_dofs
        info = {"gap_m": s.gap_m, "gap_rate_m_s": s.gap_rate_m_s, "current_a": s.current_a,
                "measured_gap_m": s.reading_m, "measured_rate_m_s": s.observed_rate_m_s,
                "heave_m": s.positions[:, 0]}
        if nf > 1:
            info["pitch_rad"] = s.positions[:, 1]
        if nf > 2:
            info["roll_rad"] = s.positions[:, 2]
        info.update(body_m=s.positions[:, p.n_frame_dofs], body_load_n=s.body_load_n,
                    time_s=s.steps * self.dt_s, touchdown=touchdown, levitation_lost=lost,
                    current_saturated=saturated)
        return info


class Episodes:
    """What N episodes drew: the body load's parameters and the track profiles, as per-env
    arrays; ``samples`` gives a period's load and irregularity samples (rows), ``first`` those
    at an episode's start."""

    def __init__(self, core: VehicleCore, n: int) -> None:
        """N episodes of ``core`` (filled by ``set``)."""
        self.core = core
        self.n = n
        first = core.draw_episode(np.random.default_rng(0))
        self._table = FixedLoadTable(core.load, first.load_params, core.n_samples, core.dt_s,
                                     1024) if draws_nothing(core.load) else None
        self.load_params = {key: np.full(n, value) for key, value in first.load_params.items()}
        self.profiles: list[TrackProfile] = []
        if first.profile is not None:  # one batched profile per magnet, its start moved by x_j
            base = first.profile
            omega, phase = np.tile(base.omega_rad_m, (n, 1)), np.tile(base.phase_rad, (n, 1))
            self.profiles = [dataclasses.replace(base, omega_rad_m=omega, phase_rad=phase,
                                                 start_position_m=np.full(n, float(x)))
                             for x in core.params.offsets_m[:, 0]]

    def set(self, j: int, draw: EpisodeDraw) -> None:
        """Episode ``j`` is now ``draw``'s."""
        for key, value in draw.load_params.items():
            self.load_params[key][j] = value
        if self.profiles and draw.profile is not None:
            self.profiles[0].omega_rad_m[j] = draw.profile.omega_rad_m
            self.profiles[0].phase_rad[j] = draw.profile.phase_rad

    def samples(self, steps: np.ndarray) -> tuple[list, Any]:
        """(the 2 n + 1 load samples, each the body's load (N,) (no force at the magnets:
        ``Vehicle.step_rows``); the irregularity samples, each (r, r') (K, N), or None) of the
        periods ``steps`` (N,)."""
        core = self.core
        if self._table is not None:
            body = self._table.step(steps, None)
            return list(body), None if not self.profiles else self._irregularity(
                load_sample_times_s(steps, 1, core.n_samples, core.dt_s), None)
        times = load_sample_times_s(steps, 1, core.n_samples, core.dt_s)  # (S, N)
        body = np.array(np.broadcast_to(core.load.force_n(times, self.load_params), times.shape))
        return list(body), None if not self.profiles else self._irregularity(times, None)

    def first(self, idx: np.ndarray) -> tuple[Any, Any]:
        """(the body load, the irregularity (r, r') (K, len(idx)) or None) at the start of the
        episodes ``idx``."""
        times = np.zeros((1, len(idx)))
        if self._table is not None:
            body: Any = self._table.initial_n(idx)
        else:
            params = {k: v[idx] for k, v in self.load_params.items()}
            body = np.broadcast_to(self.core.load.force_n(times, params), times.shape)[0]
        return body, None if not self.profiles else self._irregularity(times, idx)[0]

    def _irregularity(self, times: np.ndarray, idx: np.ndarray | None) -> list:
        """Each magnet's (r, r') at ``times`` (S, len(idx)) of the episodes ``idx`` (None:
        all): S pairs of (K, len(idx)) rows."""
        per_env = times.T
        r, rate = [], []
        for profile in self.profiles:
            if idx is not None:
                profile = dataclasses.replace(profile, omega_rad_m=profile.omega_rad_m[idx],
                                              phase_rad=profile.phase_rad[idx],
                                              start_position_m=profile.start_position_m[idx])
            r.append(profile.offset_m(per_env))
            rate.append(profile.rate_m_s(per_env))
        r_all, rate_all = np.stack(r), np.stack(rate)  # (K, N, S)
        return [(r_all[:, :, j], rate_all[:, :, j]) for j in range(times.shape[0])]
