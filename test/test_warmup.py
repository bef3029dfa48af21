"""The periodic warm-up: whole cycles on the coarse mesh until e_t, e_b repeat."""
import json
import math

import pytest

from pistontribo_ros.core.config import Config
from pistontribo_ros.core.cosim import WARMUP_START_DEG, _lead_in_angles, lead_in_from_dict, warm_up
from pistontribo_ros.core.errors import SolverInputError


def test_warm_up_for_a_window_starting_near_firing_tdc():
    """A still piston at -6 deg fails (the top ring's steady first solve cannot carry 6 MPa of gas
    with no squeeze film), and a cycle's first step there may not converge (fresh eq. 22
    Jacobian); the cycles start at WARMUP_START_DEG and the state is carried to the window start."""
    cfg = Config().replace(**{"simulation.start_deg": -3.0, "simulation.warmup_max_cycles": 1,
                              "simulation.lead_in_steps": 17})
    w = warm_up(cfg)
    assert w.cycles == 1 and w.changes_m == () and not w.converged
    assert w.state.theta_rad == pytest.approx(math.radians(-3.0))
    assert w.state.step == 0 and w.state.time_s == 0.0
    assert abs(w.state.e[0]) < 1e-3 and abs(w.state.e[1]) < 1e-3  # within the land recess
    assert WARMUP_START_DEG == -60.0
    # the lead-in: the warm-up's last 17 steps before -3 deg: 15 steps of 3.8 deg from -60 deg
    # after the cycle, the cycle's last two of 4 deg before them; times before the start, with
    # the gas pressure of their angles
    deg = [math.degrees(s.crank_angle_rad) for s in w.lead_in]
    assert deg == pytest.approx([-68.0, -64.0] + [-60.0 + 3.8 * k for k in range(15)], abs=1e-9)
    assert [s.crank_angle_rad for s in w.lead_in] == pytest.approx(_lead_in_angles(cfg, math.radians(-3.0)))
    omega = cfg.engine.speed_rpm * math.pi / 30.0
    for s in w.lead_in:
        assert s.time_s == pytest.approx((s.crank_angle_rad - math.radians(-3.0)) / omega, rel=1e-9)
    assert [s.gas_pressure_Pa for s in w.lead_in] == sorted(s.gas_pressure_Pa for s in w.lead_in)  # compression
    assert all(s.x_dot_m_s > 0 for s in w.lead_in)  # up-stroke
    # through the warm-up report (JSON) unchanged
    back = lead_in_from_dict(json.loads(json.dumps(w.as_dict())))
    assert back == w.lead_in
    bad = w.as_dict()
    bad["lead_in"][1]["e_t_m"] = None
    with pytest.raises(SolverInputError, match=r"warm-up lead_in\[1\]\.e_t_m: must be a finite number"):
        lead_in_from_dict(bad)
    assert lead_in_from_dict({"disabled": True, "cycles": 0}) == ()



@pytest.mark.slow
def test_warm_up_converges_to_the_periodic_state():
    cfg = Config().replace(**{"simulation.warmup_max_cycles": 5})
    w = warm_up(cfg)
    assert w.converged, w.changes_m
    assert w.changes_m[-1] < cfg.simulation.warmup_tol_m
    assert w.cycles <= 4
