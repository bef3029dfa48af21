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
