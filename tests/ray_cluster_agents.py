"""A toy agent that records which Ray node ran it, for the two-node cluster test (importable as
``ray_cluster_agents:RecordsItsNode`` with ``tests/`` on the path)."""

from __future__ import annotations

import os
from pathlib import Path

from toy_agents import PID


def ancestors(pid: int) -> list[int]:
    """``pid``'s parent, its parent, ... up to init (from ``/proc``; Linux)."""
    chain = []
    while pid > 1:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        pid = int(fields[1])  # the field after the state: the parent's pid
        chain.append(pid)
    return chain


class RecordsItsNode(PID):
    """The toy PID, which on start writes the pids of its process's ancestors (on Ray: its
    worker, that worker's raylet, ...) into a file of the folder ``marker_dir``."""

    def __init__(self, spec, marker_dir: str, **kwargs) -> None:
        super().__init__(spec, **kwargs)
        Path(marker_dir, f"{os.getpid()}.txt").write_text(" ".join(map(str, ancestors(os.getpid()))))
