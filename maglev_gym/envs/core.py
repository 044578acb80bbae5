"""The functional core of ``MaglevEMS-v0``: one step, written once, over an explicit state.

``Core(options, batched)`` builds from ``EnvOptions`` (which validates itself:
``EnvOptions.validated``) and chooses the realism stages once: the actuator (current, voltage or
current loop), the load the plant feels (load share of a mismatched magnet, the guideway's
inertial force in the gap's frame), and the sensor; a stage
that is off is skipped (the identity). ``Core.step`` advances a ``State`` by one control period:
actuator -> plant (``dynamics``) -> finite guard -> mechanical stops -> sensor -> integral,
reward and episode-end flags;
``observation`` and ``info`` read a state. The state's entries are Python floats for the single
env and (N,) arrays for the batched env; the only difference is the elementwise ``Ops`` the core
is built with (conditional expressions for floats, ``np.minimum``/``np.maximum`` for arrays,
the same numbers). The shells (``single``, ``vector``) own the random generators and episode
draws, the sample buffers, autoreset and info masks. ``maglev_gym.jax`` builds the same core
with JAX ops (branch-free guards: ``finite`` always false, ``either`` always true, so the
guards always apply, and they are the identity on a finite state inside the stops) and runs
this very ``step`` on a ``State`` of JAX values inside its pure functions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from maglev_gym.common.validate import (
    check_keys,
    is_number,
)
from maglev_gym.dynamics.coil import CoilPlant
from maglev_gym.dynamics.mismatch import BatchParams, apply
from maglev_gym.dynamics.plants import LinearPlant, Plant, with_params
from maglev_gym.dynamics.sensors import Sensor, difference_rate_m_s
from maglev_gym.dynamics.track import TrackProfile, gap_frame_force_n
from maglev_gym.envs.options import INFO_KEYS, RESET_OPTIONS, EnvOptions
from maglev_gym.envs.spec import ControlSpec, ObservationLayout

MAX_INITIAL_SPEED_M_S = 10.0
"""Largest initial gap rate ``reset(options={"velocity_m_s": ...})`` accepts."""


_count = np.count_nonzero
_dot = np.dot
_add, _mul, _min, _max = np.add, np.multiply, np.minimum, np.maximum
_ONE, _MINUS_ONE = np.array(1.0), np.array(-1.0)
"""(0-d arrays: cheaper operands for a ufunc than Python floats, the same numbers)"""


def all_finite(x: np.ndarray) -> bool:
    """True if every entry of the 1-D float array ``x`` is finite: one dot product in the common
    case (a NaN or an infinity makes ``x . x`` non-finite; only an overflow to inf, from entries
    beyond 1e154, needs the exact check). Cheaper than a numpy reduction for small arrays."""
    return math.isfinite(_dot(x, x)) or bool(np.isfinite(x).all())


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only in place (``setflags``: cheaper than ``flags.writeable``)."""
    array.setflags(write=False)
    return array


def indices(mask: np.ndarray) -> np.ndarray:
    """The indices of the true entries of a 1-D bool array (``np.flatnonzero`` without its
    Python-level wrapper)."""
    return mask.nonzero()[0]


@functools.lru_cache(maxsize=64)
def _scaling_columns(scaling: tuple, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(1 / scale, -bound, bound) of an observation layout's ``scaling`` as (k, n) arrays."""
    inv, bound = (np.repeat(np.array(column, dtype=np.float64)[:, None], n, axis=1)
                  for column in zip(*scaling))
    return inv, -bound, bound


class FloatOps:
    """Elementwise rules on Python floats (conditional expressions: no calls into numpy)."""

    @staticmethod
    def cap1(x: Any, y: Any) -> tuple[Any, Any]:
        """(min(x, 1), min(y, 1))."""
        return (x if x < 1.0 else 1.0), (y if y < 1.0 else 1.0)

    finite = staticmethod(math.isfinite)

    @staticmethod
    def either(a: bool, b: bool) -> bool:
        """``a or b``."""
        return a or b

    # info values: numpy scalars of stable dtypes (the type itself and a bound C method: the
    # cheapest conversions on numpy 2)
    as_float = np.float64  # x -> np.float64(x), -0.0 kept
    as_bool = (np.False_, np.True_).__getitem__

    @staticmethod
    def command(action: Any, center: Any, scale: Any, lo: Any, hi: Any) -> tuple[Any, Any]:
        """(center + clip(action, -1, 1) scale, that clipped to [lo, hi])."""
        a = -1.0 if action < -1.0 else (1.0 if action > 1.0 else action)
        c = center + a * scale
        return c, (lo if c < lo else (hi if c > hi else c))

    @staticmethod
    def clip_scaled(values: list, scaling: tuple) -> list:
        """``[clip(v * inv, -b, b)]`` for ``(inv, b)`` in ``scaling``."""
        out = []
        for v, (inv, b) in zip(values, scaling):
            x = v * inv
            out.append(-b if x < -b else (b if x > b else x))
        return out

    @staticmethod
    def put(old: Any, idx: Any, new: Any) -> Any:
        """One env: the new value."""
        return new

    @staticmethod
    def constant(x: float) -> float:
        """The form of the core's constants: Python floats."""
        return x


class ArrayOps:
    """The same rules on (N,) arrays (``np.minimum(np.maximum(...))``: the same numbers), as
    direct ufunc calls on 0-d array constants (the cheapest operands)."""

    @staticmethod
    def cap1(x: Any, y: Any) -> tuple[Any, Any]:
        """(min(x, 1), min(y, 1)) elementwise."""
        return _min(x, _ONE), _min(y, _ONE)

    @staticmethod
    def constant(x: float) -> np.ndarray:
        """The form of the core's constants: 0-d float64 arrays."""
        return np.array(x, dtype=np.float64)

    @staticmethod
    def as_float(x: np.ndarray) -> np.ndarray:
        """Arrays are already float64 (bool for flags): unchanged."""
        return x

    as_bool = as_float

    @staticmethod
    def command(action: Any, center: Any, scale: Any, lo: Any, hi: Any) -> tuple[Any, Any]:
        """(center + clip(action, -1, 1) scale, that clipped to [lo, hi]) elementwise."""
        c = _add(center, _mul(_min(_max(action, _MINUS_ONE), _ONE), scale))
        return c, _min(_max(c, lo), hi)

    @staticmethod
    def either(a: np.ndarray, b: np.ndarray) -> bool:
        """True if any entry of ``a`` or ``b`` is (``count_nonzero``: no reduction machinery)."""
        return bool(_count(a)) or bool(_count(b))

    finite = staticmethod(all_finite)

    @staticmethod
    def clip_scaled(values: list, scaling: tuple) -> np.ndarray:
        """``[clip(v * inv, -b, b)]`` for ``(inv, b)`` in ``scaling``, as the rows of one (k, N)
        array: the same operations, three ufunc calls for all rows."""
        x = np.array(values)
        inv, low, high = _scaling_columns(scaling, x.shape[1])
        _mul(x, inv, x)  # in place (a full-width operand: broadcasting a column is slower)
        _max(x, low, out=x)
        return _min(x, high, out=x)

    @staticmethod
    def put(old: np.ndarray, idx: np.ndarray, new: Any) -> np.ndarray:
        """``old`` with entries ``idx`` set to ``new``; in place unless ``old`` is read-only
        (handed out in an ``info``), then in a copy."""
        if not old.flags.writeable:  # (as ``read_only`` leaves an array handed out)
            old = old.copy()
        old[idx] = new
        return old


class State:
    """The state of one env (floats) or N envs ((N,) arrays) between two control periods.

    ``gap_m`` / ``velocity_m_s`` are the true gap and gap rate, ``reading_m`` /
    ``observed_rate_m_s`` what the sensor gives (the truth without a sensor); ``plant`` and
    ``load_share`` are the episode's (mismatched) magnet and the share of the load it feels
    (None: all of it).
    """

    gap_m: Any
    velocity_m_s: Any
    current_a: Any
    integrator_v: Any
    voltage_v: Any
    reading_m: Any
    observed_rate_m_s: Any
    disturbance_n: Any
    integral_m_s: Any
    steps: Any
    track_offset_m: Any
    plant: Plant
    load_share: Any
    sensor_line: Any  # the JAX backend's sensor delay line (buffer, head); None elsewhere
    __slots__ = tuple(__annotations__)

    def __init__(self, **values: Any) -> None:
        for name in self.__slots__:
            setattr(self, name, values.get(name) if name == "sensor_line" else values[name])


_FAST_DTYPES = frozenset({np.dtype(np.float32), np.dtype(np.float64)})


def action_value(action: Any) -> float:
    """The one entry of a (1,) numeric action as a float; ``ValueError`` for any other shape or
    type (a bare number, a string, a bool, a (1, 1) array, ...) and for a non-finite value."""
    if type(action) is np.ndarray and action.ndim == 1 and len(action) == 1 \
            and action.dtype in _FAST_DTYPES:
        a = action.item()  # the common case, checked cheaply
    else:
        a = float(checked_actions(action, (1,))[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {a}")
    return a


def checked_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a float64 array of ``shape``; ``ValueError`` (naming what is allowed) for
    another shape, for non-numeric values (strings, bools, None, dicts) and for ragged input."""
    allowed = f"a float array of shape {shape} (the action space's)"
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError):
        raise ValueError(f"action must be {allowed}, got {actions!r}") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"action must be {allowed}, got {type(actions).__name__} "
                         f"{actions!r}"[:200])
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {arr.shape}")
    return arr.astype(np.float64, copy=False)


class EpisodeDraw(NamedTuple):
    """What one reset draws from an env's generator, in this order: the initial-gap uniform
    (None when the offset is fixed), the load's parameters, the mismatch factors and the track
    profile (None when off)."""

    gap_uniform: float | None
    load_params: dict[str, float]
    factors: dict[str, float] | None
    profile: TrackProfile | None


class Core:
    """The stages an env's validated options choose and the rules of its step (module docstring)."""

    xp: Any = np
    """The array module of the guards (``jax.numpy`` in ``maglev_gym.jax``)."""

    def __init__(self, options: EnvOptions, batched: bool, ops: Any = None) -> None:
        """Choose the stages of ``options`` (validated by ``EnvOptions`` itself: ``validated``)
        (``ops``: the elementwise rules, by default ``ArrayOps`` if ``batched`` else ``FloatOps``)."""
        self.options = options
        self.batched = batched
        self.ops = ops = ops or (ArrayOps if batched else FloatOps)
        valid = options.validated
        self.params = p = valid.params
        self.dt_s = valid.dt_s
        self.plant = plant = valid.plant
        self.load = valid.load
        observe_disturbance, observe_integral = valid.observe_disturbance, valid.observe_integral
        self.initial_gap_range_m = valid.initial_gap_range_m
        self.reward_gap_scale_m = valid.reward_gap_scale_m
        self.reward_effort_weight = valid.reward_effort_weight
        self.actuator = options.actuator
        self.sensor_options = valid.sensor
        self.mismatch = valid.mismatch
        self.track = valid.track
        self.control_spec = ControlSpec(
            dt_s=self.dt_s, model=plant.model, operating_current_a=plant.operating_current_a,
            action_scale_a=p.action_scale_a, current_max_a=p.current_max_a,
            reference_gap_m=p.nominal_gap_m, gap_band_m=p.gap_band_m,
            gap_min_m=p.gap_min_m, gap_max_m=p.gap_max_m,
            observation=ObservationLayout.build(observe_disturbance, observe_integral))
        spec = self.control_spec
        # the step's constants in the ops' form (ops without ``constant``, maglev_gym.jax's,
        # keep Python floats: JAX's weak types)
        c = getattr(ops, "constant", FloatOps.constant)
        self._i_op, self._action_scale = c(spec.operating_current_a), c(spec.action_scale_a)
        self._current_limits = (c(spec.current_min_a), c(spec.current_max_a))
        self._gap_limits = (c(p.gap_min_m), c(p.nominal_gap_m), c(p.gap_max_m))
        self._dt, self._half = c(self.dt_s), c(0.5)
        self._cap1, self._finite, self._either = ops.cap1, ops.finite, ops.either
        self._command = ops.command
        self._clip_scaled = ops.clip_scaled
        self._as_float, self._as_bool = ops.as_float, ops.as_bool
        self._z0_band = (c(p.nominal_gap_m), c(p.gap_band_m))
        layout = spec.observation
        self._scaling = tuple((1.0 / float(s), float(b))
                              for s, b in zip(layout.scales, layout.bounds))
        self._observe = (observe_disturbance, observe_integral)
        self.n_force_samples = plant.n_force_samples
        # the stages, chosen once
        self._coil = coil = isinstance(plant, CoilPlant)
        self.integrator0_v = self.voltage0_v = 0.0
        if isinstance(plant, CoilPlant):
            self.integrator0_v = float(plant.initial_integrator_v(plant.operating_current_a))
            self.voltage0_v = plant.operating_voltage_v
        self.actuate = self._voltage_command if options.actuator == "voltage" \
            else self._current_command
        # optional stages: None is the identity (skipped, not called: the hot path stays short)
        self.felt_forces: Callable[[State, Sequence, Sequence | None], Sequence] | None = \
            self._felt_forces if self.mismatch is not None or self.track is not None else None
        self.sensor: Sensor | None = None if self.sensor_options is None \
            else self.sensor_options.gap_sensor()
        self._alpha = 0.0 if self.sensor_options is None \
            else self.sensor_options.smoothing(self.dt_s)
        self.sense = self._sense if self.sensor is not None else None
        self.info_keys = INFO_KEYS + (("coil_voltage_v",) if coil else ()) \
            + (("track_offset_m",) if self.track is not None else ())
        self._extra_info = len(self.info_keys) > len(INFO_KEYS)

    @property
    def realistic(self) -> bool:
        """True if a realism option (actuator, sensor, mismatch, track) is on."""
        return (self.actuator != "current" or self.sensor is not None
                or self.mismatch is not None or self.track is not None)

    # -- spaces ------------------------------------------------------------------------------
    def observation_space(self) -> spaces.Box:
        """The single env's observation space (float32, finite bounds)."""
        bounds = self.control_spec.observation.bounds
        return spaces.Box(-bounds, bounds, dtype=np.float32)

    @staticmethod
    def action_space() -> spaces.Box:
        """The single env's action space: the normalized command in [-1, 1]."""
        return spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    # -- episodes ----------------------------------------------------------------------------
    def draw_episode(self, rng: np.random.Generator) -> EpisodeDraw:
        """One reset's draws from ``rng`` in the fixed order of ``EpisodeDraw``."""
        lo, hi = self.initial_gap_range_m
        u = rng.random() if hi > lo else None
        load_params = self.load.draw(rng)
        factors = None if self.mismatch is None else self.mismatch.draw(rng)
        profile = None if self.track is None else self.track.draw(rng)
        return EpisodeDraw(u, load_params, factors, profile)

    def initial_gap_m(self, uniform: Any) -> Any:
        """z0 plus the offset at quantile ``uniform`` in [0, 1) of ``initial_gap_offset_m``
        (``lo + (hi - lo) u`` is what ``rng.uniform(lo, hi)`` computes from ``u = rng.random()``);
        None: the fixed offset. Floats or arrays."""
        lo, hi = self.initial_gap_range_m
        if uniform is None:
            return self.params.nominal_gap_m + lo
        return self.params.nominal_gap_m + (lo + (hi - lo) * uniform)

    def initial_state(self, gap_m: float, options: dict | None) -> tuple[float, float]:
        """(gap_m, velocity_m_s) at reset: the drawn gap at rest unless ``options`` set them."""
        if not options:
            return gap_m, 0.0
        if not isinstance(options, dict):
            raise ValueError(f"reset options must be None or a dict with keys from "
                             f"{list(RESET_OPTIONS)}, got {options!r}")
        check_keys("reset option", options, list(RESET_OPTIONS))
        p = self.params
        gap, vel = options.get("gap_m", gap_m), options.get("velocity_m_s", 0.0)
        if not is_number(gap) or not p.gap_min_m < gap < p.gap_max_m:
            raise ValueError(f"options['gap_m'] must be a number in ({p.gap_min_m}, "
                             f"{p.gap_max_m}) m, got {gap!r}")
        if not is_number(vel) or not abs(vel) <= MAX_INITIAL_SPEED_M_S:
            raise ValueError(f"options['velocity_m_s'] must be a number in "
                             f"[-{MAX_INITIAL_SPEED_M_S}, {MAX_INITIAL_SPEED_M_S}] m/s, got {vel!r}")
        return float(gap), float(vel)

    def episode_plant(self, factors: dict[str, Any] | None, plants: list | None = None) -> Plant:
        """The plant of an episode: the nominal one, or the mismatched magnet of ``factors``.

        Floats for one env. For the batched env, ``factors`` holds (N,) arrays and ``plants``
        the per-env linear plants (a linear plant's coefficients come from its own matrix
        exponential, so they are stacked; the other plants read ``BatchParams``)."""
        if factors is None:
            return self.plant
        if plants is not None:
            return LinearPlant.stacked(plants)
        if self.batched:
            return with_params(self.plant, BatchParams.build(self.params, factors))
        return with_params(self.plant, apply(self.params, factors))

    def rest_state(self, n: int | None = None) -> State:
        """Every env at rest at z0 under the operating current (before the first reset)."""
        def full(value: float) -> Any:
            return value if n is None else np.full(n, value)

        state = State(gap_m=full(self.params.nominal_gap_m), velocity_m_s=full(0.0),
                      current_a=full(self.control_spec.operating_current_a),
                      integrator_v=full(self.integrator0_v), voltage_v=full(self.voltage0_v),
                      reading_m=full(self.params.nominal_gap_m), observed_rate_m_s=full(0.0),
                      disturbance_n=full(0.0), integral_m_s=full(0.0),
                      steps=0 if n is None else np.zeros(n, dtype=np.int64),
                      track_offset_m=full(0.0), plant=self.plant, load_share=None)
        if self.sensor is not None:
            self.sensor.reset(state.reading_m if n is None else state.reading_m.copy())
        return state

    def start(self, s: State, idx: Any, gap_m: Any, velocity_m_s: Any, disturbance_n: Any,
              track_offset_m: Any = 0.0) -> None:
        """Begin new episodes in ``s``: all of it (``idx`` None) or the batched envs ``idx``,
        at (gap, velocity) with the operating current, the sensor reading that gap."""
        put = self.ops.put
        s.gap_m = put(s.gap_m, idx, gap_m)
        s.velocity_m_s = put(s.velocity_m_s, idx, velocity_m_s)
        s.current_a = put(s.current_a, idx, self.control_spec.operating_current_a)
        s.disturbance_n = put(s.disturbance_n, idx, disturbance_n)
        s.integral_m_s = put(s.integral_m_s, idx, 0.0)
        s.steps = put(s.steps, idx, 0)
        if self._coil:  # (otherwise they keep their rest values)
            s.integrator_v = put(s.integrator_v, idx, self.integrator0_v)
            s.voltage_v = put(s.voltage_v, idx, self.voltage0_v)
        if self.track is not None:
            s.track_offset_m = put(s.track_offset_m, idx, track_offset_m)
        if self.sensor is None:  # the reading is the truth
            s.reading_m, s.observed_rate_m_s = s.gap_m, s.velocity_m_s
            return
        s.reading_m = put(s.reading_m, idx, gap_m)
        s.observed_rate_m_s = put(s.observed_rate_m_s, idx, velocity_m_s)
        if idx is None:  # one env (the batched env always starts sub-envs by index)
            self.sensor.reset(gap_m)
        else:
            self.sensor.reset_at(idx, gap_m)

    def rest(self, s: State, idx: np.ndarray) -> None:
        """Put the batched envs ``idx`` at rest at z0 under the operating current (the batched
        env steps a sub-env that restarts from there; that step's result is discarded)."""
        put = self.ops.put
        s.gap_m = put(s.gap_m, idx, self.params.nominal_gap_m)
        s.velocity_m_s = put(s.velocity_m_s, idx, 0.0)
        if self._coil:
            s.current_a = put(s.current_a, idx, self.control_spec.operating_current_a)
            s.integrator_v = put(s.integrator_v, idx, self.integrator0_v)

    # -- the step ----------------------------------------------------------------------------
    def step(self, s: State, action: Any, forces_n: Any, track: tuple | None,
             noise: Any) -> tuple[Any, Any, Any, Any]:
        """Advance ``s`` in place by one control period.

        ``forces_n``: the nominal load at the period's sample times; ``track``: (the guideway's
        acceleration at those times, its offset at the period's end), or None on a flat
        guideway; ``noise``: the sensor's standard-normal draw (None without sensor noise).
        Returns (reward, touchdown, levitation_lost, current_saturated).
        """
        command, applied = self.actuate(action)
        felt = forces_n if self.felt_forces is None \
            else self.felt_forces(s, forces_n, None if track is None else track[0])
        z_min, z0, z_max = self._gap_limits
        gap, vel, current, integrator, voltage = s.plant.step(
            s.gap_m, s.velocity_m_s, s.current_a, s.integrator_v, applied, felt)
        if not self._finite(gap + vel):  # guard: never leak NaN or inf
            gap, vel = self.finite_state(gap, vel)
        touchdown, lost = gap <= z_min, gap >= z_max
        if self._either(touchdown, lost):  # the mechanical stops (episodes end there)
            gap, vel = self.at_stops(gap, vel, touchdown | lost)
        error = gap - z0
        if self.sense is None:  # the reading is the truth (its error: the gap's)
            reading, rate, reading_error = gap, vel, error
        else:
            reading, rate = self.sense(s, gap, vel, noise)
            reading_error = reading - z0
        s.integral_m_s = s.integral_m_s + self._half * ((s.reading_m - z0) + reading_error) \
            * self._dt
        s.gap_m, s.velocity_m_s, s.current_a = gap, vel, current
        if self._coil:
            s.integrator_v, s.voltage_v = integrator, voltage
        s.reading_m, s.observed_rate_m_s = reading, rate
        s.disturbance_n = forces_n[-1]
        s.steps = s.steps + 1
        if track is not None:
            s.track_offset_m = track[1]
        return self.reward(error, current), touchdown, lost, command != applied

    def _current_command(self, action: Any) -> tuple[Any, Any]:
        """(commanded, applied) coil current [A]: the action clipped to [-1, 1], the command
        i_op + 40 A a clipped to [current_min_a, current_max_a]."""
        lo, hi = self._current_limits
        return self._command(action, self._i_op, self._action_scale, lo, hi)

    def _voltage_command(self, action: Any) -> tuple[Any, Any]:
        """(commanded, applied) coil voltage [V]: ``u = R i_op + a V_max`` (a = 0 holds the
        operating current, a = +-1 reaches the chopper limit), clipped to [-V_max, V_max]."""
        plant = self.plant
        assert isinstance(plant, CoilPlant)
        vmax = plant.coil.voltage_max_v
        return self._command(action, plant.operating_voltage_v, vmax, -vmax, vmax)

    def _felt_forces(self, s: State, forces_n: Sequence, track_accel: Sequence | None) -> Sequence:
        """The load the episode's magnet feels: ``load_share f_d`` (mismatch), in the gap's
        frame on a track (``track.gap_frame_force_n``)."""
        if s.load_share is not None:
            forces_n = [s.load_share * f for f in forces_n]
        if track_accel is not None:
            forces_n = gap_frame_force_n(forces_n, track_accel, s.plant.params.mass_kg)
        return forces_n

    def _sense(self, s: State, gap_m: Any, rate_m_s: Any, noise: Any) -> tuple[Any, Any]:
        """(gap reading, observed gap rate): the sensor's reading and the low-passed
        difference rate of successive readings (``sensors.difference_rate_m_s``)."""
        assert self.sensor is not None
        reading = self.sensor.read(gap_m, noise)
        return reading, difference_rate_m_s(s.observed_rate_m_s, s.reading_m, reading,
                                            self.dt_s, self._alpha)

    def finite_state(self, gap_m: Any, velocity_m_s: Any) -> tuple[Any, Any]:
        """The state with any non-finite entry (a diverged integration) replaced by rest at the
        limit it crossed: the loss-of-levitation gap if the gap ran off above z0, else the
        touch-down gap."""
        p, xp = self.params, self.xp
        ok = xp.isfinite(gap_m) & xp.isfinite(velocity_m_s)
        limit = xp.where(xp.greater(gap_m, p.nominal_gap_m), p.gap_max_m, p.gap_min_m)
        gap, vel = xp.where(ok, gap_m, limit), xp.where(ok, velocity_m_s, 0.0)
        return (gap, vel) if self.batched else (float(gap), float(vel))

    def at_stops(self, gap_m: Any, velocity_m_s: Any, ended: Any) -> tuple[Any, Any]:
        """The gap held at the mechanical stops: at touch-down the magnet's skids rest on the
        rail (gap_min_m), after a loss of levitation it rests on its catcher (gap_max_m), at
        rest (an inelastic contact). Episodes end on reaching a stop; the stops keep a state
        stepped beyond that finite and physical."""
        z_min, _, z_max = self._gap_limits
        xp = self.xp
        gap = xp.minimum(xp.maximum(gap_m, z_min), z_max)
        vel = xp.where(ended, 0.0, velocity_m_s)
        return (gap, vel) if self.batched else (float(gap), float(vel))

    def reward(self, gap_error_m: Any, current_a: Any) -> Any:
        """1 - (1 - w) min(|e| / gap_scale, 1) - w min(((i - i_op) / 40 A)^2, 1), in [0, 1]."""
        w = self.reward_effort_weight
        effort = (current_a - self._i_op) / self._action_scale
        gap_term, effort = self._cap1(abs(gap_error_m) / self.reward_gap_scale_m, effort * effort)
        # Written as a weighted sum of two terms in [0, 1], so rounding never leaves [0, 1].
        return (1.0 - w) * (1.0 - gap_term) + w * (1.0 - effort)

    # -- what a state shows ------------------------------------------------------------------
    def observation(self, s: State) -> Any:
        """The observation entries in layout order: the sensor's gap error and rate (the truth
        without a sensor), then the optional load and integral; SI value / scale, clipped (the
        ops' ``clip_scaled``: a list of floats, or the rows of one (k, N) array)."""
        values = [s.reading_m - self.params.nominal_gap_m, s.observed_rate_m_s]
        if self._observe[0]:
            values.append(s.disturbance_n)
        if self._observe[1]:
            values.append(s.integral_m_s)
        return self._clip_scaled(values, self._scaling)

    def info(self, s: State, touchdown: Any, lost: Any, saturated: Any) -> dict[str, Any]:
        """The physical truth and the sensor's reading: ``info_keys`` in that order."""
        z0, band = self._z0_band
        f, b = self._as_float, self._as_bool
        felt = s.disturbance_n if s.load_share is None else s.load_share * s.disturbance_n
        info = {
            "gap_m": f(s.gap_m),
            "velocity_m_s": f(s.velocity_m_s),
            "acceleration_m_s2": f(s.plant.acceleration_m_s2(s.gap_m, s.current_a, felt)),
            "current_a": f(s.current_a),
            "disturbance_n": f(s.disturbance_n),
            "time_s": f(s.steps * self._dt),
            "gap_constraint_violated": b(abs(s.gap_m - z0) > band),
            "current_saturated": b(saturated),
            "touchdown": b(touchdown),
            "levitation_lost": b(lost),
            "measured_gap_m": f(s.reading_m),
            "measured_rate_m_s": f(s.observed_rate_m_s),
        }
        if self._extra_info:
            if self.actuator != "current":
                info["coil_voltage_v"] = f(s.voltage_v)
            if self.track is not None:
                info["track_offset_m"] = f(s.track_offset_m)
        return info
