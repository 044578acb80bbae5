"""The wheel-install check (``.ci/wheel_check.sh``): build the wheel, install it into a fresh
venv and run the package's commands from an empty directory (a few minutes)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / ".ci" / "wheel_check.sh"


@pytest.mark.slow
def test_wheel_installs_and_runs_from_an_empty_directory():
    r = subprocess.run(["bash", str(SCRIPT)], capture_output=True, text=True, timeout=1800,
                       env={**os.environ, "PYTHON": sys.executable})
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    assert "wheel check" in r.stdout and r.stdout.rstrip().endswith("ok")
