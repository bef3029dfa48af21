"""Cylinder pressure over the four-stroke cycle and the gas force on the crown.

Two sources behind one interface, ``pressure_Pa(theta_rad)`` (absolute pressure, periodic over
720 deg of crank, 0 = firing TDC):

* ``GasPressureModel``: single-zone model.  Intake at ``p_int`` until the inlet valve closes,
  polytropic compression, heat release by a Wiebe function
  ``x_b = 1 - exp(-a ((theta - theta_s)/dtheta)^(m+1))`` (Heywood, *Internal Combustion Engine
  Fundamentals*, eq. 9.23), polytropic expansion to the exhaust-valve opening, a cosine
  blow-down to ``p_exh`` over 50 deg, exhaust stroke at ``p_exh`` and a cosine change-over to
  ``p_int`` around the gas-exchange TDC.  With a constant polytropic index n the first law
  ``dp = -n p dV/V + (n-1) dQ/V`` integrates in closed form:

      p V^n = p_ivc V_ivc^n + (n-1) Q_tot  int_{theta_s}^{theta} V^(n-1) dx_b,       (G1)

  linear in Q_tot.  ``Q_tot`` and the start of combustion ``theta_s`` are calibrated (nested
  Brent root finds) so that the pressure peaks at exactly ``peak_pressure_Pa`` at
  ``peak_angle_deg`` (12 MPa at 11 deg ATDC for the seed paper's engine).
* ``PressureTrace``: a measured trace from CSV (crank angle in deg and pressure, the unit of the
  pressure named in the header: ``pressure_Pa``, ``pressure_kPa``, ``pressure_bar`` or
  ``pressure_MPa``), interpolated linearly and periodically over 720 deg.

The gas force on the piston is ``(p - p_crankcase) * pi D^2 / 4`` (D: bore), acting down (-x).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .config import Config, EngineParams, GasParams
from .errors import ConfigError, TraceError
from .kinematics import Kinematics

CRANKCASE_PRESSURE_PA = 1.0e5  # crankcase at atmospheric pressure (gas force is a difference)
_BLOWDOWN_DEG = 50.0
_OVERLAP_DEG = 20.0
_PRESSURE_UNITS = {"pressure_Pa": 1.0, "pressure_kPa": 1e3, "pressure_bar": 1e5, "pressure_MPa": 1e6}


def piston_area_m2(engine: EngineParams) -> float:
    return math.pi * engine.cylinder_bore_m ** 2 / 4.0


class _Periodic:
    def __init__(self, theta_deg, p):
        self._th = np.asarray(theta_deg, float)
        self._p = np.asarray(p, float)

    def pressure_Pa(self, theta_rad):
        deg = np.degrees(np.asarray(theta_rad, float))
        out = np.interp(np.mod(deg + 360.0, 720.0) - 360.0, self._th, self._p, period=720.0)
        return float(out) if np.ndim(out) == 0 else out


class GasPressureModel(_Periodic):
    """Polytropic + Wiebe cylinder pressure calibrated to the given peak (see module doc)."""

    def __init__(self, gas: GasParams, engine: EngineParams, resolution_deg: float = 0.05):
        self.gas = gas
        kin = Kinematics(engine)
        area = piston_area_m2(engine)
        vd = area * kin.stroke_m
        vc = vd / (gas.compression_ratio - 1.0)
        x_tdc = kin.x_tdc_m()

        def volume(th_deg):
            return vc + area * (x_tdc - kin.exact(np.radians(th_deg)).x_m)

        n = gas.polytropic_index
        ivc, evo = gas.intake_valve_close_deg, gas.exhaust_valve_open_deg
        th = np.arange(ivc, evo + 1e-9, resolution_deg)
        v = volume(th)
        c0 = gas.intake_pressure_Pa * volume(np.array([ivc]))[0] ** n

        def pressure(q_tot, th_s):
            z = np.clip((th - th_s) / gas.combustion_duration_deg, 0.0, None)
            xb = 1.0 - np.exp(-gas.wiebe_a * z ** (gas.wiebe_m + 1.0))
            integrand = v ** (n - 1.0)
            dxb = np.diff(xb)
            integral = np.concatenate(([0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * dxb)))
            return (c0 + (n - 1.0) * q_tot * integral) / v ** n

        p_target = gas.peak_pressure_Pa
        p_motored_max = c0 / v.min() ** n
        if p_target <= 1.05 * p_motored_max:
            raise ConfigError("gas.peak_pressure_Pa",
                              f"must exceed the motored peak {p_motored_max:.3g} Pa by 5 % at least")

        def q_for_peak(th_s):
            return brentq(lambda q: pressure(q, th_s).max() - p_target, 0.0, 1e6, xtol=1e-6)

        def peak_error(th_s):
            p = pressure(q_for_peak(th_s), th_s)
            k = int(np.argmax(p))
            # sub-grid peak location by a parabola through the three samples around it
            if 0 < k < len(p) - 1:
                y0, y1, y2 = p[k - 1], p[k], p[k + 1]
                den = y0 - 2 * y1 + y2
                frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            else:
                frac = 0.0
            return th[k] + frac * resolution_deg - gas.peak_angle_deg

        lo, hi = gas.peak_angle_deg - gas.combustion_duration_deg, gas.peak_angle_deg - 0.5
        try:
            th_s = brentq(peak_error, lo, hi, xtol=1e-6)
        except ValueError:
            raise ConfigError("gas.peak_angle_deg",
                              "no combustion start puts the pressure peak there with these Wiebe parameters") from None
        q = q_for_peak(th_s)
        self.combustion_start_deg = float(th_s)
        self.heat_release_J = float(q)
        p_cyc = pressure(q, th_s)

        # assemble the whole cycle on a [-360, 360) grid
        full = np.arange(-360.0, 360.0, resolution_deg)
        p_full = np.empty_like(full)
        p_evo = p_cyc[-1]
        inside = (full >= ivc) & (full <= evo)
        p_full[inside] = np.interp(full[inside], th, p_cyc)
        after = full > evo
        w = np.clip((full[after] - evo) / _BLOWDOWN_DEG, 0.0, 1.0)
        p_full[after] = gas.exhaust_pressure_Pa + (p_evo - gas.exhaust_pressure_Pa) * 0.5 * (1 + np.cos(np.pi * w))
        before = full < ivc
        # gas-exchange TDC at +-360: exhaust -> intake change-over
        d = np.where(full[before] < 0, full[before] + 360.0, full[before] - 360.0)
        w = np.clip((d + _OVERLAP_DEG) / (2 * _OVERLAP_DEG), 0.0, 1.0)
        p_full[before] = gas.exhaust_pressure_Pa + (gas.intake_pressure_Pa - gas.exhaust_pressure_Pa) * (
            0.5 * (1 - np.cos(np.pi * w)))
        super().__init__(full, p_full)


class PressureTrace(_Periodic):
    """A measured cylinder-pressure trace, periodic over 720 deg."""

    def __init__(self, theta_deg, pressure_Pa, source: str = "<array>"):
        th = np.asarray(theta_deg, float)
        p = np.asarray(pressure_Pa, float)
        if th.ndim != 1 or th.shape != p.shape or th.size < 8:
            raise TraceError(f"{source}: need at least 8 (crank angle, pressure) rows")
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(p))):
            raise TraceError(f"{source}: crank angles and pressures must be finite")
        if np.any(np.diff(th) <= 0):
            k = int(np.argmax(np.diff(th) <= 0)) + 1
            raise TraceError(f"{source}: crank_angle_deg must increase strictly (row {k + 1}: {th[k]:g} deg)")
        if th[-1] - th[0] >= 720.0 or th[-1] - th[0] < 700.0:
            raise TraceError(f"{source}: crank_angle_deg must span one 720 deg cycle (>= 700 and < 720 deg), "
                             f"got {th[0]:g}..{th[-1]:g}")
        if np.any(p < 0):
            raise TraceError(f"{source}: pressure must not be negative (absolute pressure expected)")
        order = np.argsort(np.mod(th + 360.0, 720.0))
        super().__init__((np.mod(th + 360.0, 720.0) - 360.0)[order], p[order])
        self.source = source

    @classmethod
    def from_csv(cls, path) -> "PressureTrace":
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise TraceError(f"{path}: pressure trace file not found")
        rows, header, lineno = [], None, 0
        with open(path, newline="", encoding="utf-8") as fh:
            for lineno, raw in enumerate(fh, start=1):
                line = raw.strip()
                if not line or line.startswith("#"):
                    continue
                cells = [c.strip() for c in next(csv.reader([line]))]
                if header is None:
                    header = cells
                    if len(header) < 2 or header[0] != "crank_angle_deg" or header[1] not in _PRESSURE_UNITS:
                        raise TraceError(
                            f"{path}:{lineno}: header must be 'crank_angle_deg,<pressure column>' with the "
                            f"pressure column one of {', '.join(_PRESSURE_UNITS)}; got {line!r}")
                    continue
                if len(cells) < 2:
                    raise TraceError(f"{path}:{lineno}: expected 2 columns, got {line!r}")
                try:
                    rows.append((float(cells[0]), float(cells[1])))
                except ValueError:
                    raise TraceError(f"{path}:{lineno}: not a number in {line!r}") from None
        if header is None:
            raise TraceError(f"{path}: no header row 'crank_angle_deg,pressure_Pa' found")
        if not rows:
            raise TraceError(f"{path}: no data rows")
        arr = np.array(rows)
        return cls(arr[:, 0], arr[:, 1] * _PRESSURE_UNITS[header[1]], source=path)


def make_gas_pressure(cfg: Config):
    """The cylinder-pressure source of a config: the model, or the CSV trace at gas.source."""
    src = cfg.gas.source
    if src == "model":
        return GasPressureModel(cfg.gas, cfg.engine)
    if not os.path.isfile(src):
        raise ConfigError("gas.source", f"must be 'model' or an existing CSV trace file; {src!r} not found")
    return PressureTrace.from_csv(src)


@dataclass(frozen=True)
class GasForce:
    """Gas force (N, magnitude pushing the piston down) from a pressure source."""

    source: object
    area_m2: float
    crankcase_Pa: float = CRANKCASE_PRESSURE_PA

    def __call__(self, theta_rad):
        return (np.asarray(self.source.pressure_Pa(theta_rad)) - self.crankcase_Pa) * self.area_m2
