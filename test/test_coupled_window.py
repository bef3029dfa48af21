"""The coupled dynamics + lubrication over a crank window through TDC and maximum combustion:
every step converges (eq. 22 and every side's Reynolds solve) and every film stays positive.

This is the case that failed before the compression-ring fixes of the solver (film collapse at
the cut edges of the unwrapped ring, offset steps stuck at the film floor, the cavitation-front
predictor's limit cycle): it can fail."""
import math

import pytest

from pistontribo_ros.core.config import Config
from pistontribo_ros.core.cosim import run_in_process


def _window(mesh, start_deg, end_deg):
    cfg = Config().replace(**{"simulation.warmup": False})
    return run_in_process(cfg, start_rad=math.radians(start_deg), end_rad=math.radians(end_deg),
                          step_rad=math.radians(1.0), mesh=mesh)


def _check(run, nsteps):
    assert run.success, run.message
    assert len(run.states) == nsteps + 1
    assert all(r["converged"] == 1.0 for r in run.states[1:])
    for side, recs in run.reactions.items():
        assert len(recs) == nsteps + 1
        for r in recs:
            where = f"{side} step {int(r['step'])}"
            assert r["converged"] == 1.0, where
            assert r["compression_ring_min_film_m"] > 0.0, where
            assert r["oil_ring_min_film_m"] > 0.0, where
            assert r["skirt_min_film_m"] > 0.0, where
    ring = [r["compression_ring_min_film_m"] for r in run.reactions["major"]]
    # the top ring thins towards reversal under the rising gas load (squeeze film only at TDC)
    return ring


def test_window_through_tdc_and_max_combustion_coarse():
    run = _window((120, 12), -10.0, 15.0)
    ring = _check(run, 25)
    assert min(ring) < 0.5 * ring[0]


@pytest.mark.slow
def test_window_default_mesh():
    run = _window((450, 45), -30.0, 30.0)
    _check(run, 60)


def test_a_window_whose_steady_first_solve_is_near_a_reversal_is_warned_of():
    # Without a lead-in a window's first solve is steady: from 0 deg at 225x23 both rings
    # started on the film floor (top ring 1e-6 um), from -3 deg the top ring at 0.19 um against
    # 0.88 um when the same angle is reached from -60 deg.  With the shipped lead-in (6 warm-up
    # steps, more if the first would fall on a reversal) the steady solve is 24 deg or more earlier.  The warning names the setting and the speed.
    import math as _m
    import os

    from pistontribo_ros.core.config import load_config as _load
    from pistontribo_ros.core.cosim import STEADY_START_SPEED_FRACTION, _lead_in_angles, steady_start_warning
    from pistontribo_ros.core.kinematics import Kinematics
    shipped = _load(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "f1_v10.yaml"))
    assert shipped.simulation.lead_in_steps == 6
    no_lead = shipped.replace(**{"simulation.lead_in_steps": 0})
    no_warmup = shipped.replace(**{"simulation.warmup": False})
    kin = Kinematics(shipped.engine)
    v_mean = 2.0 * kin.stroke_m * shipped.engine.speed_rpm / 60.0
    for cfg in (shipped, no_lead, no_warmup):
        assert steady_start_warning(cfg) is None  # the shipped -60 deg
        for deg in (-60.0, -10.0, 90.0, 200.0):
            assert steady_start_warning(cfg, _m.radians(deg)) is None, deg
    for deg in (0.0, -3.0, 2.0, 180.0, 540.0):
        v = abs(float(kin.series(_m.radians(deg)).x_dot_m_s))
        assert v < STEADY_START_SPEED_FRACTION * v_mean, deg
        for cfg in (no_lead, no_warmup):
            msg = steady_start_warning(cfg, _m.radians(deg))
            assert msg is not None and msg.startswith("simulation.start_deg:") and f"{v:.2f} m/s" in msg, (deg, msg)
        assert steady_start_warning(shipped, _m.radians(deg)) is None, deg
    # a lead-in whose first (steady) state would fall on a reversal is extended back past it:
    # from 24 deg the 6 steps would start at TDC itself, from 200 and 204 deg 4 deg before and at BDC
    assert [round(_m.degrees(a), 9) for a in _lead_in_angles(shipped, _m.radians(24.0))] == \
        [-4.0, 0.0, 4.0, 8.0, 12.0, 16.0, 20.0]
    for deg in (24.0, 200.0, 204.0):
        angles = _lead_in_angles(shipped, _m.radians(deg))
        assert len(angles) > 6 and abs(float(kin.series(angles[0]).x_dot_m_s)) >= STEADY_START_SPEED_FRACTION * v_mean
        assert abs(float(kin.series(angles[1]).x_dot_m_s)) < STEADY_START_SPEED_FRACTION * v_mean
        assert steady_start_warning(shipped, _m.radians(deg)) is None
    assert len(_lead_in_angles(shipped, _m.radians(-3.0))) == 6 and _lead_in_angles(no_lead, 0.0) == []


def test_a_window_started_at_tdc_after_its_lead_in_converges_every_solve():
    """Step 0 solved after the warm-up's last three states (-12, -8, -4 deg, prescribed motion)
    has its squeeze film; solved steady at TDC, both rings' solves stop at the cap on the film
    floor.  The lead-in's top ring matches that of a run through TDC from -60 deg once the
    start is 4 deg behind (120x12: 1.323 / 1.793 / 2.188 against 1.331 / 1.800 / 2.192 um at
    4 / 5 / 6 deg; the 4 deg lead-in steps' backward-Euler squeeze against 1 deg steps accounts
    for the differences at 0-2 deg, 1.36 against 1.05 um at 0 deg)."""
    from pistontribo_ros.core.cosim import warm_up

    cfg = Config().replace(**{"simulation.start_deg": 0.0, "simulation.warmup_max_cycles": 1,
                              "simulation.lead_in_steps": 3})
    w = warm_up(cfg)
    assert [round(math.degrees(s.crank_angle_rad), 6) for s in w.lead_in] == [-12.0, -8.0, -4.0]
    kw = dict(end_rad=math.radians(6.0), step_rad=math.radians(1.0), mesh=(120, 12))
    lead = run_in_process(cfg, start_rad=0.0, initial=w.state, lead_in=w.lead_in, **kw)
    _check(lead, 6)
    steady = run_in_process(cfg, start_rad=0.0, initial=w.state, **kw)
    for side in ("major", "minor"):
        r0 = steady.reactions[side][0]
        assert r0["converged"] == 0.0 and r0["compression_ring_min_film_m"] < 1e-8, side
    ref = run_in_process(cfg, start_rad=math.radians(-60.0), **kw)
    assert ref.success
    by_deg = {round(math.degrees(r["crank_angle_rad"]), 6): r for r in ref.reactions["major"]}
    for r in lead.reactions["major"][4:]:
        want = by_deg[round(math.degrees(r["crank_angle_rad"]), 6)]["compression_ring_min_film_m"]
        assert r["compression_ring_min_film_m"] == pytest.approx(want, rel=0.02), math.degrees(r["crank_angle_rad"])
