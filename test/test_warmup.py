"""The periodic warm-up: whole cycles on the coarse mesh until e_t, e_b repeat."""
import math

import pytest

from pistontribo_ros.core.config import Config
from pistontribo_ros.core.cosim import WARMUP_START_DEG, warm_up


def test_warm_up_for_a_window_starting_near_firing_tdc():
    """A still piston at -6 deg fails (the top ring's steady first solve cannot carry 6 MPa of gas
    with no squeeze film), and a cycle's first step there may not converge (fresh eq. 22
    Jacobian); the cycles start at WARMUP_START_DEG and the state is carried to the window start."""
    cfg = Config().replace(**{"simulation.start_deg": -3.0, "simulation.warmup_max_cycles": 1})
    w = warm_up(cfg)
    assert w.cycles == 1 and w.changes_m == () and not w.converged
    assert w.state.theta_rad == pytest.approx(math.radians(-3.0))
    assert w.state.step == 0 and w.state.time_s == 0.0
    assert abs(w.state.e[0]) < 1e-3 and abs(w.state.e[1]) < 1e-3  # within the land recess
    assert WARMUP_START_DEG == -60.0


@pytest.mark.slow
def test_warm_up_converges_to_the_periodic_state():
    cfg = Config().replace(**{"simulation.warmup_max_cycles": 5})
    w = warm_up(cfg)
    assert w.converged, w.changes_m
    assert w.changes_m[-1] < cfg.simulation.warmup_tol_m
    assert w.cycles <= 4
