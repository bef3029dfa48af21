"""The step protocol used by the nodes gives exactly the in-process Newmark integration."""
import math

import numpy as np
import pytest

from pistontribo_ros import layouts
from pistontribo_ros.core.config import Config
from pistontribo_ros.core.cosim import CoupledStepper, state_from_record
from pistontribo_ros.core.dynamics import simulate, spring_damper_reaction
from pistontribo_ros.core.errors import SolverInputError


def test_stepper_equals_simulate_with_same_reaction():
    cfg = Config()
    fn = spring_damper_reaction(cfg)
    start, end, step = math.radians(-60), math.radians(30), math.radians(1)
    ref = simulate(cfg, fn, start, end, step)
    st = CoupledStepper(cfg, start_rad=start, end_rad=end, step_rad=step)
    trials = 0
    while not st.done:
        n, k, s = st.trial()
        assert n == st.step_index and k == trials_in_step(st)
        trials += 1
        st.update(fn(s))
    recs = st.records
    assert len(recs) == len(ref.theta_rad) == 91
    assert [r["step"] for r in recs] == list(range(91))
    assert np.array([r["e_t_m"] for r in recs]) == pytest.approx(ref.e_t_m, abs=1e-15)
    assert np.array([r["e_b_dot_m_s"] for r in recs]) == pytest.approx(ref.e_b_dot_m_s, abs=1e-12)
    assert trials == int(ref.iterations.sum())
    assert tuple(recs[-1]) == layouts.STATE_FIELDS
    with pytest.raises(SolverInputError, match="finished"):
        st.trial()


def trials_in_step(st):
    return st._step.iteration


def test_state_record_roundtrip():
    cfg = Config()
    st = CoupledStepper(cfg, start_rad=0.0, end_rad=math.radians(2), step_rad=math.radians(1))
    n, k, s = st.trial()
    rec = st.trial_record(n, k, s)
    assert tuple(rec) == layouts.STATE_FIELDS
    assert state_from_record(rec) == s
