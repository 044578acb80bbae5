"""Agent specifications: the one place where a command-line agent SPEC becomes an agent.

A SPEC is one of ``SPEC_FORMS``: a registered agent name (``pid``, ``mpc``, ...), a committed
policy by name (``ppo``, ...), an agent YAML file, an entry point ``module:Class``, the path to a
saved Stable-Baselines3 model (``*.zip``, or a policy folder written by ``maglev-bench train``
holding ``policy.zip``), or ``exec:PATH``. ``AgentSpec`` is small and picklable; the harness runs
it in its own process (``agent_process``, started with ``AgentSpec.command()``). The agents'
modules are imported only when a spec is built here (the in-process debug mode).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from maglev_gym.agents.base import Agent
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.paths import COMMITTED_POLICIES, policy_dir, resolve_suite_path

SB3_NAME = "sb3"


class AgentSpecError(UserInputError):
    """An agent SPEC that cannot be resolved; reported as one line by the CLI."""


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


EXEC_PREFIX = "exec:"
"""``exec:PATH``: an executable that speaks the agent protocol on stdin/stdout."""

SPEC_FORMS = ("a registered name (pid, lqr, lqr-fd, mpc, mpc-fd, mpc-dob), a committed policy by "
              "name (ppo, ppo-fd, sac, td3), an agent YAML file, an entry point module:Class "
              "(imported with the current folder on the path), a policy folder of maglev-bench "
              "train or its policy.zip (weights only: nothing in it is unpickled), or exec:PATH "
              "(an executable speaking docs/agent-protocol.md)")
"""Every SPEC form, for the help of each ``--agent`` option and the docs."""


def committed_policy_names() -> list[str]:
    """The committed trained policies addressable by name (``ppo``, ``ppo-fd``, ...)."""
    root = policy_dir()
    return sorted(p.name for p in root.iterdir() if _policy_folder(p)) \
        if root.is_dir() else []


def _policy_folder(path: Path) -> bool:
    """A policy folder: ``policy.zip`` (SB3) or ``policy.npz`` (the JAX trainer's) inside."""
    return (path / "policy.zip").is_file() or (path / "policy.npz").is_file()


def spec_kind(spec: str) -> str:
    """The kind of a SPEC string (``AgentSpec.kind``), without resolving or checking it."""
    return _kind(spec)


def _kind(spec: str) -> str:
    if spec.startswith(EXEC_PREFIX):
        return "exec"
    if spec.endswith(".zip") or _policy_folder(Path(spec)):
        return "sb3"
    if ":" in spec:
        return "entry_point"
    return "name"


def _resolve(spec: str) -> str:
    """``spec`` with a committed policy's name (or its ``results/policies/NAME`` outside a clone)
    replaced by the policy folder."""
    if _kind(spec) != "name" or spec.endswith((".yaml", ".yml")) or spec in registered_agents():
        return spec
    if spec in committed_policy_names():
        return resolve_suite_path(str(COMMITTED_POLICIES / spec))
    return resolve_suite_path(spec)


@dataclass(frozen=True)
class AgentSpec:
    """A picklable agent spec (one of ``SPEC_FORMS``): the harness runs it in its own process
    (``agent_process``); ``build(control_spec)`` builds it here (the in-process debug mode).

    Names, agent YAML files and entry points go to ``maglev_gym.agents.make(spec, control_spec,
    **overrides)``; an SB3 policy to ``make("sb3", control_spec, path=spec, **overrides)``; a
    committed policy's name becomes its folder (``label`` stays the name).
    """

    spec: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""
    root: str = ""
    """The submission folder (``--agent-root``): every file under it is the agent's (its hash),
    an entry point imports from it, an ``exec:`` executable lies inside it. Empty: the folder the
    SPEC implies (``submission_folder``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.spec, str) or not self.spec.strip():
            raise AgentSpecError(f"agent spec must be a non-empty string, got {self.spec!r}")
        given = self.spec
        object.__setattr__(self, "spec", _resolve(given))
        kind = self.kind
        if self.root:
            root = Path(self.root).expanduser()
            if not root.is_dir():
                raise AgentSpecError(f"--agent-root {self.root!r} is not a folder")
            if kind not in ("entry_point", "exec"):
                raise AgentSpecError(f"--agent-root applies to an entry point or exec: agent, "
                                     f"not {given!r} (a {kind} agent: its folder is its SPEC)")
            object.__setattr__(self, "root", str(root.resolve()))
            if kind == "exec":
                exe = Path(self.spec[len(EXEC_PREFIX):]).expanduser()
                exe = exe if exe.is_absolute() else root / exe
                if not exe.resolve().is_relative_to(root.resolve()):
                    raise AgentSpecError(f"agent {given!r}: the executable must lie inside "
                                         f"--agent-root {self.root!r}")
                object.__setattr__(self, "spec", EXEC_PREFIX + str(exe.resolve()))
        if kind == "exec" and not self.spec[len(EXEC_PREFIX):]:
            raise AgentSpecError(f"agent spec {given!r}: exec: needs the path of an executable")
        if kind == "sb3" and "path" in self.overrides:
            raise AgentSpecError(f"agent {given!r} is a policy (its path is the SPEC itself), so "
                                 "--set path=... cannot be given")
        if kind == "name" and not self.spec.endswith((".yaml", ".yml")) \
                and self.spec not in registered_agents():
            raise AgentSpecError(unknown_agent(given))
        if not self.label:
            object.__setattr__(self, "label", _default_label(given, self.spec, kind))

    @property
    def kind(self) -> str:
        """``"name"`` (a registered name or agent YAML), ``"entry_point"``, ``"sb3"`` (a policy)
        or ``"exec"``."""
        return _kind(self.spec)

    @property
    def executable(self) -> str:
        """The path of an ``exec:`` agent's executable (``AgentSpecError`` for other kinds)."""
        if self.kind != "exec":
            raise AgentSpecError(f"agent {self.spec!r} is not an exec: agent")
        return self.spec[len(EXEC_PREFIX):]

    def command(self) -> list[str]:
        """The command that starts this agent's process (``agent_process``): the executable of
        an ``exec:`` agent, else ``python -m maglev_gym.evaluation.runner SPEC`` with paths made
        absolute (the process runs in a temporary folder)."""
        if self.kind == "exec":
            path = Path(self.executable).expanduser()
            if not path.is_file() or not os.access(path, os.X_OK):
                raise AgentSpecError(f"agent {self.spec!r}: {str(path)!r} is not an executable "
                                     "file")
            return [str(path.resolve())]
        spec = self.spec
        if self.kind == "sb3" or spec.endswith((".yaml", ".yml")):
            spec = str(Path(spec).resolve())
        return [sys.executable, "-m", RUNNER_MODULE, spec, *([self.root] if self.root else [])]

    def readable_paths(self) -> list[str]:
        """The folders this agent's process may read besides the interpreter, the installed
        packages and the configs (the sandbox's read list): its submission folder."""
        if self.root:
            return [self.root]
        if self.kind == "exec":
            return [str(Path(self.executable).expanduser().resolve().parent)]
        if self.kind == "sb3":
            path = Path(self.spec).resolve()
            return [str(path.parent if path.suffix == ".zip" else path)]
        if self.kind == "entry_point" or self.spec.endswith((".yaml", ".yml")):
            return [os.getcwd()] + ([str(Path(self.spec).resolve().parent)]
                                    if self.spec.endswith((".yaml", ".yml")) else [])
        return []

    def build(self, env: Any) -> Agent:
        """Build the agent here for ``env`` (a ControlSpec, or an env: only its ControlSpec is
        passed on). ``exec:`` agents run only in their own process."""
        overrides = dict(self.overrides)
        if self.kind == "exec":
            raise AgentSpecError(f"agent {self.spec!r}: an exec: agent runs only in its own "
                                 "process (not --in-process)")
        agents = _agents_module()
        control_spec = agents.control_spec_of(env)
        if self.root and self.root not in sys.path:
            sys.path.insert(0, self.root)  # as in its own process: the submission imports first
        if self.kind == "entry_point" and os.getcwd() not in sys.path:
            sys.path.append(os.getcwd())  # as in its own process: the current folder imports
        if self.kind == "sb3":
            if not Path(self.spec).exists():
                raise AgentSpecError(f"no SB3 model file {self.spec!r}")
            return agents.make(SB3_NAME, control_spec, path=self.spec, **overrides)
        return agents.make(self.spec, control_spec, **overrides)


RUNNER_MODULE = "maglev_gym.evaluation.runner"
"""The module that hosts a Python agent in its process (``python -m``)."""


def unknown_agent(given: str) -> str:
    """One line for an agent SPEC that names nothing: the closest names, and every SPEC form."""
    import difflib

    names = [*registered_agents(), *committed_policy_names()]
    close = difflib.get_close_matches(given, names, n=3, cutoff=0.6)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return (f"unknown agent {given!r}{hint}; an agent SPEC is a registered name "
            f"({', '.join(registered_agents())}), a committed policy by name "
            f"({', '.join(committed_policy_names())}), an agent YAML file, an entry point "
            "module:Class, a policy folder or its policy.zip, or exec:PATH")


def _default_label(given: str, spec: str, kind: str) -> str:
    if kind == "exec":
        return Path(spec[len(EXEC_PREFIX):]).stem or spec
    if kind != "sb3":
        return given
    if spec != given and ":" not in given and "/" not in given:  # a committed policy's name
        return given
    path = Path(spec)
    if path.suffix != ".zip" or path.stem == "policy":  # a policy folder: its name
        return (path if path.suffix != ".zip" else path.parent).resolve().name
    return path.stem


def diagnostics(agent: Any, slot: int | None = None) -> dict[str, Any]:
    """``agent.diagnostics()`` (a batch agent's ``diagnostics(slot)``) if the agent has it, else
    an empty mapping."""
    fn = getattr(agent, "diagnostics", None)
    out = (fn() if slot is None else fn(slot)) if callable(fn) else {}
    return dict(out) if isinstance(out, Mapping) else {"diagnostics": out}

