"""Host a Python agent in its own process: ``python -m maglev_gym.evaluation.runner SPEC``.

The harness (``maglev_gym.evaluation.agent_process``) starts this with the agent's SPEC and
speaks the protocol of ``maglev_gym.common.agent_protocol`` (``docs/agent-protocol.md``) on its
stdin/stdout. START brings the env's ``ControlSpec`` and the overrides; the agent is built from
them (``AgentSpec.build``: never from an env) and READY answers with its information tier and
the protocol version (2 where the harness offers it). Each ACT's info values are handed to
``act`` as the tier's read-only view (``tiers.tier_view``), so reading a key the tier does not
give fails with the same message as in the harness. A batch of B episodes (version 2) is served
by the agent class's ``reset_batch(seeds)`` / ``act_batch(obs (n, n_obs), info)`` where it
defines both and the batch has more than one episode (``info``: each tier key's (n,) values,
and ``"slot"``: the n episodes' slots; a slot's DIAGNOSTICS: ``diagnostics(slot)``,
``agents.base.BatchAgent``),
else by B instances of the class (built as the first), each acting on its own episode. Whatever
the agent prints goes to stderr: the protocol's stdout is a private file descriptor.
"""

from __future__ import annotations

import dataclasses
import os
import struct
import sys
import time
import traceback

import numpy as np

from maglev_gym.common import agent_protocol as wire


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:500]


class _Session:
    """One agent behind the protocol's file descriptors."""

    def __init__(self, spec: str, rfd: int, wfd: int) -> None:
        self.spec, self.wfd = spec, wfd
        self.reader = wire.FrameReader(rfd)

    def send(self, frame: bytes) -> None:
        n = os.write(self.wfd, frame)
        if n != len(frame):
            wire.write_all(self.wfd, frame[n:])

    def error(self, text: str) -> None:
        self.send(wire.pack(wire.ERROR, text.encode()))

    def start(self) -> None:
        from maglev_gym.agents.base import information_tier
        from maglev_gym.evaluation.agent_spec import AgentSpec, diagnostics
        from maglev_gym.evaluation.tiers import TIER_KEYS, batch_view, forbidden_read, tier_view

        kind, payload = self.reader.next()
        if kind != wire.START:
            raise wire.ProtocolError(f"expected START, got {wire.FRAME_NAMES[kind]}")
        start = wire.unpack_json(payload)
        if start.get("protocol_version") != wire.PROTOCOL_VERSION:
            raise wire.ProtocolError(f"protocol version {start.get('protocol_version')!r} "
                                     f"(this runner speaks {wire.PROTOCOL_VERSION})")
        offered = start.get("protocol_versions") or [wire.PROTOCOL_VERSION]
        self.version = max(v for v in wire.PROTOCOL_VERSIONS if v in offered or v == 1)
        from maglev_gym.envs.spec import control_spec_from_json

        control = control_spec_from_json(start["control_spec"])
        spec = AgentSpec(self.spec, dict(start.get("overrides") or {}))
        self.agent = spec.build(control)
        self.build = lambda: spec.build(control)
        self.agents = [self.agent]
        """The instances serving a batch's slots (a class without ``act_batch``)."""
        self.native = all(callable(getattr(self.agent, name, None))
                          for name in ("reset_batch", "act_batch"))
        self.n_slots = 0
        self.batched = False
        """Whether the batch now served goes to the class's ``act_batch``: a batch-native class
        and more than one slot (a batch of one, e.g. the timing pass's, takes ``act``: the
        same floats, without the batch form's fixed cost per call)."""
        self.tier = information_tier(self.agent)
        self.n_obs = len(control.observation.names)
        self.keys = TIER_KEYS[self.tier]
        self.view = tier_view(self.tier)
        self.batch_view, self.forbidden_read = batch_view, forbidden_read
        """(imported once here: a batch's act runs every control period)"""
        self.diagnostics = diagnostics
        cls = type(self.agent)
        settings = getattr(self.agent, "settings", None)
        self.send(wire.pack_json(wire.READY, {
            "protocol_version": self.version, "information": self.tier,
            "name": cls.__name__, "class": f"{cls.__module__}:{cls.__qualname__}",
            "settings": (dataclasses.asdict(settings) if dataclasses.is_dataclass(settings)
                         and not isinstance(settings, type) else {}),
            "paper_choices": [str(c) for c in getattr(self.agent, "paper_choices", ())]}))

    def serve(self) -> None:
        """Answer frames until CLOSE or the end of stdin."""
        from maglev_gym.evaluation.tiers import forbidden_read

        agent, n_obs, view, keys = self.agent, self.n_obs, self.view, self.keys
        values = struct.Struct(f"<{n_obs + len(keys)}d")
        act_header = wire.HEADER.pack(values.size, wire.ACT)
        act_frame = wire.HEADER.size + values.size
        action_frame, action_size = wire.ACTION_WITH_CPU, wire.ACTION_SIZE
        reader, send, cpu = self.reader, self.send, time.thread_time_ns
        fd = reader.fd
        while True:
            if not reader.buffer:  # the usual ACT: one whole frame in one read
                data = os.read(fd, 1 << 16)
                if not data:
                    return
                if len(data) == act_frame and data[:5] == act_header:
                    kind, payload = wire.ACT, data[5:]
                else:
                    reader.buffer = data
                    kind = -1
            else:
                kind = -1
            if kind < 0:
                try:
                    kind, payload = reader.next()
                except EOFError:
                    return
            if kind == wire.ACT:
                if len(payload) != values.size:
                    raise wire.ProtocolError(f"ACT of {len(payload)} bytes (expected "
                                             f"{values.size})")
                v = values.unpack(payload)
                obs = np.array(v[:n_obs], dtype=np.float32)
                info = view(dict(zip(keys, v[n_obs:])))
                c0 = cpu()
                try:
                    action = agent.act(obs, info)
                except Exception as exc:  # the agent's failure: reported, the episode fails
                    forbidden = forbidden_read(exc)
                    traceback.print_exc()
                    self.error(str(forbidden) if forbidden is not None
                               else f"act raised {_one_line(exc)}")
                    continue
                c1 = cpu()
                flat = np.asarray(action, dtype=np.float64).reshape(-1)
                if flat.size != action_size:
                    self.error(f"act returned {flat.size} values (expected {action_size})")
                    continue
                send(action_frame.pack(action_frame.size - 5, wire.ACTION, *flat.tolist(),
                                       c1 - c0))
            elif kind == wire.RESET:
                agent.reset(seed=wire.unpack_seed(payload))
            elif kind == wire.DIAGNOSTICS:
                slot = None if not payload or self.version < 2 else wire.unpack_slot(payload)
                send(wire.pack_json(wire.DIAGNOSTICS, self.slot_diagnostics(slot)))
            elif kind == wire.RESET_BATCH and self.version >= 2:
                self.reset_batch(wire.unpack_seeds(payload))
            elif kind == wire.ACT_BATCH and self.version >= 2:
                self.act_batch(*wire.unpack_act_batch(payload, n_obs + len(keys), self.n_slots))
            elif kind == wire.CLOSE:
                return
            else:
                raise wire.ProtocolError(f"unexpected {wire.FRAME_NAMES[kind]} frame")


    # -- version 2: a batch of episodes ------------------------------------------------------
    def slot_diagnostics(self, slot: int | None) -> dict:
        """The counters of ``slot`` (None: of the single episode): its instance's, or a
        batch-native class's ``diagnostics(slot)``."""
        if slot is None:
            return self.diagnostics(self.agent)
        if slot >= self.n_slots:
            raise wire.ProtocolError(f"DIAGNOSTICS of slot {slot} (the batch has {self.n_slots})")
        if self.batched:
            return self.diagnostics(self.agent, slot)
        return self.diagnostics(self.agents[slot])

    def reset_batch(self, seeds: list[int]) -> None:
        """Start ``len(seeds)`` episodes: the class's ``reset_batch``, or one instance each."""
        self.n_slots = len(seeds)
        self.batched = self.native and len(seeds) > 1
        if self.batched:
            self.agent.reset_batch(seeds)  # type: ignore[attr-defined]
            return
        while len(self.agents) < len(seeds):
            self.agents.append(self.build())
        for agent, seed in zip(self.agents, seeds):
            agent.reset(seed=seed)

    def act_batch(self, slots: np.ndarray, values: np.ndarray) -> None:
        """Answer one ACT_BATCH: a SLOT_ERROR for each episode whose act failed, then the
        ACTION_BATCH (NaN where an act failed) with the CPU and wall time of the acts alone
        (the agent's own calls, not the frame's decoding)."""
        batch_view, forbidden_read = self.batch_view, self.forbidden_read
        n_obs, keys, cpu, wall = self.n_obs, self.keys, time.thread_time_ns, time.perf_counter_ns
        actions = np.full(len(slots), np.nan)
        cpu_ns = wall_ns = 0
        if self.batched:
            info = batch_view(self.tier, {k: values[:, n_obs + j] for j, k in enumerate(keys)},
                              slots)
            obs = values[:, :n_obs].astype(np.float32)
            c0, w0 = cpu(), wall()
            try:
                out = self.agent.act_batch(obs, info)  # type: ignore[attr-defined]
            except Exception as exc:  # the whole batch's act failed: every episode's
                traceback.print_exc()
                forbidden = forbidden_read(exc)
                text = str(forbidden) if forbidden is not None else f"act_batch raised {_one_line(exc)}"
                for slot in slots.tolist():
                    self.send(wire.pack_slot_error(slot, text))
                out = actions
            cpu_ns, wall_ns = cpu() - c0, wall() - w0
            flat = np.asarray(out, dtype=np.float64).reshape(-1)
            if flat.size == len(slots):
                actions = flat
            else:
                for slot in slots.tolist():
                    self.send(wire.pack_slot_error(slot, f"act_batch returned {flat.size} "
                                                         f"values (expected {len(slots)})"))
        else:
            rows = values.tolist()
            for j, slot in enumerate(slots.tolist()):
                v = rows[j]
                obs = np.array(v[:n_obs], dtype=np.float32)
                info = self.view(dict(zip(keys, v[n_obs:])))
                agent = self.agents[slot]
                c0, w0 = cpu(), wall()
                try:
                    action = agent.act(obs, info)
                except Exception as exc:  # this episode's failure: reported, the others go on
                    cpu_ns, wall_ns = cpu_ns + cpu() - c0, wall_ns + wall() - w0
                    forbidden = forbidden_read(exc)
                    traceback.print_exc()
                    self.send(wire.pack_slot_error(slot, str(forbidden) if forbidden is not None
                                                   else f"act raised {_one_line(exc)}"))
                    continue
                cpu_ns, wall_ns = cpu_ns + cpu() - c0, wall_ns + wall() - w0
                flat = np.asarray(action, dtype=np.float64).reshape(-1)
                if flat.size != wire.ACTION_SIZE:
                    self.send(wire.pack_slot_error(slot, f"act returned {flat.size} values "
                                                         f"(expected {wire.ACTION_SIZE})"))
                    continue
                actions[j] = flat[0]
        self.send(wire.pack_action_batch(actions, cpu_ns, wall_ns))


def main(argv: list[str] | None = None) -> int:
    """Serve the agent named by ``argv[0]`` on stdin/stdout (module docstring); ``argv[1]``, if
    given, is the submission folder, put first on the import path."""
    args = sys.argv[1:] if argv is None else argv
    # The protocol keeps private copies of stdin/stdout; fd 1 and sys.stdout become stderr, so
    # an agent's print() cannot corrupt a frame.
    rfd, wfd = os.dup(0), os.dup(1)
    os.dup2(2, 1)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    sys.stdout = sys.stderr
    if len(args) not in (1, 2):
        os.write(2, b"usage: python -m maglev_gym.evaluation.runner SPEC [SUBMISSION_FOLDER]\n")
        return 2
    if len(args) == 2:  # a submission folder: its modules import first
        sys.path.insert(0, args[1])
    session = _Session(args[0], rfd, wfd)
    try:
        session.start()
    except Exception as exc:
        from maglev_gym.common.errors import UserInputError

        if not isinstance(exc, UserInputError | wire.ProtocolError):
            traceback.print_exc()
        session.error(str(exc).strip().splitlines()[0] if isinstance(exc, UserInputError)
                      else _one_line(exc))
        return 2
    try:
        session.serve()
    except wire.ProtocolError as exc:
        session.error(f"protocol error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
