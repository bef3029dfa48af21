"""Lubricant state equations: pressure-viscosity (Roelands) and pressure-density
(Dowson-Higginson), vectorised over pressure arrays, with their derivatives.

Published forms used (p is the gauge pressure in Pa, eta0 in Pa s):

* Roelands (1966), "Correlational aspects of the viscosity-temperature-pressure relationship
  of lubricating oils", Druk VRB, Groningen; in the form of Hamrock, *Fundamentals of Fluid
  Film Lubrication* (eq. 4.10)::

      eta(p) = eta0 * exp{ (ln eta0 + 9.67) * [ -1 + (1 + 5.1e-9 p)^Z ] }

  The seed paper's eq. 19 is misprinted: the pressure-viscosity index Z is missing.  The
  equivalent Barus coefficient at p = 0 is alpha = Z * 5.1e-9 * (ln eta0 + 9.67).
* Dowson & Higginson (1966), *Elasto-hydrodynamic Lubrication*, Pergamon::

      rho(p) / rho0 = 1 + 0.6e-9 p / (1 + 1.7e-9 p)

  The seed paper's eq. 20 drops the factors 1e-9.

With ``piezoviscous=False`` the viscosity is eta0 everywhere; with ``compressible=False`` the
density is rho0 everywhere (the derivatives are then zero).  Negative gauge pressures (never
produced by the Reynolds solver, which enforces p >= p_cav >= 0 by default) are treated as 0
by the state equations so that neither law is evaluated outside its range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .config import LubricantParams
from .errors import SolverInputError

ROELANDS_P0_INV_Pa = 5.1e-9  # 1/p0 of Roelands, p0 = 1.96e8 Pa
ROELANDS_LN_ETA_INF = 9.67  # -ln(eta_inf / Pa s), eta_inf = 6.31e-5 Pa s
DH_A_INV_Pa = 0.6e-9
DH_B_INV_Pa = 1.7e-9


# The state equations as one pass over the pressures (numba) instead of numpy's chain of
# temporaries: the elastic Reynolds solve evaluates them on the whole grid every Newton
# iteration (1800x180: Roelands viscosity 17-18 -> 7-9 ms, density 6.5 -> 0.2 ms, the same
# numbers).  Negative pressures count as 0 (np.maximum(p, 0), NaN kept: the solver's
# divergence test reads it).

@njit(cache=True, inline="always")
def _clip0(a):
    return 0.0 if a < 0.0 else a


@njit(cache=True, parallel=True)
def _roelands(p, eta0, c, z, p0_inv, out):
    # (p <= 0, the cavitated nodes: eta0 without the power and exponential, 3.6 -> 2.9 ms at
    # 1800x180 with a fifth of the nodes cavitated, /tmp/s26/roe.py)
    for k in prange(p.size):
        q = p[k]
        if q > 0.0:
            out[k] = eta0 * math.exp(c * (-1.0 + (1.0 + p0_inv * q) ** z))
        else:
            out[k] = eta0 if q == q else q  # (NaN kept)


@njit(cache=True, parallel=True)
def _dowson_higginson(p, rho0, a, b, out):
    for k in prange(p.size):
        q = _clip0(p[k])
        out[k] = rho0 * (1.0 + a * q / (1.0 + b * q))


@njit(cache=True, parallel=True)
def _dowson_higginson_dp(p, rho0, a, b, out):
    for k in prange(p.size):
        out[k] = rho0 * a / (1.0 + b * _clip0(p[k])) ** 2


def _pointwise(kernel, p_Pa, *args):
    """kernel(p, *args, out) over the pressures of ``p_Pa`` (any shape), a new float array."""
    p = np.asarray(p_Pa, dtype=float, order="C")
    out = np.empty(p.shape)
    kernel(p.reshape(-1), *args, out.reshape(-1))
    return out


@dataclass(frozen=True)
class Lubricant:
    """Isothermal lubricant (SI units).  Build from config with :meth:`from_params`."""

    viscosity_Pa_s: float = 9.9e-3
    density_kg_m3: float = 792.8
    roelands_z: float = 0.6
    piezoviscous: bool = True
    compressible: bool = True

    def __post_init__(self):
        for name in ("viscosity_Pa_s", "density_kg_m3", "roelands_z"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SolverInputError(f"{name}: must be a positive finite number, got {v!r}")

    @classmethod
    def from_params(cls, params: LubricantParams) -> "Lubricant":
        return cls(
            viscosity_Pa_s=float(params.viscosity_Pa_s),
            density_kg_m3=float(params.density_kg_m3),
            roelands_z=float(params.roelands_z),
            piezoviscous=bool(params.piezoviscous),
            compressible=bool(params.compressible),
        )

    # ------------------------------------------------------------------ helpers
    @property
    def roelands_alpha_1_Pa(self) -> float:
        """Pressure-viscosity coefficient at p = 0 (d ln eta / dp), 1/Pa."""
        return self.roelands_z * ROELANDS_P0_INV_Pa * (math.log(self.viscosity_Pa_s) + ROELANDS_LN_ETA_INF)

    @property
    def is_constant(self) -> bool:
        return not (self.piezoviscous or self.compressible)

    @staticmethod
    def _p(p_Pa):
        p = np.asarray(p_Pa, dtype=float)
        return np.maximum(p, 0.0)

    # ------------------------------------------------------------------ viscosity
    def viscosity(self, p_Pa):
        """eta(p) in Pa s (Roelands 1966), same shape as ``p_Pa``."""
        p = np.asarray(p_Pa, dtype=float)  # (the kernel counts p < 0 as 0)
        if not self.piezoviscous:
            return np.full_like(p, self.viscosity_Pa_s)
        c = math.log(self.viscosity_Pa_s) + ROELANDS_LN_ETA_INF
        return _pointwise(_roelands, p, self.viscosity_Pa_s, c, self.roelands_z, ROELANDS_P0_INV_Pa)

    def dviscosity_dp(self, p_Pa):
        """d eta / dp in Pa s / Pa."""
        p = self._p(p_Pa)
        if not self.piezoviscous:
            return np.zeros_like(p)
        c = math.log(self.viscosity_Pa_s) + ROELANDS_LN_ETA_INF
        z = self.roelands_z
        return self.viscosity(p) * c * z * ROELANDS_P0_INV_Pa * (1.0 + ROELANDS_P0_INV_Pa * p) ** (z - 1.0)

    # ------------------------------------------------------------------ density
    def density(self, p_Pa):
        """rho(p) in kg/m^3 (Dowson & Higginson 1966)."""
        p = np.asarray(p_Pa, dtype=float)  # (the kernel counts p < 0 as 0)
        if not self.compressible:
            return np.full_like(p, self.density_kg_m3)
        return _pointwise(_dowson_higginson, p, self.density_kg_m3, DH_A_INV_Pa, DH_B_INV_Pa)

    def ddensity_dp(self, p_Pa):
        """d rho / dp in kg/m^3 / Pa."""
        p = np.asarray(p_Pa, dtype=float)  # (the kernel counts p < 0 as 0)
        if not self.compressible:
            return np.zeros_like(p)
        return _pointwise(_dowson_higginson_dp, p, self.density_kg_m3, DH_A_INV_Pa, DH_B_INV_Pa)
