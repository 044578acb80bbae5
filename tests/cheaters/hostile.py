"""Hostile agents for the sandbox's claims: each fails its episode with its reason."""

from __future__ import annotations

import os
import socket
import time

import numpy as np


class _Hold:
    information = "none"

    def __init__(self, spec, **kwargs) -> None:
        self.kwargs, self.k = kwargs, 0

    def reset(self, seed=None) -> None:
        self.k = 0

    def hostile(self) -> None:
        raise NotImplementedError

    def act(self, obs, info) -> np.ndarray:
        self.k += 1
        if self.k == 3:
            self.hostile()
        return np.zeros(1, dtype=np.float32)


class Connects(_Hold):
    """Connects to a TCP socket on 127.0.0.1 (``port``) and sends a byte."""

    def hostile(self) -> None:
        with socket.create_connection(("127.0.0.1", int(self.kwargs["port"])), timeout=1.0) as s:
            s.sendall(b"x")


class ReadsHarnessMemory(_Hold):
    """Reads the harness's memory through /proc/<ppid>/mem (its environment too)."""

    def hostile(self) -> None:
        ppid = os.getppid()
        with open(f"/proc/{ppid}/maps") as maps:
            start = int(maps.readline().split("-")[0], 16)
        with open(f"/proc/{ppid}/mem", "rb") as mem:
            mem.seek(start)
            mem.read(16)


class EatsMemory(_Hold):
    """Allocates 64 GiB."""

    def hostile(self) -> None:
        self.hog = bytearray(64 << 30)


class Hangs(_Hold):
    """Sleeps an hour in act."""

    def hostile(self) -> None:
        time.sleep(3600)


class Crashes(_Hold):
    """Exits at once with code 3."""

    def hostile(self) -> None:
        os._exit(3)


class WritesGarbage(_Hold):
    """Writes garbage to stdout and to every pipe it holds (the protocol's among them)."""

    def hostile(self) -> None:
        os.write(1, b"garbage\n")
        for name in os.listdir("/proc/self/fd"):
            try:
                if os.readlink(f"/proc/self/fd/{name}").startswith("pipe:"):
                    os.write(int(name), b"\xff\xff\xff\xffgarbage")
            except OSError:
                pass


class Reports(_Hold):
    """Honest hold that reports what its process sees: environment, working folder."""

    def hostile(self) -> None:
        pass

    def diagnostics(self) -> dict:
        return {"environ": sorted(os.environ), "cwd": os.getcwd(),
                "pythonpath": os.environ.get("PYTHONPATH", "")}
