"""maglev-gym: a Gymnasium benchmark for EMS maglev suspension control (``MaglevEMS-v0``)."""

from gymnasium.envs.registration import register, registry

from maglev_gym.dynamics.loads import LOADS, make_load
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.envs.core import MAX_EPISODE_STEPS
from maglev_gym.envs.single import MaglevEMSEnv
from maglev_gym.envs.spec import ControlSpec, ObservationLayout

__version__ = "0.1.0"
ENV_ID = "MaglevEMS-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="maglev_gym.envs.single:MaglevEMSEnv",
        vector_entry_point="maglev_gym.envs.vector:MaglevEMSVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "LOADS", "MAX_EPISODE_STEPS", "ControlSpec", "MagnetParams", "MaglevEMSEnv",
           "ObservationLayout", "make_load"]
