"""Agent specifications: the one place where a command-line agent SPEC becomes an agent.

A SPEC is a registered agent name (``pid``, ``mpc``, ...), an entry point ``module:Class``, or
the path to a saved Stable-Baselines3 model (``*.zip``, or a policy folder written by
``maglev-bench train`` holding ``policy.zip``). ``AgentSpec`` is a small picklable
factory, so the harness can build the agent inside a worker process. ``agents`` is imported
lazily, only when a spec is built: ``maglev_gym`` never imports it at module level.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from maglev_gym.benchmark.tiers import INFORMATION_TIERS, information_tier  # noqa: F401 (re-exported)
from maglev_gym.common.errors import UserInputError

SB3_NAME = "sb3"


class AgentSpecError(UserInputError):
    """An agent SPEC that cannot be resolved; reported as one line by the CLI."""


@runtime_checkable
class Agent(Protocol):
    """The agent protocol the harness runs."""

    def reset(self, seed: int | None = None) -> None:
        """Start an episode."""

    def act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        """The action for this control period (``info``: the tier's view, see ``tiers``)."""


def _agents_module():
    try:
        return importlib.import_module("maglev_gym.agents")
    except ModuleNotFoundError as exc:
        if exc.name != "maglev_gym.agents":
            raise
        raise AgentSpecError("the 'agents' package is not installed") from None


def _registered(agents) -> list[str]:
    names = getattr(agents, "agent_names", None)
    return sorted(names()) if callable(names) else []


def registered_agents() -> list[str]:
    """Names that ``maglev_gym.agents.make`` knows (empty when ``agents`` is not installed)."""
    try:
        agents = _agents_module()
    except AgentSpecError:
        return []
    return _registered(agents)


def registered_baselines() -> list[str]:
    """Registered agents that need no artefact (every name except the SB3 model loader)."""
    return [n for n in registered_agents() if n != SB3_NAME]


def _load_entry_point(text: str):
    """Fallback when ``agents`` is not installed: the object named by ``module:attr``."""
    module_name, _, attr = text.partition(":")
    if not module_name or not attr:
        raise AgentSpecError(f"bad entry point {text!r}; expected 'module:Class'")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise AgentSpecError(f"cannot import {module_name!r} for agent {text!r}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise AgentSpecError(f"module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _kind(spec: str) -> str:
    if spec.endswith(".zip") or (Path(spec) / "policy.zip").is_file():
        return "sb3"
    if ":" in spec:
        return "entry_point"
    return "name"


@dataclass(frozen=True)
class AgentSpec:
    """A picklable agent factory: ``AgentSpec("pid")(env)`` builds the agent for ``env``.

    Names, agent YAML files and entry points go to ``maglev_gym.agents.make(spec, env, **overrides)``;
    an SB3 model ``.zip`` to ``maglev_gym.agents.make("sb3", env, path=spec, **overrides)``.
    """

    spec: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.spec, str) or not self.spec.strip():
            raise AgentSpecError(f"agent spec must be a non-empty string, got {self.spec!r}")
        if not self.label:
            path = Path(self.spec)
            if _kind(self.spec) != "sb3":
                name = self.spec
            elif path.suffix != ".zip" or path.stem == "policy":  # a policy folder: its name
                name = (path if path.suffix != ".zip" else path.parent).resolve().name
            else:
                name = path.stem
            object.__setattr__(self, "label", name)

    @property
    def kind(self) -> str:
        """``"name"``, ``"entry_point"`` or ``"sb3"``."""
        return _kind(self.spec)

    def __call__(self, env: Any) -> Agent:
        """``build(env)``: the spec is the agent factory the harness calls."""
        return self.build(env)

    def build(self, env: Any) -> Agent:
        """Build the agent for ``env`` (see the class docstring)."""
        overrides = dict(self.overrides)
        try:
            agents = _agents_module()
        except AgentSpecError:
            if self.kind != "entry_point":
                raise
            target = _load_entry_point(self.spec)
            return target(env, **overrides)
        if self.kind == "sb3":
            if not Path(self.spec).exists():
                raise AgentSpecError(f"no SB3 model file {self.spec!r}")
            if SB3_NAME not in _registered(agents):
                raise AgentSpecError(
                    f"cannot load {self.spec!r}: SB3 models need the '{SB3_NAME}' agent "
                    f"(agents.make('{SB3_NAME}', env, path=...)), which is not registered")
            return agents.make(SB3_NAME, env, path=self.spec, **overrides)
        return agents.make(self.spec, env, **overrides)


def diagnostics(agent: Any) -> dict[str, Any]:
    """``agent.diagnostics()`` if the agent has it, else an empty mapping."""
    fn = getattr(agent, "diagnostics", None)
    out = fn() if callable(fn) else {}
    return dict(out) if isinstance(out, Mapping) else {"diagnostics": out}

