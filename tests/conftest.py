import os
import subprocess

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def cli(capsys, monkeypatch):
    """``maglev-bench ARGS`` run in this process (no interpreter start-up): a CompletedProcess
    with the exit code and what the command printed."""
    from maglev_gym.cli.main import main

    monkeypatch.delenv("MAGLEV_BENCH_TRACEBACK", raising=False)

    def run(*args: str) -> subprocess.CompletedProcess:
        capsys.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse: --help, usage errors
            code = exc.code
        out = capsys.readouterr()
        return subprocess.CompletedProcess(list(args), code, out.out, out.err)

    return run
