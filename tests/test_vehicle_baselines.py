"""The vehicle's baselines (``maglev_gym.vehicle.controllers``) and their comparison command
(``maglev_gym.vehicle.baselines``): the laws and gains against the single magnet's agents
(which the vehicle layer may not import), the modal LQR against a DARE of a hand-built modal
model, the sampled loops' stability, levitation through the load step, the command's files and
its refusals."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.linalg import block_diag, expm, solve_discrete_are

import maglev_gym  # noqa: F401  (registers the envs)
from maglev_gym.agents.base import control_spec_of
from maglev_gym.agents.lqr import LQR, LQRSettings
from maglev_gym.agents.pid import PID, PIDSettings
from maglev_gym.cli.main import main
from maglev_gym.dynamics.magnet import linear_coefficients
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.vehicle import Vehicle, VehicleParams
from maglev_gym.envs.spec import ControlSpec, ObservationLayout
from maglev_gym.evaluation.metrics import paired_difference_ci95
from maglev_gym.vehicle import baselines
from maglev_gym.vehicle.controllers import (
    PAPER_MODEL,
    PAPER_PID_GAINS,
    BrysonScales,
    DecentralisedLQR,
    DecentralisedPID,
    ModalLQR,
    VehicleControlSpec,
    closed_loop_radius,
    magnet_share_model,
    paper_equivalent_gains,
)


def _spec(n_magnets: int = 2) -> VehicleControlSpec:
    return VehicleControlSpec.for_vehicle(Vehicle(VehicleParams.for_magnets(n_magnets)))


def _single_magnet_spec(spec: VehicleControlSpec) -> ControlSpec:
    """A ``MaglevEMS-v0`` ControlSpec with the vehicle magnet's share, i_op and current range."""
    i_op, m = spec.operating_current_a, spec.vehicle.params.magnet
    return ControlSpec(dt_s=spec.dt_s, model=magnet_share_model(spec.vehicle.params),
                       operating_current_a=i_op, action_scale_a=spec.action_scale_a,
                       current_max_a=i_op + spec.du_max_a, reference_gap_m=m.nominal_gap_m,
                       gap_band_m=1e-3, gap_min_m=m.gap_min_m, gap_max_m=m.gap_max_m,
                       observation=ObservationLayout(("gap_error", "gap_rate")),
                       current_min_a=i_op + spec.du_min_a)


def test_pid_gains_and_law_are_the_single_magnets():
    """The paper's gains are ``agents.pid.PIDSettings``', and on one magnet the vehicle PID
    gives ``agents.pid.PID``'s actions step by step, saturation and anti-windup included."""
    settings = PIDSettings()
    assert (PAPER_PID_GAINS.kp_a_m, PAPER_PID_GAINS.ki_a_m_s, PAPER_PID_GAINS.kd_a_s_m) == \
        (settings.kp_a_m, settings.ki_a_m_s, settings.kd_a_s_m) == (7000.0, 1000.0, 800.0)
    spec = _spec(1)
    ours, theirs = DecentralisedPID(spec), PID(_single_magnet_spec(spec), settings)
    rng = np.random.default_rng(5)
    saturated = 0
    for k in range(400):  # a slow swing to +-6 mm that saturates, with noise
        e_mm = 6.0 * math.sin(k / 40.0) + rng.normal(0.0, 0.3)
        rate_cm_s = rng.normal(0.0, 2.0)
        obs = np.array([e_mm, rate_cm_s, 0.0], dtype=np.float32)
        a = ours.act(obs, {})
        b = theirs.act(obs[:2], {})
        saturated += abs(float(a[0])) >= 1.0 or float(a[0]) * 40.0 <= spec.du_min_a + 1e-9
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
    assert saturated > 20 and ours.held_steps[0] > 0


def test_paper_gains_are_unstable_on_the_vehicle_and_their_equivalent_is_not():
    """The paper's gains on the vehicle's magnet: the sampled loop diverges (radius 5.8); the
    paper-equivalent gains keep the paper's closed-loop poles on the share m_f / K."""
    spec = _spec(2)
    assert closed_loop_radius(spec, DecentralisedPID(spec).law) == pytest.approx(5.8356, abs=1e-3)
    model = magnet_share_model(spec.vehicle.params)
    gains = paper_equivalent_gains(model)
    assert (gains.kp_a_m, gains.ki_a_m_s, gains.kd_a_s_m) == pytest.approx(
        (3966.22, 292.38, 233.91), abs=0.01)
    assert closed_loop_radius(spec, DecentralisedPID(spec, gains).law) < 1.0

    def poles(m, ki, kz, g):  # m s^3 + Ki KD s^2 + (Ki KP - Kz) s + Ki KI, per unit mass
        return np.sort_complex(np.roots([1.0, ki * g.kd_a_s_m / m, (ki * g.kp_a_m - kz) / m,
                                         ki * g.ki_a_m_s / m]))

    p = PAPER_MODEL
    np.testing.assert_allclose(poles(model.mass_kg, model.ki_n_a, model.kz_n_m, gains),
                               poles(p.mass_kg, p.ki_n_a, p.kz_n_m, PAPER_PID_GAINS), rtol=1e-9)
    assert (p.mass_kg, p.ki_n_a) == pytest.approx((330.0, 273.72), abs=0.01)


def test_decentralised_lqr_on_one_magnet_is_the_single_magnet_lqr():
    """K = 1 with the Table 1 magnet as its frame (330 kg, a negligible body, no air spring): the
    vehicle's LQR gain is ``agents.lqr.LQR``'s on ``MaglevEMS-v0`` (nonlinear plant); and on
    K = 2 each magnet's gain is ``agents.lqr.LQR``'s on the magnet's share."""
    magnet = MagnetParams()
    params = VehicleParams(magnet=magnet, n_magnets=1, frame_mass_kg=magnet.mass_kg,
                           body_mass_kg=1e-9, air_spring_stiffness_n_m=0.0,
                           air_spring_damping_n_s_m=0.0)
    one = VehicleControlSpec.for_vehicle(Vehicle(params))
    single = LQR(control_spec_of(gym.make("MaglevEMS-v0", plant="nonlinear")), LQRSettings())
    np.testing.assert_allclose(DecentralisedLQR(one).magnet_gain(), single.gain, rtol=1e-6)
    spec = _spec(2)
    ours = DecentralisedLQR(spec)
    np.testing.assert_allclose(ours.magnet_gain(), LQR(_single_magnet_spec(spec)).gain,
                               rtol=1e-12)
    assert np.allclose(ours.law.c_e, -ours.magnet_gain()[0, 0] * np.eye(2))
    s = BrysonScales()
    assert (s.gap_scale_m, s.rate_scale_m_s, s.integral_scale_m_s, s.current_scale_a) == \
        (LQRSettings().gap_scale_m, LQRSettings().rate_scale_m_s,
         LQRSettings().integral_scale_m_s, LQRSettings().current_scale_a)


def test_modal_lqr_gain_is_the_dare_of_the_hand_built_modal_model():
    """Heave and pitch of the frame on K = 2 magnets, written out by hand (the body held, the
    air spring a spring and damper on heave), ZOH by ``expm``, integrals appended: the DARE
    gain with Q = P'P / scale^2 per block equals ``ModalLQR.modal_gain``; the law applies it
    to pinv(P) e."""
    spec = _spec(2)
    p = spec.vehicle.params
    ki, kz = linear_coefficients(p.magnet, p.balance_current_a, p.magnet.nominal_gap_m)
    x = np.array([1.5, -1.5])
    layout = np.column_stack([np.ones(2), x])
    inertia = np.diag([p.frame_mass_kg, p.frame_mass_kg * 3.0**2 / 12.0])
    inv = np.linalg.inv(inertia)
    stiffness = inv @ (kz * layout.T @ layout)
    stiffness[0, 0] -= p.air_spring_stiffness_n_m / p.frame_mass_kg
    damping = np.zeros((2, 2))
    damping[0, 0] = -p.air_spring_damping_n_s_m / p.frame_mass_kg
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [stiffness, damping]])
    b = np.vstack([np.zeros((2, 2)), -ki * inv @ layout.T])
    t = spec.dt_s
    m = expm(np.block([[a, b], [np.zeros((2, 6))]]) * t)
    ad = np.eye(6)
    ad[:4, :4] = m[:4, :4]
    ad[4:, :2] = t * np.eye(2)
    bd = np.vstack([m[:4, 4:], np.zeros((2, 2))])
    gram = layout.T @ layout
    q = block_diag(gram / 1e-3**2, gram / 0.05**2, gram / 1e-4**2)
    r = np.eye(2) / 10.0**2
    pr = solve_discrete_are(ad, bd, q, r)
    reference = np.linalg.solve(r + bd.T @ pr @ bd, bd.T @ pr @ ad)
    controller = ModalLQR(spec)
    np.testing.assert_allclose(controller.modal_gain(), reference, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(controller.law.c_e, -reference[:, :2] @ np.linalg.inv(layout),
                               rtol=1e-7)
    for k in (2, 4):
        s = _spec(k)
        assert closed_loop_radius(s, ModalLQR(s).law) < 1.0
        assert closed_loop_radius(s, DecentralisedLQR(s).law) <= 1.0 + 1e-9  # K = 4: warp's 1


def test_single_env_and_batch_agree():
    """obs (3 K,) -> action (K,) on the single env; N observations at once give each row."""
    env = gym.make("MaglevVehicle-v0")
    controller = ModalLQR.for_env(env)
    obs, info = env.reset(seed=3)
    controller.reset(seed=3)
    batch = ModalLQR.for_env(env)
    batch.reset(n_envs=2)
    for _ in range(50):
        action = controller.act(obs, info)
        both = batch.act(np.stack([obs, obs]), info)
        assert action.shape == (2,) and action.dtype == np.float32
        np.testing.assert_array_equal(both[0], action)
        np.testing.assert_array_equal(both[1], action)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("baselines")
    rc = main(["vehicle", "baselines", "--seeds", "2", "--scenario", "vehicle-load-step", "--out",
               str(out)])
    return rc, out


def test_command_writes_both_files_and_each_controller_levitates(written):
    """The command on 2 seeds of the load step: both files; every controller but the paper's
    raw gains holds each gap within 2.5 mm through the 2-6 kN step; the LQRs bring the gaps
    back to within 20 um by the end (integral action), the PID within its slow 5 s integral."""
    rc, out = written
    assert rc == 0
    data = json.loads((out / "baselines.json").read_text())
    text = (out / "baselines.md").read_text()
    assert data["seeds"] == [0, 1] and data["run"]["settings"]["seeds"] == 2
    scenario = data["scenarios"]["vehicle-load-step"]
    assert set(scenario["controllers"]) == set(baselines.CONTROLLER_NAMES)
    assert "| vehicle-load-step | modal-lqr |" in text and "modal-lqr - pid" in text
    for name in ("pid", "lqr", "modal-lqr"):
        for row in scenario["controllers"][name]["seeds"]:
            assert not row["failed"] and row["steps"] == scenario["steps"]
            assert max(row["peak_gap_error_m"]) < 2.5e-3
            assert 0.0 < row["score_rms_gap_error_m"] < 1.5e-3
    pair = scenario["paired"]["modal-lqr - pid"]["score_rms_gap_error_m"]
    rows = {c: {r["seed"]: r["score_rms_gap_error_m"] for r in scenario["controllers"][c]["seeds"]}
            for c in ("pid", "modal-lqr")}
    reference = paired_difference_ci95(rows["pid"], rows["modal-lqr"])
    assert pair["mean"] == pytest.approx(reference.mean, rel=1e-6)
    assert pair["ci95"] == pytest.approx(reference.ci95, rel=1e-6)


def test_lqrs_return_the_gaps_to_nominal():
    """After the load step (at 1-2 s), both LQRs' integrals restore the gaps by 5 s."""
    scenario = baselines.load_vehicle_scenario("vehicle-load-step")
    for name in ("lqr", "modal-lqr"):
        env = gym.make("MaglevVehicle-v0", **scenario.options)
        controller = baselines.make_controller(name, VehicleControlSpec.of(env))
        obs, info = env.reset(seed=0)
        controller.reset()
        for _ in range(scenario.steps):
            obs, _, terminated, _, info = env.step(controller.act(obs, info))
            assert not terminated
        assert np.abs(info["gap_m"] - 0.010).max() < 2e-5, name
        assert abs(info["body_load_n"]) >= 2000.0


def test_bad_input_is_one_clear_line(capsys):
    """A bad seed count, scenario or controller: one ``maglev-bench vehicle`` error line, exit 2;
    the voltage actuator and a wrong observation shape: one ValueError."""
    for argv in (["--seeds", "1"], ["--scenario", "vehicle-nope"], ["--seeds", "2", "--scenario",
                                                                   "paper-steady"]):
        try:
            rc = main(["vehicle", "baselines", *argv, "--out", "/nonexistent/never"])
        except SystemExit as exc:  # an argument the parser refuses
            rc = exc.code
        assert rc == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("maglev-bench vehicle"), err
        assert "error: " in err[0], err
    with pytest.raises(ValueError, match="unknown controller"):
        baselines.compare(2, controllers=["mpc"])
    with pytest.raises(ValueError, match="actuator='current'"):
        ModalLQR.for_env(gym.make("MaglevVehicle-v0", actuator="voltage"))
    with pytest.raises(ValueError, match="MaglevVehicle-v0 env"):
        VehicleControlSpec.of(gym.make("MaglevEMS-v0"))
    controller = DecentralisedPID(_spec(2))
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        controller.act(np.zeros(4, dtype=np.float32), {})
