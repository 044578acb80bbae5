"""The constructor options of ``MaglevEMS-v0``, listed once for the single env, the batched env
and the scenarios (``EnvOptions``), and the env's fixed constants."""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

from maglev_gym.dynamics.loads import Load
from maglev_gym.dynamics.mismatch import Mismatch
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.plants import PlantName
from maglev_gym.dynamics.sensors import SensorOptions
from maglev_gym.dynamics.track import TrackIrregularity

CONTROL_PERIOD_S = 0.001
"""The paper's control period T (Table 2)."""

MAX_EPISODE_STEPS = 10_000
"""The registered time limit of ``MaglevEMS-v0`` (10 s at 1 kHz)."""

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


@dataclass(frozen=True)
class EnvOptions:
    """The options of ``gym.make("MaglevEMS-v0", ...)`` and ``gym.make_vec`` (see
    ``MaglevEMSEnv`` for what each does). Values are kept as given; ``envs.core.Core``
    validates them (a ``ValueError`` naming the option and what is allowed)."""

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
        default = EnvOptions()
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}
