"""Speed bench of one thrust side of the co-simulation: skirt + ring pack with the floating rings.

bench/solver.py times the skirt-like film alone; at the paper's mesh the co-simulation's time
goes to the whole side (skirt, oil-control ring, compression ring, lands) with the two ring
offsets solved in the bordered Newton system, each ring costing one more linear solve per
Newton iteration.  This script runs the side solver of the co-simulation
(pistontribo_ros.core.cosim.SideSolver) on the shipped config:

* step 0 from the warm-up state at the window start, after the warm-up's lead-in states (a row
  each), as ``pistontribo run`` does (the warm-up runs first, in-process, on its coarse mesh)
  or, with ``--cold``, steady from the still, centred piston of the window start without warm-up;
* then ``--trials`` trial solves of step 1 (the first Newton-Raphson trial states of the
  dynamics, each warm-started from the last solve).

For each solve it prints the wall time, Newton iterations, linear iterations (GMRES iterations
when elastic, multigrid V-cycles when rigid), the ring loads, the minimum film, and the wall
time of the linear solves split into the Newton system and the rings' share (measured by
wrapping the solver's private linear solvers).  Elastic: one bordered GMRES per Newton
iteration solves the pressure with the ring offsets; the rings' share is the set-up of its
border (one fine x-line sweep per ring).  Rigid: the rings' share is the Schur complement's multigrid
solves, one per ring after each Newton system (the split relies on that call order and prints
'-' otherwise).

Usage: python bench/ringpack.py [--mesh NXxNY] [--side major|minor] [--start-deg D]
                                [--step-deg D] [--trials N] [--cold] [--config PATH]
Figures measured with it are in the README (status) and the closing notes of issue 3.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import pistontribo_ros.core.contact as contact  # noqa: E402
import pistontribo_ros.core.reynolds as reynolds  # noqa: E402
from pistontribo_ros.core.alloc import keep_freed_arrays  # noqa: E402
from pistontribo_ros.core.config import load_config  # noqa: E402
from pistontribo_ros.core.cosim import CoupledStepper, SideSolver, warm_up  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class _Probe:
    """Times the solver's linear solves (GMRES when elastic, multigrid when rigid) per call, and
    the set-up of the elastic solves' ring border (``border``, summed)."""

    def __init__(self):
        self.calls = []
        self.border = 0.0
        self._orig = (reynolds._fgmres, reynolds._Multigrid.solve, reynolds._Border.__init__)
        fg, mgs, binit = self._orig
        probe = self

        def border_init(self_, *a, **k):
            t = time.perf_counter()
            binit(self_, *a, **k)
            probe.border += time.perf_counter() - t

        def fgmres(*a, **k):
            t = time.perf_counter()
            out = fg(*a, **k)
            probe.calls.append(time.perf_counter() - t)
            return out

        def mg_solve(self_, *a, **k):
            t = time.perf_counter()
            out = mgs(self_, *a, **k)
            probe.calls.append(time.perf_counter() - t)
            return out

        reynolds._fgmres = fgmres
        reynolds._Multigrid.solve = mg_solve
        reynolds._Border.__init__ = border_init

    def close(self):
        reynolds._fgmres, reynolds._Multigrid.solve, reynolds._Border.__init__ = self._orig


def rows(cfg, mesh, side, start_rad, step_rad, trials, cold):
    """Yield one dict per solve (step 0, then the trials of step 1)."""
    probe = None
    orig = contact.solve_reynolds
    out = []

    def timed(*a, **k):
        probe.calls.clear()
        probe.border = 0.0
        t = time.perf_counter()
        res = orig(*a, **k)
        wall = time.perf_counter() - t
        nreg = len(k.get("floating", ()))
        per = 1 + nreg
        split = None
        if probe.border > 0.0:  # elastic: one bordered system per iteration
            split = (sum(probe.calls), probe.border)
        elif len(probe.calls) == per * res.nit:
            newton = sum(probe.calls[0::per])
            split = (newton, sum(probe.calls) - newton)
        out.append(dict(wall=wall, nit=res.nit, lin=res.nit_linear, ok=res.success, loads=res.region_loads_N,
                        hmin=res.min_film_m, split=split))
        return res

    try:
        initial, lead_in = None, ()
        if not cold:
            t = time.perf_counter()
            wu = warm_up(cfg, start_rad=start_rad)
            yield {"warmup": time.perf_counter() - t, "cycles": wu.cycles}
            initial, lead_in = wu.state, wu.lead_in
        # after the warm-up: its own solves are not rows
        probe = _Probe()
        contact.solve_reynolds = timed
        st = CoupledStepper(cfg, start_rad=start_rad, end_rad=start_rad + 2 * step_rad, step_rad=step_rad,
                            initial=initial)
        sol = SideSolver(cfg, side, mesh)
        sol.commit(0, st.initial_state(), lead_in=lead_in)  # the product's step 0: after the warm-up's lead-in
        for lst in lead_in:
            yield dict(out.pop(0), label=f"lead-in {math.degrees(lst.crank_angle_rad):.1f}")
        yield dict(out.pop(), label="step 0")
        for k in range(trials):
            _, _, state = st.trial()
            sol.solve(1, k, state)
            yield dict(out.pop(), label=f"step 1 trial {k}")
    finally:
        contact.solve_reynolds = orig
        if probe is not None:
            probe.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="900x90", help="NXxNY per side (paper: 1800x180)")
    ap.add_argument("--side", default="major", choices=("major", "minor"))
    ap.add_argument("--start-deg", type=float, default=-3.0, help="window start, crank deg")
    ap.add_argument("--step-deg", type=float, default=2.0)
    ap.add_argument("--trials", type=int, default=2, help="trial solves of step 1")
    ap.add_argument("--cold", action="store_true", help="step 0 from the still piston, no warm-up")
    ap.add_argument("--config", default=os.path.join(ROOT, "config", "f1_v10.yaml"))
    args = ap.parse_args(argv)
    try:
        mesh = tuple(int(v) for v in args.mesh.lower().split("x"))
        if len(mesh) != 2:
            raise ValueError
    except ValueError:
        ap.error(f"--mesh: expected NXxNY, got {args.mesh}")
    if args.trials < 0:
        ap.error("--trials: must be >= 0")
    cfg = load_config(args.config)
    keep_freed_arrays()  # (as the lubrication node's process)
    print(f"# pistontribo_ros ring-pack bench: {args.side} side, mesh {mesh[0]}x{mesh[1]}, start "
          f"{args.start_deg:g} deg, step {args.step_deg:g} deg, {'cold' if args.cold else 'from the warm-up state'}; "
          f"{os.cpu_count()} cores, NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}, "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    print(f"{'solve':>16} {'wall s':>8} {'nit':>4} {'lin':>5} {'ok':>3} {'newton s':>9} {'rings s':>8} "
          f"{'oil ring N':>10} {'comp ring N':>11} {'hmin um':>8}", flush=True)
    for r in rows(cfg, mesh, args.side, math.radians(args.start_deg), math.radians(args.step_deg), args.trials,
                  args.cold):
        if "warmup" in r:
            print(f"# warm-up: {r['cycles']} cycles in {r['warmup']:.1f} s", flush=True)
            continue
        sp = r["split"]
        loads = tuple(r["loads"]) + (math.nan, math.nan)
        print(f"{r['label']:>16} {r['wall']:>8.2f} {r['nit']:>4} {r['lin']:>5} {'y' if r['ok'] else 'N':>3} "
              + (f"{sp[0]:>9.2f} {sp[1]:>8.2f}" if sp else f"{'-':>9} {'-':>8}")
              + f" {loads[0]:>10.2f} {loads[1]:>11.2f} {1e6 * r['hmin']:>8.3f}", flush=True)


if __name__ == "__main__":
    main()
