"""What the single env and the batched env share: validated options and the per-step rules.

``EnvSetup.build`` validates the constructor options of ``MaglevEMS-v0`` once, for
``MaglevEMSEnv`` and ``MaglevEMSVectorEnv`` alike. Its step rules (action -> coil current,
reward, observation, info) are written with plain arithmetic plus a ``minimum`` / ``maximum``
pair, so they take Python floats with the builtins ``min`` / ``max`` (the single env's fast path)
and numpy arrays with ``np.minimum`` / ``np.maximum`` (the batched env), giving the same numbers.

The realism options (``actuator``, ``sensor``, ``mismatch``, ``track``; all off by default) add
the rules ``actuator_command``, ``advance``, ``gap_and_rate`` and ``sense``, and the per-episode
draws ``draw_realism`` / ``episode_plant``; with none of them on, both envs run their unchanged
default step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from maglev_gym.dynamics.coil import CoilParams, CoilPlant, CurrentLoop
from maglev_gym.dynamics.loads import Load, make_load
from maglev_gym.dynamics.mismatch import Mismatch, apply
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.plants import LinearPlant, NonlinearPlant, make_plant
from maglev_gym.dynamics.sensors import Sensor, SensorOptions, difference_rate_m_s
from maglev_gym.dynamics.track import (
    TrackIrregularity,
    TrackProfile,
    linear_equivalent_force_n,
    nonlinear_track_step,
)
from maglev_gym.envs.spec import ControlSpec, ObservationLayout

CONTROL_PERIOD_S = 0.001
"""The paper's control period T (Table 2)."""

MAX_EPISODE_STEPS = 10_000
"""The registered time limit of ``MaglevEMS-v0`` (10 s at 1 kHz)."""

RESET_OPTIONS = ("gap_m", "velocity_m_s")
"""Keys ``reset(options=...)`` accepts besides the batched env's ``reset_mask``."""

INFO_KEYS = ("gap_m", "velocity_m_s", "acceleration_m_s2", "current_a", "disturbance_n", "time_s",
             "gap_constraint_violated", "current_saturated", "touchdown", "levitation_lost")
"""The keys of ``info`` on every reset and step (arrays of shape (N,) in the batched env)."""

ACTUATORS = ("current", "voltage", "voltage_loop")
"""``actuator=``: the action commands the coil current (the paper's assumption), the coil
voltage, or the current through an inner current loop of finite bandwidth."""

MinMax = Callable[[Any, Any], Any]
Plant = LinearPlant | NonlinearPlant | CoilPlant


def _option_object(name: str, cls: type, value) -> Any:
    """A dataclass option given as a dict (unknown keys: a ValueError naming the allowed ones)."""
    if value is None or isinstance(value, cls):
        return value
    allowed = [f.name for f in dataclasses.fields(cls)]
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be None or a dict with keys from {allowed}, got {value!r}")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {name} key(s) {unknown}; allowed: {allowed}")
    try:
        return cls(**value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: {exc}") from None


def check_range(name: str, value) -> tuple[float, float]:
    """A half-width ``w`` (-> (-w, w)) or an explicit ``(low, high)``, both finite."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ValueError(f"{name} must be a number or (low, high), got {value!r}")
        lo, hi = (float(v) for v in value)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        if value < 0:
            raise ValueError(f"{name} half-width must be >= 0, got {value!r}")
        lo, hi = -float(value), float(value)
    else:
        raise ValueError(f"{name} must be a number or (low, high), got {value!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"{name} needs finite low <= high, got {value!r}")
    return lo, hi


def check_render_mode(render_mode: str | None, allowed: list[str]) -> None:
    """ValueError unless ``render_mode`` is None or one of ``allowed``."""
    if render_mode is not None and render_mode not in allowed:
        raise ValueError(f"render_mode must be None or one of {allowed}, got {render_mode!r}")


def check_positive(name: str, value) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def load_sample_times_s(first_step, n_periods: int, n_samples: int, dt_s: float,
                        first_sample: int = 0) -> np.ndarray:
    """Times [s] at which the integrator needs the load over ``n_periods`` control periods.

    Period k needs ``n_samples`` evenly spaced times ``(k + s / (n_samples - 1)) dt``; neighbours
    share their boundary, so periods ``first_step ...`` give ``n_periods (n_samples - 1) + 1``
    times (from index ``first_sample`` on). ``first_step`` is an int, or an (N,) integer array
    giving an (n_times, N) array, one column per env. Both envs use this, so their times agree
    to the last bit whatever the chunking.
    """
    per = n_samples - 1
    j = np.arange(first_sample, n_periods * per + 1)
    if np.ndim(first_step):
        j = j[:, None]
    return (first_step + j // per + (j % per) / per) * dt_s


@dataclass(frozen=True)
class EnvSetup:
    """The validated options of ``MaglevEMS-v0`` and the rules every step follows."""

    params: MagnetParams
    dt_s: float
    plant: LinearPlant | NonlinearPlant
    load: Load
    observe_disturbance: bool
    observe_integral: bool
    initial_gap_range_m: tuple[float, float]
    reward_gap_scale_m: float
    reward_effort_weight: float
    control_spec: ControlSpec
    actuator: str = "current"
    sensor: SensorOptions | None = None
    mismatch: Mismatch | None = None
    track: TrackIrregularity | None = None
    _inv_scales: tuple[float, ...] = field(init=False, repr=False)
    _bounds: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        layout = self.control_spec.observation  # plain floats for the hot path
        object.__setattr__(self, "_inv_scales", tuple(1.0 / s for s in layout.scales))
        object.__setattr__(self, "_bounds", tuple(float(b) for b in layout.bounds))

    @property
    def realistic(self) -> bool:
        """True if a realism option is on (then the envs take their option-aware step)."""
        return (self.actuator != "current" or self.sensor is not None
                or self.mismatch is not None or self.track is not None)

    @property
    def info_keys(self) -> tuple[str, ...]:
        """``INFO_KEYS`` plus the options' keys: ``coil_voltage_v`` (voltage actuators: the
        mean applied coil voltage over the period), ``measured_gap_m`` (``sensor``: the reading
        the observation shows), ``track_offset_m`` (``track``: the guideway offset w)."""
        extra = (("coil_voltage_v",) if self.actuator != "current" else ()) \
            + (("measured_gap_m",) if self.sensor is not None else ()) \
            + (("track_offset_m",) if self.track is not None else ())
        return INFO_KEYS + extra

    @classmethod
    def build(
        cls,
        plant: str = "nonlinear",
        load: str | Load = "steady",
        load_kwargs: dict[str, Any] | None = None,
        observe_disturbance: bool = False,
        observe_integral: bool = False,
        params: MagnetParams | dict | None = None,
        dt_s: float = CONTROL_PERIOD_S,
        substeps: int = 2,
        initial_gap_offset_m: float | tuple[float, float] = 0.0005,
        reward_gap_scale_m: float = 0.002,
        reward_effort_weight: float = 0.1,
        actuator: str = "current",
        current_loop_bandwidth_hz: float = 200.0,
        voltage_max_v: float = 440.0,
        sensor: dict | SensorOptions | None = None,
        mismatch: dict | Mismatch | None = None,
        track: dict | TrackIrregularity | None = None,
    ) -> EnvSetup:
        """Validate the env options (see ``MaglevEMSEnv``); a clear ValueError for bad ones."""
        if not isinstance(params, MagnetParams):
            if params is not None and not isinstance(params, dict):
                raise ValueError(f"params must be a MagnetParams or a dict, got {params!r}")
            params = MagnetParams.from_overrides(params)
        dt_s = check_positive("dt_s", dt_s)
        if not isinstance(actuator, str) or actuator not in ACTUATORS:
            raise ValueError(f"actuator must be one of {list(ACTUATORS)}, got {actuator!r}")
        bandwidth = check_positive("current_loop_bandwidth_hz", current_loop_bandwidth_hz)
        coil = CoilParams(check_positive("voltage_max_v", voltage_max_v))
        sensor_obj = None if sensor is None else SensorOptions.from_dict(sensor)
        mismatch_obj = _option_object("mismatch", Mismatch, mismatch)
        if mismatch_obj is not None and mismatch_obj.is_identity:
            mismatch_obj = None  # no mismatch: the default path, bit for bit
        track_obj = _option_object("track", TrackIrregularity, track)
        if actuator == "current":
            plant_obj = make_plant(plant, params, dt_s, substeps)
        else:
            loop = CurrentLoop(bandwidth) if actuator == "voltage_loop" else None
            plant_obj = make_plant(plant, params, dt_s, substeps, coil, loop, nominal=params)
        if load_kwargs is not None and not isinstance(load_kwargs, dict):
            raise ValueError(f"load_kwargs must be a dict, got {load_kwargs!r}")
        load_obj = make_load(load, **(load_kwargs or {}))
        down, up = load_obj.max_abs_force_n()
        cap_down, cap_up = plant_obj.load_capacity_n()
        if down > cap_down or up > cap_up:
            raise ValueError(
                f"load {load_obj!r} reaches {down:.0f} N down / {up:.0f} N up, but the "
                f"{plant_obj.name} magnet holds at most {cap_down:.0f} N down / {cap_up:.0f} N "
                f"up at {params.nominal_gap_m} m with currents in [0, {params.current_max_a}] A")
        for flag_name, flag in (("observe_disturbance", observe_disturbance),
                                ("observe_integral", observe_integral)):
            if not isinstance(flag, bool):
                raise ValueError(f"{flag_name} must be True or False, got {flag!r}")
        lo, hi = check_range("initial_gap_offset_m", initial_gap_offset_m)
        z0 = params.nominal_gap_m
        if not (params.gap_min_m < z0 + lo and z0 + hi < params.gap_max_m):
            raise ValueError("initial_gap_offset_m must keep the gap inside the mechanical limits")
        reward_gap_scale_m = check_positive("reward_gap_scale_m", reward_gap_scale_m)
        w = reward_effort_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 <= w <= 1:
            raise ValueError(f"reward_effort_weight must be in [0, 1], got {reward_effort_weight!r}")
        spec = ControlSpec(
            dt_s=dt_s, model=plant_obj.model,
            operating_current_a=plant_obj.operating_current_a,
            action_scale_a=params.action_scale_a, current_max_a=params.current_max_a,
            reference_gap_m=z0, gap_band_m=params.gap_band_m,
            gap_min_m=params.gap_min_m, gap_max_m=params.gap_max_m,
            observation=ObservationLayout.build(observe_disturbance, observe_integral))
        return cls(params, dt_s, plant_obj, load_obj, observe_disturbance, observe_integral,
                   (lo, hi), reward_gap_scale_m, float(reward_effort_weight), spec,
                   actuator, sensor_obj, mismatch_obj, track_obj)

    # -- spaces ------------------------------------------------------------------------------
    def observation_space(self) -> spaces.Box:
        bounds = self.control_spec.observation.bounds
        return spaces.Box(-bounds, bounds, dtype=np.float32)

    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    # -- reset -------------------------------------------------------------------------------
    def draw_initial_gap_m(self, rng: np.random.Generator) -> float:
        """The episode's initial gap, from one uniform draw of ``rng`` (none if it is fixed)."""
        lo, hi = self.initial_gap_range_m
        return self.initial_gap_m(rng.random()) if hi > lo else self.params.nominal_gap_m + lo

    def initial_gap_m(self, uniform):
        """z0 plus the offset at quantile ``uniform`` in [0, 1) of ``initial_gap_offset_m``:
        ``lo + (hi - lo) u`` is what ``rng.uniform(lo, hi)`` computes from ``u = rng.random()``.
        Floats or arrays (the batched env draws its sub-envs' ``u`` ahead, in blocks)."""
        lo, hi = self.initial_gap_range_m
        return self.params.nominal_gap_m + (lo + (hi - lo) * uniform)

    def initial_state(self, gap_m: float, options: dict | None) -> tuple[float, float]:
        """(gap_m, velocity_m_s) at reset: the drawn gap at rest unless ``options`` set them."""
        if not options:
            return gap_m, 0.0
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTIONS)}")
        p = self.params
        gap = float(options.get("gap_m", gap_m))
        if not p.gap_min_m < gap < p.gap_max_m:
            raise ValueError(f"options['gap_m'] must lie in ({p.gap_min_m}, {p.gap_max_m})")
        vel = float(options.get("velocity_m_s", 0.0))
        if not math.isfinite(vel):
            raise ValueError("options['velocity_m_s'] must be finite")
        return gap, vel

    def finite_state(self, gap_m, velocity_m_s):
        """The state with any non-finite entry (a diverged integration) replaced by rest at the
        limit it crossed: the loss-of-levitation gap if the gap ran off above z0, else the
        touch-down gap. Floats or arrays in, arrays out (only called when something diverged)."""
        p = self.params
        ok = np.isfinite(gap_m) & np.isfinite(velocity_m_s)
        limit = np.where(np.greater(gap_m, p.nominal_gap_m), p.gap_max_m, p.gap_min_m)
        return np.where(ok, gap_m, limit), np.where(ok, velocity_m_s, 0.0)

    # -- step rules: arrays with np.minimum/np.maximum passed in; one Python float with none
    # passed (then conditional expressions, the single env's fast path; same numbers) -------
    def coil_current_a(self, action, minimum: MinMax | None = None,
                       maximum: MinMax | None = None):
        """(commanded, applied) coil current [A] for a normalized action: the action is clipped
        to [-1, 1], the command i_op + 40 A a to [current_min_a, current_max_a]."""
        spec = self.control_spec
        lo, hi = spec.current_min_a, spec.current_max_a
        if minimum is None:  # one Python float: conditional expressions, no calls
            a = -1.0 if action < -1.0 else (1.0 if action > 1.0 else action)
            command = spec.operating_current_a + a * spec.action_scale_a
            return command, (lo if command < lo else (hi if command > hi else command))
        a = minimum(maximum(action, -1.0), 1.0)
        command = spec.operating_current_a + a * spec.action_scale_a
        return command, minimum(maximum(command, lo), hi)

    def reward(self, gap_error_m, current_a, minimum: MinMax | None = None):
        """1 - (1 - w) min(|e| / gap_scale, 1) - w min(((i - i_op) / 40 A)^2, 1), in [0, 1]."""
        spec = self.control_spec
        w = self.reward_effort_weight
        gap_term = abs(gap_error_m) / self.reward_gap_scale_m
        effort = (current_a - spec.operating_current_a) / spec.action_scale_a
        effort = effort * effort
        if minimum is None:  # Python floats
            gap_term = gap_term if gap_term < 1.0 else 1.0
            effort = effort if effort < 1.0 else 1.0
        else:
            gap_term, effort = minimum(gap_term, 1.0), minimum(effort, 1.0)
        # Written as a weighted sum of two terms in [0, 1], so rounding never leaves [0, 1].
        return (1.0 - w) * (1.0 - gap_term) + w * (1.0 - effort)

    def observation_values(self, gap_m, velocity_m_s, disturbance_n, integral_m_s,
                           minimum: MinMax | None = None, maximum: MinMax | None = None) -> list:
        """The observation entries in layout order: SI value / scale, clipped to the bound."""
        values = [gap_m - self.params.nominal_gap_m, velocity_m_s]
        if self.observe_disturbance:
            values.append(disturbance_n)
        if self.observe_integral:
            values.append(integral_m_s)
        if minimum is None:  # Python floats
            out = []
            for v, inv, b in zip(values, self._inv_scales, self._bounds):
                x = v * inv
                out.append(-b if x < -b else (b if x > b else x))
            return out
        return [minimum(maximum(v * inv, -b), b)
                for v, inv, b in zip(values, self._inv_scales, self._bounds)]

    def info(self, gap_m, velocity_m_s, current_a, disturbance_n, steps, touchdown, lost,
             saturated) -> dict[str, Any]:
        """The physical truth: ``INFO_KEYS`` in that order."""
        p = self.params
        return {
            "gap_m": gap_m,
            "velocity_m_s": velocity_m_s,
            "acceleration_m_s2": self.plant.acceleration_m_s2(gap_m, current_a, disturbance_n),
            "current_a": current_a,
            "disturbance_n": disturbance_n,
            "time_s": steps * self.dt_s,
            "gap_constraint_violated": abs(gap_m - p.nominal_gap_m) > p.gap_band_m,
            "current_saturated": saturated,
            "touchdown": touchdown,
            "levitation_lost": lost,
        }


    # -- realism options (shared by both envs; floats or (N,) arrays) ------------------------
    def draw_realism(self, rng: np.random.Generator
                     ) -> tuple[dict[str, float] | None, TrackProfile | None]:
        """An episode's mismatch factors and track profile, drawn from ``rng`` after the
        initial gap and the load (in this order; fixed values draw nothing)."""
        factors = None if self.mismatch is None else self.mismatch.draw(rng)
        profile = None if self.track is None else self.track.draw(rng)
        return factors, profile

    def episode_plant(self, factors: dict[str, float] | None) -> Plant:
        """The plant of an episode: the nominal one, or the mismatched magnet of ``factors``
        (scalar factors; the batched env stacks these, or passes ``BatchParams``)."""
        if factors is None:
            return self.plant
        return dataclasses.replace(self.plant, params=apply(self.params, factors))

    def make_sensor(self) -> Sensor | None:
        return None if self.sensor is None else self.sensor.gap_sensor()

    def actuator_command(self, action, minimum: MinMax | None = None,
                         maximum: MinMax | None = None):
        """(commanded, applied) actuator input for a normalized action.

        ``"current"`` and ``"voltage_loop"``: the current command of ``coil_current_a`` [A]
        (through the inner loop for the latter). ``"voltage"``: the coil voltage
        ``u = R i_op + a V_max`` [V] (a in [-1, 1], so a = 0 holds the operating current and
        a = +-1 reaches the chopper limit), clipped to [-V_max, V_max].
        """
        if self.actuator != "voltage":
            return self.coil_current_a(action, minimum, maximum)
        vmax = self.plant.coil.voltage_max_v
        if minimum is None:  # one Python float
            a = -1.0 if action < -1.0 else (1.0 if action > 1.0 else action)
            command = self.plant.operating_voltage_v + a * vmax
            return command, (-vmax if command < -vmax else (vmax if command > vmax else command))
        a = minimum(maximum(action, -1.0), 1.0)
        command = self.plant.operating_voltage_v + a * vmax
        return command, minimum(maximum(command, -vmax), vmax)

    def advance(self, plant: Plant, position_m, velocity_m_s, current_a, integrator_v, applied,
                forces_n, track_m, track_rate_m_s, load_share):
        """One control period under the options: (position_m, velocity_m_s, current_a,
        integrator_v, voltage_v). The position is the magnet's below the guideway's design line
        (the gap itself on a flat guideway, ``track_m`` None); the plant feels
        ``load_share * f_d`` (None: f_d). Without a coil the current is ``applied`` and the
        voltage None."""
        if load_share is not None:
            forces_n = [load_share * f for f in forces_n]
        if isinstance(plant, CoilPlant):
            return plant.step(position_m, velocity_m_s, current_a, integrator_v, applied,
                              forces_n, track_m, track_rate_m_s)
        if track_m is None:
            y, v = plant.step(position_m, velocity_m_s, applied, forces_n)
        elif isinstance(plant, LinearPlant):
            y, v = plant.step(position_m, velocity_m_s, applied,
                              linear_equivalent_force_n(forces_n, track_m, plant.model.kz_n_m))
        else:
            y, v = nonlinear_track_step(position_m, velocity_m_s, applied, forces_n, track_m,
                                        self.dt_s, plant.params)
        return y, v, applied, integrator_v, None

    def gap_and_rate(self, position_m, velocity_m_s, track_m, track_rate_m_s):
        """(gap, gap rate) at the end of the period: position and velocity relative to the
        guideway (its last sample), with a diverged state replaced as ``finite_state`` does."""
        if track_m is None:
            gap, rate = position_m, velocity_m_s
        else:
            gap, rate = position_m - track_m[-1], velocity_m_s - track_rate_m_s[-1]
        if not math.isfinite(np.add.reduce(np.atleast_1d(gap + rate))):
            gap, rate = self.finite_state(gap, rate)
            if np.ndim(gap) == 0:
                gap, rate = float(gap), float(rate)
        return gap, rate

    def sense(self, sensor: Sensor | None, gap_m, gap_rate_m_s, previous_reading_m,
              previous_rate_m_s, standard_normal):
        """(gap reading, observed gap rate): the truth without a sensor; else the sensor's
        reading (noise from ``standard_normal``) and the low-passed difference rate."""
        if sensor is None:
            return gap_m, gap_rate_m_s
        reading = sensor.read(gap_m, standard_normal)
        return reading, difference_rate_m_s(previous_rate_m_s, previous_reading_m, reading,
                                            self.dt_s, self.sensor.smoothing(self.dt_s))

    def realism_info(self, info: dict[str, Any], acceleration_m_s2, voltage_v, reading_m,
                     track_m) -> dict:
        """A step's info under the options: the episode plant's acceleration (under the load it
        feels) replaces the nominal one, and the options' keys (``info_keys``) are added."""
        info["acceleration_m_s2"] = acceleration_m_s2
        if self.actuator != "current":
            info["coil_voltage_v"] = voltage_v
        if self.sensor is not None:
            info["measured_gap_m"] = reading_m
        if self.track is not None:
            info["track_offset_m"] = track_m
        return info
