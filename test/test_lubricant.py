"""Lubricant state equations against their published forms (Roelands 1966, Dowson-Higginson)."""
import math

import numpy as np
import pytest

from pistontribo_ros.core.config import LubricantParams
from pistontribo_ros.core.errors import SolverInputError
from pistontribo_ros.core.lubricant import Lubricant


def test_roelands_published_form():
    lub = Lubricant(viscosity_Pa_s=0.04, density_kg_m3=850.0, roelands_z=0.6)
    p = np.array([0.0, 1e8, 5e8, 1e9])
    c = math.log(0.04) + 9.67
    ref = 0.04 * np.exp(c * (-1.0 + (1.0 + 5.1e-9 * p) ** 0.6))
    assert np.allclose(lub.viscosity(p), ref, rtol=1e-14, atol=0)
    assert lub.viscosity(0.0) == pytest.approx(0.04, rel=1e-15)
    # pressure-viscosity coefficient at p = 0: Z * 5.1e-9 * (ln eta0 + 9.67)
    assert lub.roelands_alpha_1_Pa == pytest.approx(0.6 * 5.1e-9 * c, rel=1e-14)


def test_dowson_higginson_published_form():
    lub = Lubricant(viscosity_Pa_s=0.01, density_kg_m3=800.0)
    p = np.array([0.0, 1e8, 1e9, 1e12])
    ref = 800.0 * (1 + 0.6e-9 * p / (1 + 1.7e-9 * p))
    assert np.allclose(lub.density(p), ref, rtol=1e-15)
    # high-pressure limit 1 + 0.6/1.7 (about +35 %)
    assert lub.density(1e15) / 800.0 == pytest.approx(1 + 0.6 / 1.7, rel=1e-6)


@pytest.mark.parametrize("name", ["viscosity", "density"])
def test_derivatives_match_finite_differences(name):
    lub = Lubricant(viscosity_Pa_s=0.02, density_kg_m3=850.0, roelands_z=0.67)
    p = np.linspace(1e6, 8e8, 7)
    f = getattr(lub, name)
    d = getattr(lub, "d" + name + "_dp")(p)
    step = 1e3
    fd = (f(p + step) - f(p - step)) / (2 * step)
    # central difference error ~ step^2 f''' / 6: far below 1e-6 relative at step = 1 kPa
    assert np.allclose(d, fd, rtol=1e-6)


def test_flags_off_give_constants():
    lub = Lubricant(0.01, 800.0, 0.6, piezoviscous=False, compressible=False)
    p = np.array([0.0, 1e9])
    assert np.all(lub.viscosity(p) == 0.01)
    assert np.all(lub.density(p) == 800.0)
    assert np.all(lub.dviscosity_dp(p) == 0.0)
    assert np.all(lub.ddensity_dp(p) == 0.0)
    assert lub.is_constant


def test_from_params_and_bad_input():
    lp = LubricantParams()
    lub = Lubricant.from_params(lp)
    assert lub.viscosity_Pa_s == lp.viscosity_Pa_s and lub.piezoviscous == lp.piezoviscous
    with pytest.raises(SolverInputError, match="viscosity_Pa_s"):
        Lubricant(viscosity_Pa_s=-1.0)
    with pytest.raises(SolverInputError, match="roelands_z"):
        Lubricant(roelands_z=float("nan"))


def test_state_equations_keep_shape_clip_negative_pressures_and_propagate_nan():
    # the laws run as one numba pass over the pressures: any shape (0-d included), a
    # non-contiguous view, p < 0 counted as 0 (the published forms' range), NaN kept (the
    # Reynolds solver's divergence test reads it)
    lub = Lubricant(viscosity_Pa_s=0.02, density_kg_m3=850.0, roelands_z=0.67)
    rng = np.random.default_rng(2)
    p = rng.uniform(-1e8, 8e8, (6, 9)).T  # (9, 6), not C-contiguous
    q = np.maximum(p, 0.0)
    c = math.log(0.02) + 9.67
    eta = 0.02 * np.exp(c * (-1.0 + (1.0 + 5.1e-9 * q) ** 0.67))
    rho = 850.0 * (1 + 0.6e-9 * q / (1 + 1.7e-9 * q))
    drho = 850.0 * 0.6e-9 / (1 + 1.7e-9 * q) ** 2
    for got, ref in ((lub.viscosity(p), eta), (lub.density(p), rho), (lub.ddensity_dp(p), drho)):
        assert got.shape == p.shape
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=0)
    assert np.any(p < 0) and lub.viscosity(-5e7) == pytest.approx(0.02, rel=1e-15)
    assert np.shape(lub.density(3e8)) == ()
    assert lub.density(3e8) == pytest.approx(850.0 * (1 + 0.6e-9 * 3e8 / (1 + 1.7e-9 * 3e8)), rel=1e-15)
    bad = np.array([1e8, np.nan])
    for f in (lub.viscosity, lub.density, lub.ddensity_dp):
        out = f(bad)
        assert np.isfinite(out[0]) and np.isnan(out[1])
