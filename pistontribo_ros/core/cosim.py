"""The coupling of the secondary dynamics with the two sides' lubrication, as explicit protocols.

The same two objects run in-process (``run_in_process``, ``warm_up``) and behind ROS 2 (the
dynamics node owns a ``CoupledStepper``, each lubrication node a ``SideSolver``), so a run over
DDS gives the same numbers as one without it.

Protocol of one crank step n (from the converged state n-1):
  1. ``CoupledStepper.trial()`` -> (n, k, PistonState) for iteration k = 0, 1, ...
  2. each side: ``SideSolver.solve(n, k, state)`` -> SideOutcome (reaction record, fields)
  3. ``CoupledStepper.update(sum of both sides' reactions)`` -> 'iterate' | 'converged' | 'failed'
  4. on 'converged' (or 'failed', then the run stops): each side ``commit(n)`` makes its last
     solve the film history of the squeeze term, and publishes its fields.
Step 0 is the initial state: ``SideSolver.commit(0, state)`` solves it without squeeze term, or,
given the warm-up's last states before the window start (``WarmupResult.lead_in``), solves those
first as its film history (``commit(0, state, lead_in=...)``, see ``SideSolver.commit``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .config import Config
from .dynamics import DynState, NewmarkStep, PistonDynamics
from .errors import SolverInputError
from .kinematics import Kinematics
from .state import SIDES, PistonState, Reaction
from .. import layouts


class CoupledStepper:
    """Drives the Newmark steps of a window ``[start, end]`` one reaction at a time."""

    def __init__(self, cfg: Config, gas_pressure=None, *, start_rad=None, end_rad=None, step_rad=None,
                 initial: DynState | None = None):
        self.cfg = cfg
        sim = cfg.simulation
        self.start_rad = sim.start_rad if start_rad is None else float(start_rad)
        self.end_rad = sim.end_rad if end_rad is None else float(end_rad)
        self.step_rad = sim.step_rad if step_rad is None else float(step_rad)
        if not self.end_rad > self.start_rad:
            raise SolverInputError("end_rad: must be greater than start_rad")
        if not self.step_rad > 0:
            raise SolverInputError("step_rad: must be positive")
        self.dyn = PistonDynamics(cfg, gas_pressure)
        self.nsteps = int(round((self.end_rad - self.start_rad) / self.step_rad))
        if initial is None:
            self.state = self.dyn.initial(self.start_rad)
        else:
            self.state = replace(initial, step=0, time_s=0.0, theta_rad=self.start_rad)
        self._jac = None
        self._step = None
        self._records = [self._record(self.state, iteration=0)]
        self._begin()

    # -------------------------------------------------------------- protocol
    @property
    def done(self) -> bool:
        return self.state.step >= self.nsteps

    @property
    def step_index(self) -> int:
        """Index n of the step being iterated (1..nsteps)."""
        return self.state.step + 1

    def initial_state(self) -> PistonState:
        s = self.state if self.state.step == 0 else None
        if s is None:
            raise SolverInputError("initial_state: the window has started")
        return self.dyn.piston_state(s.time_s, s.theta_rad, s.e, s.e_dot)

    def _begin(self):
        self._step = None if self.done else NewmarkStep(self.dyn, self.state, self.step_rad, jacobian=self._jac)

    def trial(self):
        if self._step is None:
            raise SolverInputError("trial: the window is finished")
        return self.step_index, self._step.iteration, self._step.trial()

    def update(self, reaction: Reaction) -> str:
        if self._step is None:
            raise SolverInputError("update: the window is finished")
        status = self._step.update(reaction)
        if status != "iterate":
            self._jac = self._step.jacobian
            self.state = self._step.result()
            self._records.append(self._record(self.state, self.state.iterations))
            self._begin() if status == "converged" else None
            if status == "failed":
                self._step = None
        return status

    def converged_record(self) -> dict:
        """The STATE_FIELDS record of the last finished step (step 0: the initial state)."""
        return dict(self._records[-1])

    @property
    def records(self):
        return [dict(r) for r in self._records]

    def _record(self, s: DynState, iteration: int) -> dict:
        ld = self.dyn.loads(s.theta_rad, s.reaction.friction_N)
        return {
            "step": s.step, "iteration": iteration, "time_s": s.time_s, "crank_angle_rad": s.theta_rad,
            "x_m": ld.x_m, "x_dot_m_s": ld.x_dot_m_s, "x_ddot_m_s2": ld.x_ddot_m_s2,
            "e_t_m": s.e[0], "e_b_m": s.e[1], "e_t_dot_m_s": s.e_dot[0], "e_b_dot_m_s": s.e_dot[1],
            "e_t_ddot_m_s2": s.e_ddot[0], "e_b_ddot_m_s2": s.e_ddot[1],
            "tilt_rad": (s.e[0] - s.e[1]) / self.dyn.L, "gas_pressure_Pa": ld.gas_pressure_Pa,
            "gas_force_N": ld.gas_force_N, "side_force_N": ld.side_force_N,
            "conrod_angle_rad": ld.conrod_angle_rad, "reaction_force_N": s.reaction.force_z_N,
            "reaction_moment_Nm": s.reaction.moment_Nm, "friction_N": s.reaction.friction_N,
            "converged": 1.0 if s.converged else 0.0,
        }

    def trial_record(self, step: int, iteration: int, st: PistonState) -> dict:
        """STATE_FIELDS record of a trial (accelerations of the pending iterate)."""
        ld = self.dyn.loads(st.crank_angle_rad)
        a = self._step.a if self._step is not None else np.zeros(2)
        return {
            "step": step, "iteration": iteration, "time_s": st.time_s, "crank_angle_rad": st.crank_angle_rad,
            "x_m": ld.x_m, "x_dot_m_s": st.x_dot_m_s, "x_ddot_m_s2": ld.x_ddot_m_s2,
            "e_t_m": st.e_t_m, "e_b_m": st.e_b_m, "e_t_dot_m_s": st.e_t_dot_m_s, "e_b_dot_m_s": st.e_b_dot_m_s,
            "e_t_ddot_m_s2": float(a[0]), "e_b_ddot_m_s2": float(a[1]),
            "tilt_rad": (st.e_t_m - st.e_b_m) / self.dyn.L, "gas_pressure_Pa": st.gas_pressure_Pa,
            "gas_force_N": ld.gas_force_N, "side_force_N": ld.side_force_N,
            "conrod_angle_rad": ld.conrod_angle_rad, "reaction_force_N": 0.0, "reaction_moment_Nm": 0.0,
            "friction_N": 0.0, "converged": 0.0,
        }


def state_from_record(rec: dict) -> PistonState:
    """PistonState from a STATE_FIELDS record (what the lubrication node receives)."""
    return PistonState(time_s=rec["time_s"], crank_angle_rad=rec["crank_angle_rad"], x_dot_m_s=rec["x_dot_m_s"],
                       e_t_m=rec["e_t_m"], e_b_m=rec["e_b_m"], e_t_dot_m_s=rec["e_t_dot_m_s"],
                       e_b_dot_m_s=rec["e_b_dot_m_s"], gas_pressure_Pa=rec["gas_pressure_Pa"])


@dataclass
class SideOutcome:
    step: int
    iteration: int
    record: dict  # layouts.REACTION_FIELDS
    reaction: object  # SideReaction
    fields: dict  # 'pressure', 'film', 'deflection' -> (nx, ny) float64
    grid: dict


class SideSolver:
    """One thrust side's lubrication, answering trials and committing converged steps."""

    def __init__(self, cfg: Config, side: str, mesh=None, should_stop=None):
        """``should_stop``: see :class:`~.contact.PistonContact` (a solve then raises
        :class:`~.errors.SolveInterrupted`)."""
        from .contact import PistonContact  # the Reynolds kernel is only needed here

        self.side = side
        self.contact = PistonContact(cfg, side, mesh, should_stop)
        self.grid = self.contact.grid.as_dict(self.contact.masks)
        self._last = None  # (step, iteration, SideResult, PistonState)
        self._committed_time = None
        self.committed = None  # SideOutcome of the last committed step
        self.lead_in_outcomes = []  # SideOutcomes of the lead-in solves of the first commit (iteration < 0)

    def solve(self, step: int, iteration: int, state: PistonState) -> SideOutcome:
        dt = None if self._committed_time is None else state.time_s - self._committed_time
        res = self.contact.solve(state, dt)
        self._last = (step, iteration, res, state)
        return self._outcome(step, iteration, res, state)

    def commit(self, step: int, state: PistonState | None = None, lead_in=()) -> SideOutcome:
        """Make step ``step`` the film history.  If the last solve is not of that step (step 0),
        ``state`` is solved first (without squeeze term when nothing was committed before).

        ``lead_in`` (first commit only): PistonStates before ``state`` (increasing time, e.g. the
        warm-up's last steps, ``WarmupResult.lead_in``), each solved on this side's mesh and
        committed in turn with the motion they prescribe, so that ``state``'s solve has the
        squeeze term of a film history rather than being steady.  Only the first of them is
        solved steady; their outcomes are kept in ``lead_in_outcomes`` (not published)."""
        if self._last is None or self._last[0] != step:
            if state is None:
                raise SolverInputError(f"commit: step {step} was not solved and no state was given")
            if lead_in:
                self._lead_in(list(lead_in), state)
            self.solve(step, 0, state)
        st, it, res, state = self._last
        self.contact.commit()
        self._committed_time = state.time_s
        self.committed = self._outcome(st, it, res, state)
        return self.committed

    def _lead_in(self, states, state):
        if self._committed_time is not None:
            raise SolverInputError("lead_in: only before the first commit")
        t = [float(s.time_s) for s in states] + [float(state.time_s)]
        if not all(b > a for a, b in zip(t[:-1], t[1:])):
            raise SolverInputError(f"lead_in: times must increase and end before the state's ({t[-1]:g} s), got {t[:-1]}")
        self.lead_in_outcomes = []
        for k, st in enumerate(states):
            dt = None if self._committed_time is None else st.time_s - self._committed_time
            res = self.contact.solve(st, dt)
            self.contact.commit()
            self._committed_time = st.time_s
            self.lead_in_outcomes.append(self._outcome(0, k - len(states), res, st))

    def _outcome(self, step, iteration, res, state) -> SideOutcome:
        r, sm = res.reaction, res.summary
        rec = {
            "step": step, "iteration": iteration, "time_s": state.time_s, "crank_angle_rad": state.crank_angle_rad,
            "side_sign": self.contact.sign, "force_z_N": r.force_z_N, "moment_Nm": r.moment_Nm,
            "friction_N": r.friction_N, "load_N": r.load_N, "skirt_load_N": r.skirt_load_N,
            "min_film_m": r.min_film_m, "skirt_min_film_m": sm["skirt_min_film_m"],
            "oil_ring_min_film_m": sm["oil_ring_min_film_m"],
            "compression_ring_min_film_m": sm["compression_ring_min_film_m"],
            "skirt_peak_pressure_Pa": sm["skirt_peak_pressure_Pa"],
            "oil_ring_peak_pressure_Pa": sm["oil_ring_peak_pressure_Pa"],
            "compression_ring_peak_pressure_Pa": sm["compression_ring_peak_pressure_Pa"],
            "skirt_share_load_N": sm["skirt_load_N"], "oil_ring_load_N": sm["oil_ring_load_N"],
            "compression_ring_load_N": sm["compression_ring_load_N"],
            "oil_ring_offset_m": sm["oil_ring_offset_m"], "compression_ring_offset_m": sm["compression_ring_offset_m"],
            "friction_power_W": sm["friction_power_W"], "converged": 1.0 if res.success else 0.0,
            "iterations": float(res.nit), "residual": res.residual, "wall_time_s": res.wall_time_s,
            "asperity_load_N": sm["asperity_load_N"],
        }
        assert tuple(rec) == layouts.REACTION_FIELDS
        return SideOutcome(step, iteration, rec, r,
                           {"pressure": res.pressure_Pa, "film": res.film_m, "deflection": res.deflection_m},
                           self.grid)


@dataclass
class CoupledRun:
    """An in-process coupled run: converged state records and each side's committed outcomes."""

    states: list
    reactions: dict  # side -> list of REACTION_FIELDS records (committed, one per step)
    trials: int
    success: bool
    message: str
    final: DynState
    outcomes: dict = field(default_factory=dict)  # side -> list of SideOutcome (if keep_fields)


def run_in_process(cfg: Config, *, start_rad=None, end_rad=None, step_rad=None, mesh=None,
                   initial: DynState | None = None, gas_pressure=None, on_step=None,
                   keep_fields: bool = False, lead_in=()) -> CoupledRun:
    """The coupled loop without ROS: the reference for the DDS run and the engine of the warm-up.
    ``lead_in``: film history of step 0 (``WarmupResult.lead_in``, see ``SideSolver.commit``)."""
    stepper = CoupledStepper(cfg, gas_pressure, start_rad=start_rad, end_rad=end_rad, step_rad=step_rad,
                             initial=initial)
    sides = {s: SideSolver(cfg, s, mesh) for s in SIDES}
    init = stepper.initial_state()
    reactions = {s: [] for s in SIDES}
    outcomes = {s: [] for s in SIDES}
    for s, solver in sides.items():
        out = solver.commit(0, init, lead_in=lead_in)
        reactions[s].append(out.record)
        if keep_fields:
            outcomes[s].append(out)
    trials, status = 0, "converged"
    while not stepper.done:
        n, k, st = stepper.trial()
        outs = [sides[s].solve(n, k, st) for s in SIDES]
        trials += 1
        status = stepper.update(Reaction.from_sides([o.reaction for o in outs]))
        if status == "iterate":
            continue
        for s in SIDES:
            out = sides[s].commit(n)
            reactions[s].append(out.record)
            if keep_fields:
                outcomes[s].append(out)
        if on_step is not None:
            on_step(stepper.converged_record(), {s: sides[s].committed for s in SIDES})
        if status == "failed":
            break
    ok = status != "failed"
    msg = "window completed" if ok else (f"step {stepper.state.step} did not converge (eq. 22) in "
                                         f"{stepper.state.iterations} iterations")
    return CoupledRun(stepper.records, reactions, trials, ok, msg, stepper.state, outcomes)


STEADY_START_SPEED_FRACTION = 0.1  # a window starting below this fraction of the mean piston speed is warned of


def _mean_piston_speed_m_s(cfg: Config, kin: Kinematics) -> float:
    """2 s n."""
    return 2.0 * kin.stroke_m * cfg.engine.speed_rpm / 60.0


def steady_start_warning(cfg: Config, start_rad=None) -> str | None:
    """A warning (naming ``simulation.start_deg``) when a window's steady first solve falls near a
    reversal, or None.

    Without a lead-in (``simulation.warmup`` off, or ``simulation.lead_in_steps`` 0) a window's
    first solve is steady (no squeeze history), so each ring starts on the film that carries its
    load at the start's sliding speed.  Near TDC or BDC that film is far too thin: from 0 deg at
    225x23 both rings started on the film floor (top ring 1e-6 um at 0 deg, still 0.06 um at
    4 deg, against ~0.6 um in a run started at -60 deg), and from -3 deg (9.9 % of the mean
    piston speed) the top ring started at 0.19 um against 0.88 um (docs/paper_comparison.md,
    "Mesh or start?").  With a lead-in the steady solve is the first lead-in state's, at least
    that many warm-up steps earlier and kept off a reversal (``_lead_in_angles``): only a window
    without one is warned of.  Warned below ``STEADY_START_SPEED_FRACTION`` of the mean piston
    speed 2 s n."""
    th = cfg.simulation.start_rad if start_rad is None else float(start_rad)
    if _lead_in_angles(cfg, th):
        return None  # the lead-in's first state, the steady solve, is kept off a reversal
    kin = Kinematics(cfg.engine)
    v = abs(float(kin.series(th).x_dot_m_s))
    v_mean = _mean_piston_speed_m_s(cfg, kin)
    if v >= STEADY_START_SPEED_FRACTION * v_mean:
        return None
    return (f"simulation.start_deg: the window starts at {math.degrees(th):g} deg, where the piston slides at "
            f"{v:.2f} m/s ({100.0 * v / v_mean:.1f} % of the mean piston speed, {v_mean:.1f} m/s), without a "
            f"lead-in. Its first solve is steady, so the rings start on the film that carries their load at that "
            f"speed (near TDC or BDC, the film floor) and the first degrees of the window carry that start; start "
            f"the window 30-60 deg before the angles of interest, or give it a lead-in (simulation.warmup on, "
            f"simulation.lead_in_steps > 0)")


WARMUP_START_DEG = -60.0  # crank angle (from firing TDC, mod 720) where the warm-up's still piston starts


@dataclass(frozen=True)
class WarmupResult:
    """How the periodic warm-up converged."""

    converged: bool
    cycles: int
    changes_m: tuple  # max |change| of (e_t, e_b) between successive cycle ends
    tolerance_m: float
    state: DynState  # periodic state at the window start angle (step 0, time 0)
    mesh: tuple
    step_deg: float
    # the warm-up's last ``simulation.lead_in_steps`` states before the window start (time_s < 0,
    # relative to the start; crank angles continue down from the start): step 0's film history
    lead_in: tuple = ()

    def as_dict(self) -> dict:
        return {"converged": self.converged, "cycles": self.cycles, "changes_m": list(self.changes_m),
                "tolerance_m": self.tolerance_m, "e_t_m": float(self.state.e[0]), "e_b_m": float(self.state.e[1]),
                "e_t_dot_m_s": float(self.state.e_dot[0]), "e_b_dot_m_s": float(self.state.e_dot[1]),
                "mesh": list(self.mesh), "step_deg": self.step_deg,
                "lead_in": [{f: float(getattr(st, f)) for f in _STATE_KEYS} for st in self.lead_in]}


_STATE_KEYS = tuple(PistonState.__dataclass_fields__)


def lead_in_from_dict(info: dict) -> tuple:
    """The lead-in states of a warm-up report (``WarmupResult.as_dict``, the JSON of
    ``/pistontribo/warmup``); () when it has none.  Raises SolverInputError naming the entry."""
    if not isinstance(info, dict):
        raise SolverInputError(f"warm-up report: must be a JSON object, got {type(info).__name__}")
    items = info.get("lead_in", [])
    if not isinstance(items, list):
        raise SolverInputError(f"warm-up lead_in: must be a list of states, got {type(items).__name__}")
    out = []
    for k, d in enumerate(items):
        if not isinstance(d, dict):
            raise SolverInputError(f"warm-up lead_in[{k}]: must be an object, got {type(d).__name__}")
        vals = {}
        for f in _STATE_KEYS:
            v = d.get(f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SolverInputError(f"warm-up lead_in[{k}].{f}: must be a finite number, got {v!r}")
            vals[f] = float(v)
        out.append(PistonState(**vals))
    return tuple(out)


def _lead_in_angles(cfg: Config, start: float, warm_up_called: bool = False) -> list:
    """Crank angles (rad, increasing) of the lead-in states ``warm_up`` returns for a window at
    ``start``: the last ``simulation.lead_in_steps`` warm-up steps before it (the lead-in run's
    steps of lead/n, then the last cycle's of ``warmup_step_deg``), extended back while the first
    of them - the one solved steady - lies within ``STEADY_START_SPEED_FRACTION`` of the mean
    piston speed of a reversal.  [] with ``lead_in_steps`` 0 or no warm-up cycle (and, unless
    ``warm_up_called``, with ``simulation.warmup`` off: the run then does no warm-up)."""
    sim = cfg.simulation
    if (not sim.warmup and not warm_up_called) or sim.warmup_max_cycles < 1 or sim.lead_in_steps < 1:
        return []
    step = math.radians(sim.warmup_step_deg)
    lead = (start - math.radians(WARMUP_START_DEG)) % (4 * math.pi)
    n = max(1, math.ceil(lead / step - 1e-9)) if lead > 1e-9 else 0
    kin = Kinematics(cfg.engine)
    v_min = STEADY_START_SPEED_FRACTION * _mean_piston_speed_m_s(cfg, kin)

    def angle(k):  # the k-th state before the start
        k1 = min(k, n)
        return start - (k1 * lead / n if n else 0.0) - (k - k1) * step

    k = sim.lead_in_steps
    while abs(float(kin.series(angle(k)).x_dot_m_s)) < v_min and k < sim.lead_in_steps + 720.0 / sim.warmup_step_deg:
        k += 1
    return [angle(m) for m in range(k, 0, -1)]


def warm_up(cfg: Config, *, start_rad=None, gas_pressure=None, mesh=None, on_cycle=None) -> WarmupResult:
    """Run whole 720-deg cycles in-process on the coarse warm-up mesh, from a centred still piston
    at WARMUP_START_DEG (mod 720, at or before the window start), until e_t and e_b change by less
    than ``simulation.warmup_tol_m`` from one cycle to the next; returns the periodic state carried
    on to the window start angle."""
    sim = cfg.simulation
    start = sim.start_rad if start_rad is None else float(start_rad)
    mesh = mesh or (sim.warmup_mesh_nx, sim.warmup_mesh_ny)
    step = math.radians(sim.warmup_step_deg)
    if abs(round(720.0 / sim.warmup_step_deg) * sim.warmup_step_deg - 720.0) > 1e-9:
        raise SolverInputError("simulation.warmup_step_deg: must divide 720 deg")
    # The cycles start at WARMUP_START_DEG (mod 720) at or before the window start - mid-
    # compression, from a centred still piston - and the periodic state is then carried on to
    # the window start.  Near firing TDC a still piston is a poor initial state (the top ring's
    # first, steady solve has no squeeze film to carry the gas load) and a cycle's first step,
    # which builds the eq. 22 Jacobian afresh, may not converge there.
    lead = (start - math.radians(WARMUP_START_DEG)) % (4 * math.pi)
    ref = start - lead
    state = None
    changes = []
    converged = False
    cycle = 0
    records = []  # converged state records of the last cycle (and the lead-in to the start)
    for cycle in range(1, sim.warmup_max_cycles + 1):
        run = run_in_process(cfg, start_rad=ref, end_rad=ref + 4 * math.pi, step_rad=step, mesh=mesh,
                             initial=state, gas_pressure=gas_pressure)
        if not run.success:
            raise SolverInputError(f"warm-up cycle {cycle}: {run.message}")
        records = run.states
        new = run.final
        if state is not None:
            changes.append(float(np.max(np.abs(new.e - state.e))))
            if on_cycle is not None:
                on_cycle(cycle, changes[-1])
            if changes[-1] < sim.warmup_tol_m:
                state = new
                converged = True
                break
        elif on_cycle is not None:
            on_cycle(cycle, float("nan"))
        state = new
    if state is None:
        state = PistonDynamics(cfg, gas_pressure).initial(start)
    elif lead > 1e-9:
        n = max(1, math.ceil(lead / step - 1e-9))
        run = run_in_process(cfg, start_rad=ref, end_rad=start, step_rad=lead / n, mesh=mesh,
                             initial=state, gas_pressure=gas_pressure)
        if not run.success:
            raise SolverInputError(f"warm-up lead-in from {math.degrees(ref):.1f} deg: {run.message}")
        # its step 0 is the cycle's last state: the cycle's records moved to its time and angle
        t_end, th_end = records[-1]["time_s"], records[-1]["crank_angle_rad"]
        records = [dict(r, time_s=r["time_s"] - t_end, crank_angle_rad=r["crank_angle_rad"] - th_end + ref)
                   for r in records] + run.states[1:]
        state = run.final
    lead_in = ()
    count = len(_lead_in_angles(cfg, start, True))  # lead_in_steps, or more to keep its steady solve off a reversal
    if records and count > 0:
        last = records[-1]
        lead_in = tuple(
            PistonState(time_s=r["time_s"] - last["time_s"],
                        crank_angle_rad=start + (r["crank_angle_rad"] - last["crank_angle_rad"]),
                        x_dot_m_s=r["x_dot_m_s"], e_t_m=r["e_t_m"], e_b_m=r["e_b_m"], e_t_dot_m_s=r["e_t_dot_m_s"],
                        e_b_dot_m_s=r["e_b_dot_m_s"], gas_pressure_Pa=r["gas_pressure_Pa"])
            for r in records[-1 - count:-1])
    state = replace(state, step=0, time_s=0.0, theta_rad=start)
    cycles = cycle
    return WarmupResult(converged, cycles, tuple(changes), sim.warmup_tol_m, state, tuple(mesh),
                        sim.warmup_step_deg, lead_in)
