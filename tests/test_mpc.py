"""MPC / MPC-fd (paper Section 3): prediction, QP correctness, pitfall guards, paper ordering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import proxsuite
import pytest
import qpsolvers

import maglev_gym  # noqa: F401
from maglev_gym import agents
from maglev_gym.agents.mpc import MPC, MPCFd, MPCSettings
from maglev_gym.agents.prediction import condensed_prediction
from maglev_gym.agents.qp import ProxsuiteQP, newton_step, unconstrained_minimizer

PAPER_STEPS = 10_000


def paper_env(load, plant="linear", **kw):
    return gym.make("MaglevEMS-v0", plant=plant, load=load, initial_gap_offset_m=0.0, **kw)


def exact_first_input(agent) -> tuple[float, np.ndarray]:
    qp = agent.last_problem()
    return float(qpsolvers.solve_problem(qp.to_qpsolvers(), solver="daqp").x[0]), qp


def run_episode(name, env, steps, check_exact=False, reset_options=None, **overrides):
    """Peak |gap - 10 mm| [m], worst |fast - exact| first input [A], diagnostics.

    MPC agents run the QP fast path on every step here (the configs' closed-form shortcut is
    switched off unless a test asks for it).
    """
    if name.startswith("mpc"):
        overrides.setdefault("unconstrained_shortcut", False)
    agent = agents.make(name, env, **overrides)
    obs, info = env.reset(seed=0, options=reset_options)
    agent.reset(seed=0)
    peak = worst = 0.0
    for _ in range(steps):
        action = agent.act(obs, info)
        if check_exact:
            exact, _ = exact_first_input(agent)
            worst = max(worst, abs(exact - agent.last_first_input_a))
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated
        peak = max(peak, abs(info["gap_m"] - 0.01))
    return peak, worst, agent.diagnostics()


@pytest.fixture(scope="module")
def paper_runs():
    """The paper scenarios (linear plant, 10 s), each MPC step checked against daqp."""
    out = {}
    for load in ("steady", "harmonic"):
        env = paper_env(load)
        for name in ("pid", "mpc", "mpc-fd"):
            out[load, name] = run_episode(name, env, PAPER_STEPS, check_exact=name != "pid")
    return out


@pytest.mark.slow
@pytest.mark.parametrize("load", ["steady", "harmonic"])
def test_paper_ordering(paper_runs, load):
    """Paper Section 4: MPC-fd < MPC < PID in peak gap deviation."""
    peaks = {name: paper_runs[load, name][0] for name in ("pid", "mpc", "mpc-fd")}
    assert peaks["mpc-fd"] < peaks["mpc"] < peaks["pid"], peaks


@pytest.mark.slow
@pytest.mark.parametrize("load", ["steady", "harmonic"])
@pytest.mark.parametrize("name", ["mpc", "mpc-fd"])
def test_fast_path_exact_on_every_step(paper_runs, load, name):
    _, worst, diag = paper_runs[load, name]
    assert worst < 1e-4
    assert diag["qp_failures"] == diag["fallbacks"] == diag["softened_steps"] == 0
    assert diag["qp_solves"] == PAPER_STEPS


def test_prediction_matches_euler_recursion():
    spec = paper_env("none").unwrapped.control_spec
    a2, b2, g2, c2 = spec.model.euler(spec.dt_s)
    assert np.allclose(b2, spec.dt_s * spec.model.continuous()[1])  # B2 = T B1, not I + T B1
    pred = condensed_prediction(a2, b2, g2, c2, 20)
    rng = np.random.default_rng(0)
    x0, us, f = np.array([1e-3, 0.02]), rng.normal(size=20), 2500.0
    x, ys = x0.copy(), []
    for u in us:
        x = a2 @ x + b2[:, 0] * u + g2[:, 0] * f  # Eq. 10, f held (Eq. 13)
        ys.append((c2 @ x)[0])
    assert np.allclose(pred.phi @ x0 + pred.bbar @ us + pred.gbar * f, ys, rtol=0, atol=1e-15)


def test_feedback_correction_uses_previous_one_step_prediction():
    """Eq. 14: e_k = measured y(k) - y(k|k-1); the correction shifts all outputs by delta e."""
    env = paper_env("steady")
    spec = env.unwrapped.control_spec
    agent = MPC(spec)
    a2, b2, g2, c2 = spec.model.euler(spec.dt_s)
    obs, info = env.reset(seed=0)
    for _ in range(300):
        x = np.array([float(obs[0]) * 1e-3, float(obs[1]) * 1e-2])
        action = agent.act(obs, info)
        du = agent.last_first_input_a
        obs, _, _, _, info = env.step(action)
        predicted_mm = 1e3 * (c2 @ (a2 @ x + b2[:, 0] * du))[0]
    agent.act(obs, info)
    assert agent.last_correction_mm == pytest.approx(float(obs[0]) - predicted_mm, abs=1e-12)


def test_unconstrained_qp_is_closed_form_and_one_newton_step():
    env = paper_env("harmonic")
    agent = MPCFd(env.unwrapped.control_spec)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(1)
    P = agent.settings.horizon
    for k in range(400):
        action = agent.act(obs, info)
        if k % 100 == 99:
            qp = agent.last_problem()
            fast = agent._solver.qp.results.x[:P]
            H, g = qp.H[:P, :P], qp.g[:P]  # slack at 0 and no constraint active
            closed = unconstrained_minimizer(H, g)
            assert np.max(np.abs(fast - closed)) < 1e-6
            for _ in range(3):
                start = rng.normal(scale=30.0, size=P)
                assert np.allclose(newton_step(H, g, start), closed, rtol=0, atol=1e-9)
        obs, _, _, _, info = env.step(action)


def test_hard_transient_constraints_soft_exact_and_never_raise():
    """Start 3.5 mm low, a 9 kN step, a 1 mm gap band: current limits and the soft gap
    constraint are active; the fast path still matches daqp and nothing raises."""
    env = paper_env("step", plant="nonlinear", load_kwargs={"magnitude_n": 9000.0, "time_s": 0.3})
    _, worst, diag = run_episode("mpc", env, 1200, check_exact=True,
                                 reset_options={"gap_m": 0.0135}, gap_band_m=0.001)
    assert worst < 1e-4
    assert diag["softened_steps"] > 0 and diag["current_limited_steps"] > 0
    assert diag["qp_failures"] == 0
    # Pitfall 4 guard: mu_in was reset after the transient and iterations stayed low.
    assert diag["mu_in_resets"] > 0
    assert diag["iterations_max"] < 100


def test_solver_failure_falls_back_without_raising():
    env = paper_env("step", load_kwargs={"time_s": 0.05})
    _, _, diag = run_episode("mpc-fd", env, 300, reset_options={"gap_m": 0.0125}, max_iter=1)
    assert diag["qp_failures"] > 0 and diag["fallbacks"] == diag["qp_failures"]


def test_proxsuite_pitfall_guards():
    spec = paper_env("none").unwrapped.control_spec
    agent = MPC(spec)
    fast = agent._solver
    guess = proxsuite.proxqp.InitialGuess
    assert isinstance(fast, ProxsuiteQP)
    st = fast.qp.settings
    assert st.check_duality_gap and st.eps_duality_gap_abs <= 1e-9
    # No warm start and no init before the first solve; warm start only after it.
    assert not fast.solved_once and st.initial_guess == guess.NO_INITIAL_GUESS
    obs, info = paper_env("none").reset(seed=0)
    agent.act(obs, info)
    assert fast.solved_once and st.initial_guess == guess.WARM_START_WITH_PREVIOUS_RESULT
    # A failure makes the next solve start cold (init, then solve) rather than update.
    fast.solved_once = False
    agent.act(obs, info)
    assert fast.solved_once


def test_stale_multipliers_not_reported_solved():
    """Pitfall 3: alternate between QPs with different active sets; each answer is exact."""
    spec = paper_env("none").unwrapped.control_spec
    agent = MPC(spec, MPCSettings(gap_band_m=0.0005))
    obs_a = np.array([3.0, 20.0], dtype=np.float32)   # 3 mm low, opening at 0.2 m/s
    obs_b = np.array([-1.0, -10.0], dtype=np.float32)
    for k in range(40):
        agent.reset()
        agent.act(obs_a if k % 2 else obs_b, {})
        exact, _ = exact_first_input(agent)
        assert abs(exact - agent.last_first_input_a) < 1e-4
        assert agent.diagnostics()["qp_failures"] == 0


@pytest.mark.parametrize("solver", ["daqp", "quadprog", "proxqp"])
def test_qpsolvers_backends_agree_with_fast_path(solver):
    env = paper_env("harmonic")
    fast, other = agents.make("mpc-fd", env), agents.make("mpc-fd", env, solver=solver)
    obs, info = env.reset(seed=0)
    for _ in range(200):
        action = fast.act(obs, info)
        other.act(obs, info)
        assert abs(fast.last_first_input_a - other.last_first_input_a) < 1e-4
        obs, _, _, _, info = env.step(action)


@pytest.mark.parametrize("load, kwargs, options, band", [
    ("harmonic", {}, None, None),
    ("step", {"magnitude_n": 9000.0, "time_s": 0.3}, {"gap_m": 0.0135}, 0.001),
])
def test_unconstrained_shortcut_is_exact(load, kwargs, options, band):
    env = paper_env(load, plant="nonlinear", load_kwargs=kwargs)
    _, worst, diag = run_episode("mpc-fd", env, 800, check_exact=True, reset_options=options,
                                 gap_band_m=band, unconstrained_shortcut=True)
    assert worst < 1e-4
    assert diag["shortcut_steps"] > 0
    assert diag["qp_solves"] == (diag["steps"] - diag["shortcut_steps"])
    assert (diag["qp_solves"] > 0) == (band is not None)


def test_horizon_is_bounded():
    """``--set horizon=100000`` would need tens of GiB of QP matrices: refused with the limit."""
    env = gym.make("MaglevEMS-v0", plant="linear")
    with pytest.raises(ValueError, match="horizon.*<= 1000"):
        agents.make("mpc", env, horizon=100_000)
