"""Speed scripts: their numbers go to ``results/benchmarks``, never into test assertions.

Modules: ``bench`` (``maglev-bench bench``: env, vector-env and agent speed), ``agents``
(``python -m maglev_gym.speed.agents``: each agent's step time), ``jax_env`` (``maglev-bench
bench --env-backend jax``: the JAX env against gymnax and Gymnasium), ``isolation``
(``python -m maglev_gym.speed.isolation``: the cost of the agent's own process), ``ray_scale``
(``python -m maglev_gym.speed.ray_scale``: the Ray backend's overhead), ``sb3_training`` and
``jax_training`` (the trainers' env steps/s), ``vehicle`` (``python -m
maglev_gym.speed.vehicle``: the batched ``MaglevVehicle-v0`` against ``MaglevEMS-v0``'s),
``purejaxrl`` (``python -m maglev_gym.speed.purejaxrl``: PureJaxRL's PPO on the env against
gymnax's Pendulum-v1).

May import every layer below ``cli``.
"""
