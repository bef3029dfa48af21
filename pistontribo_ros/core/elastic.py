"""Elastic deflection of a half-space under a field of uniform-pressure rectangular patches.

Model (Boussinesq; Johnson, *Contact Mechanics*, 1985, sec. 3.9; the seed paper's eq. 18)::

    w(x, y) = 2 / (pi E') * integral p(x1, y1) / sqrt((x - x1)^2 + (y - y1)^2) dx1 dy1

with the reduced modulus ``2/E' = (1-nu1^2)/E1 + (1-nu2^2)/E2``
(``config.ElasticParams.reduced_modulus_Pa``).  Pressure is taken uniform over the dx x dy
patch centred on each node, so ``w_ij = sum_kl K[i-k, j-l] p_kl`` with the closed form of
Love (1929) for the patch (the seed's D*, whose integrand exponent 3/2 is a misprint for 1/2)::

    K(x, y) = 2/(pi E') * [F(x+a, y+b) - F(x+a, y-b) - F(x-a, y+b) + F(x-a, y-b)],
    F(X, Y) = X asinh(Y/|X|) + Y asinh(X/|Y|),        a = dx/2, b = dy/2,

(an antiderivative of 1/r; ``X ln(Y + r)`` of the textbook form differs from ``X asinh(Y/|X|)``
by ``X ln|X|``, which cancels in the four-corner sum).  Positive w opens the gap (both bodies
are pushed apart by positive pressure).

:class:`ElasticInfluence` builds the kernel once for a grid and evaluates the deflection by a
zero-padded *linear* (not circular) convolution by FFT (the kernel's spectrum is kept;
``workers`` threads): ducc0's transforms when it is installed (a requirement), else
``scipy.fft``'s, the same numbers to round-off.  :func:`deflection_direct` is the O(N^2) direct summation used as
reference in tests and in the naive bench solver.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import scipy.fft as sfft
from numba import njit, prange

from .errors import SolverInputError

try:  # ducc0's transforms (pocketfft's successor, same author): into kept buffers, 1.5-2x faster here
    import ducc0.fft as _ducc_fft
except ImportError:  # (scipy.fft: the same deflection to round-off)
    _ducc_fft = None

__all__ = ["ElasticInfluence", "patch_kernel", "deflection_direct"]


def _F(X, Y):
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    ax = np.abs(X)
    ay = np.abs(Y)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(ax > 0, X * np.arcsinh(Y / np.where(ax > 0, ax, 1.0)), 0.0)
        t2 = np.where(ay > 0, Y * np.arcsinh(X / np.where(ay > 0, ay, 1.0)), 0.0)
    return t1 + t2


def patch_kernel(x_m, y_m, dx_m: float, dy_m: float, reduced_modulus_Pa: float):
    """Deflection (m per Pa) at (x, y) relative to the centre of a uniformly loaded dx x dy patch."""
    a = 0.5 * dx_m
    b = 0.5 * dy_m
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    d = _F(x + a, y + b) - _F(x + a, y - b) - _F(x - a, y + b) + _F(x - a, y - b)
    return 2.0 / (math.pi * reduced_modulus_Pa) * d


def _check_positive(name, v):
    if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v)) and v > 0):
        raise SolverInputError(f"{name}: must be a positive finite number, got {v!r}")


class ElasticInfluence:
    """Influence of node pressures on node deflections for an (nx, ny) grid (built once).

    ``deflection(p_Pa, out=None)`` returns w (m) by FFT convolution.  ``kernel`` holds
    K[m, n] for m in -(nx-1)..nx-1, n in -(ny-1)..ny-1 at index [m + nx - 1, n + ny - 1].
    ``near_field(radius)`` returns K[m, 0] for |m| <= radius (the along-x local influence
    used by the EIN Jacobian of the Reynolds solver).  ``zero()`` builds the rigid case.
    """

    def __init__(self, nx: int, ny: int, dx_m: float, dy_m: float, reduced_modulus_Pa: float,
                 *, workers: int = 2, _rigid: bool = False):
        for name, v in (("nx", nx), ("ny", ny)):
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise SolverInputError(f"{name}: must be a positive integer, got {v!r}")
        _check_positive("dx_m", dx_m)
        _check_positive("dy_m", dy_m)
        self.rigid = bool(_rigid)
        if not self.rigid:
            _check_positive("reduced_modulus_Pa", reduced_modulus_Pa)
        self.nx, self.ny = int(nx), int(ny)
        self.dx_m, self.dy_m = float(dx_m), float(dy_m)
        self.reduced_modulus_Pa = float(reduced_modulus_Pa) if not self.rigid else math.inf
        self.workers = int(workers)
        self._tls = threading.local()  # per-thread FFT buffer of _deflect_t
        mx = np.arange(-(self.nx - 1), self.nx) * self.dx_m
        my = np.arange(-(self.ny - 1), self.ny) * self.dy_m
        if self.rigid:
            self.kernel = np.zeros((2 * self.nx - 1, 2 * self.ny - 1))
            self._kfs_t = None
            return
        self.kernel = patch_kernel(mx[:, None], my[None, :], self.dx_m, self.dy_m, self.reduced_modulus_Pa)
        self._sx = sfft.next_fast_len(2 * self.nx - 1, real=True)
        self._sy = sfft.next_fast_len(2 * self.ny - 1, real=True)
        kp = np.zeros((self._sx, self._sy))
        K = self.kernel
        nx_, ny_ = self.nx, self.ny
        # wrap negative lags to the end of the padded array (linear convolution, no aliasing)
        kp[:nx_, :ny_] = K[nx_ - 1:, ny_ - 1:]
        if nx_ > 1:
            kp[-(nx_ - 1):, :ny_] = K[:nx_ - 1, ny_ - 1:]
        if ny_ > 1:
            kp[:nx_, -(ny_ - 1):] = K[nx_ - 1:, :ny_ - 1]
        if nx_ > 1 and ny_ > 1:
            kp[-(nx_ - 1):, -(ny_ - 1):] = K[:nx_ - 1, :ny_ - 1]
        # spectrum of the pressure in the solver's (y, x) layout: x (the long, contiguous axis) is
        # transformed first by a real FFT, y second (12 ms instead of 23 ms per deflection at 1800x180)
        # Both inverse transforms are unnormalised, their 1 / (sx sy) folded into the kept spectrum.
        # Kept as (sx // 2 + 1, sy), y contiguous: the y transforms run along rows, 1.5 against
        # 3.0 ms at 1800x180 (a deflection 7.6-8.1 against 9.9 ms, /tmp/s28/fftT.py).
        kf = np.ascontiguousarray(sfft.rfft2(np.ascontiguousarray(kp.T), workers=self.workers).T)
        kf *= 1.0 / (self._sx * self._sy)
        self._kfs_t = kf
        # The padded kernel is even in both lags (lag m sits at m and sx - m), so its spectrum
        # is real (imaginary part 2e-15 of the real one at 1800x180): the single-precision
        # product of _deflect_t multiplies by its real part alone.
        self._kfs32_t = kf.real.astype(np.float32)
        self._coarse_x = {}  # c -> the influence of the grid c times coarser along x

    @classmethod
    def zero(cls, nx: int, ny: int, dx_m: float, dy_m: float) -> "ElasticInfluence":
        """Rigid surfaces: zero influence (same code path in the solver)."""
        return cls(nx, ny, dx_m, dy_m, 1.0, _rigid=True)

    @classmethod
    def from_params(cls, nx, ny, dx_m, dy_m, elastic_params, **kw) -> "ElasticInfluence":
        if not elastic_params.enabled:
            return cls.zero(nx, ny, dx_m, dy_m)
        return cls(nx, ny, dx_m, dy_m, elastic_params.reduced_modulus_Pa, **kw)

    @property
    def shape(self):
        return (self.nx, self.ny)

    def near_field(self, radius: int):
        """K[m, 0] for m = -radius..radius (m per Pa), clipped to the grid."""
        r = max(0, min(int(radius), self.nx - 1))
        c = self.nx - 1
        return self.kernel[c - r:c + r + 1, self.ny - 1].copy()

    def window_sum(self, mx: int, my: int) -> float:
        """sum of K[m, n] over |m| <= mx, |n| <= my (m per Pa): the deflection at a node
        under unit pressure on a (2mx+1) x (2my+1) node block centred on it."""
        if self.rigid:
            return 0.0
        if getattr(self, "_csum", None) is None:
            c = np.zeros((2 * self.nx, 2 * self.ny))
            c[1:, 1:] = self.kernel.cumsum(0).cumsum(1)
            self._csum = c
        mx = max(0, min(int(mx), self.nx - 1))
        my = max(0, min(int(my), self.ny - 1))
        cx, cy = self.nx - 1, self.ny - 1
        c = self._csum
        i0, i1, j0, j1 = cx - mx, cx + mx + 1, cy - my, cy + my + 1
        return float(c[i1, j1] - c[i0, j1] - c[i1, j0] + c[i0, j0])

    def _check_p(self, p_Pa):
        p = np.asarray(p_Pa)
        if p.shape != (self.nx, self.ny):
            raise SolverInputError(f"p_Pa: expected shape {(self.nx, self.ny)}, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise SolverInputError("p_Pa: contains NaN or inf")
        return p

    def deflection(self, p_Pa, out=None):
        """Deflection w (m, + opens the gap) of the pressure field ``p_Pa`` (nx, ny)."""
        p = self._check_p(p_Pa)
        if out is None:
            out = np.empty((self.nx, self.ny))
        elif out.shape != (self.nx, self.ny):
            raise SolverInputError(f"out: expected shape {(self.nx, self.ny)}, got {out.shape}")
        return self._deflect(p, out)

    def _deflect(self, p, out):
        """Unchecked deflection: ``p`` and ``out`` are (nx, ny) arrays."""
        self._deflect_t(p.T, out.T)
        return out

    def _deflect_t(self, p_t, out_t, single=False):
        """Unchecked deflection in the solver's layout: ``p_t`` and ``out_t`` are (ny, nx).

        ``single``: the transforms in single precision (complex64), for the Newton operator's
        products of the Reynolds solver, which GMRES solves to a relative residual of a few
        per cent: 8.1 ms against 13.7 ms at 1800x180 on 2 threads, 4e-7 of max |w| off the
        double-precision deflection (the round-off of float32 through the four transforms).
        The film and the residual always take the double-precision deflection."""
        if self.rigid:
            out_t[...] = 0.0
            return out_t
        if _ducc_fft is not None:
            return self._deflect_ducc_t(p_t, out_t, single)
        # rows beyond ny of the padded pressure are zero: real transform along x on the ny
        # rows only, then along y over a buffer whose y entries beyond ny are zero; the inverse
        # keeps only ny of them.  The y padding is written into a kept buffer: scipy.fft's own
        # zero padding (n=) copied the half-spectrum and made the forward y transform cost
        # 10-13 ms instead of 3 ms at 1800x180 (whole deflection 24-28 -> 11-12 ms).
        wk = self.workers
        name, kf = ("buf32", self._kfs32_t) if single else ("buf", self._kfs_t)
        buf = getattr(self._tls, name, None)
        if buf is None:
            buf = np.zeros((self._sx // 2 + 1, self._sy), dtype=np.complex64 if single else complex)
            setattr(self._tls, name, buf)
        ny = self.ny
        buf[:, :ny] = sfft.rfft(p_t.astype(np.float32, copy=False) if single else p_t, n=self._sx, axis=1,
                                workers=wk).T
        buf[:, ny:] = 0.0
        q = sfft.fft(buf, axis=1, overwrite_x=True, workers=wk)
        q *= kf
        q = sfft.ifft(q, axis=1, overwrite_x=True, workers=wk, norm="forward")  # (unnormalised)
        w = sfft.irfft(q[:, :ny].T, n=self._sx, axis=1, workers=wk, norm="forward")
        out_t[...] = w[:, : self.nx]
        return out_t

    def _deflect_ducc_t(self, p_t, out_t, single):
        """_deflect_t by ducc0's transforms, each into a buffer kept per thread and precision: the
        padded pressure (zero beyond nx, only its first nx columns written), its x spectrum and
        the 2-D spectrum, both (sx // 2 + 1, sy) with y contiguous (the x spectrum's columns
        beyond ny zero, never written; the 2-D one transformed in place), and the padded
        deflection.  1800x180 on 2 threads: 5-7 ms against 10-11 ms (double), 3.4-4.5 ms against
        4.5-7.5 ms (single) by scipy.fft, which allocates each result (/tmp/s28/fftlib.py)."""
        name = "ducc32" if single else "ducc"
        bufs = getattr(self._tls, name, None)
        if bufs is None:
            rt, ct = (np.float32, np.complex64) if single else (float, complex)
            sxh = self._sx // 2 + 1
            bufs = (np.zeros((self.ny, self._sx), rt), np.zeros((sxh, self._sy), ct),
                    np.empty((sxh, self._sy), ct), np.empty((self.ny, self._sx), rt))
            setattr(self._tls, name, bufs)
        pad, spec_x, spec, w = bufs
        ny, nx, wk = self.ny, self.nx, self.workers
        # (the copies and the product by numba on the transforms' threads: 0.40 -> 0.31 ms and
        # 0.70 -> 0.57 / 0.39 -> 0.22 ms (double / single) at 1800x180 against numpy's one thread,
        # /tmp/s28/mul.py; the single product the same bits, the double one within an ulp of
        # numpy's, whose SIMD loop fuses its multiply-adds)
        # (one worker, the coarse grid of the preconditioner: numpy's own)
        kf = self._kfs32_t if single else self._kfs_t
        par = wk > 1
        if par:
            _copy_rows(pad[:, :nx], p_t)
        else:
            pad[:, :nx] = p_t
        _ducc_fft.r2c(pad, axes=(1,), out=spec_x[:, :ny].T, nthreads=wk)
        _ducc_fft.c2c(spec_x, axes=(1,), forward=True, out=spec, nthreads=wk)
        if par:
            _scale_rows(spec, kf)
        else:
            spec *= kf
        _ducc_fft.c2c(spec, axes=(1,), forward=False, out=spec, nthreads=wk)
        _ducc_fft.c2r(spec[:, :ny].T, axes=(1,), lastsize=self._sx, forward=False, out=w, nthreads=wk,
                      allow_overwriting_input=True)
        if par:
            _copy_rows(out_t, w[:, :nx])
        else:
            out_t[...] = w[:, :nx]
        return out_t

    def _deflect_coarse_t(self, p_t, out_t, c):
        """Approximate deflection in the solver's layout (``p_t``, ``out_t``: (ny, nx)) on a grid
        ``c`` times coarser along x: the nodal forces lumped onto every c-th node by linear
        weights (to patches c dx wide), their single-precision deflection on that grid, and its
        linear interpolation back to the nodes.  For the two-level preconditioner of the
        Reynolds solver, whose product J P y needs the deflection of a field of hats about 8c
        nodes wide: 2-8x fewer transform points.  Second order in c dx where p is smooth; at a
        pressure edge (the cavitation boundary) off by the patch scale locally (test_elastic
        bounds both)."""
        if self.rigid:
            out_t[...] = 0.0
            return out_t
        c = int(c)
        if c <= 1:
            return self._deflect_t(p_t, out_t, single=True)
        sub = self._coarse_x.get(c)
        if sub is None:
            m = -(-(self.nx - 1) // c)  # coarse nodes 0..m, the last at or beyond the grid's end
            # (one thread: 1.3 ms against 1.5-1.9 ms with two at 1800x180, c = 7)
            sub = ElasticInfluence(m + 1, self.ny, c * self.dx_m, self.dy_m, self.reduced_modulus_Pa,
                                   workers=1)
            self._coarse_x[c] = sub
        pc = np.empty((self.ny, sub.nx), dtype=np.float32)
        _lump_x(p_t, c, pc)
        wc = np.empty((self.ny, sub.nx))
        sub._deflect_t(pc, wc, single=True)
        _interp_x(wc, c, out_t)
        return out_t


@njit(cache=True, parallel=True)
def _copy_rows(dst, src):
    """dst[...] = src (2-D, the same shape; casts as numpy's assignment does)."""
    for j in prange(src.shape[0]):
        dj, sj = dst[j], src[j]
        for i in range(src.shape[1]):
            dj[i] = sj[i]


@njit(cache=True, parallel=True)
def _scale_rows(a, k):
    """a *= k (2-D, the same shape)."""
    for j in prange(a.shape[0]):
        aj, kj = a[j], k[j]
        for i in range(a.shape[1]):
            aj[i] *= kj[i]


@njit(cache=True, parallel=True)
def _lump_x(p, c, pc):
    """pc[:, k] = (1/c) sum_i (1 - |i - c k| / c)^+ p[:, i]: the forces lumped by linear weights
    onto every c-th node, as the pressure of patches c times wider."""
    ny, nx = p.shape
    inv = 1.0 / c
    for j in prange(ny):
        for k in range(pc.shape[1]):
            i0 = max(c * k - c + 1, 0)
            i1 = min(c * k + c - 1, nx - 1)
            s = 0.0
            for i in range(i0, i1 + 1):
                s += (1.0 - abs(i - c * k) * inv) * p[j, i]
            pc[j, k] = s * inv


@njit(cache=True, parallel=True)
def _interp_x(wc, c, out):
    """out[:, i] = the linear interpolation of wc (on every c-th node) at node i."""
    ny, nx = out.shape
    inv = 1.0 / c
    for j in prange(ny):
        for k in range(wc.shape[1] - 1):
            a = wc[j, k]
            d = wc[j, k + 1] - a
            i0 = c * k
            for q in range(min(c, nx - i0)):
                out[j, i0 + q] = a + (q * inv) * d
        if (nx - 1) % c == 0:  # (the last node on a coarse one)
            out[j, nx - 1] = wc[j, (nx - 1) // c]


def deflection_direct(p_Pa, dx_m: float, dy_m: float, reduced_modulus_Pa: float):
    """Direct O(N^2) summation of the patch kernel (reference for tests / naive bench)."""
    p = np.asarray(p_Pa, dtype=float)
    if p.ndim != 2:
        raise SolverInputError(f"p_Pa: expected a 2-D array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise SolverInputError("p_Pa: contains NaN or inf")
    _check_positive("dx_m", dx_m)
    _check_positive("dy_m", dy_m)
    _check_positive("reduced_modulus_Pa", reduced_modulus_Pa)
    nx, ny = p.shape
    mx = np.arange(-(nx - 1), nx) * dx_m
    my = np.arange(-(ny - 1), ny) * dy_m
    K = patch_kernel(mx[:, None], my[None, :], dx_m, dy_m, reduced_modulus_Pa)
    w = np.zeros((nx, ny))
    for k in range(nx):
        for l in range(ny):
            if p[k, l] != 0.0:
                w += p[k, l] * K[nx - 1 - k: 2 * nx - 1 - k, ny - 1 - l: 2 * ny - 1 - l]
    return w
