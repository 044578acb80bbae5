"""Make agents by name, by YAML file or by entry point: ``make(name, env, **overrides)``.

* A name (``pid``, ``mpc``, ``mpc-fd``, ``lqr``, ``lqr-fd``) is a file
  ``configs/agents/<name>.yaml`` holding ``entry_point: "package.module:Class"`` and the agent's
  default ``settings``; a path to such a YAML file works the same way.
* An entry point ``"package.module:Class"`` names any class directly.

A class with a ``settings_type`` dataclass is built as ``Class(control_spec, settings)``, the
settings validated by ``maglev_gym.common.config.from_dict`` (unknown keys and wrong types raise
``ConfigError`` naming the file and the field); overrides are validated the same way. Any other
class is built as ``Class(control_spec, **overrides)`` (``CONTRACT``): it receives the env's
``ControlSpec``, never the env; its signature is checked first (a first parameter that takes the
``ControlSpec`` positionally without a default, and the overrides). Every bad name, file,
signature or override raises a ``UserInputError`` (``ConfigError`` is one).
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from maglev_gym.agents.base import control_spec_of, information_tier
from maglev_gym.common.config import ConfigError, from_dict, load_yaml
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.paths import config_dir


def agent_config_dir() -> Path:
    """``configs/agents`` (found by ``maglev_gym.common.paths.config_dir``)."""
    return config_dir() / "agents"


@dataclass(frozen=True)
class AgentConfig:
    """One agent YAML file: the class to build and its settings."""

    entry_point: str
    settings: dict[str, Any] = field(default_factory=dict)
    description: str = ""


def agent_names() -> list[str]:
    """Names with a config file under ``configs/agents/``."""
    return sorted(p.stem for p in agent_config_dir().glob("*.yaml"))


def load_entry_point(entry_point: str) -> type:
    """The class named by ``"package.module:Class"``."""
    module_name, sep, attr = entry_point.partition(":")
    if not sep or not module_name or not attr:
        raise UserInputError(f"entry point must look like 'package.module:Class', got "
                             f"{entry_point!r}")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise UserInputError(f"entry point {entry_point!r}: cannot import {module_name!r} "
                             f"({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise UserInputError(f"entry point {entry_point!r}: {module_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    return obj


def resolve(name_or_entry_point: str) -> tuple[AgentConfig, str]:
    """(config, source) for a name, a YAML path or an entry point."""
    if not isinstance(name_or_entry_point, str):
        raise UserInputError(f"agent must be a name or an entry point string, got "
                             f"{name_or_entry_point!r}")
    spec = name_or_entry_point
    if spec.endswith((".yaml", ".yml")):
        path = Path(spec)
    elif ":" in spec:
        return AgentConfig(entry_point=spec), f"entry point {spec!r}"
    elif spec in agent_names():
        path = agent_config_dir() / f"{spec}.yaml"
    else:
        raise UserInputError(f"unknown agent {spec!r}; allowed names: {agent_names()}, a path to "
                             "an agent YAML file, or an entry point 'package.module:Class'")
    return from_dict(AgentConfig, load_yaml(path), str(path)), str(path)


CONTRACT = ("an agent class is built as Class(control_spec, settings) if it has a settings_type "
            "dataclass, else as Class(control_spec, **overrides): its first parameter receives "
            "the env's ControlSpec (see agents/template.py)")
"""The constructor contract, stated in every signature error."""


def make(name_or_entry_point: str, env: Any, **overrides: Any):
    """Build an agent for ``env``'s ``ControlSpec`` (``env``: a MaglevEMS env, wrapped or not, or
    its ControlSpec; only the ControlSpec reaches the agent)."""
    config, source = resolve(name_or_entry_point)
    cls = load_entry_point(config.entry_point)
    settings_type = getattr(cls, "settings_type", None)
    if settings_type is None:
        if config.settings:
            raise ConfigError(f"{source}: {config.entry_point} has no settings_type, so "
                              "'settings' cannot be given")
        _check_signature(cls, config.entry_point, overrides)
        agent = cls(control_spec_of(env), **overrides)
    else:
        where = source + (f" with overrides {sorted(overrides)}" if overrides else "")
        settings = from_dict(settings_type, {**config.settings, **overrides}, where)
        agent = cls(control_spec_of(env), settings)
    information_tier(agent, config.entry_point)  # a declared tier must be one of the tiers
    return agent


def _check_signature(cls: Any, entry_point: str, overrides: dict[str, Any]) -> None:
    """``cls`` must fit ``cls(control_spec, **overrides)`` (``CONTRACT``)."""
    if not callable(cls):
        raise UserInputError(f"{entry_point} is not a class; {CONTRACT}")
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):  # a builtin without a signature: let the call decide
        return
    params = list(signature.parameters.values())
    first = params[0] if params else None
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    if first is None or first.kind not in positional or first.default is not first.empty \
            or first.name in overrides:
        raise UserInputError(f"{entry_point}{signature} does not fit: {CONTRACT}")
    try:
        signature.bind(None, **overrides)
    except TypeError as exc:
        raise ConfigError(f"{entry_point}: bad overrides {sorted(overrides)} ({exc}); "
                          f"{CONTRACT}") from None
