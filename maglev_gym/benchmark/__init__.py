"""The benchmark: scenarios, metrics, the evaluation harness, the leaderboard, the paper
reproduction, agent specs and the speed benchmark.

Modules: ``scenarios`` (YAML scenarios -> env kwargs), ``metrics`` (pure metrics of episode
arrays), ``harness`` (``evaluate``: episodes over seeds, worker processes), ``agent_spec``
(picklable agent factories from a SPEC string), ``leaderboard`` (suite, ranking rule,
``run_leaderboard``), ``paper`` (``run_reproduction``), ``report`` (the renderer of every file
the leaderboard and the reproduction write), ``speed`` (``maglev-bench bench``).

May import: ``maglev_gym.envs``, ``maglev_gym.dynamics``, ``maglev_gym.common``; ``agents``
only lazily (inside functions), never at module level.
"""
