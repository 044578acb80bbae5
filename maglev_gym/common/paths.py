"""Where the project's configs and results live: the one place that finds them.

``config_dir()`` is, in order: ``$MAGLEV_GYM_CONFIGS``; the ``configs/`` folder shipped inside
the installed package (``maglev_gym/_configs`` in a wheel); the repository's ``configs/`` (a
clone or an editable install). ``results_dir()`` is ``./results`` of the current directory:
commands never write inside the installed package.
"""

from __future__ import annotations

import os
from pathlib import Path

CONFIG_DIR_ENV = "MAGLEV_GYM_CONFIGS"
"""Environment variable that overrides where configs are read from."""

PACKAGE_DIR = Path(__file__).resolve().parents[1]
REPO_DIR = PACKAGE_DIR.parent
"""The repository root in a clone or an editable install (meaningless in a wheel install)."""


def config_dir() -> Path:
    """The ``configs/`` folder (see the module docstring for the search order)."""
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        return Path(env)
    shipped = PACKAGE_DIR / "_configs"
    if shipped.is_dir():
        return shipped
    return REPO_DIR / "configs"


def results_dir() -> Path:
    """The default output root: ``./results`` of the current working directory."""
    return Path.cwd() / "results"
