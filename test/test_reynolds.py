"""Reynolds solver against closed forms (tolerances tied to their error source)."""
import dataclasses
import math
import warnings

import numpy as np
import pytest

from pistontribo_ros.core import reference_solutions as ref
from pistontribo_ros.core.elastic import ElasticInfluence
from pistontribo_ros.core.errors import SolverInputError
from pistontribo_ros.core.lubricant import Lubricant
from pistontribo_ros.core.reynolds import (FloatingRegion, ReynoldsResult, friction_force_liner,
                                           shear_stress_liner, solve_reynolds)

ISO = Lubricant(viscosity_Pa_s=0.01, density_kg_m3=850.0, piezoviscous=False, compressible=False)


def long_bearing(h_x):
    """A 1-D film on a 2-D grid: one interior line (ny = 3, edges at ambient) whose width dy
    is 1000 x the length, so side leakage through the y faces is (L/dy)^2 ~ 1e-6 relative
    (the long-bearing limit of the closed forms)."""
    return np.repeat(np.asarray(h_x)[:, None], 3, axis=1)


# ----------------------------------------------------------------------------- slider
L, HO, K, U = 0.01, 10e-6, 2.0, 1.0


def slider(nx):
    x = np.linspace(0.0, L, nx)
    dx = x[1] - x[0]
    dy = 1e3 * L
    res = solve_reynolds(long_bearing(HO * (K - (K - 1) * x / L)), dx, dy, U / 2, ISO, tol=1e-9)
    assert res.success, res.message
    p = res.p_Pa[:, 1]
    w = res.load_N / dy
    w_trap = np.trapezoid(p, x)
    xcp = np.trapezoid(p * x, x) / w_trap
    return res, w, xcp


def test_slider_load_and_centre_of_pressure():
    res, w, xcp = slider(401)
    w_ref = ref.slider_load_per_width(ISO.viscosity_Pa_s, U, L, HO, K)
    xcp_ref = ref.slider_centre_of_pressure(ISO.viscosity_Pa_s, U, L, HO, K)
    # O(dx^2) discretisation error, ~6e-6 at 401 nodes (see the convergence test)
    assert w == pytest.approx(w_ref, rel=1e-4)
    assert xcp == pytest.approx(xcp_ref, abs=1e-4 * L)
    # no cavitation in a converging wedge
    assert res.cavitated_fraction == 0.0


def test_slider_second_order_convergence():
    w_ref = ref.slider_load_per_width(ISO.viscosity_Pa_s, U, L, HO, K)
    errs = [abs(slider(n)[1] / w_ref - 1) for n in (51, 101, 201, 401)]
    orders = [math.log2(errs[k] / errs[k + 1]) for k in range(3)]
    assert all(1.8 <= o <= 2.2 for o in orders), orders


# ----------------------------------------------------------------------------- squeeze film

def test_long_plate_squeeze_film():
    nx, Lp, h, V, dt = 201, 0.02, 20e-6, 1e-3, 1e-4
    x = np.linspace(0, Lp, nx)
    dx, dy = x[1] - x[0], 1e3 * Lp
    hh = long_bearing(np.full(nx, h))
    res = solve_reynolds(hh, dx, dy, 0.0, ISO, h_prev_m=hh + V * dt, dt_s=dt, tol=1e-9)
    assert res.success, res.message
    p_ref = ref.squeeze_plate_pressure(x, ISO.viscosity_Pa_s, Lp, h, V)
    # the 3-point operator is exact for the quadratic profile: only round-off and the
    # (L/dy)^2 side leakage remain
    assert np.max(np.abs(res.p_Pa[:, 1] - p_ref)) <= 1e-5 * p_ref.max()
    w_ref = ref.squeeze_plate_load_per_width(ISO.viscosity_Pa_s, Lp, h, V)
    # trapezoidal load of a parabola: relative error (dx/L)^2 / ... < 1e-4 at 201 nodes
    assert res.load_N / dy == pytest.approx(w_ref, rel=1e-4)


# ----------------------------------------------------------------------------- cavitation

def test_reynolds_cavitation_boundary_of_parabolic_gap():
    h0, R = 10e-6, 0.01
    xa, xb = -1e-3, 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rb = ref.ReynoldsBoundary1D(lambda s: h0 + s * s / (2 * R), xa, 0.0, xb, ISO.viscosity_Pa_s, 1.0)
        w_ref = rb.load_per_width()
    nx = 801
    x = np.linspace(xa, xb, nx)
    dx, dy = x[1] - x[0], 1.0
    res = solve_reynolds(long_bearing(h0 + x ** 2 / (2 * R)), dx, dy, 1.0, ISO)
    assert res.success, res.message
    p = res.p_Pa[:, 1]
    ipk = int(np.argmax(p))
    last = ipk + int(np.argmax(p[ipk:] <= 0.0)) - 1
    # free boundary located to within the node spacing (first-order in dx)
    assert abs(x[last] - rb.x_cav) <= 2 * dx
    assert np.all(p[last + 1:] == 0.0) and np.all(p >= 0.0)
    # load: O(dx) boundary error damped by p ~ (x_c - x)^2 near it; measured 3e-5
    assert res.load_N / dy == pytest.approx(w_ref, rel=1e-3)
    # complementarity: where p = 0 the Reynolds residual is >= 0 (no clamp after the fact)
    assert res.residual <= 1e-5


@pytest.mark.parametrize("u", [1.0, -1.0])
def test_linear_cavitating_line_is_solved_by_one_projected_line_sweep(u):
    """Long bearing (one interior x-line, one pressurised part upstream of one cavitated
    part): the projected (Brennan-Schwartz) line sweep solves the line's complementarity
    problem exactly, so the first Newton iteration ends at round-off and the second only
    confirms it; without the sweep the pointwise active-set rule took 5 Newton iterations
    (freeing one node a step).  The V-cycles never outnumber the Newton steps (the masked
    operator is rebuilt each iteration: with stale unmasked rows the cavitated nodes drifted
    and 5 Newton steps took 12 V-cycles).  u = -1 runs the mirrored film and sweep direction."""
    x = np.linspace(-2e-3, 2e-3, 201)
    h = 10e-6 + x ** 2 / (2 * 0.02)
    res = solve_reynolds(long_bearing(h), x[1] - x[0], 1.0, u, ISO, tol=1e-9)
    assert res.success, res.message
    assert res.nit == 2 and res.history[1][0] <= 1e-12
    assert res.nit_linear <= res.nit
    # the film is symmetric: the opposite velocity gives the mirrored field
    ref = solve_reynolds(long_bearing(h), x[1] - x[0], 1.0, abs(u), ISO, tol=1e-9)
    mirrored = ref.p_Pa if u > 0 else ref.p_Pa[::-1]
    np.testing.assert_allclose(res.p_Pa, mirrored, rtol=0, atol=1e-9 * float(ref.p_Pa.max()))


_SKIRT_RP = 0.0475  # radius of the skirt-like film (m)


def _skirt_film(nx=225, ny=23):
    """Skirt-like conformal film (barrel R_x = 1000 m over 33 mm, 57.5 um clearance around a
    47.5 mm radius, 0.5 um minimum film): (h, dx, dy, y)."""
    lx, c = 0.033, 57.5e-6
    x = np.linspace(0.0, lx, nx)
    y = np.linspace(-0.5 * math.pi * _SKIRT_RP, 0.5 * math.pi * _SKIRT_RP, ny)
    h = 0.5e-6 + c * (1.0 - np.cos(y / _SKIRT_RP))[None, :] + (x[:, None] - 0.5 * lx) ** 2 / 2000.0
    return h, x[1] - x[0], y[1] - y[0], y


def test_reynolds_boundary_tail_of_a_conformal_film_takes_few_newton_steps():
    """Skirt-like conformal film (barrel R_x = 1000 m over 33 mm, 57.5 um clearance around a
    47.5 mm radius, 0.5 um minimum film, u = -0.95 m/s): the pressure decays over a long, nearly
    parallel diverging tail to a Reynolds boundary hundreds of nodes from the minimum film.
    The projected line sweep moves each line's boundary in one sweep: 5 Newton iterations from
    a cold start to 1e-9 (the pointwise active-set rule alone took 20)."""
    h, dx, dy, _ = _skirt_film()
    res = solve_reynolds(h, dx, dy, -0.95, ISO, tol=1e-9, residual_tol=1e-9)
    assert res.success, res.message
    assert res.nit <= 8
    assert 0.2 < res.cavitated_fraction < 0.8  # a real free boundary in the domain


@pytest.mark.parametrize("elastic", [False, True])
def test_banded_jacobian_free_set_predicted_by_the_poiseuille_line_sweep(monkeypatch, elastic):
    """The conformal film above with a compressible lubricant (banded line Jacobian: no
    projected sweep of its own), rigid and elastic, from a cold start to 1e-9: the projected
    sweep of the Poiseuille lines frees the nodes the creeping Reynolds boundary would reach
    one per line and iteration (measured 7 against 44 Newton iterations rigid, 9 against 47
    elastic), and the solution is the same as with the pointwise active-set rule alone."""
    from pistontribo_ros.core import reynolds as R
    h, dx, dy, _ = _skirt_film()
    lub = Lubricant(9.9e-3, 792.8, 0.6, piezoviscous=False, compressible=True)
    el = ElasticInfluence(*h.shape, dx, dy, 8.08e10, workers=1) if elastic else None
    runs = {}
    for sweep in (True, False):
        monkeypatch.setattr(R, "_BAND_SWEEP", sweep)
        runs[sweep] = solve_reynolds(h, dx, dy, -0.95, lub, elastic=el, tol=1e-9, residual_tol=1e-9,
                                     max_iter=300)
    on, off = runs[True], runs[False]
    assert on.success and off.success, (on.message, off.message)
    assert 0.15 < on.cavitated_fraction < 0.8  # a real free boundary
    assert on.nit <= 12 and off.nit >= 3 * on.nit
    np.testing.assert_allclose(on.p_Pa, off.p_Pa, rtol=0, atol=1e-7 * float(off.p_Pa.max()))
    assert on.cavitated_fraction == off.cavitated_fraction


@pytest.mark.parametrize("d", [20e-9, -20e-9])
def test_rigid_warm_solve_keeps_the_coarse_levels_while_the_active_set_barely_moves(monkeypatch, d):
    """The skirt-like film above, warm-started "next step" (eccentricity moved by d): the second
    Newton set-up moves a few nodes (< _MG_KEEP of them) and keeps the coarse levels; the
    solution and the V-cycle count are those of full set-ups every iteration."""
    from pistontribo_ros.core import reynolds as R
    h, dx, dy, y = _skirt_film()
    base = solve_reynolds(h, dx, dy, -0.95, ISO, tol=1e-9)
    h2 = h + d * np.cos(y / _SKIRT_RP)[None, :]
    built = []  # the coarse flag of each multigrid set-up
    setup = R._Multigrid.setup

    def spy(self, coarse=True):
        built.append(coarse)
        return setup(self, coarse)

    monkeypatch.setattr(R._Multigrid, "setup", spy)
    kept = solve_reynolds(h2, dx, dy, -0.95, ISO, p_init_Pa=base.p_Pa, tol=1e-7)
    assert built[0] and False in built[1:]
    built.clear()
    monkeypatch.setattr(R, "_MG_KEEP", -1.0)  # full set-ups only
    full = solve_reynolds(h2, dx, dy, -0.95, ISO, p_init_Pa=base.p_Pa, tol=1e-7)
    assert False not in built
    assert kept.success and full.success
    assert kept.nit == full.nit and kept.nit_linear <= full.nit_linear
    np.testing.assert_allclose(kept.p_Pa, full.p_Pa, rtol=0, atol=1e-7 * float(full.p_Pa.max()))


@pytest.mark.parametrize("dh", [-5, -1, 1, 3])
def test_warm_rigid_skirt_solve_is_within_tol_of_the_converged_pressure(dh):
    # The rigid path's linear tolerances (a loose first step, _MG_FIRST_RTOL; later steps by
    # _late_forcing, the line sweep alone when the prediction leaves room) must not stop a
    # solve on a small pressure change while the pressure is still off: a skirt-like film
    # (bench/solver.py's, 900x90) carrying 6 kN, its next film (dh x 20 nm of eccentricity)
    # solved from the last pressure to tol 1e-5 against a solve to 1e-11.  Measured 2.3e-7 -
    # 6.2e-6 of the peak (/tmp/s29/err.py; 1800x180: 1.2e-6 - 4.8e-6), in 3 Newton iterations;
    # a first step solved to 0.1 instead of _MG_FIRST_RTOL takes 5 here.
    nx, ny, lx, rp, c, rx, u = 900, 90, 0.033, 0.0475, 57.5e-6, 1000.0, -0.95
    x = np.linspace(0.0, lx, nx)
    y = np.linspace(-0.5 * math.pi * rp, 0.5 * math.pi * rp, ny)
    dx, dy = x[1] - x[0], y[1] - y[0]
    h0 = c * (1.0 - np.cos(y / rp))[None, :] + (x[:, None] - 0.5 * lx) ** 2 / (2 * rx)
    setup = solve_reynolds(h0, dx, dy, u, ISO, max_iter=300,
                           floating=[FloatingRegion(np.ones((nx, ny), bool), 6000.0, 10e-6)])
    assert setup.success, setup.message
    h = h0 + setup.offsets_m[0] + dh * 20e-9 * np.cos(y / rp)[None, :]
    ref = solve_reynolds(h, dx, dy, u, ISO, p_init_Pa=setup.p_Pa, tol=1e-11, residual_tol=1e-11, max_iter=300)
    warm = solve_reynolds(h, dx, dy, u, ISO, p_init_Pa=setup.p_Pa, tol=1e-5)
    assert ref.success and warm.success and warm.nit <= 4
    assert np.abs(warm.p_Pa - ref.p_Pa).max() <= 1e-5 * ref.p_Pa.max()
    assert abs(warm.load_N / ref.load_N - 1.0) <= 1e-5


def test_linear_solve_assembles_its_jacobian_once(monkeypatch):
    """A rigid iso-viscous solve (a linear problem) assembles the banded Jacobian once (the
    unmasked rows are kept apart from the masked operator of the multigrid), and masks it again
    only when the active set changed."""
    from pistontribo_ros.core import reynolds as R
    h, dx, dy, _ = _skirt_film(60, 8)  # (serial kernels)
    assert h.size < R._PAR_MIN_NODES
    calls = {"_assemble_s": [], "_masked_copy_s": []}
    for name in calls:
        def spy(*a, _k=getattr(R, name), _c=calls[name]):
            _c.append(a[0].copy() if _c is calls["_masked_copy_s"] else 1)  # (the fixed set)
            return _k(*a)
        monkeypatch.setattr(R, name, spy)
    res = solve_reynolds(h, dx, dy, -0.95, ISO, tol=1e-9, residual_tol=1e-9)
    assert res.success and res.nit >= 2
    assert len(calls["_assemble_s"]) == 1
    masked = calls["_masked_copy_s"]
    assert 1 <= len(masked) < res.nit  # (the last steps keep their active set)
    assert all(not np.array_equal(a, b) for a, b in zip(masked, masked[1:]))
    calls["_assemble_s"].clear()
    ref = solve_reynolds(h, dx, dy, -0.95, dataclasses.replace(ISO, compressible=True), tol=1e-9, residual_tol=1e-9)
    assert ref.success  # a compressible one is not linear: assembled in every iteration (and
    assert len(calls["_assemble_s"]) >= 2 * ref.nit + 1  # its Poiseuille band for the line sweep per step)


@pytest.mark.parametrize("elastic", [False, True])
def test_solve_runs_its_levels_in_parallel_with_the_serial_numbers(monkeypatch, elastic):
    """The skirt-like film at 225x23 (5175 nodes) is above _PAR_MIN_NODES: a solve takes the
    parallel kernels on its fine level and gives bit for bit the numbers of the serial twins
    (the threshold raised past the grid)."""
    from pistontribo_ros.core import reynolds as R
    h, dx, dy, _ = _skirt_film()
    assert R._PAR_MIN_NODES <= h.size
    el = ElasticInfluence(*h.shape, dx, dy, 80.8e9) if elastic else None
    kw = dict(elastic=el, tol=1e-7, residual_tol=1e-7)

    def solve():
        monkeypatch.setattr(R, "_WS", type(R._WS)())  # a fresh multigrid workspace
        res = solve_reynolds(h, dx, dy, -0.95, ISO, **kw)
        return res, [L.par for L in next(iter(R._WS.cache.values())).levels]

    par, flags = solve()
    assert flags[0] and not flags[-1]
    monkeypatch.setattr(R, "_PAR_MIN_NODES", 10 ** 9)
    ser, flags = solve()
    assert not any(flags)
    assert par.success and ser.success
    assert (par.nit, par.nit_linear) == (ser.nit, ser.nit_linear)
    assert np.array_equal(par.p_Pa, ser.p_Pa)


def _blas_threads():
    """{library path: thread count} of the loaded BLAS libraries (threadpoolctl)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    return {i["filepath"]: i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"}


def test_solve_runs_blas_at_one_thread_and_restores_it():
    """BLAS at one thread during a solve (see reynolds._one_blas_thread), the dense LU of the
    coarse elastic system at the process's count, and the count restored after the solve, after
    a failing one and after nested solves."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from pistontribo_ros.core import reynolds as R
    blas_threads = _blas_threads

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        assert before and set(before.values()) == {2}
        seen = []
        h, dx, dy, _ = _skirt_film(60, 8)
        res = solve_reynolds(h, dx, dy, -0.95, ISO, callback=lambda *a: seen.append(blas_threads()))
        assert res.success and seen and all(set(t.values()) == {1} for t in seen)

        def lu_threads():
            with R._all_blas_threads():
                full = blas_threads()
            return full, blas_threads()

        full, after = R._one_blas_thread(lu_threads)()
        assert set(full.values()) == {2} and set(after.values()) == {1}
        inner = R._one_blas_thread(lambda: (blas_threads(), solve_reynolds(h, dx, dy, -0.95, ISO))[0])
        outer = R._one_blas_thread(lambda: (inner(), blas_threads()))
        a, b = outer()
        assert set(a.values()) == {1} and set(b.values()) == {1}  # the inner exit kept the limit
        with pytest.raises(SolverInputError):
            solve_reynolds(h, dx, -1.0, -0.95, ISO)
        assert blas_threads() == before


# ----------------------------------------------------------------------------- EHL

@pytest.fixture(scope="module")
def ehl_line_contact():
    Ep, R, wl, eta0, um = 2.308e11, 0.01, 1e5, 0.04, 1.0
    lub = Lubricant(eta0, 850.0, 0.6, piezoviscous=True, compressible=True)
    b = ref.hertz_line_half_width(wl, R, Ep)
    pH = ref.hertz_line_max_pressure(wl, R, Ep)
    nx = 400
    x = np.linspace(-4 * b, 1.5 * b, nx)
    dx, dy = x[1] - x[0], 100 * b  # strip 100 b wide: plane-strain kernel up to a constant
    hr = long_bearing(x ** 2 / (2 * R))
    el = ElasticInfluence(nx, 3, dx, dy, Ep)
    ph = np.zeros((nx, 3))
    ph[:, 1] = pH * np.sqrt(np.clip(1 - (x / b) ** 2, 0, None))
    h_ph = ref.pan_hamrock_min_film(wl, R, Ep, eta0, um, lub.roelands_alpha_1_Pa)
    c0 = h_ph - np.min((hr + el.deflection(ph))[:, 1])
    mask = np.zeros((nx, 3), bool)
    mask[:, 1] = True  # the whole line, edge nodes included (their film enters the faces)
    res = solve_reynolds(hr, dx, dy, um, lub, elastic=el, p_init_Pa=ph,
                         floating=[FloatingRegion(mask, wl * dy, c0)], max_iter=200)
    return dict(res=res, lub=lub, Ep=Ep, R=R, wl=wl, eta0=eta0, um=um, pH=pH, dy=dy, b=b)


def test_ehl_line_contact_min_film_matches_formulae(ehl_line_contact):
    d = ehl_line_contact
    res = d["res"]
    assert res.success, res.message
    args = (d["wl"], d["R"], d["Ep"], d["eta0"], d["um"], d["lub"].roelands_alpha_1_Pa)
    hmin = float(res.h_m[1:-1, 1].min())
    # curve fits of numerical solutions, quoted to ~+-10 %; 15 % allowed (issue)
    assert hmin == pytest.approx(ref.pan_hamrock_min_film(*args), rel=0.15)
    assert hmin == pytest.approx(ref.dowson_higginson_min_film(*args), rel=0.15)
    # Hertzian pressure level (the EHL spike adds a few per cent)
    assert float(res.p_Pa.max()) == pytest.approx(d["pH"], rel=0.15)


def test_floating_region_reaches_target_load(ehl_line_contact):
    d = ehl_line_contact
    res = d["res"]
    assert res.region_loads_N[0] == pytest.approx(d["wl"] * d["dy"], rel=1e-5)
    assert res.load_N == pytest.approx(d["wl"] * d["dy"], rel=1e-5)


def test_floating_region_rigid_consistent_with_fixed_offset():
    nx = 201
    x = np.linspace(-1e-3, 1e-3, nx)
    dx, dy = x[1] - x[0], 1.0
    h = long_bearing(5e-6 + x ** 2 / (2 * 0.01))
    mask = np.zeros(h.shape, bool)
    mask[:, 1] = True
    target = 5e3  # N over the 1 m wide strip
    res = solve_reynolds(h, dx, dy, 1.0, ISO, floating=[FloatingRegion(mask, target, 0.0)])
    assert res.success, res.message
    assert res.region_loads_N[0] == pytest.approx(target, rel=1e-5)
    again = solve_reynolds(h + res.offsets_m[0] * mask, dx, dy, 1.0, ISO, tol=1e-9)
    assert again.load_N == pytest.approx(target, rel=1e-4)


def test_elastic_floating_regions_consistent_with_fixed_offsets():
    # two pads (ring-like faces in a thick film) float on an elastic, piezoviscous film: the
    # bordered GMRES solves both offsets with the pressure; the film at those offsets, solved
    # with no floating region, carries each pad's target (deflection ~1.2 um, film ~0.9 um)
    nx, ny, L, W = 160, 9, 4e-3, 8e-3
    x, y = np.linspace(0.0, L, nx), np.linspace(0.0, W, ny)
    dx, dy = x[1] - x[0], y[1] - y[0]
    h = np.full((nx, ny), 20e-6)
    masks = []
    for c in (0.3 * L, 0.7 * L):
        m = np.repeat((np.abs(x - c) < 0.12 * L)[:, None], ny, axis=1)
        h[m] = np.repeat((2e-6 + (x - c) ** 2 / (2 * 0.05))[:, None], ny, axis=1)[m]
        masks.append(m)
    lub = Lubricant(0.01, 850.0, 0.6, piezoviscous=True, compressible=True)
    el = ElasticInfluence(nx, ny, dx, dy, 2e10)
    targets = (15.0, 25.0)
    res = solve_reynolds(h, dx, dy, -2.0, lub, elastic=el, tol=1e-8, max_iter=200,
                         floating=[FloatingRegion(m, t, 0.0) for m, t in zip(masks, targets)])
    assert res.success, res.message
    np.testing.assert_allclose(res.region_loads_N, targets, rtol=1e-8)
    assert float(res.deflection_m.max()) > res.min_film_m  # the elastic coupling is not small
    again = solve_reynolds(h + sum(o * m for o, m in zip(res.offsets_m, masks)), dx, dy, -2.0, lub,
                           elastic=el, tol=1e-9, max_iter=200)
    assert again.success, again.message
    area = np.outer(np.r_[0.5, np.ones(nx - 2), 0.5] * dx, np.r_[0.5, np.ones(ny - 2), 0.5] * dy)
    np.testing.assert_allclose([float(np.sum(again.p_Pa * area * m)) for m in masks], targets, rtol=1e-6)


def test_border_without_pressure_response_is_degenerate():
    # a region whose offset column vanishes on the free rows (all its nodes cavitated) has no
    # Schur complement: the solver then solves without the border and steps that offset by
    # the hydrodynamic scaling rule
    from pistontribo_ros.core import reynolds as R
    ny, nx = 5, 12
    mg = R._Multigrid(ny, nx, 1)
    L0 = mg.fine
    L0.B0[:, :, 1] = 4.0
    L0.B0[:, 1:, 0] = -1.0
    L0.B0[:, :-1, 2] = -1.0
    L0.mask[...] = 1.0
    mg.setup()
    rows = [np.ones((ny, nx)), np.ones((ny, nx))]
    dead = R._Border(mg, [np.ones((ny, nx)), np.zeros((ny, nx))], rows, [1.0, 1.0], 1.0, [1.0, 1.0])
    assert dead.degenerate
    one = R._Border(mg, [np.ones((ny, nx))], rows[:1], [1.0], 1.0, [1.0])
    assert not one.degenerate and one.Sigma[0, 0] > 0.0


# ----------------------------------------------------------------------------- API behaviour

def small_case():
    nx, ny = 60, 12
    x = np.linspace(0, 0.01, nx)[:, None]
    y = np.linspace(0, 0.02, ny)[None, :]
    h = 8e-6 + (x - 0.006) ** 2 / (2 * 0.05) + 0 * y
    return h, x[1, 0] - x[0, 0], y[0, 1] - y[0, 0]


def test_non_convergence_is_reported():
    h, dx, dy = small_case()
    res = solve_reynolds(h, dx, dy, 1.0, ISO, max_iter=1)
    assert isinstance(res, ReynoldsResult) and not isinstance(res, tuple)
    assert res.success is False
    assert "max_iter" in res.message and res.nit == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.success = True


def test_callback_stops_the_solve_and_says_so():
    h, dx, dy = small_case()
    seen = []

    def stop_after_one(nit, residual, pchange):
        seen.append((nit, residual, pchange))
        return nit >= 1

    full = solve_reynolds(h, dx, dy, 1.0, ISO)
    assert full.nit > 1 and not full.interrupted
    res = solve_reynolds(h, dx, dy, 1.0, ISO, callback=stop_after_one)
    assert res.interrupted and not res.success and res.nit == 1
    assert "stopped by the callback after 1" in res.message
    assert [n for n, _r, _c in seen] == [0, 1] and seen[0][2] == math.inf
    # a callback that never stops changes nothing
    same = solve_reynolds(h, dx, dy, 1.0, ISO, callback=lambda *a: False)
    assert np.array_equal(same.p_Pa, full.p_Pa) and same.success and not same.interrupted
    with pytest.raises(SolverInputError, match="callback"):
        solve_reynolds(h, dx, dy, 1.0, ISO, callback=3)


def test_warm_start_and_rigid_is_zero_influence():
    h, dx, dy = small_case()
    cold = solve_reynolds(h, dx, dy, 1.0, ISO)
    assert cold.success and cold.load_N > 0
    warm = solve_reynolds(h, dx, dy, 1.0, ISO, p_init_Pa=cold.p_Pa)
    assert warm.success and warm.nit <= 2
    z = solve_reynolds(h, dx, dy, 1.0, ISO, elastic=ElasticInfluence.zero(*h.shape, dx, dy))
    assert np.array_equal(z.p_Pa, cold.p_Pa)
    assert np.all(cold.deflection_m == 0.0)


def test_result_fields_are_views_no_later_solve_writes(conformal_skirt):
    """The result's fields are the solver's (ny, nx) arrays transposed, not copies: the
    warm-started solves that follow (the elastic one through the same workspace and deflection
    buffers) must leave them as they were, and the caller's p_init is never written."""
    h2, dx, dy, u, lub, el, base = conformal_skirt
    first = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa)
    assert first.success and first.p_Pa.shape == h2.shape and first.p_Pa.flags.f_contiguous
    names = ("p_Pa", "h_m", "deflection_m", "rho", "eta")
    kept = {k: getattr(first, k).copy() for k in names}
    base_p = base.p_Pa.copy()
    for sign in (-1.0, 1.0):
        again = solve_reynolds(h2 * (1.0 + sign * 1e-3), dx, dy, u, lub, elastic=el, p_init_Pa=first.p_Pa)
        assert again.success
        rigid = solve_reynolds(h2, dx, dy, u, ISO, p_init_Pa=first.p_Pa)
        assert rigid.success
    for k in names:
        assert np.array_equal(getattr(first, k), kept[k]), k
    assert np.array_equal(base.p_Pa, base_p)


def test_shear_stress_couette_and_poiseuille_signs():
    h, dx, dy = small_case()
    res = solve_reynolds(h, dx, dy, 0.5, ISO)
    tau = shear_stress_liner(res, 1.0, dx)
    dpdx = np.gradient(res.p_Pa, dx, axis=0)
    assert np.allclose(tau, ISO.viscosity_Pa_s * 1.0 / res.h_m - 0.5 * res.h_m * dpdx)
    # pure Couette where p = 0
    flat = res.p_Pa == 0
    assert np.allclose(tau[flat & (dpdx == 0)], (ISO.viscosity_Pa_s / res.h_m)[flat & (dpdx == 0)])
    f = friction_force_liner(res, 1.0, dx, dy)
    assert f > 0  # the moving piston drags the liner along +x


def test_bad_input_errors_name_the_argument():
    h, dx, dy = small_case()
    bad = h.copy()
    bad[3, 3] = np.nan
    cases = [
        (dict(h_rigid_m=bad), "h_rigid_m"),
        (dict(dx_m=-1.0), "dx_m"),
        (dict(dy_m=0.0), "dy_m"),
        (dict(u_m_s=float("inf")), "u_m_s"),
        (dict(lubricant="oil"), "lubricant"),
        (dict(h_prev_m=h), "h_prev_m"),
        (dict(h_prev_m=h[:-1], dt_s=1e-3), "h_prev_m"),
        (dict(h_prev_m=h, dt_s=-1.0), "dt_s"),
        (dict(p_init_Pa=np.zeros((3, 3))), "p_init_Pa"),
        (dict(max_iter=0), "max_iter"),
        (dict(ein_radius=-1), "ein_radius"),
        (dict(elastic=ElasticInfluence(10, 10, dx, dy, 1e11)), "elastic"),
        (dict(floating=[FloatingRegion(np.ones((3, 3), bool), 1.0)]), r"floating\[0\].mask"),
    ]
    base = dict(h_rigid_m=h, dx_m=dx, dy_m=dy, u_m_s=1.0, lubricant=ISO)
    for kw, name in cases:
        args = {**base, **kw}
        pos = [args.pop(k) for k in ("h_rigid_m", "dx_m", "dy_m", "u_m_s", "lubricant")]
        with pytest.raises(SolverInputError, match=name):
            solve_reynolds(*pos, **args)


def test_ambient_mask_splits_the_domain_exactly():
    """Vented rows (ambient_mask) act as an edge: two sliders separated by a vented band solve,
    node for node, like each slider alone with p = ambient on its cut edge."""
    n1, gap, n2, ny = 41, 5, 31, 9
    x1 = np.linspace(0.0, L, n1)
    h1 = HO * (K - (K - 1) * x1 / L)
    h2 = HO * (1.5 - 0.5 * np.linspace(0.0, 1.0, n2))
    h = np.concatenate([h1, np.full(gap, 100e-6), h2])
    dx, dy = x1[1] - x1[0], 2e-3
    vent = np.zeros((h.size, ny), dtype=bool)
    vent[n1:n1 + gap] = True
    whole = solve_reynolds(np.repeat(h[:, None], ny, axis=1), dx, dy, U / 2, ISO, tol=1e-10, ambient_mask=vent)
    assert whole.success, whole.message
    assert np.all(whole.p_Pa[vent] == 0.0)
    # alone: the first slider's domain ends on the first vented row (p = ambient there); its
    # upwind Couette stencil (u > 0) looks back into the slider only, so the match is exact.
    # (The second slider's first nodes see the vent's film through that stencil: not compared.)
    a = solve_reynolds(np.repeat(np.append(h1, 100e-6)[:, None], ny, axis=1), dx, dy, U / 2, ISO, tol=1e-10)
    assert np.max(np.abs(whole.p_Pa[:n1] - a.p_Pa[:n1])) <= 1e-6 * a.p_Pa.max()
    assert whole.p_Pa[n1 + gap:].max() > 0.1 * a.p_Pa.max()  # the second slider carries load
    with pytest.raises(SolverInputError, match="ambient_mask"):
        solve_reynolds(np.repeat(h[:, None], ny, axis=1), dx, dy, U / 2, ISO, ambient_mask=vent[:, :3])


@pytest.fixture(scope="module")
def conformal_skirt():
    """Soft conformal skirt-like film (113x23, Al/Al, barrel profile, pushed to 0.8 um) solved
    steady, and the next step's film (+-20 nm of eccentricity): (h2, dx, dy, u, lub, el, base)."""
    nx, ny = 113, 23
    lx, rp, c, rx, u = 0.033, 0.0475, 57.5e-6, 1000.0, -0.95
    x = np.linspace(0.0, lx, nx)
    y = np.linspace(-0.5 * math.pi * rp, 0.5 * math.pi * rp, ny)
    dx, dy = x[1] - x[0], y[1] - y[0]
    h = 0.8e-6 + c * (1 - np.cos(y / rp))[None, :] + (x[:, None] - 0.5 * lx) ** 2 / (2 * rx)
    lub = Lubricant(9.9e-3, 792.8, 0.6)
    el = ElasticInfluence(nx, ny, dx, dy, 8.08e10)
    base = solve_reynolds(h, dx, dy, u, lub, elastic=el, max_iter=200)
    assert base.success, base.message
    return h + 20e-9 * np.cos(y / rp)[None, :], dx, dy, u, lub, el, base


def test_adaptive_ein_far_field_same_solution_fewer_iterations_in_conformal_contact(conformal_skirt):
    """Soft conformal (skirt-like) contact, warm-started next-step solve: the adaptive EIN
    preconditioner (near field only; the lumped far field only after a GMRES stagnation) must
    give the same solution as the fixed lumping weight 0.5, in fewer Newton iterations (the
    lumped diagonal misrepresents the global far-field coupling; measured 4 vs 6 here, 3 vs 8
    at 225x23)."""
    h2, dx, dy, u, lub, el, base = conformal_skirt
    auto = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa)
    lumped = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, ein_far=0.5)
    assert auto.success and lumped.success
    # both converged to tol 1e-5 (eq. 24): the fields agree to a few times that
    assert np.max(np.abs(auto.p_Pa - lumped.p_Pa)) <= 5e-5 * float(lumped.p_Pa.max())
    assert auto.load_N == pytest.approx(lumped.load_N, rel=1e-5)
    assert auto.nit < lumped.nit
    # the convergence measure does not depend on the preconditioner: the residual of the same
    # start state reads the same with either weight (scaled by the near-field diagonal it read
    # ~10x larger, and the semismooth active-set rule changed with it)
    near = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, ein_far=0.0, max_iter=1)
    assert near.history[0][0] == pytest.approx(lumped.history[0][0], rel=1e-9)
    assert auto.history[0][0] == pytest.approx(lumped.history[0][0], rel=1e-9)


@pytest.mark.parametrize("u", [1.3, -0.7])
def test_couette_self_weights_are_the_diagonal_of_the_upwind_term(u):
    # the residual diagonal rescaling of the adaptive EIN uses these self weights: they must
    # be the diagonal of the Couette operator g -> u d(g)/dx that the residual applies
    from pistontribo_ros.core.reynolds import _couette_self_weights, _source
    nx, ny, dx = 9, 3, 0.25
    w = np.empty(nx)
    _couette_self_weights(nx, u, dx, w)
    S = np.empty((ny, nx))
    zero = np.zeros((ny, nx))
    for i in range(1, nx - 1):
        g = np.zeros((ny, nx))
        g[:, i] = 1.0
        _source(zero, g, zero, u, dx, 0.0, S)
        assert S[1, i] == pytest.approx(u * w[i], rel=1e-14)


@pytest.mark.parametrize("u", [3.0, -3.0])
@pytest.mark.parametrize("cols", [(20, 24), (1, 3), (26, 28)])
def test_offset_column_on_the_region_columns_equals_the_whole_grid_difference(u, cols):
    # a floating region's offset sensitivity dF/dc is computed on its columns +- the stencil
    # reach only: exactly the one-sided difference of the residual over the whole grid (a
    # region inside, at the left edge and at the right edge, either sliding direction)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(11)
    ny, nx, dx, dy, dtinv = 9, 30, 2e-5, 7e-4, 250.0
    p = rng.uniform(0.0, 5e6, (ny, nx))
    h = rng.uniform(1e-6, 3e-6, (ny, nx))
    rho = rng.uniform(800.0, 850.0, (ny, nx))
    eta = rng.uniform(0.01, 0.03, (ny, nx))
    gp = rng.uniform(0.8e-3, 2.5e-3, (ny, nx))
    mask = np.zeros((ny, nx))
    mask[:, cols[0]:cols[1]] = 1.0
    fixed = rng.uniform(size=(ny, nx)) < 0.2
    Ax, Ay = np.empty((ny, nx - 1)), np.empty((ny - 1, nx))
    R._faces_s(rho, h, eta, Ax, Ay)
    F = np.empty((ny, nx))
    R._residual_s(p, rho * h, gp, Ax, Ay, u, dx, dy, dtinv, F)
    box = R._region_box(mask)
    a, b, s0, s1 = box
    assert s1 - s0 < nx
    col = R._offset_column(p, h, rho, eta, gp, F, mask, box, u, dx, dy, dtinv, fixed)
    hk = float(np.min(h[mask > 0]))
    delta = 1e-4 * hk
    R._faces_s(rho, h + delta * mask, eta, Ax, Ay)
    Fp = np.empty((ny, nx))
    R._residual_s(p, rho * (h + delta * mask), gp, Ax, Ay, u, dx, dy, dtinv, Fp)
    ref = (Fp - F) / delta
    ref[fixed] = 0.0
    assert np.array_equal(col, ref)
    nz = np.nonzero(np.any(ref != 0.0, axis=0))[0]
    assert a <= nz.min() and nz.max() < b
    # the box is no wider than the stencil: the upwind Couette stencil reaches 2 columns
    # downstream of the region (the Poiseuille faces 1 upstream)
    if u > 0 and b < nx:
        assert nz.max() == b - 1
    if u < 0 and a > 0:
        assert nz.min() == a


def _mask_bands(fixed, b, B0, Bm, Bp):
    """Take the fixed nodes out of a banded operator (line bands B0, couplings Bm, Bp to the
    lines j - 1, j + 1, all (ny, nx, 2b + 1)), in place: identity rows on them, no coupling to
    them from the free rows."""
    ny, nx, nb = B0.shape
    cols = np.arange(nx)[:, None] + np.arange(nb)[None, :] - b  # column of each band entry
    inside = (cols >= 0) & (cols < nx)
    colc = np.clip(cols, 0, nx - 1)
    for j in range(ny):
        for Bs, jj in ((B0, j), (Bm, j - 1), (Bp, j + 1)):
            gone = ~inside | (fixed[jj][colc] if 0 <= jj < ny else True)
            Bs[j][gone | fixed[j][:, None]] = 0.0
        B0[j][fixed[j], b] = 1.0


@pytest.mark.parametrize("serial", [False, True])
def test_tridiagonal_multigrid_kernels_equal_their_generic_twins(serial):
    # b = 1 (rigid, incompressible) runs unrolled twins of the banded multigrid kernels: the
    # same arithmetic, so the same numbers, on a masked operator with full bands in all three
    # line couplings (as the Galerkin coarse levels have)
    from pistontribo_ros.core import reynolds as R
    sfx = "_s" if serial else ""
    k = {n: getattr(R, n + sfx) for n in ("_zebra_sweep", "_zebra_sweep_tri", "_residual_op", "_residual_op_tri",
                                          "_factor_lines")}
    rng = np.random.default_rng(7)
    ny, nx, b = 11, 17, 1
    B0 = -rng.uniform(0.1, 1.0, (ny, nx, 3))
    Bm = -rng.uniform(0.0, 0.3, (ny, nx, 3))
    Bp = -rng.uniform(0.0, 0.3, (ny, nx, 3))
    B0[:, :, 1] = 4.0 + rng.uniform(0.0, 1.0, (ny, nx))
    fixed = rng.uniform(size=(ny, nx)) < 0.3
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    _mask_bands(fixed, b, B0, Bm, Bp)
    W = np.zeros((ny, nx, 3))
    k["_factor_lines"](B0, b, W, np.zeros((ny, nx, 1)), np.zeros((ny, nx), dtype=np.int64),
                       np.zeros(ny, dtype=np.int64))
    Wg = np.zeros((ny, nx, 4))
    Lm = np.zeros((ny, nx, 1))
    piv = np.zeros((ny, nx), dtype=np.int64)
    ubw = np.zeros(ny, dtype=np.int64)
    k["_factor_lines"](B0, b, Wg, Lm, piv, ubw)
    rhs = rng.standard_normal((ny, nx))
    e_gen = rng.standard_normal((ny, nx))
    e_tri = e_gen.copy()
    for color in (0, 1, 1, 0):
        k["_zebra_sweep"](Wg, Lm, piv, ubw, Bm, Bp, b, rhs, e_gen, color)
        k["_zebra_sweep_tri"](W, Bm, Bp, rhs, e_tri, color)
    np.testing.assert_allclose(e_tri, e_gen, rtol=1e-13, atol=1e-13)
    r_gen = np.empty((ny, nx))
    r_tri = np.empty((ny, nx))
    k["_residual_op"](B0, Bm, Bp, b, rhs, e_gen, r_gen)
    k["_residual_op_tri"](B0, Bm, Bp, rhs, e_gen, r_tri)
    np.testing.assert_allclose(r_tri, r_gen, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("u", [0.8, -0.8, 0.0])
def test_unrolled_upwind_line_equals_the_couette_weights_stencil(u):
    # _residual and _source take each line's upwind d/dx from _upwind_line, the Jacobian
    # kernels from _couette_weights node by node: the same stencils, summed in the same order
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(4)
    for nx in (3, 4, 5, 17):
        g = rng.standard_normal(nx)
        c = np.full(nx, np.nan)
        R._upwind_line(g, u, 1e-3, c)
        ms, ws = np.empty(3, dtype=np.int64), np.empty(3)
        for i in range(1, nx - 1):
            nm = R._couette_weights(i, nx, u, 1e-3, ms, ws)
            ref = 0.0
            for q in range(nm):
                ref += ws[q] * g[ms[q]]
            assert c[i] == ref, (nx, i)


@pytest.mark.parametrize("b", [1, 3])
@pytest.mark.parametrize("serial", [False, True])
def test_masked_update_after_an_active_set_change_equals_a_fresh_masked_copy(b, serial):
    # a linear problem keeps its unmasked rows: after a change of the active set only the rows
    # that read a changed node are written again, and the operator is the fresh copy's
    from pistontribo_ros.core import reynolds as R
    sfx = "_s" if serial else ""
    rng = np.random.default_rng(11)
    ny, nx = 9, 31
    nb = 2 * b + 1
    B0u = rng.standard_normal((ny, nx, nb))
    ymu, ypu = rng.standard_normal((ny, nx)), rng.standard_normal((ny, nx))
    fixed0 = rng.uniform(size=(ny, nx)) < 0.4
    fixed1 = fixed0.copy()
    for j, i in ((0, 0), (4, 15), (4, 16), (8, 30), (2, 1), (6, 29)):  # edges, neighbours, corners
        fixed1[j, i] = not fixed1[j, i]
    out = [np.full((ny, nx, nb), np.nan), *(np.full((ny, nx), np.nan) for _ in range(3))]
    getattr(R, "_masked_copy" + sfx)(fixed0, b, B0u, ymu, ypu, *out)
    before = [a.copy() for a in out]
    getattr(R, "_masked_update" + sfx)(fixed1, fixed1 != fixed0, b, B0u, ymu, ypu, *out)
    fresh = [np.full((ny, nx, nb), np.nan), *(np.full((ny, nx), np.nan) for _ in range(3))]
    getattr(R, "_masked_copy" + sfx)(fixed1, b, B0u, ymu, ypu, *fresh)
    for a, f in zip(out, fresh):
        np.testing.assert_array_equal(a, f)
    assert any(not np.array_equal(a, f) for a, f in zip(before, fresh))  # (the change did change rows)
    # with nothing changed nothing is written
    getattr(R, "_masked_update" + sfx)(fixed1, np.zeros_like(fixed1), b, B0u * np.nan, ymu, ypu, *out)
    for a, f in zip(out, fresh):
        np.testing.assert_array_equal(a, f)


@pytest.mark.parametrize("b", [1, 3])
def test_fine_level_kernels_with_centre_only_y_coupling_equal_the_banded_ones(b):
    # the assembled EIN Jacobian couples neighbour x-lines by the Poiseuille y-flux alone (its
    # near field and the Couette stencil run along x): Bm, Bp hold their centre entries only,
    # and the fine-level sweep and residual read just those (ym, yp)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(3)
    ny, nx = 9, 23
    nb = 2 * b + 1
    Axf = rng.uniform(0.5, 2.0, (ny, nx - 1))
    Ayf = rng.uniform(0.5, 2.0, (ny - 1, nx))
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    drho = rng.uniform(0.0, 1e-7, (ny, nx))
    h = rng.uniform(1e-6, 2e-6, (ny, nx))
    r = b - 2 if b > 1 else 0
    K = rng.uniform(0.0, 1e-12, 2 * r + 1)
    B0u = np.zeros((ny, nx, nb))
    ymu, ypu = np.zeros((ny, nx)), np.zeros((ny, nx))
    diag = np.zeros((ny, nx))
    R._assemble(Axf, Ayf, rho, drho, h, h, K, r, -0.9, 1e-5, 1e-3, 50.0, b, B0u, ymu, ypu, diag)
    # the y-flux of each interior node's faces to its neighbour lines, from the face conductances
    np.testing.assert_allclose(ymu[1:-1, 1:-1], -Ayf[:-1, 1:-1] / 1e-3 ** 2, rtol=1e-14)
    np.testing.assert_allclose(ypu[1:-1, 1:-1], -Ayf[1:, 1:-1] / 1e-3 ** 2, rtol=1e-14)
    fixed = rng.uniform(size=(ny, nx)) < 0.3
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    # the masked copy equals the banded operator (centre y-entries) masked in place
    B0, Bm, Bp = B0u.copy(), np.zeros((ny, nx, nb)), np.zeros((ny, nx, nb))
    Bm[:, :, b], Bp[:, :, b] = ymu, ypu
    _mask_bands(fixed, b, B0, Bm, Bp)
    B0c, ym, yp, mask = np.full((ny, nx, nb), np.nan), *(np.full((ny, nx), np.nan) for _ in range(3))
    R._masked_copy(fixed, b, B0u, ymu, ypu, B0c, ym, yp, mask)
    np.testing.assert_array_equal(B0c, B0)
    np.testing.assert_array_equal(ym, Bm[:, :, b])
    np.testing.assert_array_equal(yp, Bp[:, :, b])
    np.testing.assert_array_equal(mask, (~fixed).astype(float))
    W = np.zeros((ny, nx, 3 if b == 1 else 3 * b + 1))
    Lm = np.zeros((ny, nx, b))
    piv = np.zeros((ny, nx), dtype=np.int64)
    ubw = np.zeros(ny, dtype=np.int64)
    R._factor_lines(B0, b, W, Lm, piv, ubw)
    sweep, res = (R._zebra_sweep_tri, R._residual_op_tri) if b == 1 else (R._zebra_sweep, R._residual_op)
    rhs = rng.standard_normal((ny, nx))
    for serial in (False, True):
        sfx = "_s" if serial else ""
        sweep_yd, res_yd = getattr(R, "_zebra_sweep_yd" + sfx), getattr(R, "_residual_op_yd" + sfx)
        e_band = rng.standard_normal((ny, nx))
        e_yd = e_band.copy()
        # (the general factors on every line: plain all False; the compact ones are
        # test_compact_single_precision_line_factors_...)
        compact = (np.zeros((ny, 1)), np.zeros((ny, 1, R._PLAIN_B), np.float32),
                   np.zeros((ny, 1, R._PLAIN_B), np.float32), np.zeros(ny, dtype=bool))
        for color in (0, 1, 1, 0):
            if b == 1:
                sweep(W, Bm, Bp, rhs, e_band, color)
            else:
                sweep(W, Lm, piv, ubw, Bm, Bp, b, rhs, e_band, color)
            sweep_yd(W, Lm, piv, ubw, ym, yp, b, rhs, e_yd, color, *compact)
        np.testing.assert_allclose(e_yd, e_band, rtol=1e-12, atol=1e-12 * np.abs(e_band).max())
        r_band = np.empty((ny, nx))
        r_yd = np.empty((ny, nx))
        if b == 1:
            res(B0, Bm, Bp, rhs, e_band, r_band)
        else:
            res(B0, Bm, Bp, b, rhs, e_band, r_band)
        res_yd(B0, ym, yp, b, rhs, e_band, r_yd)
        np.testing.assert_allclose(r_yd, r_band, rtol=1e-12, atol=1e-12 * np.abs(r_band).max())


def test_gmres_stacks_are_kept_on_the_workspace_and_counted(conformal_skirt):
    # the GMRES stacks are allocated once per workspace and grid (not per solve) and count in
    # the bytes the workspace keeps; a second solve takes the same arrays, to the same result
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    first = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    mg = R._WS.cache[(h2.shape[1], h2.shape[0], 4)]
    key, V, Z = mg.gm_stacks
    assert V.shape == (key[0] + 1, h2.size) and Z.shape == (key[0], h2.size)
    assert R._workspace_nbytes() >= V.nbytes + Z.nbytes + mg.fine.B0.nbytes
    again = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert mg.gm_stacks[1] is V and mg.gm_stacks[2] is Z
    assert (again.nit, again.nit_linear) == (first.nit, first.nit_linear)
    np.testing.assert_array_equal(again.p_Pa, first.p_Pa)


def test_small_newton_steps_add_the_single_precision_deflection_of_the_change(monkeypatch, conformal_skirt):
    # a Newton step that changes the pressure by at most _DEFL_INCR (relative) takes the
    # deflection of the change in single precision, added to the iterate's: the final film's
    # deflection is the double-precision one of the final pressure to float32's round-off of
    # the changes (measured 1e-9 of max w here and on the bench's 1800x180 solves), and the
    # solve is the one with a fresh deflection at every iterate
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    inc = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa)
    monkeypatch.setattr(R, "_DEFL_INCR", 0.0)
    fresh = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa)
    assert inc.success and fresh.success
    assert inc.nit == fresh.nit >= 2
    w = el.deflection(inc.p_Pa)
    err = float(np.abs(inc.deflection_m - w).max())
    assert 0.0 < err <= 1e-7 * float(np.abs(w).max())  # (> 0: the sum of changes was taken)
    np.testing.assert_allclose(fresh.deflection_m, el.deflection(fresh.p_Pa), rtol=0,
                               atol=1e-13 * float(np.abs(w).max()))
    np.testing.assert_allclose(inc.p_Pa, fresh.p_Pa, rtol=0, atol=1e-6 * float(fresh.p_Pa.max()))


def test_late_newton_steps_on_a_settled_active_set_take_the_last_operator(monkeypatch, conformal_skirt):
    # once only the pressure change is outstanding (residual test met) after a small step, on an
    # unchanged active set, the Newton step takes the operator and line factors of the iteration
    # before (a chord step): fewer operators built, the same iterations and pressures to 1e-8
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    built = []

    class Counted(R._NewtonOperator):
        def __init__(self, *a, **k):
            built.append(1)
            super().__init__(*a, **k)

    monkeypatch.setattr(R, "_NewtonOperator", Counted)
    out = {}
    for chord in (0.0, R._CHORD_PCHANGE):
        monkeypatch.setattr(R, "_CHORD_PCHANGE", chord)
        built.clear()
        res = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
        assert res.success, res.message
        out[chord] = (res, len(built))
    (plain, n_plain), (chord, n_chord) = out.values()
    assert n_plain == plain.nit and n_chord < n_plain  # (measured 3 and 2 here)
    assert chord.nit == plain.nit and chord.nit_linear == plain.nit_linear
    np.testing.assert_allclose(chord.p_Pa, plain.p_Pa, rtol=0, atol=1e-8 * float(plain.p_Pa.max()))
    assert chord.load_N == pytest.approx(plain.load_N, rel=1e-9)


def test_late_forcing_predicts_the_next_step_from_the_last_two_changes():
    from pistontribo_ros.core.reynolds import _late_forcing
    tol = 1e-5
    assert _late_forcing(0.03, 0.09, tol, math.inf) == 0.03
    # the last change alone: 0.1 tol / 6e-4 is below the base
    assert _late_forcing(0.03, 0.09, tol, 6e-4) == 0.03
    assert _late_forcing(0.03, 0.09, tol, 1e-8) == 0.09
    # quadratic convergence 1.5e-2 -> 6e-4 predicts 6e-4 (6e-4 / 1.5e-2)^2 = 9.6e-7 next
    assert _late_forcing(0.03, 2.0, tol, 6e-4, 1.5e-2) == pytest.approx(0.1 * tol / 9.6e-7)
    assert _late_forcing(0.03, 0.09, tol, 6e-4, 1.5e-2) == 0.09
    # no prediction from a change that did not fall
    assert _late_forcing(0.03, 0.09, tol, 6e-4, 6e-4) == 0.03
    assert _late_forcing(0.03, 0.09, tol, 6e-4, 1e-4) == 0.03


@pytest.mark.parametrize("u", [-0.9, 0.9])
@pytest.mark.parametrize("dtinv", [0.0, 0.6])
def test_assembled_ein_rows_equal_their_definition(u, dtinv):
    # _assemble's rows (its table of the Couette near field on the nodes b .. nx - 1 - b, the
    # general loops near the line ends) against the EIN Jacobian written out node by node:
    # the Poiseuille 5-point operator, sum_q u ws_q (drho_m h_m delta_mn + rho_m K[n - m + r])
    # over the upwind taps m of node i, and dtinv (drho_i hs_i delta_in + rho_i K[n - i + r])
    from pistontribo_ros.core import reynolds as R
    # (magnitudes of order 1, so that every term weighs in the comparison)
    rng = np.random.default_rng(8)
    ny, nx, r = 6, 31, 2
    b = r + 2
    dx, dy = 0.5, 0.7
    Axf = rng.uniform(0.5, 2.0, (ny, nx - 1))
    Ayf = rng.uniform(0.5, 2.0, (ny - 1, nx))
    rho = rng.uniform(0.8, 1.2, (ny, nx))
    drho = rng.uniform(0.5, 1.0, (ny, nx))
    h = rng.uniform(0.5, 1.0, (ny, nx))
    hs = rng.uniform(0.5, 1.0, (ny, nx))
    K = rng.uniform(0.2, 1.0, 2 * r + 1)
    B0 = np.full((ny, nx, 2 * b + 1), np.nan)
    ym, yp, diag = (np.full((ny, nx), np.nan) for _ in range(3))
    R._assemble(Axf, Ayf, rho, drho, h, hs, K, r, u, dx, dy, dtinv, b, B0, ym, yp, diag)
    ms, ws = np.empty(3, dtype=np.int64), np.empty(3)
    ref = np.zeros_like(B0)
    for j in range(ny):
        for i in range(nx):
            if i in (0, nx - 1) or j in (0, ny - 1):
                ref[j, i, b] = 1.0
                continue
            row = np.zeros(nx)
            row[i] += (Axf[j, i] + Axf[j, i - 1]) / dx ** 2 + (Ayf[j, i] + Ayf[j - 1, i]) / dy ** 2
            row[i + 1] -= Axf[j, i] / dx ** 2
            row[i - 1] -= Axf[j, i - 1] / dx ** 2
            for q in range(R._couette_weights(i, nx, u, dx, ms, ws)):
                m = ms[q]
                row[m] += u * ws[q] * drho[j, m] * h[j, m]
                for n in range(max(0, m - r), min(nx, m + r + 1)):
                    row[n] += u * ws[q] * rho[j, m] * K[n - m + r]
            row[i] += dtinv * drho[j, i] * hs[j, i]
            for n in range(max(0, i - r), min(nx, i + r + 1)):
                row[n] += dtinv * rho[j, i] * K[n - i + r]
            for k in range(2 * b + 1):  # (the entries the band keeps)
                if 0 <= i + k - b < nx:
                    ref[j, i, k] = row[i + k - b]
            outside = np.ones(nx, dtype=bool)
            outside[max(0, i - b):i + b + 1] = False
            assert not row[outside].any()
    np.testing.assert_allclose(B0, ref, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(diag, B0[:, :, b])
    np.testing.assert_allclose(ym[1:-1, 1:-1], -Ayf[:-1, 1:-1] / dy ** 2, rtol=1e-14)


@pytest.mark.parametrize("b", [1, 3])
def test_residual_after_a_zebra_sweep_is_computed_on_one_colour(b):
    # after a half sweep of the lines of one colour, those lines' equations hold (each line is
    # solved exactly given its neighbour lines, all of the other colour): the multigrid computes
    # the residual on the other colour's lines alone and sets it to 0 on the swept ones.  Each
    # level's kernel (the fine one with centre-only y-coupling, the Galerkin coarse ones with
    # full bands), parallel and serial.
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(11)
    ny, nx = 23, 31
    nb = 2 * b + 1
    mg = R._Multigrid(ny, nx, b)
    L0 = mg.fine
    r = b - 2 if b > 1 else 0
    R._assemble(rng.uniform(0.5, 2.0, (ny, nx - 1)), rng.uniform(0.5, 2.0, (ny - 1, nx)),
                rng.uniform(800.0, 900.0, (ny, nx)), rng.uniform(0.0, 1e-7, (ny, nx)),
                *(2 * [rng.uniform(1e-6, 2e-6, (ny, nx))]), rng.uniform(0.0, 1e-12, 2 * r + 1), r,
                -0.9, 1e-5, 1e-3, 50.0, b, L0.B0u, L0.ymu, L0.ypu, np.zeros((ny, nx)), b == 1)
    fixed = rng.uniform(size=(ny, nx)) < 0.2
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    R._masked_copy(fixed, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp, L0.mask)
    mg.setup()
    assert mg.coarse_stale  # (built by the first V-cycle that needs them)
    mg._build_coarse()
    assert len(mg.levels) >= 3 and L0.yd and mg.levels[1].Bm[:, :, [0, nb - 1]].any()
    for L in mg.levels:
        for par in (True, False):
            L.par = par
            for c in (0, 1):
                rhs = rng.standard_normal(L.e.shape)
                e = rng.standard_normal(L.e.shape)
                mg._smooth(L, rhs, e, (c, 1 - c))  # the last half sweep solves the lines of colour 1 - c
                full = np.empty_like(e)
                mg.residual(L, rhs, e, full)
                half = np.full_like(e, np.nan)
                mg.residual(L, rhs, e, half, c)
                assert np.array_equal(half[c::2], full[c::2]) and np.abs(full[c::2]).max() > 1e-3
                assert not half[1 - c::2].any()
                # (the fine level's lines of b > 1 solved with single-precision factors)
                lim = 1e-6 if (L is L0 and b > 1) else 1e-12
                assert np.abs(full[1 - c::2]).max() <= lim * np.abs(full[c::2]).max()
    assert b == 1 or L0.plain.all()  # (these lines are diagonally dominant)


def test_row_max_scaled_kernel_equals_numpy_and_keeps_nan():
    # the multigrid's residual measure: max |a| / the diagonal band b of a level's B0, per line
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(2)
    a = rng.standard_normal((7, 30))
    for b in (1, 2):
        B0 = rng.uniform(0.5, 3.0, (7, 30, 2 * b + 1))
        want = (np.abs(a) / B0[:, :, b]).max(axis=1)
        rows = np.empty(7)
        for k in (R._max_scaled_rows, R._max_scaled_rows_s):
            k(a, B0, b, rows)
            np.testing.assert_array_equal(rows, want)
            c = a.copy()
            c[3, 4] = np.nan  # (a NaN residual must not read as converged)
            k(c, B0, b, rows)
            assert np.isnan(rows[3]) and np.array_equal(np.delete(rows, 3), np.delete(want, 3))
            D = B0.copy()
            D[5, 7, b] = np.nan  # (nor a NaN diagonal)
            k(a, D, b, rows)
            assert np.isnan(rows[5]) and np.array_equal(np.delete(rows, 5), np.delete(want, 5))


@pytest.mark.parametrize("serial", [False, True])
@pytest.mark.parametrize("nreg", [0, 2])
def test_film_state_kernels_equal_their_numpy_chain(serial, nreg):
    # _film, _lumped_diag and _pressurised_extent are solve_reynolds' numpy chains in one pass,
    # bit for bit: the film with the regions' offsets, the edge rows then columns no thinner
    # than their neighbours, the floor and the least interior film (NaN kept); the lumped
    # diagonal; the pressurised extents
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(5 + nreg)
    ny, nx = 9, 14
    hr = rng.uniform(-1e-7, 2e-6, (ny, nx))
    w = rng.uniform(-1e-7, 1e-6, (ny, nx))
    offsets = rng.uniform(-5e-7, 5e-7, nreg)
    masks = [(rng.random((ny, nx)) < 0.4).astype(float) for _ in range(nreg)]
    stack = np.array(masks) if masks else np.zeros((0, ny, nx))
    floor = 1e-7

    def chain(hr, w):
        h = hr + w
        for k in range(nreg):
            h = h + offsets[k] * masks[k]
        h[0, :] = np.maximum(h[0, :], h[1, :])
        h[-1, :] = np.maximum(h[-1, :], h[-2, :])
        h[:, 0] = np.maximum(h[:, 0], h[:, 1])
        h[:, -1] = np.maximum(h[:, -1], h[:, -2])
        return h, float(h[1:-1, 1:-1].min()), np.maximum(h, floor)

    film = R._film_s if serial else R._film
    for bad in (None, (4, 6), (0, 3)):
        wb = w.copy()
        if bad:
            wb[bad] = np.nan
        h_raw, h, rows = np.empty((ny, nx)), np.empty((ny, nx)), np.empty(ny)
        film(hr, wb, offsets, stack, floor, h_raw, h, rows)
        ref_raw, ref_min, ref_h = chain(hr, wb)
        np.testing.assert_array_equal(h_raw, ref_raw)
        np.testing.assert_array_equal(h, ref_h)
        if bad == (4, 6):
            assert np.isnan(rows.min()) and np.isnan(ref_min)
        else:
            assert rows.min() == ref_min
    diag = rng.uniform(1.0, 2.0, (ny, nx))
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    interior = rng.random((ny, nx)) < 0.7
    cvec = rng.standard_normal(nx)
    out = np.empty((ny, nx))
    (R._lumped_diag_s if serial else R._lumped_diag)(diag, cvec, rho, interior, out)
    np.testing.assert_array_equal(out, diag + cvec * rho * interior)
    p = rng.uniform(-1.0, 1.0, (ny, nx))
    pz = p > 0.2
    assert R._pressurised_extent(p, 0.2) == (int(pz.sum(axis=1).max()), int(pz.sum(axis=0).max()))


def test_fused_newton_kernels_equal_their_numpy_formulas():
    # b = 1 assembles the Poiseuille operator alone (pois_only: _assemble's Couette and
    # squeeze entries vanish without compressibility and deflection); the residual measure, the active set
    # and the step are fused loops of the formulas in the module docstring
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(11)
    ny, nx = 8, 13
    Axf = rng.uniform(0.5, 2.0, (ny, nx - 1))
    Ayf = rng.uniform(0.5, 2.0, (ny - 1, nx))
    rho = np.full((ny, nx), 850.0)
    h = rng.uniform(1e-6, 2e-6, (ny, nx))
    gen = [np.zeros((ny, nx, 3))] + [np.zeros((ny, nx)) for _ in range(3)]
    poi = [np.zeros((ny, nx, 3))] + [np.zeros((ny, nx)) for _ in range(3)]
    R._assemble(Axf, Ayf, rho, np.zeros((ny, nx)), h, h, np.zeros(1), 0, -0.9, 1e-5, 1e-3, 50.0, 1, *gen)
    R._assemble(Axf, Ayf, rho, np.zeros((ny, nx)), h, h, np.zeros(1), 0, -0.9, 1e-5, 1e-3, 50.0, 1, *poi, True)
    for a, t in zip(gen, poi):
        np.testing.assert_array_equal(t, a)
    pcav, amb = -1.0, 0.5
    p = rng.uniform(-1.0, 3.0, (ny, nx))
    F = rng.standard_normal((ny, nx))
    diag = rng.uniform(1.0, 2.0, (ny, nx))
    interior = np.zeros((ny, nx), dtype=bool)
    interior[1:-1, 1:-1] = True
    interior[3, 4] = False
    rows = np.zeros((ny, 3))
    R._phi_rows(p, F, diag, interior, pcav, rows)
    phi = np.where(interior, np.minimum(p - pcav, F / diag), 0.0)
    assert rows[:, 0].max() == np.abs(phi).max() and rows[:, 1].max() == p.max() and not rows[:, 2].any()
    F_bad = F.copy()
    F_bad[2, 2] = np.nan
    R._phi_rows(p, F_bad, diag, interior, pcav, rows)
    assert rows[:, 2].sum() == 1
    ps, Fs = p + 0.1, F - 0.2
    fixed = np.empty((ny, nx), dtype=bool)
    dpA = np.empty((ny, nx))
    fmax = np.zeros(ny)
    R._active_set(ps, Fs, F, diag, interior, pcav, fixed, dpA, fmax)
    want = ~interior | ((ps - pcav) < Fs / diag)
    np.testing.assert_array_equal(fixed, want)
    np.testing.assert_array_equal(dpA, np.where(want & interior, pcav - ps, 0.0))
    assert 0 < want.sum() < want.size and fmax.max() == np.abs(np.where(want, 0.0, F / diag)).max()
    dp = rng.standard_normal((ny, nx))
    p_new = np.empty((ny, nx))
    R._take_step(p, dp, 0.7, pcav, amb, interior, fixed, 0.0, p_new, rows)
    ref_new = np.where(interior, np.maximum(p + 0.7 * dp, pcav), amb)
    np.testing.assert_array_equal(p_new, ref_new)
    assert rows[:, 0].max() == np.abs(ref_new - p).max() and rows[:, 1].max() == ref_new.max()
    # with the free nodes' step limit: a free node keeps at least 0.1 of its excess over p_cav
    R._take_step(p, dp, 0.7, pcav, amb, interior, fixed, 0.1, p_new, rows)
    lo = np.where(fixed, pcav, pcav + 0.1 * (p - pcav))
    ref_lim = np.where(interior, np.maximum(p + 0.7 * dp, lo), amb)
    np.testing.assert_array_equal(p_new, ref_lim)
    assert np.any(ref_lim != ref_new)  # the limit acted on some free node
    assert rows[:, 0].max() == np.abs(ref_lim - p).max() and rows[:, 1].max() == ref_lim.max()


@pytest.mark.parametrize("serial", [False, True])
@pytest.mark.parametrize("b", [2, 4])
def test_compact_single_precision_line_factors_take_the_lines_without_a_row_swap(b, serial):
    # the fine level's lines that swap no row keep single-precision factors scaled by the
    # pivots (_factor_lines_yd); the others keep the general double-precision ones.  The sweep
    # with them is the double-precision sweep up to single precision's rounding, and the lines
    # with general factors solve their equations to rounding
    from pistontribo_ros.core import reynolds as R
    sfx = "_s" if serial else ""
    rng = np.random.default_rng(20 + b)
    ny, nx, nb = 9, 57, 2 * b + 1
    B0 = rng.uniform(-1.0, 1.0, (ny, nx, nb))
    swapping = np.array([j % 3 == 1 for j in range(ny)])  # not dominant: these swap rows
    B0[:, :, b] = np.where(swapping[:, None], 0.05 * B0[:, :, b], 2.0 * nb)
    for i in range(b):  # (the band's entries beyond the line's ends are zero)
        B0[:, i, :b - i] = 0.0
        B0[:, nx - 1 - i, nb - (b - i):] = 0.0
    ym = -rng.uniform(0.0, 0.5, (ny, nx))
    yp = -rng.uniform(0.0, 0.5, (ny, nx))
    W = np.zeros((ny, nx, 3 * b + 1))
    Lm = np.zeros((ny, nx, b))
    piv = np.zeros((ny, nx), dtype=np.int64)
    ubw = np.zeros(ny, dtype=np.int64)
    D = np.zeros((ny, nx))
    U32, L32 = (np.zeros((ny, nx, R._PLAIN_B), np.float32) for _ in range(2))
    plain = np.zeros(ny, dtype=bool)
    getattr(R, "_factor_lines_yd" + sfx)(B0, b, W, Lm, piv, ubw, D, U32, L32, plain)
    np.testing.assert_array_equal(plain, ~swapping)
    assert not W[plain].any() and not Lm[plain].any()  # (not written)
    # the general factors of every line, for the reference sweep
    Wr, Lmr, pivr, ubwr = np.zeros_like(W), np.zeros_like(Lm), np.zeros_like(piv), np.zeros_like(ubw)
    R._factor_lines(B0, b, Wr, Lmr, pivr, ubwr)
    np.testing.assert_array_equal(W[~plain], Wr[~plain])
    np.testing.assert_array_equal(piv[~plain], pivr[~plain])
    np.testing.assert_array_equal(ubw, ubwr)
    # each compact line's factors multiply back to its matrix, to single precision
    for j in np.flatnonzero(plain):
        A = np.zeros((nx, nx))
        for i in range(nx):
            for k in range(nb):
                if 0 <= i + k - b < nx:
                    A[i, i + k - b] = B0[j, i, k]
        Lf = np.eye(nx)
        Uf = np.zeros((nx, nx))
        for i in range(nx):
            Uf[i, i] = 1.0 / D[j, i]
            for k in range(1, b + 1):
                if i - k >= 0:
                    Lf[i, i - k] = L32[j, i, k - 1]
                if i + k < nx:
                    Uf[i, i + k] = U32[j, i, k - 1] / D[j, i]
        assert not U32[j, :, b:].any() and not L32[j, :, b:].any()
        np.testing.assert_allclose(Lf @ Uf, A, rtol=0, atol=1e-6 * np.abs(A).max())
    rhs = rng.standard_normal((ny, nx))
    e_c = np.zeros((ny, nx))
    e_d = np.zeros((ny, nx))
    none = np.zeros(ny, dtype=bool)
    sweep = getattr(R, "_zebra_sweep_yd" + sfx)
    for color in (0, 1, 1, 0):
        sweep(W, Lm, piv, ubw, ym, yp, b, rhs, e_c, color, D, U32, L32, plain)
        sweep(Wr, Lmr, pivr, ubwr, ym, yp, b, rhs, e_d, color, D, U32, L32, none)
    # (single precision's 6e-8 through lines of condition ~10 and four half sweeps)
    np.testing.assert_allclose(e_c, e_d, rtol=0, atol=1e-5 * np.abs(e_d).max())
    assert np.abs(e_c - e_d).max() > 0.0  # (the compact lines did take the single-precision factors)
    # the lines of colour 0, solved by the last half sweep, satisfy their equations: to
    # rounding on the general lines, to single precision on the compact ones
    res = np.empty((ny, nx))
    R._residual_op_yd(B0, ym, yp, b, rhs, e_c, res)
    for j in range(0, ny, 2):
        lim = 1e-12 if swapping[j] else 1e-6
        assert np.abs(res[j]).max() <= lim * np.abs(rhs).max() * 10, j


@pytest.mark.parametrize("serial", [False, True])
def test_hat_prolongation_and_restriction_equal_the_hat_matrices(serial):
    # the two-level preconditioner's fused kernels against the dense hat matrices, with a
    # shorter last interval on both axes (as _coarse_nodes gives) and a masked free set
    from pistontribo_ros.core import reynolds as R
    sfx = "_s" if serial else ""
    rng = np.random.default_rng(4)
    ny, nx = 12, 40
    hy, hx = R._Hats(ny, R._coarse_nodes(ny, 2)), R._Hats(nx, R._coarse_nodes(nx, 6))
    assert hy.nodes[-1] - hy.nodes[-2] == 1 and hx.nodes[-1] - hx.nodes[-2] == 3
    Py, Px = hy.matrix(), hx.matrix()
    free = (rng.uniform(size=(ny, nx)) > 0.3).astype(float)
    Y = rng.standard_normal((len(hy.nodes), len(hx.nodes)))
    out = np.full((ny, nx), np.nan)
    getattr(R, "_prolong_hats" + sfx)(Y, hy.k, hy.t, hx.nodes, free, out)
    np.testing.assert_allclose(out, (Py @ Y @ Px.T) * free, rtol=1e-14, atol=1e-14)
    v = rng.standard_normal((ny, nx))
    for masked in (True, False):
        rc = np.full(Y.shape, np.nan)
        getattr(R, "_restrict_hats" + sfx)(v, free, masked, hy.k, hy.t, hx.nodes, np.empty((ny, len(hx.nodes))), rc)
        np.testing.assert_allclose(rc, Py.T @ (v * free if masked else v) @ Px, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("dominant", [False, True])
@pytest.mark.parametrize("b", [2, 4])
def test_banded_line_lu_with_pivoting_solves_each_line_exactly(b, dominant):
    # the multigrid smoother's exact line solver: banded LU with partial pivoting, its loops
    # cut at each row's last non-zero column.  Lines that are not diagonally dominant (random
    # signs, small diagonal) swap rows and fill U up to 2b; dominant ones swap none and keep
    # U's bandwidth b (as the ring-pack solves' lines do); every line must match a dense solve
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(b)
    ny, nx, nb = 4, 40, 2 * b + 1
    B0 = rng.uniform(-1.0, 1.0, (ny, nx, nb))
    B0[:, :, b] = 2.0 * nb if dominant else 0.05 * B0[:, :, b]
    W = np.zeros((ny, nx, 3 * b + 1))
    Lm = np.zeros((ny, nx, b))
    piv = np.zeros((ny, nx), dtype=np.int64)
    ubw = np.zeros(ny, dtype=np.int64)
    R._factor_lines(B0, b, W, Lm, piv, ubw)
    swap = piv - np.arange(nx)[None, :]
    if dominant:
        assert not swap.any() and np.all(ubw == b)
        assert not W[:, :, 2 * b + 1:].any()  # no fill
    else:
        assert swap.any() and swap.max() <= b and swap.min() >= 0
        assert np.all(ubw > b) and ubw.max() <= 2 * b
    for j in range(ny):
        A = np.zeros((nx, nx))
        for i in range(nx):
            for k in range(nb):
                col = i + k - b
                if 0 <= col < nx:
                    A[i, col] = B0[j, i, k]
        rhs = rng.standard_normal(nx)
        x = rhs.copy()
        R._band_solve(W[j], Lm[j], piv[j], nx, b, x, ubw[j])
        np.testing.assert_allclose(x, np.linalg.solve(A, rhs), rtol=1e-9, atol=1e-9 * np.abs(x).max())


def _dense(B0, Bm, Bp, b):
    ny, nx, nb = B0.shape
    A = np.zeros((ny * nx, ny * nx))
    for j in range(ny):
        for i in range(nx):
            for k in range(nb):
                col = i + k - b
                if not 0 <= col < nx:
                    continue
                for dj, B in ((0, B0), (-1, Bm), (1, Bp)):
                    if 0 <= j + dj < ny:
                        A[j * nx + i, (j + dj) * nx + col] += B[j, i, k]
    return A


def _y_weights(rng, ny, nx, mask):
    """Interpolation weights as _interp_weights leaves them: even lines the mask, odd lines
    weights in [0, 1] (summing to at most 1) times the mask; and P (ny nx, nyc nx) from them."""
    nyc = (ny - 1) // 2 + 1
    pw0 = np.where(np.arange(ny)[:, None] % 2 == 0, 1.0, rng.uniform(0.0, 0.7, (ny, nx))) * mask
    pw1 = np.where(np.arange(ny)[:, None] % 2 == 0, 0.0, rng.uniform(0.0, 0.3, (ny, nx))) * mask
    P = np.zeros((ny * nx, nyc * nx))
    for j in range(ny):
        for i in range(nx):
            P[j * nx + i, (j // 2) * nx + i] = pw0[j, i]
            if j % 2 == 1 and j // 2 + 1 < nyc:
                P[j * nx + i, (j // 2 + 1) * nx + i] = pw1[j, i]
    return pw0, pw1, P


@pytest.mark.parametrize("b", [1, 2])
@pytest.mark.parametrize("serial", [False, True])
@pytest.mark.parametrize("ycentre", [False, True])
def test_galerkin_coarse_operator_is_r_a_p_of_the_masked_interpolation(b, serial, ycentre):
    # coarse line J = fine line 2J, interpolation in y of the weights pw0, pw1 (which carry the
    # fine mask: no correction on fixed fine nodes): the banded coarse operator equals P^T A P
    # densely built, and _restrict / _prolong_add are P^T and P; a coarse node left with no
    # coupling is fixed (identity row).  ycentre: the y-couplings have their centre entries
    # only (the fine level as _assemble writes it), given as (ny, nx, 1) (its ym, yp)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(17 + b)
    ny, nx, nb = 9, 10, 2 * b + 1
    B0, Bm, Bp = (rng.uniform(-1.0, 1.0, (ny, nx, nb)) for _ in range(3))
    if ycentre:
        off = [k for k in range(nb) if k != b]
        Bm[:, :, off] = 0.0
        Bp[:, :, off] = 0.0
    mask = (rng.uniform(size=(ny, nx)) > 0.35).astype(float)
    mask[:, 3] = 0.0  # a column fixed on every line: its coarse nodes keep no coupling
    pw0, pw1, P = _y_weights(rng, ny, nx, mask)
    nyc = (ny - 1) // 2 + 1
    C0, Cm, Cp = (np.zeros((nyc, nx, nb)) for _ in range(3))
    maskc = np.zeros((nyc, nx))
    ys = (np.ascontiguousarray(Bm[:, :, b:b + 1]), np.ascontiguousarray(Bp[:, :, b:b + 1])) if ycentre else (Bm, Bp)
    (R._galerkin_s if serial else R._galerkin)(B0, *ys, pw0, pw1, b, C0, Cm, Cp, maskc, ycentre)
    ref = P.T @ _dense(B0, Bm, Bp, b) @ P
    got = _dense(C0, Cm, Cp, b)
    free = maskc.ravel() > 0
    assert not free[3::nx].any() and free.sum() > nyc * nx // 2
    np.testing.assert_allclose(got[np.ix_(free, free)], ref[np.ix_(free, free)], rtol=1e-13, atol=1e-13)
    fixed = np.flatnonzero(~free)
    np.testing.assert_array_equal(got[fixed], np.eye(nyc * nx)[fixed])
    assert not got[np.ix_(free, ~free)].any() and not ref[:, ~free].any()
    r, ec, e = rng.standard_normal((ny, nx)), rng.standard_normal((nyc, nx)), rng.standard_normal((ny, nx))
    rc = np.empty((nyc, nx))
    (R._restrict_s if serial else R._restrict)(r, pw0, pw1, rc)
    np.testing.assert_allclose(rc.ravel(), P.T @ r.ravel(), rtol=1e-14, atol=1e-14)
    want = e.ravel() + P @ ec.ravel()
    (R._prolong_add_s if serial else R._prolong_add)(ec, pw0, pw1, e)
    np.testing.assert_allclose(e.ravel(), want, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("serial", [False, True])
@pytest.mark.parametrize("ny", [9, 10])
def test_coarse_y_operator_is_the_galerkin_product_with_no_x_band(serial, ny):
    # _galerkin_y, the products written out, equals _galerkin with b = 0 (the y-operator's
    # (ny, nx, 1) bands): an odd and an even line count (the last coarse line without a
    # coarse neighbour above)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(5 + ny)
    nx = 12
    mask = (rng.uniform(size=(ny, nx)) > 0.3).astype(float)
    mask[:, 4] = 0.0
    pw0, pw1, _P = _y_weights(rng, ny, nx, mask)
    ayd = rng.uniform(0.5, 2.0, (ny, nx, 1))
    aym, ayp = (-rng.uniform(0.0, 1.0, (ny, nx, 1)) for _ in range(2))
    nyc = (ny - 1) // 2 + 1
    want = [np.zeros((nyc, nx, 1)) for _ in range(3)]
    R._galerkin(ayd, aym, ayp, pw0, pw1, 0, *want, np.zeros((nyc, nx)), False)
    got = [np.full((nyc, nx, 1), np.nan) for _ in range(3)]
    (R._galerkin_y_s if serial else R._galerkin_y)(ayd, aym, ayp, pw0, pw1, *got)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-15)
    assert np.all(got[0][:, 4] == 1.0) and not got[1][:, 4].any() and not got[2][:, 4].any()


@pytest.mark.parametrize("serial", [False, True])
def test_y_interpolation_solves_each_odd_line_of_the_y_operator(serial):
    # A y-flux operator of conductances that change by orders of magnitude from line to line
    # (rho h^3 / (12 eta) across a skirt's profile), some nodes fixed (p = p_cav): the odd lines'
    # interpolated values from their even neighbours (_y_operator, _interp_weights) satisfy
    # their rows exactly, a fixed neighbour counting as 0 - where linear interpolation leaves a
    # residual of the order of the values.  A row whose weights leave [0, 1] keeps (1/2, 1/2).
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(8)
    ny, nx = 11, 7
    c = 10.0 ** rng.uniform(-3.0, 3.0, (ny - 1, nx))  # conductance of the face between j, j + 1
    mask = (rng.uniform(size=(ny, nx)) > 0.25).astype(float)
    mask[0] = mask[-1] = 0.0
    ymu, ypu = np.zeros((ny, nx)), np.zeros((ny, nx))
    ymu[1:], ypu[:-1] = -c, -c
    ym = ymu * mask * np.vstack([np.zeros((1, nx)), mask[:-1]])  # (no coupling to a fixed node)
    yp = ypu * mask * np.vstack([mask[1:], np.zeros((1, nx))])
    ayd, aym, ayp = (np.zeros((ny, nx, 1)) for _ in range(3))
    (R._y_operator_s if serial else R._y_operator)(ym, yp, ymu, ypu, mask, ayd, aym, ayp)
    pw0, pw1 = np.zeros((ny, nx)), np.zeros((ny, nx))
    (R._interp_weights_s if serial else R._interp_weights)(ayd, aym, ayp, mask, pw0, pw1)
    ec = rng.standard_normal(((ny - 1) // 2 + 1, nx))
    e = np.zeros((ny, nx))
    (R._prolong_add_s if serial else R._prolong_add)(ec, pw0, pw1, e)
    assert np.array_equal(e[::2], ec * mask[::2]) and not e[mask == 0].any()
    for j in range(1, ny - 1, 2):
        for i in range(nx):
            if mask[j, i]:
                row = ayd[j, i, 0] * e[j, i] + ym[j, i] * e[j - 1, i] + yp[j, i] * e[j + 1, i]
                assert abs(row) <= 1e-12 * ayd[j, i, 0] * np.abs(e[j - 1:j + 2, i]).max()
    lin = 0.5 * (e[0:-2:2] + e[2::2]) * mask[1::2]
    assert np.abs(lin - e[1::2]).max() > 0.1 * np.abs(e).max()  # (what linear interpolation misses)
    mask[1, 0] = 1.0
    ayd[1, 0, 0] = -1.0  # no positive diagonal: linear interpolation
    (R._interp_weights_s if serial else R._interp_weights)(ayd, aym, ayp, mask, pw0, pw1)
    assert pw0[1, 0] == pw1[1, 0] == 0.5 * mask[1, 0]


@pytest.mark.parametrize("serial, nreg", [(False, 0), (True, 0), (False, 1), (False, 2), (True, 2)])
def test_fgmres_solves_the_full_influence_newton_system(serial, nreg):
    # the elastic Newton step: J = J_EIN + dF/dh (K - K_near) with the far field through the
    # FFT; GMRES (V-cycle of J_EIN as preconditioner) must return x with |J x - b| at the
    # tolerance it reports, checked against J built densely from the direct-summation kernel.
    # With nreg floating regions the system is bordered: J x + S dc = b, a_k . x = q_k.
    from pistontribo_ros.core import reynolds as R
    from pistontribo_ros.core.elastic import deflection_direct
    rng = np.random.default_rng(11)
    nx, ny, dx, dy, Ep = 40, 9, 2e-5, 4e-4, 1e11
    r, u, dtinv = 2, 3.0, 0.0
    b = r + 2
    el = ElasticInfluence(nx, ny, dx, dy, Ep, workers=1)
    K = el.near_field(r)
    Axf = rng.uniform(0.5, 2.0, (ny, nx - 1)) * 1e-12
    Ayf = rng.uniform(0.5, 2.0, (ny - 1, nx)) * 1e-12
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    drho = rng.uniform(0.0, 1e-7, (ny, nx))
    h = rng.uniform(1e-6, 2e-6, (ny, nx))
    mg = R._Multigrid(ny, nx, b)
    L0 = mg.fine
    diag = np.zeros((ny, nx))
    R._assemble(Axf, Ayf, rho, drho, h, h, K, r, u, dx, dy, dtinv, b, L0.B0u, L0.ymu, L0.ypu, diag)
    fixed = rng.uniform(size=(ny, nx)) < 0.2
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    R._masked_copy(fixed, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp, L0.mask)
    mg.setup()
    rhs = rng.standard_normal((ny, nx)) * (~fixed)
    x = np.empty((ny, nx))
    p = rng.uniform(0.0, 1e6, (ny, nx))
    A = rng.uniform(0.5, 2.0, (ny, nx)) * 1e-12
    dln = rng.uniform(0.0, 2e-8, (ny, nx))
    # (the double-precision product: GMRES is solved to 1e-10 here; the solver's single-precision
    # bands and deflection bound what it can reach at ~1e-7)
    op = R._NewtonOperator(mg, el, K, r, rho, u, dx, dy, dtinv, L0.mask, (p, h, A, dln), par=not serial,
                           single=False)
    border = None
    if nreg:
        cols = [rng.standard_normal((ny, nx)) * (~fixed) * 1e3 for _ in range(nreg)]
        rows = [rng.uniform(0.0, 1e-6, (ny, nx)) * (np.arange(ny)[:, None] % nreg == k) for k in range(nreg)]
        q = rng.uniform(-1.0, 1.0, nreg) * 1e-7
        border = R._Border(mg, cols, rows, q, float(np.linalg.norm(rhs)), np.full(nreg, 1e-6))
        assert not border.degenerate
    nit, ratio = R._fgmres(mg, rhs, x, op, 1e-10, 60, border)
    # dense J column by column: masked EIN rows + dF/dh of the deflection beyond the near field
    # + the conductance change (film and viscosity) in the Poiseuille term
    n = nx * ny
    J = np.zeros((n, n))
    zero = np.zeros((ny, nx))
    out = np.empty((ny, nx))
    for c in range(n):
        v = np.zeros((ny, nx))
        v.flat[c] = 1.0
        mg.residual(L0, zero, v, out)
        w = deflection_direct(v.T, dx, dy, Ep).T
        near = np.zeros((ny, nx))
        R._line_conv(v, K, r, near)
        dh = np.zeros((ny, nx))
        R._apply_dh(w - near, rho, u, dx, dtinv, L0.mask, dh)
        pois = np.zeros((ny, nx))
        R._apply_dcoef(p, A, 3.0 * A / h * w + A * dln * v, dx, dy, L0.mask, pois)
        J[:, c] = (dh - out + pois).ravel()
    assert nit < 60 and ratio <= 1e-10
    if nreg:  # the bordered matrix [[J, S], [a^T, 0]] and its solution (x, dc)
        J = np.block([[J, np.stack([c.ravel() for c in cols], axis=1)],
                      [np.stack([a.ravel() for a in rows]), np.zeros((nreg, nreg))]])
        sol, b_full = np.concatenate([x.ravel(), border.dc]), np.concatenate([rhs.ravel(), q])
        ref = np.linalg.solve(J, b_full)
        np.testing.assert_allclose(border.dc, ref[n:], rtol=1e-6)
        loads = np.stack([a.ravel() for a in rows]) @ x.ravel()
        np.testing.assert_allclose(loads, q, rtol=1e-6)  # the linearised region loads are met
    else:
        sol, b_full = x.ravel(), rhs.ravel()
        ref = np.linalg.solve(J, b_full)
    true_ratio = np.linalg.norm(J[:n] @ sol - b_full[:n]) / np.linalg.norm(rhs)
    assert true_ratio <= 1e-8  # FFT against direct summation (1e-10 relative) and rounding
    np.testing.assert_allclose(x.ravel(), ref[:n], rtol=1e-6, atol=1e-8 * np.abs(x).max())


@pytest.mark.parametrize("serial", [False, True])
def test_symmetric_fine_smoothing_skips_only_a_repeated_half_sweep(serial):
    # smooth_fine(symmetric=True) sweeps the colours 0, 1, 0: the symmetric pair's second sweep
    # would start with colour 1 again, on colour-0 lines it has not changed - the same numbers.
    # Bit for bit against the four half sweeps, on an elastic fine level (compact line factors)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(21)
    nx, ny, r = 97, 9, 2
    el = ElasticInfluence(nx, ny, 2e-5, 4e-4, 1e11, workers=1)
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    mg, op, fixed = _coarse_case(rng, nx, ny, el, el.near_field(r), r, -3.0, 5e3, rho, par=not serial)
    L0 = mg.fine
    rhs = rng.standard_normal((ny, nx)) * ~fixed
    got, ref = np.empty((ny, nx)), np.zeros((ny, nx))
    mg.smooth_fine(rhs, got, symmetric=True)
    mg._smooth(L0, rhs, ref, (0, 1))
    mg._smooth(L0, rhs, ref, (1, 0))
    np.testing.assert_array_equal(got, ref)
    once = np.empty((ny, nx))
    mg.smooth_fine(rhs, once)
    assert not np.array_equal(once, got)  # (the second sweep does change the first's result)


@pytest.mark.parametrize("serial, u, single", [(False, -3.0, True), (True, -3.0, True), (False, 3.0, True),
                                               (False, -3.0, False)])
def test_newton_operator_product_is_the_composition_of_its_kernels(serial, u, single):
    # _NewtonOperator applies two banded operators built once per Newton iteration
    # (_newton_bands): J v = G v + W w(v).  The same product, to rounding, as the separate
    # kernels: the masked EIN rows, the film derivative of the deflection beyond the near field
    # and the conductance change (the same deflection as in the operator).  ``single`` (the
    # solver's GMRES products): the bands are float32 as well as the deflection
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(12)
    nx, ny, r, dtinv = 97, 7, 2, 5e3
    el = ElasticInfluence(nx, ny, 2e-5, 4e-4, 1e11, workers=1)
    K = el.near_field(r)
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    mg, op, fixed = _coarse_case(rng, nx, ny, el, K, r, u, dtinv, rho, par=not serial, single=single)
    assert op.G0.dtype == (np.float32 if single else np.float64)
    L0 = mg.fine
    # (zero on the fixed nodes, as GMRES's vectors are: the masked EIN rows do not couple to
    # them, while the near field subtracted in G reaches them where |offset| <= 2 only)
    v = rng.standard_normal((ny, nx)) * 1e6 * ~fixed
    got = np.empty((ny, nx))
    op(v, got)
    Jv, w, near, dh, pois = (np.zeros((ny, nx)) for _ in range(5))
    mg.residual(L0, np.zeros((ny, nx)), v, Jv)
    el._deflect_t(v, w, single=single)
    R._apply_dcoef(op.p, op.A, op.A3h * w + op.cA * v, el.dx_m, el.dy_m, L0.mask, pois)
    R._line_conv(v, K, r, near)
    R._apply_dh(w - near, rho, u, el.dx_m, dtinv, L0.mask, dh)
    ref = dh - Jv
    ref += pois
    # rounding of sums whose terms are up to ~1e3 x larger than the result's smallest rows; with
    # float32 bands, their coefficients' rounding (6e-8) on those terms
    # (measured: 2.6e-8 and 3.1e-8 single, 2.6e-16 double)
    err = np.abs(got - ref).max() / np.abs(ref).max()
    assert err <= (3e-7 if single else 1e-12)
    np.testing.assert_array_equal(got[fixed], v[fixed])  # identity rows
    assert np.abs(dh).max() > 0 and np.abs(pois).max() > 0


def test_apply_dcoef_is_the_derivative_of_the_poiseuille_term():
    # the harmonic-mean face conductances of A = rho h^3 / (12 eta) and the Poiseuille part of
    # the residual, differentiated by central differences along a change of the film
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(5)
    ny, nx, dx, dy = 7, 12, 2e-5, 3e-4
    p = rng.uniform(0.0, 2e7, (ny, nx))
    rho = rng.uniform(800.0, 900.0, (ny, nx))
    eta = rng.uniform(0.005, 0.02, (ny, nx))
    h = rng.uniform(0.3e-6, 2e-6, (ny, nx))
    s = rng.standard_normal((ny, nx)) * 1e-7
    zero = np.zeros((ny, nx))

    def pois(hh):
        Axf, Ayf, F = np.zeros((ny, nx - 1)), np.zeros((ny - 1, nx)), np.zeros((ny, nx))
        R._faces(rho, hh, eta, Axf, Ayf)
        R._residual(p, zero, zero, Axf, Ayf, 0.0, dx, dy, 0.0, F)
        return F

    eps = 1e-3
    fd = (pois(h + eps * s) - pois(h - eps * s)) / (2 * eps)
    A = rho * h ** 3 / (12 * eta)
    mask = np.ones((ny, nx))
    mask[2, 3] = 0.0
    out = np.empty((ny, nx))
    R._apply_dcoef(p, A, 3 * A / h * s, dx, dy, mask, out)
    fd[2, 3] = 0.0
    # central differences: O(eps^2) ~ 1e-6 relative
    np.testing.assert_allclose(out, fd, rtol=0, atol=1e-5 * np.abs(fd).max())
    assert np.abs(fd).max() > 0 and out[0].max() == 0.0 and out[2, 3] == 0.0


@pytest.mark.parametrize("serial", [False, True])
def test_newton_operator_is_the_jacobian_of_the_elastic_piezoviscous_residual(serial):
    # F(p) = Reynolds residual with the film h = h_r + w(p) (FFT deflection), Dowson-Higginson
    # density, Couette and squeeze terms: the operator GMRES solves with must be its Jacobian
    # (the EIN band, the far-field deflection and the conductance change with film and
    # density), checked against a central difference along a random direction on the free
    # nodes.  (The conductance's viscosity derivative is left out of the operator by design.)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(3)
    nx, ny, dx, dy, Ep = 36, 9, 2e-5, 3e-4, 1e11
    r, u, dtinv = 2, -2.0, 2e4
    b = r + 2
    lub = Lubricant(0.01, 850.0, 0.6, piezoviscous=False, compressible=True)
    el = ElasticInfluence(nx, ny, dx, dy, Ep, workers=1)
    K = el.near_field(r)
    hr = rng.uniform(0.5e-6, 1.5e-6, (ny, nx))
    gp = rng.uniform(0.5e-6, 1.5e-6, (ny, nx)) * 850.0
    p0 = rng.uniform(1e6, 5e7, (ny, nx))
    p0[0] = p0[-1] = p0[:, 0] = p0[:, -1] = 0.0

    def state(p):
        w = np.zeros((ny, nx))
        el._deflect_t(p, w)
        h = hr + w
        rho, eta = lub.density(p), lub.viscosity(p)
        Axf, Ayf, F = np.zeros((ny, nx - 1)), np.zeros((ny - 1, nx)), np.zeros((ny, nx))
        R._faces(rho, h, eta, Axf, Ayf)
        R._residual(p, rho * h, gp, Axf, Ayf, u, dx, dy, dtinv, F)
        return h, rho, eta, Axf, Ayf, F

    h, rho, eta, Axf, Ayf, F0 = state(p0)
    drho = lub.ddensity_dp(p0)
    mg = R._Multigrid(ny, nx, b)
    L0 = mg.fine
    diag = np.zeros((ny, nx))
    R._assemble(Axf, Ayf, rho, drho, h, h, K, r, u, dx, dy, dtinv, b, L0.B0u, L0.ymu, L0.ypu, diag)
    fixed = np.zeros((ny, nx), dtype=bool)
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    R._masked_copy(fixed, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp, L0.mask)
    mg.setup()
    A = rho * h ** 3 / (12 * eta)
    dln = drho / rho
    op = R._NewtonOperator(mg, el, K, r, rho, u, dx, dy, dtinv, L0.mask, (p0, h, A, dln), par=not serial)
    v = rng.standard_normal((ny, nx)) * 1e6 * ~fixed
    Jv = np.zeros((ny, nx))
    op(v, Jv)
    eps = 1e-3
    fd = (state(p0 + eps * v)[-1] - state(p0 - eps * v)[-1]) / (2 * eps)
    # central differences O(eps^2) of functions varying on the scale of p: ~1e-6 relative
    np.testing.assert_allclose(Jv, fd, rtol=0, atol=1e-5 * np.abs(fd).max())
    # without the conductance change the operator is not the Jacobian (the term is not small)
    op = R._NewtonOperator(mg, el, K, r, rho, u, dx, dy, dtinv, L0.mask, (p0, h, 0.0 * A, dln), par=not serial)
    op(v, Jv)
    assert np.abs(Jv - fd).max() > 1e-2 * np.abs(fd).max()


def _coarse_case(rng, nx, ny, el, K, r, u, dtinv, rho, par=False, single=False):
    """EIN fine level + Newton operator of a random film with the boundary and a block fixed
    (nx > 70).  Double-precision products by default: the tests of the preconditioner solve
    to 1e-9."""
    from pistontribo_ros.core import reynolds as R
    b = r + 2
    dx, dy = el.dx_m, el.dy_m
    # conductances of a ~1 um film of 0.01 Pa s: the far-field deflection term weighs as much
    # as the Poiseuille one (as in the skirt films where the coarse space pays)
    Axf = rng.uniform(0.5, 2.0, (ny, nx - 1)) * 1e-16
    Ayf = rng.uniform(0.5, 2.0, (ny - 1, nx)) * 1e-16
    drho = rng.uniform(0.0, 1e-7, (ny, nx))
    h = rng.uniform(1e-6, 2e-6, (ny, nx))
    mg = R._Multigrid(ny, nx, b)
    L0 = mg.fine
    R._assemble(Axf, Ayf, rho, drho, h, h, K, r, u, dx, dy, dtinv, b, L0.B0u, L0.ymu, L0.ypu, np.zeros((ny, nx)))
    fixed = np.zeros((ny, nx), dtype=bool)
    fixed[:, 0] = fixed[:, -1] = fixed[0, :] = fixed[-1, :] = True
    fixed[2:4, 70:] = True  # a cavitated zone
    R._masked_copy(fixed, b, L0.B0u, L0.ymu, L0.ypu, L0.B0, L0.ym, L0.yp, L0.mask)
    mg.setup()
    p = 1e6 * np.outer(np.sin(np.linspace(0.0, np.pi, ny)), np.sin(np.linspace(0.0, np.pi, nx)))
    A = rng.uniform(0.5, 2.0, (ny, nx)) * 1e-16  # node conductances of the same film
    op = R._NewtonOperator(mg, el, K, r, rho, u, dx, dy, dtinv, L0.mask, (p, h, A, drho / rho), par=par,
                           single=single)
    return mg, op, fixed


def test_coarse_nodes_are_uniform_up_to_the_last_interval():
    # the far-field tables of the coarse operator are those of uniform hats (_coarse_spacing)
    from pistontribo_ros.core import reynolds as R
    for n, s, lo, want in ((180, 2, 1, 2), (1800, 60, 8, 58), (900, 47, 8, 47), (450, 19, 8, 16), (97, 2, 8, 8),
                           (23, 1, 1, 1)):
        got = R._coarse_spacing(n, s, lo)
        assert got == want, (n, s, got)
        nodes = R._coarse_nodes(n, got)
        d = np.diff(nodes)
        assert nodes[0] == 0 and nodes[-1] == n - 1 and np.all(d[:-1] == got) and 1 <= d[-1] <= got
    # 1800x180 (the bench's paper mesh): 2 lines apart, the last interval the edge line alone
    assert np.diff(R._coarse_nodes(180, R._coarse_spacing(180, 2)))[-1] == 1


@pytest.mark.parametrize("nx, ny, lines, shape", [(97, 7, None, (7, 13)), (127, 12, 5, (7, 15))])
def test_coarse_elastic_space_is_the_galerkin_operator_of_the_newton_system(monkeypatch, nx, ny, lines, shape):
    # The coarse system of the two-level GMRES preconditioner, against R J P built column by
    # column (P: bilinear hats on the free nodes, R = P^T).  Its EIN part comes from probing
    # coloured hats: exact everywhere.  Its far-field part R dF/dh (K - K_near) P comes from a
    # table of the kernel between two hats: exact (to rounding) for hats whose support lies on
    # free interior nodes at constant density, approximate at the edges and the fixed zone.
    # Second grid: every second line (_COARSE_LINES = 5 for 12 lines), where nodes spread by
    # rounding a linspace (0, 3, 6, 8, 11) made the hats beside the short interval miss the
    # table (the 1800x180 bench's thrust line); uniform ones (0, 2, ..., 10, 11) keep it exact.
    from pistontribo_ros.core import reynolds as R
    from pistontribo_ros.core.elastic import deflection_direct
    if lines is not None:
        monkeypatch.setattr(R, "_COARSE_LINES", lines)
    dx, dy, Ep = 2e-5, 4e-4, 1e11
    r, u, dtinv = 2, -3.0, 1e3
    el = ElasticInfluence(nx, ny, dx, dy, Ep, workers=1)
    K = el.near_field(r)
    rho = np.full((ny, nx), 850.0)
    for elastic in ("none", "far"):
        mg, op, fixed = _coarse_case(np.random.default_rng(5), nx, ny, el, K, r, u, dtinv, rho)
        if elastic == "none":  # no deflection: the coarse system is R J_EIN P alone
            op.elastic = ElasticInfluence.zero(nx, ny, dx, dy)
            op.K = np.zeros_like(K)  # (the fine level keeps its EIN band: probing must reproduce it)
        cf = R._CoarseElastic(mg, op, factor=False)
        nyc, nxc = cf.nyc, cf.nxc
        # (97 x 7: every line; x-hats 8 fine nodes apart, b + 4; 127 x 12: 2 lines and 9 nodes apart)
        assert (nyc, nxc) == shape
        free = op.mask.ravel() > 0
        P = np.kron(cf.hy.matrix(), cf.hx.matrix()) * free[:, None]
        zero = np.zeros((ny, nx))
        out = np.empty((ny, nx))
        JP = np.empty((nx * ny, nyc * nxc))
        JP_ein = np.empty((nx * ny, nyc * nxc))
        for c in range(nyc * nxc):
            v = P[:, c].reshape(ny, nx)
            mg.residual(mg.fine, zero, v, out)
            col = -out
            JP_ein[:, c] = col.ravel()
            if elastic == "far":
                w = deflection_direct(v.T, dx, dy, Ep).T
                near = np.zeros((ny, nx))
                R._line_conv(v, op.K, r, near)
                dh = np.zeros((ny, nx))
                R._apply_dh(w - near, rho, u, dx, dtinv, op.mask, dh)
                col = col + dh
            JP[:, c] = col.ravel()
        ref = P.T @ JP
        dead = ~(P.T @ np.ones(nx * ny) > 0)
        ref[dead, :] = 0.0
        ref[:, dead] = 0.0
        ref[dead, dead] = 1.0
        live = np.ix_(~dead, ~dead)
        if elastic == "none":
            np.testing.assert_allclose(cf.Jc, ref, rtol=0, atol=1e-12 * np.abs(ref[live]).max())
            # the hats follow the fine mask (rewritten in place); the fraction that moved since the
            # build decides a rebuild of the coarse LU
            assert cf.moved() == 0.0
            mg.fine.mask[3, 10:20] = 0.0  # ten free nodes cavitate
            assert cf.moved() == pytest.approx(10 / (nx * ny))
            continue
        # hats on free interior nodes (rows: also the upwind stencil inside the grid)
        ja, ia = np.divmod(np.arange(nyc * nxc), nxc)
        xc = np.argmax(cf.hx.matrix(), axis=0)  # the coarse nodes' fine x index
        yc = np.argmax(cf.hy.matrix(), axis=0)
        sy = yc[1] - yc[0]  # (the support of a whole hat: the table's; the last one may be clipped)
        inner = np.array([1 <= i <= nxc - 3 and 1 <= j <= nyc - 2
                          and not fixed[yc[j] - sy + 1:yc[j] + sy, xc[i - 1]:xc[i + 1] + 1].any()
                          for j, i in zip(ja, ia)])
        assert inner.sum() >= 30
        sub = np.ix_(inner, inner)
        far = P.T @ (JP - JP_ein)
        # the far field is a third of this coarse operator (on the hats with free nodes)
        assert np.linalg.norm(far[live]) >= 0.25 * np.linalg.norm(ref[live])
        # exact on the interior hats (measured 7.5e-15 of the far part's largest entry)
        np.testing.assert_allclose(cf.Jc[sub], ref[sub], rtol=0, atol=1e-12 * np.abs(far[sub]).max())
        # edge hats and the fixed zone: the table ignores clipped hats, the first-order upwind
        # end stencil and the free fraction's shape (measured 26 % of the far part here, on a
        # grid where most hats touch an edge; 12 % at 450x45)
        assert np.linalg.norm((cf.Jc - ref)[live]) <= 0.35 * np.linalg.norm(far[live])


def _error_test_case(seed=8):
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(seed)
    nx, ny, dx, dy, Ep = 97, 7, 2e-5, 4e-4, 1e11
    el = ElasticInfluence(nx, ny, dx, dy, Ep, workers=1)
    mg, op, fixed = _coarse_case(rng, nx, ny, el, el.near_field(2), 2, -3.0, 0.0, np.full((ny, nx), 850.0))
    # a smooth step under a rough right-hand side 30x its size (as after an active-set change)
    X, Y = np.meshgrid(np.linspace(0.0, np.pi, nx), np.linspace(0.0, np.pi, ny))
    bs = np.empty((ny, nx))
    op(np.sin(X) * np.sin(Y) * ~fixed, bs)
    br = rng.standard_normal((ny, nx)) * ~fixed
    rhs = bs + br * (30.0 * np.linalg.norm(bs) / np.linalg.norm(br))
    return R, mg, op, R._CoarseElastic(mg, op), rhs


def test_two_level_gmres_error_test_takes_the_true_residual_of_the_step(monkeypatch):
    # _fgmres_error_ok takes the coarse solution of the residual b - J x_k as the combination,
    # by the Givens rotations, of the coarse solutions of its Arnoldi vectors (those of the
    # preconditioner's own steps, and of the newest vector, which the next iteration's
    # preconditioner takes over); its prolongation against the step decides whether GMRES goes on
    R, mg, op, cf, rhs = _error_test_case()
    seen, solves = [], []
    norm, solve = cf.coarse_error_norm, cf.coarse_solve

    def spy(y):
        seen.append(np.array(y, dtype=float))
        return norm(y)

    def count(v):
        solves.append(1)
        return solve(v)

    monkeypatch.setattr(cf, "coarse_error_norm", spy)
    monkeypatch.setattr(cf, "coarse_solve", count)
    x = np.empty_like(rhs)
    k, ratio = R._fgmres(mg, rhs, x, op, 3e-2, 20, None, cf)
    assert seen and ratio <= 3e-2
    Jx = np.empty_like(rhs)
    op(x, Jx)
    true = rhs - Jx  # (the returned x is the one of the last test)
    yt = R.lu_solve(cf.lu, cf.restrict(true).ravel().astype(cf.lu[0].dtype)).astype(float)
    # (the coarse solutions are single precision: measured 3e-7 of the largest entry)
    np.testing.assert_allclose(seen[-1], yt, rtol=0, atol=1e-4 * np.abs(yt).max())
    # and the estimate is the prolongation of that coarse solution, against the step
    e = np.empty_like(rhs)
    cf.prolong(yt, e)
    assert norm(yt) == pytest.approx(np.linalg.norm(e), rel=1e-12)
    assert np.linalg.norm(e) <= 3e-2 * np.linalg.norm(x)
    assert len(solves) == k + len(seen)  # (one per iteration and one per error test)


def test_two_level_gmres_goes_on_while_the_coarse_error_is_large(monkeypatch):
    # an error test that fails (the coarse error estimate 1e3 x larger here) keeps GMRES going
    # past the residual test, to a smaller error; without one, it stops at the residual test
    R, mg, op, cf, rhs = _error_test_case(9)
    xt = np.empty_like(rhs)
    R._fgmres(mg, rhs, xt, op, 1e-12, 80, None, cf)
    err = {}
    norm = cf.coarse_error_norm
    solve = cf.coarse_solve
    for name, scale in (("none", 0.0), ("strict", 1e3)):  # (0: the test always holds)
        monkeypatch.setattr(cf, "coarse_error_norm", lambda y: scale * norm(y))
        solves = []
        monkeypatch.setattr(cf, "coarse_solve", lambda v: (solves.append(1), solve(v))[1])
        x = np.empty_like(rhs)
        k, ratio = R._fgmres(mg, rhs, x, op, 3e-2, 20, None, cf)
        err[name] = (k, ratio, np.linalg.norm(x - xt) / np.linalg.norm(xt), len(solves))
    assert err["strict"][0] > err["none"][0]
    # one coarse solve per iteration (the preconditioner's) and per error test (that of the
    # newest Arnoldi vector), but for the failed tests', which the next iteration took over:
    # k + 1, or k at the iteration cap (no test there)
    assert err["none"][3] == err["none"][0] + 1
    assert err["strict"][3] == err["strict"][0] + (err["strict"][0] < 20)
    # it stopped where the (scaled) test held, on the true residual of its step
    Jx = np.empty_like(rhs)
    op(x, Jx)
    y = R.lu_solve(cf.lu, cf.restrict(rhs - Jx).ravel().astype(cf.lu[0].dtype))
    assert err["strict"][0] == 20 or 1e3 * norm(y) <= 3e-2 * np.linalg.norm(x) * (1 + 1e-4)
    assert err["strict"][2] < 0.1 * err["none"][2]


def test_two_level_gmres_solves_the_same_newton_system_in_fewer_iterations():
    # _fgmres with the coarse elastic correction in its preconditioner (one more Newton-operator
    # product per iteration) must return the same step as with the V-cycle alone, to the
    # tolerance, in fewer iterations where the far field matters (26 -> 22 here, where it is a
    # third of the coarse operator; 18 -> 11 GMRES iterations over the conformal solve below)
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(8)
    nx, ny, dx, dy, Ep = 97, 7, 2e-5, 4e-4, 1e11
    r, u, dtinv = 2, -3.0, 0.0
    el = ElasticInfluence(nx, ny, dx, dy, Ep, workers=1)
    mg, op, fixed = _coarse_case(rng, nx, ny, el, el.near_field(r), r, u, dtinv, np.full((ny, nx), 850.0))
    rhs = rng.standard_normal((ny, nx)) * (~fixed)
    x0, x1 = np.empty((ny, nx)), np.empty((ny, nx))
    n0, ratio0 = R._fgmres(mg, rhs, x0, op, 1e-9, 80)
    n1, ratio1 = R._fgmres(mg, rhs, x1, op, 1e-9, 80, None, R._CoarseElastic(mg, op))
    assert ratio0 <= 1e-9 and ratio1 <= 1e-9
    Jx = np.empty((ny, nx))
    op(x1, Jx)
    assert np.linalg.norm(Jx - rhs) <= 1e-8 * np.linalg.norm(rhs)
    np.testing.assert_allclose(x1, x0, rtol=0, atol=1e-6 * np.abs(x0).max())
    assert n1 < n0
    # switched on after 3 iterations of the V-cycle alone (flexible GMRES: the preconditioner may
    # change between iterations): the same step, built once, in fewer iterations than without
    made = []

    def make():
        made.append(R._CoarseElastic(mg, op))
        return made[-1]

    x2 = np.empty((ny, nx))
    n2, ratio2 = R._fgmres(mg, rhs, x2, op, 1e-9, 80, None, None, make, 3)
    assert len(made) == 1 and ratio2 <= 1e-9
    np.testing.assert_allclose(x2, x0, rtol=0, atol=1e-6 * np.abs(x0).max())
    assert n1 <= n2 < n0
    made.clear()
    R._fgmres(mg, rhs, x2, op, 1e-9, 80, None, None, make, n0 + 1)  # converged before: never built
    assert not made
    # the solver's single-precision products (float32 transforms of the far field): GMRES to
    # 1e-5 (below the solver's 3e-2) gives the same step to the tolerance, its true residual
    # within 1e-5 of |rhs| plus the products' round-off
    op.single = True
    x3 = np.empty((ny, nx))
    n3, ratio3 = R._fgmres(mg, rhs, x3, op, 1e-5, 80, None, R._CoarseElastic(mg, op))
    assert ratio3 <= 1e-5
    op.single = False
    op(x3, Jx)
    assert np.linalg.norm(Jx - rhs) <= 2e-5 * np.linalg.norm(rhs)
    np.testing.assert_allclose(x3, x0, rtol=0, atol=1e-4 * np.abs(x0).max())


def test_gmres_forcing_loosens_once_only_the_pressure_change_is_outstanding(monkeypatch, conformal_skirt):
    """Elastic Newton steps solve GMRES to 3e-2 (_GM_RTOL) until the residual test holds; after
    that, to 0.1 tol / (the next step predicted from the last two pressure changes), at most
    _GM_LATE_RTOL: the step's error stays below tol / 10 (solves without floating regions).
    The solution is the one of the fixed forcing, to the tolerance."""
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    calls = []
    real = R._fgmres

    def spy(mg, b, x, apply_J, rtol, *a, **k):
        calls.append(rtol)
        return real(mg, b, x, apply_J, rtol, *a, **k)

    monkeypatch.setattr(R, "_fgmres", spy)
    tol = 1e-5
    res = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, tol=tol)
    assert res.success
    hist = res.history  # (residual, pressure change before the step, load error, GMRES so far)
    assert len(calls) == res.nit
    expect = []
    for k in range(res.nit):
        rn, pc = hist[k][0], hist[k][1]
        prev = hist[k - 1][1] if k > 0 else math.inf
        late = rn <= tol and math.isfinite(pc)
        size = pc * (pc / prev) ** 2 if (math.isfinite(prev) and pc < prev) else pc  # (the predicted next step)
        expect.append(min(R._GM_LATE_RTOL, max(R._GM_RTOL, 0.1 * tol / size)) if late else R._GM_RTOL)
    assert calls == pytest.approx(expect, rel=1e-12)
    assert any(c > R._GM_RTOL for c in calls)  # (the case has such a step)
    monkeypatch.setattr(R, "_GM_LATE_RTOL", R._GM_RTOL)  # the fixed forcing
    fixed = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, tol=tol)
    assert fixed.success
    assert np.max(np.abs(res.p_Pa - fixed.p_Pa)) <= 5 * tol * float(fixed.p_Pa.max())


def test_coarse_lu_is_single_precision_unless_that_loses_the_solution():
    # the two-level preconditioner's dense LU: float32 when a test solve holds to
    # _COARSE_LU32_TOL (half the bytes per GMRES iteration), float64 for an ill-conditioned system
    from scipy.linalg import lu_solve
    from pistontribo_ros.core import reynolds as R
    rng = np.random.default_rng(3)
    n = 200
    A = rng.standard_normal((n, n)) + 30.0 * np.eye(n)
    lu = R._factor_coarse(A.copy())
    assert lu[0].dtype == np.float32
    b = rng.standard_normal(n)
    x = lu_solve(lu, b.astype(np.float32), check_finite=False)
    assert np.linalg.norm(A @ x - b) <= 1e-5 * np.linalg.norm(b)
    H = 1.0 / (np.arange(12)[:, None] + np.arange(12)[None, :] + 1.0)  # Hilbert: cond 1.7e16
    lu = R._factor_coarse(H.copy())
    assert lu[0].dtype == np.float64


def test_coarse_elastic_lu_runs_at_the_process_blas_thread_count(monkeypatch, conformal_skirt):
    """The two-level solve's dense LU keeps the BLAS threads the process had (the rest of the
    solve runs at one, see reynolds._one_blas_thread)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    seen = []

    def lu(*a, **k):
        seen.append(set(_blas_threads().values()))
        return lu_factor(*a, **k)

    lu_factor = R.lu_factor
    monkeypatch.setattr(R, "lu_factor", lu)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        rr = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert rr.success and rr.coarse_elastic_used
    assert seen and all(t == {2} for t in seen)


def test_coarse_elastic_correction_same_solution_fewer_gmres_iterations(monkeypatch, conformal_skirt):
    # the soft conformal skirt-like film of the adaptive-EIN test, warm-started next step:
    # forced on, off and adaptive, the solution is the same (each converged to tol 1e-5); with
    # the coarse space the GMRES solves take fewer iterations (measured 9 against 20; the
    # adaptive switch in the first solve, 12).  (The case's GMRES solves without the coarse
    # space take 5 iterations each since the late forcing predicts the next step, so the
    # adaptive switch is tested after 4 iterations instead of the default 6.)
    from pistontribo_ros.core import reynolds as R
    monkeypatch.setattr(R, "_COARSE_AFTER", 4)
    h2, dx, dy, u, lub, el, base = conformal_skirt
    runs = {ce: solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=ce)
            for ce in (False, True, None)}
    assert all(rr.success for rr in runs.values())
    off = runs[False]
    for rr in (runs[True], runs[None]):
        assert np.max(np.abs(rr.p_Pa - off.p_Pa)) <= 5e-5 * float(off.p_Pa.max())
        assert rr.load_N == pytest.approx(off.load_N, rel=1e-5)
    assert runs[True].nit_linear <= 0.75 * off.nit_linear
    assert runs[None].nit_linear < off.nit_linear
    # the result says whether the two-level preconditioner ran (adaptive: switched on inside the
    # GMRES solve that reached 6 iterations), and hints it to the next warm-started solve, which
    # then takes it from its first Newton system (measured 10 GMRES iterations against 22)
    assert not off.coarse_elastic_used and off.next_coarse_elastic is None
    assert runs[None].coarse_elastic_used and runs[None].next_coarse_elastic is True
    hinted = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa,
                            coarse_elastic=runs[None].next_coarse_elastic)
    assert hinted.success and hinted.nit_linear < runs[None].nit_linear
    with pytest.raises(SolverInputError, match="coarse_elastic"):
        solve_reynolds(h2, dx, dy, u, lub, elastic=el, coarse_elastic="yes")


def test_two_level_preconditioner_smooths_the_fine_level_without_a_v_cycle(monkeypatch, conformal_skirt):
    # The two-level preconditioner's fine part is a symmetric pair of zebra x-line sweeps, not a
    # V-cycle (the error the line solves leave is smooth along x and y, which the coarse hats
    # carry): a solve with it runs no V-cycle, and takes no more GMRES iterations than with the
    # V-cycle in its place, to the same solution (at 1800x180 the bench's warm solves took 17 and
    # 22 GMRES iterations against 25 and 20, in 1.6 s against 2.2 s)
    from scipy.linalg import lu_solve
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    cycles = []
    vcycle = R._Multigrid.vcycle

    def spy(self, level, rhs, e):
        cycles.append(level)
        return vcycle(self, level, rhs, e)

    monkeypatch.setattr(R._Multigrid, "vcycle", spy)
    sweeps = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert sweeps.success and sweeps.coarse_elastic_used and sweeps.nit_linear > 0
    assert not cycles

    def with_vcycle(self, v, z, y=None):  # z = P Jc^-1 R v + V(v - J P Jc^-1 R v)
        if y is None:
            y = lu_solve(self.lu, self.restrict(v).ravel(), check_finite=False)
        self.prolong(y, z)
        self.op(z, self.t)
        np.subtract(v, self.t, out=self.t)
        self.e[...] = 0.0
        self.mg.vcycle(0, self.t, self.e)
        z += self.e
        return y

    monkeypatch.setattr(R._CoarseElastic, "precondition", with_vcycle)
    vc = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert vc.success and cycles
    assert sweeps.nit_linear <= vc.nit_linear
    np.testing.assert_allclose(sweeps.p_Pa, vc.p_Pa, rtol=0, atol=5e-5 * float(vc.p_Pa.max()))


def test_two_level_preconditioner_product_takes_a_coarser_deflection(monkeypatch, conformal_skirt):
    # The preconditioner's product J P y deflects its hats (sx nodes apart) on a grid
    # sx // _COARSE_DEFL_PER_HAT times coarser along x.  Only the preconditioner sees that: the
    # solve reaches the same solution (both to tol 1e-5) in about as many GMRES iterations as
    # with the exact product (10 and 9 here; at 1800x180, c = 7: 17 and 22 against 17 and 17)
    from pistontribo_ros.core import reynolds as R
    h2, dx, dy, u, lub, el, base = conformal_skirt
    seen = []
    coarse_t = type(el)._deflect_coarse_t

    def spy(self, p_t, out_t, c):
        seen.append(c)
        return coarse_t(self, p_t, out_t, c)

    monkeypatch.setattr(type(el), "_deflect_coarse_t", spy)
    monkeypatch.setattr(R, "_COARSE_DEFL_PER_HAT", 10 ** 6)  # the exact product
    exact = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert exact.success and exact.coarse_elastic_used and not seen
    monkeypatch.setattr(R, "_COARSE_DEFL_PER_HAT", 2)  # hats 8 nodes apart here: c = 4
    approx = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=True)
    assert approx.success and seen and set(seen) == {4}
    assert approx.nit_linear <= exact.nit_linear + 2
    np.testing.assert_allclose(approx.p_Pa, exact.p_Pa, rtol=0, atol=5e-5 * float(exact.p_Pa.max()))


def test_coarse_elastic_cache_carries_the_factor_to_the_next_solve(monkeypatch, conformal_skirt):
    # A CoarseElasticCache passed to a series of warm-started solves: the first (adaptive, as
    # the cache starts) hints two-level for the next and leaves its factorised coarse system in
    # the cache; the next takes it instead of building its own - the same solution as with its
    # own (both to tol 1e-5, 40 nm apart in eccentricity) in as many GMRES iterations
    # (measured 14 with either, in 4 Newton iterations).  Not taken on another influence, at
    # another entraining velocity, 1/dt or EIN radius, or once the free set has moved: then the
    # solve builds its own (and converges as well).
    from pistontribo_ros.core import reynolds as R
    from pistontribo_ros.core.reynolds import CoarseElasticCache, _CoarseFactor
    monkeypatch.setattr(R, "_COARSE_AFTER", 4)  # (the adaptive first solve switches on: see the test above)
    h2, dx, dy, u, lub, el, base = conformal_skirt
    cache = CoarseElasticCache()
    first = solve_reynolds(h2, dx, dy, u, lub, elastic=el, p_init_Pa=base.p_Pa, coarse_elastic=cache)
    assert first.success and first.coarse_elastic_used and not first.coarse_elastic_reused
    assert cache.hint is True and cache.has_factor and cache.nbytes > 0
    fac = cache._factor
    ny = h2.shape[1]
    y = np.arange(ny) - 0.5 * (ny - 1)
    h3 = h2 - 40e-9 * np.cos(math.pi * y / (ny - 1))[None, :]  # the opposite perturbation
    own = solve_reynolds(h3, dx, dy, u, lub, elastic=el, p_init_Pa=first.p_Pa, coarse_elastic=True)
    reused = solve_reynolds(h3, dx, dy, u, lub, elastic=el, p_init_Pa=first.p_Pa, coarse_elastic=cache)
    assert own.success and reused.success
    assert reused.coarse_elastic_reused and not own.coarse_elastic_reused
    assert np.max(np.abs(reused.p_Pa - own.p_Pa)) <= 5e-5 * float(own.p_Pa.max())
    assert reused.nit_linear <= own.nit_linear + 2
    assert cache._factor.lu is fac.lu  # no rebuild was needed: the same factor goes on

    def with_factor(factor, **kw):
        c = CoarseElasticCache()
        c.hint, c._factor = True, factor
        kw.setdefault("elastic", el)
        rr = solve_reynolds(h3, dx, dy, kw.pop("u_m_s", u), lub, p_init_Pa=first.p_Pa, coarse_elastic=c, **kw)
        assert rr.success and rr.coarse_elastic_used
        return rr, c

    for kw in (dict(u_m_s=1.1 * u), dict(elastic=ElasticInfluence(*h3.shape, dx, dy, 8.08e10)),
               dict(h_prev_m=h2, dt_s=1e-4), dict(ein_radius=1)):
        rr, c = with_factor(fac, **kw)
        assert not rr.coarse_elastic_reused and c._factor is not fac, kw
    # within 5 % of the velocity it is taken
    rr, c = with_factor(fac, u_m_s=1.03 * u)
    assert rr.coarse_elastic_reused
    # the free set it was built on with 2 % of the nodes flipped: not taken
    moved = _CoarseFactor.__new__(_CoarseFactor)
    for name in _CoarseFactor.__slots__:
        setattr(moved, name, getattr(fac, name))
    moved.free0 = fac.free0.copy()
    flat = moved.free0.reshape(-1)
    k = int(0.02 * flat.size) + 1
    flat[:k] = 1.0 - flat[:k]
    rr, c = with_factor(moved)
    assert not rr.coarse_elastic_reused
    # an interrupted solve leaves the cache as it was; clear() empties it
    c = CoarseElasticCache()
    c.hint, c._factor = True, fac
    rr = solve_reynolds(h3, dx, dy, u, lub, elastic=el, p_init_Pa=first.p_Pa, coarse_elastic=c,
                        callback=lambda *a: True)
    assert rr.interrupted and c._factor is fac and c.hint is True
    c.clear()
    assert c.hint is None and not c.has_factor and c.nbytes == 0
