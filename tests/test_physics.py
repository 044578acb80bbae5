"""Closed forms of the magnet (paper Eq. 2-9, Table 1) and the Table 1 choice."""

import math

import numpy as np
import pytest

from maglev_gym.dynamics.magnet import (
    LinearModel,
    equilibrium_current_a,
    inductance_h,
    linear_coefficients,
    magnet_force_n,
)
from maglev_gym.dynamics.params import MU0_H_M, MagnetParams

P = MagnetParams()


def test_table1_defaults():
    assert (P.mass_kg, P.pole_area_m2, P.turns, P.nominal_current_a, P.nominal_gap_m) == (
        330.0, 0.0259, 290, 20.0, 0.01)


def test_force_and_inductance_closed_forms():
    k = MU0_H_M * 290**2 * 0.0259 / 4
    assert magnet_force_n(20.0, 0.01, P) == pytest.approx(k * 400 / 1e-4, rel=1e-14)
    # The Table 1 inconsistency: F(i0, z0) = 2737 N but m g = 3237 N.
    assert magnet_force_n(20.0, 0.01, P) == pytest.approx(2737.2, abs=0.1)
    assert P.weight_n == pytest.approx(3237.3, abs=0.1)
    assert inductance_h(0.01, P) == pytest.approx(MU0_H_M * 290**2 * 0.0259 / 0.02, rel=1e-14)
    # Eq. 3: F = (1/2) i^2 |dL/dz|, checked by a central difference of Eq. 2.
    h = 1e-7
    dl_dz = (inductance_h(0.01 + h, P) - inductance_h(0.01 - h, P)) / (2 * h)
    assert 0.5 * 20.0**2 * -dl_dz == pytest.approx(magnet_force_n(20.0, 0.01, P), rel=1e-6)


def test_linearization_matches_eq7_and_finite_differences():
    ki, kz = linear_coefficients(P, 20.0, 0.01)
    c = MU0_H_M * 290**2 * 0.0259
    assert ki == pytest.approx(c * 20 / (2 * 0.01**2), rel=1e-14)
    assert kz == pytest.approx(c * 400 / (2 * 0.01**3), rel=1e-14)
    assert ki == pytest.approx(273.72, abs=0.01)
    assert kz == pytest.approx(547_439, abs=1)
    h = 1e-6
    dfi = (magnet_force_n(20 + h, 0.01, P) - magnet_force_n(20 - h, 0.01, P)) / (2 * h)
    dfz = (magnet_force_n(20, 0.01 + h * 1e-3, P) - magnet_force_n(20, 0.01 - h * 1e-3, P)) / (2e-3 * h)
    assert dfi == pytest.approx(ki, rel=1e-8)
    assert -dfz == pytest.approx(kz, rel=1e-6)


def test_open_loop_pole_and_eigenvalues():
    model = LinearModel.at(P, 20.0, 0.01)
    assert model.open_loop_pole_rad_s == pytest.approx(40.73, abs=0.01)
    a1, *_ = model.continuous()
    eig = np.sort(np.linalg.eigvals(a1).real)
    assert eig == pytest.approx([-40.73, 40.73], abs=0.01)


def test_equilibrium_balances_weight_and_load():
    i_eq = P.balance_current_a
    assert i_eq == pytest.approx(21.7505, abs=1e-3)
    assert magnet_force_n(i_eq, 0.01, P) == pytest.approx(P.weight_n, rel=1e-12)
    i_load = equilibrium_current_a(P, 0.01, 8000.0)
    assert magnet_force_n(i_load, 0.01, P) == pytest.approx(P.weight_n + 8000, rel=1e-12)
    with pytest.raises(ValueError, match="upward load"):
        equilibrium_current_a(P, 0.01, -2 * P.weight_n)


def test_euler_discretization_fixes_b2_typo():
    model = LinearModel.at(P, 20.0, 0.01)
    a2, b2, g2, c2 = model.euler(1e-3)
    a1, b1, g1, c1 = model.continuous()
    np.testing.assert_allclose(a2, np.eye(2) + 1e-3 * a1)
    np.testing.assert_allclose(b2, 1e-3 * b1)  # not I + T B1
    np.testing.assert_allclose(g2, 1e-3 * g1)
    assert math.isclose(b2[1, 0], -1e-3 * model.ki_n_a / 330.0)


@pytest.mark.parametrize("field,value", [("mass_kg", -1.0), ("turns", 0), ("pole_area_m2", float("nan")),
                                         ("gap_min_m", 0.02), ("current_max_a", 10.0)])
def test_bad_params_raise(field, value):
    with pytest.raises(ValueError, match=field.split("_")[0]):
        MagnetParams(**{field: value})


def test_unknown_param_override():
    with pytest.raises(ValueError, match="unknown magnet parameter"):
        MagnetParams.from_overrides({"mass": 1.0})
