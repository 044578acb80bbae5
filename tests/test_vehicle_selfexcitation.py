"""Standstill vehicle-girder self-excitation (maglev_gym.vehicle.selfexcitation): the voltage
drive's linearization against finite differences, then one inertial-feedback law that grows on
a soft girder (eigenvalues and the nonlinear loop agree) and decays on the same girder made
stiff and on the rigid guideway."""

import math

import numpy as np
import pytest

from maglev_gym.vehicle.selfexcitation import (
    SELF_EXCITING,
    SOFT_GIRDER,
    STIFF_GIRDER,
    InertialFeedback,
    envelope,
    growth_rates,
    simulate,
    vehicle_on,
)


@pytest.mark.parametrize("beam", [None, SOFT_GIRDER])
def test_linearize_coil_is_the_jacobian_of_coil_derivatives(beam):
    vehicle = vehicle_on(beam)
    n, k = vehicle.n_dof, vehicle.params.n_magnets
    q0, v0 = vehicle.balanced_state()
    i0 = vehicle.params.balance_current_a
    u0 = vehicle.params.magnet.coil_resistance_ohm * i0
    x0 = np.concatenate([q0, v0, np.full(k, i0)])
    loads = np.zeros(k + 1)

    def f(x, u):
        return np.concatenate(vehicle.coil_derivatives((x[:n], x[n:2 * n], x[2 * n:]), u,
                                                       loads, 0.0))

    a, b = vehicle.linearize_coil()
    assert np.max(np.abs(f(x0, np.full(k, u0)))) < 1e-9  # the balance is an equilibrium
    eps = np.where(np.arange(len(x0)) < 2 * n, 1e-9, 1e-6)
    fd = np.column_stack([(f(x0 + e, np.full(k, u0)) - f(x0 - e, np.full(k, u0))) / (2 * e[c])
                          for c, e in enumerate(np.diag(eps))])
    fd_b = np.column_stack([(f(x0, u0 + 1e-3 * e) - f(x0, u0 - 1e-3 * e)) / 2e-3
                            for e in np.eye(k)])
    scale = np.maximum(np.abs(a), 1.0)
    assert np.max(np.abs(fd - a) / scale) < 1e-5
    assert np.allclose(fd_b, b, rtol=1e-7, atol=1e-12)


def test_soft_girder_self_excites_and_the_stiff_one_does_not():
    soft, stiff, rigid = (vehicle_on(b) for b in (SOFT_GIRDER, STIFF_GIRDER, None))
    s = growth_rates(soft, SELF_EXCITING)
    girder_hz = SOFT_GIRDER.omega_rad_s[0] / (2 * math.pi)
    assert s[0].real > 1.0  # a growing pair ...
    assert abs(abs(s[0].imag) / (2 * math.pi) - girder_hz) < 0.15 * girder_hz  # ... near 10 Hz
    assert np.all(growth_rates(stiff, SELF_EXCITING).real < -1.0)
    assert np.all(growth_rates(rigid, SELF_EXCITING).real < -1.0)
    # a lower gap gain keeps the soft girder stable: the high gain is what excites it
    assert growth_rates(soft, InertialFeedback(gap_gain_a_m=3500.0))[0].real < -0.4

    duration = 4.0
    run = simulate(soft, SELF_EXCITING, duration)
    rate, hz = envelope(run["time_s"], run["gap_m"][:, 0], 2.0, duration)
    assert abs(rate - s[0].real) < 0.03 * s[0].real
    assert abs(hz - abs(s[0].imag) / (2 * math.pi)) < 0.01 * hz
    assert abs(run["mode_m"][-1]) < 1e-3  # still small: the growth is linear, not a limit cycle

    calm = simulate(stiff, SELF_EXCITING, duration)
    change = np.abs(calm["gap_m"][:, 0] - stiff.params.magnet.nominal_gap_m)
    assert change[-500:].max() < 0.05 * change[:500].max()


def test_bad_gains_and_short_runs_are_refused():
    with pytest.raises(ValueError, match="gap_gain_a_m"):
        InertialFeedback(gap_gain_a_m=-1.0)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        InertialFeedback(current_loop_hz=0.0)
    with pytest.raises(ValueError, match="needs 4 peaks"):
        envelope(np.linspace(0.0, 1.0, 11), np.zeros(11), 0.0, 1.0)


def test_the_command_writes_the_figure_and_the_numbers(tmp_path):
    """``maglev-bench vehicle self-excitation`` in a subprocess: the PNG and the JSON; a duration
    out of range is one line and exit 2, with nothing written."""
    import json
    import subprocess
    import sys

    bench = [sys.executable, "-c", "from maglev_gym.cli.main import main; raise SystemExit(main())",
             "vehicle", "self-excitation"]
    r = subprocess.run([*bench, "--duration", "0.5", "--out", str(tmp_path / "ok")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    numbers = json.loads((tmp_path / "ok" / "self_excitation.json").read_text())
    assert numbers and (tmp_path / "ok" / "self_excitation.png").stat().st_size > 1000
    r = subprocess.run([*bench, "--duration", "0", "--out", str(tmp_path / "bad")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--duration" in r.stderr and not (tmp_path / "bad").exists()
