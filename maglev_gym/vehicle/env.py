"""``MaglevVehicle-v0``: a levitation frame on K magnets, centralised (one agent, all magnets):
a thin shell around ``vehicle.core`` with N = 1 that owns the generator and the draws."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np

from maglev_gym.envs.backend import all_finite
from maglev_gym.envs.core import checked_actions
from maglev_gym.vehicle.core import Episodes, VehicleCore, VehicleState
from maglev_gym.vehicle.options import VehicleOptions

_ONE = np.zeros(1, dtype=np.int64)


def uniform_or_nan(u: float | None) -> float:
    """A draw's start-offset uniform, NaN for a fixed offset (``VehicleCore.start``)."""
    return float("nan") if u is None else u


class MaglevVehicleEnv(gym.Env):
    """Suspension control of a levitation frame carried by K EMS magnets (``dynamics.vehicle``).

    A rigid frame (heave, pitch; roll with K = 4) hangs on K magnets, each the single magnet's
    Eq. 4, and carries a car body through an air spring; the guideway is rigid or flexible
    spans (``dynamics.guideway``), the vehicle standing or moving at ``speed_m_s``. A load acts
    on the car body (default: a 4 kN passenger step at 1 s). Each control period (1 ms) sets
    every magnet's coil command; the dynamics run by RK4 with the command held.

    * Action: ``Box(-1, 1, (K,), float32)``, one command per magnet (front first; K = 4: front
      left, front right, rear left, rear right): the current ``i_op + 40 A a`` clipped to
      [0, 100] A (i_op the balance current, 25.05 A), or with ``actuator="voltage"`` the coil
      voltage ``R i_op + V_max a`` through L(z). Non-finite actions raise ``ValueError``.
    * Observation: ``Box((3 K,), float32)``, per magnet (gap - 10 mm [mm], gap rate [cm/s],
      (current - i_op) / 40 A), clipped to 10, 50 and 3 (``vehicle.core.MAGNET_FIELDS``); the
      sensor's reading when ``sensor`` is set.
    * Reward: the mean over the magnets of ``MaglevEMS-v0``'s reward (gap error and effort), in
      [0, 1].
    * Episode end: terminated when any gap reaches 2 mm (touch-down) or 20 mm (levitation
      lost); truncated by the registered 10 000 steps.
    * Options: ``vehicle.options.VehicleOptions`` (``n_magnets``, ``guideway``, ``n_modes``,
      ``span_m``, ``speed_m_s``, ``track``, ``load``, ``actuator``, ``sensor``, ...).
    * ``info``: the truth per magnet (``gap_m``, ``gap_rate_m_s``, ``current_a``,
      ``measured_gap_m``, ``measured_rate_m_s``) and the frame's ``heave_m`` (``pitch_rad``,
      ``roll_rad``), ``body_m``, ``body_load_n``, ``time_s`` and the end flags.

    >>> import gymnasium as gym, maglev_gym
    >>> env = gym.make("MaglevVehicle-v0", guideway="flexible", n_modes=3)
    >>> obs, info = env.reset(seed=0)
    """

    metadata: dict[str, Any] = {"render_modes": [], "render_fps": 1000}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (MaglevVehicle-v0 draws no frames), "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.options = VehicleOptions.from_kwargs(options)
        self.core = core = VehicleCore(self.options)
        self.observation_space = core.observation_space()
        self.action_space = core.action_space()
        self.state: VehicleState = core.rest_state(1)
        self.episodes = Episodes(core, 1)
        self._started = False
        self.magnet_rewards = np.zeros(core.n_magnets)
        """Each magnet's reward (K,) in the last step (the PettingZoo env's local terms)."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: the draws from ``np_random`` (offset, load, track)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"MaglevVehicle-v0's reset takes no options, got {options!r}")
        core = self.core
        draw = core.draw_episode(self.np_random)
        self.episodes.set(0, draw)
        core.start(self.state, _ONE, np.array([uniform_or_nan(draw.gap_uniform)]), self.episodes)
        self._started = True
        self.magnet_rewards = np.zeros(core.n_magnets)
        false = np.zeros(1, dtype=bool)
        return core.observation(self.state)[0], self._info(false, false, false)

    def step(self, action):
        """One control period under ``action`` (K,) (class docstring)."""
        core = self.core
        a = checked_actions(action, (core.n_magnets,))
        if not all_finite(a):
            raise ValueError(f"action must be finite, got {a}")
        if not self._started:
            raise RuntimeError("call reset() before step()")
        s = self.state
        noise = self.np_random.standard_normal((1, core.n_magnets)) if core.noisy else None
        reward, each, touchdown, lost, saturated = core.step(
            s, a[None, :], self.episodes.samples(s.steps), noise)
        self.magnet_rewards = each[0]
        return (core.observation(s)[0], float(reward[0]), bool(touchdown[0] or lost[0]), False,
                self._info(touchdown, lost, saturated))

    def _info(self, touchdown: np.ndarray, lost: np.ndarray, saturated: np.ndarray
              ) -> dict[str, Any]:
        return {k: v[0].copy() if v.ndim > 1 else v[0].item()
                for k, v in self.core.info(self.state, touchdown, lost, saturated).items()}


MaglevVehicleEnv.__init__.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
    [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD),
     inspect.Parameter("render_mode", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                       annotation="str | None"),
     *VehicleOptions.parameters()], return_annotation=None)
