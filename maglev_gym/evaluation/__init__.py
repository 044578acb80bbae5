"""Evaluation: scenarios, metrics, information tiers and the harness that runs agents on them.

Modules: ``scenarios`` (YAML scenarios -> env options), ``metrics`` (pure metrics of episode
arrays), ``tiers`` (what each information tier may read), ``harness`` (``evaluate``: episodes
over seeds, each agent in its own process, worker processes), ``agent_spec`` (picklable agent
factories from a SPEC string), ``agent_process`` (the harness's side of the process boundary),
``runner`` (the child's side: ``python -m maglev_gym.evaluation.runner SPEC``), ``ray_backend``
(``--backend ray``).

May import: ``common``, ``dynamics``, ``envs``, ``agents``.
"""
