"""Crank-slider kinematics: exact solution vs the harmonic series of eq. 13 (to the 8th order)."""
import math

import numpy as np
import pytest

from pistontribo_ros.core.config import Config, EngineParams
from pistontribo_ros.core.errors import SolverInputError
from pistontribo_ros.core.kinematics import Kinematics

TH = np.linspace(-np.pi, 3 * np.pi, 20001)


@pytest.fixture(scope="module")
def kin():
    return Kinematics(Config().engine)


def _tail_bound(kin, power):
    """Sum over the omitted harmonics (9..127) of n^power |c_n| r-scaled: the truncation bound."""
    th = 2 * np.pi * np.arange(256) / 256
    c = np.abs(np.fft.rfft(kin._x_exact(th)) / 256) * 2
    n = np.arange(c.size)
    return float(np.sum((n[9:] ** power) * c[9:])) + 1e-15


def test_series_matches_exact_within_truncation_bound(kin):
    e, s = kin.exact(TH), kin.series(TH)
    w = kin.omega
    # the error of a truncated Fourier series is bounded by the sum of what it omits
    assert np.max(np.abs(e.x_m - s.x_m)) <= _tail_bound(kin, 0) * 1.01 + 1e-15
    assert np.max(np.abs(e.x_dot_m_s - s.x_dot_m_s)) <= w * _tail_bound(kin, 1) * 1.01 + 1e-12
    assert np.max(np.abs(e.x_ddot_m_s2 - s.x_ddot_m_s2)) <= w ** 2 * _tail_bound(kin, 2) * 1.01 + 1e-9
    # and that bound is tiny for the F1 geometry (lambda = 0.21): < 1 nm, < 0.1 % of peak accel
    assert _tail_bound(kin, 0) < 1e-9
    assert np.max(np.abs(e.x_ddot_m_s2 - s.x_ddot_m_s2)) < 1e-6 * np.max(np.abs(e.x_ddot_m_s2))


def test_lower_order_series_is_worse(kin):
    low = Kinematics(EngineParams(kinematics_order=2))
    e = kin.exact(TH)
    err8 = np.max(np.abs(kin.series(TH).x_ddot_m_s2 - e.x_ddot_m_s2))
    err2 = np.max(np.abs(low.series(TH).x_ddot_m_s2 - e.x_ddot_m_s2))
    assert err2 > 1e3 * err8


def test_exact_derivatives_match_finite_differences(kin):
    h = 1e-5
    th = np.linspace(0.1, 6.0, 50)
    e = kin.exact(th)
    xp = (kin.exact(th + h).x_m - kin.exact(th - h).x_m) / (2 * h) * kin.omega
    xpp = (kin.exact(th + h).x_m - 2 * e.x_m + kin.exact(th - h).x_m) / h ** 2 * kin.omega ** 2
    assert np.allclose(e.x_dot_m_s, xp, rtol=1e-7, atol=1e-6)
    assert np.allclose(e.x_ddot_m_s2, xpp, rtol=1e-4, atol=1.0)


def test_stroke_with_offset_and_dead_centres(kin):
    e = kin.exact(np.linspace(0, 2 * np.pi, 400001))
    assert kin.stroke_m == pytest.approx(e.x_m.max() - e.x_m.min(), abs=1e-11)
    # the offset lengthens the stroke only to second order: stroke - 2r < C_p^2 / (l - r)
    assert 0 < kin.stroke_m - 2 * 0.02214 < (10e-6) ** 2 / (0.105 - 0.02214)
    for th in (kin.tdc_angle_rad, kin.bdc_angle_rad):
        assert abs(float(kin.exact(th).x_dot_m_s)) < 1e-9
        assert abs(float(kin.series(th).x_dot_m_s)) < 1e-6
    assert kin.tdc_angle_rad < 0 < kin.bdc_angle_rad - math.pi + 1e-3


def test_zero_offset_reduces_to_classical_expansion():
    r, l = 0.02214, 0.105
    kin = Kinematics(EngineParams(pin_offset_m=0.0))
    lam = r / l
    # sqrt(l^2 - r^2 sin^2) = l - r lam sin^2/2 - r lam^3 sin^4/8 - ..., so
    # x = const + r cos t + r (lam/4 + lam^3/16) cos 2t - r lam^3/64 cos 4t + O(r lam^5)
    assert kin.a_n[1] == pytest.approx(r * (lam / 4 + lam ** 3 / 16), abs=r * lam ** 5)
    assert kin.a_n[3] == pytest.approx(-r * lam ** 3 / 64, abs=r * lam ** 5)
    assert kin.a_n[0] == pytest.approx(r, rel=1e-12)
    assert np.all(np.abs(kin.b_n) < 1e-15) and abs(kin.a_n[2]) < 1e-15


def test_paper_speeds(kin):
    # references.md: r w^2 (1 + r/l) ~ 9.5e4 m/s^2 at 18,000 rpm; ~1.8 m/s sliding 2 deg after TDC
    assert abs(float(kin.exact(0.0).x_ddot_m_s2)) == pytest.approx(0.02214 * kin.omega ** 2 * (1 + 0.02214 / 0.105),
                                                                      rel=1e-3)
    assert abs(float(kin.exact(math.radians(2)).x_dot_m_s)) == pytest.approx(1.8, abs=0.1)


def test_rejects_nan():
    with pytest.raises(SolverInputError, match="theta_rad"):
        Kinematics(Config().engine).exact(float("nan"))
