"""Stress curves (``maglev-bench stress``): ``curves`` (the axes and ``run_stress``) and ``report``
(``stress.md``, ``stress.json`` and the figures).

May import: ``common``, ``dynamics``, ``envs``, ``agents``, ``evaluation``, and ``leaderboard``'s
public report helpers.
"""
