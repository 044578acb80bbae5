"""The levitation frame on K magnets as environments: ``MaglevVehicle-v0`` (Gymnasium,
centralised), its batched env and a PettingZoo ``ParallelEnv`` (one agent per magnet), on one
core over the vehicle model of ``maglev_gym.dynamics.vehicle``.

Modules: ``options`` (the constructor arguments, validated once), ``core`` (the functional core:
one step over N vehicles as arrays), ``env`` (``MaglevVehicleEnv``), ``vector``
(``MaglevVehicleVectorEnv``) and ``parallel`` (``MaglevVehicleParallelEnv``: the ``marl`` extra's
PettingZoo, imported only by ``parallel_env``), and ``selfexcitation`` (the standstill
vehicle-girder self-excitation: an inertial-feedback law through a slow current loop, its
sampled closed-loop eigenvalues and nonlinear check, ``maglev-bench vehicle
self-excitation``); ``scenarios`` (``configs/scenarios/vehicle-*.yaml``, read
and validated); ``controllers`` (the baselines on the env's observation: decentralised PID with
the paper's gains and LQR per magnet, centralised modal LQR on heave and pitch) and
``baselines`` (their comparison on the load-step and irregularity scenarios with paired 95 %
intervals, ``maglev-bench vehicle baselines``). This layer may not import ``agents``,
so ``controllers`` restates the single magnet's PID law and gains and LQR recipe, and a test
checks them against ``maglev_gym.agents``.

May import: ``maglev_gym.envs``, ``maglev_gym.dynamics``, ``maglev_gym.common``, gymnasium,
numpy, scipy, matplotlib (lazily, the figure) and (``parallel`` only) pettingzoo; never a
higher layer (``agents``, ``evaluation``, ``leaderboard``, ``stress``, ``training``, ``speed``,
``cli``).
"""

from typing import Any


def parallel_env(**options: Any) -> Any:
    """The PettingZoo ``ParallelEnv`` of ``MaglevVehicle-v0``: one agent per magnet
    (``parallel.MaglevVehicleParallelEnv``; needs ``pip install 'maglev-gym[marl]'``)."""
    try:
        from maglev_gym.vehicle.parallel import MaglevVehicleParallelEnv
    except ImportError as exc:
        raise ValueError(f"parallel_env needs PettingZoo: pip install 'maglev-gym[marl]' ({exc})"
                         ) from None
    return MaglevVehicleParallelEnv(**options)
