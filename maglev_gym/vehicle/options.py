"""The constructor options of ``MaglevVehicle-v0``, listed and validated once for the single env,
the batched env and the PettingZoo env."""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, Literal, NamedTuple, get_args

from maglev_gym.common.validate import (
    check_int,
    check_nonnegative,
    check_positive,
    check_range,
    check_string_keys,
    is_number,
    option_object,
)
from maglev_gym.dynamics.coil import CoilParams
from maglev_gym.dynamics.guideway import BeamParams, Guideway
from maglev_gym.dynamics.loads import Load, make_load
from maglev_gym.dynamics.sensors import SensorOptions
from maglev_gym.dynamics.track import TrackIrregularity
from maglev_gym.dynamics.vehicle import Vehicle, VehicleParams
from maglev_gym.envs.options import MAX_SUBSTEPS, check_dt

VEHICLE_ENV_ID = "MaglevVehicle-v0"
"""The Gymnasium id of the levitation-frame env."""

MAX_EPISODE_STEPS = 10_000
"""The registered time limit of ``MaglevVehicle-v0`` (10 s at 1 kHz, as ``MaglevEMS-v0``)."""

GuidewayName = Literal["rigid", "flexible"]
GUIDEWAYS: tuple[str, ...] = get_args(GuidewayName)
VehicleActuator = Literal["current", "voltage"]
VEHICLE_ACTUATORS: tuple[str, ...] = get_args(VehicleActuator)
MAGNET_COUNTS = (1, 2, 4)


class ValidVehicleOptions(NamedTuple):
    """``VehicleOptions`` validated, as the objects ``vehicle.core.VehicleCore`` is built from."""

    vehicle: Vehicle
    dt_s: float
    substeps: int
    load: Load
    coil: CoilParams | None
    """The voltage drive's chopper (None: the action commands the currents)."""
    sensor: SensorOptions | None
    track: TrackIrregularity | None
    initial_gap_range_m: tuple[float, float]
    reward_gap_scale_m: float
    reward_effort_weight: float


@dataclass(frozen=True)
class VehicleOptions:
    """The options of ``gym.make("MaglevVehicle-v0", ...)`` (``vehicle.env.MaglevVehicleEnv``
    says what each does); validated on construction, one ``ValueError`` line naming the option
    and what is allowed."""

    n_magnets: int = 2
    """K: 1, 2 (heave, pitch) or 4 (two per side: and roll)."""
    guideway: GuidewayName = "rigid"
    """"rigid", or "flexible": simply supported Euler-Bernoulli spans (``dynamics.guideway``)."""
    n_modes: int = 3
    """Bending modes kept per span (flexible)."""
    span_m: float = 24.0
    """The span [m] (flexible; 12, 18 and 24 m are the source's, ``guideway.SPANS_M``)."""
    n_spans: int = 1
    """Spans laid end to end as a loop (flexible)."""
    beam: dict[str, float] | None = None
    """Other ``BeamParams`` fields (``bending_stiffness_n_m2``, ``mass_per_length_kg_m``,
    ``damping_ratio``)."""
    speed_m_s: float = 0.0
    """The vehicle's speed v [m/s] (0: standstill)."""
    track: dict[str, Any] | TrackIrregularity | None = None
    """A track irregularity (``track.TrackIrregularity`` fields but ``speed_m_s``, which is the
    vehicle's); needs a speed > 0. Each magnet meets it a spacing / v after the one ahead."""
    load: str | Load = "step"
    """The load on the car body (``dynamics.loads``: "step", 4 kN at 1 s, a passenger load
    step; "none", "steady", "harmonic", "mixed" or a ``Load``)."""
    load_kwargs: dict[str, Any] | None = None
    """The load's parameters, each a number or a (low, high) range drawn per episode."""
    vehicle: dict[str, Any] | None = None
    """Overrides of ``VehicleParams.for_magnets(n_magnets)`` (e.g. ``{"magnet_spacing_m": 4.0}``)."""
    actuator: VehicleActuator = "current"
    """"current": the action commands each coil's current; "voltage": each coil's voltage,
    through L(z) (``coil.current_rate_a_s``)."""
    voltage_max_v: float = 440.0
    """The chopper's voltage limit [V] (``actuator="voltage"``, ``coil.CoilParams``)."""
    sensor: dict[str, Any] | SensorOptions | None = None
    """Each magnet's gap sensor (``sensors.SensorOptions``: noise, quantization, delay, rate
    filter); None: the truth."""
    dt_s: float = 0.001
    """The control period [s]."""
    substeps: int = 2
    """RK4 substeps per period."""
    initial_gap_offset_m: float | tuple[float, float] = 0.0005
    """The frame's initial heave offset [m]: a half-width or a (low, high) range, drawn per
    episode."""
    reward_gap_scale_m: float = 0.002
    """The gap error [m] at which each magnet's gap term saturates."""
    reward_effort_weight: float = 0.1
    """The weight of the effort term."""

    def __post_init__(self) -> None:
        """Validate every option (``validated``)."""
        self.validated  # noqa: B018 (computed, and cached, for its checks)

    @cached_property
    def validated(self) -> ValidVehicleOptions:
        """The options as validated objects (computed once)."""
        return _validate(self)

    @classmethod
    def names(cls) -> list[str]:
        """Every option's name, in the documented order."""
        return [f.name for f in fields(cls)]

    @classmethod
    def from_kwargs(cls, kwargs: dict[str, Any]) -> VehicleOptions:
        """Options from keyword arguments; an unknown name raises ``ValueError``."""
        unknown = sorted(set(kwargs) - set(cls.names()))
        if unknown:
            raise ValueError(f"unknown {VEHICLE_ENV_ID} option(s) {unknown}; allowed: "
                             f"{cls.names()}")
        return cls(**kwargs)

    @classmethod
    def parameters(cls) -> list[inspect.Parameter]:
        """Every option as a keyword-only parameter with its default (the envs' signatures)."""
        return [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default,
                                  annotation=f.type) for f in fields(cls)]


def _guideway(o: VehicleOptions, speed: float) -> Guideway:
    if not isinstance(o.guideway, str) or o.guideway not in GUIDEWAYS:
        raise ValueError(f"guideway must be one of {list(GUIDEWAYS)}, got {o.guideway!r}")
    if o.guideway == "rigid":
        return Guideway(speed_m_s=speed)
    extra = check_string_keys("beam", dict(o.beam or {})) if o.beam is None \
        or isinstance(o.beam, dict) else None
    if extra is None:
        raise ValueError(f"beam must be None or a dict of BeamParams fields, got {o.beam!r}")
    allowed = [f.name for f in fields(BeamParams) if f.name not in ("span_m", "n_modes")]
    bad = sorted(set(extra) - set(allowed))
    if bad:
        raise ValueError(f"unknown beam field(s) {bad} (span_m and n_modes are options of "
                         f"their own); allowed: {allowed}")
    beam = BeamParams(span_m=o.span_m, n_modes=o.n_modes, **extra)
    return Guideway(beam, speed_m_s=speed, start_position_m=0.5 * beam.span_m,
                    n_spans=check_int("n_spans", o.n_spans, 1, maximum=10_000))


def _validate(o: VehicleOptions) -> ValidVehicleOptions:
    """Every option checked in a fixed order (the first bad one raises), and built."""
    if isinstance(o.n_magnets, bool) or o.n_magnets not in MAGNET_COUNTS:
        raise ValueError(f"n_magnets must be one of {list(MAGNET_COUNTS)}, got {o.n_magnets!r}")
    speed = check_nonnegative("speed_m_s", o.speed_m_s, maximum=1000.0)
    if o.vehicle is not None and not isinstance(o.vehicle, dict):
        raise ValueError(f"vehicle must be None or a dict of VehicleParams fields, got {o.vehicle!r}")
    params = VehicleParams.for_magnets(o.n_magnets, **check_string_keys("vehicle", o.vehicle or {}))
    vehicle = Vehicle(params, _guideway(o, speed))
    dt_s = check_dt(o.dt_s)
    substeps = check_int("substeps", o.substeps, 1, maximum=MAX_SUBSTEPS)
    if o.load_kwargs is not None and not isinstance(o.load_kwargs, dict):
        raise ValueError(f"load_kwargs must be a dict, got {o.load_kwargs!r}")
    if not isinstance(o.load, (str, Load)):
        raise ValueError(f"load must be a load name or a Load, got {o.load!r}")
    load = make_load(o.load, **check_string_keys("load_kwargs", o.load_kwargs or {}))
    if not isinstance(o.actuator, str) or o.actuator not in VEHICLE_ACTUATORS:
        raise ValueError(f"actuator must be one of {list(VEHICLE_ACTUATORS)}, got {o.actuator!r}")
    coil = CoilParams(check_positive("voltage_max_v", o.voltage_max_v, maximum=1e9)) \
        if o.actuator == "voltage" else None
    sensor = None if o.sensor is None else SensorOptions.from_dict(o.sensor)
    track = o.track
    if isinstance(track, dict):
        if "speed_m_s" in track:
            raise ValueError("track must not set speed_m_s: the irregularity is met at the "
                             "vehicle's speed_m_s")
        if speed <= 0.0:
            raise ValueError("track needs speed_m_s > 0 (at standstill no irregularity passes)")
        track = {**track, "speed_m_s": speed}
    track = option_object("track", TrackIrregularity, track)
    if track is not None and track.speed_m_s != speed:
        raise ValueError(f"track runs at {track.speed_m_s} m/s but speed_m_s is {speed}: they "
                         f"must agree")
    m = params.magnet
    lo, hi = check_range("initial_gap_offset_m", o.initial_gap_offset_m)
    if not (m.gap_min_m < m.nominal_gap_m + lo and m.nominal_gap_m + hi < m.gap_max_m):
        raise ValueError("initial_gap_offset_m must keep the gaps inside the mechanical limits "
                         f"({m.gap_min_m}, {m.gap_max_m}) m")
    scale = check_positive("reward_gap_scale_m", o.reward_gap_scale_m)
    w = o.reward_effort_weight
    if not is_number(w) or not 0 <= w <= 1:
        raise ValueError(f"reward_effort_weight must be in [0, 1], got {w!r}")
    return ValidVehicleOptions(vehicle, dt_s, substeps, load, coil, sensor, track, (lo, hi),
                               scale, float(w))
