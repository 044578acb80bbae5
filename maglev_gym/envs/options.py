"""The constructor options of ``MaglevEMS-v0``, listed once for the single env, the batched env
and the scenarios (``EnvOptions``, which validates itself into ``ValidOptions``), and the env's
fixed constants."""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, Literal, NamedTuple, get_args

from maglev_gym.common.validate import (
    check_bool,
    check_int,
    check_positive,
    check_range,
    check_string_keys,
    is_number,
    option_object,
)
from maglev_gym.dynamics.coil import CoilParams, CurrentLoop
from maglev_gym.dynamics.loads import Load, make_load
from maglev_gym.dynamics.mismatch import Mismatch, apply
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.plants import Plant, PlantName, make_plant, with_params
from maglev_gym.dynamics.sensors import SensorOptions
from maglev_gym.dynamics.track import TrackIrregularity

CONTROL_PERIOD_S = 0.001
"""The paper's control period T (Table 2)."""

MAX_EPISODE_STEPS = 10_000
"""The registered time limit of ``MaglevEMS-v0`` (10 s at 1 kHz)."""

MAX_SUBSTEPS = 100
"""The most RK4 substeps per control period (``substeps``): a bound on the work per step."""

DT_LIMITS_S = (1e-5, 0.1)
"""Allowed control periods ``dt_s``: 10 us to 100 ms (the paper's is 1 ms, Table 2)."""

RESET_OPTIONS = ("gap_m", "velocity_m_s")
"""Keys ``reset(options=...)`` accepts besides the batched env's ``reset_mask``."""

INFO_KEYS = ("gap_m", "velocity_m_s", "acceleration_m_s2", "current_a", "disturbance_n", "time_s",
             "gap_constraint_violated", "current_saturated", "touchdown", "levitation_lost",
             "measured_gap_m", "measured_rate_m_s")
"""The keys of ``info`` on every reset and step (arrays of shape (N,) in the batched env):
the physical truth, and what the gap sensor gives (``measured_gap_m``, ``measured_rate_m_s``:
the reading and the observed rate, equal to the truth without a sensor)."""

Actuator = Literal["current", "voltage", "voltage_loop"]
ACTUATORS: tuple[str, ...] = get_args(Actuator)
"""``actuator=``: the action commands the coil current (the paper's assumption), the coil
voltage, or the current through an inner current loop of finite bandwidth."""

Range = float | tuple[float, float]

GYMNASIUM_KEYWORDS: dict[str, str] = {
    "frameskip": "each step is one 1 ms control period; repeat the action in a wrapper instead "
                 "(TorchRL's GymEnv(..., frame_skip=N) does, as it does for any env without it)",
    "repeat_action_probability": "actions are never repeated at random (no sticky actions)",
    "full_action_space": "the action space is one coil current command",
    "obs_type": "the observation is the state vector (render_mode='rgb_array' gives frames)",
    "continuous": "the action space is always continuous",
}
"""Keywords other envs take that wrapper libraries may pass, and why MaglevEMS-v0 refuses each
(``render_mode`` is honoured; ``max_episode_steps``, ``autoreset`` and
``disable_env_checker`` are ``gym.make``'s own and never reach the env)."""


class UnknownOptionError(ValueError, TypeError):
    """An option ``MaglevEMS-v0`` does not have: a ``ValueError`` (the project's bad input) and a
    ``TypeError`` whose text holds Python's ``got an unexpected keyword argument 'NAME'``, as a
    function without that keyword would raise (what TorchRL's ``GymEnv`` catches to leave its
    ``frameskip`` to its own wrapper)."""


def check_dt(dt_s: Any) -> float:
    """``dt_s`` as a float, or a ValueError unless it lies in ``DT_LIMITS_S``."""
    lo, hi = DT_LIMITS_S
    if not is_number(dt_s) or not lo <= dt_s <= hi:
        raise ValueError(f"dt_s must be a number in [{lo:g}, {hi:g}] s, got {dt_s!r}")
    return float(dt_s)


class ValidOptions(NamedTuple):
    """``EnvOptions`` validated, as the objects ``envs.core.Core`` builds an env from."""

    params: MagnetParams
    dt_s: float
    plant: Plant
    """The nominal plant of ``plant``, ``actuator`` (coil and current loop), ``dt_s``, ``substeps``."""
    load: Load
    observe_disturbance: bool
    observe_integral: bool
    initial_gap_range_m: tuple[float, float]
    reward_gap_scale_m: float
    reward_effort_weight: float
    sensor: SensorOptions | None
    mismatch: Mismatch | None
    """None when off or the identity."""
    track: TrackIrregularity | None


@dataclass(frozen=True)
class EnvOptions:
    """The options of ``gym.make("MaglevEMS-v0", ...)`` and ``gym.make_vec`` (see
    ``MaglevEMSEnv`` for what each does). Values are kept as given, and validated on
    construction (a ``ValueError`` naming the option and what is allowed); ``validated`` holds
    them as objects."""

    plant: PlantName = "nonlinear"
    """The plant: "linear", the paper's numerical model (Eq. 9) at (20 A, 10 mm); "nonlinear": Eq. 1 with the
    magnet force of Eq. 4, at the current that balances m g at 10 mm (21.75 A)."""
    load: str | Load = "steady"
    """The disturbance load: "steady" (0 -> 8 kN over 0-5 s, then held), "harmonic" (3 kN at 1 Hz),
    "step" (4 kN at 1 s), "mixed" (ramp-and-hold plus harmonic, ranged: for training), "none", or a
    ``Load``."""
    load_kwargs: dict[str, Range] | None = None
    """The load's parameters (``magnitude_n``, ``time_s``, ``frequency_hz``, ...), each a number or
    a ``(low, high)`` range drawn per episode."""
    observe_disturbance: bool = False
    """Append the measured disturbance force [kN] to the observation (privileged information)."""
    observe_integral: bool = False
    """Append the integral of the gap error [mm s] to the observation."""
    params: dict[str, float] | MagnetParams | None = None
    """A ``MagnetParams`` or a dict of overrides of Table 1 (``{"mass_kg": 300.0}``)."""
    dt_s: float = CONTROL_PERIOD_S
    """The control period [s] (the paper's T = 1 ms)."""
    substeps: int = 2
    """RK4 substeps per period of the nonlinear plant."""
    initial_gap_offset_m: Range = 0.0005
    """The start gap's offset from 10 mm [m]: a half-width or a ``(low, high)`` range, drawn per
    episode."""
    reward_gap_scale_m: float = 0.002
    """The gap error [m] at which the reward's gap term saturates."""
    reward_effort_weight: float = 0.1
    """The weight of the reward's effort term (the gap term's is 1 minus it)."""
    actuator: Actuator = "current"
    """"current" (the action commands the current, the paper's assumption), "voltage" (the coil
    voltage, through the coil's dynamics of Eq. 2) or "voltage_loop" (the current command through a
    PI current loop)."""
    current_loop_bandwidth_hz: float = 200.0
    """The current loop's bandwidth [Hz] with ``actuator="voltage_loop"``."""
    voltage_max_v: float = 440.0
    """The chopper's voltage limit [V] of the voltage actuators."""
    sensor: dict[str, int | float] | SensorOptions | None = None
    """A gap sensor: ``gap_noise_std_m``, ``gap_quantization_m``, ``delay_steps``,
    ``rate_filter_hz`` (None: the truth)."""
    mismatch: dict[str, Range] | Mismatch | None = None
    """The plant's ``mass_factor``, ``pole_area_factor``, ``turns_factor``, ``load_share`` against
    the nominal model, each fixed or a range drawn per episode."""
    track: dict[str, str | int | float] | TrackIrregularity | None = None
    """A guideway irregularity drawn from the German vertical track spectrum (``speed_m_s``,
    ``amplitude_scale``, ...)."""

    def __post_init__(self) -> None:
        """Validate every option (``validated``): a ``ValueError`` for the first bad one."""
        self.validated  # noqa: B018 (computed, and cached, for its checks)

    @cached_property
    def validated(self) -> ValidOptions:
        """The options as validated objects (computed once; options are frozen)."""
        return _validate(self)

    @classmethod
    def names(cls) -> list[str]:
        """Every option's name, in the documented order."""
        return [f.name for f in fields(cls)]

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any]) -> EnvOptions:
        """Options from keyword arguments; an unknown name raises ``UnknownOptionError`` (a
        ``ValueError`` and a ``TypeError``) naming it and listing the allowed ones."""
        unknown = sorted(set(kwargs) - set(cls.names()))
        if unknown:
            why = "".join(f"; {k}: {GYMNASIUM_KEYWORDS[k]}" for k in unknown if k in GYMNASIUM_KEYWORDS)
            raise UnknownOptionError(f"unknown MaglevEMS-v0 option(s) {unknown} (got an unexpected "
                                     f"keyword argument {unknown[0]!r}{why}); allowed: {cls.names()}")
        return cls(**kwargs)

    @classmethod
    def parameters(cls) -> list[inspect.Parameter]:
        """Every option as a keyword-only parameter with its default (the envs' signatures)."""
        return [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default,
                                  annotation=f.type) for f in fields(cls)]

    def changed(self) -> dict[str, Any]:
        """The options that differ from their defaults (what a scenario passes to ``gym.make``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) != f.default}


def _resolve_load(options: EnvOptions) -> Load:
    kwargs = options.load_kwargs
    if kwargs is not None and not isinstance(kwargs, dict):
        raise ValueError(f"load_kwargs must be a dict, got {kwargs!r}")
    if not isinstance(options.load, (str, Load)):
        raise ValueError(f"load must be a load name or a Load, got {options.load!r}")
    return make_load(options.load, **check_string_keys("load_kwargs", kwargs or {}))


def _resolve_plant(options: EnvOptions, params: MagnetParams) -> Plant:
    if not isinstance(options.actuator, str) or options.actuator not in ACTUATORS:
        raise ValueError(f"actuator must be one of {list(ACTUATORS)}, got {options.actuator!r}")
    bandwidth = check_positive("current_loop_bandwidth_hz", options.current_loop_bandwidth_hz)
    coil = CoilParams(check_positive("voltage_max_v", options.voltage_max_v))
    dt_s = check_dt(options.dt_s)
    check_int("substeps", options.substeps, 1, maximum=MAX_SUBSTEPS)
    if options.actuator == "current":
        return make_plant(options.plant, params, dt_s, options.substeps)
    loop = CurrentLoop(bandwidth) if options.actuator == "voltage_loop" else None
    return make_plant(options.plant, params, dt_s, options.substeps, coil, loop, nominal=params)


def _validate(options: EnvOptions) -> ValidOptions:
    """Every option checked, in a fixed order (the first bad one raises), and built."""
    params = options.params
    if not isinstance(params, MagnetParams):
        if params is not None and not isinstance(params, dict):
            raise ValueError(f"params must be a MagnetParams or a dict, got {params!r}")
        params = MagnetParams.from_overrides(params)
    p = params
    dt_s = check_dt(options.dt_s)
    plant = _resolve_plant(options, params)
    load = _resolve_load(options)
    down, up = load.max_abs_force_n()
    cap_down, cap_up = plant.load_capacity_n()
    if down > cap_down or up > cap_up:
        raise ValueError(
            f"load {load!r} reaches {down:.0f} N down / {up:.0f} N up, but the "
            f"{plant.name} magnet holds at most {cap_down:.0f} N down / {cap_up:.0f} N "
            f"up at {p.nominal_gap_m} m with currents in [0, {p.current_max_a}] A")
    observe_disturbance = check_bool("observe_disturbance", options.observe_disturbance)
    observe_integral = check_bool("observe_integral", options.observe_integral)
    lo, hi = check_range("initial_gap_offset_m", options.initial_gap_offset_m)
    if not (p.gap_min_m < p.nominal_gap_m + lo and p.nominal_gap_m + hi < p.gap_max_m):
        raise ValueError("initial_gap_offset_m must keep the gap inside the mechanical limits")
    reward_gap_scale_m = check_positive("reward_gap_scale_m", options.reward_gap_scale_m)
    w = options.reward_effort_weight
    if not is_number(w) or not 0 <= w <= 1:
        raise ValueError(f"reward_effort_weight must be in [0, 1], got {w!r}")
    sensor = None if options.sensor is None else SensorOptions.from_dict(options.sensor)
    mismatch = option_object("mismatch", Mismatch, options.mismatch)
    if mismatch is not None and mismatch.is_identity:
        mismatch = None
    if mismatch is not None:  # the weakest mismatched magnet must hold the load too
        factors = mismatch.weakest()
        cap_weak, _ = with_params(plant, apply(p, factors)).load_capacity_n()
        if down * factors["load_share"] > cap_weak:
            raise ValueError(
                f"with mismatch factors {factors} the magnet holds at most {cap_weak:.0f} N "
                f"of downward load (beyond its own weight) within [0, {p.current_max_a}] A, "
                f"but the load reaches {down * factors['load_share']:.0f} N")
    track = option_object("track", TrackIrregularity, options.track)
    return ValidOptions(params, dt_s, plant, load, observe_disturbance, observe_integral, (lo, hi),
                        reward_gap_scale_m, float(w), sensor, mismatch, track)
