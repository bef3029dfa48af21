"""Speed bench of the lubrication kernel (pistontribo_ros.core.reynolds), one thrust side.

Film: a piston-skirt-like conformal contact built here (independent of core/contact.py):
33 mm axial x half circumference of a 47.5 mm radius, 57.5 um radial clearance, barrel
profile R_x = 1000 m centred on the skirt, eccentricity towards the liner, mean entraining
velocity -0.95 m/s (piston sliding down at 1.9 m/s after TDC).  The eccentric offset is
solved once per mesh (floating region over the whole film) for the maximum-combustion side
load of 6 kN; then the timed solves are "next time step" problems: the film is perturbed
by +-20 nm of eccentricity and solved from the previous pressure (warm start), taking the
previous solve's two-level preconditioner through one ``CoarseElasticCache`` (its hint and
factorised coarse system) as the co-simulation's side solver does (core/contact.py).

Cases: rigid iso-viscous; elastic (E' of Al/Al, 80.8 GPa) piezo-viscous + compressible
(Roelands Z = 0.6, Dowson-Higginson).  The elastic case keeps the film position of the rigid 6 kN solution (its
deflection opens the gap, so it carries less: the load column says how much).  Naive
reference, same discretisation and the same
semismooth-Newton cavitation rule: scipy.sparse.linalg.spsolve of the Newton system every
iteration (elastic: full Newton with the dense direct-summation influence matrix in the
Jacobian, numpy.linalg.solve) and the deflection by direct summation, run where it fits.

Usage: python bench/solver.py [--quick] [--repeats N] [--mesh NXxNY ...] [--tol T] [--residual-tol R]
                              [--kind rigid|elastic] [--no-naive]

``--tol`` / ``--residual-tol`` are the solver's eq. 24 pressure-change and residual criteria
(default 1e-5 for both, the solver's default; the shipped config runs at 1e-3 / 1e-2).
Columns: wall and CPU ms (median), Newton iterations, linear iterations (multigrid V-cycles
when rigid, GMRES iterations when elastic), success, load, minimum film, peak pressure,
traced peak memory of one solve (plus the coarse factor the cache carries into it and the solver's
workspace kept from solve to solve), naive reference ms, speed ratio, relative load difference.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import sys
import time
import tracemalloc

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from pistontribo_ros.core.config import ElasticParams  # noqa: E402
from pistontribo_ros.core.elastic import ElasticInfluence, deflection_direct, patch_kernel  # noqa: E402
from pistontribo_ros.core.lubricant import Lubricant  # noqa: E402
from pistontribo_ros.core import reynolds as _reynolds  # noqa: E402
from pistontribo_ros.core.reynolds import FloatingRegion, solve_reynolds  # noqa: E402

# (getattr: bench/ab.py runs this script against revisions without the cache, or without the hint too)
_Cache = getattr(_reynolds, "CoarseElasticCache", None)
_workspace_nbytes = getattr(_reynolds, "_workspace_nbytes", lambda: 0)  # (0 for revisions before it: bench/ab.py)

MESHES = [(225, 23), (450, 45), (900, 90), (1800, 180)]
LX, RP, C, RX, U = 0.033, 0.0475, 57.5e-6, 1000.0, -0.95
LOAD_N = 6000.0
NAIVE_MAX_NODES = {"rigid": 90_000, "elastic": 12_000}


def grid(nx, ny):
    x = np.linspace(0.0, LX, nx)
    y = np.linspace(-0.5 * math.pi * RP, 0.5 * math.pi * RP, ny)
    return x, y, x[1] - x[0], y[1] - y[0]


def film(nx, ny, min_film_m):
    """Piston pushed against the liner (eccentricity ~ clearance): h = h_min + C (1 - cos phi)
    + barrel drop, phi = y / r from the thrust axis."""
    x, y, _, _ = grid(nx, ny)
    return (min_film_m + C * (1.0 - np.cos(y / RP))[None, :]
            + (x[:, None] - 0.5 * LX) ** 2 / (2 * RX))


# ----------------------------------------------------------------------------- naive reference

def _faces(A):
    ax = 2 * A[1:, :] * A[:-1, :] / (A[1:, :] + A[:-1, :])
    ay = 2 * A[:, 1:] * A[:, :-1] / (A[:, 1:] + A[:, :-1])
    return ax, ay


def _upwind(nx, u, dx):
    """Sparse 1-D second-order upwind d/dx (first order at the first interior node)."""
    rows, cols, vals = [], [], []
    for i in range(1, nx - 1):
        if u >= 0:
            st = [(i, 1.5), (i - 1, -2.0), (i - 2, 0.5)] if i >= 2 else [(i, 1.0), (i - 1, -1.0)]
        else:
            st = [(i, -1.5), (i + 1, 2.0), (i + 2, -0.5)] if i <= nx - 3 else [(i + 1, 1.0), (i, -1.0)]
        for m, w in st:
            rows.append(i)
            cols.append(m)
            vals.append(w / dx)
    return sp.csr_matrix((vals, (rows, cols)), shape=(nx, nx))


def naive_solve(h_r, dx, dy, u, lub, Ep=None, p0=None, tol=1e-5, max_iter=200, omega=1.0):
    nx, ny = h_r.shape
    n = nx * ny
    idx = np.arange(n).reshape(nx, ny)
    interior = np.zeros((nx, ny), bool)
    interior[1:-1, 1:-1] = True
    Dx = sp.kron(_upwind(nx, u, dx), sp.identity(ny), format="csr")
    p = np.zeros((nx, ny)) if p0 is None else p0.copy()
    pchange = math.inf
    Kmat = None
    for it in range(max_iter + 1):
        w = deflection_direct(p, dx, dy, Ep) if Ep else 0.0
        h = h_r + w
        rho, eta, drho = lub.density(p), lub.viscosity(p), lub.ddensity_dp(p)
        ax, ay = _faces(rho * h ** 3 / (12 * eta))
        # Poiseuille operator (sparse, frozen conductances)
        r_, c_, v_ = [], [], []
        I = idx[1:-1, 1:-1].ravel()
        for (di, dj, cond, s2) in ((1, 0, ax[1:, 1:-1], dx * dx), (-1, 0, ax[:-1, 1:-1], dx * dx),
                                   (0, 1, ay[1:-1, 1:], dy * dy), (0, -1, ay[1:-1, :-1], dy * dy)):
            cval = cond.ravel() / s2
            r_ += [I, I]
            c_ += [I, idx[1 + di:nx - 1 + di, 1 + dj:ny - 1 + dj].ravel()]
            v_ += [cval, -cval]
        P = sp.csr_matrix((np.concatenate(v_), (np.concatenate(r_), np.concatenate(c_))), shape=(n, n))
        g = (rho * h).ravel()
        F = P @ p.ravel() + u * (Dx @ g)
        F[~interior.ravel()] = 0.0
        J = (P + u * Dx @ sp.diags((drho * h).ravel())).tocsr()
        d = J.diagonal().copy()
        d[d == 0] = 1.0
        pv = p.ravel()
        if it > 0 and pchange <= tol:
            return p, it
        fixed = (~interior.ravel()) | (pv < F / d)
        free = ~fixed
        dp = np.where(fixed & interior.ravel(), -pv, 0.0)
        rhs = -F - J @ dp
        Jff = J[free][:, free]
        if Ep:
            # full Newton: dense elastic Jacobian u Dx diag(rho) K (direct-summation kernel)
            if Kmat is None:
                ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
                ii, jj = ii.ravel(), jj.ravel()
                Kmat = patch_kernel((ii[:, None] - ii[None, :]) * dx, (jj[:, None] - jj[None, :]) * dy,
                                    dx, dy, Ep)
            Je = (u * (Dx @ sp.diags(rho.ravel()))).toarray() @ Kmat
            dp[free] = np.linalg.solve(Jff.toarray() + Je[np.ix_(free, free)], rhs[free])
        else:
            dp[free] = spla.spsolve(Jff.tocsc(), rhs[free])
        pn = np.maximum(pv + omega * dp, 0.0)
        pn[~interior.ravel()] = 0.0
        pchange = float(np.abs(pn - pv).max()) / max(float(pn.max()), 1.0)
        p = pn.reshape(nx, ny)
    return p, -1


# ----------------------------------------------------------------------------- bench

def timed(fn, repeats):
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus), out


def bench_case(nx, ny, kind, repeats, lub_iso, lub_ehl, Ep, tol=1e-5, residual_tol=None, naive=True):
    x, y, dx, dy = grid(nx, ny)
    lub = lub_iso if kind == "rigid" else lub_ehl
    el = None if kind == "rigid" else ElasticInfluence(nx, ny, dx, dy, Ep)
    # set-up (untimed): minimum film of the rigid iso-viscous film carrying the 6 kN side load
    h0 = film(nx, ny, 0.0)
    mask = np.ones((nx, ny), bool)  # the offset moves the whole film, edge nodes included
    setup = solve_reynolds(h0, dx, dy, U, lub_iso, max_iter=300,
                           floating=[FloatingRegion(mask, LOAD_N, 10e-6)])
    if not setup.success:
        print(f"  set-up failed: {setup.message}")
    hbase = h0 + setup.offsets_m[0]
    p_prev = setup.p_Pa
    if kind != "rigid":
        # same film position, elastic piezo-viscous: deflection opens the gap, the load drops
        first = solve_reynolds(hbase, dx, dy, U, lub, elastic=el, p_init_Pa=p_prev, max_iter=300)
        if not first.success:
            print(f"  elastic set-up failed: {first.message}")
        p_prev = first.p_Pa
        del first  # (the set-up's result holds nothing the timed solves need)
    sgn = [1.0]
    last = [None]
    cache = None if _Cache is None else _Cache()

    def step():
        sgn[0] = -sgn[0]
        h = hbase + sgn[0] * 20e-9 * np.cos(y / RP)[None, :]
        hint = cache
        if cache is None:
            hint = None if last[0] is None else getattr(last[0], "next_coarse_elastic", None)
        last[0] = solve_reynolds(h, dx, dy, U, lub, elastic=el, p_init_Pa=p_prev, tol=tol, residual_tol=residual_tol,
                                 coarse_elastic=hint)
        return last[0]

    step()  # JIT / caches warm
    wall, cpu, res = timed(step, repeats)
    tracemalloc.start()
    step()
    # (plus what the cache carries from solve to solve: the coarse factor is allocated by an
    # earlier solve, outside the traced one)
    # (and what the solver's per-thread workspace keeps from solve to solve: the multigrid's
    # levels and the GMRES stacks, allocated by an earlier solve too)
    peak = tracemalloc.get_traced_memory()[1] + (0 if cache is None else cache.nbytes) + _workspace_nbytes()
    tracemalloc.stop()
    out = dict(wall=wall, cpu=cpu, nit=res.nit, lin=res.nit_linear, ok=res.success, load=res.load_N, peak=peak,
               hmin=res.min_film_m, pmax=float(res.p_Pa.max()))
    if naive and nx * ny <= NAIVE_MAX_NODES[kind]:
        h = hbase + 20e-9 * np.cos(y / RP)[None, :]
        t = time.perf_counter()
        pn, nit_n = naive_solve(h, dx, dy, U, lub, Ep if kind != "rigid" else None, p0=p_prev, tol=tol)
        out["naive"] = time.perf_counter() - t
        out["naive_nit"] = nit_n
        ref = solve_reynolds(h, dx, dy, U, lub, elastic=el, p_init_Pa=p_prev, tol=1e-7)
        out["naive_dload"] = abs(float(np.sum(pn)) - float(np.sum(ref.p_Pa))) / float(np.sum(ref.p_Pa))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the two smallest meshes")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--mesh", action="append", help="NXxNY (repeatable; default: the four bench meshes)")
    ap.add_argument("--kind", action="append", choices=("rigid", "elastic"), help="repeatable; default both")
    ap.add_argument("--tol", type=float, default=1e-5, help="eq. 24 pressure-change criterion")
    ap.add_argument("--residual-tol", type=float, default=None, help="residual criterion (default: --tol)")
    ap.add_argument("--no-naive", action="store_true", help="skip the naive reference (bench/ab.py)")
    args = ap.parse_args(argv)
    meshes = MESHES[:2] if args.quick else MESHES
    if args.mesh:
        try:
            meshes = [tuple(int(v) for v in m.lower().split("x")) for m in args.mesh]
        except ValueError:
            ap.error(f"--mesh: expected NXxNY, got {args.mesh}")
    lub_iso = Lubricant(9.9e-3, 792.8, 0.6, piezoviscous=False, compressible=False)
    lub_ehl = Lubricant(9.9e-3, 792.8, 0.6, piezoviscous=True, compressible=True)
    Ep = ElasticParams().reduced_modulus_Pa
    # the allocator as the lubrication node sets it for its solves (core.alloc; absent in
    # revisions before it, which bench/ab.py may run)
    try:
        from pistontribo_ros.core.alloc import keep_freed_arrays
    except ImportError:
        kept = "not set (no core.alloc)"
    else:
        kept = "freed arrays kept (core.alloc)" if keep_freed_arrays() else "glibc defaults (mallopt refused)"
    print(f"# pistontribo_ros lubrication bench, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f} at start; median of {args.repeats} warm-started solves; tol {args.tol:g}, "
          f"residual_tol {args.tol if args.residual_tol is None else args.residual_tol:g}; allocator: {kept}")
    rows = {}
    for kind in (args.kind or ("rigid", "elastic")):
        print(f"\n## {kind} ({'iso-viscous' if kind == 'rigid' else 'piezo-viscous + compressible, E=%.3g Pa' % Ep})")
        print(f"{'mesh':>10} {'nodes':>7} {'wall ms':>9} {'cpu ms':>9} {'nit':>4} {'lin':>4} {'ok':>3} "
              f"{'load N':>8} {'hmin um':>8} {'pmax MPa':>9} {'peak MB':>8} {'naive ms':>9} {'ratio':>7} {'dload':>8}")
        for nx, ny in meshes:
            r = bench_case(nx, ny, kind, args.repeats, lub_iso, lub_ehl, Ep, args.tol, args.residual_tol,
                           naive=not args.no_naive)
            rows[(kind, nx * ny)] = r
            nv = r.get("naive")
            print(f"{nx:>5}x{ny:<4} {nx * ny:>7} {1e3 * r['wall']:>9.1f} {1e3 * r['cpu']:>9.1f} {r['nit']:>4} {r['lin']:>4} "
                  f"{'y' if r['ok'] else 'N':>3} {r['load']:>8.1f} {1e6 * r['hmin']:>8.3f} {1e-6 * r['pmax']:>9.3f} "
                  f"{r['peak'] / 2**20:>8.1f} "
                  + (f"{1e3 * nv:>9.1f} {nv / r['wall']:>7.1f} {r['naive_dload']:>8.1e}" if nv else f"{'-':>9} {'-':>7} {'-':>8}"),
                  flush=True)
        ns = np.array([n for (k, n) in rows if k == kind], float)
        ts = np.array([rows[(kind, int(n))]["wall"] for n in ns])
        if len(ns) >= 2:
            slope = np.polyfit(np.log(ns), np.log(ts), 1)[0]
            print(f"fitted cost exponent (wall time ~ nodes^k): k = {slope:.2f}")
    print(f"\nprocess max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB; "
          f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
