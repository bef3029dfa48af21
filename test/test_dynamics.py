"""Secondary dynamics: the 2x2 system of eq. 10 and the Newmark-beta integration with iteration."""
import math

import numpy as np
import pytest

from pistontribo_ros.core.config import Config
from pistontribo_ros.core.dynamics import (NewmarkStep, PistonDynamics, simulate, spring_damper_reaction)
from pistontribo_ros.core.errors import ConvergenceError, SolverInputError
from pistontribo_ros.core.state import Reaction


class _ConstantPressure:
    """Cylinder pressure equal to the crankcase pressure: no gas force."""

    def pressure_Pa(self, theta):
        return np.full(np.shape(theta), 1.0e5) if np.ndim(theta) else 1.0e5


def _cfg(**kw):
    return Config().replace(**kw)


def test_mass_matrix_hand_case_pin_at_cg():
    # pin at the CG (a = b), massless pin: a lateral force at the pin gives pure translation
    # F/m_p and a moment gives pure rotation M/I_p about the CG (e_t = b beta, e_b = (b - L) beta).
    cfg = _cfg(**{"piston.pin_from_top_m": 0.015, "piston.cg_from_top_m": 0.015, "piston.pin_mass_kg": 1e-12,
                  "piston.mass_kg": 0.3, "piston.inertia_kg_m2": 3e-4})
    dyn = PistonDynamics(cfg, _ConstantPressure())
    acc = np.linalg.solve(dyn.mass_matrix, [600.0, 0.0])
    assert acc == pytest.approx([2000.0, 2000.0], rel=1e-9)
    acc = np.linalg.solve(dyn.mass_matrix, [0.0, 0.3])
    beta_dd = 0.3 / 3e-4
    assert acc == pytest.approx([0.015 * beta_dd, (0.015 - 0.033) * beta_dd], rel=1e-9)


def test_mass_matrix_satisfies_newton_euler_generic():
    cfg = Config()
    p = cfg.piston
    dyn = PistonDynamics(cfg, _ConstantPressure())
    F, M = 1234.0, -5.6
    et, eb = np.linalg.solve(dyn.mass_matrix, [F, M])
    L, a, b = p.length_m, p.pin_from_top_m, p.cg_from_top_m
    e_pin = et - a * (et - eb) / L  # point a below the top
    e_cg = et - b * (et - eb) / L
    beta = (et - eb) / L
    assert p.pin_mass_kg * e_pin + p.mass_kg * e_cg == pytest.approx(F, rel=1e-12)
    assert p.inertia_kg_m2 * beta + p.mass_kg * (a - b) * e_cg == pytest.approx(M, rel=1e-12)


def test_side_force_and_gas_moment_signs():
    cfg = Config()
    dyn = PistonDynamics(cfg)
    # expansion at 11 deg ATDC: gas dominates, rod pushes the piston to the major side (+z)
    ld = dyn.loads(math.radians(11.0))
    assert ld.side_force_N > 0 and ld.gas_force_N > 8e4
    phi = ld.conrod_angle_rad
    m = cfg.piston.mass_kg + cfg.piston.pin_mass_kg
    assert ld.side_force_N == pytest.approx((ld.gas_force_N + m * ld.x_ddot_m_s2) * math.tan(phi))
    # pin offset towards +z: the gas force tilts the top towards the minor side
    assert ld.gas_moment_Nm == pytest.approx(-cfg.engine.pin_offset_m * ld.gas_force_N)


def _drive(cfg, a_target, k=None, c=None):
    """Reaction that cancels the engine loads and applies M a_target - K e - C e_dot."""
    dyn = PistonDynamics(cfg, _ConstantPressure())
    M = dyn.mass_matrix

    def fn(s):
        ld = dyn.loads(s.crank_angle_rad)
        e = np.array([s.e_t_m, s.e_b_m])
        v = np.array([s.e_t_dot_m_s, s.e_b_dot_m_s])
        q = M @ np.asarray(a_target, float)
        if k is not None:
            q = q - M @ (k * e + c * v)
        return Reaction(q[0] - ld.side_force_N, q[1] - ld.gas_moment_Nm, 0.0)

    return dyn, fn


def test_newmark_exact_for_constant_acceleration():
    cfg = Config()
    a = np.array([3.0e3, -1.0e3])
    dyn, fn = _drive(cfg, a)
    init = dyn.initial(0.0, e_ddot=a)  # consistent initial acceleration
    run = simulate(cfg, fn, 0.0, math.radians(5), math.radians(0.5), initial=init, gas_pressure=_ConstantPressure())
    t = run.time_s
    assert run.success
    assert run.e_t_m[1:] == pytest.approx(0.5 * a[0] * t[1:] ** 2, rel=1e-9)
    assert run.e_b_dot_m_s[1:] == pytest.approx(a[1] * t[1:], rel=1e-9)


def _oscillator_error(step_deg, zeta):
    cfg = Config()
    wn = 2 * math.pi * 3000.0  # 3 kHz lateral mode
    dyn, fn = _drive(cfg, [0.0, 0.0], k=wn ** 2, c=2 * zeta * wn)
    from pistontribo_ros.core.dynamics import DynState
    init = DynState(0, 0.0, 0.0, np.array([1e-5, -1e-5]), np.zeros(2),
                    np.array([-wn ** 2 * 1e-5, wn ** 2 * 1e-5]))
    run = simulate(cfg, fn, 0.0, math.radians(60), math.radians(step_deg), initial=init,
                   gas_pressure=_ConstantPressure())
    t = run.time_s
    wd = wn * math.sqrt(1 - zeta ** 2)
    exact = 1e-5 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    return np.max(np.abs(run.e_t_m - exact)) / 1e-5, run


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_newmark_spring_damper_second_order(zeta):
    e1, _ = _oscillator_error(0.5, zeta)
    e2, _ = _oscillator_error(0.25, zeta)
    # linear-acceleration Newmark is second-order accurate (period error ~ (w dt)^2 / 24)
    assert e1 < 0.05
    assert 3.4 < e1 / e2 < 4.6


def test_energy_conserved_undamped():
    _, run = _oscillator_error(0.25, 0.0)
    wn = 2 * math.pi * 3000.0
    energy = 0.5 * run.e_t_dot_m_s ** 2 + 0.5 * wn ** 2 * run.e_t_m ** 2
    # gamma = 1/2 introduces no numerical damping: energy stays within O((w dt)^2)
    wdt = wn * math.radians(0.25) / Config().engine.omega_rad_s
    assert np.max(np.abs(energy / energy[0] - 1)) < wdt ** 2


def test_spring_damper_lubricant_keeps_piston_in_clearance_over_a_cycle():
    cfg = Config()
    run = simulate(cfg, spring_damper_reaction(cfg), math.radians(-360), math.radians(360), math.radians(1.0))
    assert run.success
    C = cfg.piston.radial_clearance_m
    L = cfg.piston.length_m
    for x in (0.0, cfg.skirt.bearing_length_m):
        e = run.e_b_m + (run.e_t_m - run.e_b_m) * x / L
        assert np.max(np.abs(e)) < C
    # the side force reverses through the cycle, so does the lateral motion
    assert run.e_t_m.min() < -0.3e-6 < 0.3e-6 < run.e_t_m.max()
    assert np.mean(run.iterations) < 4


def test_iteration_cap_reports_nonconvergence():
    cfg = _cfg(**{"dynamics.max_iterations": 1, "dynamics.accel_tol": 1e-12})
    run = simulate(cfg, spring_damper_reaction(cfg), 0.0, math.radians(5), math.radians(1))
    assert not run.success and not run.converged[1:].any()
    with pytest.raises(ConvergenceError, match="did not converge"):
        simulate(cfg, spring_damper_reaction(cfg), 0.0, math.radians(5), math.radians(1), strict=True)


def test_step_protocol_errors():
    cfg = Config()
    dyn = PistonDynamics(cfg)
    with pytest.raises(SolverInputError, match="dtheta_rad"):
        NewmarkStep(dyn, dyn.initial(0.0), -1.0)
    st = NewmarkStep(dyn, dyn.initial(0.0), 0.01)
    with pytest.raises(SolverInputError, match="reaction.force_z_N"):
        st.update(Reaction(float("nan"), 0.0, 0.0))
    with pytest.raises(SolverInputError, match="not finished"):
        st.result()


def test_a_newton_step_moves_the_piston_at_most_the_step_limit():
    # a near-singular Jacobian (as a secant update on reactions carrying their solve tolerance
    # can make) asks for a huge step: it is shortened to dynamics.newton_step_limit_m of e_t or
    # e_b, not taken as converged, and the secant updates then converge the step
    cfg = Config()
    dyn = PistonDynamics(cfg)
    fn = spring_damper_reaction(cfg)
    lim = cfg.dynamics.newton_step_limit_m
    st = NewmarkStep(dyn, dyn.initial(math.radians(10.0)), math.radians(1.0), jacobian=1e-9 * np.eye(2))
    t0 = st.trial()
    assert st.update(fn(t0)) == "iterate"
    t1 = st.trial()
    moved = np.abs([t1.e_t_m - t0.e_t_m, t1.e_b_m - t0.e_b_m])
    assert moved.max() == pytest.approx(lim, rel=1e-9)
    status = "iterate"
    while status == "iterate":
        status = st.update(fn(st.trial()))
    assert status == "converged"
    free = NewmarkStep(dyn, dyn.initial(math.radians(10.0)), math.radians(1.0), jacobian=1e-9 * np.eye(2))
    free.step_limit = math.inf
    free.update(fn(free.trial()))
    assert abs(free.trial().e_t_m - t0.e_t_m) > 100 * lim  # what the limit stopped
