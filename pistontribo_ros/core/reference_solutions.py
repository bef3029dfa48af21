"""Closed-form and semi-analytic reference solutions used by the tests of the lubrication
kernel (SI units throughout; model: ContactMechanics.ReferenceSolutions).

Sources: B. J. Hamrock, S. R. Schmid, B. O. Jacobson, *Fundamentals of Fluid Film
Lubrication*, 2nd ed. (2004) - slider bearing (ch. 8), squeeze film (ch. 10), EHL line contact
(ch. 18 and 21); K. L. Johnson, *Contact Mechanics* (1985) - Hertz line contact (sec. 4.2)
and uniform pressure on a rectangle (sec. 3.9, after Love 1929); D. Dowson & G. R. Higginson
(1977 form of their formula); P. Pan & B. J. Hamrock (1989) ASME J. Tribol. 111, 246-251.

Velocities: ``U`` is the sliding speed of the moving surface (the other at rest); the
Reynolds solver's ``u_m_s`` is the mean (entraining) velocity, ``U / 2`` for one moving
surface.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, optimize


# ----------------------------------------------------------------------------- slider

def slider_pressure(x_m, eta_Pa_s, U_m_s, L_m, h_out_m, K):
    """Pressure of the infinitely wide inclined-plane slider (Hamrock eq. 8.22 form).

    Film h = h_out (K - (K - 1) x / L) for 0 <= x <= L (inlet x = 0 at K h_out, outlet at
    h_out); lower surface sliding at U towards +x.  p = 6 eta U L / ((K-1) h_out^2) *
    [1/H - 1/K - K/(K+1) (1/H^2 - 1/K^2)], H = h / h_out.
    """
    x = np.asarray(x_m, dtype=float)
    H = K - (K - 1.0) * x / L_m
    c = 6.0 * eta_Pa_s * U_m_s * L_m / ((K - 1.0) * h_out_m ** 2)
    return c * (1.0 / H - 1.0 / K - K / (K + 1.0) * (1.0 / H ** 2 - 1.0 / K ** 2))


def slider_load_per_width(eta_Pa_s, U_m_s, L_m, h_out_m, K):
    """W/B = 6 eta U L^2 / (h_out^2 (K-1)^2) [ln K - 2 (K-1)/(K+1)]  (N/m)."""
    return 6.0 * eta_Pa_s * U_m_s * L_m ** 2 / (h_out_m ** 2 * (K - 1.0) ** 2) * (
        math.log(K) - 2.0 * (K - 1.0) / (K + 1.0))


def slider_centre_of_pressure(eta_Pa_s, U_m_s, L_m, h_out_m, K):
    """x of the centre of pressure from the inlet (m): integral(p x) / integral(p) of the
    closed-form pressure, by adaptive quadrature (relative accuracy ~1e-12)."""
    f = lambda x: slider_pressure(x, eta_Pa_s, U_m_s, L_m, h_out_m, K)
    m1 = integrate.quad(lambda x: x * f(x), 0.0, L_m, epsabs=0, epsrel=1e-13)[0]
    m0 = integrate.quad(f, 0.0, L_m, epsabs=0, epsrel=1e-13)[0]
    return m1 / m0


# ----------------------------------------------------------------------------- squeeze film

def squeeze_plate_load_per_width(eta_Pa_s, L_m, h_m, V_m_s):
    """Long parallel plates of length L approaching at V (= -dh/dt): W/B = eta L^3 V / h^3."""
    return eta_Pa_s * L_m ** 3 * V_m_s / h_m ** 3


def squeeze_plate_pressure(x_m, eta_Pa_s, L_m, h_m, V_m_s):
    """p(x) = 6 eta V x (L - x) / h^3, 0 <= x <= L (p = 0 at both ends)."""
    x = np.asarray(x_m, dtype=float)
    return 6.0 * eta_Pa_s * V_m_s * x * (L_m - x) / h_m ** 3


# ----------------------------------------------------------------------------- elasticity

def _corner(a, b):
    return a * math.asinh(b / a) + b * math.asinh(a / b)


def rectangle_corner_deflection(p_Pa, a_m, b_m, reduced_modulus_Pa):
    """Deflection at a corner of an a x b rectangle under uniform p (Love 1929):
    w = 2 p / (pi E') [a ln((b + sqrt(a^2 + b^2)) / a) + b ln((a + sqrt(a^2 + b^2)) / b)]."""
    return 2.0 * p_Pa / (math.pi * reduced_modulus_Pa) * _corner(a_m, b_m)


def rectangle_centre_deflection(p_Pa, half_a_m, half_b_m, reduced_modulus_Pa):
    """Deflection at the centre of a 2a x 2b rectangle (four corner rectangles a x b)."""
    return 4.0 * rectangle_corner_deflection(p_Pa, half_a_m, half_b_m, reduced_modulus_Pa)


def seed_dstar(x_m, y_m, a_m, b_m):
    """D* of the seed paper's eq. 18 as printed (rectangle 2a in y by 2b in x, field point
    (x, y) from its centre).  Its integrand exponent 3/2 is a misprint for 1/2; the closed
    form itself is Johnson's.  Valid off the rectangle's edge lines (logs of zero there)."""
    x, y, a, b = float(x_m), float(y_m), float(a_m), float(b_m)
    r = lambda s, t: math.sqrt(s * s + t * t)
    return ((x + b) * math.log(((y + a) + r(y + a, x + b)) / ((y - a) + r(y - a, x + b)))
            + (y + a) * math.log(((x + b) + r(y + a, x + b)) / ((x - b) + r(y + a, x - b)))
            + (x - b) * math.log(((y - a) + r(y - a, x - b)) / ((y + a) + r(y + a, x - b)))
            + (y - a) * math.log(((x - b) + r(y - a, x - b)) / ((x + b) + r(y - a, x + b))))


# ----------------------------------------------------------------------------- Hertz / EHL

def hertz_line_half_width(load_per_length_N_m, radius_m, reduced_modulus_Pa):
    """b = sqrt(8 w' R / (pi E')) = R sqrt(8 W' / pi), W' = w' / (E' R)."""
    return math.sqrt(8.0 * load_per_length_N_m * radius_m / (math.pi * reduced_modulus_Pa))


def hertz_line_max_pressure(load_per_length_N_m, radius_m, reduced_modulus_Pa):
    """p_H = E' sqrt(W' / (2 pi)) = 2 w' / (pi b)."""
    W = load_per_length_N_m / (reduced_modulus_Pa * radius_m)
    return reduced_modulus_Pa * math.sqrt(W / (2.0 * math.pi))


def ehl_dimensionless(load_per_length_N_m, radius_m, reduced_modulus_Pa, eta0_Pa_s,
                      mean_speed_m_s, alpha_1_Pa):
    """(W', U, G) of Hamrock: W' = w'/(E' R), U = eta0 u_mean/(E' R), G = alpha E'."""
    E, R = reduced_modulus_Pa, radius_m
    return load_per_length_N_m / (E * R), eta0_Pa_s * mean_speed_m_s / (E * R), alpha_1_Pa * E


def dowson_higginson_min_film(load_per_length_N_m, radius_m, reduced_modulus_Pa, eta0_Pa_s,
                              mean_speed_m_s, alpha_1_Pa):
    """h_min = R * 2.65 U^0.7 G^0.54 W'^-0.13 (m)."""
    W, U, G = ehl_dimensionless(load_per_length_N_m, radius_m, reduced_modulus_Pa, eta0_Pa_s,
                                mean_speed_m_s, alpha_1_Pa)
    return radius_m * 2.65 * U ** 0.7 * G ** 0.54 * W ** -0.13


def pan_hamrock_min_film(load_per_length_N_m, radius_m, reduced_modulus_Pa, eta0_Pa_s,
                         mean_speed_m_s, alpha_1_Pa):
    """h_min = R * 1.714 W'^-0.128 U^0.694 G^0.568 (m), Pan & Hamrock (1989)."""
    W, U, G = ehl_dimensionless(load_per_length_N_m, radius_m, reduced_modulus_Pa, eta0_Pa_s,
                                mean_speed_m_s, alpha_1_Pa)
    return radius_m * 1.714 * W ** -0.128 * U ** 0.694 * G ** 0.568


# ----------------------------------------------------------------------------- cavitation

class ReynoldsBoundary1D:
    """Swift-Stieber (Reynolds condition) solution of the 1-D incompressible iso-viscous
    Reynolds equation in a converging-diverging gap h(x), flow towards +x, p(x_in) = 0.

    Integrating once, h^3 dp/dx = 12 eta u (h - h_c) with u the mean velocity and
    h_c = h(x_c); the Reynolds condition p(x_c) = dp/dx(x_c) = 0 gives the scalar equation
    ``integral_{x_in}^{x_c} (h - h(x_c)) / h^3 dx = 0`` for x_c in the diverging part, solved
    by Brent's method with adaptive quadrature (accuracy ~1e-10 relative).
    """

    def __init__(self, h, x_in_m, x_min_m, x_out_m, eta_Pa_s, u_m_s):
        self.h = h
        self.x_in, self.x_min, self.x_out = float(x_in_m), float(x_min_m), float(x_out_m)
        self.eta, self.u = float(eta_Pa_s), float(u_m_s)

        def g(xc):
            hc = h(xc)
            return integrate.quad(lambda x: (h(x) - hc) / h(x) ** 3, self.x_in, xc,
                                  epsabs=0, epsrel=1e-11, limit=200)[0]

        self.x_cav = optimize.brentq(g, self.x_min + 1e-12 * (self.x_out - self.x_in), self.x_out,
                                     xtol=1e-15, rtol=1e-13)
        self.h_cav = float(h(self.x_cav))

    def pressure(self, x_m):
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        out = np.zeros_like(x)
        c = 12.0 * self.eta * self.u
        for k, xv in enumerate(x):
            if self.x_in < xv < self.x_cav:
                out[k] = c * integrate.quad(lambda s: (self.h(s) - self.h_cav) / self.h(s) ** 3,
                                            self.x_in, xv, epsabs=0, epsrel=1e-11, limit=200)[0]
        return out

    def load_per_width(self):
        return integrate.quad(lambda s: float(self.pressure(s)[0]), self.x_in, self.x_cav,
                              epsabs=0, epsrel=1e-10, limit=200)[0]
