"""The extended conformal contact of one thrust side: skirt + oil-control ring + compression ring.

Domain (seed sec. 2.2, one per side, unwrapped): axial ``x`` from the bottom of the skirt (0) to
the top of the modelled piston length ``p_l`` (row index i), circumferential ``y = R psi`` over
``skirt.arc_deg`` centred on the thrust axis (column index j); node grid with ``p = 0`` on the
edges (the seed's Reynolds condition).  The rigid film of side ``s`` (+1 major, -1 minor) is

    skirt (0 <= x <= L_b):  h = C + S(x) + O(psi) - s e(x) cos(psi)                       (C1)
        S(x) = (x - m)^2 / (2 R_x)                       barrel (seed eq. 17)
             + d_b ((L_c - x)/L_c)        for x < L_c     bottom chamfer (46 um)
             + d_t ((x - L_b + L_r)/L_r)^2 for x > L_b - L_r  top relief (80 um)
        O(psi) = ovality (1 - cos 2 psi) / 2             oval piston
        e(x) = e_b + (e_t - e_b) x / p_l                 (seed eq. 11-12, 16)
    lands and grooves:      h = C + land_recess; with ``rings.lands_vented`` (off by default) held at
                            p = ambient (no continuous film in that gap): skirt, oil-control
                            ring and compression ring are then separate contacts
    ring k face:            h = c_k + crown_k ((x - x_k) / (w_k / 2))^2                       (C2)

The rings float radially in their grooves, so their films do not follow e(x); the ring's
minimum film ``c_k`` is found, per side, from its own radial force balance

    int_face p dA = (p_e,k + f_gas,k p_cyl) w_k R arc                                      (C3)

(ring tension p_e as a pressure over the face, ``f_gas`` the fraction of the cylinder pressure
behind the ring: 1 for the compression ring, 0 for the oil-control ring), imposed as a floating
region of the Reynolds solve.  The ring data and their sources are in config/f1_v10.yaml.

What each reported load includes (``SideResult``):
  * ``load_N``: pressure integral over the whole side, skirt + both rings (seed eq. 21), plus
    the skirt's asperity load;
  * ``skirt_load_N`` (hydrodynamic + asperity), ``oil_ring_load_N``, ``compression_ring_load_N``
    (hydrodynamic): per contact; ``asperity_load_N``: the skirt's asperity share alone;
  * ``reaction.force_z_N`` / ``moment_Nm`` (what the dynamics receives): with
    ``rings.model = floating`` (default) the skirt film only, since a ring's film load is balanced
    by its own tension and gas load, plus the moment of the axial friction of all contacts (ring
    friction reaches the piston through the groove flanks); with ``lumped`` (the seed's model) the
    whole side's pressure integral and its moment.  The moment is taken about the gudgeon pin
    (lever x - x_pin for pressure, s R - C_p for the friction) - the seed drops it, we keep it.
  * ``reaction.friction_N``: axial viscous friction on the piston from all contacts: the shear
    on the piston surface, tau = eta U / h - (h/2) dp/dx with the liner sliding at U = -x_dot in
    the piston frame, integrated over the full film (cavitated zones counted as full film: an
    upper bound of the Couette part there).

Asperity contact (``asperity.enabled``, not in the seed): where the skirt film approaches the
composite roughness sigma the asperities carry load by Greenwood & Tripp (1970),

    p_a = K E' F_5/2(h / sigma),  K = (8 sqrt(2) / 15) pi (eta beta sigma)^2 sqrt(sigma / beta),
    F_5/2(l) = 4.4086e-5 (4 - l)^6.804 for l < 4, else 0            (Hu et al. 1994 fit),

on the skirt rows only (the floating rings balance their own load with the film alone; at the
paper mesh the top ring's film reaches ~1 sigma near TDC, where Greenwood-Tripp would add ~1 MPa
against its ~110 MPa EHL peak: left out), evaluated on the solved film h (rigid + deflection; where
the rigid film would close, the Reynolds equation sees ``asperity.film_floor_m`` and p_a uses the
unfloored gap, so a penetration is resisted stiffly).  The asperity deflection is not fed back to
the film.  Boundary friction mu_b p_a opposes the sliding.  p_a enters ``asperity_load_N``,
``skirt_load_N`` (hydrodynamic + asperity), the reaction force, moment and friction.

Entrainment: in the piston frame the film shape is fixed and the liner slides at -x_dot, so
u = -x_dot / 2 (the seed's u = x_dot/2 is written in the liner frame).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .config import Config
from .elastic import ElasticInfluence
from .errors import SolveInterrupted, SolverInputError
from .lubricant import Lubricant
from .reynolds import CoarseElasticCache, FloatingRegion, solve_reynolds
from .state import PistonState, SideReaction, side_sign

CONTACTS = ("skirt", "oil_ring", "compression_ring")


@dataclass(frozen=True)
class ContactGrid:
    nx: int
    ny: int
    dx_m: float
    dy_m: float
    x_m: np.ndarray  # (nx,) axial node positions from the skirt bottom
    psi_rad: np.ndarray  # (ny,) circumferential angle from the thrust axis
    radius_m: float

    def as_dict(self, masks) -> dict:
        ranges = {}
        for name, m in masks.items():
            rows = np.nonzero(m.any(axis=1))[0]
            ranges[name] = [float(self.x_m[rows[0]]), float(self.x_m[rows[-1]])] if rows.size else None
        return {
            "nx": self.nx, "ny": self.ny, "dx_m": self.dx_m, "dy_m": self.dy_m,
            "x0_m": float(self.x_m[0]), "y0_m": float(self.psi_rad[0] * self.radius_m),
            "rows": "axial x (index i, from the skirt bottom, up)",
            "cols": "circumferential y = R psi (index j, centred on the thrust axis)",
            "fields": {"pressure": "Pa", "film": "m", "deflection": "m"},
            "contacts_axial_range_m": ranges,
        }


@dataclass(frozen=True)
class SideResult:
    """Outcome of one side's lubrication solve (fields are (nx, ny) arrays, SI)."""

    side: str
    reaction: SideReaction
    pressure_Pa: np.ndarray
    film_m: np.ndarray
    deflection_m: np.ndarray
    summary: dict  # per-contact min film, peak pressure, load; ring offsets; friction power
    success: bool
    message: str
    nit: int
    residual: float
    wall_time_s: float
    rho: np.ndarray = field(repr=False, default=None)


class PistonContact:
    """Film geometry, ring floating and reactions of one thrust side, around ``solve_reynolds``."""

    def __init__(self, cfg: Config, side: str, mesh=None, should_stop=None):
        """``should_stop``: optional no-argument callable, polled between Newton iterations; when
        it returns True the solve raises :class:`~.errors.SolveInterrupted` (node shutdown)."""
        if should_stop is not None and not callable(should_stop):
            raise SolverInputError(f"should_stop: must be callable or None, got {type(should_stop).__name__}")
        self.should_stop = should_stop
        self.cfg = cfg
        self.side = side
        self.sign = side_sign(side)
        nx, ny = mesh if mesh is not None else (cfg.solver.mesh_nx, cfg.solver.mesh_ny)
        if nx < 8 or ny < 4:
            raise SolverInputError(f"mesh: need at least 8 x 4 nodes, got {nx} x {ny}")
        p, s = cfg.piston, cfg.skirt
        self.R = p.radius_m
        x = np.linspace(0.0, p.length_m, nx)
        psi = np.linspace(-s.arc_rad / 2, s.arc_rad / 2, ny)
        self.grid = ContactGrid(nx, ny, float(x[1] - x[0]), float(self.R * (psi[1] - psi[0])), x, psi, self.R)
        self.lub = Lubricant.from_params(cfg.lubricant)
        self.elastic = (ElasticInfluence.from_params(nx, ny, self.grid.dx_m, self.grid.dy_m, cfg.elastic)
                        if cfg.elastic.enabled else None)
        self.x_pin = p.length_m - p.pin_from_top_m
        a = cfg.asperity
        self.asperity = a.enabled
        self._gt_k = ((8.0 * math.sqrt(2.0) / 15.0) * math.pi * a.eta_beta_sigma ** 2 * math.sqrt(a.sigma_over_beta)
                      * cfg.elastic.reduced_modulus_Pa)
        self._build_geometry()
        self._p_prev_solve = None  # warm start (last solve)
        self._coarse = CoarseElasticCache()  # its two-level GMRES preconditioner, solve to solve
        self._offsets = [2e-6, 2e-6]
        self._committed = None  # (h, rho, time) of the last converged step
        self._last = None

    # ---------------------------------------------------------------- geometry
    def _build_geometry(self):
        cfg, g = self.cfg, self.grid
        p, s, r = cfg.piston, cfg.skirt, cfg.rings
        x = g.x_m
        S = np.full(g.nx, p.radial_clearance_m + s.land_recess_m)
        skirt_rows = x <= s.bearing_length_m + 1e-12
        xs = x[skirt_rows]
        prof = (xs - s.barrel_centre_from_bottom_m) ** 2 / (2 * s.barrel_radius_m)
        lc, lr, lb = s.bottom_chamfer_length_m, s.top_relief_length_m, s.bearing_length_m
        prof += np.where(xs < lc, s.bottom_chamfer_depth_m * (lc - xs) / lc, 0.0)
        prof += np.where(xs > lb - lr, s.top_relief_depth_m * ((xs - lb + lr) / lr) ** 2, 0.0)
        S[skirt_rows] = p.radial_clearance_m + prof
        oval = s.ovality_m * (1 - np.cos(2 * g.psi_rad)) / 2
        self._h_skirt_static = S[:, None] + np.where(skirt_rows[:, None], oval[None, :], 0.0)
        self._skirt_rows = skirt_rows
        self.masks = {"skirt": np.repeat(skirt_rows[:, None], g.ny, axis=1)}
        self._ring_profiles = []
        for name, ring in (("oil_ring", r.oil_control), ("compression_ring", r.compression)):
            half = ring.width_m / 2
            rows = np.abs(x - ring.centre_from_bottom_m) <= half + 1e-12
            if rows.sum() < 2:
                raise SolverInputError(f"mesh: the {name} face ({ring.width_m * 1e3:.2f} mm) spans fewer than 2 "
                                       f"axial nodes at dx = {g.dx_m * 1e6:.0f} um; refine mesh_nx")
            prof = ring.crown_height_m * ((x[rows] - ring.centre_from_bottom_m) / half) ** 2
            self._h_skirt_static[rows, :] = prof[:, None]
            self.masks[name] = np.repeat(rows[:, None], g.ny, axis=1)
            self._ring_profiles.append((name, ring, rows))
        rings_rows = np.zeros(g.nx, dtype=bool)
        for _name, _ring, rows in self._ring_profiles:
            rings_rows |= rows
        vent_rows = ~skirt_rows & ~rings_rows
        self.vent = (np.repeat(vent_rows[:, None], g.ny, axis=1) if self.cfg.rings.lands_vented else None)
        self._cos = np.cos(g.psi_rad)
        self._face_area = {name: ring.width_m * self.R * self.cfg.skirt.arc_rad for name, ring, _ in self._ring_profiles}

    def rigid_film(self, state: PistonState) -> np.ndarray:
        """(nx, ny) rigid film (C1)-(C2) with the ring offsets c_k = 0 (added by the solve)."""
        x = self.grid.x_m
        L = self.cfg.piston.length_m
        e = state.e_b_m + (state.e_t_m - state.e_b_m) * x / L
        h = self._h_skirt_static.copy()
        sk = self._skirt_rows
        h[sk, :] -= self.sign * e[sk, None] * self._cos[None, :]
        return h

    def ring_targets(self, state: PistonState):
        out = []
        for name, ring, _rows in self._ring_profiles:
            p_back = ring.elastic_pressure_Pa + ring.gas_pressure_factor * max(
                state.gas_pressure_Pa - 1.0e5, 0.0)
            out.append(p_back * self._face_area[name])
        return out

    # ---------------------------------------------------------------- solve
    def solve(self, state: PistonState, dt_s: float | None = None) -> SideResult:
        """Solve this side for a trial state; the squeeze term uses the last committed step."""
        t0 = time.perf_counter()
        h_rigid = self.rigid_film(state)
        if not np.all(np.isfinite(h_rigid)):
            raise SolverInputError("state: non-finite film (check e_t_m, e_b_m)")
        gap = h_rigid
        if self.asperity:
            # the asperities carry the load where the skirt film would close (see module doc)
            h_rigid = h_rigid.copy()
            sk = self._skirt_rows
            h_rigid[sk] = np.maximum(h_rigid[sk], self.cfg.asperity.film_floor_m)
        elif np.min(h_rigid[self._skirt_rows]) <= 0:
            raise SolverInputError(f"state: the skirt touches the liner (rigid film {np.min(h_rigid) * 1e6:.2f} um "
                                   f"at e_t = {state.e_t_m * 1e6:.2f} um, e_b = {state.e_b_m * 1e6:.2f} um) "
                                   f"and asperity.enabled is false")
        targets = self.ring_targets(state)
        floating = [FloatingRegion(self.masks[name], t, off)
                    for (name, _ring, _rows), t, off in zip(self._ring_profiles, targets, self._offsets)]
        prev = self._committed
        kw = {}
        if prev is not None and dt_s is not None and dt_s > 0:
            kw = {"h_prev_m": prev[0], "rho_prev": prev[1], "dt_s": dt_s}
        sp = self.cfg.solver
        res = solve_reynolds(h_rigid, self.grid.dx_m, self.grid.dy_m, -0.5 * state.x_dot_m_s, self.lub,
                             elastic=self.elastic, p_init_Pa=self._p_prev_solve, floating=floating,
                             tol=sp.pressure_tol, residual_tol=sp.residual_tol, max_iter=sp.max_iterations,
                             ein_radius=sp.ein_radius,
                             ambient_Pa=sp.ambient_pressure_Pa, ambient_mask=self.vent,
                             callback=None if self.should_stop is None else (lambda *_: self.should_stop()),
                             coarse_elastic=self._coarse, **kw)
        if res.interrupted:
            # nothing of the unfinished solve is kept: the warm start stays the last full solve
            raise SolveInterrupted(f"{self.side} side: solve stopped on request after {res.nit} Newton iterations")
        self._p_prev_solve = res.p_Pa
        self._offsets = [float(o) for o in res.offsets_m]
        out = self._reduce(state, res, time.perf_counter() - t0, gap)
        self._last = (res.h_m, res.rho)
        return out

    def commit(self):
        """Accept the last solve as the converged state of the step (for the next squeeze term)."""
        if self._last is None:
            raise SolverInputError("commit: nothing solved yet")
        self._committed = self._last

    def reset(self):
        self._committed = None
        self._last = None
        self._p_prev_solve = None
        self._coarse.clear()

    # ---------------------------------------------------------------- reductions
    def asperity_pressure(self, gap_m: np.ndarray) -> np.ndarray:
        """Greenwood-Tripp asperity pressure (Pa) of a gap field (m) on the skirt rows, 0 elsewhere."""
        out = np.zeros_like(gap_m)
        if not self.asperity:
            return out
        lam = gap_m[self._skirt_rows] / self.cfg.asperity.composite_roughness_m
        out[self._skirt_rows] = np.where(lam < 4.0, self._gt_k * 4.4086e-5 * np.power(np.maximum(4.0 - lam, 0.0),
                                                                                        6.804), 0.0)
        return out

    def _reduce(self, state, res, wall, gap=None) -> SideResult:
        g, s = self.grid, self.sign
        p_h, h = res.p_Pa, res.h_m
        dA = g.dx_m * g.dy_m
        w = _trapezoid_weights(g.nx, g.ny) * dA
        U = -state.x_dot_m_s
        dpdx = np.gradient(p_h, g.dx_m, axis=0)
        tau = res.eta * U / h - 0.5 * h * dpdx
        # asperity pressure on the unfloored gap (rigid + deflection) and its boundary friction
        solid_gap = res.h_m if gap is None else gap + res.deflection_m  # unfloored where rigid film closed
        p_a = self.asperity_pressure(solid_gap)
        if self.asperity and U != 0.0:
            tau = tau + self.cfg.asperity.boundary_friction_coefficient * p_a * math.copysign(1.0, U)
        p = p_h + p_a
        lever = (g.x_m - self.x_pin)[:, None]
        summ = {"asperity_load_N": float(np.sum(p_a * w))}
        for name, m in self.masks.items():
            pm = np.where(m, p, 0.0)
            summ[f"{name}_load_N"] = float(np.sum(pm * w))
            summ[f"{name}_moment_Nm"] = float(-s * np.sum(pm * lever * w))
            summ[f"{name}_friction_N"] = float(np.sum(np.where(m, tau, 0.0) * w))
            summ[f"{name}_min_film_m"] = float(np.min(h[m]))
            summ[f"{name}_peak_pressure_Pa"] = float(np.max(pm))
        load = float(np.sum(p * w))
        friction = float(np.sum(tau * w))
        p_moment = float(-s * np.sum(p * lever * w))
        fric_lever = s * self.R - self.cfg.engine.pin_offset_m
        if self.cfg.rings.model == "floating":
            # lands carry (almost) nothing; everything outside the ring faces counts as skirt
            not_rings = ~(self.masks["oil_ring"] | self.masks["compression_ring"])
            mom = float(-s * np.sum(np.where(not_rings, p, 0.0) * lever * w))
            fz = -s * float(np.sum(np.where(not_rings, p, 0.0) * w))
        else:
            fz, mom = -s * load, p_moment
        mom -= fric_lever * friction
        summ["oil_ring_offset_m"], summ["compression_ring_offset_m"] = self._offsets
        summ["friction_power_W"] = float(-friction * state.x_dot_m_s)
        if gap is not None and self.asperity:
            gmin = float(np.min(solid_gap[self._skirt_rows]))
            summ["skirt_min_film_m"] = min(summ["skirt_min_film_m"], gmin)  # a closed gap reads <= 0
        summ["min_film_m"] = min(float(np.min(h)), summ["skirt_min_film_m"])
        reaction = SideReaction(
            side=self.side, force_z_N=fz, moment_Nm=mom, friction_N=friction, load_N=load,
            skirt_load_N=summ["skirt_load_N"], min_film_m=summ["min_film_m"], converged=bool(res.success),
            iterations=int(res.nit), extras=summ)
        return SideResult(self.side, reaction, p, h, res.deflection_m, summ, bool(res.success), res.message,
                          int(res.nit), float(res.residual), wall, rho=res.rho)


def _trapezoid_weights(nx, ny):
    wx = np.ones(nx)
    wx[[0, -1]] = 0.5
    wy = np.ones(ny)
    wy[[0, -1]] = 0.5
    return wx[:, None] * wy[None, :]
