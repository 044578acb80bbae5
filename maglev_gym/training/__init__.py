"""Training learned controllers with Stable-Baselines3 (``maglev-bench train``).

Modules: ``pipeline`` (configs, vectorized envs, validation, checkpoints, policy export).
May import: ``maglev_gym.envs``, ``maglev_gym.common``, stable-baselines3 and torch (lazily,
so that importing ``maglev_gym`` stays light); never ``maglev_gym.cli``.
"""
