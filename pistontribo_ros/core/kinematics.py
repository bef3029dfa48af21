"""Primary (axial) motion of the piston: exact offset crank-slider and its harmonic series.

Geometry (sign conventions of ``state.py``): crank angle ``theta`` from firing TDC, the crank
turning so that the crank pin moves towards -z after TDC, i.e. its position is
``(z, x) = (-r sin theta, r cos theta)``; the gudgeon pin runs on the line ``z = C_p``.  The
conrod angle ``phi`` (between the rod and the cylinder axis) then satisfies

    sin(phi) = (C_p + r sin(theta)) / l,              (K1)
    x(theta) = r cos(theta) + l cos(phi),             (K2)

measured from the crank centre, positive towards the head.  With ``s = C_p + r sin(theta)``,
``c = sqrt(l^2 - s^2)`` and ``' = d/dtheta`` (``s' = r cos(theta)``, ``s'' = -r sin(theta)``):

    x'  = -r sin(theta) - s s'/c,                                      (K3)
    x'' = -r cos(theta) - (s'^2 + s s'')/c - s^2 s'^2 / c^3,           (K4)

and at constant crank speed ``omega``: ``x_dot = omega x'``, ``x_ddot = omega^2 x''``.

Eq. 13 of the seed paper writes the velocity as a series of engine orders with coefficients
``Psi_i = f(r, l, C_p)`` (Balakrishnan 2002); the printed form is garbled (indices and signs),
so we use the equivalent, unambiguous Fourier form

    x(theta) = A_0 + sum_{n=1..N} (A_n cos(n theta) + B_n sin(n theta)),   N = 8,   (K5)

with the coefficients of the exact x(theta) of (K2) computed by a discrete Fourier transform
of 256 samples (x is analytic and its harmonics fall like (r/l)^n, so the coefficients are
exact to round-off).  Without pin offset the B_n and odd A_n (n >= 3) vanish and A_2, A_4
reduce to the classical binomial expansion (-r(lambda/4 + lambda^3/16), r lambda^3/64, ...),
which ``test/test_kinematics.py`` checks.  The truncation error of (K5) is bounded by the sum of
the omitted harmonics, ``~ r (r/l)^9``; for the F1 geometry that is below 1e-9 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import EngineParams
from .errors import SolverInputError

_NFFT = 256


@dataclass(frozen=True)
class KinematicsResult:
    """Axial piston-pin motion at the given crank angles (arrays or scalars, SI units)."""

    x_m: np.ndarray
    x_dot_m_s: np.ndarray
    x_ddot_m_s2: np.ndarray
    conrod_angle_rad: np.ndarray


def _check_theta(theta):
    th = np.asarray(theta, dtype=float)
    if not np.all(np.isfinite(th)):
        raise SolverInputError("theta_rad: must be finite")
    return th


class Kinematics:
    """Exact and harmonic-series crank-slider kinematics with gudgeon-pin offset."""

    def __init__(self, engine: EngineParams):
        self.r = float(engine.crank_radius_m)
        self.l = float(engine.conrod_length_m)
        self.cp = float(engine.pin_offset_m)
        self.omega = float(engine.omega_rad_s)
        self.order = int(engine.kinematics_order)
        if abs(self.cp) + self.r >= self.l:
            raise SolverInputError("engine: |pin_offset_m| + crank_radius_m must be < conrod_length_m")
        th = 2.0 * np.pi * np.arange(_NFFT) / _NFFT
        coef = np.fft.rfft(self._x_exact(th)) / _NFFT
        self.a0 = float(coef[0].real)
        n = np.arange(1, self.order + 1)
        self.a_n = 2.0 * coef[n].real  # cos coefficients
        self.b_n = -2.0 * coef[n].imag  # sin coefficients
        self.n = n.astype(float)

    # -------------------------------------------------------------- exact
    def _x_exact(self, th):
        s = self.cp + self.r * np.sin(th)
        return self.r * np.cos(th) + np.sqrt(self.l ** 2 - s ** 2)

    def exact(self, theta_rad) -> KinematicsResult:
        th = _check_theta(theta_rad)
        r, l = self.r, self.l
        s = self.cp + r * np.sin(th)
        sp = r * np.cos(th)
        spp = -r * np.sin(th)
        c = np.sqrt(l ** 2 - s ** 2)
        x = r * np.cos(th) + c
        xp = -r * np.sin(th) - s * sp / c
        xpp = -r * np.cos(th) - (sp ** 2 + s * spp) / c - s ** 2 * sp ** 2 / c ** 3
        return KinematicsResult(x, self.omega * xp, self.omega ** 2 * xpp, np.arcsin(s / l))

    # -------------------------------------------------------------- series (eq. 13)
    def series(self, theta_rad) -> KinematicsResult:
        th = _check_theta(theta_rad)
        nth = np.multiply.outer(th, self.n)
        cos, sin = np.cos(nth), np.sin(nth)
        x = self.a0 + cos @ self.a_n + sin @ self.b_n
        xp = (-sin * self.n) @ self.a_n + (cos * self.n) @ self.b_n
        xpp = (-cos * self.n ** 2) @ self.a_n + (-sin * self.n ** 2) @ self.b_n
        s = self.cp + self.r * np.sin(th)
        return KinematicsResult(x, self.omega * xp, self.omega ** 2 * xpp, np.arcsin(s / self.l))

    # -------------------------------------------------------------- derived figures
    @property
    def stroke_m(self) -> float:
        """Exact stroke with pin offset: sqrt((l+r)^2 - C_p^2) - sqrt((l-r)^2 - C_p^2)."""
        r, l, cp = self.r, self.l, self.cp
        return math.sqrt((l + r) ** 2 - cp ** 2) - math.sqrt((l - r) ** 2 - cp ** 2)

    @property
    def tdc_angle_rad(self) -> float:
        """Crank angle of the top dead centre (slightly before 0 with a +z pin offset)."""
        return -math.asin(self.cp / (self.l + self.r))

    @property
    def bdc_angle_rad(self) -> float:
        return math.pi - math.asin(self.cp / (self.l - self.r))

    def x_tdc_m(self) -> float:
        return math.sqrt((self.l + self.r) ** 2 - self.cp ** 2)
