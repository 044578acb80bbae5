"""Evaluation: scenarios, metrics, information tiers and the harness that runs agents on them.

Modules: ``scenarios`` (YAML scenarios -> env options), ``metrics`` (pure metrics of episode
arrays), ``score`` (the score rule: episode, seed and agent scores, in words), ``tiers`` (what
each information tier may read), ``harness`` (``evaluate``: episodes over seeds, each agent in
its own process, worker processes), ``agent_spec`` (picklable agent factories from a SPEC
string), ``agent_process`` (the harness's side of the process boundary), ``runner`` (the child's
side: ``python -m maglev_gym.evaluation.runner SPEC``), ``sandbox`` (which confinement layers an
agent process gets) and ``sandbox_exec`` (the exec wrapper that applies them), ``ray_backend``
(``--executor ray``), ``jax_scenario`` (a scenario's JAX env), ``resume`` (the finished
episodes an interrupted run keeps for the next) and ``timing`` (the timing pass: an agent's act
latency measured apart from the scored, batched episodes).

May import: ``common``, ``dynamics``, ``envs``, ``vehicle``, ``jax``, ``agents``.
"""
