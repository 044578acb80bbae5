"""The agent protocol shared by every controller, and what all agents read from the env.

An agent is built from the env's ``ControlSpec`` (``env.unwrapped.control_spec``) and a typed,
frozen settings dataclass. It reads the measured state from the observation; only privileged
agents (``information == "measured"``) also read the measured disturbance, from
``info["disturbance_n"]``, so they work whatever the env's observation settings are. An agent
may also state, as a class attribute ``paper_choices`` (a tuple of sentences), the choices it
makes where the paper is silent; ``maglev-bench reproduce`` lists them in its report.

A non-finite reading (NaN or infinite gap error, rate or measured load: a sensor dropout) is
handled alike by every agent (``ObservationGuard``): it clears its episode state, holds its last
action for that period and counts the reading (``bad_observations`` in its diagnostics); the next
finite reading restarts it from the cleared state.

A batch of episodes (the evaluation harness's protocol version 2) is served by an agent class
that defines ``reset_batch(seeds)``, ``act_batch(obs (n, n_obs), info)`` and ``diagnostics(slot)``
(``BatchAgent``): the same law on (n,) arrays, one state per slot, the same floats as ``act``
episode by episode (``StateReader.batch``, ``CurrentCommand.actions``, ``BatchGuard``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np

from maglev_gym.common.errors import UserInputError
from maglev_gym.envs.spec import OBSERVATION_FIELDS, ControlSpec

Information = Literal["none", "estimated", "measured"]
"""What an agent knows about the disturbance force: nothing, an estimate of its own, or the
measured force (privileged information; results must say which agents use it)."""

INFORMATION_LEVELS: tuple[str, ...] = get_args(Information)
"""The tiers by name, most restrictive first (``maglev_gym.evaluation.tiers`` says what each
may read)."""


def information_tier(agent: Any, where: str | None = None) -> str:
    """``agent``'s tier: its ``information`` attribute, ``"none"`` if it has none; any other
    value raises ``UserInputError`` naming ``where`` (default: the agent's class)."""
    tier = getattr(agent, "information", None)
    if tier is None:
        return INFORMATION_LEVELS[0]
    if tier not in INFORMATION_LEVELS:
        where = where or f"agent {type(agent).__name__}"
        raise UserInputError(f"{where}: attribute 'information' must be one of "
                             f"{list(INFORMATION_LEVELS)}, got {tier!r}")
    return str(tier)


@runtime_checkable
class Agent(Protocol):
    """A controller: ``reset`` at the start of each episode, ``act`` once per control period."""

    information: Information

    def reset(self, seed: int | None = None) -> None:
        """Clear the episode state (integrators, previous predictions, diagnostics)."""

    def act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        """The action (float32, shape (1,), in the env's action space) for this period (``info``:
        the tier's read-only view, ``maglev_gym.evaluation.tiers``)."""

    def diagnostics(self) -> dict[str, float | int]:
        """Counters since the last reset (QP solves, iterations, failures, fallbacks, ...)."""


@runtime_checkable
class BatchAgent(Protocol):
    """An agent that also acts on a batch of episodes at once (module docstring)."""

    def reset_batch(self, seeds: list[int]) -> None:
        """Start ``len(seeds)`` episodes, slots 0..n-1, each cleared as ``reset`` clears one."""

    def act_batch(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        """The (n,) actions of the slots ``info["slot"]`` for their (n, n_obs) observations
        (``info``'s other keys: the tier's values, (n,) each)."""

    def diagnostics(self, slot: int | None = None) -> dict[str, float | int]:
        """A slot's counters since ``reset_batch`` (None: the single episode's, as ``Agent``)."""


def control_spec_of(env: Any) -> ControlSpec:
    """The ``ControlSpec`` of an env (wrapped or not), or ``env`` itself if it is one."""
    if isinstance(env, ControlSpec):
        return env
    for obj in (env, getattr(env, "unwrapped", None)):
        spec = getattr(obj, "control_spec", None)
        if isinstance(spec, ControlSpec):
            return spec
    raise TypeError(f"{env!r} has no control_spec; agents need a MaglevEMS env or a ControlSpec")


class StateReader:
    """Reads the measured gap error [m] and gap rate [m/s] from an observation.

    The same values as ``spec.observation.decode(obs)``, without building a dict of arrays on
    every step (it sits in the 1 ms control loop).
    """

    def __init__(self, spec: ControlSpec) -> None:
        layout = spec.observation
        self._i_gap = layout.index("gap_error")
        self._i_rate = layout.index("gap_rate")
        self._s_gap = OBSERVATION_FIELDS["gap_error"][0]
        self._s_rate = OBSERVATION_FIELDS["gap_rate"][0]

    def __call__(self, obs: np.ndarray) -> tuple[float, float]:
        """(gap error [m], gap rate [m/s]) of ``obs``."""
        return float(obs[self._i_gap]) * self._s_gap, float(obs[self._i_rate]) * self._s_rate

    def batch(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gap errors [m], gap rates [m/s]), (n,) each, of (n, n_obs) observations."""
        return (obs[:, self._i_gap].astype(np.float64) * self._s_gap,
                obs[:, self._i_rate].astype(np.float64) * self._s_rate)


class CurrentCommand:
    """Maps a coil-current deviation from the operating current [A] to an env action."""

    def __init__(self, spec: ControlSpec) -> None:
        self.operating_current_a = spec.operating_current_a
        self.min_a = spec.current_min_a - spec.operating_current_a
        self.max_a = spec.current_max_a - spec.operating_current_a
        self._inv_scale = 1.0 / spec.action_scale_a

    def clip(self, du_a: float) -> float:
        """The deviation limited to the env's current range [current_min_a, current_max_a]."""
        return self.min_a if du_a < self.min_a else (self.max_a if du_a > self.max_a else du_a)

    def action(self, du_a: float) -> np.ndarray:
        """float32 (1,) action commanding i_op + du_a, clipped to the current range."""
        a = self.clip(du_a) * self._inv_scale
        return np.array([-1.0 if a < -1.0 else (1.0 if a > 1.0 else a)], dtype=np.float32)

    def clip_batch(self, du_a: np.ndarray) -> np.ndarray:
        """``clip`` of each entry of an (n,) array."""
        return np.where(du_a < self.min_a, self.min_a, np.where(du_a > self.max_a, self.max_a, du_a))

    def actions(self, du_a: np.ndarray) -> np.ndarray:
        """``action`` of each entry: the (n,) float32 actions."""
        a = self.clip_batch(du_a) * self._inv_scale
        return np.where(a < -1.0, -1.0, np.where(a > 1.0, 1.0, a)).astype(np.float32)


class ObservationGuard:
    """Recovery from a non-finite reading, the same in every agent (module docstring).

    In ``act``: ``if guard.rejects(e, rate): clear the state; return guard.held()``, and
    ``return guard.hold(action)`` for a good step.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Start an episode: no reading rejected, the held action the operating current."""
        self.bad_observations = 0
        self._last = np.zeros(1, dtype=np.float32)

    def rejects(self, *values: float) -> bool:
        """True (and counted) if any reading is NaN or infinite."""
        if all(math.isfinite(v) for v in values):
            return False
        self.bad_observations += 1
        return True

    def hold(self, action: np.ndarray) -> np.ndarray:
        """Remember ``action`` (to hold it through a bad reading) and return it."""
        self._last = action
        return action

    def held(self) -> np.ndarray:
        """A copy of the last action given (the operating current before the first)."""
        return self._last.copy()


class BatchGuard:
    """``ObservationGuard`` for a batch of episodes, one per slot.

    In ``act_batch``: ``bad = guard.rejects(slots, e, rate)`` (the inputs of the bad slots are
    then to be replaced by zeros and their state cleared), and ``return guard.hold(slots,
    actions, bad)``: the bad slots' last actions, the others' new ones.
    """

    def __init__(self, n_slots: int) -> None:
        self.bad_observations = np.zeros(n_slots, dtype=np.int64)
        self._last = np.zeros(n_slots, dtype=np.float32)

    def rejects(self, slots: np.ndarray, *values: np.ndarray) -> np.ndarray:
        """The (n,) mask of the slots whose reading is NaN or infinite (and counted)."""
        bad = ~np.isfinite(values[0])
        for v in values[1:]:
            bad |= ~np.isfinite(v)
        self.bad_observations[slots] += bad
        return bad

    def hold(self, slots: np.ndarray, actions: np.ndarray, bad: np.ndarray) -> np.ndarray:
        """The actions with each bad slot's last one, remembered for the next bad reading."""
        out = np.where(bad, self._last[slots], actions).astype(np.float32)
        self._last[slots] = out
        return out


def finite_or_zero(bad: np.ndarray, *values: np.ndarray) -> tuple[np.ndarray, ...]:
    """``values`` with the entries of the ``bad`` slots set to 0 (so that no NaN or infinity
    reaches the law's arithmetic; those slots' actions are held anyway)."""
    if not bad.any():
        return values
    return tuple(np.where(bad, 0.0, v) for v in values)


class BatchState:
    """A batch agent's per-slot state: float arrays (``values``, zeros at the start), integer
    counters and a ``BatchGuard``."""

    def __init__(self, n_slots: int, values: tuple[str, ...], counters: tuple[str, ...]) -> None:
        self.guard = BatchGuard(n_slots)
        self.values = {k: np.zeros(n_slots) for k in values}
        self.counters = {k: np.zeros(n_slots, dtype=np.int64) for k in counters}

    def count(self, name: str, slots: np.ndarray, mask: np.ndarray) -> None:
        """Add the (n,) mask to counter ``name`` of ``slots``."""
        self.counters[name][slots] += mask

    def diagnostics(self, slot: int) -> dict[str, float | int]:
        """One slot's counters, then its rejected readings (``bad_observations``)."""
        return {**{k: int(v[slot]) for k, v in self.counters.items()},
                "bad_observations": int(self.guard.bad_observations[slot])}


def measured_disturbance_n(info: dict[str, Any]) -> float:
    """The measured disturbance force [N] a privileged agent reads from ``info``."""
    try:
        return float(info["disturbance_n"])
    except (KeyError, TypeError):
        raise KeyError("a privileged agent needs info['disturbance_n'] on every step "
                       "(pass the env's info to act)") from None


def integrator_held(du_a: Any, limited_a: Any, error: Any) -> Any:
    """Conditional-integration anti-windup: True if the output is saturated and integrating
    ``error`` (with a positive integral gain) would drive it further out of range (floats, or
    (n,) arrays: a mask)."""
    return (limited_a != du_a) & ((du_a - limited_a) * error > 0)
