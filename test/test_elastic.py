"""Elastic influence: closed forms of uniform pressure on rectangles (Love / Johnson, the seed's
eq. 18) and the FFT linear convolution against direct summation."""
import math

import numpy as np
import pytest

from pistontribo_ros.core import reference_solutions as ref
from pistontribo_ros.core.elastic import ElasticInfluence, deflection_direct, patch_kernel
from pistontribo_ros.core.errors import SolverInputError

E = 8.08e10


@pytest.mark.parametrize("shape", [(7, 5), (16, 9), (33, 4), (1, 6), (12, 1)])
def test_fft_equals_direct_summation(shape):
    rng = np.random.default_rng(1)
    nx, ny = shape
    dx, dy = 18e-6, 0.83e-3
    p = rng.random(shape) * 1e7
    el = ElasticInfluence(nx, ny, dx, dy, E)
    w_fft = el.deflection(p)
    w_dir = deflection_direct(p, dx, dy, E)
    # both use the same kernel; only FFT round-off (~1e-15 relative) separates them
    assert np.max(np.abs(w_fft - w_dir)) <= 1e-10 * np.max(np.abs(w_dir))


@pytest.mark.parametrize("shape", [(7, 5), (33, 4), (12, 1), (240, 24)])
def test_single_precision_product_matches_double(shape):
    # the Reynolds solver's Newton-operator products take the complex64 transforms: float32
    # round-off (6e-8) through four transforms of a few hundred points, bound 2e-6 of max |w|;
    # the pressure field has a sign change so that the result is not one smooth bump
    rng = np.random.default_rng(4)
    nx, ny = shape
    el = ElasticInfluence(nx, ny, 18e-6, 0.83e-3, E)
    p_t = (rng.random((ny, nx)) - 0.3) * 1e7
    w64, w32 = np.empty((ny, nx)), np.empty((ny, nx))
    el._deflect_t(p_t, w64)
    el._deflect_t(p_t, w32, single=True)
    assert w32.dtype == np.float64
    err = np.max(np.abs(w32 - w64)) / np.max(np.abs(w64))
    assert 0.0 < err <= 2e-6  # (0 < : the single path does run in single precision)


@pytest.mark.parametrize("shape", [(7, 5), (33, 4), (12, 1), (1, 6), (240, 24)])
def test_ducc0_and_scipy_transforms_give_the_same_deflection(monkeypatch, shape):
    # ducc0's transforms into kept buffers (when installed) and scipy.fft's (the fallback) are two
    # evaluations of the same convolution: double precision agrees to FFT round-off (bound 1e-13
    # of max |w|, ~50 ulp through four transforms), single to float32 round-off (2e-6), each
    # call twice (the kept buffers carry nothing over)
    pytest.importorskip("ducc0")
    from pistontribo_ros.core import elastic as elastic_mod
    rng = np.random.default_rng(7)
    nx, ny = shape
    el = ElasticInfluence(nx, ny, 18e-6, 0.83e-3, E)
    fields = [(rng.random((ny, nx)) - 0.3) * 1e7 for _ in range(2)]
    got = {}
    for backend in ("ducc0", "scipy"):
        if backend == "scipy":
            monkeypatch.setattr(elastic_mod, "_ducc_fft", None)
        else:
            assert elastic_mod._ducc_fft is not None
        for single in (False, True):
            for k, p_t in enumerate(fields):
                w = np.empty((ny, nx))
                el._deflect_t(p_t, w, single=single)
                got[backend, single, k] = w
    for single, bound in ((False, 1e-13), (True, 2e-6)):
        for k in range(2):
            a, b = got["ducc0", single, k], got["scipy", single, k]
            assert np.max(np.abs(a - b)) <= bound * np.max(np.abs(b))


def test_coarse_x_deflection_is_second_order_where_smooth_and_bounded_at_an_edge():
    # _deflect_coarse_t (the two-level preconditioner's product in the Reynolds solver): forces
    # lumped by linear weights onto every c-th node, deflected on that grid, interpolated back.
    # Both steps are trapezoid-like: O((c dx)^2 w'') where p is smooth, so doubling c quadruples
    # the error (measured 1.0e-4, 4.3e-4, 1.7e-3 of max |w| at c = 4, 8, 16).  At a pressure
    # edge the lumping moves the edge's force by up to c dx / 2: first order there (3.0e-3,
    # 6.0e-3, 9.1e-3).  c = 1 is the single-precision deflection itself.
    nx, ny, dx, dy = 601, 40, 28e-6, 0.77e-3
    el = ElasticInfluence(nx, ny, dx, dy, E)
    x = np.arange(nx)[None, :] / (nx - 1)
    y = np.arange(ny)[:, None] / (ny - 1)
    smooth = 1e7 * np.sin(np.pi * x) ** 2 * np.sin(np.pi * y) ** 2
    edge = smooth * (x < 0.6)

    def err(p, c):
        w, wc = np.empty((ny, nx)), np.empty((ny, nx))
        el._deflect_t(p, w)
        el._deflect_coarse_t(p, wc, c)
        return np.abs(wc - w).max() / np.abs(w).max()

    e = {c: err(smooth, c) for c in (4, 8, 16)}
    assert 3.0 <= e[8] / e[4] <= 5.0 and 3.0 <= e[16] / e[8] <= 5.0
    assert e[8] <= 1e-3
    for c in (4, 8, 16):
        assert err(edge, c) <= 1e-3 * c
    w32, w1 = np.empty((ny, nx)), np.empty((ny, nx))
    el._deflect_t(edge, w32, single=True)
    el._deflect_coarse_t(edge, w1, 1)
    np.testing.assert_array_equal(w1, w32)
    # a node count that is no multiple of c (the last coarse node lies beyond the grid)
    el2 = ElasticInfluence(598, ny, dx, dy, E)
    w, wc = np.empty((ny, 598)), np.empty((ny, 598))
    el2._deflect_t(smooth[:, :598], w)
    el2._deflect_coarse_t(smooth[:, :598], wc, 7)
    assert np.abs(wc - w).max() <= 1e-3 * np.abs(w).max()


def test_uniform_rectangle_centre_deflection_closed_form():
    # a block of 2m+1 x 2n+1 patches is exactly a 2a x 2b rectangle: superposition is exact
    m, n, dx, dy = 6, 4, 1e-4, 3e-4
    nx, ny = 2 * m + 1 + 6, 2 * n + 1 + 6
    p = np.zeros((nx, ny))
    p[3:3 + 2 * m + 1, 3:3 + 2 * n + 1] = 2e6
    w = ElasticInfluence(nx, ny, dx, dy, E).deflection(p)
    a, b = (2 * m + 1) * dx / 2, (2 * n + 1) * dy / 2
    wc = ref.rectangle_centre_deflection(2e6, a, b, E)
    assert w[3 + m, 3 + n] == pytest.approx(wc, rel=1e-12)


def test_patch_corner_and_seed_dstar():
    dx, dy = 2e-4, 5e-4
    # corner of one dx x dy patch
    k = patch_kernel(dx / 2, dy / 2, dx, dy, E)
    assert k == pytest.approx(ref.rectangle_corner_deflection(1.0, dx, dy, E), rel=1e-13)
    # the seed's D* (a: y half-width, b: x half-width) off the edge lines
    for x, y in [(0.3e-4, 0.7e-4), (7e-4, -9e-4), (3e-3, 1e-3)]:
        ds = ref.seed_dstar(x, y, dy / 2, dx / 2)
        assert patch_kernel(x, y, dx, dy, E) == pytest.approx(2 / (math.pi * E) * ds, rel=1e-10)


def test_far_field_is_point_load():
    dx, dy = 1e-4, 1e-4
    r = 0.05
    k = patch_kernel(r, 0.0, dx, dy, E)
    # Boussinesq: w = 2 P / (pi E' r) with P = dx dy; patch size correction O((dx/r)^2)
    assert k == pytest.approx(2 * dx * dy / (math.pi * E * r), rel=1e-5)


def test_near_field_and_rigid():
    el = ElasticInfluence(20, 5, 1e-5, 1e-4, E)
    nf = el.near_field(2)
    assert nf.shape == (5,) and nf[2] == nf.max() and nf[1] == pytest.approx(nf[3])
    z = ElasticInfluence.zero(20, 5, 1e-5, 1e-4)
    assert np.all(z.deflection(np.ones((20, 5))) == 0.0)


def test_bad_input_names_argument():
    el = ElasticInfluence(6, 4, 1e-5, 1e-4, E)
    with pytest.raises(SolverInputError, match="p_Pa"):
        el.deflection(np.ones((4, 6)))
    bad = np.ones((6, 4))
    bad[2, 2] = np.nan
    with pytest.raises(SolverInputError, match="p_Pa"):
        el.deflection(bad)
    with pytest.raises(SolverInputError, match="dx_m"):
        ElasticInfluence(6, 4, -1e-5, 1e-4, E)
    with pytest.raises(SolverInputError, match="reduced_modulus_Pa"):
        ElasticInfluence(6, 4, 1e-5, 1e-4, 0.0)
    with pytest.raises(SolverInputError, match="nx"):
        ElasticInfluence(0, 4, 1e-5, 1e-4, E)
