"""The single-magnet EMS suspension environment ``MaglevEMS-v0``."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from maglev_gym.loads import Load, make_load
from maglev_gym.params import MagnetParams
from maglev_gym.plant import make_plant
from maglev_gym.render import draw_magnet
from maglev_gym.spec import ControlSpec, ObservationLayout

CONTROL_PERIOD_S = 0.001
"""The paper's control period T (Table 2)."""

_CHUNK_STEPS = 1024


def _check_range(name: str, value, allow_negative: bool = True) -> tuple[float, float]:
    """A half-width ``w`` (-> (-w, w)) or an explicit ``(low, high)``, both finite."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ValueError(f"{name} must be a number or (low, high), got {value!r}")
        lo, hi = (float(v) for v in value)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        if value < 0:
            raise ValueError(f"{name} half-width must be >= 0, got {value!r}")
        lo, hi = -float(value), float(value)
    else:
        raise ValueError(f"{name} must be a number or (low, high), got {value!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"{name} needs finite low <= high, got {value!r}")
    return lo, hi


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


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
    10 mm (21.75 A; Table 1's i0 = 20 A does not, see ``maglev_gym.params``), integrated with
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
    | 3   | integral of the gap error            | 1 mm s      | 10    | ``observe_integral``      |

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
    render_mode=None)``

    * ``load``: ``"steady"`` (0 -> 8 kN over 0-5 s, then held), ``"harmonic"`` (3 kN at 1 Hz),
      ``"step"`` (4 kN at 1 s), ``"none"``, or a ``Load``; ``load_kwargs`` sets its parameters,
      each a number or a ``(low, high)`` range drawn per episode.
    * ``params``: a ``MagnetParams`` or a dict of overrides (``{"mass_kg": 300.0}``).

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
    ) -> None:
        if not isinstance(params, MagnetParams):
            if params is not None and not isinstance(params, dict):
                raise ValueError(f"params must be a MagnetParams or a dict, got {params!r}")
            params = MagnetParams.from_overrides(params)
        self.params = params
        self.dt_s = _check_positive("dt_s", dt_s)
        self.plant = make_plant(plant, params, self.dt_s, substeps)
        if load_kwargs is not None and not isinstance(load_kwargs, dict):
            raise ValueError(f"load_kwargs must be a dict, got {load_kwargs!r}")
        self.load = make_load(load, **(load_kwargs or {}))
        down, up = self.load.max_abs_force_n()
        cap_down, cap_up = self.plant.load_capacity_n()
        if down > cap_down or up > cap_up:
            raise ValueError(
                f"load {self.load!r} reaches {down:.0f} N down / {up:.0f} N up, but the "
                f"{self.plant.name} magnet holds at most {cap_down:.0f} N down / {cap_up:.0f} N "
                f"up at {params.nominal_gap_m} m with currents in [0, {params.current_max_a}] A")
        for flag_name, flag in (("observe_disturbance", observe_disturbance),
                                ("observe_integral", observe_integral)):
            if not isinstance(flag, bool):
                raise ValueError(f"{flag_name} must be True or False, got {flag!r}")
        self.initial_gap_range_m = _check_range("initial_gap_offset_m", initial_gap_offset_m)
        lo, hi = self.initial_gap_range_m
        z0 = params.nominal_gap_m
        if not (params.gap_min_m < z0 + lo and z0 + hi < params.gap_max_m):
            raise ValueError("initial_gap_offset_m must keep the gap inside the mechanical limits")
        self.reward_gap_scale_m = _check_positive("reward_gap_scale_m", reward_gap_scale_m)
        if not (isinstance(reward_effort_weight, (int, float)) and 0 <= reward_effort_weight <= 1):
            raise ValueError(f"reward_effort_weight must be in [0, 1], got {reward_effort_weight!r}")
        self.reward_effort_weight = float(reward_effort_weight)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode

        layout = ObservationLayout.build(observe_disturbance, observe_integral)
        self.control_spec = ControlSpec(
            dt_s=self.dt_s, model=self.plant.model,
            operating_current_a=self.plant.operating_current_a,
            action_scale_a=params.action_scale_a, current_max_a=params.current_max_a,
            reference_gap_m=z0, gap_band_m=params.gap_band_m,
            gap_min_m=params.gap_min_m, gap_max_m=params.gap_max_m, observation=layout)
        bounds = layout.bounds
        self.observation_space = spaces.Box(-bounds, bounds, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

        # Plain-float copies for the hot path.
        self._inv_scales = [1.0 / s for s in layout.scales]
        self._bounds = [float(b) for b in bounds]
        self._obs_dist = observe_disturbance
        self._obs_int = observe_integral
        self._n_forces = self.plant.n_force_samples
        self._load_params: dict[str, float] = {}
        self._forces: list[float] = []
        self._chunk_start = 0
        self._gap_m = z0
        self._velocity_m_s = 0.0
        self._current_a = self.plant.operating_current_a
        self._disturbance_n = 0.0
        self._integral_m_s = 0.0
        self._steps = 0

    # -- loads -------------------------------------------------------------------------------
    def _fill_forces(self, first_step: int) -> None:
        """Sample the load at every time the integrator needs for _CHUNK_STEPS periods."""
        per = self._n_forces - 1
        j = np.arange(_CHUNK_STEPS * per + 1)
        t = (first_step + j / per) * self.dt_s
        f = np.broadcast_to(self.load.force_n(t, self._load_params), t.shape)
        self._forces = np.asarray(f, dtype=float).tolist()
        self._chunk_start = first_step

    def _forces_for_step(self, k: int) -> list[float]:
        local = k - self._chunk_start
        if local >= _CHUNK_STEPS:
            self._fill_forces(k)
            local = 0
        per = self._n_forces - 1
        return self._forces[local * per: local * per + self._n_forces]

    # -- API ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        p = self.params
        lo, hi = self.initial_gap_range_m
        offset = float(self.np_random.uniform(lo, hi)) if hi > lo else lo
        self._gap_m = p.nominal_gap_m + offset
        self._velocity_m_s = 0.0
        if options:
            unknown = sorted(set(options) - {"gap_m", "velocity_m_s"})
            if unknown:
                raise ValueError(f"unknown reset option(s) {unknown}; allowed: "
                                 "['gap_m', 'velocity_m_s']")
            gap = float(options.get("gap_m", self._gap_m))
            if not p.gap_min_m < gap < p.gap_max_m:
                raise ValueError(f"options['gap_m'] must lie in ({p.gap_min_m}, {p.gap_max_m})")
            vel = float(options.get("velocity_m_s", 0.0))
            if not math.isfinite(vel):
                raise ValueError("options['velocity_m_s'] must be finite")
            self._gap_m, self._velocity_m_s = gap, vel
        self._load_params = self.load.draw(self.np_random)
        self._fill_forces(0)
        self._current_a = self.plant.operating_current_a
        self._disturbance_n = self._forces[0]
        self._integral_m_s = 0.0
        self._steps = 0
        return self._observation(), self._info(False, False)

    def step(self, action):
        if len(action) != 1:
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        a = float(action[0])
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {a}")
        a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        spec = self.control_spec
        command = spec.operating_current_a + a * spec.action_scale_a
        current = 0.0 if command < 0.0 else min(command, spec.current_max_a)
        k = self._steps
        forces = self._forces_for_step(k)
        e_prev = self._gap_m - spec.reference_gap_m
        gap, vel = self.plant.step(self._gap_m, self._velocity_m_s, current, forces)
        p = self.params
        if not (math.isfinite(gap) and math.isfinite(vel)):  # guard: never leak NaN or inf
            gap, vel = (p.gap_min_m if not gap > p.nominal_gap_m else p.gap_max_m), 0.0
        self._gap_m, self._velocity_m_s = gap, vel
        self._current_a = current
        self._disturbance_n = forces[-1]
        self._steps = k + 1
        e = gap - spec.reference_gap_m
        self._integral_m_s += 0.5 * (e_prev + e) * self.dt_s
        touchdown = gap <= p.gap_min_m
        lost = gap >= p.gap_max_m
        effort = (current - spec.operating_current_a) / spec.action_scale_a
        reward = (1.0 - (1.0 - self.reward_effort_weight) * min(abs(e) / self.reward_gap_scale_m, 1.0)
                  - self.reward_effort_weight * min(effort * effort, 1.0))
        info = self._info(touchdown, lost)
        info["current_saturated"] = command != current
        return self._observation(), reward, touchdown or lost, False, info

    def _observation(self) -> np.ndarray:
        values = [self._gap_m - self.params.nominal_gap_m, self._velocity_m_s]
        if self._obs_dist:
            values.append(self._disturbance_n)
        if self._obs_int:
            values.append(self._integral_m_s)
        out = []
        for v, inv, b in zip(values, self._inv_scales, self._bounds):
            x = v * inv
            out.append(-b if x < -b else (b if x > b else x))
        return np.array(out, dtype=np.float32)

    def _info(self, touchdown: bool, lost: bool) -> dict[str, Any]:
        gap = self._gap_m
        return {
            "gap_m": gap,
            "velocity_m_s": self._velocity_m_s,
            "acceleration_m_s2": float(self.plant.acceleration_m_s2(
                gap, self._current_a, self._disturbance_n)),
            "current_a": self._current_a,
            "disturbance_n": self._disturbance_n,
            "time_s": self._steps * self.dt_s,
            "gap_constraint_violated": abs(gap - self.params.nominal_gap_m) > self.params.gap_band_m,
            "current_saturated": False,
            "touchdown": touchdown,
            "levitation_lost": lost,
        }

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        p = self.params
        return draw_magnet(self._gap_m, p.nominal_gap_m, p.gap_max_m, p.gap_band_m,
                           self._disturbance_n)
