"""Speed scripts: their numbers go to ``results/benchmarks``, never into test assertions.

Modules: ``bench`` (``maglev-bench bench``: env, vector-env and agent speed), ``isolation``
(``python -m maglev_gym.speed.isolation``: the cost of the agent's own process), ``ray_scale``
(``python -m maglev_gym.speed.ray_scale``: the Ray backend's overhead).

May import every layer below ``cli``.
"""
