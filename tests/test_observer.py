"""Disturbance observer (agents.observer) and the mpc-dob agent (agents.mpc_dob)."""

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401  (registers MaglevEMS-v0)
from maglev_gym.agents.observer import DisturbanceObserver
from maglev_gym.dynamics.sensors import gap_sensor

LOAD_N, LOAD_T_S = 4000.0, 0.1


def _run(plant: str, noise_std_m: float, steps: int = 700, seed: int = 0):
    """PID (paper Fig. 3 gains) on a 4 kN step load at 0.1 s; the observer sees the gap through
    ``gap_sensor(noise_std_m)``. Returns (time [s], estimates [N], true loads [N])."""
    env = gym.make("MaglevEMS-v0", plant=plant, load="step",
                   load_kwargs={"magnitude_n": LOAD_N, "time_s": LOAD_T_S})
    spec = env.unwrapped.control_spec
    ob = DisturbanceObserver(spec)
    sensor = gap_sensor(noise_std_m, 0.0, 0)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    ob.reset(sensor.reset(info["gap_m"] - spec.reference_gap_m))
    integ, est, true = 0.0, [], []
    for _ in range(steps):
        d = spec.observation.decode(obs)
        e, v = float(d["gap_error"]), float(d["gap_rate"])
        integ += e * spec.dt_s
        action = spec.current_to_action(spec.operating_current_a + 7000 * e + 800 * v
                                        + 1000 * integ)
        applied = float(spec.action_to_current_a(action[0]))
        obs, _, term, _, info = env.step(action)
        assert not term
        ob.update(applied, sensor.measure(info["gap_m"] - spec.reference_gap_m, rng))
        est.append(ob.disturbance_n)
        true.append(info["disturbance_n"])
    t = spec.dt_s * np.arange(1, steps + 1)
    return t, np.array(est), np.array(true)


def test_estimate_converges_to_a_constant_load_within_1_percent_after_0_5_s():
    t, est, true = _run("linear", 1e-9)
    after = t >= LOAD_T_S + 0.5
    assert np.all(np.abs(est[after] - LOAD_N) < 0.01 * LOAD_N)
    assert np.all(np.abs(est[t < LOAD_T_S]) < 1.0)  # no load: no phantom estimate


def test_estimate_is_robust_to_gap_noise():
    t, est, _ = _run("linear", 10e-6, steps=1000)
    after = t >= LOAD_T_S + 0.5
    assert abs(est[after].mean() - LOAD_N) < 0.01 * LOAD_N
    assert est[after].std() < 0.03 * LOAD_N  # about 1 % measured


def test_nonlinear_plant_gives_the_lumped_disturbance():
    """On Eq. 1 the linear model's residual adds to the load: the estimate is still steady."""
    t, est, _ = _run("nonlinear", 1e-9)
    late = est[t >= LOAD_T_S + 0.5]
    assert np.ptp(late) < 0.02 * LOAD_N
    assert LOAD_N * 0.95 < late.mean() < LOAD_N * 1.4


def test_observer_is_stable_and_batched():
    env = gym.make("MaglevEMS-v0", plant="linear")
    ob = DisturbanceObserver(env.unwrapped.control_spec)
    assert np.all(np.abs(ob.error_poles) < 1.0)
    ob.reset()
    x = ob.update(np.full(3, 20.0), np.array([0.0, 1e-4, -1e-4]))
    assert x.shape == (3, 3) and ob.disturbance_n.shape == (3,)
    with pytest.raises(ValueError, match="gap_noise_std_m"):
        DisturbanceObserver(env.unwrapped.control_spec, gap_noise_std_m=0.0)


def test_mpc_dob_runs_without_privileged_information():
    from maglev_gym.agents.mpc import MPC, MPCFd
    from maglev_gym.agents.mpc_dob import MPCDOB

    peaks = {}
    for cls in (MPC, MPCFd, MPCDOB):
        env = gym.make("MaglevEMS-v0", plant="linear", load="step",
                       load_kwargs={"magnitude_n": LOAD_N, "time_s": LOAD_T_S})
        agent = cls(env.unwrapped.control_spec)
        agent.reset()
        obs, info = env.reset(seed=0, options={"gap_m": 0.010})
        peak = 0.0
        for _ in range(600):
            # mpc-dob gets an empty info: it must not read the measured disturbance
            obs, _, term, _, info = env.step(agent.act(obs, info if cls is MPCFd else {}))
            assert not term
            peak = max(peak, abs(info["gap_m"] - 0.010))
        peaks[cls.information] = peak
    assert MPCDOB.information == "estimated"
    assert agent.disturbance_estimate_n == pytest.approx(LOAD_N, rel=0.01)
    # measured 0.03 mm < estimated 0.62 mm < none 1.17 mm (peak gap deviation, 4 kN step)
    assert peaks["measured"] < peaks["estimated"] < 0.7 * peaks["none"]
