"""Evaluation scenarios: an env configuration and an episode length, read from
``configs/scenarios/<name>.yaml`` and validated on load.

A scenario file holds the ``Scenario`` fields below except ``name`` (the file's stem). Unknown
keys, wrong types and values the env rejects raise ``ConfigError`` naming the file and field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from maglev_gym.common.config import ConfigError, from_dict, load_yaml
from maglev_gym.common.errors import quote
from maglev_gym.common.paths import config_dir
from maglev_gym.envs.options import EnvOptions
from maglev_gym.evaluation.metrics import SETTLING_BAND_M


def scenario_dir() -> Path:
    """The folder of the scenario files (``configs/scenarios``)."""
    return config_dir() / "scenarios"


MAX_SCENARIO_STEPS = 1_000_000
"""Longest scenario: 1000 s at 1 kHz (the same bound as ``maglev-bench --steps``)."""

SCENARIO_DEFAULTS: dict[str, Any] = {"initial_gap_offset_m": 0.0}
"""Where a scenario's default differs from the env's: scenarios start at the equilibrium gap
(as the paper's do) unless they say otherwise. (``load_kwargs`` and ``params`` default to an
empty mapping.)"""


@dataclass(frozen=True)
class Scenario:
    """One evaluation setting of ``MaglevEMS-v0``.

    Attributes:
        name: the scenario's name (the YAML file's stem).
        options: the env's options (``maglev_gym.envs.options.EnvOptions``: plant, load,
            load_kwargs, realism options, ...); a ``(low, high)`` pair draws the value per seed.
            In a scenario file they sit at the top level beside the fields below; an empty
            mapping (``sensor: {}``) leaves that option off.
        description: one line for tables.
        steps: episode length in control periods (10 000 = 10 s at 1 kHz).
        settling_band_m: band of the settling-time metric.

    The options are also readable as attributes (``scenario.plant``).
    """

    name: str
    options: EnvOptions = field(default_factory=lambda: EnvOptions(**SCENARIO_DEFAULTS))
    description: str = ""
    steps: int = 10_000
    settling_band_m: float = SETTLING_BAND_M

    def __post_init__(self) -> None:
        if not 1 <= self.steps <= MAX_SCENARIO_STEPS:
            raise ValueError(f"field 'steps' must be >= 1 and <= {MAX_SCENARIO_STEPS}, "
                             f"got {self.steps}")
        if not self.settling_band_m > 0:
            raise ValueError(f"field 'settling_band_m' must be > 0, got {self.settling_band_m}")

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "options":
            raise AttributeError(name)
        return getattr(self.options, name)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make("MaglevEMS-v0", ...)``: the options that differ
        from the env's defaults (so that a default scenario builds the default env)."""
        return self.options.changed()

    def make_env(self) -> gym.Env:
        """A fresh env of this scenario, truncated after ``steps`` periods."""
        import maglev_gym  # noqa: F401  (registers the env id)

        return gym.make("MaglevEMS-v0", max_episode_steps=self.steps, **self.env_kwargs())

    def with_steps(self, steps: int) -> Scenario:
        """The same scenario with another episode length."""
        return dataclasses.replace(self, steps=steps)

    @property
    def randomized(self) -> bool:
        """True if some env value is drawn per seed (otherwise every seed gives the same episode
        for a deterministic agent, and confidence intervals have zero width)."""
        o = self.options
        offset = o.initial_gap_offset_m  # a number is a half-width: +-offset
        if (offset[0] != offset[1]) if isinstance(offset, tuple) else offset != 0:
            return True
        if (o.sensor or {}).get("gap_noise_std_m", 0) or o.track:  # type: ignore[union-attr]
            return True  # sensor noise and the guideway profile are drawn per seed
        mismatch = o.mismatch if isinstance(o.mismatch, dict) else {}
        return any(isinstance(v, tuple) and v[0] != v[1]
                   for v in (*(o.load_kwargs or {}).values(), *mismatch.values()))

    def as_dict(self) -> dict[str, Any]:
        """The scenario as one flat mapping (a scenario file's fields plus ``name``)."""
        return {"name": self.name, "description": self.description,
                **dataclasses.asdict(self.options), "steps": self.steps,
                "settling_band_m": self.settling_band_m}


_SCENARIO_KEYS = ("description", "steps", "settling_band_m")
_OPTIONAL_MAPPINGS = ("sensor", "mismatch", "track")


def available_scenarios() -> list[str]:
    """The names of the shipped (or ``MAGLEV_GYM_CONFIGS``) scenario files of ``MaglevEMS-v0``
    (not the vehicle's ``vehicle-*`` files: ``maglev_gym.vehicle.scenarios``)."""
    from maglev_gym.vehicle.scenarios import PREFIX

    return sorted(p.stem for p in scenario_dir().glob("*.yaml") if not p.stem.startswith(PREFIX))


def scenario_from_mapping(data: dict[str, Any], name: str, source: str) -> Scenario:
    """Validate a mapping (a scenario file's content) into a Scenario; errors name ``source``."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping, got {quote(data)}")
    if "name" in data:
        raise ConfigError(f"{source}: field 'name' is not allowed (the file name is the name)")
    allowed = [*_SCENARIO_KEYS, *EnvOptions.names()]
    unknown = sorted(set(data) - set(allowed), key=str)
    if unknown:
        raise ConfigError(f"{source}: unknown field(s) {unknown}; allowed: {sorted(allowed)}")
    values = {**SCENARIO_DEFAULTS, "load_kwargs": {}, "params": {},
              **{k: v for k, v in data.items() if k not in _SCENARIO_KEYS}}
    options = from_dict(EnvOptions, values, source)
    off: dict[str, Any] = {k: None for k in _OPTIONAL_MAPPINGS if getattr(options, k) == {}}
    options = dataclasses.replace(options, **off)  # an empty mapping leaves that option off
    fields = from_dict(_ScenarioFields, {k: v for k, v in data.items() if k in _SCENARIO_KEYS},
                       source)
    try:
        scenario = Scenario(name, options, **dataclasses.asdict(fields))
        scenario.make_env().close()  # the env validates loads, ranges and params
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return scenario


@dataclass(frozen=True)
class _ScenarioFields:
    description: str = ""
    steps: int = 10_000
    settling_band_m: float = SETTLING_BAND_M


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario by name (``configs/scenarios/<name>.yaml``) or by path to a YAML file; an
    empty file (no fields) is refused rather than run as the env's defaults."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or path.is_file()):
        path = scenario_dir() / f"{text}.yaml"
        if text not in available_scenarios():
            hint = (" (a MaglevVehicle-v0 scenario: maglev_gym.vehicle.scenarios."
                    "load_vehicle_scenario)" if path.is_file() else "")
            raise ConfigError(f"unknown scenario {text!r}{hint}; available: {available_scenarios()}")
    data = load_yaml(path)
    if not data:
        raise ConfigError(f"{path}: an empty scenario file (no fields); a scenario names at least "
                          f"its load or another env option, e.g. 'load: steady' (fields: "
                          f"{sorted([*_SCENARIO_KEYS, *EnvOptions.names()])})")
    return scenario_from_mapping(data, path.stem, str(path))
