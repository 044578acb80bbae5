"""Evaluation scenarios: an env configuration and an episode length, read from
``configs/scenarios/<name>.yaml`` and validated on load.

A scenario file holds the ``Scenario`` fields below except ``name`` (the file's stem). Unknown
keys, wrong types and values the env rejects raise ``ConfigError`` naming the file and field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym

from maglev_gym.benchmark.metrics import SETTLING_BAND_M
from maglev_gym.common.config import ConfigError, from_dict, load_yaml
from maglev_gym.common.paths import config_dir


def scenario_dir() -> Path:
    return config_dir() / "scenarios"


@dataclass(frozen=True)
class Scenario:
    """One evaluation setting of ``MaglevEMS-v0``.

    Attributes:
        name: the scenario's name (the YAML file's stem).
        description: one line for tables.
        plant, load, load_kwargs, observe_disturbance, observe_integral, params, substeps,
            initial_gap_offset_m: passed to the env (see ``MaglevEMSEnv``); a ``(low, high)``
            pair draws the value per seed.
        actuator, current_loop_bandwidth_hz, sensor, mismatch, track: the realism options of
            the env (see ``MaglevEMSEnv``); an empty mapping leaves that option off. ``mismatch``
            factors given as ``[low, high]`` are drawn per seed.
        steps: episode length in control periods (10 000 = 10 s at 1 kHz).
        settling_band_m: band of the settling-time metric.
    """

    name: str
    description: str = ""
    plant: Literal["linear", "nonlinear"] = "nonlinear"
    load: str = "steady"
    load_kwargs: dict[str, float | tuple[float, float]] = field(default_factory=dict)
    observe_disturbance: bool = False
    observe_integral: bool = False
    initial_gap_offset_m: float | tuple[float, float] = 0.0
    params: dict[str, float] = field(default_factory=dict)
    substeps: int = 2
    actuator: Literal["current", "voltage", "voltage_loop"] = "current"
    current_loop_bandwidth_hz: float = 200.0
    sensor: dict[str, int | float] = field(default_factory=dict)
    mismatch: dict[str, float | tuple[float, float]] = field(default_factory=dict)
    track: dict[str, str | int | float] = field(default_factory=dict)
    steps: int = 10_000
    settling_band_m: float = SETTLING_BAND_M

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"field 'steps' must be >= 1, got {self.steps}")
        if self.settling_band_m <= 0:
            raise ValueError(f"field 'settling_band_m' must be > 0, got {self.settling_band_m}")

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make("MaglevEMS-v0", ...)`` (the realism options only
        where the scenario sets them, so that a default scenario builds the default env)."""
        kwargs = {"plant": self.plant, "load": self.load, "load_kwargs": dict(self.load_kwargs),
                  "observe_disturbance": self.observe_disturbance,
                  "observe_integral": self.observe_integral, "params": dict(self.params),
                  "substeps": self.substeps, "initial_gap_offset_m": self.initial_gap_offset_m}
        if self.actuator != "current":
            kwargs["actuator"] = self.actuator
            kwargs["current_loop_bandwidth_hz"] = self.current_loop_bandwidth_hz
        for name in ("sensor", "mismatch", "track"):
            if getattr(self, name):
                kwargs[name] = dict(getattr(self, name))
        return kwargs

    def make_env(self) -> gym.Env:
        """A fresh env of this scenario, truncated after ``steps`` periods."""
        import maglev_gym  # noqa: F401  (registers the env id)

        return gym.make("MaglevEMS-v0", max_episode_steps=self.steps, **self.env_kwargs())

    def with_steps(self, steps: int) -> Scenario:
        return dataclasses.replace(self, steps=steps)

    @property
    def randomized(self) -> bool:
        """True if some env value is drawn per seed (otherwise every seed gives the same episode
        for a deterministic agent, and confidence intervals have zero width)."""
        offset = self.initial_gap_offset_m  # a number is a half-width: +-offset
        if (offset[0] != offset[1]) if isinstance(offset, tuple) else offset != 0:
            return True
        if self.sensor.get("gap_noise_std_m", 0) or self.track:
            return True  # sensor noise and the guideway profile are drawn per seed
        return any(isinstance(v, tuple) and v[0] != v[1]
                   for v in (*self.load_kwargs.values(), *self.mismatch.values()))

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def available_scenarios() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def scenario_from_mapping(data: dict[str, Any], name: str, source: str) -> Scenario:
    """Validate a mapping (a scenario file's content) into a Scenario; errors name ``source``."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping, got {data!r}")
    if "name" in data:
        raise ConfigError(f"{source}: field 'name' is not allowed (the file name is the name)")
    scenario = from_dict(Scenario, {**data, "name": name}, source)
    try:
        scenario.make_env().close()  # the env validates loads, ranges and params
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return scenario


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (``configs/scenarios/<name>.yaml``) or by path to a YAML file."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or path.is_file()):
        path = scenario_dir() / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(f"unknown scenario {text!r}; available: {available_scenarios()}")
    return scenario_from_mapping(load_yaml(path), path.stem, str(path))
