"""maglev-gym: a Gymnasium benchmark for EMS maglev suspension control (``MaglevEMS-v0``)."""

from gymnasium.envs.registration import register, registry

from maglev_gym.core import MAX_EPISODE_STEPS
from maglev_gym.env import MaglevEMSEnv
from maglev_gym.loads import LOADS, make_load
from maglev_gym.params import MagnetParams
from maglev_gym.spec import ControlSpec, ObservationLayout

__version__ = "0.1.0"
ENV_ID = "MaglevEMS-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="maglev_gym.env:MaglevEMSEnv",
        vector_entry_point="maglev_gym.vector_env:MaglevEMSVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "LOADS", "MAX_EPISODE_STEPS", "ControlSpec", "MagnetParams", "MaglevEMSEnv",
           "ObservationLayout", "make_load"]
