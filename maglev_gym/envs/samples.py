"""Load and guideway samples at the times the integrators need them, and the batched env's
read-ahead random streams.

``load_sample_times_s`` gives the sample times of ``dynamics.integrate``'s convention for both
envs, so their times agree to the last bit whatever the chunking. The single env keeps a list
per episode; the batched env uses ``FixedLoadTable`` (loads that draw nothing: one table for
every sub-env) or ``SampleChunks`` (one column per sub-env, refilled in chunks and recomputed
for the sub-envs that reset), and ``NormalStreams`` / uniform blocks that read each sub-env's
generator ahead without changing what it draws.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from maglev_gym.dynamics.loads import Load
from maglev_gym.dynamics.track import TrackProfile

UNIFORM_BLOCK = 16
"""Random numbers read ahead per sub-env (see ``NormalStreams`` and the batched env's gaps)."""


def load_sample_times_s(first_step: Any, n_periods: int, n_samples: int, dt_s: float,
                        first_sample: int = 0) -> np.ndarray:
    """Times [s] at which the integrator needs the load over ``n_periods`` control periods.

    Period k needs ``n_samples`` evenly spaced times ``(k + s / (n_samples - 1)) dt``; neighbours
    share their boundary, so periods ``first_step ...`` give ``n_periods (n_samples - 1) + 1``
    times (from index ``first_sample`` on). ``first_step`` is an int, or an (N,) integer array
    giving an (n_times, N) array, one column per env.
    """
    per = n_samples - 1
    j = np.arange(first_sample, n_periods * per + 1)
    if np.ndim(first_step):
        j = j[:, None]
    return (first_step + j // per + (j % per) / per) * dt_s


_CHUNK_STEPS = 32
"""Control periods of load samples computed at once for loads with per-episode parameters (a
reset recomputes the rest of the chunk for the sub-envs that reset, so short chunks keep
frequent resets cheap)."""

def draws_nothing(load: Load) -> bool:
    """True when ``load.draw`` is the base class's and no parameter is a range: then every
    episode has the same parameters and no random number is drawn for them."""
    return type(load).draw is Load.draw and all(low == high for _, low, high in load.ranges)


class FixedLoadTable:
    """Load samples for loads whose parameters never change: one table over the step index,
    shared by all sub-envs; a step gathers each sub-env's samples at its own step."""

    def __init__(self, load: Load, params: dict[str, float], n_forces: int, dt_s: float,
                 n_steps: int) -> None:
        self._load, self._params, self._n_forces, self._dt_s = load, params, n_forces, dt_s
        self._offsets = np.arange(n_forces)[:, None]
        self._bound = 0  # an upper bound on every sub-env's step index
        self._extend(n_steps)

    def _extend(self, n_steps: int) -> None:
        t = load_sample_times_s(0, n_steps, self._n_forces, self._dt_s)
        f = self._load.force_n(t, self._params)
        self._table = np.array(np.broadcast_to(f, t.shape), dtype=float)
        self._n_steps = n_steps

    def initial_n(self, idx: np.ndarray) -> float:
        """The sample at t = 0, the same for every sub-env (``idx``)."""
        return float(self._table[0])

    def restart(self, idx: np.ndarray) -> None:
        """Nothing to do: every sub-env reads the same table at its own step."""
        pass

    def step(self, steps: np.ndarray, restarting: np.ndarray | None) -> np.ndarray:
        """(n_forces, N) samples for the period each sub-env takes now."""
        self._bound += 1
        if self._bound >= self._n_steps:
            self._bound = int(steps.max()) + 1
            if self._bound >= self._n_steps:
                self._extend(2 * self._bound)
        # (a restarting sub-env may sit one period past the table's end: clip, it is discarded)
        return self._table.take(steps * (self._n_forces - 1) + self._offsets, mode="clip")


Sampler = Callable[[np.ndarray, np.ndarray | None], np.ndarray]


class SampleChunks:
    """Per-episode samples (the load with per-episode parameters, or the guideway's acceleration
    or offset under ``track``): one column per sub-env, computed for _CHUNK_STEPS periods at a
    time and recomputed from the next period on at a reset. ``sample(t, idx)`` gives the values at
    the times ``t`` (one column per sub-env of ``idx``; None: all)."""

    def __init__(self, sample: Sampler, n_forces: int, dt_s: float, num_envs: int) -> None:
        self._sample, self._n_forces, self._dt_s = sample, n_forces, dt_s
        self._buffer = np.zeros((_CHUNK_STEPS * (n_forces - 1) + 1, num_envs))
        self._pos = _CHUNK_STEPS  # the chunk position of the next period; refill first

    def initial_n(self, idx: np.ndarray) -> np.ndarray:
        """The samples at t = 0 of the sub-envs ``idx``."""
        return np.array(self._sample(np.zeros((1, len(idx))), idx)[0])

    def restart(self, idx: np.ndarray) -> None:
        """Sub-envs ``idx`` take their episode's first period at the next position."""
        pos = self._pos
        if pos >= _CHUNK_STEPS:
            return  # the refill at the next step starts them at step 0
        per = self._n_forces - 1
        first = np.full(len(idx), -pos, dtype=np.int64)
        t = load_sample_times_s(first, _CHUNK_STEPS, self._n_forces, self._dt_s,
                                first_sample=pos * per)
        self._buffer[pos * per:, idx] = self._sample(t, idx)

    def step(self, steps: np.ndarray, restarting: np.ndarray | None) -> np.ndarray:
        """(n_forces, N) samples for this period; ``restarting`` sub-envs (their result is
        discarded) get their new episode's samples from the next period on."""
        if self._pos >= _CHUNK_STEPS:
            t = load_sample_times_s(steps, _CHUNK_STEPS, self._n_forces, self._dt_s)
            self._buffer = np.array(self._sample(t, None), dtype=float)
            self._pos = 0
        per = self._n_forces - 1
        forces = self._buffer[self._pos * per: self._pos * per + self._n_forces].copy()
        self._pos += 1
        if restarting is not None:
            self.restart(restarting)
        return forces


def load_sampler(load: Load, params: dict[str, np.ndarray]) -> Sampler:
    """A ``Sampler`` of ``load`` with per-sub-env parameters ``params`` ((N,) arrays)."""
    def sample(t_s: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        p = params if idx is None else {k: v[idx] for k, v in params.items()}
        return np.broadcast_to(load.force_n(t_s, p), t_s.shape)
    return sample


def track_sampler(profiles: list[TrackProfile | None], what: str) -> Sampler:
    """Each sub-env's own profile (``what``: ``"offset_m"`` or ``"acceleration_m_s2"``) at its
    column of times: the single env's computation, so the same numbers."""
    def sample(t_s: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        envs = range(t_s.shape[1]) if idx is None else idx.tolist()
        out = np.empty(t_s.shape)
        for m, j in enumerate(envs):
            out[:, m] = getattr(profiles[j], what)(t_s[:, m])
        return out
    return sample


class NormalStreams:
    """Each sub-env's standard normals (sensor noise), read ahead in blocks from its own
    generator. Before a sub-env draws anything else (a reset), ``sync`` rewinds its generator to
    the block's start and redraws only the normals used, so every draw is the single env's."""

    def __init__(self, num_envs: int) -> None:
        self._block = np.zeros((num_envs, UNIFORM_BLOCK))
        self._used = np.full(num_envs, UNIFORM_BLOCK)
        self._states: list[Any] = [None] * num_envs

    def forget(self, j: int) -> None:
        """Sub-env ``j`` has a new generator: nothing read ahead."""
        self._used[j], self._states[j] = UNIFORM_BLOCK, None

    def sync(self, j: int, rng: np.random.Generator) -> None:
        """Before sub-env ``j`` draws anything else: leave ``rng`` where the normals used so far end."""
        state, used = self._states[j], int(self._used[j])
        if state is not None and used < UNIFORM_BLOCK:
            rng.bit_generator.state = state
            rng.standard_normal(used)
        self.forget(j)

    def draw(self, rngs: list[np.random.Generator], skip: np.ndarray) -> np.ndarray:
        """The next normal of every sub-env not in the bool mask ``skip`` (those get 0)."""
        used = self._used
        for j in ((used >= UNIFORM_BLOCK) & ~skip).nonzero()[0].tolist():
            self._states[j] = rngs[j].bit_generator.state
            self._block[j] = rngs[j].standard_normal(UNIFORM_BLOCK)
            used[j] = 0
        take = ~skip
        out = np.where(take, self._block[np.arange(len(used)), np.minimum(used, UNIFORM_BLOCK - 1)],
                       0.0)
        used += take
        return out
