"""The Gymnasium envs of ``MaglevEMS-v0``: one functional core, two thin shells.

Modules: ``options`` (the constructor arguments, listed and validated once), ``core`` (the
functional core: state -> state over floats or (N,) arrays, with the realism stages chosen when
the env is built), ``samples`` (load and guideway sample buffers), ``single`` (``MaglevEMSEnv``)
and ``vector`` (``MaglevEMSVectorEnv``): the shells that own the random generators, episode
draws, sample buffers, autoreset and info masks; ``sb3_vec`` (Stable-Baselines3 adapter),
``render``, ``spec`` (``ControlSpec``: what a controller may know).

May import: ``maglev_gym.dynamics``, ``maglev_gym.common``, gymnasium, numpy; never
``maglev_gym.benchmark``, ``maglev_gym.training``, ``maglev_gym.cli`` or ``agents``.
"""
