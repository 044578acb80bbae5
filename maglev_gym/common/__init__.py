"""Shared utilities of every layer: typed YAML configs (``config``), the user-input error type
(``errors``), where configs and results live (``paths``), atomic output files and run records
(``files``), and the number validators (``validate``).

May import: the standard library, numpy and PyYAML only.
"""
