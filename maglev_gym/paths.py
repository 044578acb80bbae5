"""Where the project's configs live (the repository's ``configs/``; override with
``MAGLEV_GYM_CONFIGS``)."""

from __future__ import annotations

import os
from pathlib import Path

REPO_DIR = Path(__file__).resolve().parents[1]
CONFIG_DIR = Path(os.environ.get("MAGLEV_GYM_CONFIGS", REPO_DIR / "configs"))
RESULTS_DIR = REPO_DIR / "results"
