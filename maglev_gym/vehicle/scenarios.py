"""``MaglevVehicle-v0``'s scenarios: ``configs/scenarios/vehicle-*.yaml``, read and validated on
load (the ``MaglevEMS-v0`` loader, ``evaluation.scenarios``, reads the single magnet's).

A file holds ``description`` and ``steps`` (the episode length in control periods) beside the
env's options at the top level (``vehicle.options.VehicleOptions``); a YAML list of two numbers
is a (low, high) range drawn per episode. Unknown keys and values the env refuses raise
``ConfigError`` naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from maglev_gym.common.config import ConfigError, load_yaml
from maglev_gym.common.paths import config_dir
from maglev_gym.vehicle.options import MAX_EPISODE_STEPS, VEHICLE_ENV_ID, VehicleOptions

PREFIX = "vehicle-"
"""The file-name prefix of a vehicle scenario in ``configs/scenarios``."""

_FIELDS = ("description", "steps")


@dataclass(frozen=True)
class VehicleScenario:
    """One evaluation setting of ``MaglevVehicle-v0``: ``name`` (the file's stem), the env's
    ``options`` (the values that differ from the defaults), a one-line ``description`` and the
    episode length ``steps``."""

    name: str
    options: dict[str, Any]
    description: str = ""
    steps: int = MAX_EPISODE_STEPS

    def make_env(self) -> gym.Env:
        """A fresh env of this scenario, truncated after ``steps`` periods."""
        import maglev_gym  # noqa: F401  (registers the env id)

        return gym.make(VEHICLE_ENV_ID, max_episode_steps=self.steps, **self.options)


def available_vehicle_scenarios() -> list[str]:
    """The names of the shipped vehicle scenario files."""
    return sorted(p.stem for p in (config_dir() / "scenarios").glob(f"{PREFIX}*.yaml"))


def _ranges(value: Any) -> Any:
    """YAML lists as tuples (ranges), recursively through mappings."""
    if isinstance(value, list):
        return tuple(_ranges(v) for v in value)
    if isinstance(value, dict):
        return {k: _ranges(v) for k, v in value.items()}
    return value


def load_vehicle_scenario(name_or_path: str | Path) -> VehicleScenario:
    """A vehicle scenario by name (``configs/scenarios/vehicle-<...>.yaml``) or path."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or path.is_file()):
        path = config_dir() / "scenarios" / f"{text}.yaml"
        if not text.startswith(PREFIX) or not path.is_file():
            raise ConfigError(f"unknown vehicle scenario {text!r}; available: "
                              f"{available_vehicle_scenarios()}")
    data = load_yaml(path)
    allowed = [*_FIELDS, *VehicleOptions.names()]
    unknown = sorted(set(data) - set(allowed), key=str)
    if unknown:
        raise ConfigError(f"{path}: unknown field(s) {unknown}; allowed: {sorted(allowed)}")
    steps = data.get("steps", MAX_EPISODE_STEPS)
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= 1_000_000:
        raise ConfigError(f"{path}: field 'steps' must be an integer in [1, 1000000], got {steps!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{path}: field 'description' must be a string, got {description!r}")
    options = {k: _ranges(v) for k, v in data.items() if k not in _FIELDS}
    try:
        VehicleOptions.from_kwargs(options)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return VehicleScenario(path.stem, options, description, steps)
