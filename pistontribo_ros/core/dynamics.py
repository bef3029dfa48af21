r"""Piston secondary motion (lateral + tilt, 2 DOF) and its Newmark-beta integration.

Derivation (seed paper sec. 2.1, after Zhu et al. 1992 / Xie et al. 1998; conventions of
``state.py``: x up, z towards the major thrust side, moments positive when they increase the
tilt beta = (e_t - e_b)/p_l).  Measure ``s`` down from the top of the modelled length p_l; the
pin is at s = a, the piston centre of gravity at s = b.  A point at s moves laterally by
``e(s) = e_t - s beta = (1 - s/p_l) e_t + (s/p_l) e_b``, so the pin (eq. 11-12) and the CG move by

    e_l  = (1 - a/p_l) e_t + (a/p_l) e_b,          e_cg = (1 - b/p_l) e_t + (b/p_l) e_b.     (D1)

Axial balance of piston + pin (m_p + m_g, axial acceleration x_ddot known from the kinematics,
gas force F_g >= 0 pushing down, liner friction F_f on the piston along +x) gives the
compressive rod force ``F_rod cos(phi) = F_g + (m_p + m_g) x_ddot - F_f``; the rod meets the pin
at the angle phi of ``kinematics.py`` (sin phi = (C_p + r sin theta)/l), so it pushes the pin
sideways by

    F_s = (F_g + (m_p + m_g) x_ddot - F_f) tan(phi)                                          (D2)

(the seed's f_s = tan(phi)(f_gp + f_gg + f_g) with the primary inertia forces f_gp = -m_p x_ddot,
f_gg = -m_g x_ddot written as d'Alembert forces on the other side).  Lateral balance of
piston + pin and moment balance of the piston about the pin (the rod force passes through the
pin; pin-bearing friction neglected as in the paper) give

    m_g e_l'' + m_p e_cg''                     = F_s + F_h                                   (D3)
    I_p beta'' + m_p (a - b) e_cg''            = M_s + M_h,  M_s = -C_p F_g + C_g m_p x_ddot  (D4)

F_h, M_h: lubricant reactions of both sides on the piston (moment about the pin, incl. the
moment of the liner friction).  The gas force acts on the piston axis, a lever C_p from the pin,
and the axial inertia of the piston at its CG, a lever C_g: the seed's eq. 3 swaps the two
levers (f_g x C_g and f_gp x C_p) - a typo we do not copy.  The other typos fixed here: m_p is the
*piston* mass (the notation list calls both m_p and m_g "mass of gudgeon pin"), e_b is a length
(m, not N), and eq. 9 (f_s = f_ip + f_ig + f_r2 - f_r1) is the lateral balance (D3), not a
definition of f_s.  Substituting (D1) into (D3)-(D4) gives the seed's eq. 10,

    [ m_g(1 - a/L) + m_p(1 - b/L)         m_g a/L + m_p b/L        ] [e_t'']   [F_s + F_h]
    [ I_p/L + m_p(a - b)(1 - b/L)         m_p(a - b) b/L - I_p/L   ] [e_b''] = [M_s + M_h]   (D5)

with L = p_l; the matrix is the seed's eq. 10 exactly.

Integration: Newmark-beta with gamma = 1/2, beta = 1/6 (linear acceleration, seed sec. 3):

    e_{n+1}  = e_n + dt e'_n + dt^2 ((1/2 - beta) e''_n + beta e''_{n+1})
    e'_{n+1} = e'_n + dt ((1 - gamma) e''_n + gamma e''_{n+1})

The reactions depend on e_{n+1}, e'_{n+1}, hence on the unknown e''_{n+1}: each step iterates
until eq. 22, |e''^{(k+1)} - e''^{(k)}| < 1 % |e''^{(k+1)}| for both DOF (with an absolute floor
``accel_floor_m_s2`` so the test is defined where an acceleration crosses zero).  The seed's
direct (fixed-point) iteration e''^{(k+1)} = M^-1 Q(e''^{(k)}) diverges for a lubricant film:
its squeeze damping c ~ eta L^3 B / h^3 ~ 1e6 N s/m gives an iteration gain c gamma dt / m >> 1
at 1 deg steps.  We therefore iterate with Newton on R(a) = M a - Q(a) = 0 using a
finite-difference Jacobian (two extra film evaluations) refreshed by Broyden updates and carried
from step to step; the convergence test is eq. 22 unchanged.  A Newton step moves e_t, e_b by at
most ``newton_step_limit_m`` (a trust radius: the reactions carry their solve tolerance, and a
secant update on them can make the Jacobian near-singular; a step so shortened does not count
as converged), and never out of the clearance.  The iteration cap reports
non-convergence in the step record (``converged = False``), it never hides it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .config import Config
from .errors import ConvergenceError, SolverInputError
from .gas import GasForce, make_gas_pressure, piston_area_m2
from .kinematics import Kinematics
from .state import PistonState, Reaction

ReactionFn = Callable[[PistonState], Reaction]


@dataclass(frozen=True)
class DynState:
    """Converged (or last) state of one crank step."""

    step: int
    time_s: float
    theta_rad: float
    e: np.ndarray  # (e_t, e_b), m
    e_dot: np.ndarray
    e_ddot: np.ndarray
    converged: bool = True
    iterations: int = 0
    reaction: Reaction = field(default_factory=lambda: Reaction(0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Loads:
    """Primary-motion quantities and applied generalised loads at one crank angle."""

    x_m: float
    x_dot_m_s: float
    x_ddot_m_s2: float
    conrod_angle_rad: float
    gas_pressure_Pa: float
    gas_force_N: float
    side_force_N: float  # F_s of (D2)
    gas_moment_Nm: float  # M_s of (D4)


class PistonDynamics:
    """Mass matrix (D5), applied loads (D2, D4) and the Newmark step of the secondary motion."""

    def __init__(self, cfg: Config, gas_pressure=None):
        self.cfg = cfg
        p = cfg.piston
        L, a, b = p.length_m, p.pin_from_top_m, p.cg_from_top_m
        mp, mg, ip = p.mass_kg, p.pin_mass_kg, p.inertia_kg_m2
        self.L = L
        self.mass_matrix = np.array([
            [mg * (1 - a / L) + mp * (1 - b / L), mg * a / L + mp * b / L],
            [ip / L + mp * (a - b) * (1 - b / L), mp * (a - b) * b / L - ip / L],
        ])
        if abs(np.linalg.det(self.mass_matrix)) < 1e-30:
            raise SolverInputError("piston: singular mass matrix (check mass_kg, inertia_kg_m2, a, b)")
        self.kin = Kinematics(cfg.engine)
        self.gas_pressure = gas_pressure if gas_pressure is not None else make_gas_pressure(cfg)
        self.gas_force = GasForce(self.gas_pressure, piston_area_m2(cfg.engine))
        self.omega = cfg.engine.omega_rad_s
        d = cfg.dynamics
        self.gamma, self.beta = d.newmark_gamma, d.newmark_beta
        # lateral limit of the skirt's bearing band (the film closes at |e| = clearance)
        s = cfg.skirt
        self._x_band = np.array([s.bottom_chamfer_length_m, s.bearing_length_m - s.top_relief_length_m])
        # with asperity contact the film may close: the limit lets it close to 2 sigma of
        # penetration (Greenwood-Tripp pressure ~ 80 MPa there), a guard against overshooting
        # trial states, not a constraint the converged motion meets
        a = cfg.asperity
        self.e_limit_m = (p.radial_clearance_m + 2.0 * a.composite_roughness_m if a.enabled
                          else 0.98 * p.radial_clearance_m)

    # ------------------------------------------------------------------ loads
    def loads(self, theta_rad: float, friction_N: float = 0.0) -> Loads:
        k = self.kin.series(theta_rad)
        pg = float(self.gas_pressure.pressure_Pa(theta_rad))
        fg = float(self.gas_force(theta_rad))
        p = self.cfg.piston
        xdd = float(k.x_ddot_m_s2)
        phi = float(k.conrod_angle_rad)
        fs = (fg + (p.mass_kg + p.pin_mass_kg) * xdd - friction_N) * math.tan(phi)
        ms = -self.cfg.engine.pin_offset_m * fg + p.cg_offset_m * p.mass_kg * xdd
        return Loads(float(k.x_m), float(k.x_dot_m_s), xdd, phi, pg, fg, fs, ms)

    def generalized_force(self, loads: Loads, reaction: Reaction) -> np.ndarray:
        """Right-hand side of (D5) for the given reaction (friction enters F_s)."""
        p = self.cfg.piston
        fs = (loads.gas_force_N + (p.mass_kg + p.pin_mass_kg) * loads.x_ddot_m_s2 - reaction.friction_N) * math.tan(
            loads.conrod_angle_rad)
        return np.array([fs + reaction.force_z_N, loads.gas_moment_Nm + reaction.moment_Nm])

    def accelerations(self, loads: Loads, reaction: Reaction) -> np.ndarray:
        """Solve the 2x2 system (D5) for (e_t'', e_b'')."""
        return np.linalg.solve(self.mass_matrix, self.generalized_force(loads, reaction))

    def lateral_at(self, e, x_from_bottom_m):
        """e(x) at heights measured up from the bottom of p_l (x = 0: e_b, x = p_l: e_t)."""
        return e[1] + (e[0] - e[1]) * np.asarray(x_from_bottom_m) / self.L

    # ------------------------------------------------------------------ states
    def time_of(self, theta_rad: float, theta0_rad: float) -> float:
        return (theta_rad - theta0_rad) / self.omega

    def initial(self, theta0_rad: float, e=(0.0, 0.0), e_dot=(0.0, 0.0), e_ddot=(0.0, 0.0)) -> DynState:
        return DynState(0, 0.0, float(theta0_rad), np.array(e, float), np.array(e_dot, float),
                        np.array(e_ddot, float))

    def piston_state(self, time_s, theta, e, e_dot) -> PistonState:
        ld_x_dot = float(self.kin.series(theta).x_dot_m_s)
        return PistonState(time_s=float(time_s), crank_angle_rad=float(theta), x_dot_m_s=ld_x_dot,
                           e_t_m=float(e[0]), e_b_m=float(e[1]), e_t_dot_m_s=float(e_dot[0]),
                           e_b_dot_m_s=float(e_dot[1]),
                           gas_pressure_Pa=float(self.gas_pressure.pressure_Pa(theta)))

    def predict(self, prev: DynState, dt: float, a_new: np.ndarray):
        e = prev.e + dt * prev.e_dot + dt * dt * ((0.5 - self.beta) * prev.e_ddot + self.beta * a_new)
        v = prev.e_dot + dt * ((1 - self.gamma) * prev.e_ddot + self.gamma * a_new)
        return e, v

    def within_limit(self, e) -> bool:
        return bool(np.all(np.abs(self.lateral_at(e, self._x_band)) <= self.e_limit_m))


class NewmarkStep:
    """One crank step of the secondary motion as an explicit iteration protocol.

    ``trial()`` gives the PistonState at which both sides' reactions are needed;
    ``update(reaction)`` takes their sum and returns 'iterate', 'converged' or 'failed'.
    The same object drives the in-process loop and the ROS dynamics node, so both give the
    same numbers.
    """

    def __init__(self, dyn: PistonDynamics, prev: DynState, dtheta_rad: float, jacobian=None,
                 theta0_rad: float = 0.0):
        if not (dtheta_rad > 0 and math.isfinite(dtheta_rad)):
            raise SolverInputError(f"dtheta_rad: must be positive and finite, got {dtheta_rad!r}")
        self.dyn = dyn
        self.prev = prev
        self.theta = prev.theta_rad + dtheta_rad
        self.dt = dtheta_rad / dyn.omega
        self.time_s = prev.time_s + self.dt
        self.loads = dyn.loads(self.theta)
        d = dyn.cfg.dynamics
        self.tol, self.floor, self.max_iter = d.accel_tol, d.accel_floor_m_s2, d.max_iterations
        self.step_limit = d.newton_step_limit_m
        self.a = self._limited(prev.e_ddot.copy(), prev.e_ddot.copy())
        self.J = None if jacobian is None else np.array(jacobian, float)
        self._fd = []  # pending finite-difference evaluations: list of (a, column index or None)
        self._base = None  # (a, R) at the Newton base point
        self.iteration = 0  # number of reactions received so far
        self.status = "iterate"
        self.last_reaction = Reaction(0.0, 0.0, 0.0)
        self._eval_a = self.a.copy()  # acceleration of the pending trial

    # -------------------------------------------------------------- protocol
    def trial(self) -> PistonState:
        e, v = self.dyn.predict(self.prev, self.dt, self._eval_a)
        return self.dyn.piston_state(self.time_s, self.theta, e, v)

    def _residual(self, a, reaction):
        return self.dyn.mass_matrix @ a - self.dyn.generalized_force(self.loads, reaction)

    @property
    def _e_per_a(self):
        """Change of e per change of e'' within a step: Newmark's e = ... + beta dt^2 e''."""
        return self.dyn.beta * self.dt ** 2

    def _fd_delta(self):
        # perturb the acceleration so the position moves by 1e-3 of the clearance
        return 1e-3 * self.dyn.cfg.piston.radial_clearance_m / self._e_per_a

    def _trusted(self, a_from, a_to):
        """Scale the step a_from -> a_to so that neither e_t nor e_b moves by more than
        ``dynamics.newton_step_limit_m`` (e = ... + beta dt^2 e'', Newmark); returns ``a_to``
        itself when it is within."""
        step = a_to - a_from
        de = self._e_per_a * float(np.max(np.abs(step)))
        if de > self.step_limit:
            return a_from + step * (self.step_limit / de)
        return a_to

    def _limited(self, a_from, a_to):
        """Shorten the step a_from -> a_to until the predicted skirt stays in the clearance.
        A step from a point already beyond the limit is not shortened (shortening it would freeze
        the iteration there, the reaction has to bring the piston back)."""
        step = a_to - a_from
        if not self.dyn.within_limit(self.dyn.predict(self.prev, self.dt, a_from)[0]):
            return a_to
        for _ in range(40):
            e, _v = self.dyn.predict(self.prev, self.dt, a_from + step)
            if self.dyn.within_limit(e):
                return a_from + step
            step = 0.5 * step
        return a_from

    def update(self, reaction: Reaction) -> str:
        if self.status != "iterate":
            raise SolverInputError(f"update: step already {self.status}")
        for name in ("force_z_N", "moment_Nm", "friction_N"):
            if not math.isfinite(getattr(reaction, name)):
                raise SolverInputError(f"reaction.{name}: must be finite")
        self.iteration += 1
        self.last_reaction = reaction
        a_eval = self._eval_a
        r = self._residual(a_eval, reaction)
        if self._fd:  # this reaction answers a finite-difference perturbation
            col = self._fd.pop(0)
            a0, r0 = self._base
            self.J[:, col] = (r - r0) / (a_eval[col] - a0[col])
            if self._fd:
                self._eval_a = a0.copy()
                self._eval_a[self._fd[0]] += self._fd_delta()
                return self.status
            return self._newton(a0, r0)
        if self.J is None:
            # first evaluation ever: build the Jacobian by finite differences
            self._base = (a_eval.copy(), r)
            self.J = np.zeros((2, 2))
            self._fd = [0, 1]
            self._eval_a = a_eval.copy()
            self._eval_a[0] += self._fd_delta()
            return self.status
        if self._base is not None:
            # Broyden update of J with the secant of the last Newton step
            a0, r0 = self._base
            da, dr = a_eval - a0, r - r0
            nrm = float(da @ da)
            if nrm > 0:
                self.J += np.outer(dr - self.J @ da, da) / nrm
        return self._newton(a_eval, r)

    def _newton(self, a0, r0) -> str:
        self._base = (a0.copy(), r0)
        try:
            a_new = a0 - np.linalg.solve(self.J, r0)
        except np.linalg.LinAlgError:
            a_new = np.linalg.solve(self.dyn.mass_matrix, self.dyn.generalized_force(self.loads, self.last_reaction))
        a_trusted = self._trusted(a0, a_new)
        shortened = a_trusted is not a_new
        a_new = self._limited(a0, a_trusted)
        change = np.abs(a_new - self.a)
        scale = np.maximum(np.abs(a_new), self.floor)
        # a step shortened to the trust radius is never taken as converged
        converged = bool(np.all(change <= self.tol * scale)) and not shortened
        self.a = a_new
        self._eval_a = a_new.copy()
        if converged:
            self.status = "converged"
        elif self.iteration >= self.max_iter:
            self.status = "failed"
        return self.status

    def result(self) -> DynState:
        if self.status == "iterate":
            raise SolverInputError("result: the step has not finished iterating")
        e, v = self.dyn.predict(self.prev, self.dt, self.a)
        return DynState(self.prev.step + 1, self.time_s, self.theta, e, v, self.a.copy(),
                        converged=self.status == "converged", iterations=self.iteration,
                        reaction=self.last_reaction)

    @property
    def jacobian(self):
        return None if self.J is None else self.J.copy()


@dataclass(frozen=True)
class DynamicsRun:
    """Time series of a secondary-motion run (one entry per converged step, the start included)."""

    theta_rad: np.ndarray
    time_s: np.ndarray
    e_t_m: np.ndarray
    e_b_m: np.ndarray
    e_t_dot_m_s: np.ndarray
    e_b_dot_m_s: np.ndarray
    e_t_ddot_m_s2: np.ndarray
    e_b_ddot_m_s2: np.ndarray
    tilt_rad: np.ndarray
    reaction_force_N: np.ndarray
    reaction_moment_Nm: np.ndarray
    friction_N: np.ndarray
    side_force_N: np.ndarray
    gas_force_N: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    final: DynState

    @property
    def success(self) -> bool:
        return bool(np.all(self.converged))


def simulate(cfg: Config, reaction_fn: ReactionFn, start_rad: float, end_rad: float, step_rad: float,
             initial: DynState | None = None, gas_pressure=None, on_step=None, strict: bool = False) -> DynamicsRun:
    """Integrate the secondary motion from ``start_rad`` to ``end_rad`` with a reaction callback.

    ``reaction_fn(PistonState) -> Reaction`` is called for every trial; ``on_step(DynState)``
    after each converged step.  ``strict`` raises ConvergenceError on a failed step.
    """
    if not end_rad > start_rad:
        raise SolverInputError("end_rad: must be greater than start_rad")
    dyn = PistonDynamics(cfg, gas_pressure)
    state = initial if initial is not None else dyn.initial(start_rad)
    if initial is not None:
        state = replace(state, step=0, time_s=0.0, theta_rad=float(start_rad))
    nsteps = int(round((end_rad - start_rad) / step_rad))
    rows = [_row(dyn, state)]
    jac = None
    for _ in range(nsteps):
        st = NewmarkStep(dyn, state, step_rad, jacobian=jac)
        while st.update(reaction_fn(st.trial())) == "iterate":
            pass
        jac = st.jacobian
        state = st.result()
        if strict and not state.converged:
            raise ConvergenceError(f"step {state.step} at {math.degrees(state.theta_rad):.2f} deg did not "
                                   f"converge in {state.iterations} iterations (eq. 22)")
        rows.append(_row(dyn, state))
        if on_step is not None:
            on_step(state)
    cols = list(zip(*rows))
    arr = [np.array(c) for c in cols]
    return DynamicsRun(*arr, final=state)


def _row(dyn: PistonDynamics, s: DynState):
    ld = dyn.loads(s.theta_rad, s.reaction.friction_N)
    return (s.theta_rad, s.time_s, s.e[0], s.e[1], s.e_dot[0], s.e_dot[1], s.e_ddot[0], s.e_ddot[1],
            (s.e[0] - s.e[1]) / dyn.L, s.reaction.force_z_N, s.reaction.moment_Nm, s.reaction.friction_N,
            ld.side_force_N, ld.gas_force_N, s.iterations, s.converged)


def spring_damper_reaction(cfg: Config, stiffness_N_m: float = 5e8, damping_N_s_m: float = 1e4) -> ReactionFn:
    """A linear "lubricant" at the top and bottom of the skirt: a stand-in reaction for tests and
    for running the dynamics before the film solver is plugged in.  Each end gets
    F = -k e - c e_dot; the moment is taken about the pin."""
    L, a = cfg.piston.length_m, cfg.piston.pin_from_top_m
    k, c = stiffness_N_m, damping_N_s_m

    def fn(s: PistonState) -> Reaction:
        ft = -k * s.e_t_m - c * s.e_t_dot_m_s
        fb = -k * s.e_b_m - c * s.e_b_dot_m_s
        # top is a above the pin, bottom (L - a) below: moment = lever x F_z (positive raises beta)
        return Reaction(ft + fb, a * ft - (L - a) * fb, 0.0)

    return fn
