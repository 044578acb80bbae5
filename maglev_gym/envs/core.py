"""The functional core of ``MaglevEMS-v0``: one pure step, written once, over one state.

``Core(options, backend)`` builds from ``EnvOptions`` (which validates itself:
``EnvOptions.validated``) and chooses the realism stages once: the actuator (current, voltage or
current loop), the load the plant feels (load share of a mismatched magnet, the guideway's
inertial force in the gap's frame), and the sensor; a stage that is off is skipped (the
identity). ``Core.step(state, action, forces, track, noise, params) -> (state, reward, flags)``
advances an immutable ``State`` by one control period: actuator -> plant (``dynamics``) ->
finite guard -> mechanical stops -> sensor (its delay line in the state) -> integral, reward
and episode-end flags; ``observation`` and ``info`` read a state. ``StepParams`` holds what the
step reads besides the state: the episode's plant and load share, the reward weights and the
sensor noise (Gymnasium's ``FuncEnv`` model: a pure transition with its params).

The backend (``envs.backend``) is the one thing that differs between the single env (Python
floats), the batched env ((N,) arrays) and ``maglev_gym.jax`` (JAX values, the same ``State``
as a pytree): the elementwise rules, the guards and the array module of the dynamics. The
shells (``single``, ``vector``, ``maglev_gym.jax.env``) own the random draws, the sample
buffers, autoreset and info masks.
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
from maglev_gym.dynamics.sensors import Sensor, difference_rate_m_s, noisy_quantized
from maglev_gym.dynamics.track import TrackProfile, gap_frame_force_n
from maglev_gym.envs.backend import Backend
from maglev_gym.envs.options import INFO_KEYS, RESET_OPTIONS, EnvOptions
from maglev_gym.envs.spec import ControlSpec, ObservationLayout

MAX_INITIAL_SPEED_M_S = 10.0
"""Largest initial gap rate ``reset(options={"velocity_m_s": ...})`` accepts."""


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only in place (``setflags``: cheaper than ``flags.writeable``)."""
    array.setflags(write=False)
    return array


def indices(mask: np.ndarray) -> np.ndarray:
    """The indices of the true entries of a 1-D bool array (``np.flatnonzero`` without its
    Python-level wrapper)."""
    return mask.nonzero()[0]


STATE_FIELDS = ("gap_m", "velocity_m_s", "current_a", "integrator_v", "voltage_v", "reading_m",
                "observed_rate_m_s", "disturbance_n", "integral_m_s", "steps", "track_offset_m",
                "sensor_line", "draws")
"""``State``'s fields in order (its pytree children's order for JAX)."""


class State:
    """The state of one env (floats, or JAX values) or N envs ((N,) arrays) between two control
    periods; a pytree for JAX (``maglev_gym.jax.ops`` registers it).

    ``Core.step``, ``start`` and ``rest`` return the next state: a new object on the JAX backend
    (whose functions are pure), the same object rewritten on the numpy backends, whose shells
    keep no earlier state (no allocation on the reference path); ``replace`` makes a new one.
    Slots: the cheapest field reads and writes in CPython.

    ``gap_m`` / ``velocity_m_s`` are the true gap and gap rate, ``reading_m`` /
    ``observed_rate_m_s`` what the sensor gives (the truth without a sensor); ``sensor_line``
    the sensor's delay line (buffer, head; () without a delay); ``draws`` the episode's draws
    that a functional env keeps in its state (``maglev_gym.jax``: ``JaxDraws``; None for the
    numpy shells, which keep them in their sample buffers and ``StepParams``).
    """

    __slots__ = STATE_FIELDS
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
    sensor_line: Any
    draws: Any

    def __init__(self, gap_m: Any, velocity_m_s: Any, current_a: Any, integrator_v: Any,
                 voltage_v: Any, reading_m: Any, observed_rate_m_s: Any, disturbance_n: Any,
                 integral_m_s: Any, steps: Any, track_offset_m: Any, sensor_line: Any = (),
                 draws: Any = None) -> None:
        """The fields in ``STATE_FIELDS`` order."""
        self.gap_m = gap_m
        self.velocity_m_s = velocity_m_s
        self.current_a = current_a
        self.integrator_v = integrator_v
        self.voltage_v = voltage_v
        self.reading_m = reading_m
        self.observed_rate_m_s = observed_rate_m_s
        self.disturbance_n = disturbance_n
        self.integral_m_s = integral_m_s
        self.steps = steps
        self.track_offset_m = track_offset_m
        self.sensor_line = sensor_line
        self.draws = draws

    def fields(self) -> tuple:
        """The values in ``STATE_FIELDS`` order."""
        return tuple(getattr(self, name) for name in STATE_FIELDS)

    def replace(self, **changes: Any) -> State:
        """A new state: this one with the ``changes`` (field name -> value)."""
        values = {name: getattr(self, name) for name in STATE_FIELDS}
        values.update(changes)
        return State(**values)

    def __repr__(self) -> str:
        return "State(" + ", ".join(f"{n}={getattr(self, n)!r}" for n in STATE_FIELDS) + ")"


_blank = object.__new__


class StepParams:
    """What ``Core.step`` reads besides the state: the episode's plant (the nominal one or the
    mismatched magnet) and the share of the load it feels (None: all of it), the reward's gap
    scale [m] and effort weight, and the sensor's noise std [m]. Never changed once made."""

    __slots__ = ("plant", "load_share", "reward_gap_scale_m", "reward_effort_weight",
                 "sensor_noise_std_m")

    def __init__(self, plant: Plant, load_share: Any, reward_gap_scale_m: Any,
                 reward_effort_weight: Any, sensor_noise_std_m: Any) -> None:
        """The fields in order."""
        self.plant = plant
        self.load_share = load_share
        self.reward_gap_scale_m = reward_gap_scale_m
        self.reward_effort_weight = reward_effort_weight
        self.sensor_noise_std_m = sensor_noise_std_m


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


def gap_effort_reward(gap_error_m: Any, current_a: Any, operating_current_a: Any,
                      action_scale_a: Any, gap_scale_m: Any, effort_weight: Any,
                      cap1: Callable[[Any, Any], tuple[Any, Any]]) -> Any:
    """The reward of one magnet, in [0, 1]: 1 - (1 - w) min(|e| / gap_scale, 1) - w min(((i -
    i_op) / action_scale)^2, 1), with ``cap1`` a backend's (min(x, 1), min(y, 1))."""
    w = effort_weight
    effort = (current_a - operating_current_a) / action_scale_a
    gap_term, effort = cap1(abs(gap_error_m) / gap_scale_m, effort * effort)
    # Written as a weighted sum of two terms in [0, 1], so rounding never leaves [0, 1].
    return (1.0 - w) * (1.0 - gap_term) + w * (1.0 - effort)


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

    def __init__(self, options: EnvOptions, backend: Backend) -> None:
        """Choose the stages of ``options`` (validated by ``EnvOptions`` itself: ``validated``)
        for ``backend`` (``envs.backend.FLOATS``, ``ARRAYS`` or ``maglev_gym.jax.ops.JAX``)."""
        self.options = options
        self.backend = b = backend
        self.batched = backend.batched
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
        c = b.constant  # the step's constants in the backend's form
        self._i_op, self._action_scale = c(spec.operating_current_a), c(spec.action_scale_a)
        self._current_limits = (c(spec.current_min_a), c(spec.current_max_a))
        self._gap_limits = (c(p.gap_min_m), c(p.nominal_gap_m), c(p.gap_max_m))
        self._dt, self._half = c(self.dt_s), c(0.5)
        self._cap1, self._known_finite, self._maybe_at_stops = b.cap1, b.known_finite, \
            b.maybe_at_stops
        self._settle = b.settle
        self._in_place = b.in_place
        self._clip_scaled = b.clip_scaled
        self._as_float, self._as_bool = b.as_float, b.as_bool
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
        # (commanded, applied) coil current [A] for an action: the action clipped to [-1, 1],
        # the command i_op + 40 A a clipped to [current_min_a, current_max_a]; or the coil
        # voltage [V]: u = R i_op + a V_max (a = 0 holds the operating current, a = +-1 reaches
        # the chopper limit), clipped to [-V_max, V_max]
        self.actuate: Callable[[Any], tuple[Any, Any]] = functools.partial(
            b.command, self._i_op, self._action_scale, *self._current_limits)
        if options.actuator == "voltage":
            assert isinstance(plant, CoilPlant)
            vmax = plant.coil.voltage_max_v
            self.actuate = functools.partial(b.command, plant.operating_voltage_v, vmax, -vmax,
                                             vmax)
        # optional stages: None is the identity (skipped, not called: the hot path stays short)
        self.felt_forces: Callable[[StepParams, Sequence, Sequence | None], Sequence] | None = \
            self._felt_forces if self.mismatch is not None or self.track is not None else None
        self.sensor: Sensor | None = None if self.sensor_options is None \
            else self.sensor_options.gap_sensor()
        self._alpha = 0.0 if self.sensor_options is None \
            else self.sensor_options.smoothing(self.dt_s)
        self.delay_steps = 0 if self.sensor is None else self.sensor.delay_steps
        self.noise_std_m: Any = 0.0 if self.sensor is None or not self.sensor.noisy \
            else self.sensor.noise_std
        self.sense = self._sense if self.sensor is not None else None
        self.info_keys = INFO_KEYS + (("coil_voltage_v",) if coil else ()) \
            + (("track_offset_m",) if self.track is not None else ())
        self._extra_info = len(self.info_keys) > len(INFO_KEYS)

    def step_params(self, plant: Plant | None = None, load_share: Any = None) -> StepParams:
        """The options' ``StepParams`` for an episode of ``plant`` (default: the nominal one)
        feeling ``load_share`` of the load (None: all of it)."""
        return StepParams(self.plant if plant is None else plant, load_share,
                          self.reward_gap_scale_m, self.reward_effort_weight, self.noise_std_m)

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

        z0 = full(self.params.nominal_gap_m)
        line = self.backend.delay_line(z0, self.delay_steps) if self.delay_steps else ()
        return State(gap_m=z0, velocity_m_s=full(0.0),
                     current_a=full(self.control_spec.operating_current_a),
                     integrator_v=full(self.integrator0_v), voltage_v=full(self.voltage0_v),
                     reading_m=full(self.params.nominal_gap_m), observed_rate_m_s=full(0.0),
                     disturbance_n=full(0.0), integral_m_s=full(0.0),
                     steps=0 if n is None else np.zeros(n, dtype=np.int64),
                     track_offset_m=full(0.0), sensor_line=line)

    def start(self, s: State, idx: Any, gap_m: Any, velocity_m_s: Any, disturbance_n: Any,
              track_offset_m: Any = 0.0) -> State:
        """``s`` with new episodes begun: all of it (``idx`` None) or the batched envs ``idx``,
        at (gap, velocity) with the operating current, the sensor reading that gap (written into
        ``s`` on the numpy backends, as ``step``)."""
        b = self.backend
        put = b.put
        gap, vel = put(s.gap_m, idx, gap_m), put(s.velocity_m_s, idx, velocity_m_s)
        current = put(s.current_a, idx, self.control_spec.operating_current_a)
        disturbance = put(s.disturbance_n, idx, disturbance_n)
        integral, steps = put(s.integral_m_s, idx, 0.0), put(s.steps, idx, 0)
        integrator, voltage, offset = s.integrator_v, s.voltage_v, s.track_offset_m
        if self._coil:  # (otherwise they keep their rest values)
            integrator = put(integrator, idx, self.integrator0_v)
            voltage = put(voltage, idx, self.voltage0_v)
        if self.track is not None:
            offset = put(offset, idx, track_offset_m)
        line = s.sensor_line
        if self.sensor is None:  # the reading is the truth
            reading, rate = gap, vel
        else:
            reading = put(s.reading_m, idx, gap_m)
            rate = put(s.observed_rate_m_s, idx, velocity_m_s)
            if self.delay_steps:
                line = b.delay_line(gap_m, self.delay_steps) if idx is None \
                    else b.restart_line(line, idx, gap_m)
        new = s if self._in_place else _blank(State)  # (as ``step``)
        new.gap_m, new.velocity_m_s, new.current_a = gap, vel, current
        new.integrator_v, new.voltage_v, new.reading_m = integrator, voltage, reading
        new.observed_rate_m_s, new.disturbance_n, new.integral_m_s = rate, disturbance, integral
        new.steps, new.track_offset_m, new.sensor_line, new.draws = steps, offset, line, s.draws
        return new

    def rest(self, s: State, idx: np.ndarray) -> State:
        """``s`` with the batched envs ``idx`` at rest at z0 under the operating current (the
        batched env steps a sub-env that restarts from there; that step's result is discarded);
        written into ``s`` (the numpy backends' ``in_place``: only the batched env rests)."""
        put = self.backend.put
        s.gap_m = put(s.gap_m, idx, self.params.nominal_gap_m)
        s.velocity_m_s = put(s.velocity_m_s, idx, 0.0)
        if self._coil:
            s.current_a = put(s.current_a, idx, self.control_spec.operating_current_a)
            s.integrator_v = put(s.integrator_v, idx, self.integrator0_v)
        return s

    # -- the step ----------------------------------------------------------------------------
    def step(self, s: State, action: Any, forces_n: Any, track: tuple | None, noise: Any,
             p: StepParams) -> tuple[State, Any, Any, Any, Any]:
        """One control period from ``s``: (the next state, reward, touchdown, levitation_lost,
        current_saturated); the numpy backends write the next state into ``s`` (``State``).

        ``forces_n``: the nominal load at the period's sample times; ``track``: (the guideway's
        acceleration at those times, its offset at the period's end), or None on a flat
        guideway; ``noise``: the sensor's standard-normal draw (None without sensor noise).
        """
        command, applied = self.actuate(action)
        felt = forces_n if self.felt_forces is None \
            else self.felt_forces(p, forces_n, None if track is None else track[0])
        z_min, z0, z_max = self._gap_limits
        out = p.plant.step(s.gap_m, s.velocity_m_s, s.current_a, s.integrator_v, applied, felt)
        if self._settle is not None:
            out = self._settle(out)
        gap, vel, current, integrator, voltage = out
        if not self._known_finite(gap + vel):  # guard: never leak NaN or inf
            gap, vel = self.finite_state(gap, vel)
        touchdown, lost = gap <= z_min, gap >= z_max
        if self._maybe_at_stops(touchdown, lost):  # the mechanical stops (episodes end there)
            gap, vel = self.at_stops(gap, vel, touchdown | lost)
        error = gap - z0
        line = s.sensor_line
        if self.sense is None:  # the reading is the truth (its error: the gap's)
            reading, rate, reading_error = gap, vel, error
        else:
            reading, rate, line = self.sense(s, p, gap, noise)
            reading_error = reading - z0
        integral = s.integral_m_s + self._half * ((s.reading_m - z0) + reading_error) * self._dt
        # (every read of s is done: the numpy backends write the next state into s itself)
        if self._in_place:
            new = s
            if self._coil:
                new.integrator_v, new.voltage_v = integrator, voltage
            if track is not None:
                new.track_offset_m = track[1]
            if self.delay_steps:
                new.sensor_line = line
        else:
            new = _blank(State)
            new.integrator_v, new.voltage_v = (integrator, voltage) if self._coil \
                else (s.integrator_v, s.voltage_v)
            new.track_offset_m = s.track_offset_m if track is None else track[1]
            new.sensor_line, new.draws = line, s.draws
        new.gap_m, new.velocity_m_s, new.current_a = gap, vel, current
        new.reading_m, new.observed_rate_m_s, new.disturbance_n = reading, rate, forces_n[-1]
        new.integral_m_s, new.steps = integral, s.steps + 1
        return new, self.reward(error, current, p), touchdown, lost, command != applied

    def _felt_forces(self, p: StepParams, forces_n: Sequence,
                     track_accel: Sequence | None) -> Sequence:
        """The load the episode's magnet feels: ``load_share f_d`` (mismatch), in the gap's
        frame on a track (``track.gap_frame_force_n``)."""
        if p.load_share is not None:
            forces_n = [p.load_share * f for f in forces_n]
        if track_accel is not None:
            forces_n = gap_frame_force_n(forces_n, track_accel, p.plant.params.mass_kg)
        return forces_n

    def _sense(self, s: State, p: StepParams, gap_m: Any, noise: Any) -> tuple[Any, Any, Any]:
        """(gap reading, observed gap rate, delay line): the sensor's reading of the gap
        ``delay_steps`` periods ago (``sensors.noisy_quantized``) and the low-passed
        difference rate of successive readings (``sensors.difference_rate_m_s``)."""
        assert self.sensor is not None
        line, value = s.sensor_line, gap_m
        if self.delay_steps:
            line, value = self.backend.delayed(line, gap_m)
        reading = noisy_quantized(value, p.sensor_noise_std_m, noise,
                                  self.sensor.quantization_step, self.backend.xp)
        return reading, difference_rate_m_s(s.observed_rate_m_s, s.reading_m, reading,
                                            self.dt_s, self._alpha), line

    def finite_state(self, gap_m: Any, velocity_m_s: Any) -> tuple[Any, Any]:
        """The state with any non-finite entry (a diverged integration) replaced by rest at the
        limit it crossed: the loss-of-levitation gap if the gap ran off above z0, else the
        touch-down gap."""
        p, xp = self.params, self.backend.xp
        ok = xp.isfinite(gap_m) & xp.isfinite(velocity_m_s)
        limit = xp.where(xp.greater(gap_m, p.nominal_gap_m), p.gap_max_m, p.gap_min_m)
        return self.backend.finite_pair(xp.where(ok, gap_m, limit), xp.where(ok, velocity_m_s, 0.0))

    def at_stops(self, gap_m: Any, velocity_m_s: Any, ended: Any) -> tuple[Any, Any]:
        """The gap held at the mechanical stops: at touch-down the magnet's skids rest on the
        rail (gap_min_m), after a loss of levitation it rests on its catcher (gap_max_m), at
        rest (an inelastic contact). Episodes end on reaching a stop; the stops keep a state
        stepped beyond that finite and physical."""
        z_min, _, z_max = self._gap_limits
        xp = self.backend.xp
        gap = xp.minimum(xp.maximum(gap_m, z_min), z_max)
        return self.backend.finite_pair(gap, xp.where(ended, 0.0, velocity_m_s))

    def reward(self, gap_error_m: Any, current_a: Any, p: StepParams) -> Any:
        """1 - (1 - w) min(|e| / gap_scale, 1) - w min(((i - i_op) / 40 A)^2, 1), in [0, 1]
        (``gap_effort_reward``)."""
        return gap_effort_reward(gap_error_m, current_a, self._i_op, self._action_scale,
                                 p.reward_gap_scale_m, p.reward_effort_weight, self._cap1)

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

    def info(self, s: State, p: StepParams, touchdown: Any, lost: Any,
             saturated: Any) -> dict[str, Any]:
        """The physical truth and the sensor's reading: ``info_keys`` in that order."""
        z0, band = self._z0_band
        f, b = self._as_float, self._as_bool
        gap, current, disturbance = s.gap_m, s.current_a, s.disturbance_n
        share = p.load_share
        felt = disturbance if share is None else share * disturbance
        info = {
            "gap_m": f(gap),
            "velocity_m_s": f(s.velocity_m_s),
            "acceleration_m_s2": f(p.plant.acceleration_m_s2(gap, current, felt)),
            "current_a": f(current),
            "disturbance_n": f(disturbance),
            "time_s": f(s.steps * self._dt),
            "gap_constraint_violated": b(abs(gap - z0) > band),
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
