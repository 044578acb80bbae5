"""Where the project's configs, committed policies and results live: the one place that finds them.

``config_dir()`` is, in order: ``$MAGLEV_GYM_CONFIGS``; the ``configs/`` folder shipped inside
the installed package (``maglev_gym/_configs`` in a wheel); the repository's ``configs/`` (a
clone or an editable install). ``policy_dir()`` is likewise the committed trained policies
(``results/policies/`` of the repository, shipped as ``maglev_gym/_policies``).
``results_dir()`` is ``./results`` of the current directory: commands never write inside the
installed package.
"""

from __future__ import annotations

import os
from pathlib import Path

CONFIG_DIR_ENV = "MAGLEV_GYM_CONFIGS"
"""Environment variable that overrides where configs are read from."""

PACKAGE_DIR = Path(__file__).resolve().parents[1]
REPO_DIR = PACKAGE_DIR.parent
"""The repository root in a clone or an editable install (meaningless in a wheel install)."""

COMMITTED_POLICIES = Path("results", "policies")
"""Where the trained policies are committed, relative to the repository root."""


def config_dir() -> Path:
    """The ``configs/`` folder (see the module docstring for the search order)."""
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        return Path(env)
    shipped = PACKAGE_DIR / "_configs"
    if shipped.is_dir():
        return shipped
    return REPO_DIR / "configs"


def policy_dir() -> Path:
    """The committed trained policies: ``maglev_gym/_policies`` in a wheel install, else the
    repository's ``results/policies``."""
    shipped = PACKAGE_DIR / "_policies"
    if shipped.is_dir():
        return shipped
    return REPO_DIR / COMMITTED_POLICIES


def resolve_suite_path(entry: str) -> str:
    """A path named in a suite file: as given if it exists from the current directory; a
    committed policy (``results/policies/NAME``) from ``policy_dir()`` otherwise, wherever the
    command runs; anything else as given."""
    path = Path(entry)
    if path.exists() or not path.is_relative_to(COMMITTED_POLICIES):
        return entry
    committed = policy_dir() / path.relative_to(COMMITTED_POLICIES)
    return str(committed) if committed.exists() else entry


def results_dir() -> Path:
    """The default output root: ``./results`` of the current working directory."""
    return Path.cwd() / "results"
