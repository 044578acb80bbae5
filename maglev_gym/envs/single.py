"""The single-magnet EMS suspension environment ``MaglevEMS-v0``."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from maglev_gym.dynamics.loads import Load
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.track import TrackProfile
from maglev_gym.envs.core import CONTROL_PERIOD_S, EnvSetup, check_render_mode, load_sample_times_s
from maglev_gym.envs.render import draw_magnet

_CHUNK_STEPS_MIN = 64
_CHUNK_STEPS_MAX = 1024


def _action_value(action) -> float:
    """The one entry of a (1,) action as a float; ValueError for another shape or non-finite."""
    if len(action) != 1:
        raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
    a = float(action[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {a}")
    return a


class MaglevEMSEnv(gym.Env):
    """Suspension control of one EMS maglev electromagnet (Shanghai TR08).

    ## Description
    A 330 kg electromagnet hangs below a steel track, held by its own attractive magnet force.
    The gap z (positive downward, paper Eq. 1) must stay at 10 mm while a disturbance load f_d
    (the primary-suspension force, positive downward) acts on the magnet:
    ``m z'' = m g - F(i, z) + f_d`` with ``F(i, z) = mu0 N^2 A i^2 / (4 z^2)`` (Eq. 4). The plant
    is open-loop unstable (a real pole near +41 rad/s). The controller sets the coil current
    every control period T = 1 ms (paper Table 2). Parameters: paper Table 1, ``MagnetParams``.

    Two plants (``plant=``): ``"linear"`` is the paper's numerical model (Eq. 9) at the Table 1
    operating point (20 A, 10 mm), integrated exactly (zero-order hold on the current, Simpson's
    rule on the load); ``"nonlinear"`` is Eq. 1 with Eq. 4 at the current that balances m g at
    10 mm (21.75 A; Table 1's i0 = 20 A does not, see ``maglev_gym.dynamics.params``), integrated with
    RK4 substeps. Both hold the commanded current over the period (zero-order hold).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the normalized current command a. The coil current is
    ``i = i_op + 40 A * a``, clipped to [0 A, 60 A] (i_op = 20 A linear, 21.75 A nonlinear).
    Actions outside [-1, 1] are clipped; a non-finite action raises ``ValueError``.

    | Num | Action                 | Min | Max | Unit in SI                   |
    |-----|------------------------|-----|-----|------------------------------|
    | 0   | coil current command   | -1  | 1   | i_op + 40 A * a, in [0, 60] A |

    ## Observation Space
    ``Box(-bound, bound, (n,), float32)``; each entry is an SI value divided by its scale and
    clipped to its bound. Optional entries are appended in this order.

    | Num | Observation                          | Scale       | Bound | When                      |
    |-----|--------------------------------------|-------------|-------|---------------------------|
    | 0   | gap error z - 10 mm                  | 1 mm        | 10    | always                    |
    | 1   | gap rate dz/dt                       | 1 cm/s      | 50    | always                    |
    | 2   | measured disturbance force f_d       | 1 kN        | 30    | ``observe_disturbance``   |
    | 3   | integral of the gap error            | 1 mm s      | 100   | ``observe_integral``      |

    ## Rewards
    ``r = 1 - 0.9 min(|z - z0| / 2 mm, 1) - 0.1 min(((i - i_op) / 40 A)^2, 1)``, in [0, 1]
    every step (weights: ``reward_gap_scale_m``, ``reward_effort_weight``). Being positive,
    it makes an early termination cost the reward of the steps not lived.

    ## Starting State
    Gap 10 mm plus an offset drawn uniformly from ``initial_gap_offset_m`` (default +-0.5 mm),
    zero velocity, current i_op, time 0. Load parameters given as ranges are drawn at reset.
    ``reset(options={"gap_m": ..., "velocity_m_s": ...})`` sets the initial state directly.

    ## Episode End
    Terminated on touch-down (gap <= 2 mm, ``gap_min_m``) or loss of levitation
    (gap >= 20 mm, ``gap_max_m``). Truncated by the registered time limit: 10 000 steps (10 s).

    ## Arguments
    ``gym.make("MaglevEMS-v0", plant="nonlinear", load="steady", load_kwargs=None,
    observe_disturbance=False, observe_integral=False, params=None, dt_s=0.001, substeps=2,
    initial_gap_offset_m=0.0005, reward_gap_scale_m=0.002, reward_effort_weight=0.1,
    render_mode=None, actuator="current", current_loop_bandwidth_hz=200.0, voltage_max_v=440.0,
    sensor=None, mismatch=None, track=None)``

    * ``load``: ``"steady"`` (0 -> 8 kN over 0-5 s, then held), ``"harmonic"`` (3 kN at 1 Hz),
      ``"step"`` (4 kN at 1 s), ``"mixed"`` (a ramp-and-hold plus a harmonic, all ranged: for
      training), ``"none"``, or a ``Load``; ``load_kwargs`` sets its parameters, each a number
      or a ``(low, high)`` range drawn per episode.
    * ``params``: a ``MagnetParams`` or a dict of overrides (``{"mass_kg": 300.0}``).
    * Realism (all off by default; see the README's "Robustness" section): ``actuator``
      (``"current"``, ``"voltage"``: the action is the coil voltage, ``"voltage_loop"``: the
      current command through a PI current loop of ``current_loop_bandwidth_hz``), ``sensor``
      (``gap_noise_std_m``, ``gap_quantization_m``, ``delay_steps``, ``rate_filter_hz``),
      ``mismatch`` (plant factors against the nominal ``control_spec`` model) and ``track``
      (guideway irregularity).

    ``info`` on reset and on every step holds the physical truth: ``gap_m``, ``velocity_m_s``,
    ``acceleration_m_s2``, ``current_a``, ``disturbance_n``, ``time_s``, and the flags
    ``gap_constraint_violated`` (outside 10 +- 4 mm), ``current_saturated`` (command clipped),
    ``touchdown`` and ``levitation_lost``.

    >>> import gymnasium as gym, maglev_gym
    >>> env = gym.make("MaglevEMS-v0", plant="linear", load="harmonic")
    >>> obs, info = env.reset(seed=0)

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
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
        actuator: str = "current",
        current_loop_bandwidth_hz: float = 200.0,
        voltage_max_v: float = 440.0,
        sensor: dict[str, Any] | None = None,
        mismatch: dict[str, Any] | None = None,
        track: dict[str, Any] | None = None,
    ) -> None:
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
        self.params = setup.params
        self.dt_s = setup.dt_s
        self.plant = setup.plant
        self.load = setup.load
        self.initial_gap_range_m = setup.initial_gap_range_m
        self.reward_gap_scale_m = setup.reward_gap_scale_m
        self.reward_effort_weight = setup.reward_effort_weight
        self.control_spec = setup.control_spec
        self.observation_space = setup.observation_space()
        self.action_space = setup.action_space()

        self._n_forces = self.plant.n_force_samples
        self._load_params: dict[str, float] = {}
        self._forces: list[float] = []
        self._first_chunk_key: tuple | None = None  # reset cache: the first chunk of the last
        self._first_chunk: list[float] = []          # episode, reused when the load draw repeats
        self._chunk_start = 0
        self._chunk_steps = 0
        self._gap_m = self.params.nominal_gap_m
        self._velocity_m_s = 0.0
        self._current_a = self.plant.operating_current_a
        self._disturbance_n = 0.0
        self._integral_m_s = 0.0
        self._steps = 0
        # realism options (used only when setup.realistic)
        self._realistic = setup.realistic
        self._sensor = setup.make_sensor()
        self._profile: TrackProfile | None = None
        self._track: list[float] = []
        self._track_rate: list[float] = []
        self._load_share: float | None = None
        self._position_m = self._gap_m
        self._magnet_velocity_m_s = 0.0
        self._integrator_v = 0.0
        self._reading_m = self._gap_m
        self._observed_rate_m_s = 0.0
        self._voltage_v = 0.0
        if self._realistic:  # the option-aware step replaces the default one (kept branch-free)
            self.step = self._step_options

    # -- loads -------------------------------------------------------------------------------
    def _fill_forces(self, first_step: int) -> None:
        """Sample the load at every time the integrator needs for the next chunk of periods.

        Chunks grow from _CHUNK_STEPS_MIN to _CHUNK_STEPS_MAX periods, so a reset stays cheap
        and long episodes rarely refill.
        """
        n_steps = min(_CHUNK_STEPS_MAX, max(_CHUNK_STEPS_MIN, first_step))
        t = None
        key = (first_step, tuple(self._load_params.items()))
        if first_step == 0 and key == self._first_chunk_key:
            self._forces = self._first_chunk  # same load draw as last episode: same samples
        else:
            t = load_sample_times_s(first_step, n_steps, self._n_forces, self.dt_s)
            f = np.broadcast_to(self.load.force_n(t, self._load_params), t.shape)
            self._forces = np.asarray(f, dtype=float).tolist()
            if first_step == 0:
                self._first_chunk_key, self._first_chunk = key, self._forces
        if self._profile is not None:
            if t is None:
                t = load_sample_times_s(first_step, n_steps, self._n_forces, self.dt_s)
            self._track = np.asarray(self._profile.offset_m(t), dtype=float).tolist()
            self._track_rate = np.asarray(self._profile.rate_m_s(t), dtype=float).tolist()
        self._chunk_start = first_step
        self._chunk_steps = n_steps

    def _forces_for_step(self, k: int) -> list[float]:
        local = k - self._chunk_start
        if local >= self._chunk_steps:
            self._fill_forces(k)
            local = 0
        per = self._n_forces - 1
        return self._forces[local * per: local * per + self._n_forces]

    def _track_for_step(self, k: int) -> tuple[list[float] | None, list[float] | None]:
        """The guideway samples of period k (call after ``_forces_for_step(k)``)."""
        if self._profile is None:
            return None, None
        per = self._n_forces - 1
        j = (k - self._chunk_start) * per
        return self._track[j: j + self._n_forces], self._track_rate[j: j + self._n_forces]

    # -- API ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        setup = self.setup
        gap = setup.draw_initial_gap_m(self.np_random)
        self._gap_m, self._velocity_m_s = setup.initial_state(gap, options)
        self._load_params = self.load.draw(self.np_random)
        if self._realistic:
            return self._reset_options()
        self._fill_forces(0)
        self._current_a = self.plant.operating_current_a
        self._disturbance_n = self._forces[0]
        self._integral_m_s = 0.0
        self._steps = 0
        return self._observation(), self._info(False, False, False)

    def step(self, action):
        a = _action_value(action)
        setup = self.setup
        command, current = setup.coil_current_a(a)
        k = self._steps
        forces = self._forces_for_step(k)
        z0 = self.params.nominal_gap_m
        e_prev = self._gap_m - z0
        gap, vel = self.plant.step(self._gap_m, self._velocity_m_s, current, forces)
        if not (math.isfinite(gap) and math.isfinite(vel)):  # guard: never leak NaN or inf
            gap, vel = (float(x) for x in setup.finite_state(gap, vel))
        self._gap_m, self._velocity_m_s = gap, vel
        self._current_a = current
        self._disturbance_n = forces[-1]
        self._steps = k + 1
        e = gap - z0
        self._integral_m_s += 0.5 * (e_prev + e) * self.dt_s
        touchdown = gap <= self.params.gap_min_m
        lost = gap >= self.params.gap_max_m
        reward = setup.reward(e, current)
        info = self._info(touchdown, lost, command != current)
        return self._observation(), reward, touchdown or lost, False, info

    # -- the option-aware reset and step (actuator, sensor, mismatch, track) -------------------
    def _reset_options(self):
        setup = self.setup
        factors, self._profile = setup.draw_realism(self.np_random)
        self.plant = setup.episode_plant(factors)
        self._load_share = None if factors is None else factors["load_share"]
        self._fill_forces(0)
        w, wd = self._track_for_step(0)
        self._position_m = self._gap_m + (0.0 if w is None else w[0])
        self._magnet_velocity_m_s = self._velocity_m_s + (0.0 if wd is None else wd[0])
        i_op = self.control_spec.operating_current_a
        self._current_a = i_op
        self._integrator_v = float(self.plant.initial_integrator_v(i_op)) \
            if setup.actuator != "current" else 0.0
        self._voltage_v = self.plant.operating_voltage_v if setup.actuator != "current" else 0.0
        self._reading_m = self._gap_m if self._sensor is None else self._sensor.reset(self._gap_m)
        self._observed_rate_m_s = self._velocity_m_s
        self._disturbance_n = self._forces[0]
        self._integral_m_s = 0.0
        self._steps = 0
        return self._observation_options(), self._info_options(False, False, False)

    def _step_options(self, action):
        a = _action_value(action)
        setup = self.setup
        command, applied = setup.actuator_command(a)
        k = self._steps
        forces = self._forces_for_step(k)
        w, wd = self._track_for_step(k)
        z0 = self.params.nominal_gap_m
        e_prev = self._reading_m - z0
        y, vy, i, ui, u = setup.advance(self.plant, self._position_m, self._magnet_velocity_m_s,
                                        self._current_a, self._integrator_v, applied, forces,
                                        w, wd, self._load_share)
        gap, rate = setup.gap_and_rate(y, vy, w, wd)
        if not math.isfinite(i):
            i = 0.0
        sensor = self._sensor
        noise = float(self.np_random.standard_normal()) if sensor is not None and sensor.noisy \
            else None
        reading, observed_rate = setup.sense(sensor, gap, rate, self._reading_m,
                                             self._observed_rate_m_s, noise)
        self._position_m = gap + (0.0 if w is None else w[-1])
        self._magnet_velocity_m_s = rate + (0.0 if wd is None else wd[-1])
        self._gap_m, self._velocity_m_s = gap, rate
        self._current_a, self._integrator_v = i, ui
        self._voltage_v = u if u is not None else 0.0
        self._reading_m, self._observed_rate_m_s = reading, observed_rate
        self._disturbance_n = forces[-1]
        self._steps = k + 1
        self._integral_m_s += 0.5 * (e_prev + reading - z0) * self.dt_s
        touchdown = gap <= self.params.gap_min_m
        lost = gap >= self.params.gap_max_m
        reward = setup.reward(gap - z0, i)
        info = self._info_options(touchdown, lost, command != applied)
        return self._observation_options(), reward, touchdown or lost, False, info

    def _info_options(self, touchdown: bool, lost: bool, saturated: bool) -> dict[str, Any]:
        felt = self._disturbance_n if self._load_share is None \
            else self._load_share * self._disturbance_n
        info = self.setup.info(self._gap_m, self._velocity_m_s, self._current_a,
                               self._disturbance_n, self._steps, touchdown, lost, saturated)
        w = None if self._profile is None else self._position_m - self._gap_m
        return self.setup.realism_info(
            info, self.plant.acceleration_m_s2(self._gap_m, self._current_a, felt),
            self._voltage_v, self._reading_m, w)

    def _observation_options(self) -> np.ndarray:
        """The observation reads the sensor (its reading and the observed rate)."""
        return np.array(self.setup.observation_values(
            self._reading_m, self._observed_rate_m_s, self._disturbance_n, self._integral_m_s),
            dtype=np.float32)

    def _observation(self) -> np.ndarray:
        return np.array(self.setup.observation_values(
            self._gap_m, self._velocity_m_s, self._disturbance_n, self._integral_m_s),
            dtype=np.float32)

    def _info(self, touchdown: bool, lost: bool, saturated: bool) -> dict[str, Any]:
        return self.setup.info(self._gap_m, self._velocity_m_s, self._current_a,
                               self._disturbance_n, self._steps, touchdown, lost, saturated)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        p = self.params
        return draw_magnet(self._gap_m, p.nominal_gap_m, p.gap_max_m, p.gap_band_m,
                           self._disturbance_n)
