"""Exec wrapper that sandboxes an agent child, then becomes it (standard library only).

``python -I -S sandbox_exec.py HARNESS_PID LIMITS_JSON COMMAND...`` (run by ``AgentProcess``; Linux):
``PR_SET_PDEATHSIG`` (die with the harness), the ``resource.setrlimit`` limits of LIMITS_JSON
(``{"RLIMIT_AS": bytes, ...}``, soft = hard), a new user and network namespace (network only,
or nothing, where the OS refuses), then ``os.execvp(COMMAND)`` in the same process.

It is a separate program, not a ``preexec_fn``, so that no Python code runs in the harness's
forked child: a harness process that also runs multithreaded libraries (JAX installs an
at-fork handler and holds locks in its threads) could deadlock between fork and exec.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

CLONE_NEWUSER, CLONE_NEWNET = 0x10000000, 0x40000000
PR_SET_PDEATHSIG = 1
SIGKILL = 9


def libc() -> Any:
    """The C library through ``ctypes`` (Linux), errno kept."""
    import ctypes
    import ctypes.util

    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def apply(limits: dict[str, int], parent_pid: int) -> None:
    """Die with ``parent_pid``, apply ``limits``, unshare the user and network namespaces."""
    c = libc() if sys.platform == "linux" else None
    if c is not None:
        c.prctl(PR_SET_PDEATHSIG, SIGKILL)
        if os.getppid() != parent_pid:  # the harness died before the prctl took effect
            os._exit(1)
    try:
        import resource
    except ImportError:  # pragma: no cover - no resource limits on this OS
        resource = None  # type: ignore[assignment]
    if resource is not None:
        for name, value in limits.items():
            if hasattr(resource, name):
                resource.setrlimit(getattr(resource, name), (value, value))
    if c is not None and c.unshare(CLONE_NEWUSER | CLONE_NEWNET) != 0:
        c.unshare(CLONE_NEWNET)


def main(argv: list[str]) -> None:
    """``argv`` = [HARNESS_PID, LIMITS_JSON, COMMAND...]: sandbox this process, exec COMMAND."""
    if len(argv) < 3:
        sys.exit("usage: sandbox_exec.py HARNESS_PID LIMITS_JSON COMMAND [ARG...]")
    apply(json.loads(argv[1]), int(argv[0]))
    try:
        os.execvp(argv[2], argv[2:])
    except OSError as exc:
        sys.stderr.write(f"cannot start the agent process {argv[2]!r} ({exc})\n")
        os._exit(127)


if __name__ == "__main__":
    main(sys.argv[1:])
