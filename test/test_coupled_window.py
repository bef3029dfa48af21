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


def test_a_window_starting_near_a_reversal_is_warned_of():
    # A window's first solve is steady: from 0 deg at 225x23 both rings started on the film floor
    # (top ring 1e-6 um), from -3 deg the top ring at 0.19 um against 0.88 um when the same
    # angle is reached from -60 deg.  The warning names the setting and the speed.
    import math as _m
    import os

    from pistontribo_ros.core.config import load_config as _load
    from pistontribo_ros.core.cosim import STEADY_START_SPEED_FRACTION, steady_start_warning
    from pistontribo_ros.core.kinematics import Kinematics
    cfg = _load(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "f1_v10.yaml"))
    assert steady_start_warning(cfg) is None  # the shipped -60 deg
    kin = Kinematics(cfg.engine)
    v_mean = 2.0 * kin.stroke_m * cfg.engine.speed_rpm / 60.0
    for deg in (0.0, -3.0, 2.0, 180.0, 540.0):
        v = abs(float(kin.series(_m.radians(deg)).x_dot_m_s))
        assert v < STEADY_START_SPEED_FRACTION * v_mean, deg
        msg = steady_start_warning(cfg, _m.radians(deg))
        assert msg is not None and msg.startswith("simulation.start_deg:") and f"{v:.2f} m/s" in msg, (deg, msg)
    for deg in (-60.0, -10.0, 90.0, 200.0):
        assert steady_start_warning(cfg, _m.radians(deg)) is None, deg
