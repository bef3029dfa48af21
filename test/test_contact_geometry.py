"""Film geometry of one side: barrel, chamfer, relief, ovality, tilt sign and ring faces (C1-C3)."""
import math

import numpy as np
import pytest

from pistontribo_ros.core.config import Config
from pistontribo_ros.core.contact import PistonContact
from pistontribo_ros.core.errors import SolveInterrupted, SolverInputError
from pistontribo_ros.core.state import PistonState


def _state(e_t=0.0, e_b=0.0, p_gas=1e5):
    return PistonState(0.0, 0.0, 1.0, e_t, e_b, 0.0, 0.0, p_gas)


@pytest.fixture(scope="module")
def cfg():
    return Config()


def test_centred_profile(cfg):
    pc = PistonContact(cfg, "major", (331, 19))
    h = pc.rigid_film(_state())
    x = pc.grid.x_m
    C, s = cfg.piston.radial_clearance_m, cfg.skirt
    j0 = 9  # thrust axis
    i_crown = int(np.argmin(np.abs(x - s.barrel_centre_from_bottom_m)))
    assert h[i_crown, j0] == pytest.approx(C, abs=1e-12)
    assert h[0, j0] == pytest.approx(C + s.bottom_chamfer_depth_m + (x[0] - 0.011) ** 2 / 2000, rel=1e-9)
    i_top = int(np.argmin(np.abs(x - s.bearing_length_m)))
    assert h[i_top, j0] == pytest.approx(C + s.top_relief_depth_m + (x[i_top] - 0.011) ** 2 / 2000, rel=1e-6)
    # ovality: +25 um at +-90 deg
    assert h[i_crown, 0] - h[i_crown, j0] == pytest.approx(s.ovality_m, rel=1e-9)
    # ring faces: crown profile only (offset added by the solve), lands recessed
    ring = cfg.rings.compression
    i_ring = int(np.argmin(np.abs(x - ring.centre_from_bottom_m)))
    assert h[i_ring, j0] == pytest.approx(0.0, abs=ring.crown_height_m * 0.05)
    i_land = int(np.argmin(np.abs(x - 0.0275)))
    assert h[i_land, j0] == pytest.approx(C + s.land_recess_m)


def test_lateral_motion_closes_major_opens_minor(cfg):
    maj, mnr = PistonContact(cfg, "major", (120, 12)), PistonContact(cfg, "minor", (120, 12))
    st0, st = _state(), _state(e_t=10e-6, e_b=-4e-6)
    dmaj = maj.rigid_film(st) - maj.rigid_film(st0)
    dmnr = mnr.rigid_film(st) - mnr.rigid_film(st0)
    x = maj.grid.x_m
    e = -4e-6 + 14e-6 * x / cfg.piston.length_m
    sk = x <= cfg.skirt.bearing_length_m
    cos = np.cos(maj.grid.psi_rad)
    assert dmaj[sk] == pytest.approx(-(e[sk, None] * cos[None, :]), abs=1e-15)
    assert dmnr[sk] == pytest.approx(+(e[sk, None] * cos[None, :]), abs=1e-15)
    # rings float: their films do not follow the piston
    assert np.all(dmaj[~sk] == 0) and np.all(dmnr[~sk] == 0)


def test_ring_targets(cfg):
    pc = PistonContact(cfg, "major", (120, 12))
    oil, comp = pc.ring_targets(_state(p_gas=12e6 + 1e5))
    area = lambda r: r.width_m * cfg.piston.radius_m * math.pi  # noqa: E731
    assert comp == pytest.approx((0.2e6 + 12e6) * area(cfg.rings.compression))
    assert oil == pytest.approx(1.0e6 * area(cfg.rings.oil_control))


def test_touching_skirt_rejected_without_asperity_contact(cfg):
    pc = PistonContact(cfg.replace(**{"asperity.enabled": False}), "major", (120, 12))
    with pytest.raises(SolverInputError, match="touches the liner"):
        pc.solve(_state(e_t=80e-6, e_b=80e-6))


def test_greenwood_tripp_pressure_closed_form(cfg):
    """p_a = K E' 4.4086e-5 (4 - h/sigma)^6.804 on the skirt rows, zero above 4 sigma and off the skirt."""
    pc = PistonContact(cfg, "major", (120, 12))
    a = cfg.asperity
    sig = a.composite_roughness_m
    K = (8 * math.sqrt(2) / 15) * math.pi * a.eta_beta_sigma ** 2 * math.sqrt(a.sigma_over_beta)
    gap = np.full((120, 12), 2.0 * sig)
    p = pc.asperity_pressure(gap)
    sk = pc.masks["skirt"]
    expect = K * cfg.elastic.reduced_modulus_Pa * 4.4086e-5 * 2.0 ** 6.804
    assert np.allclose(p[sk], expect, rtol=1e-12)
    assert np.all(p[~sk] == 0.0)
    assert np.all(pc.asperity_pressure(np.full((120, 12), 4.01 * sig)) == 0.0)
    # deeper penetration is resisted ever more stiffly
    assert pc.asperity_pressure(np.full((120, 12), -sig))[sk][0] > pc.asperity_pressure(gap * 0)[sk][0] > expect


def test_touching_skirt_is_carried_by_asperities(cfg):
    """A state whose rigid skirt film closes is solved: the asperities carry load, the moment
    and the friction include it."""
    pc = PistonContact(cfg, "major", (120, 12))
    res = pc.solve(_state(e_t=58.5e-6, e_b=58.5e-6))
    sm = res.summary
    assert res.success
    assert sm["asperity_load_N"] > 0.0
    # the rigid film would close by ~0.4 um near the thrust axis; the film pressure's deflection
    # reopens it, to within the asperities' reach (4 sigma)
    assert sm["skirt_min_film_m"] < 4 * cfg.asperity.composite_roughness_m
    assert sm["skirt_load_N"] > sm["asperity_load_N"] * 0.999
    assert res.reaction.force_z_N < 0.0  # pushes the piston back towards the minor side
    free = PistonContact(cfg, "major", (120, 12)).solve(_state(e_t=20e-6, e_b=20e-6))
    assert free.summary["asperity_load_N"] == 0.0


def test_too_coarse_for_rings(cfg):
    with pytest.raises(SolverInputError, match="refine mesh_nx"):
        PistonContact(cfg, "major", (20, 8))


def test_vented_lands_carry_no_pressure(cfg):
    """With rings.lands_vented the lands and grooves stay at ambient pressure and the three
    contacts are separate; without it (default, the paper's domain) a closed land between the
    rings pressurises."""
    st = PistonState(0.0, math.radians(11.0), -9.6, 20e-6, 5e-6, 0.0, 0.0, 12e6)
    pc = PistonContact(cfg.replace(**{"rings.lands_vented": True}), "major", (120, 12))
    res = pc.solve(st)
    assert res.success
    lands = ~(pc.masks["skirt"] | pc.masks["oil_ring"] | pc.masks["compression_ring"])
    assert lands.any() and np.all(res.pressure_Pa[lands] == 0.0)
    closed = PistonContact(cfg, "major", (120, 12)).solve(st)
    assert closed.pressure_Pa[lands].max() > 1e5


def test_should_stop_interrupts_a_solve_and_keeps_the_warm_start(cfg):
    calls = []
    pc = PistonContact(cfg, "major", (120, 12), should_stop=lambda: calls.append(1) or len(calls) > 1)
    with pytest.raises(SolveInterrupted, match="major side: solve stopped on request"):
        pc.solve(_state(e_t=20e-6, e_b=20e-6))
    assert len(calls) == 2 and pc._p_prev_solve is None and pc._last is None
    with pytest.raises(SolverInputError, match="should_stop"):
        PistonContact(cfg, "major", (120, 12), should_stop=True)
