"""Small agents for the harness and CLI tests (stand-ins for ``maglev_gym.agents``, importable
as ``toy_agents:PID`` with ``tests/`` on the path). Each is built as ``Class(control_spec,
**overrides)``: it gets the env's ``ControlSpec``, never the env."""

from __future__ import annotations

import numpy as np

from maglev_gym.agents.base import control_spec_of


class PID:
    """The paper's PID (KP = 7000 A/m, KI = 1000 A/(m s), KD = 800 A s/m) on the gap error."""

    information = "none"

    def __init__(self, spec, kp: float = 7000.0, ki: float = 1000.0, kd: float = 800.0) -> None:
        self.spec = control_spec_of(spec)  # the harness gives the ControlSpec; tests may pass an env
        self.kp, self.ki, self.kd = kp, ki, kd
        self.integral_m_s = 0.0

    def reset(self, seed: int | None = None) -> None:
        self.integral_m_s = 0.0

    def act(self, obs, info) -> np.ndarray:
        e, rate = float(obs[0]) * 1e-3, float(obs[1]) * 1e-2
        self.integral_m_s += e * self.spec.dt_s
        di = self.kp * e + self.ki * self.integral_m_s + self.kd * rate
        return self.spec.current_to_action(self.spec.operating_current_a + di)

    def diagnostics(self) -> dict:
        return {"kp": self.kp}


class Measured(PID):
    """PID plus feed-forward of the measured disturbance (uses privileged info)."""

    information = "measured"

    def act(self, obs, info) -> np.ndarray:
        a = super().act(obs, info)
        m = self.spec.model
        return np.clip(a + info["disturbance_n"] / m.ki_n_a / self.spec.action_scale_a,
                       -1, 1).astype(np.float32)


class Falls:
    """Commands zero current: the magnet drops away (levitation lost)."""

    information = "none"

    def __init__(self, spec) -> None:
        pass

    def reset(self, seed=None) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.array([-1.0], dtype=np.float32)


class NaNAt50OnSeed(PID):
    """The toy PID, except that in the episode whose agent seed is ``seed_to_fail`` (every
    episode if it is -1) it returns NaN at step 50."""

    def __init__(self, spec, seed_to_fail: int = -1, **kwargs) -> None:
        super().__init__(spec, **kwargs)
        self.seed_to_fail = seed_to_fail

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.seed, self.steps = seed, 0

    def act(self, obs, info) -> np.ndarray:
        self.steps += 1
        if self.seed_to_fail in (-1, self.seed) and self.steps == 51:
            return np.array([np.nan], dtype=np.float32)
        return super().act(obs, info)


class ReadsTrueGap(PID):
    """Declares tier ``none`` but reads the true gap from ``info`` (the harness forbids it)."""

    def act(self, obs, info) -> np.ndarray:
        e = float(info["gap_m"]) - 0.01
        return super().act(np.array([e * 1e3, obs[1]], dtype=np.float32), info)


class Undeclared:
    """No ``information`` attribute (the harness enforces tier ``none``); holds the current."""

    def __init__(self, spec) -> None:
        pass

    def reset(self, seed=None) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.zeros(1, dtype=np.float32)


class BatchPID(PID):
    """``PID`` for a batch of episodes at once (``reset_batch`` / ``act_batch``): the same law on
    (n,) arrays, one integral per slot; its actions equal ``PID``'s bit for bit."""

    def reset_batch(self, seeds) -> None:
        self.integrals_m_s = np.zeros(len(seeds))

    def act_batch(self, obs, info) -> np.ndarray:
        slots = np.asarray(info["slot"])
        out = np.empty(len(slots))
        for j, slot in enumerate(slots.tolist()):  # the scalar law: the same floats as PID's
            e, rate = float(obs[j, 0]) * 1e-3, float(obs[j, 1]) * 1e-2
            self.integrals_m_s[slot] += e * self.spec.dt_s
            di = self.kp * e + self.ki * self.integrals_m_s[slot] + self.kd * rate
            out[j] = self.spec.current_to_action(self.spec.operating_current_a + di)[0]
        return out

    def diagnostics(self, slot: int | None = None) -> dict:
        return {"kp": self.kp}


class FailsInItsSecondInstance(PID):
    """``PID`` whose second instance in a process raises in its fourth act (a batch's slot 1;
    one by one, every episode has the first instance and none fails)."""

    built = 0

    def __init__(self, spec) -> None:
        super().__init__(spec)
        self.index = FailsInItsSecondInstance.built
        FailsInItsSecondInstance.built += 1
        self.acts = 0

    def act(self, obs, info) -> np.ndarray:
        self.acts += 1
        if self.index == 1 and self.acts == 4:
            raise RuntimeError("slot 1 gives up")
        return super().act(obs, info)
