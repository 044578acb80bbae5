"""``MaglevEMS-v0`` batched in numpy: N independent magnets stepped as arrays.

``gym.make_vec("MaglevEMS-v0", num_envs=N, vectorization_mode="vector_entry_point")`` builds
``MaglevEMSVectorEnv``. It takes the single env's options (validated by the same
``EnvSetup``), steps the same plant objects and step rules on (N,) arrays, and with the same
seeds and actions gives the same trajectories as N ``MaglevEMSEnv`` in a ``SyncVectorEnv``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from maglev_gym.dynamics.loads import Load
from maglev_gym.dynamics.mismatch import BatchParams
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.plants import LinearPlant
from maglev_gym.dynamics.track import TrackProfile
from maglev_gym.envs.core import (
    CONTROL_PERIOD_S,
    MAX_EPISODE_STEPS,
    RESET_OPTIONS,
    EnvSetup,
    check_render_mode,
    load_sample_times_s,
)
from maglev_gym.envs.render import draw_magnet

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


Sampler = Callable[[np.ndarray, np.ndarray | None], np.ndarray]


class _ForceChunks:
    """Per-episode samples (the load with per-episode parameters, or the guideway offset and
    rate under ``track``): one column per sub-env, computed for _CHUNK_STEPS periods at a time
    and recomputed from the next period on at a reset. ``sample(t, idx)`` gives the values at
    the times ``t`` (one column per sub-env of ``idx``; None: all)."""

    def __init__(self, sample: Sampler, n_forces: int, dt_s: float, num_envs: int) -> None:
        self._sample, self._n_forces, self._dt_s = sample, n_forces, dt_s
        self._buffer = np.zeros((_CHUNK_STEPS * (n_forces - 1) + 1, num_envs))
        self._pos = _CHUNK_STEPS  # the chunk position of the next period; refill first

    def initial_n(self, idx: np.ndarray) -> np.ndarray:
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


def _load_sampler(load: Load, params: dict[str, np.ndarray]) -> Sampler:
    def sample(t_s: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        p = params if idx is None else {k: v[idx] for k, v in params.items()}
        return np.broadcast_to(load.force_n(t_s, p), t_s.shape)
    return sample


def _track_sampler(profiles: list[TrackProfile | None], rate: bool) -> Sampler:
    """Each sub-env's own profile at its column of times (the single env's computation)."""
    def sample(t_s: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
        envs = range(t_s.shape[1]) if idx is None else idx.tolist()
        out = np.empty(t_s.shape)
        for m, j in enumerate(envs):
            profile = profiles[j]
            out[:, m] = profile.rate_m_s(t_s[:, m]) if rate else profile.offset_m(t_s[:, m])
        return out
    return sample


class _NormalStreams:
    """Each sub-env's standard normals (sensor noise), read ahead in blocks from its own
    generator. Before a sub-env draws anything else (a reset), ``sync`` rewinds its generator to
    the block's start and redraws only the normals used, so every draw is the single env's."""

    def __init__(self, num_envs: int) -> None:
        self._block = np.zeros((num_envs, _UNIFORM_BLOCK))
        self._used = np.full(num_envs, _UNIFORM_BLOCK)
        self._states: list[dict | None] = [None] * num_envs

    def forget(self, j: int) -> None:
        """Sub-env ``j`` has a new generator: nothing read ahead."""
        self._used[j], self._states[j] = _UNIFORM_BLOCK, None

    def sync(self, j: int, rng: np.random.Generator) -> None:
        state, used = self._states[j], int(self._used[j])
        if state is not None and used < _UNIFORM_BLOCK:
            rng.bit_generator.state = state
            rng.standard_normal(used)
        self.forget(j)

    def draw(self, rngs: list[np.random.Generator], skip: np.ndarray) -> np.ndarray:
        """The next normal of every sub-env not in the bool mask ``skip`` (those get 0)."""
        used = self._used
        for j in np.flatnonzero((used >= _UNIFORM_BLOCK) & ~skip).tolist():
            self._states[j] = rngs[j].bit_generator.state
            self._block[j] = rngs[j].standard_normal(_UNIFORM_BLOCK)
            used[j] = 0
        take = ~skip
        out = np.where(take, self._block[np.arange(len(used)), np.minimum(used, _UNIFORM_BLOCK - 1)],
                       0.0)
        used += take
        return out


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
        actuator: str = "current",
        current_loop_bandwidth_hz: float = 200.0,
        voltage_max_v: float = 440.0,
        sensor: dict[str, Any] | None = None,
        mismatch: dict[str, Any] | None = None,
        track: dict[str, Any] | None = None,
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
            reward_effort_weight=reward_effort_weight, actuator=actuator,
            current_loop_bandwidth_hz=current_loop_bandwidth_hz, voltage_max_v=voltage_max_v,
            sensor=sensor, mismatch=mismatch, track=track)
        check_render_mode(render_mode, self.metadata["render_modes"])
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
            self._forces = _ForceChunks(_load_sampler(self.load, self._load_params), n_forces,
                                        self.dt_s, n)
        self._draws_gap = setup.initial_gap_range_m[1] > setup.initial_gap_range_m[0]
        self._init_options(n, n_forces)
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
        self._all_masks = dict.fromkeys(["_" + k for k in setup.info_keys],
                                        _read_only(np.ones(n, dtype=bool)))

    def _init_options(self, n: int, n_forces: int) -> None:
        """State of the realism options (``actuator``, ``sensor``, ``mismatch``, ``track``)."""
        setup = self.setup
        self._realistic = setup.realistic
        self._sensor = setup.make_sensor()
        self._normals = _NormalStreams(n) if self._sensor is not None and self._sensor.noisy \
            else None
        self._profiles: list[TrackProfile | None] = [None] * n
        self._track_w = self._track_wd = None
        if setup.track is not None:
            self._track_w = _ForceChunks(_track_sampler(self._profiles, False), n_forces,
                                         self.dt_s, n)
            self._track_wd = _ForceChunks(_track_sampler(self._profiles, True), n_forces,
                                          self.dt_s, n)
        # the initial gap is the only draw of a reset: read uniforms ahead (_gap_uniforms)
        self._gap_only_draws = self._load_fixed and setup.mismatch is None \
            and setup.track is None and self._normals is None
        self._factors: dict[str, np.ndarray] | None = None
        self._plants: list = []
        if setup.mismatch is not None:
            self._factors = {k: np.full(n, 1.0) for k in setup.mismatch.draw(
                np.random.default_rng(0))}
            self._plants = [setup.plant] * n
        self._load_share: np.ndarray | None = None
        i_op = self.control_spec.operating_current_a
        coil = setup.actuator != "current"
        self._integrator0_v = float(setup.plant.initial_integrator_v(i_op)) if coil else 0.0
        self._voltage0_v = setup.plant.operating_voltage_v if coil else 0.0
        self._position_m = np.full(n, self.params.nominal_gap_m)
        self._magnet_velocity_m_s = np.zeros(n)
        self._integrator_v = np.full(n, self._integrator0_v)
        self._voltage_v = np.full(n, self._voltage0_v)
        self._reading_m = np.full(n, self.params.nominal_gap_m)
        self._observed_rate_m_s = np.zeros(n)
        if self._sensor is not None:
            self._sensor.reset(self._reading_m.copy())

    def _update_plant(self, idx: np.ndarray, factors: list[dict[str, float]]) -> None:
        """The mismatched plants of the sub-envs ``idx`` (their new episodes' ``factors``)."""
        setup = self.setup
        for j, f in zip(idx.tolist(), factors):
            for k, v in f.items():
                self._factors[k][j] = v
            if isinstance(setup.plant, LinearPlant):
                self._plants[j] = setup.episode_plant(f)
        if isinstance(setup.plant, LinearPlant):
            self.plant = LinearPlant.stacked(self._plants)
        else:
            self.plant = dataclasses.replace(
                setup.plant, params=BatchParams.build(self.params, self._factors))
        self._load_share = self._factors["load_share"]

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
        if self._gap_only_draws and not self._draws_gap:
            gaps = np.full(len(idx), setup.initial_gap_m(0.0))
        elif self._gap_only_draws:
            gaps = setup.initial_gap_m(self._gap_uniforms(idx))
        else:  # the load or an option draws too: in the single env's order, sub-env by sub-env
            gaps = np.empty(len(idx))
            rngs, load_params = self._rngs, self._load_params
            fixed_load = self._load_fixed
            factors = []
            for m, j in enumerate(idx.tolist()):
                rng = rngs[j]
                if self._normals is not None:
                    self._normals.sync(j, rng)
                gaps[m] = setup.draw_initial_gap_m(rng)
                drawn = self.load.draw(rng)
                if not fixed_load:
                    for k, v in drawn.items():
                        load_params[k][j] = v
                f, self._profiles[j] = setup.draw_realism(rng)
                factors.append(f)
            if self._factors is not None:
                self._update_plant(idx, factors)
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
                if self._normals is not None:
                    self._normals.forget(j)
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
        if self._realistic:
            self._start_options(idx, gaps, vels)
        self._autoreset[idx] = False
        false = np.zeros(n, dtype=bool)
        info = self._info(false, false, false, self._all_masks if mask is None
                          else dict.fromkeys(self._all_masks, mask.copy()))
        return self._observation(), info

    def _start_options(self, idx: np.ndarray, gaps: np.ndarray, vels: np.ndarray) -> None:
        """The options' state of new episodes in sub-envs ``idx`` (as the single env's reset)."""
        w0 = wd0 = 0.0
        if self._track_w is not None:
            self._track_w.restart(idx)
            self._track_wd.restart(idx)
            w0, wd0 = self._track_w.initial_n(idx), self._track_wd.initial_n(idx)
        # New arrays: the previous ones were handed out in info.
        for name in ("_position_m", "_magnet_velocity_m_s", "_integrator_v", "_voltage_v",
                     "_reading_m", "_observed_rate_m_s"):
            setattr(self, name, getattr(self, name).copy())
        self._position_m[idx] = gaps + w0
        self._magnet_velocity_m_s[idx] = vels + wd0
        self._current_a[idx] = self.control_spec.operating_current_a
        self._integrator_v[idx] = self._integrator0_v
        self._voltage_v[idx] = self._voltage0_v
        self._reading_m[idx] = gaps
        self._observed_rate_m_s[idx] = vels
        if self._sensor is not None:
            self._sensor.reset_at(idx, gaps)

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
        if self._realistic:
            return self._step_options(a)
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
        touchdown, lost, terminated, truncated = self._episode_ends(gap, steps)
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

    def _step_options(self, a: np.ndarray):
        """``step`` under the realism options (the same rules as ``MaglevEMSEnv``'s)."""
        setup, params = self.setup, self.params
        z0, i_op = params.nominal_gap_m, self.control_spec.operating_current_a
        steps, restart = self._steps, self._autoreset
        y, vy = self._position_m, self._magnet_velocity_m_s
        i, ui = self._current_a, self._integrator_v
        idx = None
        if restart.any():
            # NEXT_STEP autoreset: these sub-envs ignore their action and start a new episode.
            # They are stepped with the others from a safe state, then overwritten.
            idx = np.flatnonzero(restart)
            gaps0, vels0 = self._draw_resets(idx, None)
        forces = self._forces.step(steps, idx)
        w = wd = None
        if self._track_w is not None:
            w, wd = self._track_w.step(steps, idx), self._track_wd.step(steps, idx)
        if idx is not None:
            y = np.where(restart, z0 + (0.0 if w is None else w[0]), y)
            vy = np.where(restart, 0.0 if wd is None else wd[0], vy)
            i = np.where(restart, i_op, i)
            ui = np.where(restart, self._integrator0_v, ui)
        command, applied = setup.actuator_command(a, np.minimum, np.maximum)
        e_prev = self._reading_m - z0
        y, vy, i, ui, u = setup.advance(self.plant, y, vy, i, ui, applied, forces, w, wd,
                                        self._load_share)
        gap, rate = setup.gap_and_rate(y, vy, w, wd)
        i = np.where(np.isfinite(i), i, 0.0)
        noise = None if self._normals is None else self._normals.draw(self._rngs, restart)
        reading, observed_rate = setup.sense(self._sensor, gap, rate, self._reading_m,
                                             self._observed_rate_m_s, noise)
        self._position_m = gap + (0.0 if w is None else w[-1])
        self._magnet_velocity_m_s = rate + (0.0 if wd is None else wd[-1])
        self._gap_m, self._velocity_m_s = np.array(gap, dtype=float), np.array(rate, dtype=float)
        self._current_a, self._integrator_v = np.array(i, dtype=float), np.array(ui, dtype=float)
        self._voltage_v = np.full(self.num_envs, 0.0) if u is None else np.array(u, dtype=float)
        self._reading_m = np.array(reading, dtype=float)
        self._observed_rate_m_s = np.array(observed_rate, dtype=float)
        self._disturbance_n = forces[-1].copy()
        self._steps = steps = steps + 1
        integral = self._integral_m_s + 0.5 * (e_prev + self._reading_m - z0) * self.dt_s
        if idx is not None:
            self._gap_m[idx], self._velocity_m_s[idx] = gaps0, vels0
            self._disturbance_n[idx] = self._forces.initial_n(idx)
            steps[idx] = 0
            integral[idx] = 0.0
            self._start_options(idx, gaps0, vels0)
        self._integral_m_s = integral
        gap = self._gap_m
        touchdown, lost, terminated, truncated = self._episode_ends(gap, steps)
        reward = setup.reward(gap - z0, self._current_a, np.minimum)
        saturated = command != applied
        if idx is not None:  # (their gap is inside the limits and their step 0: not ended)
            reward[idx] = 0.0
            saturated[idx] = False
        self._autoreset = terminated | truncated
        info = self._info(touchdown, lost, saturated, self._all_masks)
        return self._observation(), reward, terminated, truncated, info

    def _episode_ends(self, gap: np.ndarray, steps: np.ndarray):
        """(touchdown, lost, terminated, truncated) per sub-env after a step."""
        touchdown = gap <= self.params.gap_min_m
        lost = gap >= self.params.gap_max_m
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
        else:
            truncated = steps >= self.max_episode_steps
        return touchdown, lost, touchdown | lost, truncated

    # -- outputs -----------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        if self._realistic:  # the observation reads the sensor
            gap, rate = self._reading_m, self._observed_rate_m_s
        else:
            gap, rate = self._gap_m, self._velocity_m_s
        values = self.setup.observation_values(gap, rate, self._disturbance_n,
                                               self._integral_m_s, np.minimum, np.maximum)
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
        if self._realistic:
            for state in (self._voltage_v, self._reading_m, self._position_m):
                state.flags.writeable = False
            felt = self._disturbance_n if self._load_share is None \
                else self._load_share * self._disturbance_n
            w = None if self._track_w is None else self._position_m - self._gap_m
            info = self.setup.realism_info(
                info, self.plant.acceleration_m_s2(self._gap_m, self._current_a, felt),
                self._voltage_v, self._reading_m, w)
        info.update(masks)
        return info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per sub-env with ``render_mode="rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        p = self.params
        return tuple(draw_magnet(float(g), p.nominal_gap_m, p.gap_max_m, p.gap_band_m, float(d))
                     for g, d in zip(self._gap_m, self._disturbance_n))
