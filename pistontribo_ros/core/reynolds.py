"""Transient Reynolds solver (seed paper eq. 14) with Reynolds cavitation, elastic deflection,
piezoviscous/compressible lubricant and floating (load-balanced) film regions.

Public API
----------
``solve_reynolds(h_rigid_m, dx_m, dy_m, u_m_s, lubricant, *, h_prev_m=None, rho_prev=None,
dt_s=None, elastic=None, p_init_Pa=None, floating=(), tol=1e-5, max_iter=100, ein_radius=2,
ambient_Pa=0.0, cavitation_Pa=None, mg_cycles=None, ein_far=None, residual_tol=None,
ambient_mask=None, callback=None, coarse_elastic=None)
-> ReynoldsResult``

* ``h_rigid_m`` (nx, ny) rigid film (m) on a node grid: x = axial (index i, spacing ``dx_m``),
  y = circumferential (index j, ``dy_m``).  The full film is
  ``h = h_rigid + sum_k offset_k * mask_k + w(p)`` with the deflection ``w`` of ``elastic``.
* ``u_m_s``: entraining (mean) velocity along +x, (u_liner + u_piston)/2 = x_dot/2; v = 0.
* ``h_prev_m``, ``dt_s``: film of the previous time step (full film, incl. its deflection)
  and the step; give both or neither (steady).  The squeeze term is
  ``(rho h - rho_prev h_prev) / dt``; ``rho_prev`` (kg/m^3, array) defaults to the current
  density, i.e. only the film change squeezes.
* ``elastic``: an :class:`~pistontribo_ros.core.elastic.ElasticInfluence` for the same grid,
  or ``None`` for rigid surfaces (handled as zero influence: same code path).
* ``floating``: sequence of :class:`FloatingRegion` ``(mask, target_load_N,
  offset_init_m=0.0)``.  Each region's film receives an extra uniform offset c_k (m, positive
  opens the gap) solved together with the pressure so that ``sum_{mask} p dA = target_load_N``
  (how a ring floats in its groove).  Masks must not overlap.
* Boundary: ``p = ambient_Pa`` on all four edges and on the nodes of ``ambient_mask``
  (optional bool (nx, ny): vented regions such as ring lands and grooves); cavitation pressure
  ``cavitation_Pa`` (default ``ambient_Pa``).
* Convergence: ``tol`` bounds the eq. 24 relative pressure change of the last Newton step
  (max-norm, relative to max(p - p_cav)); ``residual_tol`` (default: ``tol``) bounds the
  scaled complementarity residual and the relative load error of every floating region.  ``max_iter`` caps the Newton iterations;
  hitting it returns ``success=False`` with a message (never silently).
* ``callback``: optional ``callback(nit, residual, pressure_change) -> bool``, called after
  each Newton iteration's residual evaluation; a true return stops the solve at once with
  ``success=False, interrupted=True`` (how a node stops a long solve on shutdown).
* ``coarse_elastic``: the two-level GMRES preconditioner of elastic solves (a dense coarse
  system of the far-field deflection, see ``_CoarseElastic``): ``None`` (default) switches it on
  for the rest of a solve inside the first GMRES solve that reaches 6 iterations; ``True`` /
  ``False`` force it on / off.  A warm-started series of solves passes one
  :class:`CoarseElasticCache` to every solve (as the co-simulation does): each solve then takes
  the mode the last one hinted (``next_coarse_elastic``) and starts from its factorised coarse
  system while that fits.  Rigid solves ignore it.

Returns one frozen :class:`ReynoldsResult` (fields: success, interrupted, message, nit, p_Pa, h_m,
deflection_m, rho, eta, offsets_m, load_N, region_loads_N, residual, pressure_change,
min_film_m, cavitated_fraction, dx_m, dy_m, u_m_s, nit_linear, history, coarse_elastic_used,
coarse_elastic_reused; property next_coarse_elastic).  ``shear_stress_liner(result,
sliding_speed_m_s, dx_m)`` gives the liner shear stress field and ``friction_force_liner``
its integral.

Discretisation
--------------
Finite volumes on the nodes: face conductances ``rho h^3 / (12 eta)`` by the *harmonic* mean
of the two node values (series conductance, exact for a step between the nodes), Poiseuille
flux differences; the Couette term ``u d(rho h)/dx`` by the *second-order upwind* difference
(3 g_i - 4 g_{i-1} + g_{i-2}) / (2 dx) (first-order at the first interior node), which is
second-order accurate (slider test: observed order ~2) and, unlike the central difference,
has no odd-even decoupling in the Couette-dominated EHL zone; squeeze by backward Euler.
The residual is ``F = -d/dx(A dp/dx) - d/dy(A dp/dy) + u d(rho h)/dx + d(rho h)/dt``.

Cavitation (Reynolds condition) is the complementarity problem
``p - p_cav >= 0, F(p) >= 0, (p - p_cav) F(p) = 0``, solved by a semismooth (active-set)
Newton method on ``min(p - p_cav, F/J_ii) = 0`` (Hintermueller, Ito & Kunisch 2002): nodes
with ``p - p_cav < F/J_ii`` are set to p_cav, the Newton system is solved on the others.

With a tridiagonal line Jacobian (rigid, incompressible: b = 1) each Newton iteration starts
with a projected x-line sweep (zebra order): every line solves its linearised complementarity
problem with the neighbour lines held, by the Brennan-Schwartz projected Thomas algorithm
(elimination from the upstream end, back-substitution with p = max(p, p_cav) from the
downstream end; exact for a line whose pressurised part lies upstream of its cavitated part).
The pointwise active-set rule alone moves a Reynolds boundary one node per iteration - a
nearly parallel, diverging skirt film has a pressure tail hundreds of nodes long (a warm
1800x180 bench solve freed 2,400-3,300 nodes per iteration for 5 iterations and needed 169 to
converge to 1e-10; with the sweep 9) - while the grid anisotropy (dx << dy) makes each
x-line nearly independent.  The sweep's change is part of the Newton step; the multigrid
then corrects the y-smooth error on the new active set.  With a banded line Jacobian (elastic
or compressible) the same sweep, on the Poiseuille lines alone, only predicts the free set:
the cavitated nodes it pressurises are freed for the Newton step (a cold 225x23 skirt solve to
1e-9: 44 -> 7 Newton iterations compressible, 47 -> 9 elastic); after 5 iterations the
mirrored sweep (elimination from the downstream end) frees too, for pressure re-forming
downstream of a cavitated zone (a ring face's far edge).  There, too, a free node's pressure
falls by at most ``_STEP_THETA`` (0.9) of its excess over p_cav in one step and closes
through the next iteration's active-set rule (a ring's starved inlet, closed on single lines
by the projected step and re-opened by the next iterations, cost a paper-mesh ring-pack
solve ~5 Newton iterations).

Newton system: effective-influence Newton-Raphson (EIN; Jalali-Vahid et al. 1998, seed eq.
23-24).  The Jacobian holds the frozen Poiseuille operator, the derivative of the Couette and
squeeze terms with respect to density and - for elastic surfaces - the near-field influence of
pressure on deflection within ``ein_radius`` nodes along the x-line; the far-field deflection
(and the y-neighbour influence, weaker by the grid anisotropy) converges through the outer
iteration, where w is re-evaluated by FFT.  The Newton system with the full influence is solved
by GMRES preconditioned with the EIN multigrid; its operator (``_NewtonOperator``) adds to the
EIN band the far-field deflection and the change of the Poiseuille conductances with the film
(the whole deflection, d(h^3)/dp) and the density - without that term a thin, loaded ring film
converged only linearly - but not with the viscosity (that derivative makes Newton diverge in
a hard piezoviscous contact).  ``ein_far`` (default ``None``, adaptive) is the
weight of the rest of the pressurised window's self-deflection lumped on the diagonal: the
adaptive default starts with the near field alone - in a conformal, soft (piston skirt / ring)
contact the far-field deflection is a global coupling that a lumped diagonal misrepresents
(GMRES stagnated at a residual ratio ~0.45 in 20 iterations with weight 0.5, and converges to
1e-3 in ~15 without it) - and swaps the weight (0 <-> 0.5) after a GMRES solve that ends above a
relative residual of 0.1, unless the other weight did worse when last tried (hard, piezoviscous
EHL: the near-field-only preconditioner stagnates at the pressure spike; at 1800x180 the
conformal case ends its first solve at ~0.03, which a swap at 10x the tolerance mistook for
stagnation: 9 Newton iterations instead of 4).  After 20 Newton iterations the adaptive mode
keeps the lumped weight for the rest of the solve (a cold, steady start at 900x90 cycled at a
pressure change ~0.04 for 100 iterations with the near field alone, and converged in 31 with
the lumped weight).  GMRES stops at a relative residual of 3e-2 or after 20 iterations.
Once a GMRES solve reaches 6 iterations the preconditioner becomes two-level for the rest
of the solve, from that GMRES iteration on (``_CoarseElastic``): a dense coarse system of
~42 n^(1/3) hats (every x-line up to 100 lines, every second one beyond) carries the
far-field deflection that the x-band of EIN misses - pressure shapes smooth along x over a
few lines, whose deflection reaches the own and the neighbour lines alike.  Its LU is kept
for the rest of the solve and rebuilt after a GMRES solve that again took 6 iterations once
the free set has moved by more than 1 % of the nodes since the build (``bench/solver.py``
elastic 1800x180: 73 -> 37 GMRES iterations, 8.5 -> 6.8 s; a 2821-hat LU costs 0.55 s there).
Its fine part is a symmetric pair of zebra x-line sweeps of J_EIN, not the V-cycle below: the
error the line solves leave is smooth along x and y, which the coarse hats carry.
The EIN linear system is solved by a multigrid with
semi-coarsening in y (coarse line J = fine line 2J, linear interpolation, Galerkin coarse
operators, fixed nodes excluded from interpolation) and zebra x-line Gauss-Seidel smoothing
with banded LU (partial pivoting) per line - the exact solver of the strong axial coupling of
the piston grid (dx << dy).  Floating offsets enter a bordered Newton system: with rigid
surfaces by its Schur complement (one extra multigrid solve per region); elastic, as extra
unknowns of the one GMRES solve (``_Border``: block-LU preconditioner with the V-cycle, one
fine x-line sweep per region to set it up) - a Schur complement there costs one GMRES solve per
region (a 450x45 ring-pack side solve spent 2/3 of its linear-solve time on them).  A solve
that has not converged after
40 Newton iterations, with a load error above ``residual_tol`` in one of the last 8, switches
the offsets to an outer iteration: they are held while the
pressure converges, then moved by a Broyden step on the region loads (started from the last
Schur matrix; scaling steps that double while the load error keeps its sign where the
sensitivity points the wrong way).  A lightly loaded compression ring's load can have a
local minimum above its target, which the bordered Newton circles until the iteration cap
(the first solve of the default run did); these outer iterations count towards ``max_iter``.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import types
import weakref
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numba import njit, prange
from scipy.linalg import lu_factor, lu_solve

from .elastic import ElasticInfluence
from .errors import SolverInputError
from .lubricant import Lubricant

# ----------------------------------------------------------------- BLAS threads during a solve
# The solve's BLAS calls (GMRES dot products and Gram-Schmidt on node vectors, the coarse
# system's LU solves) are short and sit between numba's parallel kernels: OpenBLAS's own threads,
# still spinning after a call, took the cores from numba's (2 cores, the threading layer omp).
# With BLAS at one thread, bench/solver.py's cold 450x45 elastic solve takes 5.8-5.9 s instead of
# 6.2-6.4 s, and 4.3-4.6 s with the parallel kernels from 4000 nodes (_PAR_MIN_NODES); its warm
# 1800x180 solves 4.5-4.8 s instead of 5.5 s with both.
# The dense LU of the coarse elastic system keeps every thread (3000 unknowns: 0.73-0.85 s on 2
# threads, 1.2 s on 1).  Process-wide (OpenBLAS has one thread count), so nested and concurrent
# solves share one limit, set by the first to enter and restored by the last to leave.
_BLAS = {"ctl": None, "depth": 0, "limiter": None, "threads": None}
_BLAS_LOCK = threading.Lock()


def _blas_controller():
    """threadpoolctl's controller of the loaded BLAS libraries (None without threadpoolctl: the
    solves then run with the libraries' own thread counts, only slower)."""
    if _BLAS["ctl"] is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover - a dependency (setup.py); speed only
            _BLAS["ctl"] = False
        else:
            ctl = ThreadpoolController()
            _BLAS["ctl"] = ctl
            _BLAS["threads"] = max([i["num_threads"] for i in ctl.info() if i["user_api"] == "blas"], default=1)
    return _BLAS["ctl"] or None


def _one_blas_thread(fn):
    """Decorator: BLAS at one thread while ``fn`` runs (see above)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _BLAS_LOCK:
            ctl = _blas_controller()
            if ctl is not None and _BLAS["depth"] == 0:
                _BLAS["limiter"] = ctl.limit(limits=1, user_api="blas")
            _BLAS["depth"] += 1
        try:
            return fn(*args, **kwargs)
        finally:
            with _BLAS_LOCK:
                _BLAS["depth"] -= 1
                if _BLAS["depth"] == 0 and _BLAS["limiter"] is not None:
                    _BLAS["limiter"].restore_original_limits()
                    _BLAS["limiter"] = None
    return wrapper


def _all_blas_threads():
    """Context: the BLAS thread count the process started with (inside a solve's limit)."""
    ctl = _blas_controller()
    if ctl is None or _BLAS["threads"] is None:
        return contextlib.nullcontext()
    return ctl.limit(limits=_BLAS["threads"], user_api="blas")


_EIN_FAR = 0.5  # weight of the lumped far field once the near-field-only EIN stagnates
_EIN_NEWTON_STALL = 20  # Newton iterations after which the adaptive EIN settles on _EIN_FAR
_GM_RTOL = 3e-2  # relative residual of the elastic GMRES solves (see solve_reynolds)
# ... reached in no fewer GMRES iterations than this: one iteration is only a scaled
# preconditioned residual, which can meet the residual test while it misses the smooth part of
# the step (the bench's warm 1800x180 solve: its second Newton system stopped after 1
# iteration, and the third Newton step then changed the pressure by 8.4e-4 after 1.05e-3) or
# the floating offsets' coupling.  With 2: bench-like 1800x180 solves (two-level forced on, from
# one cached start state) 5 / 25 -> 4 / 20 Newton / GMRES iterations (bench/solver.py's own case,
# its coarse factor carried between solves, stays at 5 / 27); the ring-pack solves from one cached 1800x180 warm-up
# state 51 / 104 -> 46 / 103; the default run's first lead-in solves (225x23, cold) 68 -> 22 Newton
# iterations (major side) and 89 -> 25 (minor), without the offsets' fallback; the default
# window in-process 1701 -> 1600 Newton iterations in 704 -> 720 side solves.  (450x45 and 900x90
# bench solves: 2 more GMRES iterations, the same Newton counts; 3: ring-pack 47 / 145.)
_GM_MIN_ITER = 2
# Selective re-orthogonalisation of GMRES's classical Gram-Schmidt (_fgmres): a second pass
# when the first left less than this fraction of the new vector's norm.  One pass loses
# orthogonality of about eps / fraction (Giraud, Langou & Rozloznik 2005, on CGS); the solver's
# GMRES solves stop at relative residuals of 3e-2 - 9e-2 with the new vectors keeping 0.1-0.5 of
# their norm, where the second pass (two more products over the stack) changes nothing; the
# tests' solves to 1e-10 take it near their end.
_GM_REORTH = 1e-2
_GM_LATE_RTOL = 0.09  # largest GMRES forcing term of the last Newton steps (see solve_reynolds)


def _late_forcing(base, cap, tol, pchange, prev=math.inf):
    """Relative tolerance of a Newton step's linear solve once it only has to keep the step's
    error (~ its relative residual x its size) under tol / 10: 0.1 tol / size, between ``base``
    and ``cap`` (``base`` while pchange is inf).  The size is the last pressure change
    ``pchange``, or, when the one before (``prev``) was larger, the next step that a quadratic
    convergence predicts from the two, pchange (pchange / prev)^2 (the warm bench solves'
    changes 1.5e-2 -> 6e-4 -> 2e-7 -> converged: predicted 9.6e-7 for the third step, whose
    solve then stops at the cap instead of ``base``: 1800x180, 900x90, 450x45 one GMRES iteration
    fewer a solve, 10-11 -> 9-10, 13 -> 12, 8 -> 7; /tmp/s25/alt2.py).  A step that falls short
    of the prediction costs a Newton iteration, not accuracy: the solve stops only on a change
    below tol."""
    if not math.isfinite(pchange):
        return base
    size = pchange
    if math.isfinite(prev) and pchange < prev:
        size = pchange * (pchange / prev) ** 2
    return min(cap, max(base, 0.1 * tol / max(size, 1e-300)))


# Cap of the rigid (linear) path's forcing term (_late_forcing).  Once the quadratic prediction
# of the next step leaves room, a Newton step may take the projected line sweep's step alone,
# without a V-cycle, when the sweep left at most the residual it started from (relative 1).
# The third Newton system of a warm rigid bench solve has a round-off residual (6e-11 scaled):
# after the sweep it stood at 0.6 of its reference, and a cap of 0.1 made it take a V-cycle
# (1800x180: 3 / 5 -> 3 / 4 Newton / V-cycles, /tmp/s29/bcyc.py).
_LIN_LATE_CAP = 1.0
# Linear tolerance of the rigid (linear) path's first Newton step (its pressure change is not
# known yet; later steps take _late_forcing, no looser than 1e-4).  The first step of a warm
# solve moves the active set, and the Newton steps after it correct both; they were the same
# number solved to 1e-4 or to this.  Warm rigid 1800x180 states (/tmp/s29/err.py, four film
# changes, against solves to 1e-11): 3 Newton / 4 V-cycles with errors of 9e-8 - 5.8e-6 of the
# peak pressure at 1e-4, 3 / 3 with 1.2e-6 - 4.8e-6 at this; the bench's own (/tmp/s29/bcyc.py):
# 3 / 4 -> 3 / 3.  (Solving every step to 3e-3 instead, the later ones with the line sweep
# alone, stopped 2 of the 4 at 2.6e-5 - 2.9e-5 of the peak, above tol 1e-5.)
_MG_FIRST_RTOL = 3e-3

# Newton steps that change the pressure by at most this (relative, the pchange of eq. 24) take
# the deflection of the change in single precision, added to the last iterate's deflection,
# instead of the whole pressure's in double precision (ElasticInfluence._deflect_t: 6.5-9 ms
# against 13-16 ms at 1800x180), while the increments' round-off, bounded by _DEFL_SINGLE_ERR
# of each increment's largest deflection (measured 4e-7), adds up to at most a tenth of tol
# times the least film: a film error that small moves the pressure by well under tol (a cold
# solve to tol 1e-9 whose increments summed to 1e-7 of the film moved the pressure by 1.4e-7,
# test_banded_jacobian_free_set_predicted_by_the_poiseuille_line_sweep).  Otherwise, and after
# larger steps (a cold start's), a whole fresh deflection.  Final deflection of the bench's warm
# solves: 1e-9 of max |w| off the double-precision one (test_reynolds).  Bench-like 1800x180
# solves alternated in one process (/tmp/s25/alt2.py, medians of 6): 599.3 -> 582.9 ms, the
# same counts.
_DEFL_INCR = 0.05
_DEFL_SINGLE_ERR = 1e-6
# Elastic Newton steps once the residual test holds (eq. 24's pressure change alone is
# outstanding), after a step of at most this (relative), on an unchanged active set: chord steps
# with the last iteration's Newton operator (bands, conductances) and line factors, rebuilt
# otherwise.  The step is then a few 1e-6 of the pressure (the bench's warm solves: 1.5e-2 ->
# 6e-4 -> this one, which only has to show the change below tol), and the operator one step of
# 6e-4 old: the step's error from it is of the order of 6e-4 of the step, not of tol.  The
# bench-like 1800x180 solves whose active set settled take it (2 of 4 here, the others move 2
# nodes), with the same counts and pressures within 1e-10; it saves a masked copy, a line
# factorisation, the conductances and the Newton bands (3 + 8 + 4 + 8 ms).
_CHORD_PCHANGE = 1e-2
_EIN_STALL = 0.1  # GMRES ending above this relative residual counts as stagnation
_FRONT_EXTEND_ITERS = 5  # Newton iterations that may use the cavitation-front predictor
_BAND_SWEEP = True  # banded line Jacobians: a projected sweep of the Poiseuille lines predicts the free set
_OFFSET_OUTER_AFTER = 40  # bordered Newton iterations before the floating offsets fall back to an outer iteration
_OFFSET_OUTER_WINDOW = 8  # ... if a load error above residual_tol is among this many last iterations
_OFFSET_OUTER_FORCING = 0.1  # outer iteration: the pressure is converged to this fraction of the load error
_STEP_THETA = 0.9  # banded: largest fall of a free node's pressure excess over p_cav in one Newton step
_MIRROR_SWEEP_AFTER = 5  # Newton iterations before the banded free-set predictor also sweeps mirrored
_MG_KEEP = 1e-3  # active-set movement (fraction of the nodes) up to which the multigrid keeps its coarse levels
__all__ = ["FloatingRegion", "ReynoldsResult", "CoarseElasticCache", "solve_reynolds", "shear_stress_liner",
           "friction_force_liner"]

@njit(cache=True)
def _band_lu(W, Lm, piv, n, b):
    """In-place LU with partial pivoting of one banded line matrix; returns the upper
    bandwidth of U (b without a row swap, at most 2b).

    W[i, k] holds A[i, i + k - b] for k = 0..3b (k > 2b is fill, zero on entry).  Each row's
    last possibly non-zero column (ext) is tracked, and the swaps and eliminations stop there:
    the entries beyond are exact zeros, so the factors are those of the full loops (the
    multigrid's lines of the ring-pack solves swap no row: factor 19.4 -> 15.6 ms, a sweep's
    line solves 4.7 -> 4.0 ms on 180 lines of 1800 nodes at b = 4)."""
    ext = np.empty(n, dtype=np.int64)
    for r in range(n):
        ext[r] = min(r + b, n - 1)
    ubw = b
    for c in range(n):
        best = c
        bv = abs(W[c, b])
        rmax = min(c + b, n - 1)
        for r in range(c + 1, rmax + 1):
            v = abs(W[r, c - r + b])
            if v > bv:
                best = r
                bv = v
        piv[c] = best
        if best != c:
            for col in range(c, max(ext[c], ext[best]) + 1):
                kc = col - c + b
                kr = col - best + b
                tmp = W[c, kc]
                W[c, kc] = W[best, kr]
                W[best, kr] = tmp
            t = ext[c]
            ext[c] = ext[best]
            ext[best] = t
        cmax = ext[c]
        ubw = max(ubw, cmax - c)
        d = W[c, b]
        if d == 0.0:
            d = 1e-300
            W[c, b] = d
        for r in range(c + 1, rmax + 1):
            l = W[r, c - r + b] / d
            Lm[c, r - c - 1] = l
            W[r, c - r + b] = 0.0
            if l != 0.0:
                for col in range(c + 1, cmax + 1):
                    W[r, col - r + b] -= l * W[c, col - c + b]
                ext[r] = max(ext[r], cmax)
    return ubw


@njit(cache=True)
def _band_solve(W, Lm, piv, n, b, x, ubw):
    """x = A^-1 x with the factors of _band_lu (``ubw``: its upper bandwidth of U)."""
    for c in range(n):
        pc = piv[c]
        if pc != c:
            t = x[c]
            x[c] = x[pc]
            x[pc] = t
        xc = x[c]
        if xc != 0.0:
            for r in range(c + 1, min(c + b, n - 1) + 1):
                x[r] -= Lm[c, r - c - 1] * xc
    for c in range(n - 1, -1, -1):
        s = x[c]
        for col in range(c + 1, min(c + ubw, n - 1) + 1):
            s -= W[c, col - c + b] * x[col]
        x[c] = s / W[c, b]


@njit(cache=True)
def _tri_factor_pair(B1, B2, W1, W2, n):
    """Thomas factorisation of two tridiagonal lines (b = 1, symmetric M-matrix case) in one
    loop, their divisions' latencies overlapped (see _line_pair): W[i, 0] = sub-diagonal,
    W[i, 1] = 1 / pivot, W[i, 2] = modified super-diagonal."""
    c1 = c2 = 0.0
    for i in range(n):
        a1 = B1[i, 0] if i > 0 else 0.0
        a2 = B2[i, 0] if i > 0 else 0.0
        den1 = B1[i, 1] - a1 * c1
        den2 = B2[i, 1] - a2 * c2
        if den1 == 0.0:
            den1 = 1e-300
        if den2 == 0.0:
            den2 = 1e-300
        W1[i, 0] = a1
        W2[i, 0] = a2
        W1[i, 1] = 1.0 / den1
        W2[i, 1] = 1.0 / den2
        c1 = (B1[i, 2] if i < n - 1 else 0.0) / den1
        c2 = (B2[i, 2] if i < n - 1 else 0.0) / den2
        W1[i, 2] = c1
        W2[i, 2] = c2


@njit(cache=True)
def _tri_solve(W, n, x):
    y = 0.0
    for i in range(n):
        y = (x[i] - W[i, 0] * y) * W[i, 1]
        x[i] = y
    for i in range(n - 2, -1, -1):
        x[i] -= W[i, 2] * x[i + 1]


@njit(cache=True, parallel=True)
def _factor_lines(B0, b, W, Lm, piv, ubw):
    ny, nx, nb = B0.shape
    if b == 1:  # (two lines at a time: see _line_pair)
        for jp in prange((ny + 1) // 2):
            j1 = 2 * jp
            j2 = min(j1 + 1, ny - 1)
            _tri_factor_pair(B0[j1], B0[j2], W[j1], W[j2], nx)
        return
    for j in prange(ny):
        for i in range(nx):
            for k in range(3 * b + 1):
                W[j, i, k] = B0[j, i, k] if k < nb else 0.0
            for k in range(b):
                Lm[j, i, k] = 0.0
        ubw[j] = _band_lu(W[j], Lm[j], piv[j], nx, b)


@njit(cache=True, parallel=True)
def _zebra_sweep(W, Lm, piv, ubw, Bm, Bp, b, rhs, e, color):
    """x-line Gauss-Seidel on the lines j = color, color + 2, ... (in parallel)."""
    ny, nx = e.shape
    nl = (ny - color + 1) // 2
    for jj in prange(nl):
        j = color + 2 * jj
        x = np.empty(nx)
        for i in range(nx):
            s = rhs[j, i]
            for k in range(2 * b + 1):
                col = i + k - b
                if col >= 0 and col < nx:
                    if j > 0:
                        s -= Bm[j, i, k] * e[j - 1, col]
                    if j < ny - 1:
                        s -= Bp[j, i, k] * e[j + 1, col]
            x[i] = s
        if b == 1:
            _tri_solve(W[j], nx, x)
        else:
            _band_solve(W[j], Lm[j], piv[j], nx, b, x, ubw[j])
        for i in range(nx):
            e[j, i] = x[i]


@njit(cache=True, parallel=True)
def _max_scaled_rows(a, B0, b, rows):
    """rows[j] = max_i |a[j, i]| / B0[j, i, b] (the diagonal of a level's bands; NaN in either
    propagates), without numpy's temporaries.  The division only where |a| exceeds the running
    maximum times the diagonal: 0.25 -> 0.13 ms at 1800x180 (/tmp/s29/msr.py)."""
    ny, nx = a.shape
    for j in prange(ny):
        m = 0.0
        for i in range(nx):
            v = abs(a[j, i])
            d = B0[j, i, b]
            if v > m * d:  # (a division only where the maximum may move)
                q = v / d
                if q > m:
                    m = q
            elif v != v or d != d:
                m = math.nan
                break
        rows[j] = m


@njit(cache=True)
def _other_colour(out, j, color):
    """True (and line j of out zeroed) if ``color`` >= 0 and line j is not of that colour."""
    if color < 0 or (j & 1) == color:
        return False
    oj = out[j]
    for i in range(oj.shape[0]):
        oj[i] = 0.0
    return True


@njit(cache=True, parallel=True)
def _residual_op(B0, Bm, Bp, b, rhs, e, out, color=-1):
    """out = rhs - A e (``color`` >= 0: on the lines of that colour only, 0 on the others; see
    _Multigrid.residual)."""
    ny, nx = e.shape
    for j in prange(ny):
        if _other_colour(out, j, color):
            continue
        for i in range(nx):
            s = rhs[j, i]
            for k in range(2 * b + 1):
                col = i + k - b
                if col >= 0 and col < nx:
                    s -= B0[j, i, k] * e[j, col]
                    if j > 0:
                        s -= Bm[j, i, k] * e[j - 1, col]
                    if j < ny - 1:
                        s -= Bp[j, i, k] * e[j + 1, col]
            out[j, i] = s


@njit(cache=True)
def _gal_acc(C, Bs, mj, mjp, ww, nx, b):
    """C[i, k] += ww m_j[i] Bs[i, k] m_jp[i + k - b]: one fine line's coupling to line jp,
    weighted by the interpolation weights of both lines (b = 1 unrolled)."""
    for i in range(nx):
        mi = mj[i] * ww
        if mi == 0.0:
            continue
        if b == 1:
            if i > 0:
                C[i, 0] += Bs[i, 0] * mi * mjp[i - 1]
            C[i, 1] += Bs[i, 1] * mi * mjp[i]
            if i < nx - 1:
                C[i, 2] += Bs[i, 2] * mi * mjp[i + 1]
            continue
        for k in range(2 * b + 1):
            col = i + k - b
            if col >= 0 and col < nx:
                C[i, k] += Bs[i, k] * mi * mjp[col]


@njit(cache=True)
def _gal_acc_centre(C, Bs, mj, mjp, ww, nx, b):
    """_gal_acc for a y-coupling Bs of one entry per node (the fine level's ym, yp as (nx, 1))."""
    for i in range(nx):
        mi = mj[i] * ww
        if mi != 0.0:
            C[i, b] += Bs[i, 0] * mi * mjp[i]


@njit(cache=True, parallel=True)
def _y_operator(ym, yp, ymu, ypu, mask, ayd, aym, ayp):
    """The fine level's y-operator, the Poiseuille y-flux alone, as (ny, nx, 1) bands for the
    y-interpolation (_interp_weights): the couplings ym, yp of the masked operator (none to a
    fixed node) and the diagonal -(ymu + ypu) of the unmasked one (a fixed neighbour line counts
    as a correction of 0, not as no coupling); identity rows on the fixed nodes."""
    ny, nx = ym.shape
    for j in prange(ny):
        for i in range(nx):
            if mask[j, i] == 0.0:
                ayd[j, i, 0] = 1.0
                aym[j, i, 0] = 0.0
                ayp[j, i, 0] = 0.0
            else:
                ayd[j, i, 0] = -(ymu[j, i] + ypu[j, i])
                aym[j, i, 0] = ym[j, i]
                ayp[j, i, 0] = yp[j, i]


@njit(cache=True, parallel=True)
def _interp_weights(ayd, aym, ayp, mask, pw0, pw1):
    """The y-interpolation of a semicoarsened level (coarse line J = fine line 2J) from the
    level's y-operator (ayd, aym, ayp: _y_operator on the fine level, its Galerkin products
    below): pw0[j, i] and pw1[j, i] weigh the corrections of node (j, i)'s coarse parents, lines
    j // 2 and j // 2 + 1.  An even line takes its parent's (pw0 = 1), an odd line
    -aym / ayd and -ayp / ayd: the node's y-row solved for it (exact for a problem in y alone,
    the interpolation of a line relaxation's smooth error).  Both times the node's mask (fixed
    nodes receive no correction).  Rows without a positive diagonal, or whose weights fall
    outside [0, 1], keep linear interpolation (1/2, 1/2)."""
    ny, nx = mask.shape
    for j in prange(ny):
        for i in range(nx):
            m = mask[j, i]
            if j % 2 == 0:
                pw0[j, i] = m
                pw1[j, i] = 0.0
                continue
            wl = 0.5
            wh = 0.5
            d = ayd[j, i, 0]
            if d > 0.0:
                a = -aym[j, i, 0] / d
                c = -ayp[j, i, 0] / d
                if a >= 0.0 and c >= 0.0 and a + c <= 1.0 + 1e-12:
                    wl = a
                    wh = c
            pw0[j, i] = m * wl
            pw1[j, i] = m * wh


@njit(cache=True, parallel=True)
def _galerkin_y(ayd, aym, ayp, pw0, pw1, cd, cm, cp):
    """The coarse y-operator R A_y P of a level's (ayd, aym, ayp: (ny, nx, 1) bands, one
    tridiagonal system in y per x-node) for the interpolation pw0, pw1 (R = P^T): _galerkin with
    b = 0, its products written out.  Coarse node J's fine support is line 2J (weight a =
    pw0[2J]), 2J - 1 (u = pw1[2J - 1]) and 2J + 1 (l = pw0[2J + 1]); with the fine rows'
    (m, d, p) = (aym, ayd, ayp):
        cd = a^2 d_2J + u^2 d_2J-1 + l^2 d_2J+1 + a u (m_2J + p_2J-1) + a l (p_2J + m_2J+1),
        cp = a p_2J u' + l d_2J+1 u' + l p_2J+1 a'   (u' = pw1[2J + 1], a' = pw0[2J + 2]),
        cm = a m_2J l'' + u d_2J-1 l'' + u m_2J-1 a''   (l'' = pw0[2J - 1], a'' = pw0[2J - 2]),
    a term dropped where its line is missing (cp = 0 on the last coarse line).  A coarse node
    without a diagonal is fixed (identity row).  (_galerkin's passes over lines cost as much as
    the full operator's product; test_reynolds checks this against it.)"""
    nyf, nx = pw0.shape
    nyc = cd.shape[0]
    for J in prange(nyc):
        r = 2 * J
        lo = r >= 1  # line 2J - 1 (and 2J - 2) exist
        hi = r + 1 < nyf  # line 2J + 1
        up = J + 1 < nyc  # coarse line J + 1 (then 2J + 2 exists)
        for i in range(nx):
            a = pw0[r, i]
            d0 = ayd[r, i, 0]
            s0 = a * a * d0
            sm = 0.0
            sp = 0.0
            if lo:
                u = pw1[r - 1, i]
                l2 = pw0[r - 1, i]
                dl = ayd[r - 1, i, 0]
                s0 += u * u * dl + a * u * (aym[r, i, 0] + ayp[r - 1, i, 0])
                sm = a * aym[r, i, 0] * l2 + u * dl * l2 + u * aym[r - 1, i, 0] * pw0[r - 2, i]
            if hi:
                l = pw0[r + 1, i]
                dh = ayd[r + 1, i, 0]
                s0 += l * l * dh + a * l * (ayp[r, i, 0] + aym[r + 1, i, 0])
                if up:
                    u1 = pw1[r + 1, i]
                    sp = a * ayp[r, i, 0] * u1 + l * dh * u1 + l * ayp[r + 1, i, 0] * pw0[r + 2, i]
            if s0 == 0.0:
                cd[J, i, 0] = 1.0
                cm[J, i, 0] = 0.0
                cp[J, i, 0] = 0.0
            else:
                cd[J, i, 0] = s0
                cm[J, i, 0] = sm
                cp[J, i, 0] = sp


@njit(cache=True, parallel=True)
def _galerkin(B0, Bm, Bp, pw0, pw1, b, C0, Cm, Cp, maskc, ycentre=False):
    """Coarse operator R A P for the interpolation in y of weights pw0, pw1 (_interp_weights;
    R = P^T), which carry the fine mask (fixed fine nodes receive no correction); a coarse
    node with no coupling left is fixed (identity row, maskc = 0).  ``ycentre``: Bm and Bp are
    (ny, nx, 1), the fine level's y-coupling of one coefficient per node (ym, yp: see
    _assemble)."""
    nyf, nx, nb = B0.shape
    nyc = C0.shape[0]
    for J in prange(nyc):
        C0[J, :, :] = 0.0
        Cm[J, :, :] = 0.0
        Cp[J, :, :] = 0.0
        for cj in range(-1, 2):
            j = 2 * J + cj
            if j < 0 or j >= nyf:
                continue
            wrow = pw1[j] if cj < 0 else pw0[j]  # (fine line j's weight on coarse line J)
            for dj in range(-1, 2):
                jp = j + dj
                if jp < 0 or jp >= nyf:
                    continue
                Bs = B0[j] if dj == 0 else (Bm[j] if dj < 0 else Bp[j])
                for q in range(2):  # coarse parents of jp
                    if jp % 2 == 0:
                        if q == 1:
                            break
                        Jp = jp // 2
                    else:
                        Jp = (jp - 1) // 2 + q
                    dJ = Jp - J
                    if Jp >= nyc or dJ < -1 or dJ > 1:
                        continue
                    wcol = pw1[jp] if q == 1 else pw0[jp]
                    Ct = C0[J] if dJ == 0 else (Cm[J] if dJ < 0 else Cp[J])
                    if ycentre and dj != 0:
                        _gal_acc_centre(Ct, Bs, wrow, wcol, 1.0, nx, b)
                    else:
                        _gal_acc(Ct, Bs, wrow, wcol, 1.0, nx, b)
        for i in range(nx):
            if C0[J, i, b] == 0.0:
                for k in range(nb):
                    C0[J, i, k] = 0.0
                    Cm[J, i, k] = 0.0
                    Cp[J, i, k] = 0.0
                C0[J, i, b] = 1.0
                maskc[J, i] = 0.0
            else:
                maskc[J, i] = 1.0


@njit(cache=True, parallel=True)
def _restrict(r, pw0, pw1, rc):
    """rc = R r = P^T r for the y-interpolation of weights pw0, pw1 (_interp_weights)."""
    nyf, nx = r.shape
    nyc = rc.shape[0]
    for J in prange(nyc):
        j = 2 * J
        for i in range(nx):
            s = pw0[j, i] * r[j, i]
            if j > 0:
                s += pw1[j - 1, i] * r[j - 1, i]
            if j + 1 < nyf:
                s += pw0[j + 1, i] * r[j + 1, i]
            rc[J, i] = s


@njit(cache=True, parallel=True)
def _prolong_add(ec, pw0, pw1, e):
    """e += P ec for the y-interpolation of weights pw0, pw1 (_interp_weights)."""
    nyf, nx = e.shape
    nyc = ec.shape[0]
    for j in prange(nyf):
        J = j // 2
        for i in range(nx):
            v = pw0[j, i] * ec[J, i]
            if j % 2 == 1 and J + 1 < nyc:
                v += pw1[j, i] * ec[J + 1, i]
            e[j, i] += v


# Tridiagonal-line (b = 1: rigid, incompressible) twins of _zebra_sweep and _residual_op (and
# the b = 1 branch of _gal_acc): the same arithmetic with the band loops unrolled and the edge
# tests taken out of the inner loop (the generic kernels spend most of their time on those
# branches: a fine 1800x180 zebra sweep 3.2 ms -> 0.95 ms).  test_reynolds checks each twin
# against its generic kernel.

@njit(cache=True)
def _nbr_lines(e, j):
    """Lines j - 1 and j + 1 of e with their weights 1, or 0 where the line is missing (the
    kernels then multiply line j itself by 0 instead of testing in the inner loop)."""
    ny = e.shape[0]
    fm = 1.0 if j > 0 else 0.0
    fp = 1.0 if j < ny - 1 else 0.0
    em = e[j - 1] if j > 0 else e[j]
    ep = e[j + 1] if j < ny - 1 else e[j]
    return fm, fp, em, ep


@njit(cache=True)
def _tri_row_gather(r, Bmj, Bpj, em, ep, fm, fp, i, nx):
    """r - Bm_j[i] . e_{j-1} - Bp_j[i] . e_{j+1} at node i (fm, fp: 0 on a missing neighbour)."""
    s = r
    if i > 0:
        s -= fm * Bmj[i, 0] * em[i - 1] + fp * Bpj[i, 0] * ep[i - 1]
    s -= fm * Bmj[i, 1] * em[i] + fp * Bpj[i, 1] * ep[i]
    if i < nx - 1:
        s -= fm * Bmj[i, 2] * em[i + 1] + fp * Bpj[i, 2] * ep[i + 1]
    return s


# Line pairs: the zebra kernels of tridiagonal lines solve two lines of a colour, j and j + 2,
# in one loop, their chains of dependent operations (the Thomas passes, a multiply-add and a
# multiply a node forwards, a multiply-add backwards) interleaved, so that the core overlaps
# them; the backward pass carries its unknown in a register instead of reloading the one just
# stored.  The same operations in the same order on each line: the same numbers bit for bit.
# A fine 1800x180 half sweep 0.32 -> 0.21 ms on 2 threads (/tmp/s27/tri.py).  An odd last line
# of a colour is solved as both lines of its pair (identical values, stored twice).

@njit(cache=True)
def _line_pair(color, jp, ny):
    """The lines of pair jp of a colour: j1 = color + 4 jp and j2 = j1 + 2 (j1 again past the
    last line)."""
    j1 = color + 4 * jp
    j2 = j1 + 2
    return j1, (j2 if j2 < ny else j1)


@njit(cache=True, inline="always")
def _tri_back_pair(W1, W2, e1, e2, nx):
    """The backward Thomas pass of two lines in place (e1, e2 hold the forward pass).  Inlined
    in numba's IR, so it takes its caller's fastmath flags (_zebra_sweep_yd fuses the
    multiply-adds, _zebra_sweep_tri does not), as the loop it replaced did."""
    x1 = e1[nx - 1]
    x2 = e2[nx - 1]
    for i in range(nx - 2, -1, -1):
        x1 = e1[i] - W1[i, 2] * x1
        x2 = e2[i] - W2[i, 2] * x2
        e1[i] = x1
        e2[i] = x2


@njit(cache=True, parallel=True)
def _zebra_sweep_tri(W, Bm, Bp, rhs, e, color):
    """_zebra_sweep for b = 1: gather and forward Thomas pass fused, solved in place in e[j]
    (two lines at a time, see _line_pair)."""
    ny, nx = e.shape
    nl = (ny - color + 1) // 2
    for jp in prange((nl + 1) // 2):
        j1, j2 = _line_pair(color, jp, ny)
        e1, e2 = e[j1], e[j2]
        W1, W2 = W[j1], W[j2]
        r1, r2 = rhs[j1], rhs[j2]
        Bm1, Bm2 = Bm[j1], Bm[j2]
        Bp1, Bp2 = Bp[j1], Bp[j2]
        fm1, fp1, em1, ep1 = _nbr_lines(e, j1)
        fm2, fp2, em2, ep2 = _nbr_lines(e, j2)
        y1 = (_tri_row_gather(r1[0], Bm1, Bp1, em1, ep1, fm1, fp1, 0, nx)) * W1[0, 1]
        y2 = (_tri_row_gather(r2[0], Bm2, Bp2, em2, ep2, fm2, fp2, 0, nx)) * W2[0, 1]
        e1[0] = y1
        e2[0] = y2
        for i in range(1, nx - 1):
            s1 = r1[i] - (Bm1[i, 0] * em1[i - 1] + Bm1[i, 1] * em1[i] + Bm1[i, 2] * em1[i + 1]) * fm1 \
                - (Bp1[i, 0] * ep1[i - 1] + Bp1[i, 1] * ep1[i] + Bp1[i, 2] * ep1[i + 1]) * fp1
            s2 = r2[i] - (Bm2[i, 0] * em2[i - 1] + Bm2[i, 1] * em2[i] + Bm2[i, 2] * em2[i + 1]) * fm2 \
                - (Bp2[i, 0] * ep2[i - 1] + Bp2[i, 1] * ep2[i] + Bp2[i, 2] * ep2[i + 1]) * fp2
            y1 = (s1 - W1[i, 0] * y1) * W1[i, 1]
            y2 = (s2 - W2[i, 0] * y2) * W2[i, 1]
            e1[i] = y1
            e2[i] = y2
        if nx > 1:
            i = nx - 1
            s1 = _tri_row_gather(r1[i], Bm1, Bp1, em1, ep1, fm1, fp1, i, nx)
            s2 = _tri_row_gather(r2[i], Bm2, Bp2, em2, ep2, fm2, fp2, i, nx)
            e1[i] = (s1 - W1[i, 0] * y1) * W1[i, 1]
            e2[i] = (s2 - W2[i, 0] * y2) * W2[i, 1]
        _tri_back_pair(W1, W2, e1, e2, nx)


@njit(cache=True, parallel=True)
def _residual_op_tri(B0, Bm, Bp, rhs, e, out, color=-1):
    """_residual_op for b = 1: out = rhs - A e."""
    ny, nx = e.shape
    for j in prange(ny):
        if _other_colour(out, j, color):
            continue
        ej = e[j]
        B0j = B0[j]
        Bmj = Bm[j]
        Bpj = Bp[j]
        fm, fp, em, ep = _nbr_lines(e, j)
        oj = out[j]
        rj = rhs[j]
        for i in (0, nx - 1):
            s = _tri_row_gather(rj[i], Bmj, Bpj, em, ep, fm, fp, i, nx) - B0j[i, 1] * ej[i]
            if i > 0:
                s -= B0j[i, 0] * ej[i - 1]
            if i < nx - 1:
                s -= B0j[i, 2] * ej[i + 1]
            oj[i] = s
        for i in range(1, nx - 1):
            oj[i] = rj[i] - (B0j[i, 0] * ej[i - 1] + B0j[i, 1] * ej[i] + B0j[i, 2] * ej[i + 1]) \
                - (Bmj[i, 0] * em[i - 1] + Bmj[i, 1] * em[i] + Bmj[i, 2] * em[i + 1]) * fm \
                - (Bpj[i, 0] * ep[i - 1] + Bpj[i, 1] * ep[i] + Bpj[i, 2] * ep[i + 1]) * fp


# Fine-level twins of _zebra_sweep / _residual_op for a y-coupling with the centre entry only
# (ym = Bm[:, :, b], yp = Bp[:, :, b]): the assembled Jacobian couples neighbour lines by the
# Poiseuille y-flux alone (the EIN near field and the Couette stencil run along x), so the fine
# level reads 2 numbers per node for it instead of 2 (2b + 1); Galerkin coarse levels have full
# bands.  test_reynolds checks each against its banded twin.

_PLAIN_B = 4  # widest band of the compact line factors (the elastic Newton systems' b = 2 + 2)


@njit(cache=True, parallel=True)
def _factor_lines_yd(B0, b, W, Lm, piv, ubw, D, U32, L32, plain):
    """_factor_lines of the fine level for 1 < b <= _PLAIN_B, with compact single-precision
    factors of the lines that swap no row (plain[j]): D[j, i] = 1 / U_ii (double),
    U32[j, i, k - 1] = U_i,i+k / U_ii and L32[j, i, k - 1] = L_i,i-k for k = 1..b (single,
    zero for k > b; row-oriented L, for the forward pass fused with the sweep's gather).  Those
    lines' general factors (W, Lm, piv) are not written; lines that swap, or whose scaled
    factors leave single precision's range, keep them (plain[j] False).  Each line is factored
    in a scratch of its own.

    Why (with _zebra_sweep_yd): the sweep's general band solve is a chain of dependent
    multiply-adds with a division per node, and read 13 + 4 doubles of factors and a pivot
    index per node (46 MB at 1800x180, beyond the L3 cache); the compact factors are 9
    numbers a node, and the sweep's passes keep the last 4 unknowns in registers with the
    newest one subtracted last, so that one fused multiply-add per node is on the chain.  The
    sweep is a smoother of a preconditioner (the flexible GMRES of the Newton step, or a
    V-cycle whose residual is double precision), which the factors' rounding (6e-8 relative)
    does not reach: test_reynolds bounds the sweep's difference from the double-precision one.
    No line of the bench's or the ring pack's Newton systems swaps a row (their lines are
    diagonally dominant)."""
    ny, nx, nb = B0.shape
    nw = 3 * b + 1
    for j in prange(ny):
        Ws = np.empty((nx, nw))
        B0j = B0[j]
        for i in range(nx):
            for k in range(nb):
                Ws[i, k] = B0j[i, k]
        # (b as a constant where it can be: the call is inlined with its loops' bounds known,
        # 6.1 -> 2.6 ms for the 180 lines of 1800 nodes at b = 4, /tmp/s27/fac3.py)
        if b == 4:
            ok = _band_lu_plain(Ws, nx, 4, D[j], U32[j], L32[j])
        elif b == 3:
            ok = _band_lu_plain(Ws, nx, 3, D[j], U32[j], L32[j])
        elif b == 2:
            ok = _band_lu_plain(Ws, nx, 2, D[j], U32[j], L32[j])
        else:
            ok = _band_lu_plain(Ws, nx, b, D[j], U32[j], L32[j])
        if ok:
            plain[j] = True
            ubw[j] = b
            continue
        plain[j] = False
        for i in range(nx):
            for k in range(nb):
                Ws[i, k] = B0j[i, k]
            for k in range(nb, nw):
                Ws[i, k] = 0.0
        Lmj = Lm[j]
        for i in range(nx):
            for k in range(b):
                Lmj[i, k] = 0.0
        ubw[j] = _band_lu(Ws, Lmj, piv[j], nx, b)
        Wj = W[j]
        for i in range(nx):
            for k in range(nw):
                Wj[i, k] = Ws[i, k]


@njit(cache=True)
def _band_lu_plain(Ws, n, b, D, U32, L32):
    """The banded LU of _band_lu for a line on which partial pivoting swaps no row, written as
    the compact factors of _factor_lines_yd; False (the factors partly written) as soon as a
    column would swap (an entry below the pivot larger in magnitude: _band_lu's choice), the
    pivot is zero or a scaled factor leaves single precision's range.  ``Ws[i, k]`` =
    A[i, i + k - b] for k = 0..2b (overwritten).  Without a swap there is no fill, and the
    eliminations are _band_lu's, with the multipliers by the pivot's inverse (|l| <= 1: partial
    pivoting's own bound)."""
    big = 1e30
    for c in range(n):
        d = Ws[c, b]
        if d == 0.0:
            return False
        ad = abs(d)
        inv = 1.0 / d
        if not abs(inv) < 1e300:
            return False
        D[c] = inv
        for q in range(1, b + 1):
            r = c + q
            if r >= n:
                break
            a = Ws[r, b - q]
            if abs(a) > ad:
                return False
            l = a * inv
            L32[r, q - 1] = l
            if l != 0.0:
                for t in range(1, b + 1):
                    Ws[r, b - q + t] -= l * Ws[c, b + t]
        for t in range(1, _PLAIN_B + 1):
            v = Ws[c, b + t] * inv if (t <= b and c + t < n) else 0.0
            if not abs(v) < big:
                return False
            U32[c, t - 1] = v
    for r in range(min(b, n)):  # (the multipliers of the columns before the line's start)
        for q in range(r + 1, _PLAIN_B + 1):
            L32[r, q - 1] = 0.0
    for r in range(n):
        for q in range(b + 1, _PLAIN_B + 1):
            L32[r, q - 1] = 0.0
    return True


@njit(cache=True, inline="always")
def _plain_pair_solve(ym, yp, rhs, e, j1, j2, D, U32, L32):
    """Lines j1 and j2 of _zebra_sweep_yd with compact factors (j2 = j1: one line, solved as
    both), their chains interleaved (see _line_pair): the gather fused with the forward pass
    (unit L), then U, in place; the passes keep each line's last 4 unknowns in registers, the
    newest subtracted last.  Inlined: the caller's fused multiply-adds."""
    ny, nx = e.shape
    e1, e2 = e[j1], e[j2]
    r1, r2 = rhs[j1], rhs[j2]
    m1, m2 = ym[j1], ym[j2]
    p1, p2 = yp[j1], yp[j2]
    fm1, fp1, em1, ep1 = _nbr_lines(e, j1)
    fm2, fp2, em2, ep2 = _nbr_lines(e, j2)
    La, Lb = L32[j1], L32[j2]
    Ua, Ub = U32[j1], U32[j2]
    Da, Db = D[j1], D[j2]
    a1 = a2 = a3 = a4 = 0.0
    b1 = b2 = b3 = b4 = 0.0
    for i in range(nx):
        s = (r1[i] - fm1 * m1[i] * em1[i] - fp1 * p1[i] * ep1[i]
             - La[i, 3] * a4 - La[i, 2] * a3 - La[i, 1] * a2) - La[i, 0] * a1
        t = (r2[i] - fm2 * m2[i] * em2[i] - fp2 * p2[i] * ep2[i]
             - Lb[i, 3] * b4 - Lb[i, 2] * b3 - Lb[i, 1] * b2) - Lb[i, 0] * b1
        e1[i] = s
        e2[i] = t
        a4, a3, a2, a1 = a3, a2, a1, s
        b4, b3, b2, b1 = b3, b2, b1, t
    a1 = a2 = a3 = a4 = 0.0
    b1 = b2 = b3 = b4 = 0.0
    for i in range(nx - 1, -1, -1):
        s = (e1[i] * Da[i] - Ua[i, 3] * a4 - Ua[i, 2] * a3 - Ua[i, 1] * a2) - Ua[i, 0] * a1
        t = (e2[i] * Db[i] - Ub[i, 3] * b4 - Ub[i, 2] * b3 - Ub[i, 1] * b2) - Ub[i, 0] * b1
        e1[i] = s
        e2[i] = t
        a4, a3, a2, a1 = a3, a2, a1, s
        b4, b3, b2, b1 = b3, b2, b1, t


@njit(cache=True, parallel=True, fastmath={"contract"})
def _zebra_sweep_yd(W, Lm, piv, ubw, ym, yp, b, rhs, e, color, D, U32, L32, plain):
    """x-line Gauss-Seidel of the fine level on the lines j = color, color + 2, ...: the
    compact factors of _factor_lines_yd on the lines plain[j], else the general ones; two lines
    at a time (_line_pair).  (``contract``: multiply-adds fused.)"""
    ny, nx = e.shape
    nl = (ny - color + 1) // 2
    if b == 1:  # gather fused with the forward Thomas pass, solved in place, two lines at a time
        for jp in prange((nl + 1) // 2):
            j1, j2 = _line_pair(color, jp, ny)
            e1, e2 = e[j1], e[j2]
            W1, W2 = W[j1], W[j2]
            r1, r2 = rhs[j1], rhs[j2]
            ym1, ym2 = ym[j1], ym[j2]
            yp1, yp2 = yp[j1], yp[j2]
            fm1, fp1, em1, ep1 = _nbr_lines(e, j1)
            fm2, fp2, em2, ep2 = _nbr_lines(e, j2)
            y1 = y2 = 0.0
            for i in range(nx):
                s1 = r1[i] - fm1 * ym1[i] * em1[i] - fp1 * yp1[i] * ep1[i]
                s2 = r2[i] - fm2 * ym2[i] * em2[i] - fp2 * yp2[i] * ep2[i]
                y1 = (s1 - W1[i, 0] * y1) * W1[i, 1]
                y2 = (s2 - W2[i, 0] * y2) * W2[i, 1]
                e1[i] = y1
                e2[i] = y2
            _tri_back_pair(W1, W2, e1, e2, nx)
        return
    for jp in prange((nl + 1) // 2):  # (two lines at a time where both have compact factors)
        j1, j2 = _line_pair(color, jp, ny)
        if plain[j1] and plain[j2]:
            _plain_pair_solve(ym, yp, rhs, e, j1, j2, D, U32, L32)
            continue
        for q in range(2 if j2 != j1 else 1):
            j = j1 if q == 0 else j2
            if plain[j]:
                _plain_pair_solve(ym, yp, rhs, e, j, j, D, U32, L32)
                continue
            # gathered into e[j] (its own gather reads only the neighbour lines), solved in place
            ej = e[j]
            rj = rhs[j]
            ymj = ym[j]
            ypj = yp[j]
            fm, fp, em, ep = _nbr_lines(e, j)
            for i in range(nx):
                ej[i] = rj[i] - fm * ymj[i] * em[i] - fp * ypj[i] * ep[i]
            _band_solve(W[j], Lm[j], piv[j], nx, b, ej, ubw[j])


@njit(cache=True, parallel=True)
def _residual_op_yd(B0, ym, yp, b, rhs, e, out, color=-1):
    """out = rhs - A e with the y-coupling of centre entries ym, yp."""
    ny, nx = e.shape
    nb = 2 * b + 1
    for j in prange(ny):
        if _other_colour(out, j, color):
            continue
        ej = e[j]
        B0j = B0[j]
        ymj = ym[j]
        ypj = yp[j]
        fm, fp, em, ep = _nbr_lines(e, j)
        oj = out[j]
        rj = rhs[j]
        if b == 1:  # tridiagonal line, the edge tests out of the inner loop
            for i in range(1, nx - 1):
                oj[i] = rj[i] - fm * ymj[i] * em[i] - fp * ypj[i] * ep[i] \
                    - (B0j[i, 0] * ej[i - 1] + B0j[i, 1] * ej[i] + B0j[i, 2] * ej[i + 1])
            for i in (0, nx - 1):
                s = rj[i] - fm * ymj[i] * em[i] - fp * ypj[i] * ep[i] - B0j[i, 1] * ej[i]
                if i > 0:
                    s -= B0j[i, 0] * ej[i - 1]
                if i < nx - 1:
                    s -= B0j[i, 2] * ej[i + 1]
                oj[i] = s
            continue
        for i in range(nx):
            s = rj[i] - fm * ymj[i] * em[i] - fp * ypj[i] * ep[i]
            if i >= b and i < nx - b:
                for k in range(nb):
                    s -= B0j[i, k] * ej[i + k - b]
            else:
                for k in range(nb):
                    col = i + k - b
                    if col >= 0 and col < nx:
                        s -= B0j[i, k] * ej[col]
            oj[i] = s


# ============================================================================ physics kernels
# Internal arrays are (ny, nx): one contiguous row per x-line.

@njit(cache=True, parallel=True)
def _faces(rho, h, eta, Axf, Ayf):
    """Harmonic-mean face conductances of A = rho h^3 / (12 eta)."""
    ny, nx = rho.shape
    for j in prange(ny):
        for i in range(nx - 1):
            a1 = rho[j, i] * h[j, i] ** 3 / (12.0 * eta[j, i])
            a2 = rho[j, i + 1] * h[j, i + 1] ** 3 / (12.0 * eta[j, i + 1])
            # a1 + a2 = 0 only where the viscosity overflowed (eta = inf): a closed face
            Axf[j, i] = 2.0 * a1 * a2 / (a1 + a2) if a1 + a2 > 0.0 else 0.0
        if j < ny - 1:
            for i in range(nx):
                a1 = rho[j, i] * h[j, i] ** 3 / (12.0 * eta[j, i])
                a2 = rho[j + 1, i] * h[j + 1, i] ** 3 / (12.0 * eta[j + 1, i])
                Ayf[j, i] = 2.0 * a1 * a2 / (a1 + a2) if a1 + a2 > 0.0 else 0.0


@njit(cache=True, inline="always")
def _np_max(a, b):
    """np.maximum of two floats (NaN if either is NaN)."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True, parallel=True)
def _film(hr, w, offsets, masks, h_floor, h_raw, h, rows):
    """The film of an iterate in one pass, as numpy's chain of solve_reynolds had it:
    h_raw = hr + w (+ offsets[k] masks[k], k in order), its edge nodes no thinner than their
    interior neighbours (the rows 0 and ny - 1 first, then the columns 0 and nx - 1, from the
    updated rows), h = np.maximum(h_raw, h_floor), and rows[j] = the least h_raw of line j's
    interior nodes (NaN kept; +inf on the edge lines)."""
    ny, nx = hr.shape
    nreg = offsets.shape[0]
    for j in prange(ny):
        m = np.inf
        for i in range(nx):
            v = hr[j, i] + w[j, i]
            for k in range(nreg):
                v = v + offsets[k] * masks[k, j, i]
            h_raw[j, i] = v
            h[j, i] = _np_max(v, h_floor)
            if 0 < i < nx - 1 and (v < m or v != v):
                m = v
        rows[j] = m if 0 < j < ny - 1 else np.inf
    for a, c in ((0, 1), (ny - 1, ny - 2)):
        for i in range(nx):
            v = _np_max(h_raw[a, i], h_raw[c, i])
            h_raw[a, i] = v
            h[a, i] = _np_max(v, h_floor)
    for a, c in ((0, 1), (nx - 1, nx - 2)):
        for j in range(ny):
            v = _np_max(h_raw[j, a], h_raw[j, c])
            h_raw[j, a] = v
            h[j, a] = _np_max(v, h_floor)


@njit(cache=True, parallel=True)
def _lumped_diag(diag, cvec, rho, interior, out):
    """out = diag + cvec[i] rho interior: the EIN diagonal with the far field lumped (solve_reynolds'
    diag_s), in numpy's order of operations."""
    ny, nx = diag.shape
    for j in prange(ny):
        for i in range(nx):
            out[j, i] = diag[j, i] + (cvec[i] * rho[j, i]) * (1.0 if interior[j, i] else 0.0)


@njit(cache=True)
def _pressurised_extent(p, pcav):
    """(the most nodes above pcav on one x-line, on one y-column)."""
    ny, nx = p.shape
    col = np.zeros(nx, dtype=np.int64)
    ex = 0
    for j in range(ny):
        n = 0
        for i in range(nx):
            if p[j, i] > pcav:
                n += 1
                col[i] += 1
        ex = max(ex, n)
    ey = 0
    for i in range(nx):
        ey = max(ey, col[i])
    return ex, ey


@njit(cache=True)
def _couette_weights(i, nx, u, dx, ms, ws):
    """Indices/weights of the upwind d/dx at node i; returns their count."""
    if u >= 0.0:
        if i >= 2:
            ms[0] = i; ws[0] = 1.5 / dx
            ms[1] = i - 1; ws[1] = -2.0 / dx
            ms[2] = i - 2; ws[2] = 0.5 / dx
            return 3
        ms[0] = i; ws[0] = 1.0 / dx
        ms[1] = i - 1; ws[1] = -1.0 / dx
        return 2
    if i <= nx - 3:
        ms[0] = i; ws[0] = -1.5 / dx
        ms[1] = i + 1; ws[1] = 2.0 / dx
        ms[2] = i + 2; ws[2] = -0.5 / dx
        return 3
    ms[0] = i + 1; ws[0] = 1.0 / dx
    ms[1] = i; ws[1] = -1.0 / dx
    return 2


@njit(cache=True)
def _couette_self_weights(nx, u, dx, out):
    """out[i] = weight of node i in its own upwind d/dx stencil (from _couette_weights)."""
    ms = np.empty(3, dtype=np.int64)
    ws = np.empty(3)
    for i in range(nx):
        out[i] = 0.0
        nm = _couette_weights(i, nx, u, dx, ms, ws)
        for q in range(nm):
            if ms[q] == i:
                out[i] += ws[q]


@njit(cache=True)
def _upwind_line(gj, u, dx, c):
    """c[i] = the upwind d/dx of line gj at its interior nodes i = 1..nx-2 (_couette_weights'
    stencils, the 3-node one unrolled: the same sums in the same order, without a call and a
    branch per node)."""
    nx = gj.shape[0]
    if nx < 3:
        return
    if u >= 0.0:
        c[1] = 0.0
        c[1] += (1.0 / dx) * gj[1]
        c[1] += (-1.0 / dx) * gj[0]
        w0, w1, w2 = 1.5 / dx, -2.0 / dx, 0.5 / dx
        for i in range(2, nx - 1):
            ci = 0.0
            ci += w0 * gj[i]
            ci += w1 * gj[i - 1]
            ci += w2 * gj[i - 2]
            c[i] = ci
        return
    w0, w1, w2 = -1.5 / dx, 2.0 / dx, -0.5 / dx
    for i in range(1, nx - 2):
        ci = 0.0
        ci += w0 * gj[i]
        ci += w1 * gj[i + 1]
        ci += w2 * gj[i + 2]
        c[i] = ci
    i = nx - 2
    c[i] = 0.0
    c[i] += (1.0 / dx) * gj[i + 1]
    c[i] += (-1.0 / dx) * gj[i]


@njit(cache=True, parallel=True)
def _residual(p, g, gp, Axf, Ayf, u, dx, dy, dtinv, F):
    ny, nx = p.shape
    idx2 = 1.0 / (dx * dx)
    idy2 = 1.0 / (dy * dy)
    for j in prange(ny):
        Fj = F[j]
        if j == 0 or j == ny - 1:
            Fj[:] = 0.0
            continue
        c = np.empty(nx)
        _upwind_line(g[j], u, dx, c)
        Fj[0] = 0.0
        Fj[nx - 1] = 0.0
        for i in range(1, nx - 1):
            pc = p[j, i]
            pois = (Axf[j, i] * (p[j, i + 1] - pc) - Axf[j, i - 1] * (pc - p[j, i - 1])) * idx2 \
                + (Ayf[j, i] * (p[j + 1, i] - pc) - Ayf[j - 1, i] * (pc - p[j - 1, i])) * idy2
            Fj[i] = -pois + u * c[i] + dtinv * (g[j, i] - gp[j, i])


@njit(cache=True, parallel=True)
def _assemble(Axf, Ayf, rho, drho, h, hs, K, r, u, dx, dy, dtinv, b, B0, ym, yp, diag, pois_only=False):
    """Unmasked EIN Jacobian rows of the interior nodes (identity rows on the edges): the line
    bands B0 and the coupling to lines j - 1, j + 1, which is the Poiseuille y-flux alone (the
    EIN near field and the Couette stencil run along x): one coefficient each, ym and yp.

    ``pois_only``: the Poiseuille operator alone - the whole Jacobian when the Couette and
    squeeze terms have no pressure derivative (rigid, incompressible: drho = 0, K = 0)."""
    ny, nx = rho.shape
    idx2 = 1.0 / (dx * dx)
    idy2 = 1.0 / (dy * dy)
    nb = 2 * b + 1
    # nodes b <= i <= nx - 1 - b (b = r + 2: the 3 upwind taps d and their near fields are
    # inside the grid and the band): the Couette near-field entries from a table, T[q, k] =
    # u ws_q K[k - b - d_q + r], as in _newton_bands (1800x180: a bench solve's 7 assemblies,
    # 3 of them with these entries, 38 -> 21 ms; N=8 /tmp/s25/prof.py)
    fast = (not pois_only) and b == r + 2 and nx >= 2 * b + 1
    T = np.zeros((3, nb))
    cw = np.zeros(3)
    dq = np.zeros(3, dtype=np.int64)
    if fast:
        msi = np.empty(3, dtype=np.int64)
        wsi = np.empty(3)
        ic = 2 if u >= 0.0 else nx - 3
        _couette_weights(ic, nx, u, dx, msi, wsi)
        for q in range(3):
            dq[q] = msi[q] - ic
            cw[q] = u * wsi[q]
            for k in range(nb):
                kk = k - b - dq[q] + r
                if kk >= 0 and kk <= 2 * r:
                    T[q, k] = cw[q] * K[kk]
    d0, d1, d2 = dq[0], dq[1], dq[2]
    for j in prange(ny):
        ms = np.empty(3, dtype=np.int64)
        ws = np.empty(3)
        for i in range(nx):
            for k in range(nb):
                B0[j, i, k] = 0.0
            ym[j, i] = 0.0
            yp[j, i] = 0.0
            if i == 0 or i == nx - 1 or j == 0 or j == ny - 1:
                B0[j, i, b] = 1.0
                diag[j, i] = 1.0
                continue
            B0[j, i, b] += (Axf[j, i] + Axf[j, i - 1]) * idx2 + (Ayf[j, i] + Ayf[j - 1, i]) * idy2
            B0[j, i, b + 1] -= Axf[j, i] * idx2
            B0[j, i, b - 1] -= Axf[j, i - 1] * idx2
            yp[j, i] = -Ayf[j, i] * idy2
            ym[j, i] = -Ayf[j - 1, i] * idy2
            if pois_only:
                diag[j, i] = B0[j, i, b]
                continue
            if fast and i >= b and i <= nx - 1 - b:
                r0 = rho[j, i + d0]
                r1 = rho[j, i + d1]
                r2 = rho[j, i + d2]
                for k in range(nb):
                    B0[j, i, k] += T[0, k] * r0 + T[1, k] * r1 + T[2, k] * r2
                B0[j, i, d0 + b] += cw[0] * drho[j, i + d0] * h[j, i + d0]
                B0[j, i, d1 + b] += cw[1] * drho[j, i + d1] * h[j, i + d1]
                B0[j, i, d2 + b] += cw[2] * drho[j, i + d2] * h[j, i + d2]
            else:
                nm = _couette_weights(i, nx, u, dx, ms, ws)
                for q in range(nm):
                    m = ms[q]
                    coef = u * ws[q]
                    off = m - i
                    if off >= -b and off <= b:
                        B0[j, i, off + b] += coef * drho[j, m] * h[j, m]
                    for s in range(-r, r + 1):
                        n = m + s
                        off = n - i
                        if n >= 0 and n < nx and off >= -b and off <= b:
                            B0[j, i, off + b] += coef * rho[j, m] * K[s + r]
            if dtinv != 0.0:
                B0[j, i, b] += dtinv * drho[j, i] * hs[j, i]
                for s in range(-r, r + 1):
                    n = i + s
                    if n >= 0 and n < nx and s >= -b and s <= b:
                        B0[j, i, s + b] += dtinv * rho[j, i] * K[s + r]
            diag[j, i] = B0[j, i, b]


@njit(cache=True, parallel=True)
def _phi_rows(p, F, diag_s, interior, pcav, rows):
    """Row maxima for the residual measure: rows[j] = (max |min(p - p_cav, F / J_ii)| over the
    interior nodes, max p, count of non-finite F)."""
    ny, nx = p.shape
    for j in prange(ny):
        a = 0.0
        pm = -np.inf
        bad = 0.0
        for i in range(nx):
            pv = p[j, i]
            if pv > pm:
                pm = pv
            f = F[j, i]
            if not np.isfinite(f):
                bad += 1.0
            if interior[j, i]:
                v = min(pv - pcav, f / diag_s[j, i])
                v = abs(v)
                if v > a:
                    a = v
        rows[j, 0] = a
        rows[j, 1] = pm
        rows[j, 2] = bad


@njit(cache=True, parallel=True)
def _active_set(ps, Fs, F, diag_s, interior, pcav, fixed, dpA, fmax):
    """Semismooth active set: fixed = not interior or p - p_cav < F / J_ii (at the swept state
    ps, Fs); dpA = the step p_cav - ps on the fixed interior nodes (0 elsewhere); fmax[j] =
    max |F| / J_ii over the free nodes of line j (F before the sweep; the reference of the
    rigid path's linear tolerance, see _Multigrid.solve)."""
    ny, nx = ps.shape
    for j in prange(ny):
        a = 0.0
        for i in range(nx):
            f = (not interior[j, i]) or (ps[j, i] - pcav < Fs[j, i] / diag_s[j, i])
            fixed[j, i] = f
            if f:
                dpA[j, i] = pcav - ps[j, i] if interior[j, i] else 0.0
            else:
                dpA[j, i] = 0.0
                v = abs(F[j, i]) / diag_s[j, i]
                if v > a:
                    a = v
        fmax[j] = a


@njit(cache=True, parallel=True)
def _take_step(p, dp, om, pcav, amb, interior, fixed, keep, p_new, rows):
    """p_new = max(p + om dp, p_cav) (p = ambient off the interior), and on the free interior
    nodes (``fixed`` False) at least p_cav + keep (p - p_cav) (keep = 0: the plain projection);
    rows[j] = (max |p_new - p|, max p_new) of line j."""
    ny, nx = p.shape
    for j in prange(ny):
        a = 0.0
        pm = -np.inf
        for i in range(nx):
            if interior[j, i]:
                v = p[j, i] + om * dp[j, i]
                lo = pcav
                if keep > 0.0 and not fixed[j, i] and p[j, i] > pcav:
                    lo = pcav + keep * (p[j, i] - pcav)
                if v < lo:
                    v = lo
            else:
                v = amb
            d = abs(v - p[j, i])
            if d > a:
                a = d
            if v > pm:
                pm = v
            p_new[j, i] = v
        rows[j, 0] = a
        rows[j, 1] = pm


@njit(cache=True, inline="always")
def _masked_node(fixed, b, B0u, ymu, ypu, B0, ym, yp, mask, j, i):
    """Node (j, i)'s row of _masked_copy."""
    ny, nx, nb = B0.shape
    if fixed[j, i]:
        mask[j, i] = 0.0
        for k in range(nb):
            B0[j, i, k] = 0.0
        B0[j, i, b] = 1.0
        ym[j, i] = 0.0
        yp[j, i] = 0.0
        return
    mask[j, i] = 1.0
    for k in range(nb):
        col = i + k - b
        B0[j, i, k] = B0u[j, i, k] if col >= 0 and col < nx and not fixed[j, col] else 0.0
    ym[j, i] = ymu[j, i] if j > 0 and not fixed[j - 1, i] else 0.0
    yp[j, i] = ypu[j, i] if j < ny - 1 and not fixed[j + 1, i] else 0.0


@njit(cache=True, parallel=True)
def _masked_copy(fixed, b, B0u, ymu, ypu, B0, ym, yp, mask):
    """B0, ym, yp = the unmasked rows B0u, ymu, ypu (_assemble) with the fixed nodes taken out:
    identity rows on them, and no coupling to them from the free rows; mask = 1 on the free
    nodes, 0 on the fixed ones."""
    ny, nx, nb = B0.shape
    for j in prange(ny):
        for i in range(nx):
            _masked_node(fixed, b, B0u, ymu, ypu, B0, ym, yp, mask, j, i)


@njit(cache=True, parallel=True)
def _masked_update(fixed, changed, b, B0u, ymu, ypu, B0, ym, yp, mask):
    """_masked_copy after a change of the active set (``changed``: where fixed differs from the
    set of the last copy), with the unmasked rows unchanged since: only the rows that read a
    changed node (the node itself, its line neighbours within b, the nodes beside it on the
    lines j - 1 and j + 1) are written again."""
    ny, nx, nb = B0.shape
    for j in prange(ny):
        j0, j1 = max(j - 1, 0), min(j + 1, ny - 1)
        near = False
        for jj in range(j0, j1 + 1):
            for i in range(nx):
                if changed[jj, i]:
                    near = True
                    break
            if near:
                break
        if not near:
            continue
        for i in range(nx):
            hit = (j > 0 and changed[j - 1, i]) or (j < ny - 1 and changed[j + 1, i])
            if not hit:
                for col in range(max(i - b, 0), min(i + b, nx - 1) + 1):
                    if changed[j, col]:
                        hit = True
                        break
            if hit:
                _masked_node(fixed, b, B0u, ymu, ypu, B0, ym, yp, mask, j, i)


@njit(cache=True, parallel=True)
def _source(p, g, gp, u, dx, dtinv, S):
    """Couette + squeeze part of the residual (no Poiseuille)."""
    ny, nx = p.shape
    for j in prange(ny):
        Sj = S[j]
        if j == 0 or j == ny - 1:
            Sj[:] = 0.0
            continue
        c = np.empty(nx)
        _upwind_line(g[j], u, dx, c)
        Sj[0] = 0.0
        Sj[nx - 1] = 0.0
        for i in range(1, nx - 1):
            Sj[i] = u * c[i] + dtinv * (g[j, i] - gp[j, i])


@njit(cache=True, parallel=True)
def _front_extend(p, pc, F, S, Axf, dx, out):
    """Mark cavitated nodes within the predicted distance of a Reynolds boundary."""
    ny, nx = p.shape
    for j in prange(ny):
        for i in range(nx):
            out[j, i] = False
        if j == 0 or j == ny - 1:
            continue
        for i in range(1, nx - 1):
            if p[j, i] <= pc:
                continue
            for sgn in (-1, 1):
                nb = i + sgn
                if nb <= 0 or nb >= nx - 1 or p[j, nb] > pc or S[j, nb] <= 0.0 or F[j, nb] >= 0.0:
                    continue
                A = Axf[j, i] if sgn > 0 else Axf[j, i - 1]
                a = S[j, nb] / (2.0 * A)
                m = int(math.floor(math.sqrt((p[j, i] - pc) / a) / dx))
                m = min(m, nx)
                k = nb
                for _ in range(m):
                    if k <= 0 or k >= nx - 1:
                        break
                    out[j, k] = True
                    k += sgn


@njit(cache=True)
def _bs_pair(a1, d1, c1, q1, f1, z1, a2, d2, c2, q2, f2, z2):
    """Brennan-Schwartz projected Thomas algorithm on two tridiagonal lines at once (their
    chains interleaved, see _line_pair): sub-diagonal a, diagonal d, super-diagonal c,
    right-hand side q (d and q are overwritten): elimination from the last node (upstream) to
    the first, back-substitution from the first (downstream) with z = max(z, 0) on the free
    nodes f.  The eliminated diagonal is kept as its inverse (d is overwritten by it), so the
    back-substitution's chain of dependent operations has no division (one line at a time
    then: 1.54 -> 0.94 ms for 90 lines of 1800 nodes on 2 threads, the same numbers to 3e-16,
    /tmp/s25/bs.py)."""
    n = d1.shape[0]
    dn1 = d1[n - 1]
    dn2 = d2[n - 1]
    inv1 = 1.0 / (dn1 if dn1 != 0.0 else 1e-300)
    inv2 = 1.0 / (dn2 if dn2 != 0.0 else 1e-300)
    d1[n - 1] = inv1
    d2[n - 1] = inv2
    qn1 = q1[n - 1]
    qn2 = q2[n - 1]
    for i in range(n - 2, -1, -1):
        m1 = c1[i] * inv1
        m2 = c2[i] * inv2
        di1 = d1[i] - m1 * a1[i + 1]
        di2 = d2[i] - m2 * a2[i + 1]
        qn1 = q1[i] - m1 * qn1
        qn2 = q2[i] - m2 * qn2
        q1[i] = qn1
        q2[i] = qn2
        inv1 = 1.0 / (di1 if di1 != 0.0 else 1e-300)
        inv2 = 1.0 / (di2 if di2 != 0.0 else 1e-300)
        d1[i] = inv1
        d2[i] = inv2
    zp1 = zp2 = 0.0
    for i in range(n):
        v1 = (q1[i] - a1[i] * zp1) * d1[i]
        v2 = (q2[i] - a2[i] * zp2) * d2[i]
        if f1[i] and v1 < 0.0:
            v1 = 0.0
        if f2[i] and v2 < 0.0:
            v2 = 0.0
        z1[i] = v1
        z2[i] = v2
        zp1 = v1
        zp2 = v2


@njit(cache=True)
def _lcp_line_system(B0, ym, yp, F, p, pcav, free_ok, dP, j, a, d, c, q):
    """Line j's linearised complementarity system of _lcp_lines in z = p + dP - pcav."""
    ny, nx = p.shape
    for i in range(nx):
        z0 = p[j, i] - pcav
        if not free_ok[j, i]:
            a[i] = 0.0
            d[i] = 1.0
            c[i] = 0.0
            q[i] = z0
            continue
        g = F[j, i]
        if j > 0:
            g += ym[j, i] * dP[j - 1, i]
        if j < ny - 1:
            g += yp[j, i] * dP[j + 1, i]
        a[i] = B0[j, i, 0] if i > 0 else 0.0
        d[i] = B0[j, i, 1]
        c[i] = B0[j, i, 2] if i < nx - 1 else 0.0
        s = d[i] * z0 - g
        if i > 0:
            s += a[i] * (p[j, i - 1] - pcav)
        if i < nx - 1:
            s += c[i] * (p[j, i + 1] - pcav)
        q[i] = s


@njit(cache=True, parallel=True)
def _lcp_lines(B0, ym, yp, F, p, pcav, free_ok, up_high, color, dP):
    """Projected x-line relaxation of the linearised complementarity problem (tridiagonal
    line Jacobian, b = 1) on the lines j = color, color + 2, ... (in parallel, two at a time).

    Line j solves ``z >= 0, G(z) = F_j + B0_j (z - z0) + ym_j dP_{j-1} + yp_j dP_{j+1} >= 0,
    z G(z) = 0`` for z = p + dP - pcav (nodes with ``free_ok`` False keep dP = 0) by the
    Brennan-Schwartz projected Thomas algorithm: elimination from the upstream end of the
    line (``up_high``: u < 0, upstream at high x), back-substitution from the downstream end
    with the projection z = max(z, 0).  Exact for a line with one free (pressurised) part
    reaching upstream of one cavitated part (Jaillet, Lamberton & Lapeyre 1990, Acta Appl.
    Math. 21: 263-289), as a Reynolds-boundary tail is; otherwise an approximation that the
    outer semismooth Newton iteration corrects.  Writes dP on the lines of this colour."""
    ny, nx = p.shape
    nl = (ny - color + 1) // 2
    for jp in prange((nl + 1) // 2):
        j1, j2 = _line_pair(color, jp, ny)
        sys1 = np.empty((5, nx))  # a, d, c, q, z of each line
        sys2 = np.empty((5, nx))
        _lcp_line_system(B0, ym, yp, F, p, pcav, free_ok, dP, j1, sys1[0], sys1[1], sys1[2], sys1[3])
        _lcp_line_system(B0, ym, yp, F, p, pcav, free_ok, dP, j2, sys2[0], sys2[1], sys2[2], sys2[3])
        f1, f2 = free_ok[j1], free_ok[j2]
        if up_high:
            _bs_pair(sys1[0], sys1[1], sys1[2], sys1[3], f1, sys1[4], sys2[0], sys2[1], sys2[2], sys2[3], f2, sys2[4])
        else:  # the same elimination on the mirrored lines (sub- and super-diagonal swap)
            _bs_pair(sys1[2, ::-1], sys1[1, ::-1], sys1[0, ::-1], sys1[3, ::-1], f1[::-1], sys1[4, ::-1],
                     sys2[2, ::-1], sys2[1, ::-1], sys2[0, ::-1], sys2[3, ::-1], f2[::-1], sys2[4, ::-1])
        for i in range(nx):
            dP[j1, i] = sys1[4, i] - (p[j1, i] - pcav)
            dP[j2, i] = sys2[4, i] - (p[j2, i] - pcav)


@njit(cache=True, inline="always")  # (a call per node: no array reference counting)
def _dh_node(dh, rho, j, i, nx, u, dx, dtinv, ms, ws):
    """dF/dh . dh at node (j, i) (Couette + squeeze film derivative)."""
    nm = _couette_weights(i, nx, u, dx, ms, ws)
    c = 0.0
    for q in range(nm):
        c += ws[q] * rho[j, ms[q]] * dh[j, ms[q]]
    return u * c + dtinv * rho[j, i] * dh[j, i]


@njit(cache=True, parallel=True)
def _apply_dh(dh, rho, u, dx, dtinv, mask, out):
    """out = dF/dh . dh (Couette + squeeze film derivative), rows of free nodes only.  (The
    solver applies it within the bands of _newton_bands; test_reynolds builds its reference
    Jacobian with it.)"""
    ny, nx = dh.shape
    for j in prange(ny):
        ms = np.empty(3, dtype=np.int64)
        ws = np.empty(3)
        for i in range(nx):
            if mask[j, i] == 0.0:
                out[j, i] = 0.0
                continue
            out[j, i] = _dh_node(dh, rho, j, i, nx, u, dx, dtinv, ms, ws)


@njit(cache=True)
def _dharm(a1, a2, d1, d2):
    """Change of the harmonic mean 2 a1 a2 / (a1 + a2) for changes d1, d2 of a1, a2."""
    s = a1 + a2
    if s <= 0.0:
        return 0.0
    return 2.0 * (a2 * a2 * d1 + a1 * a1 * d2) / (s * s)


@njit(cache=True, parallel=True)
def _apply_dcoef(p, A, dA, dx, dy, mask, out):
    """out = dF/dA . dA: the Poiseuille part of the Reynolds residual under a change dA of the
    node conductances A = rho h^3 / (12 eta) (through the film and the density), at the
    pressure p; rows of free nodes only.  (The solver applies it as a stencil within the bands
    of _newton_bands; the tests' reference.)"""
    ny, nx = p.shape
    idx2 = 1.0 / (dx * dx)
    idy2 = 1.0 / (dy * dy)
    for j in prange(ny):
        for i in range(nx):
            if mask[j, i] == 0.0 or i == 0 or i == nx - 1 or j == 0 or j == ny - 1:
                out[j, i] = 0.0
                continue
            pc = p[j, i]
            s = (_dharm(A[j, i], A[j, i + 1], dA[j, i], dA[j, i + 1]) * (p[j, i + 1] - pc)
                 - _dharm(A[j, i - 1], A[j, i], dA[j, i - 1], dA[j, i]) * (pc - p[j, i - 1])) * idx2 \
                + (_dharm(A[j, i], A[j + 1, i], dA[j, i], dA[j + 1, i]) * (p[j + 1, i] - pc)
                   - _dharm(A[j - 1, i], A[j, i], dA[j - 1, i], dA[j, i]) * (pc - p[j - 1, i])) * idy2
            out[j, i] = -s


@njit(cache=True, inline="always")  # (a call per node: no array reference counting)
def _conv_node(v, K, r, j, i, nx):
    """sum_q K[q + r] v[j, i + q], |q| <= r (the EIN near field at node (j, i))."""
    s = 0.0
    for q in range(-r, r + 1):
        n = i + q
        if n >= 0 and n < nx:
            s += K[q + r] * v[j, n]
    return s


@njit(cache=True, parallel=True)
def _line_conv(v, K, r, out):
    """out = K_EIN * v along each x-line.  (Cancelled in _newton_bands; the tests' reference.)"""
    ny, nx = v.shape
    for j in prange(ny):
        for i in range(nx):
            out[j, i] = _conv_node(v, K, r, j, i, nx)


@njit(cache=True, parallel=True)
def _conductance_terms(rho, h, eta, drho, A, A3h, cA):
    """The node conductances A = rho h^3 / (12 eta) (0 where the viscosity overflowed: a closed
    node) and the coefficients of their change, dA = A3h w + cA v (_NewtonOperator): A3h =
    3 A / h, cA = A drho / rho.  One pass instead of numpy's power, divisions and temporaries:
    18.0 -> 5.7 ms at 1800x180 (/tmp/s23/ct.py).  The film cubed by numba's integer power, as
    _faces has it, not by ``** 3.0`` (a pow call a node): 4.3 -> 0.3 ms (/tmp/s28/ct.py), the
    bench-like solves the same bit for bit (/tmp/s27/bits.py).  (In session 23 an ``h*h*h``
    changed the last bits and the path of test_floating_outer's fragile lead-in solves with
    one-iteration GMRES; that test has room above the cap since.)"""
    ny, nx = rho.shape
    for j in prange(ny):
        for i in range(nx):
            hh = h[j, i]
            a = rho[j, i] * hh ** 3 / (12.0 * eta[j, i])  # (as _faces: the same bits as its nodes')
            if not np.isfinite(a):
                a = 0.0
            A[j, i] = a
            A3h[j, i] = 3.0 * a / hh
            cA[j, i] = a * (drho[j, i] / rho[j, i])


@njit(cache=True, inline="always")
def _harm_weights(a1, a2):
    """Weights (of d1, of d2) of the change of the harmonic mean 2 a1 a2 / (a1 + a2) for
    changes d1, d2 of a1, a2 (_dharm = w1 d1 + w2 d2)."""
    s = a1 + a2
    if s <= 0.0:
        return 0.0, 0.0
    q = 2.0 / (s * s)
    return q * a2 * a2, q * a1 * a1


@njit(cache=True, parallel=True)
def _newton_bands(B0, ym, yp, b, K, r, rho, u, dx, dy, dtinv, mask, p, A3h, cA, A, G0, Gm, Gp, W0, Wm, Wp):
    """The Newton operator as two banded operators, J v = G v + W w(v) (_NewtonOperator), from
    the masked EIN rows B0, ym, yp of the fine level:

        G = J_EIN - dF/dh_C K_EIN + dF/dA diag(cA),     W = dF/dh_C + dF/dA diag(A3h),

    with dF/dh_C the Couette and squeeze film derivative (upwind taps i..i -/+ 2 along x,
    rho at the tap) and dF/dA the Poiseuille term's change with the node conductances (the
    harmonic-mean faces: a 5-point stencil weighted by the pressure differences).  The EIN near
    field cancels in G: what is left reaches 2 nodes along x (G0, W0: offsets -2..2) and the
    neighbour lines (Gm, Gp, Wm, Wp).  Rows of fixed nodes: B0's identity in G, zero in W.
    For vectors that vanish on the fixed nodes, as GMRES's do: the masked rows B0 do not couple
    to them, and of the near field subtracted, the entries beyond 2 nodes are dropped."""
    ny, nx = p.shape
    idx2 = 1.0 / (dx * dx)
    idy2 = 1.0 / (dy * dy)
    # interior nodes (2 <= i <= nx - 3): the 3 upwind taps d = m - i and their near-field
    # entries T[q, off] = u ws_q K[off - d_q + r] at the band offsets off = -2..2
    msi = np.empty(3, dtype=np.int64)
    wsi = np.empty(3)
    ic = 2 if u >= 0.0 else nx - 3
    _couette_weights(ic, nx, u, dx, msi, wsi)
    T = np.zeros((3, 5))
    dq = np.empty(3, dtype=np.int64)
    for q in range(3):
        dq[q] = msi[q] - ic
        for off in range(-2, 3):
            kk = off - dq[q] + r
            if kk >= 0 and kk <= 2 * r:
                T[q, off + 2] = u * wsi[q] * K[kk]
    d0, d1, d2 = dq[0], dq[1], dq[2]
    for j in prange(ny):
        ms = np.empty(3, dtype=np.int64)
        ws = np.empty(3)
        g = np.empty(5)  # (the row in double precision, stored once: the bands may be float32)
        wrow = np.empty(5)
        B0j = B0[j]; G0j = G0[j]; W0j = W0[j]; rj = rho[j]; pj = p[j]; Aj = A[j]
        for i in range(nx):
            bi = B0j[i]
            g[0] = bi[b - 2]; g[1] = bi[b - 1]; g[2] = bi[b]; g[3] = bi[b + 1]; g[4] = bi[b + 2]
            wrow[0] = 0.0; wrow[1] = 0.0; wrow[2] = 0.0; wrow[3] = 0.0; wrow[4] = 0.0
            gm = ym[j, i]
            gp = yp[j, i]
            wm = 0.0
            wp = 0.0
            if not (mask[j, i] == 0.0 or i == 0 or i == nx - 1 or j == 0 or j == ny - 1):
                if i >= 2 and i <= nx - 3:
                    r0 = rj[i + d0]
                    r1 = rj[i + d1]
                    r2 = rj[i + d2]
                    wrow[d0 + 2] += u * r0 * wsi[0]
                    wrow[d1 + 2] += u * r1 * wsi[1]
                    wrow[d2 + 2] += u * r2 * wsi[2]
                    for k in range(5):
                        g[k] -= T[0, k] * r0 + T[1, k] * r1 + T[2, k] * r2
                    nm = 0
                else:
                    nm = _couette_weights(i, nx, u, dx, ms, ws)
                for q in range(nm):
                    d = ms[q] - i
                    cr = u * ws[q] * rj[ms[q]]
                    wrow[d + 2] += cr
                    lo = max(-2, d - r, -i)
                    hi = min(2, d + r, nx - 1 - i)
                    for off in range(lo, hi + 1):
                        g[off + 2] -= cr * K[off - d + r]
                if dtinv != 0.0:
                    cr = dtinv * rj[i]
                    wrow[2] += cr
                    for t in range(max(-2, -r, -i), min(2, r, nx - 1 - i) + 1):
                        g[t + 2] -= cr * K[t + r]
                pc = pj[i]
                gE = (pj[i + 1] - pc) * idx2
                gW = (pc - pj[i - 1]) * idx2
                gN = (p[j + 1, i] - pc) * idy2
                gS = (pc - p[j - 1, i]) * idy2
                lE, rE = _harm_weights(Aj[i], Aj[i + 1])
                lW, rW = _harm_weights(Aj[i - 1], Aj[i])
                lN, rN = _harm_weights(Aj[i], A[j + 1, i])
                lS, rS = _harm_weights(A[j - 1, i], Aj[i])
                sc = -(gE * lE - gW * rW + gN * lN - gS * rS)
                se = -gE * rE
                sw = gW * lW
                sn = -gN * rN
                ss = gS * lS
                g[2] += sc * cA[j, i]
                g[3] += se * cA[j, i + 1]
                g[1] += sw * cA[j, i - 1]
                gp += sn * cA[j + 1, i]
                gm += ss * cA[j - 1, i]
                wrow[2] += sc * A3h[j, i]
                wrow[3] += se * A3h[j, i + 1]
                wrow[1] += sw * A3h[j, i - 1]
                wp = sn * A3h[j + 1, i]
                wm = ss * A3h[j - 1, i]
            for k in range(5):
                G0j[i, k] = g[k]
                W0j[i, k] = wrow[k]
            Gm[j, i] = gm
            Gp[j, i] = gp
            Wm[j, i] = wm
            Wp[j, i] = wp


@njit(cache=True, parallel=True)
def _newton_apply(G0, Gm, Gp, W0, Wm, Wp, v, w, out):
    """out = G v + W w (_newton_bands)."""
    ny, nx = v.shape
    for j in prange(ny):
        jm = max(j - 1, 0)
        jp = min(j + 1, ny - 1)
        fm = 1.0 if j > 0 else 0.0
        fp = 1.0 if j < ny - 1 else 0.0
        for i in range(nx):
            s = fm * (Gm[j, i] * v[jm, i] + Wm[j, i] * w[jm, i]) + fp * (Gp[j, i] * v[jp, i] + Wp[j, i] * w[jp, i])
            if i >= 2 and i < nx - 2:
                for k in range(5):
                    s += G0[j, i, k] * v[j, i + k - 2] + W0[j, i, k] * w[j, i + k - 2]
            else:
                for k in range(5):
                    c = i + k - 2
                    if c >= 0 and c < nx:
                        s += G0[j, i, k] * v[j, c] + W0[j, i, k] * w[j, c]
            out[j, i] = s


# ============================================================================ multigrid
# Serial twins of the parallel kernels for small levels: a parallel region costs a thread
# hand-off, which dominates on the smallest levels (and on a loaded machine).  From 4000 nodes
# the parallel kernels win on 2 threads: a V-cycle of the warm rigid bench solve takes 14.9 ms at
# 1800x180 with all 7 levels parallel, 17.5 ms with those of 23 lines and fewer serial (the
# threshold was 60000; 450x45: 1.7 -> 1.0 ms, 900x90: 6.5 -> 3.9 ms), and bench/solver.py's cold
# elastic solves take 4.3-4.6 s instead of 5.8-5.9 s at 450x45, 18.1-21.1 s instead of 21.6-24.5
# s at 900x90 (with BLAS at one thread, see _one_blas_thread: without that, 4000 made the 450x45
# one slower, 9.0-9.4 s).  With NUMBA_NUM_THREADS=1, as the co-simulation's side processes run,
# either twin takes the same time.  Same arithmetic either way (the twins share one source).
_PAR_MIN_NODES = 4_000


def _serial_twin(kernel):
    """A serial njit copy of a parallel kernel, cached under its own name.

    numba's on-disk cache keys a function by its qualified name, source line, signature and
    bytecode, not by the ``parallel`` option: a twin compiled from the same function object
    shares the parallel kernel's cache entry, and every later process loaded one compiled
    version for both (measured: the 'parallel' 1800x180 zebra sweep ran on one thread, 127 ms
    per 100 half sweeps with 1 or 2 threads, 71 ms freshly compiled with 2)."""
    f = kernel.py_func
    g = types.FunctionType(f.__code__, f.__globals__, f.__name__ + "_s", f.__defaults__, f.__closure__)
    g.__qualname__ = f.__qualname__ + "_s"
    g.__module__ = f.__module__
    # (the same arithmetic: the kernel's fastmath flags, e.g. fused multiply-adds, carry over)
    return njit(cache=True, fastmath=kernel.targetoptions.get("fastmath", False))(g)


_zebra_sweep_s = _serial_twin(_zebra_sweep)
_residual_op_s = _serial_twin(_residual_op)
_restrict_s = _serial_twin(_restrict)
_prolong_add_s = _serial_twin(_prolong_add)
_galerkin_s = _serial_twin(_galerkin)
_interp_weights_s = _serial_twin(_interp_weights)
_y_operator_s = _serial_twin(_y_operator)
_galerkin_y_s = _serial_twin(_galerkin_y)
_factor_lines_s = _serial_twin(_factor_lines)
_faces_s = _serial_twin(_faces)
_film_s = _serial_twin(_film)
_lumped_diag_s = _serial_twin(_lumped_diag)
_residual_s = _serial_twin(_residual)
_assemble_s = _serial_twin(_assemble)
_masked_copy_s = _serial_twin(_masked_copy)
_masked_update_s = _serial_twin(_masked_update)
_source_s = _serial_twin(_source)
_front_extend_s = _serial_twin(_front_extend)
_newton_bands_s = _serial_twin(_newton_bands)
_conductance_terms_s = _serial_twin(_conductance_terms)
_newton_apply_s = _serial_twin(_newton_apply)
_lcp_lines_s = _serial_twin(_lcp_lines)
_zebra_sweep_tri_s = _serial_twin(_zebra_sweep_tri)
_residual_op_tri_s = _serial_twin(_residual_op_tri)
_zebra_sweep_yd_s = _serial_twin(_zebra_sweep_yd)
_factor_lines_yd_s = _serial_twin(_factor_lines_yd)
_phi_rows_s = _serial_twin(_phi_rows)
_active_set_s = _serial_twin(_active_set)
_take_step_s = _serial_twin(_take_step)
_residual_op_yd_s = _serial_twin(_residual_op_yd)
_max_scaled_rows_s = _serial_twin(_max_scaled_rows)


class _Level:
    """One multigrid level: the operator's line bands B0 and its couplings Bm, Bp to the lines
    j - 1, j + 1, masked (identity rows on the fixed nodes, mask = 0 there), and the lines'
    factors.  The fine level (``fine``) couples its lines by one coefficient per node, ym and
    yp (the assembled Jacobian's Poiseuille y-flux, see _assemble), and also holds the unmasked
    rows (B0u, ymu, ypu) that _assemble writes and _masked_copy masks into B0, ym, yp; Bm, Bp
    are then (ny, nx, 1) views of ym, yp (for _galerkin).  Galerkin coarse levels have full
    (2b + 1)-bands in Bm, Bp."""
    __slots__ = ("B0", "Bm", "Bp", "mask", "W", "Lm", "piv", "ubw", "rhs", "e", "res", "ny", "par", "ym", "yp",
                 "yd", "B0u", "ymu", "ypu", "D", "U32", "L32", "plain", "pw0", "pw1", "ayd", "aym", "ayp")

    def __init__(self, ny, nx, b, fine=False):
        nb = 2 * b + 1
        self.ny = ny
        self.par = ny * nx >= _PAR_MIN_NODES
        self.B0 = np.zeros((ny, nx, nb))
        self.yd = fine
        if fine:
            self.ym = np.zeros((ny, nx))
            self.yp = np.zeros((ny, nx))
            self.Bm = self.ym.reshape(ny, nx, 1)
            self.Bp = self.yp.reshape(ny, nx, 1)
            self.B0u = np.zeros((ny, nx, nb))
            self.ymu = np.zeros((ny, nx))
            self.ypu = np.zeros((ny, nx))
        else:
            self.Bm = np.zeros((ny, nx, nb))
            self.Bp = np.zeros((ny, nx, nb))
            self.ym = self.yp = self.B0u = self.ymu = self.ypu = None
        self.mask = np.zeros((ny, nx))
        # the y-interpolation from the next coarser level (_interp_weights) and the level's
        # y-operator it is built from (_y_operator, _galerkin_y): allocated by the first coarse
        # set-up (_Multigrid._build_coarse; none on the coarsest level), which an elastic solve
        # on the two-level preconditioner never runs (the bench's: 46 MB of its traced peak)
        self.pw0 = self.pw1 = self.ayd = self.aym = self.ayp = None
        # factors of each line: Thomas (sub-diagonal, 1 / pivot, modified super-diagonal) when
        # b = 1, else banded LU with partial pivoting (band + fill)
        self.W = np.zeros((ny, nx, 3 if b == 1 else 3 * b + 1))
        self.Lm = np.zeros((ny, nx, max(b, 1)))
        self.piv = np.zeros((ny, nx), dtype=np.int64)
        self.ubw = np.zeros(ny, dtype=np.int64)  # upper bandwidth of each line's U (banded LU)
        # the fine level's compact single-precision factors of the lines without a row swap
        # (_factor_lines_yd; b > 1), which plain marks
        m = nx if (fine and 1 < b <= _PLAIN_B) else 1
        self.D = np.zeros((ny, m))
        self.U32 = np.zeros((ny, m, _PLAIN_B), dtype=np.float32)
        self.L32 = np.zeros((ny, m, _PLAIN_B), dtype=np.float32)
        self.plain = np.zeros(ny, dtype=np.bool_)
        self.rhs = np.zeros((ny, nx))
        self.e = np.zeros((ny, nx))
        self.res = np.zeros((ny, nx))


class _Multigrid:
    """y-semicoarsening Galerkin multigrid with zebra x-line Gauss-Seidel (private).

    The y-interpolation follows the operator (_interp_weights): a fine node on an odd line takes
    its two coarse parents' corrections in the proportion of its y-couplings to them, from the
    level's y-operator (the Poiseuille y-flux: _y_operator on the fine level, _galerkin_y below),
    not (1/2, 1/2).  A skirt's y-couplings rho h^3 / (12 eta) change by orders of magnitude
    across its circumferential profile, which linear interpolation takes as equal.  A warm rigid
    1800x180 bench state (/tmp/s29/mgwhere.py): the scaled residual of the first Newton system
    fell 7.6e-2, 9.8e-3, 1.5e-3, 2.5e-4 in cycles 1-4 linearly, 2.5e-2, 1.3e-3, 7.4e-5, 4.5e-6
    with the operator's weights; the warm bench solves take 3 V-cycles instead of 4 for it.
    (Weights from the whole operator's rows collapsed along x, BoxMG-like, failed: the masked
    x-couplings at a cavitation front, 2000 times the y-couplings at dx = 18 um against dy =
    0.83 mm, swamped the collapsed diagonals and left the coarse correction near nil; couplings
    normalised by their own sum treated a fixed neighbour line as no coupling, a Neumann edge.)"""

    def __init__(self, ny, nx, b, min_lines=3):
        self.b = b
        self.levels = [_Level(ny, nx, b, fine=True)]
        n = ny
        while n > min_lines:
            n = (n - 1) // 2 + 1
            self.levels.append(_Level(n, nx, b))
        self.coarse_stale = True  # (set-up by setup and the first V-cycle after it)

    @property
    def fine(self):
        return self.levels[0]

    def setup(self, coarse=True):
        """Factor the fine level (B0, ym, yp, mask already masked) and mark the coarse ones for
        a rebuild from it, done by the first V-cycle that needs them (``coarse=False`` keeps the
        previous coarse levels: a slightly stale coarse operator only slows the correction, the
        fine level defines the solution).  Lazily: an elastic Newton system preconditioned by
        the two-level correction (_CoarseElastic: fine sweeps only) runs no V-cycle, and its
        Galerkin products and coarse factors were a tenth of a warm 1800x180 solve."""
        b = self.b
        L0 = self.levels[0]
        if 1 < b <= _PLAIN_B:
            (_factor_lines_yd if L0.par else _factor_lines_yd_s)(L0.B0, b, L0.W, L0.Lm, L0.piv, L0.ubw, L0.D,
                                                                 L0.U32, L0.L32, L0.plain)
        else:  # (plain stays False: every line takes the general factors)
            (_factor_lines if L0.par else _factor_lines_s)(L0.B0, b, L0.W, L0.Lm, L0.piv, L0.ubw)
        if coarse:
            self.coarse_stale = True

    def _build_coarse(self):
        """The Galerkin coarse levels of the fine level as it is now, factorised."""
        b = self.b
        self.coarse_stale = False
        L0 = self.levels[0]
        if len(self.levels) > 1:
            if L0.pw0 is None:  # (the first coarse set-up: see _Level)
                for L in self.levels[:-1]:
                    ny, nx = L.mask.shape
                    L.pw0, L.pw1 = np.zeros((ny, nx)), np.zeros((ny, nx))
                    L.ayd, L.aym, L.ayp = (np.zeros((ny, nx, 1)) for _ in range(3))
            (_y_operator if L0.par else _y_operator_s)(L0.ym, L0.yp, L0.ymu, L0.ypu, L0.mask, L0.ayd, L0.aym, L0.ayp)
        for lf, lc in zip(self.levels[:-1], self.levels[1:]):
            gal = _galerkin if lf.par else _galerkin_s
            (_interp_weights if lf.par else _interp_weights_s)(lf.ayd, lf.aym, lf.ayp, lf.mask, lf.pw0, lf.pw1)
            gal(lf.B0, lf.Bm, lf.Bp, lf.pw0, lf.pw1, b, lc.B0, lc.Bm, lc.Bp, lc.mask, lf.yd)
            if lc is not self.levels[-1]:
                (_galerkin_y if lf.par else _galerkin_y_s)(lf.ayd, lf.aym, lf.ayp, lf.pw0, lf.pw1, lc.ayd, lc.aym,
                                                           lc.ayp)
            (_factor_lines if lc.par else _factor_lines_s)(lc.B0, b, lc.W, lc.Lm, lc.piv, lc.ubw)

    def smooth_fine(self, rhs, e, symmetric=False):
        """e = one zebra x-line Gauss-Seidel sweep of the fine level, from e = 0 (``symmetric``:
        followed by one in the reverse colour order, 1 then 0, whose first half sweep is left
        out: a line's solve reads only rhs and its neighbour lines, so colour 1 solved again on
        the same colour-0 lines gives the same numbers, bit for bit)."""
        e[...] = 0.0
        self._smooth(self.levels[0], rhs, e, (0, 1, 0) if symmetric else (0, 1))

    def residual_unmasked(self, rhs, e, out):
        """out = rhs - A e with the fine level's unmasked rows (B0u, ymu, ypu)."""
        L0 = self.levels[0]
        (_residual_op_yd if L0.par else _residual_op_yd_s)(L0.B0u, L0.ymu, L0.ypu, self.b, rhs, e, out, -1)

    def residual(self, L, rhs, e, out, color=-1):
        """out = rhs - A_L e on level L.  ``color`` = c >= 0: right after a zebra sweep whose
        last half sweep solved the lines of the other colour (1 - c), whose residual is then
        zero up to rounding (each line's equations hold exactly given its neighbour lines, of
        colour c, which the half sweep did not change): computed on the lines of colour c only,
        and set to 0 on the others.  Half the work of the full residual (test_reynolds checks
        it against the full one)."""
        if L.yd:
            (_residual_op_yd if L.par else _residual_op_yd_s)(L.B0, L.ym, L.yp, self.b, rhs, e, out, color)
        elif self.b == 1:
            (_residual_op_tri if L.par else _residual_op_tri_s)(L.B0, L.Bm, L.Bp, rhs, e, out, color)
        else:
            (_residual_op if L.par else _residual_op_s)(L.B0, L.Bm, L.Bp, self.b, rhs, e, out, color)

    def _smooth(self, L, rhs, e, order=(0, 1)):
        if L.yd:
            k = _zebra_sweep_yd if L.par else _zebra_sweep_yd_s
            for c in order:
                k(L.W, L.Lm, L.piv, L.ubw, L.ym, L.yp, self.b, rhs, e, c, L.D, L.U32, L.L32, L.plain)
            return
        if self.b == 1:
            k = _zebra_sweep_tri if L.par else _zebra_sweep_tri_s
            for c in order:
                k(L.W, L.Bm, L.Bp, rhs, e, c)
            return
        k = _zebra_sweep if L.par else _zebra_sweep_s
        for c in order:
            k(L.W, L.Lm, L.piv, L.ubw, L.Bm, L.Bp, self.b, rhs, e, c)

    def vcycle(self, l, rhs, e):
        if l == 0 and self.coarse_stale:
            self._build_coarse()
        L = self.levels[l]
        if l == len(self.levels) - 1:
            for _ in range(2 if L.ny <= 3 else 6):
                self._smooth(L, rhs, e)
            return
        self._smooth(L, rhs, e, (0, 1))
        self.residual(L, rhs, e, L.res, 0)  # (the last half sweep solved the lines of colour 1)
        Lc = self.levels[l + 1]
        (_restrict if L.par else _restrict_s)(L.res, L.pw0, L.pw1, Lc.rhs)
        Lc.e[...] = 0.0
        self.vcycle(l + 1, Lc.rhs, Lc.e)
        (_prolong_add if L.par else _prolong_add_s)(Lc.e, L.pw0, L.pw1, e)
        self._smooth(L, rhs, e, (1, 0))

    def solve(self, rhs, e, rtol, max_cycles, ref=None):
        """Cycles until ||D^-1 (rhs - A e)||_inf <= rtol * ref (D: the fine level's diagonal;
        default ref = ||D^-1 rhs||_inf); returns (cycles, ratio to ref).

        The residual scaled by the diagonal is the step's error in pressure as one Jacobi step
        estimates it, the measure of the Newton iteration's own residual (solve_reynolds'
        residual and the semismooth rule take F / J_ii).  The flux residual's max-norm instead
        ranks a node by its conductance: a skirt's thick film at the circumferential edges
        (58 um against 0.5 um on the thrust line, rho h^3 / (12 eta) 10^6 times larger), where
        the pressure is 10^-5 of the peak.  There, at the cavitation front's corner, a rigid
        1800x180 bench state kept a slow mode whose flux residual fell by 0.2-0.25 a V-cycle
        (3.5e-2, 4.3e-3, 1.1e-3, 2.3e-4, 4.5e-5 of the right-hand side's in cycles 1-5), while
        the scaled one fell by 0.05-0.07 (2.5e-2, 1.3e-3, 7.4e-5, 4.5e-6, 3.2e-7;
        /tmp/s29/mgwhere.py)."""
        L = self.levels[0]
        e[...] = 0.0
        rows = np.empty(L.ny)
        k_max = _max_scaled_rows if L.par else _max_scaled_rows_s
        B0, b = L.B0, self.b

        def scaled_max(a):
            k_max(a, B0, b, rows)
            return float(rows.max())

        rn = scaled_max(rhs)
        if rn == 0.0:
            return 0, 0.0
        r0 = rn if ref is None else max(float(ref), rn)
        if rn <= rtol * r0:
            return 0, rn / r0
        ratio = 1.0
        # the cycle ends with a half sweep of colour 0 (post-smoothing), or of colour 1 on a
        # single level (smoothing alone): the residual is nonzero on the other colour's lines
        nz = 1 if len(self.levels) > 1 else 0
        for c in range(1, max_cycles + 1):
            self.vcycle(0, rhs, e)
            self.residual(L, rhs, e, L.res, nz)
            ratio = scaled_max(L.res) / r0
            if ratio <= rtol:
                return c, ratio
        return max_cycles, ratio


class _NewtonOperator:
    """The Jacobian of the elastic Reynolds residual as a matrix-vector product:

        J v = J_EIN v + dF/dh_C . (w(v) - K_EIN * v) + dF/dA . dA(v),
        dA(v) = A (3 w(v) / h + v drho/dp / rho),

    with J_EIN the banded EIN Jacobian of the multigrid's fine level (Poiseuille operator at
    frozen conductances, Couette and squeeze terms with the near-field deflection K_EIN), the
    Couette and squeeze film derivative applied to the rest of the deflection (far field, FFT),
    and the change of the Poiseuille conductances A = rho h^3 / (12 eta) with the film (the
    whole deflection) and the density.  Without the film term the Newton step of a thin,
    loaded ring film converges only linearly (19-21 iterations on the first trials of a
    900x90 window, 8-13 with it).  The conductance's viscosity derivative is left out: in a
    hard piezoviscous contact (Hertzian line contact of the tests) it makes Newton diverge,
    while the ring and skirt trials converge as fast without it.  Rows of fixed nodes
    (``mask`` = 0) are the identity (the masked EIN rows; the other terms are zero there).
    ``conductance``: (p, h, A, drho_dp / rho) at the iterate.
    Evaluated as ``J v = G v + W w(v)`` with two banded operators built once per Newton
    iteration (_newton_bands): the near field K_EIN, in J_EIN and subtracted again, cancels,
    and the conductance change is a 5-point stencil on dA.  One pass over 14 coefficients per
    node after the deflection, instead of four kernels (EIN residual, dA, dF/dA, tail) that
    read and wrote 30 (1800x180: 7.3 -> 2.3 ms a product besides the deflection, for about
    6 ms more per Newton iteration to build the bands; /tmp/s23/opt3.py).
    ``single``: the deflection w(v) by single-precision transforms (4e-7 of max |w| off, see
    ElasticInfluence._deflect_t), which GMRES's relative residual of 3e-2 (_GM_RTOL) does not
    see: one bench-like 1800x180 solve takes 2 of them per GMRES iteration, 13.7 -> 8.1 ms each
    (warm bench solves 2.9-3.1 s -> 2.7 s, the same Newton and GMRES counts), and the bands G, W
    in float32 (see __init__).  It bounds what GMRES can reach at ~1e-7 relative residual; tests
    of the preconditioner's algebra to 1e-9 take the double-precision product."""

    def __init__(self, mg, elastic, K, r, rho, u, dx, dy, dtinv, mask, conductance, par=True, single=True,
                 terms=None, reuse=None):
        ny, nx = rho.shape
        self.mg, self.elastic, self.K, self.r, self.rho = mg, elastic, K, r, rho
        self.single = bool(single)
        self.u, self.dx, self.dy, self.dtinv, self.mask = u, dx, dy, dtinv, mask
        p, h, A, dln = conductance
        # ``terms``: (A3h, cA) of _conductance_terms, else from h and dln
        A3h, cA = (3.0 * A / h, A * dln) if terms is None else terms
        self.p, self.A = p, A
        self.A3h, self.cA = A3h, cA  # dA = A3h w + cA v
        L0 = mg.fine
        # ``reuse``: the operator of the previous Newton iteration, whose bands are taken over
        # (it is not used again): 36 MB fresh each iteration at 1800x180 cost their page faults
        # ``single``: the bands in float32 too (each row summed in double and stored once), which
        # cuts each product's memory traffic by 40 % (_newton_apply reads 14 coefficients a node:
        # 1.86 -> 1.12 ms at 1800x180, interleaved, /tmp/s28/napply2.py)
        bt = np.float32 if self.single else np.float64
        if (reuse is not None and reuse.G0 is not None and reuse.G0.shape == (ny, nx, 5)
                and reuse.G0.dtype == bt):
            self.G0, self.W0, self.Gm, self.Gp, self.Wm, self.Wp = (reuse.G0, reuse.W0, reuse.Gm, reuse.Gp,
                                                                    reuse.Wm, reuse.Wp)
            self.wv = reuse.wv
            reuse.G0 = reuse.W0 = None
        else:
            self.G0, self.W0 = np.empty((ny, nx, 5), bt), np.empty((ny, nx, 5), bt)
            self.Gm, self.Gp, self.Wm, self.Wp = (np.empty((ny, nx), bt) for _ in range(4))
            self.wv = np.empty((ny, nx))
        (_newton_bands if par else _newton_bands_s)(L0.B0, L0.ym, L0.yp, mg.b, K, r, rho, u, dx, dy, dtinv, mask, p,
                                                    self.A3h, self.cA, A, self.G0, self.Gm, self.Gp, self.W0,
                                                    self.Wm, self.Wp)
        self.k_apply = _newton_apply if par else _newton_apply_s

    def __call__(self, v, out, coarse_x=1):
        """out = J v; ``coarse_x`` = c > 1: with the deflection w(v) on a grid c times coarser
        along x (ElasticInfluence._deflect_coarse_t), for the two-level preconditioner."""
        if coarse_x > 1:
            self.elastic._deflect_coarse_t(v, self.wv, coarse_x)
        else:
            self.elastic._deflect_t(v, self.wv, single=self.single)
        self.k_apply(self.G0, self.Gm, self.Gp, self.W0, self.Wm, self.Wp, v, self.wv, out)


class _Border:
    """The floating offsets as extra unknowns of the elastic Newton system (bordered GMRES).

    The Newton step (dp, dc) of a solve with floating regions satisfies
    ``J dp + sum_k s_k dc_k = r`` and ``a_k . dp = q_k`` (s_k = dF/dc_k on the free rows,
    a_k = area * mask_k: the linearised region load).  Solved by one GMRES on the bordered
    system instead of one GMRES per region plus one for the pressure (the Schur complement of
    the rigid path), with the block-LU preconditioner that takes M = one V-cycle of J_EIN for
    J: ``z = M^-1 r, y = Sigma^-1 (a . z - q), z -= Zt y`` with ``Zt_k ~ J_EIN^-1 s_k`` and
    ``Sigma = a . Zt`` (m x m), which satisfies the load rows exactly, so the bordered system
    converges as the pressure system alone.  ``Zt_k`` is one zebra x-line Gauss-Seidel sweep of
    the fine level from zero, not a V-cycle: a ring's offset column is a band along the whole
    circumference whose response the x-line solves carry (7 ring-pack side solves replayed at
    1800x180: 83 Newton / 113 GMRES iterations in 27-32 s, against 88 / 118 in 40 s with a
    V-cycle, which costs ~7x the sweep there).  The load rows are scaled by ``c_k`` so that their
    right-hand side weighs as much as the pressure rows' in the GMRES norm.  ``degenerate``:
    Sigma is singular (a region without pressure: its columns vanish); the caller then solves
    without the border."""

    def __init__(self, mg, cols, rows, q, r_norm, targets):
        m = len(cols)
        ny, nx = cols[0].shape
        self.m = m
        self.S = np.stack(cols).reshape(m, ny * nx)
        self.A = np.stack(rows).reshape(m, ny * nx)
        self.q = np.asarray(q, dtype=float)
        Zt = np.zeros((m, ny, nx))
        for k in range(m):
            mg.smooth_fine(cols[k], Zt[k])
        self.Zt = Zt.reshape(m, ny * nx)
        self.Sigma = self.A @ self.Zt.T
        self.dc = np.zeros(m)
        scale = np.maximum(np.abs(self.q), 1e-3 * np.maximum(np.abs(np.asarray(targets, float)), 1e-3))
        self.c = (max(r_norm, 1e-300) / math.sqrt(m)) / scale
        self.degenerate = not (np.all(np.isfinite(self.Sigma)) and np.all(np.diag(self.Sigma) != 0.0)
                               and np.linalg.cond(self.Sigma) < 1e12)
        self.Sinv = None if self.degenerate else np.linalg.inv(self.Sigma)

    def precondition(self, v, z, n):
        """z[:n] holds M^-1 v[:n]: complete the block-LU preconditioner in place."""
        y = self.Sinv @ (self.A @ z[:n] - v[n:] / self.c)
        z[:n] -= y @ self.Zt
        z[n:] = y

    def apply(self, z, out, n):
        """out[:n] holds J z[:n]: add the border columns and write the load rows."""
        out[:n] += z[n:] @ self.S
        out[n:] = self.c * (self.A @ z[:n])


# ============================================================================ coarse elastic space
# Unknowns of the dense coarse system: at most _COARSE_NC_PER n^(1/3) for n fine nodes, so
# that its LU (~1.5e-11 nc^3 s here: 0.39 s at 2970) costs about two GMRES iterations
# (~0.5 us per fine node), and at most _COARSE_NC_MAX
_COARSE_NC_MAX = 3000
_COARSE_NC_PER = 42.0
_COARSE_LINES = 100  # coarse y-intervals at most (every line, or every second one, ...)
_COARSE_AFTER = 6  # a GMRES solve of this many iterations switches the coarse correction on
# ... and, preconditioned with it, has its coarse LU rebuilt (at 3 or 4 a bench-like 1800x180
# solve took the same 33 GMRES iterations and 0.4-1.4 s longer: the later Newton systems take
# more iterations because they are harder, not because the LU is stale)
_COARSE_REBUILD = 6
# ... if the free set has also moved by more than this fraction of the nodes since the LU was
# built: a warm bench-like 1800x180 solve moves 0.04 % (0.55 s per 2821-hat LU, and rebuilding
# did not change a single GMRES count), a cold 450x45 solve 6-10 % between its rebuilds (539
# GMRES iterations with them, 660 without)
_COARSE_MOVED = 0.01
# A factor of an earlier solve (CoarseElasticCache) is reused at an entraining velocity and
# 1/dt within this relative distance of its own (the trials of one co-simulation step share
# both; the bench's warm solves too)
_COARSE_REUSE_DU = 0.05
# The preconditioner's product J P y takes the deflection of its hats (sx nodes apart along x)
# on a grid sx // _COARSE_DEFL_PER_HAT times coarser along x (ElasticInfluence._deflect_coarse_t):
# a bench-like warm 1800x180 solve (hats 58 nodes apart) took the same 17 and 22 GMRES iterations
# with 4 or 8 times coarser, 17 and 18 with 16 times (CACHE=1 /tmp/s23/cx.py), off the exact
# product by 0.4 / 0.9 % of its max with 4 / 8
_COARSE_DEFL_PER_HAT = 8
# Relative error of a test solve below which the coarse LU is kept in single precision
_COARSE_LU32_TOL = 1e-3
_COARSE_TABLES = weakref.WeakKeyDictionary()  # ElasticInfluence -> {(sx, sy, upwind): (T1, T0)}


def _coarse_spacing(n, s, lo=1):
    """The coarse node spacing for ``n`` fine nodes: the one nearest to ``s`` (at least ``lo``,
    within -20 / +25 % of ``s``) with n - 1 = k s or k s + 1, else ``s`` itself.

    The far-field tables of the coarse operator (_far_tables) are those of uniform hats.  With
    n - 1 = k s + 1, the last hat's right half reaches only the edge node, which is fixed
    (p = ambient), so on the free nodes it has a uniform hat's shape (and, touching the edge,
    the table's edge approximation, as the first hat has).  (Nodes spread by rounding a
    linspace, as before, put a shorter interval in the middle of the grid: at 1800x180, two
    lines apart with one interval of one line, at the thrust line, where the rows of the two
    hats beside it were 54 % off the exact Galerkin operator.  A bench-like Newton system's step
    was then 69 % off after the 2 GMRES iterations that met the residual test; with uniform hats,
    9 %, as with the exact operator, /tmp/s24/gal3.py.)"""
    s = max(int(lo), int(s))
    cands = [c for c in range(max(int(lo), int(0.8 * s)), int(1.25 * s) + 1)
             if c < n - 1 and (n - 1) % c in (0, 1)]
    return min(cands, key=lambda c: (abs(c - s), c)) if cands else s


def _coarse_nodes(n, s):
    """Coarse node indices 0, s, 2 s, ... and the last fine node n - 1 (the last interval may be
    shorter: see _coarse_spacing)."""
    return np.append(np.arange(0, n - 1, int(s), dtype=np.int64), np.int64(n - 1))


def _hat_matrix(n, nodes):
    """(n, len(nodes)) linear interpolation from the coarse nodes to the fine ones."""
    P = np.zeros((n, len(nodes)))
    for k in range(len(nodes)):
        if k > 0:
            a, c = nodes[k - 1], nodes[k]
            P[a:c + 1, k] = (np.arange(a, c + 1) - a) / (c - a)
        if k < len(nodes) - 1:
            c, e = nodes[k], nodes[k + 1]
            P[c:e + 1, k] = (e - np.arange(c, e + 1)) / (e - c)
    return P


class _Hats:
    """Linear hats on the coarse ``nodes`` of an axis of ``n`` fine nodes: fine node i lies in
    the coarse interval k[i] (between nodes k[i] and k[i] + 1) at weight t[i] of its right node
    (the last node in the last interval at t = 1).  ``matrix()``: the (n, len(nodes)) hat
    matrix (_hat_matrix)."""
    __slots__ = ("n", "nodes", "k", "t")

    def __init__(self, n, nodes):
        self.n = int(n)
        self.nodes = np.asarray(nodes, dtype=np.int64)
        i = np.arange(self.n)
        k = np.minimum(np.searchsorted(self.nodes, i, side="right") - 1, len(self.nodes) - 2)
        self.k = k.astype(np.int64)
        self.t = (i - self.nodes[k]) / (self.nodes[k + 1] - self.nodes[k])

    def matrix(self):
        return _hat_matrix(self.n, self.nodes)

    @property
    def nbytes(self):
        return self.nodes.nbytes + self.k.nbytes + self.t.nbytes


@njit(cache=True, parallel=True)
def _prolong_hats(Y, ky, ty, xn, free, out):
    """out = (P_y Y P_x^T) * free for the hats (ky, ty) along y (_Hats) and the coarse nodes
    ``xn`` along x: each node's bilinear interpolation of the 4 coarse values around it, by
    coarse intervals along x.

    Why: the two sparse products, two transposes and the mask were 5 passes with temporaries
    over the fine grid (1.4 ms a prolongation at 1800x180, 16 a solve); this is one."""
    ny, nx = out.shape
    nxc = Y.shape[1]
    for j in prange(ny):
        a = ky[j]
        t = ty[j]
        row = np.empty(nxc)
        for c in range(nxc):
            row[c] = (1.0 - t) * Y[a, c] + t * Y[a + 1, c]
        fj = free[j]
        oj = out[j]
        for c in range(nxc - 1):
            i0 = xn[c]
            i1 = xn[c + 1]
            y0 = row[c]
            dy = (row[c + 1] - y0) / (i1 - i0)
            for i in range(i0, i1):
                oj[i] = (y0 + (i - i0) * dy) * fj[i]
        oj[nx - 1] = row[nxc - 1] * fj[nx - 1]


@njit(cache=True, parallel=True)
def _restrict_hats(v, free, masked, ky, ty, xn, tmp, rc):
    """rc = P_y^T (v * free) P_x (``masked``; else v alone) for the hats of _prolong_hats:
    along x on each line (in parallel, into tmp: (ny, nxc)) by coarse intervals, the two
    sums of each in registers, then along y."""
    ny, nx = v.shape
    nxc = rc.shape[1]
    for j in prange(ny):
        tj = tmp[j]
        vj = v[j]
        fj = free[j]
        carry = 0.0  # (the right-node sum of the previous interval)
        for c in range(nxc - 1):
            i0 = xn[c]
            i1 = xn[c + 1]
            inv = 1.0 / (i1 - i0)
            s0 = 0.0
            s1 = 0.0
            for i in range(i0, i1):
                w = vj[i] * fj[i] if masked else vj[i]
                q = (i - i0) * inv
                s0 += (1.0 - q) * w
                s1 += q * w
            tj[c] = carry + s0
            carry = s1
        w = vj[nx - 1] * fj[nx - 1] if masked else vj[nx - 1]
        tj[nxc - 1] = carry + w
    for a in range(rc.shape[0]):
        for c in range(nxc):
            rc[a, c] = 0.0
    for j in range(ny):
        a = ky[j]
        t = ty[j]
        for c in range(nxc):
            rc[a, c] += (1.0 - t) * tmp[j, c]
            rc[a + 1, c] += t * tmp[j, c]


_prolong_hats_s = _serial_twin(_prolong_hats)
_restrict_hats_s = _serial_twin(_restrict_hats)


def _coupling_reach(nodes, n, w):
    """Largest coarse index distance |a - k| at which the restriction of hat a meets the image
    of hat k under an operator of fine reach ``w`` (the probing colours of _CoarseElastic)."""
    lo = np.concatenate(([0], nodes[:-2] + 1, [nodes[-2] + 1]))
    hi = np.concatenate(([nodes[1] - 1], nodes[2:] - 1, [n - 1]))
    meet = (lo[:, None] <= hi[None, :] + w) & (lo[None, :] - w <= hi[:, None])
    a, k = np.nonzero(meet)
    return int(np.max(np.abs(a - k)))


def _hat1d(s):
    return np.maximum(0.0, 1.0 - np.abs(np.arange(-s, s + 1)) / s)


def _upwind_dx(G, u, dx):
    """The upwind d/dx of _couette_weights (second order, interior form) along axis 1."""
    D = np.zeros_like(G)
    if u >= 0.0:
        D[:, 2:] = (1.5 * G[:, 2:] - 2.0 * G[:, 1:-1] + 0.5 * G[:, :-2]) / dx
    else:
        D[:, :-2] = (-1.5 * G[:, :-2] + 2.0 * G[:, 1:-1] - 0.5 * G[:, 2:]) / dx
    return D


def _far_tables(elastic, sx, sy, u, dx, K, r):
    """(T1, T0, N1, N0): T1, T0 on the fine offset grid (2 ny - 1, 2 nx - 1), the restriction
    by a hat of the upwind d/dx (T1) and of the value (T0) of the deflection under a hat of
    pressure (half widths sx, sy), kept per ElasticInfluence; N1, N0 the same of the EIN near
    field K along the line alone (small arrays centred on offset 0), which the caller takes
    out: the near field is in the EIN band."""
    from scipy.signal import fftconvolve

    key = (int(sx), int(sy), u >= 0.0)
    tabs = _COARSE_TABLES.setdefault(elastic, {})
    hat = np.outer(_hat1d(sy), _hat1d(sx))
    if key not in tabs:
        G = fftconvolve(elastic.kernel.T, hat, mode="same")
        tabs[key] = (fftconvolve(_upwind_dx(G, u, dx), hat, mode="same"), fftconvolve(G, hat, mode="same"))
    T1, T0 = tabs[key]
    hy, hx = 2 * sy, 2 * sx + r + 2
    near = np.zeros((2 * hy + 1, 2 * hx + 1))
    near[hy, hx - r:hx + r + 1] = K
    Gn = fftconvolve(near, hat, mode="same")
    return T1, T0, fftconvolve(_upwind_dx(Gn, u, dx), hat, mode="same"), fftconvolve(Gn, hat, mode="same")


@njit(cache=True, parallel=True)
def _coarse_far(T, cy, cx, yc, xc, wa, phi, out):
    """out[a, b] += wa[a] T[cy + yc[ja] - yc[jb], cx + xc[ia] - xc[ib]] phi[b], a = ja nxc + ia."""
    nyc = yc.shape[0]
    nxc = xc.shape[0]
    for ja in prange(nyc):
        for ia in range(nxc):
            a = ja * nxc + ia
            wv = wa[a]
            for jb in range(nyc):
                ty = cy + yc[ja] - yc[jb]
                for ib in range(nxc):
                    bb = jb * nxc + ib
                    out[a, bb] += wv * T[ty, cx + xc[ia] - xc[ib]] * phi[bb]


class CoarseElasticCache:
    """Carries the two-level GMRES preconditioner of elastic solves from one solve to the next
    of a warm-started series: pass the same instance as ``coarse_elastic`` to each solve (as the
    co-simulation's side solver does).  A solve given the cache takes the mode its last solve
    hinted (``ReynoldsResult.next_coarse_elastic``: two-level from the first Newton system, or
    adaptive) and, when on, starts from the last solve's factorised coarse system instead of
    building and factorising its own (0.4-1.6 s at 1800x180: the probing of the EIN band and the
    dense LU of ~3000 unknowns).  The factor is reused only on the same grid, influence and EIN
    radius, at an entraining velocity and 1/dt within ``_COARSE_REUSE_DU`` of the ones it was
    built at, and while at most ``_COARSE_MOVED`` of the nodes changed their free state since;
    otherwise the solve builds its own.  A stale factor only slows GMRES (flexible GMRES takes
    any preconditioner; the Newton step is the same operator's), and the solve's rebuild rule
    replaces it as it would its own.  Holds one factor at a time (8 nc^2 bytes: 72 MB at
    1800x180), and drops it before a solve builds its successor; ``clear()`` drops it.  An
    interrupted solve leaves the hint as it was."""

    def __init__(self):
        self.hint = None  # the last solve's next_coarse_elastic (None: adaptive, True: on)
        self._factor = None

    @property
    def has_factor(self) -> bool:
        return self._factor is not None

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays held (the factor's LU, pivots, hats and free set)."""
        f = self._factor
        if f is None:
            return 0
        return sum(a.nbytes for a in (*f.lu, f.free0)) + f.hy.nbytes + f.hx.nbytes

    def clear(self):
        self.hint = None
        self._factor = None


def _factor_coarse(Jc):
    """LU factors of the dense coarse system (overwrites Jc), in single precision when that
    solves a test system to _COARSE_LU32_TOL: half the memory traffic of each solve (2.4 ms
    against 4.3 ms at 2821 unknowns, /tmp/s23/lut.py) and of the cache, and about half the
    factorisation, for a preconditioner's correction that need not be exact (the same GMRES
    counts at 450x45 - 1800x180, /tmp/s23/lu32.py).  Else (an ill-conditioned system) in double
    precision."""
    n = Jc.shape[0]
    x = np.cos(np.arange(n) * 0.7)  # (a test solution with every sign pattern)
    rhs = Jc @ x
    with _all_blas_threads():
        lu = lu_factor(Jc.astype(np.float32), overwrite_a=True, check_finite=False)
        err = np.linalg.norm(lu_solve(lu, rhs.astype(np.float32), check_finite=False) - x) / np.linalg.norm(x)
        if not err <= _COARSE_LU32_TOL:  # (NaN too)
            lu = lu_factor(Jc, overwrite_a=True, check_finite=False)
    return lu


class _CoarseFactor:
    """The factorised coarse system of a :class:`_CoarseElastic`, kept by a
    :class:`CoarseElasticCache` for the next solve (without the solve's multigrid and operator)."""

    __slots__ = ("lu", "hy", "hx", "nyc", "nxc", "free0", "elastic", "K", "u", "dtinv", "coarse_x")

    def __init__(self, coarse):
        op = coarse.op
        self.lu, self.hy, self.hx = coarse.lu, coarse.hy, coarse.hx
        self.coarse_x = coarse.coarse_x
        self.nyc, self.nxc, self.free0 = coarse.nyc, coarse.nxc, coarse.free0
        self.elastic = weakref.ref(op.elastic)
        self.K, self.u, self.dtinv = op.K.copy(), float(op.u), float(op.dtinv)

    def fits(self, op):
        """True when this factor may precondition the Newton operator ``op`` (see class doc)."""
        if self.elastic() is not op.elastic or self.free0.shape != op.mask.shape:
            return False
        if self.K.shape != op.K.shape or not np.array_equal(self.K, op.K):
            return False
        for a, b in ((self.u, float(op.u)), (self.dtinv, float(op.dtinv))):
            if abs(a - b) > _COARSE_REUSE_DU * max(abs(a), abs(b)):
                return False
        return True


class _CoarseElastic:
    """Two-level correction of the elastic GMRES preconditioner: the far-field deflection on a
    coarse space of bilinear hats that keeps every x-line up to 100 lines (every second one up
    to 200, ...) and about nc_max / lines nodes along x (nc_max = 42 n^(1/3) for n fine nodes, at
    most 3000), uniformly spaced (_coarse_spacing): 91 x 33 hats 2 x 58 fine nodes apart at
    1800x180, 90 x 21 (1 x 47) at 900x90, 45 x 30 (1 x 16) at 450x45.

    Why: with the EIN V-cycle alone, GMRES takes 9-13 iterations per Newton system of the
    bench's conformal skirt film (450x45, 900x90).  The slow eigenvectors of the preconditioned
    operator (225x23, dense: eigenvalues 0.55 .. 5.8, 34 of them farther than 0.5 from 1) are
    smooth along x and span 3 lines in y: pressure shapes whose deflection, on the own line and
    the neighbour lines alike, the radius-2 x-band of EIN misses.  A Galerkin coarse space of
    16-30 hats per line and every line cut the iterations to 2 per Newton system (measured with
    the exact coarse operator R J P; coarser in y, 4-6).  At 1800x180 (bench-like solve, 7
    Newton iterations) 87 GMRES iterations became 24 with 33 hats on every second line, 25 with
    44 per line (4000 hats: a dearer LU), 45 with 13, 53 with 11 on every line.

    Coarse operator ``Jc = R J_EIN P + R D K_far P`` (R = P^T, hats masked to the free nodes): the
    EIN band by probing (15 or 25 multigrid residuals of coloured hats), the far field from a
    table of the kernel restricted between two hats - exact for hats away from the edges and
    the cavitated zone, each row and column scaled by its hat's free fraction and row density
    (off the exact matrix by 12 % of its far part in Frobenius norm at 450x45; the same
    iteration counts as with the exact one).  The
    conductance term of the Newton operator is left out (it did not change the counts).
    Preconditioner (multiplicative): ``z1 = P Jc^-1 R v, z = z1 + S(v - J z1)`` - one more
    Newton-operator product per GMRES iteration.  S is a symmetric pair of zebra x-line sweeps
    of J_EIN's fine level, not a V-cycle of its y-semicoarsened levels: the error the x-line
    solves leave is smooth in y and along x (an x-rough one is solved on its line), which this
    coarse space carries, and the V-cycle's own coarse levels cost ~2/3 of its 29 ms at
    1800x180.  Bench-like warm 1800x180 solves (+-20 nm): 5 / 25 and 4 / 20 Newton / GMRES
    iterations with the V-cycle, 4 / 17 and 5 / 22 with the sweeps, 2.21 -> 1.59 s (medians of
    4, /tmp/s22/pre.py); a single sweep: 4 / 19 and 5 / 24, about as fast; the V-cycle cut to
    2 or 3 levels: 5 / 25 and 4 / 20-21, no faster.  Used with the near-field-only EIN (ein_far =
    0) alone: with the far field lumped on the EIN diagonal, GMRES stagnated (solve_reynolds)."""

    def __init__(self, mg, op, factor=True):
        L0 = mg.fine
        ny, nx = L0.mask.shape
        b = mg.b
        self.mg, self.op = mg, op
        # every line up to _COARSE_LINES + 1 lines; uniform hats (_coarse_spacing)
        sy = _coarse_spacing(ny, -(-(ny - 1) // _COARSE_LINES))
        yc = _coarse_nodes(ny, sy)
        nc_max = min(_COARSE_NC_MAX, int(_COARSE_NC_PER * (nx * ny) ** (1.0 / 3.0)))
        nxc = max(3, min(nx, nc_max // len(yc)))
        sx = _coarse_spacing(nx, int(round((nx - 1) / (nxc - 1))), lo=b + 4)
        xc = _coarse_nodes(nx, sx)
        nyc, nxc = len(yc), len(xc)
        nc = nyc * nxc
        self.hy, self.hx = _Hats(ny, yc), _Hats(nx, xc)
        self.free = L0.mask  # rewritten in place by _masked_copy: the hats follow the free set
        self.nyc, self.nxc = nyc, nxc
        self.coarse_x = max(1, sx // _COARSE_DEFL_PER_HAT)
        ones = np.ones((ny, nx))
        Rw = self.restrict(ones, masked=False)
        Rf = self.restrict(ones)
        Rr = self.restrict(op.rho)
        # EIN band by probing: hats of one colour have disjoint couplings
        rx = _coupling_reach(xc, nx, b)
        ry = _coupling_reach(yc, ny, 1)
        ncx, ncy = 2 * rx + 1, 2 * ry + 1
        Jc = np.zeros((nc, nc))
        ia = np.tile(np.arange(nxc), nyc)
        ja = np.repeat(np.arange(nyc), nxc)
        rows = np.arange(nc)
        v = np.empty((ny, nx))
        out = np.empty((ny, nx))
        zero = np.zeros((ny, nx))
        for cy in range(ncy):
            for cx in range(ncx):
                Y = ((ja % ncy == cy) & (ia % ncx == cx)).astype(float)
                self.prolong(Y, v)
                mg.residual(L0, zero, v, out)  # out = -J_EIN v
                Rv = -self.restrict(out).ravel()
                ib = ia - rx + (cx - (ia - rx)) % ncx
                jb = ja - ry + (cy - (ja - ry)) % ncy
                ok = (ib >= 0) & (ib < nxc) & (jb >= 0) & (jb < nyc)
                Jc[rows[ok], (jb * nxc + ib)[ok]] = Rv[ok]
        # far field
        T1, T0, N1, N0 = _far_tables(op.elastic, sx, sy, op.u, op.dx, op.K, op.r)
        T = op.u * T1 + op.dtinv * T0 if op.dtinv else op.u * T1
        hy, hx = (N1.shape[0] - 1) // 2, (N1.shape[1] - 1) // 2
        T[ny - 1 - hy:ny + hy, nx - 1 - hx:nx + hx] -= op.u * N1 + op.dtinv * N0
        # (each hat scaled by its free fraction of its own weight: a hat clipped by the grid's
        # edge counts as a whole one.  Scaled by its share of a whole hat's weight instead, the
        # largest row error fell from 22 % to 7 % of the exact rows at 1800x180 and from 37 % to 8 %
        # at 900x90 (/tmp/s24/gal3.py), but bench-like 900x90 solves took 4 / 16 Newton / GMRES
        # iterations instead of 4 / 13, 1800x180 the same; /tmp/s24/alt.py)
        with np.errstate(invalid="ignore", divide="ignore"):
            wa = np.where(Rw > 0, Rr / Rw, 0.0).ravel()
            phi = np.where(Rw > 0, Rf / Rw, 0.0).ravel()
        _coarse_far(T, ny - 1, nx - 1, yc, xc, wa, phi, Jc)  # (adds to the band)
        dead = Rf.ravel() <= 0.0  # hats with no free node
        Jc[dead, :] = 0.0
        Jc[:, dead] = 0.0
        Jc[dead, dead] = 1.0
        self.free0 = L0.mask.copy()  # the free set the coarse operator was built on
        if factor:
            self.lu = _factor_coarse(Jc)  # (Jc is not kept)
        else:  # (tests)
            self.Jc = Jc
        self.t = np.empty((ny, nx))
        self.e = np.empty((ny, nx))

    @classmethod
    def from_factor(cls, mg, op, factor):
        """The two-level preconditioner of ``factor`` (a :class:`_CoarseFactor`) for the
        multigrid ``mg`` and Newton operator ``op`` of this solve, or None if it does not fit."""
        if not factor.fits(op):
            return None
        self = cls.__new__(cls)
        self.mg, self.op = mg, op
        self.hy, self.hx = factor.hy, factor.hx
        self.nyc, self.nxc, self.coarse_x = factor.nyc, factor.nxc, factor.coarse_x
        self.free = mg.fine.mask
        self.free0 = factor.free0
        if self.moved() > _COARSE_MOVED:
            return None
        self.lu = factor.lu
        ny, nx = self.free.shape
        self.t = np.empty((ny, nx))
        self.e = np.empty((ny, nx))
        return self

    def moved(self):
        """Fraction of the nodes whose free state changed since the coarse operator was built."""
        return float(np.count_nonzero(self.free != self.free0)) / self.free.size

    def refresh(self, op):
        """Keep the factorised coarse operator for the Newton operator ``op`` of a later iterate
        (the hats follow the new free set through ``free``)."""
        self.op = op

    def restrict(self, v, masked=True):
        """Py^T (v * free) Px, (nyc, nxc) (Py, Px: the hat matrices of hy, hx)."""
        hy, hx = self.hy, self.hx
        rc = np.empty((self.nyc, self.nxc))
        k = _restrict_hats if v.size >= _PAR_MIN_NODES else _restrict_hats_s
        k(v, self.free, masked, hy.k, hy.t, hx.nodes, np.empty((v.shape[0], self.nxc)), rc)
        return rc

    def prolong(self, Y, out):
        """out = (Py Y Px^T) * free."""
        hy, hx = self.hy, self.hx
        k = _prolong_hats if out.size >= _PAR_MIN_NODES else _prolong_hats_s
        k(Y.reshape(self.nyc, self.nxc), hy.k, hy.t, hx.nodes, self.free, out)

    def coarse_solve(self, v):
        """Jc^-1 R v, in the LU's precision."""
        lu = self.lu
        return lu_solve(lu, self.restrict(v).ravel().astype(lu[0].dtype), check_finite=False)

    def coarse_correct(self, v, out, y=None):
        """out = P Jc^-1 R v (``y``: Jc^-1 R v if already solved); returns Jc^-1 R v."""
        if y is None:
            y = self.coarse_solve(v)
        self.prolong(y, out)
        return y

    def coarse_error_norm(self, y):
        """|P y| for a coarse solution y = Jc^-1 R r: the coarse correction of a residual r
        (the error test of _fgmres)."""
        self.prolong(y, self.e)
        return float(np.linalg.norm(self.e))

    def precondition(self, v, z, y=None):
        """z = P Jc^-1 R v + S(v - J P Jc^-1 R v) (S: a symmetric zebra sweep pair of J_EIN;
        ``y``: Jc^-1 R v if already solved); returns Jc^-1 R v."""
        y = self.coarse_correct(v, z, y)
        self.op(z, self.t, self.coarse_x)
        np.subtract(v, self.t, out=self.t)
        self.mg.smooth_fine(self.t, self.e, symmetric=True)
        z += self.e
        return y


def _fgmres_error_ok(coarse, V, Z, H, g, cs, sn, k, rtol, ys):
    """The error test of a two-level GMRES solve (_fgmres) once its residual test holds after
    iteration k: the smooth part of the step's error, estimated as the coarse correction of the
    residual, |P Jc^-1 R r_k|, is at most ``rtol`` of the step |x_k|.

    Why: the residual test misses the smooth part of the step when the right-hand side is
    dominated by rough components, which cost little of the step and which the preconditioner
    removes at once (active-set changes at a cavitation boundary).  A bench-like 1800x180 Newton
    system met the residual test (3e-2) after 2 GMRES iterations with its step 69 % off (coarse
    nodes spread by a linspace) or 9 % off (uniform ones); with this test it takes 1-2 more, and
    the solve one Newton iteration less (4 / 11-13 -> 3 / 10-11 Newton / GMRES iterations, 520.7
    -> 456.7 ms, medians of 12 alternated in one process, /tmp/s24/alt.py).  The residual
    r_k = g_k+1 V_k+2 Q^T e_k+1 is a combination q of the Arnoldi basis (Q: the Givens
    rotations), so its coarse solution Jc^-1 R r_k is the combination q of the basis vectors'
    coarse solutions ``ys`` (ys[i] = Jc^-1 R V_i, which the preconditioner computed for its own
    steps; this test adds V_k+1's, which the next iteration's preconditioner takes over if the
    test fails): a coarse solve and a prolongation, neither a Newton-operator product nor a pass
    over the basis.  (Forming r_k and solving it instead cost the bench-like 1800x180 solves 2-3
    more coarse LU solves, 14-16 against 12-13, and a stack product per test, /tmp/s26/cnt.py.)
    If the coarse space came on within this solve (no ys of the first vectors), r_k is formed.
    Returns the step x_k (the stack's combination, which _fgmres returns when the test holds)
    if the test holds, else None."""
    n = coarse.free.size
    q = np.zeros(k + 2)
    q[k + 1] = g[k + 1]
    for i in range(k, -1, -1):  # Q^T: the rotations' transposes, last first
        a, c = q[i], q[i + 1]
        q[i] = cs[i] * a - sn[i] * c
        q[i + 1] = sn[i] * a + cs[i] * c
    if all(yi is not None for yi in ys[: k + 1]):
        ys[k + 1] = coarse.coarse_solve(V[k + 1, :n].reshape(coarse.free.shape))
        yr = q @ np.array(ys[: k + 2], dtype=float)
    else:  # (a coarse space switched on within this solve: no coarse solutions of the first vectors)
        yr = coarse.coarse_solve((q @ V[: k + 2])[:n].reshape(coarse.free.shape))
    y = np.linalg.solve(np.triu(H[: k + 1, : k + 1]), g[: k + 1])
    sol = y @ Z[: k + 1]
    ok = coarse.coarse_error_norm(yr) <= rtol * float(np.linalg.norm(sol[:n]))
    return sol if ok else None


def _gm_stacks(mg, maxit, n):
    """The Krylov basis and preconditioned-vector stacks of _fgmres, (maxit + 1, n) and
    (maxit, n), kept on the multigrid workspace ``mg`` from solve to solve.  Each solve writes a
    row before it reads it, so nothing carries over.

    Why: above glibc's largest mmap threshold (32 MB) a fresh stack is mapped anew for every
    GMRES solve and unmapped after it, and every row it touches first costs its page faults
    (0.3 ms a 1800x180 row, /tmp/s25/pf.py).  Bench-like 1800x180 elastic solves alternated in
    one process (/tmp/s25/alt2.py, medians of 6, twice): 465.5 / 406.2 ms fresh, 402.8 /
    370.2 ms kept, the same counts."""
    st = getattr(mg, "gm_stacks", None)
    if st is None or st[0] != (maxit, n):
        st = mg.gm_stacks = ((maxit, n), np.empty((maxit + 1, n)), np.empty((maxit, n)))
    return st[1], st[2]


def _fgmres(mg, b, x, apply_J, rtol, maxit, border=None, coarse=None, make_coarse=None, coarse_after=None):
    """Right-preconditioned GMRES for the full-influence Newton system ``apply_J`` (a
    :class:`_NewtonOperator`), bordered by the floating offsets when ``border`` (a
    :class:`_Border`; its ``dc`` receives their step).  Preconditioner: one multigrid V-cycle
    of J_EIN (completed by the border's block-LU step), or with ``coarse`` (a
    :class:`_CoarseElastic`) its two-level one.  ``make_coarse``: a callable returning one, called when the
    solve without has reached ``coarse_after`` iterations; the remaining iterations use it (the
    flexible variant keeps each iteration's preconditioned vector, so the preconditioner may
    change between iterations).
    The Krylov basis and the preconditioned vectors live in two preallocated stacks, and each
    new vector is orthogonalised by classical Gram-Schmidt (a pair of matrix-vector products
    over the stack instead of a Python loop of dot products and updates that allocate), done
    again when the first pass removed all but _GM_REORTH of the vector (a selective CGS2).  Returns (iterations, final relative residual estimate |g_k| / |b|)."""
    ny, nx = b.shape
    n = ny * nx
    m = 0 if border is None else border.m
    x[...] = 0.0
    V, Z = _gm_stacks(mg, maxit, n + m)
    V[0, :n] = b.ravel()
    if m:
        border.dc[:] = 0.0
        V[0, n:] = border.c * border.q
    bn = float(np.linalg.norm(V[0]))
    if bn == 0.0:
        return 0, 0.0
    V[0] *= 1.0 / bn
    H = np.zeros((maxit + 1, maxit))
    g = np.zeros(maxit + 1)
    g[0] = bn
    cs = np.zeros(maxit)
    sn = np.zeros(maxit)
    k_used = 0
    sol = None  # (the step, when the error test built it)
    ys = [None] * (maxit + 1)  # Jc^-1 R V_k of the two-level preconditioner's steps
    for k in range(maxit):
        zk = Z[k, :n].reshape(ny, nx)
        if coarse is None and make_coarse is not None and k == coarse_after:
            coarse = make_coarse()
        if coarse is None:
            zk[...] = 0.0  # the V-cycle starts from e = 0 (only the rows used are touched)
            mg.vcycle(0, V[k, :n].reshape(ny, nx), zk)
        else:
            ys[k] = coarse.precondition(V[k, :n].reshape(ny, nx), zk, ys[k])
        if m:
            border.precondition(V[k], Z[k], n)
        apply_J(zk, V[k + 1, :n].reshape(ny, nx))
        if m:
            border.apply(Z[k], V[k + 1], n)
        w = V[k + 1]
        Vk = V[: k + 1]
        wn = float(np.linalg.norm(w))
        h = Vk @ w
        w -= h @ Vk
        hn = float(np.linalg.norm(w))
        if hn < _GM_REORTH * wn:
            h2 = Vk @ w
            w -= h2 @ Vk
            h += h2
            hn = float(np.linalg.norm(w))
        H[: k + 1, k] = h
        H[k + 1, k] = hn
        for i in range(k):
            t = cs[i] * H[i, k] + sn[i] * H[i + 1, k]
            H[i + 1, k] = -sn[i] * H[i, k] + cs[i] * H[i + 1, k]
            H[i, k] = t
        den = math.hypot(H[k, k], H[k + 1, k])
        if den == 0.0:
            k_used = k
            break
        cs[k] = H[k, k] / den
        sn[k] = H[k + 1, k] / den
        H[k, k] = den
        H[k + 1, k] = 0.0
        g[k + 1] = -sn[k] * g[k]
        g[k] = cs[k] * g[k]
        k_used = k + 1
        if hn == 0.0:
            break
        w *= 1.0 / hn
        if abs(g[k + 1]) <= rtol * bn and k + 1 >= _GM_MIN_ITER:
            if coarse is None or m or k + 1 == maxit:
                break
            sol = _fgmres_error_ok(coarse, V, Z, H, g, cs, sn, k, rtol, ys)
            if sol is not None:
                break
    if k_used == 0:
        return 0, 1.0
    if sol is None:
        y = np.linalg.solve(np.triu(H[:k_used, :k_used]), g[:k_used])
        sol = y @ Z[:k_used]
    x += sol[:n].reshape(ny, nx)
    if m:
        border.dc[:] = sol[n:]
    return k_used, abs(g[k_used]) / bn


_WS = threading.local()


def _workspace_nbytes():
    """Bytes of the arrays that the calling thread's multigrid workspaces (_workspace) keep
    from solve to solve: every level's bands, factors and vectors, and the GMRES stacks
    (allocated; the pages a solve never touches are not resident)."""
    total = 0
    for mg in getattr(_WS, "cache", {}).values():
        for L in mg.levels:
            for name in _Level.__slots__:
                a = getattr(L, name, None)
                if isinstance(a, np.ndarray) and a.base is None:
                    total += a.nbytes
        st = getattr(mg, "gm_stacks", None)
        if st is not None:
            total += st[1].nbytes + st[2].nbytes
    return total


def _workspace(ny, nx, b):
    """Multigrid work arrays, kept per thread for the last few grid shapes."""
    cache = getattr(_WS, "cache", None)
    if cache is None:
        cache = _WS.cache = {}
    key = (ny, nx, b)
    mg = cache.pop(key, None)
    if mg is None:
        mg = _Multigrid(ny, nx, b)
    cache[key] = mg
    while len(cache) > 3:
        cache.pop(next(iter(cache)))
    return mg


@functools.lru_cache(maxsize=4)
def _rigid_influence(nx, ny, dx, dy):
    """ElasticInfluence.zero of a grid, built once (its construction, a zero kernel of
    (2 nx - 1) x (2 ny - 1), took 0.9 ms of a rigid 1800x180 solve); the solver only reads it."""
    return ElasticInfluence.zero(nx, ny, dx, dy)


# ============================================================================ public records

@dataclass(frozen=True)
class FloatingRegion:
    """A film region whose uniform offset (m, + opens the gap) balances a target load.

    ``mask``: (nx, ny) bool, True where the region's film (e.g. a ring face) is; include the
    domain-edge nodes the body covers (their film enters the edge face conductances);
    ``target_load_N``: required ``sum_{mask} p dA`` (N); ``offset_init_m``: start value.
    """

    mask: np.ndarray
    target_load_N: float
    offset_init_m: float = 0.0


@dataclass(frozen=True)
class ReynoldsResult:
    """Outcome of :func:`solve_reynolds` (modelled on ``scipy.optimize.OptimizeResult``).

    Arrays are (nx, ny), SI units: the solver's own (ny, nx) working arrays, transposed (views
    in Fortran order, which no later solve writes; ``np.ascontiguousarray`` gives a C-ordered
    copy).  Copying five 1800x180 fields into C order cost a rigid bench solve 3-4 ms of its
    60-70.  ``load_N`` is the trapezoidal integral of p over the
    whole domain (eq. 21), ``region_loads_N`` the same over each floating mask;
    ``residual`` is the scaled complementarity residual max|min(p - p_cav, F/J_ii)| /
    max(p - p_cav) and ``pressure_change`` the eq. 24 max-norm relative change of the last
    iteration.  ``nit_linear`` counts the inner iterations of all Newton steps (multigrid
    V-cycles when rigid, GMRES iterations when elastic, the floating-region solves included);
    ``history`` holds (residual, pressure change, load error, nit_linear so far) per iteration;
    ``interrupted`` is True when the ``callback`` stopped the solve; ``coarse_elastic_used``
    when a GMRES solve used the two-level preconditioner, and ``next_coarse_elastic`` is the
    ``coarse_elastic`` argument a warm-started solve of a similar state should take: ``True``
    (two-level from its first Newton system) where this solve needed it and still took two or
    more GMRES iterations per Newton iteration with it, else ``None`` (adaptive);
    ``coarse_elastic_reused`` when the solve started from the factorised coarse system of the
    last solve of its :class:`CoarseElasticCache`.
    """

    success: bool
    message: str
    nit: int
    p_Pa: np.ndarray
    h_m: np.ndarray
    deflection_m: np.ndarray
    rho: np.ndarray
    eta: np.ndarray
    offsets_m: tuple
    load_N: float
    region_loads_N: tuple
    residual: float
    pressure_change: float
    min_film_m: float
    cavitated_fraction: float
    dx_m: float
    dy_m: float
    u_m_s: float
    nit_linear: int = 0
    history: tuple = field(default=(), repr=False)
    interrupted: bool = False
    coarse_elastic_used: bool = False
    coarse_elastic_reused: bool = False

    @property
    def next_coarse_elastic(self):
        # (the adaptive mode switches it on only after 6 GMRES iterations without: a warm bench
        # solve at 1800x180 spent 41 GMRES iterations in 5 Newton iterations that way, 25 with
        # the two-level preconditioner from the start)
        if self.coarse_elastic_used and self.nit_linear >= 2 * max(self.nit, 1):
            return True
        return None

    def __repr__(self):  # compact, arrays summarised
        return (f"ReynoldsResult(success={self.success}, message={self.message!r}, nit={self.nit}, "
                f"load_N={self.load_N:.6g}, p_max={float(self.p_Pa.max()):.6g}, "
                f"min_film_m={self.min_film_m:.6g}, offsets_m={self.offsets_m}, "
                f"residual={self.residual:.3g}, pressure_change={self.pressure_change:.3g})")


# ============================================================================ validation

def _finite_scalar(name, v, *, positive=False, nonneg=False):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise SolverInputError(f"{name}: must be a real number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise SolverInputError(f"{name}: must be finite, got {v!r}")
    if positive and v <= 0:
        raise SolverInputError(f"{name}: must be positive, got {v!r}")
    if nonneg and v < 0:
        raise SolverInputError(f"{name}: must not be negative, got {v!r}")
    return v


def _field(name, a, shape=None):
    if a is None:
        raise SolverInputError(f"{name}: required")
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2:
        raise SolverInputError(f"{name}: must be a 2-D (nx, ny) array, got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise SolverInputError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SolverInputError(f"{name}: contains NaN or inf")
    return arr


def _trap_weights(nx, ny, dx, dy):
    wx = np.full(nx, dx)
    wx[0] = wx[-1] = 0.5 * dx
    wy = np.full(ny, dy)
    wy[0] = wy[-1] = 0.5 * dy
    return np.ascontiguousarray(np.outer(wy, wx))  # (ny, nx)


# ============================================================================ solver

def _offset_limits(hk):
    """Bounds of one offset step for a region whose thinnest interior film is ``hk`` (m): a
    step never closes the film by more than half nor opens it more than twice (at least 0.1 um,
    so a film at the floor can reopen); a film already closed is reopened."""
    if hk > 0.0:
        return -0.5 * hk, max(hk, 1e-7)
    lo = -hk + 1e-9
    return lo, lo + 1e-7


def _region_min_film(mask, interior, h_raw):
    """Thinnest interior film (m, unfloored) of a floating region: the ``hk`` of its step bounds."""
    return float(np.min(np.where((mask > 0) & interior, h_raw, np.inf)))


def _region_box(mask):
    """(a, b, s0, s1) of a floating region's (ny, nx) mask: the residual rows its offset moves
    are the columns a..b-1 (its own +- 2, the upwind Couette stencil's reach; the Poiseuille
    faces reach 1), and s0..s1-1 adds the 2 columns on each side that a residual there reads
    (clipped to the grid; test_reynolds fails with 1)."""
    nx = mask.shape[1]
    c = np.nonzero(mask.any(axis=0))[0]
    a, b = max(0, int(c[0]) - 2), min(nx, int(c[-1]) + 3)
    return a, b, max(0, a - 2), min(nx, b + 2)


def _offset_column(p, h, rho, eta, gp, F, mask, box, u, dx, dy, dtinv, fixed):
    """dF/dc of a floating region's offset c by a one-sided difference of the residual F (zero
    on the ``fixed`` rows), computed on the region's columns (``box``, :func:`_region_box`)
    instead of the whole grid: the same numbers (a ring region is ~2 % of the paper mesh's
    columns).  Returns the (ny, nx) column."""
    a, b, s0, s1 = box
    hb = np.ascontiguousarray(h[:, s0:s1])
    mb = np.ascontiguousarray(mask[:, s0:s1])
    hk = float(np.min(np.where(mb > 0, hb, np.inf)))
    delta = 1e-4 * max(hk, 1e-9)
    hpert = hb + delta * mb
    rb = np.ascontiguousarray(rho[:, s0:s1])
    ny, w = hb.shape
    par = ny * w >= _PAR_MIN_NODES  # (a region may span the whole film)
    Axp = np.empty((ny, w - 1))
    Ayp = np.empty((ny - 1, w))
    (_faces if par else _faces_s)(rb, hpert, np.ascontiguousarray(eta[:, s0:s1]), Axp, Ayp)
    Fb = np.empty((ny, w))
    (_residual if par else _residual_s)(np.ascontiguousarray(p[:, s0:s1]), rb * hpert,
                                        np.ascontiguousarray(gp[:, s0:s1]), Axp, Ayp, u, dx, dy, dtinv, Fb)
    sk = np.zeros(F.shape)
    sk[:, a:b] = (Fb[:, a - s0:b - s0] - F[:, a:b]) / delta
    sk[fixed] = 0.0
    return sk


def _scaling_step(load, target, hk):
    """Offset step from the hydrodynamic scaling load ~ h^-2 towards the target (the film
    ``hk`` changes by a factor sqrt(load / target), clipped to 0.5-2)."""
    ratio = max(load, 1e-30) / max(target, 1e-30)
    return hk * (min(max(math.sqrt(ratio), 0.5), 2.0) - 1.0) if hk > 0 else 0.0


def _outer_offsets(offsets, loads, targets, hks, B, prev, grow):
    """Next floating offsets of the outer iteration (the bordered Newton did not converge),
    each pair (offsets, loads) at a pressure converged for those offsets: a Broyden (secant)
    iteration on the region loads, ``B`` ~ dload/doffset (n x n, updated in place; it starts
    from the last bordered system's Schur matrix), ``prev`` the previous (offsets, loads) or
    None.  The regions are coupled (a compression ring's offset moved the oil-control ring's
    load by 3 %), so one matrix, not a secant per region.  Each step is bounded as in the
    bordered Newton (:func:`_offset_limits`).  ``grow`` (per region, updated in place) doubles
    the scaling step while successive ones go the same way without reaching the target: a
    lightly loaded compression ring's load rose from 72 to 80 N as its film opened from 20 to
    28 um before falling through the 69 N target at 43 um (-60 deg, 225x23), a hump that the
    secant only turns back at."""
    if prev is not None:
        dc = offsets - prev[0]
        dl = loads - prev[1]
        nn = float(dc @ dc)
        if nn > 0.0:
            B += np.outer(dl - B @ dc, dc) / nn
    try:
        step = np.linalg.solve(B, targets - loads)
    except np.linalg.LinAlgError:
        step = np.full(len(offsets), np.nan)
    new = offsets.copy()
    for k, hk in enumerate(hks):
        sk = step[k]
        if not math.isfinite(sk) or sk * (loads[k] - targets[k]) < 0.0:
            # no usable sensitivity, or it points the wrong way (the load falls as the film
            # opens): hydrodynamic scaling load ~ h^-2 towards the target, growing while the
            # load error keeps its sign
            sk = _scaling_step(loads[k], targets[k], hk)
            if grow[k] * sk > 0.0:
                grow[k] = math.copysign(2.0 * abs(grow[k]), sk)
            else:
                grow[k] = math.copysign(1.0, sk)
            sk *= abs(grow[k])
        else:
            grow[k] = 0.0
        lo, hi = _offset_limits(hk)
        new[k] = offsets[k] + min(max(sk, lo), hi)
    return new


@_one_blas_thread
def solve_reynolds(h_rigid_m, dx_m, dy_m, u_m_s, lubricant, *, h_prev_m=None, rho_prev=None,
                   dt_s=None, elastic=None, p_init_Pa=None, floating: Sequence[FloatingRegion] = (),
                   tol=1e-5, max_iter=100, ein_radius=2, ambient_Pa=0.0, cavitation_Pa=None,
                   mg_cycles=None, ein_far=None, residual_tol=None, ambient_mask=None,
                   callback=None, coarse_elastic=None) -> ReynoldsResult:
    """Solve the Reynolds equation with cavitation; see the module docstring for the API."""
    h_r = _field("h_rigid_m", h_rigid_m)
    nx, ny = h_r.shape
    if nx < 3 or ny < 3:
        raise SolverInputError(f"h_rigid_m: needs at least 3 x 3 nodes (edges are p = ambient), got {h_r.shape}")
    dx = _finite_scalar("dx_m", dx_m, positive=True)
    dy = _finite_scalar("dy_m", dy_m, positive=True)
    u = _finite_scalar("u_m_s", u_m_s)
    if not isinstance(lubricant, Lubricant):
        raise SolverInputError(f"lubricant: must be a Lubricant, got {type(lubricant).__name__}")
    if (h_prev_m is None) != (dt_s is None):
        raise SolverInputError("h_prev_m: h_prev_m and dt_s must be given together (or neither, steady)")
    dtinv = 0.0
    if dt_s is not None:
        dtinv = 1.0 / _finite_scalar("dt_s", dt_s, positive=True)
        h_prev = _field("h_prev_m", h_prev_m, h_r.shape)
        if np.any(h_prev <= 0):
            raise SolverInputError("h_prev_m: previous film must be positive")
    if rho_prev is not None:
        if dt_s is None:
            raise SolverInputError("rho_prev: only meaningful with h_prev_m and dt_s")
        rho_prev = _field("rho_prev", rho_prev, h_r.shape)
        if np.any(rho_prev <= 0):
            raise SolverInputError("rho_prev: density must be positive")
    if elastic is None:
        elastic = _rigid_influence(nx, ny, dx, dy)
    elif not isinstance(elastic, ElasticInfluence):
        raise SolverInputError(f"elastic: must be an ElasticInfluence or None, got {type(elastic).__name__}")
    elif elastic.shape != (nx, ny) or not (math.isclose(elastic.dx_m, dx, rel_tol=1e-9)
                                          and math.isclose(elastic.dy_m, dy, rel_tol=1e-9)):
        raise SolverInputError(f"elastic: built for grid {elastic.shape} dx={elastic.dx_m:g} dy={elastic.dy_m:g}, "
                               f"film is {(nx, ny)} dx={dx:g} dy={dy:g}")
    tol = _finite_scalar("tol", tol, positive=True)
    rtol_res = tol if residual_tol is None else _finite_scalar("residual_tol", residual_tol, positive=True)
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise SolverInputError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    if isinstance(ein_radius, bool) or not isinstance(ein_radius, (int, np.integer)) or ein_radius < 0:
        raise SolverInputError(f"ein_radius: must be an integer >= 0, got {ein_radius!r}")
    if coarse_elastic is not None and not isinstance(coarse_elastic, (bool, np.bool_, CoarseElasticCache)):
        raise SolverInputError("coarse_elastic: must be None (adaptive), True, False or a CoarseElasticCache, "
                               f"got {type(coarse_elastic).__name__}")
    if callback is not None and not callable(callback):
        raise SolverInputError(f"callback: must be callable or None, got {type(callback).__name__}")
    amb = _finite_scalar("ambient_Pa", ambient_Pa)
    pcav = amb if cavitation_Pa is None else _finite_scalar("cavitation_Pa", cavitation_Pa)
    if pcav > amb:
        raise SolverInputError("cavitation_Pa: must not exceed ambient_Pa")
    regions = list(floating)
    masks = []
    taken = np.zeros((nx, ny), dtype=bool)
    if ambient_mask is not None:
        vent = np.asarray(ambient_mask)
        if vent.shape != (nx, ny) or vent.dtype != bool:
            raise SolverInputError(f"ambient_mask: must be a bool array of shape {(nx, ny)}")
        taken |= vent
    for k, reg in enumerate(regions):
        if not isinstance(reg, FloatingRegion):
            raise SolverInputError(f"floating[{k}]: must be a FloatingRegion")
        m = np.asarray(reg.mask)
        if m.shape != (nx, ny) or m.dtype != bool:
            raise SolverInputError(f"floating[{k}].mask: must be a bool array of shape {(nx, ny)}")
        if not m[1:-1, 1:-1].any():
            raise SolverInputError(f"floating[{k}].mask: covers no interior node")
        if np.any(taken & m):
            raise SolverInputError(f"floating[{k}].mask: overlaps another region or the ambient_mask")
        taken |= m
        _finite_scalar(f"floating[{k}].target_load_N", reg.target_load_N)
        _finite_scalar(f"floating[{k}].offset_init_m", reg.offset_init_m)
        masks.append(np.ascontiguousarray(m.T).astype(float))
    boxes = [_region_box(m) for m in masks]
    mask_stack = np.array(masks) if masks else np.zeros((0, ny, nx))  # (_film)
    film_rows = np.empty(ny)
    if p_init_Pa is not None:
        p0 = _field("p_init_Pa", p_init_Pa, h_r.shape)
    else:
        p0 = np.full((nx, ny), amb)

    # ------------------------------------------------------------------ set-up (ny, nx)
    rigid = elastic.rigid
    r = 0 if rigid else min(int(ein_radius), nx - 1)
    K_near = elastic.near_field(r) if not rigid else np.zeros(2 * r + 1)
    K = K_near
    # band half-width of the line Jacobian: Couette stencil (2 upwind nodes) + EIN radius
    b = (r + 2) if (lubricant.compressible or not rigid) else 1
    linear = rigid and lubricant.is_constant and not regions
    hr = np.ascontiguousarray(h_r.T)
    p = np.array(p0.T, order="C")  # one copy (the caller's p_init is never written)
    np.maximum(p[1:-1, 1:-1], pcav, out=p[1:-1, 1:-1])
    p[0, :] = p[-1, :] = amb
    p[:, 0] = p[:, -1] = amb
    offsets = np.array([float(reg.offset_init_m) for reg in regions])
    targets = np.array([float(reg.target_load_N) for reg in regions])
    area = _trap_weights(nx, ny, dx, dy)
    region_area = [area * m for m in masks]  # trapezoidal weights of each floating region (its load rows)
    interior = np.zeros((ny, nx), dtype=bool)
    interior[1:-1, 1:-1] = True
    if ambient_mask is not None:
        interior &= ~np.ascontiguousarray(vent.T)
        p[~interior] = amb
    gp_fixed = None
    if dtinv:
        hp_t = np.ascontiguousarray(h_prev.T)
        gp_fixed = None if rho_prev is None else np.ascontiguousarray((rho_prev * h_prev).T)
    mg = _workspace(ny, nx, b)
    par = nx * ny >= _PAR_MIN_NODES
    k_faces = _faces if par else _faces_s
    k_film = _film if par else _film_s
    k_lumped_diag = _lumped_diag if par else _lumped_diag_s
    k_residual = _residual if par else _residual_s
    k_assemble = _assemble if par else _assemble_s
    k_masked_copy = _masked_copy if par else _masked_copy_s
    k_masked_update = _masked_update if par else _masked_update_s
    k_source = _source if par else _source_s
    k_front_extend = _front_extend if par else _front_extend_s
    k_lcp_lines = _lcp_lines if par else _lcp_lines_s
    k_phi_rows = _phi_rows if par else _phi_rows_s
    k_active_set = _active_set if par else _active_set_s
    k_take_step = _take_step if par else _take_step_s
    k_cond = _conductance_terms if par else _conductance_terms_s
    rows = np.zeros((ny, 3))  # per-line reductions of _phi_rows and _take_step
    free_fmax = np.zeros(ny)  # per-line max |F| / J_ii on the free nodes (_active_set)
    line_lcp = b == 1  # tridiagonal line Jacobian: projected line sweep before each Newton step
    # (the line sweep's change, the swept state and residual, and -dP: written in full each
    # iteration; like F, diag, rhs, e and the face conductances below, whose kernels write
    # every node, they come uninitialised: a zeroed 1800x180 array costs 0.2 ms)
    dP, ps_l, Fs_l, ndP = (np.empty((ny, nx)) for _ in range(4)) if line_lcp else (None,) * 4
    band_sweep = not line_lcp and _BAND_SWEEP  # banded: the sweep predicts the free set (below)
    dPb = np.zeros((ny, nx)) if band_sweep else None
    pois_t = (np.zeros((ny, nx, 3)), np.zeros((ny, nx)), np.zeros((ny, nx)), np.zeros((ny, nx))) \
        if band_sweep else None
    L0 = mg.fine
    w_t = np.zeros((ny, nx))
    p_w = None  # the pressure whose deflection w_t holds
    w_err = w_max = 0.0  # bound of w_t's round-off from single-precision increments; max |w_t| when fresh
    dp_w, w_inc = (None, None) if rigid else (np.empty((ny, nx)), np.empty((ny, nx)))
    Axf = np.empty((ny, nx - 1))
    Ayf = np.empty((ny - 1, nx))
    F = np.empty((ny, nx))
    diag = np.empty((ny, nx))
    rhs = np.empty((ny, nx))
    e = np.empty((ny, nx))  # (each linear solve starts by zeroing it)
    zero_gp = np.zeros((ny, nx))
    # far-field lumping weight: None = adaptive (starts with the near field only and swaps
    # 0 <-> _EIN_FAR after a stagnating GMRES solve, see below); a number fixes it
    ein_auto = ein_far is None
    ein_far = 0.0 if ein_auto else _finite_scalar("ein_far", ein_far, nonneg=True)
    gm_ratio = 0.0
    # weight of node i in its own upwind Couette stencil (the diagonal of d/dx)
    wself = np.empty(nx)
    _couette_self_weights(nx, u, dx, wself)
    # two-level (coarse elastic) GMRES preconditioner: None = adaptive (switched on for the rest
    # of the solve after a GMRES solve of _COARSE_AFTER iterations), True / False forces it
    # (a CoarseElasticCache: its hint, and its factor while it fits - see CoarseElasticCache)
    cache = coarse_elastic if isinstance(coarse_elastic, CoarseElasticCache) else None
    if cache is not None:
        coarse_mode = cache.hint
        reuse = cache._factor if cache.hint else None
    else:
        coarse_mode = None if coarse_elastic is None else bool(coarse_elastic)
        reuse = None
    coarse_on = bool(coarse_mode)
    coarse, coarse_stale = None, False
    coarse_used = False
    coarse_reused = False
    ein_ratio = {}  # last GMRES residual ratio of the Newton system with each lumping weight
    nit_linear = 0
    if mg_cycles is None:
        mg_cycles = 8 if linear else 2
    mg_rtol = 1e-4 if linear else 0.05
    # GMRES to a relative residual of 3e-2 (at least _GM_MIN_ITER, at most 20 iterations): the EIN Newton converges
    # linearly, so tighter steps cost more GMRES than they save Newton iterations (warm bench
    # solves: 900x90 75 -> 47 GMRES iterations at 1e-3 -> 3e-2, 1800x180 108 -> 89, the same
    # Newton count)
    gm_rtol, gm_maxit = _GM_RTOL, 20
    h_floor = 1e-12
    history = []
    pchange = math.inf
    pchange_prev = math.inf
    success = False
    interrupted = False
    message = ""
    omega = 1.0
    prev_merit = math.inf
    fixed_prev = None
    fixed_setup = None  # the active set of the last full multigrid set-up
    S = np.zeros((ny, nx))
    spec_buf = np.zeros((ny, nx), dtype=bool)
    op = None  # (elastic: the last iteration's Newton operator, whose bands the next one takes over)
    A_n, A3h_n, cA_n = (None, None, None) if rigid else (np.empty((ny, nx)) for _ in range(3))
    nit = 0
    loads = np.zeros(len(regions))
    outer = False  # floating offsets by the outer iteration (after _OFFSET_OUTER_AFTER, see below)
    outer_B = outer_prev = None  # its load sensitivity and previous (offsets, loads)
    outer_grow = np.zeros(len(regions))
    M_last = None  # Schur matrix (dload/doffset) of the last bordered system
    res_norm = math.inf

    def assemble():  # the EIN Jacobian's unmasked rows and diagonal at the current iterate (h, rho, K, ...)
        k_assemble(Axf, Ayf, rho, drho, h, hs, K, r, u, dx, dy, dtinv, b, L0.B0u, L0.ymu, L0.ypu, diag, b == 1)

    for it in range(max_iter + 1):
        # ----- state at the current iterate (a linear problem's film, density, viscosity and
        # face conductances do not depend on p: kept from the first iteration)
        if not rigid:
            if (it > 0 and pchange <= _DEFL_INCR and hmin_raw > 0.0
                    and w_err + _DEFL_SINGLE_ERR * pchange * w_max <= 0.1 * tol * hmin_raw):
                # the deflection of the last step's change in single precision, added, while the
                # increments' round-off stays under a tenth of tol times the least film (_DEFL_INCR)
                np.subtract(p, p_w, out=dp_w)
                elastic._deflect_t(dp_w, w_inc, single=True)
                w_t += w_inc
                w_err += _DEFL_SINGLE_ERR * float(np.abs(w_inc).max())
            else:
                elastic._deflect_t(p, w_t)
                w_err, w_max = 0.0, float(np.abs(w_t).max())
            p_w = p
        if not (linear and it > 0):
            # h = hr + w (+ the regions' offsets).  Edge nodes (p = ambient) are a cut through a
            # continuous film - for a ring, the other side's half of the same ring - where the
            # one-sided pressure field underestimates the deflection; their film is taken no
            # thinner than at the interior neighbour (it only enters the Reynolds equation
            # through the edge faces).  The film must be positive where the Reynolds equation is
            # solved (interior nodes: hmin_raw); h is floored at h_floor.  (One pass, _film.)
            h_raw, h = np.empty((ny, nx)), np.empty((ny, nx))
            k_film(hr, w_t, offsets, mask_stack, h_floor, h_raw, h, film_rows)
            hmin_raw = float(film_rows.min())
            rho = lubricant.density(p)
            eta = lubricant.viscosity(p)
            drho = lubricant.ddensity_dp(p)
            g = rho * h
            if dtinv:
                gp = gp_fixed if gp_fixed is not None else rho * hp_t
                hs = h if gp_fixed is not None else h - hp_t
            else:
                gp = zero_gp
                hs = zero_gp
            k_faces(rho, h, eta, Axf, Ayf)
        k_residual(p, g, gp, Axf, Ayf, u, dx, dy, dtinv, F)
        if not rigid:
            # Effective influence: near field along the line exactly; the rest of the
            # deflection that a smooth pressure change over the pressurised zone produces
            # (window of the pressurised extent) lumped on the diagonal with weight ein_far.
            ext_x, ext_y = (n // 2 for n in _pressurised_extent(p, pcav))
            K = K_near.copy()
            lump = elastic.window_sum(ext_x, ext_y) - float(K_near.sum())
            K[r] += ein_far * lump
        # b = 1 (rigid, incompressible): the Couette and squeeze terms have no pressure derivative.
        # A linear problem's Jacobian does not change with p: assembled once (the unmasked rows
        # are kept apart from the masked operator of the multigrid).
        if not (linear and it > 0):
            assemble()
        # The semismooth rule and the residual measure scale F by the diagonal of the EIN
        # Jacobian *with* the far field lumped at weight _EIN_FAR, whichever weight the
        # preconditioner uses now: the convergence test (residual_tol) and the active set
        # must not depend on the preconditioner (without it the near-field diagonal is ~10x
        # smaller, so the same state measured ~10x worse).
        diag_s = diag
        if not rigid and ein_far != _EIN_FAR:
            diag_s = np.empty((ny, nx))
            k_lumped_diag(diag, ((_EIN_FAR - ein_far) * lump) * (u * wself + dtinv), rho, interior, diag_s)
        k_phi_rows(p, F, diag_s, interior, pcav, rows)
        if rows[:, 2].any():
            message = f"diverged at iteration {it}: non-finite Reynolds residual"
            break
        p_max = float(rows[:, 1].max())
        pscale = max(p_max - pcav, 1.0)
        res_norm = float(rows[:, 0].max()) / pscale
        loads = np.array([float(np.sum(p * ra)) for ra in region_area])
        load_err = float(np.max(np.abs(loads - targets) / np.maximum(np.abs(targets), 1e-3))) if regions else 0.0
        history.append((res_norm, pchange, load_err, nit_linear))
        if it > 0 and res_norm <= rtol_res and pchange <= tol and load_err <= rtol_res and hmin_raw > 0:
            success = True
            message = "converged"
            break
        if callback is not None and callback(nit, res_norm, pchange):
            interrupted = True
            message = f"stopped by the callback after {nit} Newton iterations"
            break
        if it == max_iter:
            message = (f"iteration cap reached: max_iter={max_iter} Newton iterations without convergence "
                       f"(residual {res_norm:.3g}, pressure change {pchange:.3g}, load error {load_err:.3g}, "
                       f"tol {tol:g}, residual_tol {rtol_res:g})")
            break
        if (regions and not outer and it >= _OFFSET_OUTER_AFTER
                and any(hh[2] > rtol_res for hh in history[-_OFFSET_OUTER_WINDOW:])):
            # The bordered Newton has not converged and the loads have not settled: seen as a
            # limit cycle in which the active set at a lightly loaded ring's cavitation front
            # and the ring's offset drive each other (a cold steady start at -60 deg, 225x23:
            # period 4, load error 0.001-0.02, pressure change 0.008-0.07 up to the cap).  A
            # slow pressure with settled loads (the piezoviscous EHL line contact of the tests:
            # 83 iterations, load error <= 1e-7) keeps the bordered Newton.  From here the
            # offsets are held while the pressure converges, then moved by a Broyden step on
            # the region loads (_outer_offsets).
            outer = True
        # An outer step needs the loads only as accurately as it corrects them: the pressure is
        # converged to a pressure change of _OFFSET_OUTER_FORCING x the load error (tol once the
        # loads are within residual_tol, so the solve's own test is unchanged).  Fully converged
        # each time (5-12 Newton iterations an outer step), the first lead-in solve of the
        # default run's minor side (-84 deg, 225x23, cold) hit the 100-iteration cap after 5
        # outer steps at a load error of 0.48; with 0.1 it converges in 89 (0.03: the cap at a
        # load error of 0.026; 0.3: 94), and test_floating_outer's solve in 68 instead of 71.
        # (Measured with single-iteration GMRES solves; since _GM_MIN_ITER that lead-in solve
        # converges in 25 before the fallback, test_floating_outer's in 69 through it.)
        if outer and res_norm <= rtol_res and pchange <= max(tol, _OFFSET_OUTER_FORCING * load_err):
            nit += 1
            hks = [_region_min_film(m, interior, h_raw) for m in masks]
            if outer_B is None:
                outer_B = M_last.copy() if M_last is not None and np.all(np.isfinite(M_last)) else \
                    np.diag([-2.0 * max(loads[k], 1e-30) / max(hks[k], 1e-12) for k in range(len(regions))])
            new = _outer_offsets(offsets, loads, targets, hks, outer_B, outer_prev, outer_grow)
            outer_prev = (offsets.copy(), loads.copy())
            offsets = new
            pchange = math.inf
            prev_merit = math.inf
            continue
        nit += 1
        # ----- projected x-line sweep (tridiagonal line Jacobian): the Reynolds boundary of each
        # line moves to where the linearised line problem puts it, in one sweep - the pointwise
        # active-set rule frees one node per line and iteration (a diverging, nearly parallel
        # skirt film has a Reynolds-boundary tail hundreds of nodes long).  The sweep's change
        # dP is part of this iteration's step (damped with it); F is updated linearly.
        ps, Fs = p, F
        if line_lcp:
            dP.fill(0.0)
            for color in (0, 1):
                k_lcp_lines(L0.B0u, L0.ymu, L0.ypu, F, p, pcav, interior, u < 0.0, color, dP)
            ps, Fs = ps_l, Fs_l
            np.add(p, dP, out=ps)
            np.negative(dP, out=ndP)
            mg.residual_unmasked(F, ndP, Fs)
        # ----- active set of the semismooth Newton step
        fixed = np.empty((ny, nx), dtype=bool)
        dpA = np.empty((ny, nx))
        k_active_set(ps, Fs, F, diag_s, interior, pcav, fixed, dpA, free_fmax)
        # Growth of the pressurised set: the pointwise active-set rule frees only the node
        # next to the free set per iteration, while a Reynolds (p = dp/dx = 0) boundary in a
        # diverging gap may have to advance many nodes.  Near such a boundary
        # p ~ a (x_b - x)^2 with a = S / (2 A) (S: Couette + squeeze source at the first
        # cavitated node, A: face conductance), so the last pressurised node predicts the
        # distance to the boundary, sqrt((p_e - p_cav) / a); the nodes up to there are freed
        # and the Newton step re-activates those that come out below p_cav.  Only where the
        # pointwise rule itself asks for growth (F < 0 at the first cavitated node), so a
        # state that satisfies the complementarity conditions is never disturbed.
        # The extension is a predictor for the first iterations only: near convergence it
        # would free and re-fix the same band of nodes every iteration (a limit cycle of the
        # active set, seen on ring contacts near TDC), so later iterations use the pointwise rule.
        if it < _FRONT_EXTEND_ITERS and not line_lcp:
            k_source(p, g, gp, u, dx, dtinv, S)
            k_front_extend(p, pcav, F, S, Axf, dx, spec_buf)
            release = spec_buf & interior
            fixed &= ~release
            dpA[release] = 0.0
        if band_sweep:
            # Banded line Jacobian (elastic or compressible): the pointwise rule moves a
            # creeping Reynolds boundary about a node per line and iteration for the whole solve
            # (a paper-mesh ring-pack state freed 70-250 nodes per iteration for 8 iterations
            # after the extension above had stopped).  The projected line sweep above, run on
            # the Poiseuille operator alone (tridiagonal lines, an M-matrix) with the full
            # residual F, predicts each line's boundary: the cavitated nodes it pressurises are
            # freed (dpA = 0), and the Newton step on the full Jacobian sets their pressure.
            # Nodes are only freed, never fixed, and a solution of the complementarity problem
            # is a fixed point of the sweep (F = 0 where p > p_cav, F >= 0 where p = p_cav: z =
            # p - p_cav solves each line's problem, whose solution is unique for an M-matrix), so
            # a converged state is left alone.  (The band's own tridiagonal part, with the
            # Couette and elastic entries, is no M-matrix: a cold 225x23 skirt solve to 1e-9
            # then cycled to the iteration cap.)
            # After the first 5 iterations the mirrored sweep (elimination from the downstream
            # end) runs as well and the union of both is freed: the Brennan-Schwartz projection
            # is exact where a line's pressurised part lies upstream of its cavitated part, not
            # where pressure re-forms downstream of a cavitated zone - a ring face's far edge,
            # whose boundary then crept a node per line and iteration (bench/ringpack.py --mesh
            # 1800x180, first 8 solves: 79 -> 72 Newton iterations, the first lead-in state
            # 15 -> 11).  Not in the first iterations: there it brought back the limit cycle of
            # the default run's first solve (66 Newton iterations with the offsets' fallback
            # instead of 17, test_floating_outer.py).  Since the free nodes' step limit
            # (_STEP_THETA, below) that solve takes the fallback either way, in 71 Newton
            # iterations with the gate and 78 without; the ring-pack solves from one cached
            # warm-up state take 51 Newton / 104 GMRES iterations with it, 51 / 105 without.
            k_assemble(Axf, Ayf, rho, drho, h, hs, K, r, u, dx, dy, dtinv, 1, *pois_t, True)
            upwind_rev = u < 0.0
            directions = (upwind_rev,) if it < _MIRROR_SWEEP_AFTER else (upwind_rev, not upwind_rev)
            release = np.zeros_like(fixed)
            for reverse in directions:
                dPb.fill(0.0)
                for color in (0, 1):
                    k_lcp_lines(*pois_t[:3], F, p, pcav, interior, reverse, color, dPb)
                release |= fixed & interior & (dPb > pcav - p)
            fixed &= ~release
            dpA[release] = 0.0
        if np.any(dpA):
            mg.residual_unmasked(-Fs, dpA, rhs)
        else:
            np.negative(Fs, out=rhs)
        np.copyto(rhs, 0.0, where=fixed)
        # The multigrid smooths and computes residuals with the masked operator: a copy of the
        # unmasked rows with the fixed nodes taken out, made again whenever they or the active
        # set change.  A linear problem (constant coefficients) with the active set of the last
        # iteration keeps that copy and its factorisation.
        # Rigid: the coarse levels of the last full set-up are kept while the active set has
        # moved by at most _MG_KEEP of the nodes since then (the fine level, which defines the
        # solution, is always refactored): the warm bench solves move 0.03-0.05 % in their second
        # Newton iteration and 0-0.001 % in the third, with the same V-cycle counts either way
        # (bench/ab.py rigid 1800x180: 212 -> 196 ms).  (At ~1 % the stale coarse operator took 8
        # V-cycles instead of 2-3 at 1800x180; again with the line sweep, where the later steps
        # change 1.8-2.6 % of the nodes: 12 instead of 7.)  Elastic solves rebuild them: their
        # operator changes with the pressure too, and kept coarse levels cost the ring-pack
        # solve of the paper mesh's first lead-in state 3 more GMRES iterations and 4 s more.
        # Elastic, once only the pressure change is outstanding (eq. 24: residual test met; no
        # floating region) after a step of at most _CHORD_PCHANGE, on the same active set and
        # EIN near field: a chord step with the last iteration's Newton operator and factors.
        same_set = fixed_prev is not None and np.array_equal(fixed, fixed_prev)
        chord = (_CHORD_PCHANGE > 0.0 and not rigid and op is not None and not regions
                 and res_norm <= rtol_res and pchange <= _CHORD_PCHANGE and not coarse_stale
                 and same_set and np.array_equal(K, op.K))
        if not chord and not (linear and same_set):
            if linear and fixed_prev is not None:
                # (the unmasked rows of a linear problem are those of the last copy: only the rows
                # next to the nodes whose state changed are written again, 0.03 % of the nodes in
                # the rigid bench's second Newton iteration)
                k_masked_update(fixed, fixed != fixed_prev, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp,
                                L0.mask)
            else:
                k_masked_copy(fixed, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp, L0.mask)
            keep = (rigid and fixed_setup is not None
                    and np.count_nonzero(fixed != fixed_setup) <= _MG_KEEP * fixed.size)
            mg.setup(coarse=not keep)
            if not keep:
                fixed_setup = fixed
        fixed_prev = fixed
        if rigid:
            def lin_solve(bvec, xvec, ref=None, rtol=mg_rtol):
                nonlocal nit_linear
                nit_linear += mg.solve(bvec, xvec, rtol, mg_cycles, ref)[0]
        else:
            # node conductances at this iterate (eta = inf where the viscosity overflowed: a
            # closed node, A = 0), for the conductance term of the GMRES operator
            if not chord:
                k_cond(rho, h, eta, drho, A_n, A3h_n, cA_n)
                op = _NewtonOperator(mg, elastic, K, r, rho, u, dx, dy, dtinv, L0.mask, (p, h, A_n, None), par,
                                     terms=(A3h_n, cA_n), reuse=op)
            if not coarse_on or ein_far != 0.0:
                # (with the far field lumped on the EIN diagonal the V-cycle's corrections are
                # too small next to the coarse one: GMRES stagnated at 0.97 in 20 iterations on
                # a cold 450x45 skirt solve, where it converges with either alone)
                coarse = None
            elif coarse is None or coarse_stale:
                coarse = None  # (a stale LU is freed before its successor is built)
                if reuse is not None:  # (tried once, at the first two-level GMRES solve)
                    coarse = _CoarseElastic.from_factor(mg, op, reuse)
                    coarse_reused = coarse is not None
                    reuse = None
                if coarse is None:
                    if cache is not None:
                        cache._factor = None  # (likewise the cache's)
                    coarse = _CoarseElastic(mg, op)
                coarse_stale = False
            else:
                coarse.refresh(op)  # the factorised coarse operator of an earlier iterate

            def make_coarse():
                nonlocal coarse, coarse_on
                coarse, coarse_on = _CoarseElastic(mg, op), True
                return coarse

            # Forcing term once the residual test holds and the pressure change alone is
            # outstanding (eq. 24): the step's error (~ its relative residual x its size, the
            # size predicted from the last two pressure changes, _late_forcing) need only stay
            # below tol / 10, as on the rigid path; at most _GM_LATE_RTOL, below _EIN_STALL.  Warm
            # bench solves at 1800x180 (5 Newton iterations): the last step's GMRES 8 -> 6
            # iterations, 2.64-2.73 s -> 2.50-2.57 s.  Not with floating regions: the lead-in
            # state of test_floating_outer, which circles a ring-load minimum, then took the
            # 100-iteration cap instead of 69.
            gm_forcing = gm_rtol
            if not regions and res_norm <= rtol_res:
                gm_forcing = _late_forcing(gm_rtol, _GM_LATE_RTOL, tol, pchange, pchange_prev)

            def lin_solve(bvec, xvec, border=None):
                nonlocal gm_ratio, nit_linear, coarse_stale, coarse_used
                had = coarse is not None
                late = coarse_mode is None and ein_far == 0.0 and not had
                k, ratio = _fgmres(mg, bvec, xvec, op, gm_forcing, gm_maxit, border, coarse,
                                   make_coarse if late else None, _COARSE_AFTER)
                nit_linear += k
                gm_ratio = ratio
                coarse_used = coarse_used or coarse is not None
                if had:
                    coarse_stale = k >= _COARSE_REBUILD and coarse.moved() > _COARSE_MOVED
        # floating offsets: the residual's sensitivity to each region's offset (rows of the
        # free nodes), by a one-sided difference of the residual
        cols = []
        if regions and not outer:
            for k in range(len(regions)):
                cols.append(_offset_column(p, h, rho, eta, gp, F, masks[k], boxes[k], u, dx, dy, dtinv, fixed))
        border = None
        if cols and not rigid:
            # elastic: the offsets are solved with the pressure, in one bordered GMRES
            q = targets - loads - np.array([float(np.sum(ra * dpA)) for ra in region_area])
            border = _Border(mg, cols, region_area, q, float(np.linalg.norm(rhs)), targets)
        if line_lcp:  # (b = 1: rigid)
            # The sweep solved part of this Newton system: the linear tolerance stays relative to
            # the residual of the whole step (before the sweep) on the same rows.  Forcing term
            # of a linear problem: the step's error (~ its relative residual x its size, the size
            # predicted from the last two pressure changes, _late_forcing) need only stay below
            # tol / 10.
            forcing = mg_rtol
            if linear:
                forcing = (_late_forcing(mg_rtol, _LIN_LATE_CAP, tol, pchange, pchange_prev)
                           if math.isfinite(pchange) else _MG_FIRST_RTOL)
            lin_solve(rhs, e, float(free_fmax.max()), forcing)  # max |F| / J_ii on the free nodes
        else:
            lin_solve(rhs, e, None if border is None or border.degenerate else border)
        if ein_auto and not rigid:
            # a stagnating preconditioner (GMRES ending above a relative residual _EIN_STALL) is
            # swapped for the other lumping weight unless that one did worse when last tried:
            # near field alone suits the conformal contacts, the lumped far field the hard,
            # piezoviscous EHL spike
            ein_ratio[ein_far] = gm_ratio
            other = _EIN_FAR if ein_far == 0.0 else 0.0
            if gm_ratio > _EIN_STALL and ein_ratio.get(other, 0.0) < gm_ratio:
                ein_far = other
            if it + 1 >= _EIN_NEWTON_STALL:
                # Newton itself stalls (a cold steady start at 900x90 and finer oscillated at a
                # pressure change ~0.04 for 100 iterations with the near field alone; the lumped
                # diagonal converged it in 31): keep the lumped weight for the rest of the solve
                ein_far = _EIN_FAR
                ein_auto = False
        dp = e  # (in place: the next linear solve starts from e = 0)
        dp += dpA
        if line_lcp:
            dp += dP
        # ----- floating offsets: elastic, from the bordered GMRES (above); rigid, by the Schur
        # complement with one multigrid solve per region
        if regions and not outer:
            nreg = len(regions)
            if border is not None:
                Z = list(border.Zt.reshape(nreg, ny, nx))  # M^-1 s_k: moves dp with a clipped dc
                M = -border.Sigma
                if border.degenerate:
                    dc = np.full(nreg, np.nan)
                else:
                    dc = border.dc.copy()
                    # dp holds the step with the raw dc; the loop below takes the clipped one
                    dp = dp + (border.dc @ border.Zt).reshape(ny, nx)
            else:
                Z = []
                for k in range(nreg):
                    zk = np.zeros((ny, nx))
                    lin_solve(cols[k], zk)
                    Z.append(zk)
                M = np.empty((nreg, nreg))
                gvec = np.empty(nreg)
                for k in range(nreg):
                    ak = region_area[k]
                    for m_ in range(nreg):
                        M[k, m_] = -float(np.sum(ak * Z[m_]))
                    gvec[k] = targets[k] - loads[k] - float(np.sum(ak * dp))
                try:
                    dc = np.linalg.solve(M, gvec)
                except np.linalg.LinAlgError:
                    dc = np.full(nreg, np.nan)
            M_last = M
            for k in range(nreg):
                hk = _region_min_film(masks[k], interior, h_raw)
                if not math.isfinite(dc[k]):
                    # degenerate sensitivity (e.g. no pressure yet): hydrodynamic scaling
                    # load ~ h^-2 towards the target
                    dc[k] = _scaling_step(loads[k], targets[k], hk)
                lo, hi = _offset_limits(hk)
                dc[k] = min(max(dc[k], lo), hi)
                dp = dp - dc[k] * Z[k]
        else:
            dc = np.zeros(len(regions))
        # ----- damping (elastic far field converges through this outer iteration).  The first
        # full step from a warm start is never taken as a sign of divergence: on a changed
        # film its residual may exceed the start's (measured 5.5e-5 -> 9.4e-5 on the 900x90
        # bench case) while the pressure change drops; halving there cost 2 Newton iterations.
        merit = res_norm + load_err
        if not linear:
            if merit > prev_merit * 1.5 and it > 1:
                omega = max(0.2, 0.5 * omega)
            elif merit < prev_merit:
                omega = min(1.0, 1.25 * omega)
        prev_merit = merit
        # trust region: one step may at most triple the peak pressure above p_cav (guards the
        # piezoviscous Newton against run-away spikes that lock a node with eta -> inf)
        om = omega
        if not linear:
            pk = p_max - pcav
            dmax = float(dp.max())
            if pk > 0.0 and dmax > 2.0 * pk:
                om = omega * 2.0 * pk / dmax
        p_new = np.empty((ny, nx))
        # Banded line Jacobian: a free node's pressure falls by at most _STEP_THETA of its
        # excess over p_cav in one step; it closes through the active-set rule of the next
        # iteration.  The projected step max(p + dp, p_cav) closed the compression ring's
        # starved inlet (its first 4 pressurised nodes, 1-18 % of the peak pressure) on
        # single lines of a paper-mesh ring-pack solve, the next iterations re-opened it,
        # and the load took ~5 iterations to recover (so also with the GMRES solved to
        # 1e-7: the step itself overshoots there).  bench/ringpack.py --mesh 1800x180,
        # first 8 solves from one warm-up state: 72 -> 51 Newton iterations (129 -> 104
        # GMRES); 0.5: 62, 0.95: 49, 0.99: 47.  A converged state is left alone (dp -> 0).
        keep = 0.0 if line_lcp else 1.0 - _STEP_THETA
        k_take_step(p, dp, om, pcav, amb, interior, fixed, keep, p_new, rows)
        pchange_prev = pchange
        pchange = float(rows[:, 0].max()) / max(float(rows[:, 1].max()) - pcav, 1.0)
        p = p_new
        offsets = offsets + om * dc

    # ------------------------------------------------------------------ result
    hmin_raw_final = hmin_raw
    if success and hmin_raw_final <= 0:
        success = False
        message = "film thickness not positive"
    load = float(np.sum(p * area))
    cav = float(np.mean((p[1:-1, 1:-1] - pcav) <= 0.0))
    result = ReynoldsResult(
        success=bool(success), message=message, nit=int(nit),
        p_Pa=p.T, h_m=h.T, deflection_m=np.zeros((nx, ny)) if rigid else w_t.T,
        rho=rho.T, eta=eta.T, offsets_m=tuple(float(c) for c in offsets),
        load_N=load, region_loads_N=tuple(float(x) for x in loads), residual=res_norm,
        pressure_change=float(pchange), min_film_m=hmin_raw_final, cavitated_fraction=cav,
        dx_m=dx, dy_m=dy, u_m_s=u, nit_linear=int(nit_linear), history=tuple(history),
        interrupted=interrupted, coarse_elastic_used=coarse_used, coarse_elastic_reused=coarse_reused,
    )
    if cache is not None and not interrupted:
        cache.hint = result.next_coarse_elastic
        cache._factor = _CoarseFactor(coarse) if cache.hint and coarse is not None else None
    return result


def _check_result(result):
    if not isinstance(result, ReynoldsResult):
        raise SolverInputError(f"result: must be a ReynoldsResult, got {type(result).__name__}")


def shear_stress_liner(result, sliding_speed_m_s, dx_m):
    """Viscous shear stress (Pa) exerted by the film on the liner, along +x, (nx, ny).

    With the liner at rest and the piston sliding at ``sliding_speed_m_s`` (+x), the velocity
    profile across the film (z = 0 on the liner) is u(z) = U z/h + (dp/dx)(z^2 - z h)/(2 eta),
    so ``tau_liner = eta du/dz|_0 = eta U / h - (h/2) dp/dx`` (Couette + Poiseuille).  The
    shear on the piston surface, along +x, is ``-(eta U / h + (h/2) dp/dx)``.  Cavitated
    zones are treated as full film (an upper bound of the Couette shear there).
    """
    _check_result(result)
    U = _finite_scalar("sliding_speed_m_s", sliding_speed_m_s)
    dx = _finite_scalar("dx_m", dx_m, positive=True)
    dpdx = np.gradient(result.p_Pa, dx, axis=0)
    return result.eta * U / result.h_m - 0.5 * result.h_m * dpdx


def friction_force_liner(result, sliding_speed_m_s, dx_m, dy_m):
    """Integral (N, along +x) of :func:`shear_stress_liner` over the domain (trapezoid)."""
    tau = shear_stress_liner(result, sliding_speed_m_s, dx_m)
    dy = _finite_scalar("dy_m", dy_m, positive=True)
    nx, ny = tau.shape
    return float(np.sum(tau * _trap_weights(nx, ny, dx_m, dy).T))
