"""The env's integrator against an independent tight-tolerance integration (scipy solve_ivp).

Both run the same closed loop (a discrete PID on the true state, zero-order-hold current), so
an unstable plant's errors do not grow; the reference integrates the continuous ODE of Eq. 1
(nonlinear) or Eq. 9 (linear) with the load evaluated in continuous time.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from maglev_gym.dynamics.magnet import magnet_force_n
from maglev_gym.envs.single import MaglevEMSEnv

KP, KI, KD = 7000.0, 1000.0, 800.0  # paper Fig. 3 gains, used only as a stabilizing loop


def _pid_current(spec, gap_m, vel, integral):
    e = gap_m - spec.reference_gap_m
    i = spec.operating_current_a + KP * e + KI * integral + KD * vel
    return float(np.clip(i, 0.0, spec.current_max_a))


def _run_env(env, steps):
    _, info = env.reset(seed=0, options={"gap_m": 0.0105})
    spec = env.control_spec
    gaps, integral = [info["gap_m"]], 0.0
    for _ in range(steps):
        i = _pid_current(spec, info["gap_m"], info["velocity_m_s"], integral)
        integral += (info["gap_m"] - spec.reference_gap_m) * spec.dt_s
        _, _, term, _, info = env.step(spec.current_to_action(i))
        assert not term
        gaps.append(info["gap_m"])
    return np.array(gaps)


def _run_reference(env, steps):
    p, spec = env.params, env.control_spec
    load, lp = env.load, env._load_params
    model = env.plant.model

    def rhs(t, x, i):
        f = float(load.force_n(t, lp))
        if env.plant.name == "linear":
            return [x[1], float(model.acceleration_m_s2(x[0] - p.nominal_gap_m,
                                                        i - spec.operating_current_a, f))]
        return [x[1], p.gravity_m_s2 + (f - magnet_force_n(i, x[0], p)) / p.mass_kg]

    x = np.array([0.0105, 0.0])
    gaps, integral = [x[0]], 0.0
    for k in range(steps):
        i = _pid_current(spec, x[0], x[1], integral)
        integral += (x[0] - spec.reference_gap_m) * spec.dt_s
        sol = solve_ivp(rhs, (k * spec.dt_s, (k + 1) * spec.dt_s), x, method="DOP853",
                        rtol=1e-10, atol=1e-14, args=(i,))
        x = sol.y[:, -1]
        gaps.append(x[0])
    return np.array(gaps)


@pytest.mark.slow
@pytest.mark.parametrize("plant,load", [("linear", "steady"), ("linear", "harmonic"),
                                        ("nonlinear", "steady"), ("nonlinear", "harmonic")])
def test_env_matches_solve_ivp_over_10_s(plant, load):
    steps = 10_000
    env = MaglevEMSEnv(plant=plant, load=load)
    gap_env = _run_env(env, steps)
    gap_ref = _run_reference(env, steps)
    dev_ref = gap_ref - env.params.nominal_gap_m
    rel = np.max(np.abs(gap_env - gap_ref)) / np.max(np.abs(dev_ref))
    assert rel < 1e-6, f"max error relative to the peak gap deviation: {rel:.2e}"
