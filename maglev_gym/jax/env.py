"""The functional JAX env: ``envs.core.Core``'s step, with JAX ops, inside pure functions.

``MaglevJaxEnv`` holds what is static (the validated options, the stage choice, the episode
length, the dtype); ``EnvParams`` (a pytree) what may be traced or differentiated; ``EnvState``
(a pytree) one env's state between two control periods. ``reset``/``step`` take one env (batch
them with ``jax.vmap``) and work under ``jax.jit`` and ``jax.lax.scan``.

Per step: the load (and guideway) samples at the period's sample times
(``envs.samples.load_sample_times_s``' formula), the episode's plant from ``EnvParams``' magnet
and the episode's mismatch factors, then ``Core.step`` (actuator -> plant -> guards -> sensor
-> integral, reward, flags) on a ``State`` of JAX values, the sensor's delay line held in the
state (``EnvState.sensor_line``).
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any, NamedTuple, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

from maglev_gym.dynamics.integrate import ZOHStep
from maglev_gym.dynamics.loads import LOADS
from maglev_gym.dynamics.magnet import LinearModel
from maglev_gym.dynamics.mismatch import BatchParams, Mismatch
from maglev_gym.dynamics.mismatch import _bounds as factor_bounds
from maglev_gym.dynamics.plants import LinearPlant, Plant, with_params
from maglev_gym.dynamics.sensors import difference_rate_m_s, noisy_quantized
from maglev_gym.dynamics.track import TrackProfile
from maglev_gym.envs.core import Core, EpisodeDraw, State
from maglev_gym.envs.options import MAX_EPISODE_STEPS, EnvOptions
from maglev_gym.jax.ops import JaxOps, fast_numpy
from maglev_gym.jax.ops import cos as fast_cos

MISMATCH_FIELDS = tuple(f.name for f in fields(Mismatch))
FLAG_KEYS = ("gap_constraint_violated", "current_saturated", "touchdown", "levitation_lost")
"""The bool entries of ``info`` (the others are floats of the env's dtype)."""

_STATE_FLOATS = ("gap_m", "velocity_m_s", "current_a", "integrator_v", "voltage_v", "reading_m",
                 "observed_rate_m_s", "disturbance_n", "integral_m_s", "track_offset_m")
_ZOH_FIELDS = ("ad", "bd", "g0", "gm", "g1")


class EnvParams(NamedTuple):
    """What may be traced, vmapped or differentiated (a pytree).

    ``mass_kg``, ``pole_area_m2``, ``turns``: the simulated magnet before the episode's mismatch
    factors (by default the options' ``params``; the env's action, limits and reward keep the
    nominal magnet of the options, as the numpy env's ``control_spec`` does). ``load_low`` /
    ``load_high``: each load parameter's draw range (equal ends: fixed); ``mismatch_low`` /
    ``mismatch_high``: the factors' ranges (empty without ``mismatch``); the reward weights;
    ``sensor_noise_std_m`` (used when the options' sensor is noisy).
    """

    mass_kg: Any
    pole_area_m2: Any
    turns: Any
    load_low: dict
    load_high: dict
    mismatch_low: dict
    mismatch_high: dict
    reward_gap_scale_m: Any
    reward_effort_weight: Any
    sensor_noise_std_m: Any


class EnvState(NamedTuple):
    """One env between two control periods (a pytree): ``envs.core.State``'s entries, the
    episode's draws (load parameters, mismatch factors, the guideway's frequencies and phases),
    the sensor's delay line (buffer, head) and the episode's linear plant (model stiffnesses
    and step coefficients, computed at reset; empty for the other plants)."""

    gap_m: Any
    velocity_m_s: Any
    current_a: Any
    integrator_v: Any
    voltage_v: Any
    reading_m: Any
    observed_rate_m_s: Any
    disturbance_n: Any
    integral_m_s: Any
    steps: Any
    track_offset_m: Any
    load_params: dict
    factors: dict
    track: tuple
    sensor_line: tuple
    linear: tuple


class _LineSensor:
    """The options' gap sensor for the core's checks; its delay line lives in the state."""

    def __init__(self, noisy: bool) -> None:
        self.noisy = noisy

    @staticmethod
    def reset(value: Any) -> Any:
        """Nothing to fill here (``JaxCore.start`` fills the state's delay line)."""
        return value


class JaxCore(Core):
    """``Core`` with JAX ops and guards; the sensor's delay line in ``State.sensor_line``."""

    xp = jnp

    def __init__(self, options: EnvOptions) -> None:
        """Validate ``options`` as the numpy env does; refuse what the JAX backend cannot run."""
        super().__init__(options, batched=True, ops=JaxOps)
        if type(self.load) not in LOADS.values():
            raise ValueError(f"maglev_gym.jax runs the built-in loads {sorted(LOADS)} (a load "
                             f"given by name); got a custom Load {self.load!r}, whose force_n "
                             f"may not be written for jax.numpy")
        if self.sensor is not None:
            self.sensor = _LineSensor(self.sensor.noisy)  # type: ignore[assignment]
        self.noise_std_m: Any = 0.0 if self.sensor_options is None \
            else self.sensor_options.gap_noise_std_m

    def bound(self, params: EnvParams) -> JaxCore:
        """This core with ``params``' reward weights and sensor noise (inside a trace)."""
        c = copy.copy(self)
        c.reward_gap_scale_m = params.reward_gap_scale_m
        c.reward_effort_weight = params.reward_effort_weight
        c.noise_std_m = params.sensor_noise_std_m
        c.sense = c._sense if self.sense is not None else None
        return c

    def start(self, s: State, idx: Any, gap_m: Any, velocity_m_s: Any, disturbance_n: Any,
              track_offset_m: Any = 0.0) -> None:
        """``Core.start``, then the delay line filled with the start gap."""
        super().start(s, idx, gap_m, velocity_m_s, disturbance_n, track_offset_m)
        assert idx is None
        d = 0 if self.sensor_options is None else self.sensor_options.delay_steps
        s.sensor_line = (jnp.full(d + 1, gap_m), jnp.zeros((), jnp.int32)) if d else ()

    def _sense(self, s: State, gap_m: Any, rate_m_s: Any, noise: Any) -> tuple[Any, Any]:
        """``Core._sense`` with the delay line of ``sensors.Sensor.read`` in the state."""
        assert self.sensor_options is not None
        d = self.sensor_options.delay_steps
        value = gap_m
        if d:
            buffer, head = s.sensor_line
            buffer = buffer.at[head].set(gap_m)
            head = (head + 1) % (d + 1)
            value = buffer[head]  # the oldest entry: x_{k-d}
            s.sensor_line = (buffer, head)
        reading = noisy_quantized(value, self.noise_std_m, noise,
                                  self.sensor_options.gap_quantization_m)
        return reading, difference_rate_m_s(s.observed_rate_m_s, s.reading_m, reading,
                                            self.dt_s, self._alpha)


def _prefix_consistent(key: Any) -> bool:
    """Whether ``jax.random.uniform(key, (n,))[:m]`` equals ``uniform(key, (m,))``: threefry
    keys under ``jax_threefry_partitionable`` (JAX's default since 0.5), whose bits at an index
    depend on the key and that index alone."""
    partitionable = bool(jax.config.jax_threefry_partitionable)  # type: ignore[attr-defined]
    return partitionable and str(jax.random.key_impl(key)) == "threefry2x32"


def _varies(low: Any, high: Any) -> bool:
    """False only for a range known at trace time to have equal ends (a fixed value)."""
    known = (int, float, np.number, np.ndarray)
    return not (isinstance(low, known) and isinstance(high, known)
                and np.ndim(low) == 0 and float(low) == float(high))


def _drawn(draws_gap: bool, params: EnvParams, names: tuple, n_track: int) -> int:
    """How many of ``draw_episode``'s uniforms are needed: up to the last entry that varies
    (the gap's, then the load's and the factors' in ``names``' order, then the guideway's
    ``n_track``, which always do)."""
    if n_track:
        return 1 + len(names) + n_track
    ranges = {"load": (params.load_low, params.load_high),
              "factor": (params.mismatch_low, params.mismatch_high)}
    varying = [draws_gap] + [_varies(ranges[p][0][n], ranges[p][1][n]) for p, n in names]
    return max((i + 1 for i, v in enumerate(varying) if v), default=0)


class _Settled:
    """A plant whose ``step`` result passes ``lax.optimization_barrier``: XLA computes the
    period's integration once and reads it, instead of computing it again inside the fusion of
    each value that depends on it (the state's entries, the reward, the flags, the auto-reset's
    selects): 1.1-1.4x the scan, the same numbers (research log, "Settled integration")."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def step(self, *args: Any) -> tuple:
        """``plant.step(*args)``, behind the barrier."""
        return jax.lax.optimization_barrier(self.plant.step(*args))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plant, name)


F = TypeVar("F", bound=Callable[..., Any])


def _scoped(method: F) -> F:
    """Run ``method`` of a float64 env in JAX's 64-bit mode (scoped to the call); refuse a
    transformed call (jit, scan, vmap, grad) traced with the mode off (class docstring)."""
    @functools.wraps(method)
    def run(self: MaglevJaxEnv, *args: Any, **kwargs: Any) -> Any:
        if not self.x64 or jax.config.jax_enable_x64:  # type: ignore[attr-defined]
            return method(self, *args, **kwargs)
        leaves = jax.tree_util.tree_leaves((args, kwargs))
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            raise ValueError("a float64 maglev_gym.jax env was transformed (jit, scan, vmap, "
                             "grad) with JAX's 64-bit mode off: run the transformation inside "
                             "`with maglev_gym.jax.x64():`, or make(dtype='float32')")
        with jax.enable_x64(True):
            return method(self, *args, **kwargs)
    return run  # type: ignore[return-value]


class MaglevJaxEnv:
    """``MaglevEMS-v0`` as pure JAX functions (gymnax style; module docstring).

    ``reset(key, params) -> (obs, state)``; ``step(key, state, action, params) -> (obs, state,
    reward, done, info)`` with auto-reset: when the step ends the episode (``terminated``:
    touch-down or loss of levitation; ``truncated``: ``max_episode_steps`` periods, as the
    registered ``TimeLimit``), the returned ``obs`` and ``state`` are those of a new episode
    drawn from ``key``, while ``reward`` and ``info`` are the ending step's (``info`` holds the
    numpy env's keys plus ``terminated``, ``truncated`` and ``final_observation``).
    ``transition`` is the step without draws or reset (its noise given), ``start`` the reset
    from given draws: the parity tests feed both the numpy env's draws.

    Precision: float64 by default, ``dtype="float32"`` on request; results are arrays of that
    dtype. A float64 env never changes JAX's global setting: called directly, each method runs
    in the 64-bit mode scoped to the call (``jax.enable_x64`` as a context manager); a
    transformed call (``jit``, ``scan``, ``vmap``, ``grad``: traced, then compiled when called)
    must be run inside ``with maglev_gym.jax.x64():`` (or with the global mode on), because JAX
    compiles a traced program in the mode of the call site; traced without it, the env refuses
    in one line. A float32 env runs in whatever mode the caller has, in float32 either way
    (the same numbers).
    """

    def __init__(self, options: EnvOptions, max_episode_steps: int = MAX_EPISODE_STEPS,
                 dtype: Any = "float64") -> None:
        """Validate ``options`` (a ``ValueError`` naming the option), the length and dtype."""
        if str(np.dtype(dtype) if dtype in ("float32", "float64", np.float32, np.float64)
               else dtype) not in ("float32", "float64"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) \
                or not 1 <= max_episode_steps <= 2**31 - 2:
            raise ValueError(f"max_episode_steps must be an int in [1, {2**31 - 2}], "
                             f"got {max_episode_steps!r}")
        self.options = options
        self.core = core = JaxCore(options)
        self.dtype = np.dtype(dtype)
        self.x64 = self.dtype == np.float64
        self.max_episode_steps = max_episode_steps
        self.control_spec = core.control_spec
        self.observation_space = core.observation_space()
        self.action_space = core.action_space()
        self.info_keys = core.info_keys
        self._linear = isinstance(core.plant, LinearPlant)
        self._draws_gap = core.initial_gap_range_m[1] > core.initial_gap_range_m[0]
        self._noisy = core.sensor is not None and core.sensor.noisy
        n = core.n_force_samples
        per = n - 1
        self._sample_steps = np.arange(n) // per
        self._sample_fractions = (np.arange(n) % per) / per
        self._track_edges = self._track_amp = None
        if core.track is not None:
            self._track_edges, self._track_amp = core.track.components()

    @property
    def num_actions(self) -> int:
        """The action's size (1: the normalized command)."""
        return 1

    def default_params(self) -> EnvParams:
        """The options' values as ``EnvParams`` (floats; pass arrays to vmap or trace them)."""
        core = self.core
        p = core.params
        load = core.load
        bounds = {name: (low, high) for name, low, high in load.ranges}
        factors = {} if core.mismatch is None else \
            {name: factor_bounds(name, getattr(core.mismatch, name)) for name in MISMATCH_FIELDS}
        return EnvParams(
            mass_kg=p.mass_kg, pole_area_m2=p.pole_area_m2, turns=float(p.turns),
            load_low={k: v[0] for k, v in bounds.items()},
            load_high={k: v[1] for k, v in bounds.items()},
            mismatch_low={k: v[0] for k, v in factors.items()},
            mismatch_high={k: v[1] for k, v in factors.items()},
            reward_gap_scale_m=core.reward_gap_scale_m,
            reward_effort_weight=core.reward_effort_weight,
            sensor_noise_std_m=core.noise_std_m)

    # -- episodes ----------------------------------------------------------------------------
    def _f(self, x: Any) -> Any:
        return jnp.asarray(x, self.dtype)

    @_scoped
    def draw_episode(self, key: Any, params: EnvParams) -> dict[str, Any]:
        """One reset's draws from ``key``: the initial-gap uniform, the load's parameters, the
        mismatch factors and the guideway's frequencies and phases (each uniform on its range,
        as the numpy env's ``rng.uniform``), all from one call of ``jax.random.uniform`` (the
        cheapest on the CPU: one pass of the key's generator).

        Only the prefix of that call up to the last entry that varies is computed (``_drawn``):
        with JAX's partitionable threefry each entry depends on its index alone, so the prefix
        is the full call's, and an entry whose range has equal ends is its low end either way
        (``low + 0 u``). Other generators draw the full call."""
        k = 0 if self._track_edges is None else len(self._track_edges) - 1
        names = self._draw_names(params)
        size = 1 + len(names) + 2 * k
        if _prefix_consistent(key):
            size = _drawn(self._draws_gap, params, names, 2 * k)
        u = jax.random.uniform(key, (size,), self.dtype)

        def scaled(part: str, low: dict, high: dict) -> dict[str, Any]:
            return {name: low[name] + (high[name] - low[name]) * u[j]
                    if j < size else self._f(low[name])
                    for j, (of, name) in enumerate(names, start=1) if of == part}

        track: tuple = ()
        if k:
            edges = self._f(self._track_edges)
            rest = u[1 + len(names):]
            omega = edges[:-1] + (edges[1:] - edges[:-1]) * rest[:k]
            phase = 2.0 * math.pi * rest[k:]
            track = (omega, phase)
        return {"gap_uniform": u[0] if size else self._f(0.0),
                "load_params": scaled("load", params.load_low, params.load_high),
                "factors": scaled("factor", params.mismatch_low, params.mismatch_high),
                "track": track}

    def _draw_names(self, params: EnvParams) -> tuple[tuple[str, str], ...]:
        """(part, name) of ``draw_episode``'s uniforms after the gap's, in the options' order
        (the load's fields, then ``MISMATCH_FIELDS``), whatever order ``params``' dicts have
        (a pytree through a ``jit`` boundary comes back with its dict keys sorted)."""
        load = tuple(("load", name) for name, _, _ in self.core.load.ranges)
        factors = tuple(("factor", n) for n in MISMATCH_FIELDS) if params.mismatch_low else ()
        return load + factors

    @staticmethod
    def numpy_draw(draw: EpisodeDraw) -> dict[str, Any]:
        """The numpy env's draws (``Core.draw_episode``) in ``draw_episode``'s form."""
        track: tuple = () if draw.profile is None \
            else (draw.profile.omega_rad_m, draw.profile.phase_rad)
        return {"gap_uniform": 0.0 if draw.gap_uniform is None else draw.gap_uniform,
                "load_params": dict(draw.load_params), "factors": dict(draw.factors or {}),
                "track": track}

    @_scoped
    def reset(self, key: Any, params: EnvParams | None = None) -> tuple[Any, EnvState]:
        """A new episode drawn from ``key``: (observation, state)."""
        params = self.default_params() if params is None else params
        return self._start(self.draw_episode(key, params), params, None, None)

    @_scoped
    def start(self, draw: dict[str, Any], params: EnvParams | None = None,
              gap_m: Any = None, velocity_m_s: Any = None) -> tuple[Any, EnvState]:
        """A new episode from given draws (``draw_episode``'s or ``numpy_draw``'s form), at
        rest at the drawn gap unless ``gap_m`` / ``velocity_m_s`` are given (the numpy env's
        ``reset(options=...)``): (observation, state)."""
        params = self.default_params() if params is None else params
        return self._start(draw, params, gap_m, velocity_m_s)

    def _start(self, draw: dict[str, Any], params: EnvParams, gap_m: Any,
               velocity_m_s: Any, linear: tuple | None = None) -> tuple[Any, EnvState]:
        core = self.core
        f = self._f
        draw = jax.tree_util.tree_map(f, draw)
        gap = core.initial_gap_m(draw["gap_uniform"] if self._draws_gap else None)
        gap = f(gap if gap_m is None else gap_m)
        vel = f(0.0 if velocity_m_s is None else velocity_m_s)
        factors = draw["factors"] if core.mismatch is not None else {}
        if linear is None and self._linear:
            lp = with_params(core.plant, self._magnet(params, factors))
            assert isinstance(lp, LinearPlant)
            m = lp.model
            linear = (f(m.mass_kg), f(m.ki_n_a), f(m.kz_n_m),
                      *(f(x) for name in _ZOH_FIELDS for x in getattr(lp.coeffs, name)))
        linear = linear or ()
        rest = {name: f(0.0) for name in _STATE_FLOATS}
        rest["integrator_v"], rest["voltage_v"] = f(core.integrator0_v), f(core.voltage0_v)
        pre = EnvState(**rest, steps=jnp.zeros((), jnp.int32), load_params=draw["load_params"],
                       factors=factors, track=draw["track"], sensor_line=(), linear=linear)
        s = self._core_state(pre, params, core)
        t0 = f(0.0)
        force0 = jnp.broadcast_to(core.load.force_n(t0, pre.load_params, xp=fast_numpy), ())
        w0 = 0.0 if core.track is None else self._profile(pre).offset_m(t0)
        core.start(s, None, gap, vel, force0, w0)
        state = self._pack(s, pre)
        return self._observation(s), state

    @_scoped
    def reset_info(self, state: EnvState, params: EnvParams | None = None) -> dict[str, Any]:
        """The ``info`` the numpy env's reset gives for ``state`` (no step taken: flags false)."""
        params = self.default_params() if params is None else params
        core = self.core
        return self._info(core.info(self._core_state(state, params, core), False, False, False))

    # -- the step ----------------------------------------------------------------------------
    @_scoped
    def transition(self, state: EnvState, action: Any, noise: Any = None,
                   params: EnvParams | None = None) -> tuple[Any, EnvState, Any, Any, dict]:
        """One control period without draws or reset: (obs, state, reward, terminated, info);
        ``noise``: the sensor's standard-normal draw (None: noise-free reading)."""
        params = self.default_params() if params is None else params
        core = self.core.bound(params)
        s = self._core_state(state, params, core)
        a = jnp.reshape(self._f(action), ())
        forces, track = self._samples(state)
        if noise is not None:
            noise = self._f(noise)
        reward, touchdown, lost, saturated = core.step(s, a, forces, track, noise)
        info = self._info(core.info(s, touchdown, lost, saturated))
        return (self._observation(s), self._pack(s, state), self._f(reward),
                jnp.logical_or(touchdown, lost), info)

    @_scoped
    def step(self, key: Any, state: EnvState, action: Any,
             params: EnvParams | None = None) -> tuple[Any, EnvState, Any, Any, dict]:
        """One control period, the sensor noise drawn from ``key``, auto-reset (class doc)."""
        params = self.default_params() if params is None else params
        noise, k_reset = None, key
        if self._noisy:
            k_noise, k_reset = jax.random.split(key)
            noise = jax.random.normal(k_noise, (), self.dtype)
        obs, new, reward, terminated, info = self.transition(state, action, noise, params)
        truncated = new.steps >= self.max_episode_steps
        done = jnp.logical_or(terminated, truncated)
        draw = self.draw_episode(k_reset, params)
        # (the linear plant's step coefficients change only with the mismatch: reused)
        same_plant = self._linear and self.core.mismatch is None
        obs0, state0 = self._start(draw, params, None, None, state.linear if same_plant else None)
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), state0, new)
        info = {**info, "terminated": terminated, "truncated": truncated,
                "final_observation": obs}
        return jnp.where(done, obs0, obs), new, reward, done, info

    # -- helpers -----------------------------------------------------------------------------
    def _magnet(self, params: EnvParams, factors: dict) -> BatchParams:
        ones = dict.fromkeys(MISMATCH_FIELDS, 1.0)
        return BatchParams.scaled(self.core.params, factors or ones, params.mass_kg,
                                  params.pole_area_m2, params.turns)

    def _plant(self, state: EnvState, params: EnvParams) -> Plant:
        core = self.core
        if not self._linear:
            # unit factors of the env's dtype: numpy's float64 ones would promote a float32
            # env's integration in x64 mode (the linear plant's coefficients, computed once at
            # reset in float64 and then rounded, keep them)
            ones = {name: self._f(1.0) for name in MISMATCH_FIELDS}
            return with_params(core.plant, self._magnet(params, state.factors or ones))
        mass, ki, kz, *c = state.linear
        m = core.plant.model
        model = LinearModel(mass, ki, kz, m.operating_current_a, m.operating_gap_m)
        coeffs = ZOHStep((c[0], c[1], c[2], c[3]), (c[4], c[5]), (c[6], c[7]), (c[8], c[9]),
                         (c[10], c[11]))
        template = core.plant
        assert isinstance(template, LinearPlant)
        return LinearPlant.assembled(template, model, coeffs)

    def _core_state(self, state: EnvState, params: EnvParams, core: Core) -> State:
        values = {name: getattr(state, name) for name in (*_STATE_FLOATS, "steps")}
        share = state.factors["load_share"] if core.mismatch is not None else None
        plant = _Settled(self._plant(state, params))
        return State(**values, plant=plant, load_share=share,
                     sensor_line=state.sensor_line)

    def _pack(self, s: State, like: EnvState) -> EnvState:
        f = self._f
        return like._replace(**{name: f(getattr(s, name)) for name in _STATE_FLOATS},
                             steps=jnp.asarray(s.steps, jnp.int32),
                             sensor_line=s.sensor_line if s.sensor_line is not None else ())

    def _profile(self, state: EnvState) -> TrackProfile:
        assert self.core.track is not None
        omega, phase = state.track
        return TrackProfile(self._f(self._track_amp), omega, phase,
                            float(self.core.track.speed_m_s), self._f(0.0), fast_cos)

    def _samples(self, state: EnvState) -> tuple[list, tuple | None]:
        """The period's load samples and the guideway's (acceleration samples, end offset)."""
        core = self.core
        k = (state.steps + jnp.asarray(self._sample_steps, jnp.int32)).astype(self.dtype)
        t = (k + self._f(self._sample_fractions)) * core.dt_s
        f = jnp.broadcast_to(core.load.force_n(t, state.load_params, xp=fast_numpy), t.shape)
        forces = [f[j] for j in range(t.shape[0])]
        if core.track is None:
            return forces, None
        profile = self._profile(state)
        accel: Any = profile.acceleration_m_s2(t)
        return forces, ([accel[j] for j in range(t.shape[0])], profile.offset_m(t[-1]))

    def _observation(self, s: State) -> Any:
        return jnp.stack([self._f(v) for v in self.core.observation(s)])

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        return {k: jnp.asarray(v, bool) if k in FLAG_KEYS else self._f(v) for k, v in info.items()}
