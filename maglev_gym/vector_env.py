"""``MaglevEMS-v0`` batched in numpy: N independent magnets stepped as arrays.

``gym.make_vec("MaglevEMS-v0", num_envs=N, vectorization_mode="vector_entry_point")`` builds
``MaglevEMSVectorEnv``. It takes the single env's options (validated by the same
``EnvSetup``), steps the same plant objects and step rules on (N,) arrays, and with the same
seeds and actions gives the same trajectories as N ``MaglevEMSEnv`` in a ``SyncVectorEnv``.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from maglev_gym.core import (
    CONTROL_PERIOD_S,
    INFO_KEYS,
    MAX_EPISODE_STEPS,
    RESET_OPTIONS,
    EnvSetup,
    load_sample_times_s,
)
from maglev_gym.loads import Load
from maglev_gym.params import MagnetParams
from maglev_gym.render import draw_magnet

_CHUNK_STEPS = 32
"""Control periods of load samples computed at once for loads with per-episode parameters (a
reset recomputes the rest of the chunk for the sub-envs that reset, so short chunks keep
frequent resets cheap)."""

_UNIFORM_BLOCK = 16
"""Uniform draws read ahead per sub-env for the initial gap (see ``_gap_uniforms``)."""


def _draws_nothing(load: Load) -> bool:
    """True when ``load.draw`` is the base class's and no parameter is a range: then every
    episode has the same parameters and no random number is drawn for them."""
    if type(load).draw is not Load.draw:
        return False
    for f in fields(load):
        value = getattr(load, f.name)
        if isinstance(value, tuple) and value[0] != value[1]:
            return False
    return True


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class _ForceTable:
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

    def initial_n(self, idx: np.ndarray) -> np.ndarray:
        return np.full(len(idx), self._table[0])

    def restart(self, idx: np.ndarray) -> None:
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


class _ForceChunks:
    """Load samples for loads with per-episode parameters: one column per sub-env, computed
    for _CHUNK_STEPS periods at a time and recomputed from the next period on at a reset."""

    def __init__(self, load: Load, params: dict[str, np.ndarray], n_forces: int,
                 dt_s: float, num_envs: int) -> None:
        self._load, self._params, self._n_forces, self._dt_s = load, params, n_forces, dt_s
        self._buffer = np.zeros((_CHUNK_STEPS * (n_forces - 1) + 1, num_envs))
        self._pos = _CHUNK_STEPS  # the chunk position of the next period; refill first

    def _force_n(self, t_s: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        params = self._params if idx is None else {k: v[idx] for k, v in self._params.items()}
        return np.broadcast_to(self._load.force_n(t_s, params), t_s.shape)

    def initial_n(self, idx: np.ndarray) -> np.ndarray:
        return np.array(self._force_n(np.zeros(len(idx)), idx))

    def restart(self, idx: np.ndarray) -> None:
        """Sub-envs ``idx`` take their episode's first period at the next position."""
        pos = self._pos
        if pos >= _CHUNK_STEPS:
            return  # the refill at the next step starts them at step 0
        per = self._n_forces - 1
        first = np.full(len(idx), -pos, dtype=np.int64)
        t = load_sample_times_s(first, _CHUNK_STEPS, self._n_forces, self._dt_s,
                                first_sample=pos * per)
        self._buffer[pos * per:, idx] = self._force_n(t, idx)

    def step(self, steps: np.ndarray, restarting: np.ndarray | None) -> np.ndarray:
        """(n_forces, N) samples for this period; ``restarting`` sub-envs (their result is
        discarded) get their new episode's samples from the next period on."""
        if self._pos >= _CHUNK_STEPS:
            t = load_sample_times_s(steps, _CHUNK_STEPS, self._n_forces, self._dt_s)
            self._buffer = np.array(self._force_n(t, None), dtype=float)
            self._pos = 0
        per = self._n_forces - 1
        forces = self._buffer[self._pos * per: self._pos * per + self._n_forces].copy()
        self._pos += 1
        if restarting is not None:
            self.restart(restarting)
        return forces


class MaglevEMSVectorEnv(VectorEnv):
    """N copies of ``MaglevEMSEnv`` (see its docstring for the physics, spaces and reward).

    Arguments: ``num_envs`` and ``max_episode_steps`` (default 10 000, the registered time limit;
    ``None`` for none), then every argument of ``MaglevEMSEnv`` with the same defaults.

    * Spaces: ``single_observation_space`` / ``single_action_space`` are the single env's;
      ``observation_space`` is (N, n_obs) float32, ``action_space`` (N, 1) float32.
    * Autoreset: Gymnasium's default ``AutoresetMode.NEXT_STEP``. The step that ends an episode
      returns its last observation; the next ``step`` ignores that sub-env's action and returns
      its reset observation, reward 0, terminated and truncated False, and its reset info.
    * Seeding: ``reset(seed=s)`` seeds sub-env j with ``s + j`` (a list gives one seed each),
      like ``SyncVectorEnv``; each sub-env draws from its own generator in the single env's
      order, so sub-env j matches ``gym.make("MaglevEMS-v0", ...)`` reset with ``seed=s + j``.
    * ``info``: the single env's keys (``core.INFO_KEYS``) as (N,) arrays, each with its
      ``"_key"`` mask as ``SyncVectorEnv`` writes them. The arrays are read-only (some are the
      env's state); copy them to change them.
    * ``reset(options=...)``: ``gap_m`` and ``velocity_m_s`` (a number for all sub-envs or an
      (N,) array), and ``reset_mask``, an (N,) bool array of the sub-envs to reset; the others
      keep running, and the info masks are the reset mask.

    >>> import gymnasium as gym, maglev_gym
    >>> envs = gym.make_vec("MaglevEMS-v0", num_envs=256, vectorization_mode="vector_entry_point")
    >>> obs, info = envs.reset(seed=0)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        plant: str = "nonlinear",
        load: str | Load = "steady",
        load_kwargs: dict[str, Any] | None = None,
        observe_disturbance: bool = False,
        observe_integral: bool = False,
        params: MagnetParams | dict | None = None,
        dt_s: float = CONTROL_PERIOD_S,
        substeps: int = 2,
        initial_gap_offset_m: float | tuple[float, float] = 0.0005,
        reward_gap_scale_m: float = 0.002,
        reward_effort_weight: float = 0.1,
        render_mode: str | None = None,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool)
                or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, "
                             f"got {max_episode_steps!r}")
        self.setup = setup = EnvSetup.build(
            plant=plant, load=load, load_kwargs=load_kwargs,
            observe_disturbance=observe_disturbance, observe_integral=observe_integral,
            params=params, dt_s=dt_s, substeps=substeps,
            initial_gap_offset_m=initial_gap_offset_m, reward_gap_scale_m=reward_gap_scale_m,
            reward_effort_weight=reward_effort_weight)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.params = setup.params
        self.dt_s = setup.dt_s
        self.plant = setup.plant
        self.load = setup.load
        self.control_spec = setup.control_spec
        self.single_observation_space = setup.observation_space()
        self.single_action_space = setup.action_space()
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

        n_forces = self.plant.n_force_samples
        self._load_fixed = _draws_nothing(self.load)
        self._load_params: dict[str, Any] = self.load.draw(np.random.default_rng(0))
        if self._load_fixed:
            table_steps = min(self.max_episode_steps or 1024, 1 << 16)
            self._forces = _ForceTable(self.load, self._load_params, n_forces, self.dt_s,
                                       table_steps)
        else:
            self._load_params = {k: np.full(n, v) for k, v in self._load_params.items()}
            self._forces = _ForceChunks(self.load, self._load_params, n_forces, self.dt_s, n)
        self._draws_gap = setup.initial_gap_range_m[1] > setup.initial_gap_range_m[0]
        self._rngs: list[np.random.Generator] | None = None
        self._seeds: list[int | None] = [None] * n
        self._uniforms = np.zeros((n, _UNIFORM_BLOCK))
        self._uniforms_used = np.full(n, _UNIFORM_BLOCK)
        self._gap_m = np.full(n, self.params.nominal_gap_m)
        self._velocity_m_s = np.zeros(n)
        self._current_a = np.full(n, self.plant.operating_current_a)
        self._disturbance_n = np.zeros(n)
        self._integral_m_s = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._all_masks = dict.fromkeys(["_" + k for k in INFO_KEYS],
                                        _read_only(np.ones(n, dtype=bool)))

    # -- seeding -----------------------------------------------------------------------------
    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The sub-envs' generators (one each, like ``SyncVectorEnv``)."""
        if self._rngs is None:
            raise AttributeError("the generators are created by reset(); call it first")
        return tuple(self._rngs)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        """The seed each sub-env was last reset with (-1 where none was given, as Gymnasium)."""
        return tuple(self._seeds)

    def _seed_list(self, seed: int | list[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + j for j in range(n)]
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed must be None, an int or a list of {n} seeds, got {len(seeds)}")
        return seeds

    # -- resets ------------------------------------------------------------------------------
    def _gap_uniforms(self, idx: np.ndarray) -> np.ndarray:
        """The next uniform draw of each sub-env in ``idx``, read ahead in blocks.

        When the load draws nothing, the initial gap is a sub-env's only draw per episode, so
        ``rng.random(block)`` gives the very numbers ``block`` single-env resets would draw.
        """
        used = self._uniforms_used[idx]
        empty = used >= _UNIFORM_BLOCK
        if empty.any():
            for m in np.flatnonzero(empty).tolist():
                j = int(idx[m])
                self._uniforms[j] = self._rngs[j].random(_UNIFORM_BLOCK)
                used[m] = 0
        self._uniforms_used[idx] = used + 1
        return self._uniforms[idx, used]

    def _draw_resets(self, idx: np.ndarray, options: dict | None) -> tuple[np.ndarray, np.ndarray]:
        """Initial (gap_m, velocity_m_s) of new episodes in sub-envs ``idx``, drawn as the
        single env's reset draws them (its load parameters too)."""
        setup = self.setup
        if not self._draws_gap:
            gaps = np.full(len(idx), setup.initial_gap_m(0.0))
        elif self._load_fixed:
            gaps = setup.initial_gap_m(self._gap_uniforms(idx))
        else:  # the load draws too: draw in the single env's order, sub-env by sub-env
            gaps = np.empty(len(idx))
            rngs, load_params = self._rngs, self._load_params
            for m, j in enumerate(idx.tolist()):
                gaps[m] = setup.draw_initial_gap_m(rngs[j])
                for k, v in self.load.draw(rngs[j]).items():
                    load_params[k][j] = v
        vels = np.zeros(len(idx))
        if options:
            per_env = {k: np.broadcast_to(np.asarray(v, dtype=float), (self.num_envs,))[idx]
                       for k, v in options.items()}
            for m in range(len(idx)):
                gaps[m], vels[m] = setup.initial_state(
                    float(gaps[m]), {k: float(v[m]) for k, v in per_env.items()})
        return gaps, vels

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        """Reset every sub-env (or those in ``options["reset_mask"]``); see the class doc."""
        n = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: "
                             f"{[*RESET_OPTIONS, 'reset_mask']}")
        if mask is None:
            idx = np.arange(n)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},)")
            idx = np.flatnonzero(mask)
        for k, v in options.items():
            if np.ndim(v) not in (0, 1) or (np.ndim(v) == 1 and len(v) != n):
                raise ValueError(f"options[{k!r}] must be a number or an array of shape ({n},)")
        seeds = self._seed_list(seed)
        if self._rngs is None:
            if mask is not None:
                raise ValueError("the first reset must reset every sub-env (no reset_mask)")
            self._rngs = [None] * n  # type: ignore[list-item]
        for j in idx.tolist():
            if seeds[j] is not None or self._rngs[j] is None:
                self._rngs[j], seed_used = seeding.np_random(seeds[j])
                self._seeds[j] = seeds[j] if seeds[j] is not None else seed_used
                self._uniforms_used[j] = _UNIFORM_BLOCK
        gaps, vels = self._draw_resets(idx, options)
        # New arrays: the previous ones were handed out in info.
        self._gap_m, self._velocity_m_s = self._gap_m.copy(), self._velocity_m_s.copy()
        self._current_a, self._disturbance_n = self._current_a.copy(), self._disturbance_n.copy()
        self._gap_m[idx], self._velocity_m_s[idx] = gaps, vels
        self._current_a[idx] = self.plant.operating_current_a
        self._disturbance_n[idx] = self._forces.initial_n(idx)
        self._integral_m_s[idx] = 0.0
        self._steps[idx] = 0
        self._forces.restart(idx)
        self._autoreset[idx] = False
        false = np.zeros(n, dtype=bool)
        info = self._info(false, false, false, self._all_masks if mask is None
                          else dict.fromkeys(self._all_masks, mask.copy()))
        return self._observation(), info

    # -- step --------------------------------------------------------------------------------
    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 1):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1), got {a.shape}")
        a = a[:, 0]
        if not math.isfinite(np.add.reduce(a)) and not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        setup, params = self.setup, self.params
        z0 = params.nominal_gap_m
        gap, vel, steps = self._gap_m, self._velocity_m_s, self._steps
        restart = self._autoreset
        idx = None
        if restart.any():
            # NEXT_STEP autoreset: these sub-envs ignore their action and start a new episode.
            # They are stepped with the others from a safe state, then overwritten.
            idx = np.flatnonzero(restart)
            gaps0, vels0 = self._draw_resets(idx, None)
            gap = np.where(restart, z0, gap)
            vel = np.where(restart, 0.0, vel)
        forces = self._forces.step(steps, idx)

        command, current = setup.coil_current_a(a, np.minimum, np.maximum)
        e_prev = gap - z0
        gap, vel = self.plant.step(gap, vel, current, forces)
        if not math.isfinite(np.add.reduce(gap) + np.add.reduce(vel)):
            gap, vel = setup.finite_state(gap, vel)  # guard: never leak NaN or inf
        dist = forces[-1].copy()
        steps = steps + 1
        if idx is not None:
            gap[idx], vel[idx] = gaps0, vels0
            current[idx] = self.plant.operating_current_a
            dist[idx] = self._forces.initial_n(idx)
            steps[idx] = 0
        e = gap - z0
        integral = self._integral_m_s + 0.5 * (e_prev + e) * self.dt_s
        touchdown = gap <= params.gap_min_m
        lost = gap >= params.gap_max_m
        terminated = touchdown | lost
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            truncated = steps >= self.max_episode_steps
        reward = setup.reward(e, current, np.minimum)
        saturated = command != current
        if idx is not None:  # (their gap is inside the limits and their step 0: not ended)
            integral[idx] = 0.0
            reward[idx] = 0.0
            saturated[idx] = False
        self._gap_m, self._velocity_m_s, self._current_a = gap, vel, current
        self._disturbance_n, self._integral_m_s, self._steps = dist, integral, steps
        self._autoreset = terminated | truncated
        info = self._info(touchdown, lost, saturated, self._all_masks)
        return self._observation(), reward, terminated, truncated, info

    # -- outputs -----------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        values = self.setup.observation_values(self._gap_m, self._velocity_m_s,
                                               self._disturbance_n, self._integral_m_s,
                                               np.minimum, np.maximum)
        obs = np.empty((self.num_envs, len(values)), dtype=np.float32)
        for j, v in enumerate(values):
            obs[:, j] = v
        return obs

    def _info(self, touchdown: np.ndarray, lost: np.ndarray, saturated: np.ndarray,
              masks: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        for state in (self._gap_m, self._velocity_m_s, self._current_a, self._disturbance_n):
            state.flags.writeable = False
        info = self.setup.info(self._gap_m, self._velocity_m_s, self._current_a,
                               self._disturbance_n, self._steps, touchdown, lost, saturated)
        info.update(masks)
        return info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per sub-env with ``render_mode="rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        p = self.params
        return tuple(draw_magnet(float(g), p.nominal_gap_m, p.gap_max_m, p.gap_band_m, float(d))
                     for g, d in zip(self._gap_m, self._disturbance_n))
