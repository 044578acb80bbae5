"""maglev-gym: a Gymnasium benchmark for EMS maglev suspension control (``MaglevEMS-v0``).

Layers (each subpackage's docstring says its job and what it may import): ``dynamics`` (pure
physics), ``envs`` (the functional core and the single and batched envs), ``agents``
(controllers), ``evaluation`` (scenarios, metrics, tiers, harness), ``leaderboard`` (suite,
entries, verification, paper, report), ``stress``, ``training`` (SB3 and JAX pipelines),
``speed`` (benchmark scripts), ``cli`` (``maglev-bench``) and ``common`` (configs, paths, files,
validators); ``jax``, the optional JAX backend, and ``vehicle`` (``MaglevVehicle-v0``: a
levitation frame on K magnets) sit in the layer of ``envs``.
"""

from gymnasium.envs.registration import register, registry

from maglev_gym.dynamics.loads import LOADS, make_load
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.envs.options import MAX_EPISODE_STEPS, EnvOptions
from maglev_gym.envs.single import MaglevEMSEnv
from maglev_gym.envs.spec import ControlSpec, ObservationLayout
from maglev_gym.envs.vector import MaglevEMSVectorEnv

__version__ = "0.1.0"
ENV_ID = "MaglevEMS-v0"
VEHICLE_ENV_ID = "MaglevVehicle-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="maglev_gym:MaglevEMSEnv",
        vector_entry_point="maglev_gym.envs:make_vector_env",  # backend="numpy" | "jax"
        max_episode_steps=MAX_EPISODE_STEPS,
    )
if VEHICLE_ENV_ID not in registry:
    register(
        id=VEHICLE_ENV_ID,
        entry_point="maglev_gym.vehicle.env:MaglevVehicleEnv",
        vector_entry_point="maglev_gym.vehicle.vector:MaglevVehicleVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "VEHICLE_ENV_ID", "LOADS", "MAX_EPISODE_STEPS", "ControlSpec", "EnvOptions",
           "MagnetParams", "MaglevEMSEnv", "MaglevEMSVectorEnv", "ObservationLayout", "make_load"]
