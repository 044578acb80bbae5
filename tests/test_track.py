"""Track irregularity (maglev_gym.dynamics.track): spectrum integral, synthesis variance, seeding."""

import numpy as np
import pytest
from scipy.integrate import quad

from maglev_gym.dynamics.magnet import LinearModel, nonlinear_step
from maglev_gym.dynamics.params import MagnetParams
from maglev_gym.dynamics.track import (
    GERMAN_HIGH,
    GERMAN_LOW,
    TrackIrregularity,
    linear_equivalent_force_n,
    nonlinear_track_step,
)


def test_closed_form_band_integral_matches_quadrature():
    for spec in (GERMAN_LOW, GERMAN_HIGH):
        numeric, _ = quad(spec.psd_m2_rad_m, 0.05, 6.0, limit=200)
        assert spec.band_variance_m2(0.05, 6.0) == pytest.approx(numeric, rel=1e-9)
    assert TrackIrregularity().variance_m2 ** 0.5 == pytest.approx(2.07e-3, rel=0.01)


@pytest.mark.parametrize("band", [(1.0, 80.0), (2.0, 20.0)])
def test_synthesized_variance_matches_the_psd_integral(band):
    track = TrackIrregularity(wavelength_min_m=band[0], wavelength_max_m=band[1],
                              amplitude_scale=0.5)
    x = np.arange(0.0, 10_000.0, 0.25)  # 10 km, 125 to 10^4 of the longest wavelength
    t = x / track.speed_m_s
    ratios = []
    for seed in range(3):
        profile = track.draw(np.random.default_rng(seed))
        w = np.concatenate([profile.offset_m(c) for c in np.array_split(t, 8)])
        ratios.append(w.var() / track.variance_m2)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.05)
    assert max(abs(r - 1.0) for r in ratios) < 0.1


def test_seeded_reproducibility_and_batching():
    track = TrackIrregularity()
    a = track.draw(np.random.default_rng(3)).offset_m(np.linspace(0, 1, 11))
    b = track.draw(np.random.default_rng(3)).offset_m(np.linspace(0, 1, 11))
    c = track.draw(np.random.default_rng(4)).offset_m(np.linspace(0, 1, 11))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    batch = track.draw(np.random.default_rng(0), n_envs=3, start_position_m=np.array([0, 5, 9.0]))
    assert batch.offset_m(np.zeros(3)).shape == (3,)
    assert batch.offset_m(np.zeros((3, 5))).shape == (3, 5)
    with pytest.raises(ValueError, match="needs times of shape"):
        batch.offset_m(np.zeros(4))


def test_rate_is_the_time_derivative():
    p = TrackIrregularity().draw(np.random.default_rng(0))
    h = 1e-6
    for t in (0.1, 0.37):
        fd = (p.offset_m(t + h) - p.offset_m(t - h)) / (2 * h)
        assert p.rate_m_s(t) == pytest.approx(fd, rel=1e-5)


def test_track_steps_reduce_to_the_flat_plant_and_shift_the_gap():
    params = MagnetParams()
    forces = [500.0] * 5
    flat = nonlinear_track_step(0.0102, 0.01, 22.0, forces, [0.0] * 5, 1e-3, params)
    assert flat == nonlinear_step(0.0102, 0.01, 22.0, forces, 1e-3, params)
    # a guideway lowered by a constant w acts like the magnet raised by w
    y, v = nonlinear_track_step(0.0112, 0.01, 22.0, forces, [1e-3] * 5, 1e-3, params)
    assert y - 1e-3 == pytest.approx(flat[0], abs=1e-15) and v == pytest.approx(flat[1])
    model = LinearModel.at(params, 20.0, 0.01)
    assert linear_equivalent_force_n([1.0, 2.0], [1e-4, 0.0], model.kz_n_m) == \
        [1.0 - model.kz_n_m * 1e-4, 2.0]


@pytest.mark.parametrize("kwargs, match", [
    (dict(spectrum="swiss"), "unknown track spectrum"),
    (dict(speed_m_s=0.0), "speed_m_s"),
    (dict(wavelength_min_m=90.0), "wavelength_min_m must be < wavelength_max_m"),
    (dict(amplitude_scale=-1.0), "amplitude_scale"),
    (dict(n_components=0), "n_components"),
])
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackIrregularity(**kwargs)
