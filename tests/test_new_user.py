"""What a new user hits first (issue 24, item 6): ``--version``, a run folder that is never
silently replaced, a training bar that follows the budget."""

import importlib.metadata
import subprocess
import sys


def test_version_prints_the_installed_distribution_version():
    r = subprocess.run([sys.executable, "-m", "maglev_gym.cli.main", "--version"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[:3] == ["maglev-bench", "(maglev-gym)",
                                    importlib.metadata.version("maglev-gym") + ","]
    assert "MaglevEMS-v0" in r.stdout
