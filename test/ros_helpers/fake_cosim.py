"""TEST-ONLY stand-in for core.cosim's SideSolver (cheap spring-damper films, same API).

The real CoupledStepper is used; only the lubrication solve is replaced, so the node plumbing
can be tested while (or without) the Reynolds kernel.  Never used by the product.
"""
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from pistontribo_ros import layouts
from pistontribo_ros.core.cosim import CoupledStepper, lead_in_from_dict, state_from_record  # noqa: F401 (re-exported)
from pistontribo_ros.core.errors import SolveInterrupted
from pistontribo_ros.core.state import SIDES, PistonState, Reaction, SideReaction, side_sign

SLEEP = float(os.environ.get("FAKE_SOLVE_S", "0"))
# FAKE_STALL="side:step:seconds": that side sleeps once, at (step, iteration 0), to lose an exchange
_STALL = os.environ.get("FAKE_STALL", "")
# FAKE_MARK_DIR: each solve writes "<step> <iteration>" to <dir>/<side>.solved (a test can wait
# for the run to be under way instead of sleeping a fixed time, which a loaded machine outlasts)
_MARK = os.environ.get("FAKE_MARK_DIR", "")


@dataclass
class SideOutcome:
    step: int
    iteration: int
    record: dict
    reaction: object
    fields: dict
    grid: dict


class SideSolver:
    def __init__(self, cfg, side, mesh=None, should_stop=None):
        self.cfg, self.side, self.sign = cfg, side, side_sign(side)
        self.should_stop = should_stop
        self.nx, self.ny = mesh or (cfg.solver.mesh_nx, cfg.solver.mesh_ny)
        self.C = cfg.piston.radial_clearance_m
        self.grid = {"nx": self.nx, "ny": self.ny, "dx_m": 1e-3, "dy_m": 1e-3, "x0_m": 0.0, "y0_m": 0.0,
                     "rows": "axial", "cols": "circ", "fields": {"pressure": "Pa", "film": "m", "deflection": "m"}}
        self._last = None
        self.committed = None
        self.h_prev = None

    def solve(self, step, iteration, st: PistonState):
        if SLEEP:
            self._sleep(SLEEP)
        if _STALL and not getattr(self, "_stalled", False):
            side, n, secs = _STALL.split(":")
            if side == self.side and int(n) == step and iteration == 0:
                self._stalled = True
                print(f"fake stall: {side} side, step {n}, {secs} s", flush=True)
                self._sleep(float(secs))
        s, C = self.sign, self.C
        ht, hb = C - s * st.e_t_m, C - s * st.e_b_m
        k, c = 2e8, 2e4
        ft = -s * k * C * math.exp(-ht / C * 3) - c * st.e_t_dot_m_s * 0.5
        fb = -s * k * C * math.exp(-hb / C * 3) - c * st.e_b_dot_m_s * 0.5
        lever = 0.01
        r = SideReaction(self.side, force_z_N=ft + fb, moment_Nm=(ft - fb) * lever,
                         friction_N=1e-3 * st.x_dot_m_s, load_N=abs(ft + fb), skirt_load_N=abs(ft + fb),
                         min_film_m=min(ht, hb))
        x = np.linspace(0, 1, self.nx)[:, None]
        film = hb + (ht - hb) * x + 0 * np.zeros((1, self.ny))
        p = np.abs(ft + fb) * np.sin(np.pi * x) * np.ones((1, self.ny))
        rec = {k2: 0.0 for k2 in layouts.REACTION_FIELDS}
        rec.update(step=step, iteration=iteration, time_s=st.time_s, crank_angle_rad=st.crank_angle_rad,
                   side_sign=s, force_z_N=r.force_z_N, moment_Nm=r.moment_Nm, friction_N=r.friction_N,
                   load_N=r.load_N, skirt_load_N=r.skirt_load_N, min_film_m=r.min_film_m, converged=1.0,
                   iterations=1.0, residual=0.0, wall_time_s=SLEEP)
        out = SideOutcome(step, iteration, rec, r, {"pressure": p, "film": film, "deflection": 0 * film},
                          self.grid)
        self._last = (step, iteration, out)
        if _MARK:
            with open(os.path.join(_MARK, f"{self.side}.solved"), "w", encoding="utf-8") as fh:
                fh.write(f"{step} {iteration}\n")
        return out

    def _sleep(self, secs):
        """A long 'solve' that polls should_stop like the real one (between Newton iterations)."""
        t_end = time.monotonic() + secs
        while time.monotonic() < t_end:
            if self.should_stop is not None and self.should_stop():
                raise SolveInterrupted(f"{self.side} side: solve stopped on request")
            time.sleep(min(0.05, max(t_end - time.monotonic(), 0.0)))

    def commit(self, step, state=None, lead_in=()):
        self.lead_in_outcomes = [self.solve(0, k - len(lead_in), st) for k, st in enumerate(lead_in)]
        if lead_in or self._last is None or self._last[0] != step:
            self.solve(step, 0, state)
        self.committed = self._last[2]
        return self.committed


def run_in_process(cfg, **kw):
    stepper = CoupledStepper(cfg, kw.get("gas_pressure"))
    sides = {s: SideSolver(cfg, s) for s in SIDES}
    init = stepper.initial_state()
    for s in SIDES:
        sides[s].commit(0, init)
    status = "converged"
    while not stepper.done:
        n, k, st = stepper.trial()
        outs = [sides[s].solve(n, k, st) for s in SIDES]
        status = stepper.update(Reaction.from_sides([o.reaction for o in outs]))
        if status != "iterate":
            for s in SIDES:
                sides[s].commit(n)
        if status == "failed":
            break
    return stepper.records
