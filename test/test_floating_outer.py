"""A floating ring whose load is not monotonic in its offset: the bordered Newton's fallback.

The first solve of the default run (`make run`: -60 deg, 225x23, steady, from the warm-up's
piston state) hit the 100-iteration cap on both sides in a limit cycle: the compression ring's
load has a local minimum (~72 N near a 20 um offset) above its 69 N target, and the
bordered Newton circled that minimum, the active set at the ring's cavitation front and the
offset driving each other.  The only root is near 43 um (a sweep of fixed-offset solves:
69.4 N at 42 um, 67.4 N at 44 um).  After ``_OFFSET_OUTER_AFTER`` iterations the solver
holds the offsets while the pressure converges and moves them by a Broyden iteration on
the loads; these tests check that it lands on that root, and that without the fallback the
same solve still fails (so the test can fail).  The cycle is one of the pointwise active-set
rule: the projected sweep of the Poiseuille lines that predicts the free set of banded
Jacobians (reynolds._BAND_SWEEP) breaks it, and the same solve converges on the same root
in 17 Newton iterations without the fallback; the tests of the fallback switch it off."""
import math

import numpy as np
import pytest

import pistontribo_ros.core.contact as contact
import pistontribo_ros.core.reynolds as reynolds
from pistontribo_ros.core.config import Config
from pistontribo_ros.core.cosim import CoupledStepper, SideSolver
from pistontribo_ros.core.dynamics import DynState
from pistontribo_ros.core.state import PistonState

# piston state at the window start after the shipped warm-up (2 cycles at 120x12, as
# `pistontribo run` computes it; taken from its result)
_START = DynState(step=0, time_s=0.0, theta_rad=math.radians(-60.0),
                  e=np.array([-4.70144893e-05, -2.27100054e-05]),
                  e_dot=np.array([0.30127485, 0.03474795]), e_ddot=np.array([773.78608646, 357.89564759]))
_MESH = (225, 23)


def _step0(cfg):
    st = CoupledStepper(cfg, start_rad=_START.theta_rad, end_rad=_START.theta_rad + math.radians(2.0),
                        step_rad=math.radians(1.0), initial=_START)
    sol = SideSolver(cfg, "minor", _MESH)
    return sol.commit(0, st.initial_state()).record


@pytest.fixture
def captured(monkeypatch):
    """The arguments and result of every solve_reynolds call of the contact model."""
    calls = []
    orig = contact.solve_reynolds

    def wrap(*a, **k):
        res = orig(*a, **k)
        calls.append((a, k, res))
        return res

    monkeypatch.setattr(contact, "solve_reynolds", wrap)
    return calls


@pytest.mark.parametrize("sweep", [False, True])
def test_first_default_run_solve_converges_on_the_ring_load_root(captured, monkeypatch, sweep):
    monkeypatch.setattr(reynolds, "_BAND_SWEEP", sweep)
    cfg = Config()
    rec = _step0(cfg)
    assert rec["converged"] == 1.0
    (h, dx, dy, u, lub), kw, res = captured[-1]
    assert res.success, res.message
    # The bordered Newton circles the ring load's local minimum and the offsets' fallback
    # (the outer iteration) finds the root, with or without the free-set prediction: whether
    # it escapes the cycle first is a matter of the iteration's path (17 Newton iterations
    # without the fallback with the sweep before the free nodes' step limit _STEP_THETA, 71
    # with it, which cut the paper-mesh ring-pack solves' 72 to 51; 68 since the outer
    # iteration's forcing, _OFFSET_OUTER_FORCING).
    assert res.nit > reynolds._OFFSET_OUTER_AFTER  # the fallback was needed
    assert res.nit <= cfg.solver.max_iterations
    oil, comp = kw["floating"]
    for load, reg in zip(res.region_loads_N, (oil, comp)):
        assert abs(load - reg.target_load_N) <= cfg.solver.residual_tol * reg.target_load_N
    c = res.offsets_m[1]
    assert 41.5e-6 < c < 44.5e-6, c  # load tolerance 1 % ~ 0.7 N ~ 0.7 um at ~1 N/um
    # independent check of the root: the compression ring held 1.5 um either side of the
    # offset found (the oil-control ring still floating) carries more / less than its target
    area = reynolds._trap_weights(h.shape[0], h.shape[1], dx, dy).T
    fixed = {k: v for k, v in kw.items() if k not in ("floating", "p_init_Pa")}
    loads = []
    for dc in (-1.5e-6, 1.5e-6):
        r = reynolds.solve_reynolds(h + (c + dc) * comp.mask, dx, dy, u, lub, floating=[oil], **fixed)
        assert r.success, r.message
        loads.append(float(np.sum(r.p_Pa * area * comp.mask)))
    assert loads[0] > comp.target_load_N > loads[1], loads


def test_without_the_fallback_the_same_solve_hits_the_cap(monkeypatch):
    monkeypatch.setattr(reynolds, "_BAND_SWEEP", False)
    monkeypatch.setattr(reynolds, "_OFFSET_OUTER_AFTER", 10 ** 6)
    rec = _step0(Config())
    assert rec["converged"] == 0.0
    assert rec["iterations"] == Config().solver.max_iterations


# the minor side's first lead-in state of the same run (-84 deg, the warm-up's; solved steady
# and cold on the window's mesh before step 0, as SideSolver.commit does)
_LEAD_IN_0 = PistonState(time_s=-2.2222222222222088e-4, crank_angle_rad=-1.466076571675232,
                         x_dot_m_s=42.43943594914025, e_t_m=-9.179400383664463e-05, e_b_m=-1.4124208023594719e-05,
                         e_t_dot_m_s=0.12496049134373764, e_b_dot_m_s=-0.07740755461395432,
                         gas_pressure_Pa=200347.48221476554)


# Newton-iteration cap of the ablation solves below (GMRES of a single iteration): they took
# 89-106 Newton iterations with linearly interpolating V-cycles, a count that moved with the
# round-off of the deflection's transforms (scipy.fft's 94, ducc0's 106 for the first test's
# forced run), 70-79 since the y-interpolation follows the operator (_interp_weights), so they
# get room above the default cap of 100
_ABLATION_CAP = 200


def _solve_lead_in_0(captured, cap=None):
    """Solve _LEAD_IN_0 on the minor side: (config, the solve's keyword arguments, its result);
    ``cap``: the solver's iteration cap instead of the default's."""
    cfg = Config() if cap is None else Config().replace(**{"solver.max_iterations": cap})
    SideSolver(cfg, "minor", _MESH).contact.solve(_LEAD_IN_0)
    _args, kw, res = captured[-1]
    return cfg, kw, res


def _load_errors(res, kw):
    return [abs(ld - reg.target_load_N) / reg.target_load_N for ld, reg in zip(res.region_loads_N, kw["floating"])]


def test_the_outer_iteration_converges_the_pressure_only_as_far_as_the_loads_need(captured, monkeypatch):
    # Both rings' loads are far off (oil-control ring 121 N against 239 N, compression ring
    # 36 N against 45 N) when the fallback starts, and the compression ring's load is nearly
    # flat in its offset (46-77 N from 20 to 80 um).  With the pressure converged to tol before
    # each outer step (5-12 Newton iterations) the outer steps cost more Newton and linear
    # iterations than steps converged to a tenth of the load error (_OFFSET_OUTER_FORCING):
    # 79 Newton / 146 GMRES iterations against 70 / 125 (ducc0's transforms, V-cycles with the
    # operator's y-interpolation).  With linearly interpolating V-cycles it was about twice the
    # linear work, 110 / 443 against 106 / 211 (scipy.fft's transforms: 116 / 472 against
    # 94 / 188), and the unforced solve failed under the default cap of 100.
    # (GMRES solves of a single iteration, as before _GM_MIN_ITER: with two at least, the
    # bordered Newton converges this state before the fallback - the next test.)
    monkeypatch.setattr(reynolds, "_GM_MIN_ITER", 1)
    runs = {}
    for forcing in (0.0, reynolds._OFFSET_OUTER_FORCING):
        monkeypatch.setattr(reynolds, "_OFFSET_OUTER_FORCING", forcing)
        runs[forcing] = _solve_lead_in_0(captured, cap=_ABLATION_CAP)
    for cfg, kw, res in runs.values():
        assert res.success, res.message
        assert reynolds._OFFSET_OUTER_AFTER < res.nit < _ABLATION_CAP
        assert max(_load_errors(res, kw)) <= cfg.solver.residual_tol
    full, forced = runs[0.0][2], runs[reynolds._OFFSET_OUTER_FORCING][2]
    assert forced.nit_linear < full.nit_linear and forced.nit < full.nit, (forced, full)


@pytest.mark.parametrize("min_iter", [1, reynolds._GM_MIN_ITER])
def test_two_gmres_iterations_at_least_converge_the_bordered_newton_before_the_fallback(captured, monkeypatch,
                                                                                        min_iter):
    # The same lead-in state: GMRES solves stopped after one iteration (a scaled preconditioned
    # residual, which met the relative residual test while it missed the offsets' coupling)
    # kept the loads off until the fallback (70-79 Newton iterations, hence _ABLATION_CAP); with
    # two at least, the bordered Newton converges it before the fallback.
    monkeypatch.setattr(reynolds, "_GM_MIN_ITER", min_iter)
    cfg, kw, res = _solve_lead_in_0(captured, cap=_ABLATION_CAP if min_iter == 1 else None)
    assert res.success, res.message
    assert max(_load_errors(res, kw)) <= cfg.solver.residual_tol
    if min_iter == 1:
        assert res.nit > reynolds._OFFSET_OUTER_AFTER
    else:
        assert res.nit < reynolds._OFFSET_OUTER_AFTER
