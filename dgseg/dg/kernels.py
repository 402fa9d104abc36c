"""Fused numba kernels for the DG operator, the limiters and the Runge-Kutta stage update.

The readable reference is the numpy code in ``semidiscretisation.py`` and ``limiters.py``
(``backend = "numpy"``); the kernels here compute the same quantities element by element, in
one pass over the coefficients per part, without temporaries of the size of the solution:

* ``volume_*``: values at the volume Gauss points, the flux there and its projection on the
  basis gradients, plus the traces at the faces of the element (stored for the face pass);
* ``faces_*``: the Godunov (z) and upwind (x) fluxes at every face point, then their lifting
  into the element right-hand sides.

The inverse mass matrix (one for all elements: one affine map) is folded into the projection
and lifting tables once (``B = D Minv``, ``L = T Minv``), which saves a dense ``nb x nb``
product per element and per call.

The four DG kernels are templates over the flux law: :func:`flux_kernels` compiles a copy of
them for each law, with ``_F`` bound to the law's own ``formula`` (``dgseg.physics.FluxLaw``),
inlined by numba, and the law's parameters, interior extrema and F there passed as tuples.  The
copies are plain functions with their own globals and a name that carries the law and a digest
of its formula, so numba caches each on disk (a new law, or an edited formula, compiles anew);
passing the formula as a first-class function argument instead defeats the cache (every new
process misses it: the dispatcher type is keyed by a per-process id).

The loops over element rows (or blocks) are ``prange`` loops, and every kernel is compiled
twice (:class:`_Kernel`): serial, the default, and parallel, used after :func:`set_threads`
with n > 1 (or ``DGSEG_THREADS=n``).  One thread is the default because on a shared machine a
parallel region that waits for a descheduled thread is 10-200x slower than the serial loop
(``docs/performance.md``).  Kernels are cached on disk by numba (``cache=True``).

Backend selection: ``default_backend()`` is ``"numba"`` unless the environment variable
``DGSEG_BACKEND=numpy`` says otherwise; :func:`use_backend` switches it for a block of code (the
semidiscretisation reads it when it is built, the limiters and the stage update at each call).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import types

import numba
import numpy as np
from numba import prange
from numba.extending import overload

Array = np.ndarray

BACKENDS = ("numba", "numpy")
_state = {"backend": os.environ.get("DGSEG_BACKEND", "numba").strip().lower() or "numba"}
if _state["backend"] not in BACKENDS:
    raise ValueError(f"DGSEG_BACKEND must be one of {BACKENDS}, not {_state['backend']!r}")


def default_backend() -> str:
    """The backend used when none is given: ``"numba"`` (fast) or ``"numpy"`` (reference)."""
    return _state["backend"]


def set_backend(name: str) -> None:
    """Set the default backend for everything built or called afterwards."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, not {name!r}")
    _state["backend"] = name


@contextlib.contextmanager
def use_backend(name: str):
    """``with use_backend("numpy"): ...`` runs a block with another default backend."""
    old = default_backend()
    set_backend(name)
    try:
        yield
    finally:
        set_backend(old)


def resolve(backend: str | None) -> str:
    """``backend`` or the default; validates the name."""
    name = default_backend() if backend is None else backend
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, not {name!r}")
    return name


# fastmath without nnan/ninf: NaNs must survive (the divergence check looks for them)
_FM = {"reassoc", "contract"}


def threads() -> int:
    """Threads the kernels use: 1 unless ``set_threads(n)`` / ``DGSEG_THREADS=n`` asked for more.

    One by default: on a shared machine a parallel region waits for its slowest thread, and a
    descheduled thread costs a time slice (milliseconds) per call -- 100 times a whole RHS.
    """
    return _state["threads"]


def set_threads(n: int) -> None:
    """Run the kernels on ``n`` threads (numba ``prange``; capped by ``NUMBA_NUM_THREADS``)."""
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    _state["threads"] = n
    if n > 1:
        numba.set_num_threads(n)


_state["threads"] = 1
set_threads(int(os.environ.get("DGSEG_THREADS", "1") or 1))


class _Kernel:
    """A kernel compiled twice, serial and with ``parallel=True``; the call picks by threads().

    The serial copy gets its own name so that numba's on-disk cache keeps the two apart.
    """

    def __init__(self, py_func, globals_: dict | None = None, suffix: str = ""):
        serial = _copy(py_func, globals_, suffix + "_serial")
        parallel = _copy(py_func, globals_, suffix) if (globals_ or suffix) else py_func
        self.serial = numba.njit(cache=True, fastmath=_FM)(serial)
        self.parallel = numba.njit(cache=True, fastmath=_FM, parallel=True)(parallel)
        self.__doc__ = py_func.__doc__
        self.__name__ = py_func.__name__
        self.__wrapped__ = py_func

    def __call__(self, *args):
        if _state["threads"] > 1:
            return self.parallel(*args)
        return self.serial(*args)


def _copy(py_func, globals_: dict | None, suffix: str):
    """``py_func`` as a new function with other globals and ``suffix`` on its (cache) name."""
    f = types.FunctionType(
        py_func.__code__,
        py_func.__globals__ if globals_ is None else globals_,
        py_func.__name__ + suffix,
        py_func.__defaults__,
    )
    f.__qualname__ = py_func.__qualname__ + suffix
    f.__doc__ = py_func.__doc__
    return f


_pjit = _Kernel


# ---------------------------------------------------------------------------------------------
# The flux law in the kernels: templates compiled once per law by flux_kernels()
# ---------------------------------------------------------------------------------------------


def _F(phi, params):
    """``F(phi)`` of the flux law; each copy made by :func:`flux_kernels` binds its own."""
    raise NotImplementedError("template: use flux_kernels(flux)")


# _F of a copy: the law's formula called with the entries of the parameter tuple (numba's
# inliner takes no ``*params``), one adapter per number of parameters.
def _F0(phi, p):
    return _formula(phi)


def _F1(phi, p):
    return _formula(phi, p[0])


def _F2(phi, p):
    return _formula(phi, p[0], p[1])


def _F3(phi, p):
    return _formula(phi, p[0], p[1], p[2])


def _F4(phi, p):
    return _formula(phi, p[0], p[1], p[2], p[3])


_ADAPTERS = (_F0, _F1, _F2, _F3, _F4)


def _formula(phi, *params):
    raise NotImplementedError("template: use flux_kernels(flux)")


def _godunov_z_sel(phiL, phiR, b, params, ext, Fext):
    """Godunov flux of ``g = b F`` at a z-face, written with selects (it vectorises).

    ``ext`` are the interior extrema of F and ``Fext`` its values there (tuples: the loop is
    unrolled); as ``riemann.godunov_flux`` with a = 0.
    """
    gL = b * _F(phiL, params)
    gR = b * _F(phiR, params)
    lo = min(phiL, phiR)
    hi = max(phiL, phiR)
    gmin = min(gL, gR)
    gmax = max(gL, gR)
    for m in range(len(ext)):
        phie = ext[m]
        ge = b * Fext[m]
        inside = (b != 0.0) & (lo <= phie) & (phie <= hi)
        gmin = min(gmin, ge) if inside else gmin
        gmax = max(gmax, ge) if inside else gmax
    return gmin if phiL <= phiR else gmax


# boundary kinds of the x-sides (``semidiscretisation.Side``), as the face kernel reads them
INFLOW, OUTFLOW, WALL = 0, 1, 2


BLOCK = 128  # elements per block of the blocked kernels (transposed, vectorised)


# ---------------------------------------------------------------------------------------------
# Scene z (Column1D): U (nz, nb)
# ---------------------------------------------------------------------------------------------


def volume_1d(U, out, Vq, Bq, cq, Thi, Tlo, params, top, bot):
    """Volume term of the column into ``out``, traces at the element ends into ``top``/``bot``.

    ``Bq = Dq Minv / h``, ``cq[j, q] = -S(z_q) w_q``; p = 0 passes no volume points.  Blocks of
    ``BLOCK`` elements, transposed to (nb, block) so the inner loops vectorise.
    """
    nz, nb = U.shape
    nq = Vq.shape[0]
    nblk = (nz + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        j0 = blk * BLOCK
        n = min(BLOCK, nz - j0)
        Ut = np.empty((nb, n))
        acc = np.zeros((nb, n))
        ph = np.empty(n)
        for i in range(n):
            for b in range(nb):
                Ut[b, i] = U[j0 + i, b]
        for q in range(nq):
            ph[:] = 0.0
            for b in range(nb):
                v = Vq[q, b]
                for i in range(n):
                    ph[i] += v * Ut[b, i]
            for i in range(n):
                ph[i] = cq[j0 + i, q] * _F(ph[i], params)
            for b in range(nb):
                w = Bq[q, b]
                for i in range(n):
                    acc[b, i] += ph[i] * w
        for i in range(n):
            t = 0.0
            s = 0.0
            for b in range(nb):
                out[j0 + i, b] = acc[b, i]
                t += Thi[b] * Ut[b, i]
                s += Tlo[b] * Ut[b, i]
            top[j0 + i] = t
            bot[j0 + i] = s


def faces_1d(out, top, bot, Lhi, Llo, Sf, params, ext, Fext):
    """Godunov fluxes at the nz - 1 interior faces, lifted into ``out`` (walls carry none).

    ``L* = T* Minv / h``, ``Sf`` the segregation number at the interior faces.  Each face's flux
    is computed once, into ``G``, and lifted into the two elements that share it.
    """
    nz, nb = out.shape
    G = np.empty(max(nz - 1, 1))
    for jf in prange(nz - 1):
        G[jf] = _godunov_z_sel(top[jf], bot[jf + 1], -Sf[jf], params, ext, Fext)
    for j in prange(nz):
        Gs = G[j - 1] if j > 0 else 0.0  # face below element j
        Gn = G[j] if j < nz - 1 else 0.0  # face above
        for b in range(nb):
            out[j, b] += Gs * Llo[b] - Gn * Lhi[b]


# ---------------------------------------------------------------------------------------------
# Scene xz (Section2D): U (nz, nx, nb)
# ---------------------------------------------------------------------------------------------


def volume_2d(U, out, Vq, BX, BZ, cx, cz, params, seg, TE, TW, TN, TS, tE, tW, tN, tS):
    """Volume term into ``out`` and the traces at the four faces into ``tE, tW, tN, tS``.

    ``cx[j, q] = hz w_q u(z_q)``, ``cz[j, q] = -hx w_q S(z_q)``; ``B* = D* Minv / (hx hz)``;
    ``seg`` is False when S = 0.  For p = 0 the caller passes no volume points (``nq = 0``).
    A row of elements is handled at a time, transposed to (nb, nx) so that the innermost loops
    run over the elements of the row (contiguous, vectorised); traces are (nz, nf, nx).
    """
    nz, nx, nb = U.shape
    nq = Vq.shape[0]
    nf = TE.shape[0]
    for j in prange(nz):
        Ut = np.empty((nb, nx))
        acc = np.zeros((nb, nx))
        ph = np.empty(nx)
        gz = np.empty(nx)
        for i in range(nx):
            for b in range(nb):
                Ut[b, i] = U[j, i, b]
        for q in range(nq):
            ph[:] = 0.0
            for b in range(nb):
                v = Vq[q, b]
                for i in range(nx):
                    ph[i] += v * Ut[b, i]
            c1 = cx[j, q]
            c2 = cz[j, q]
            if seg:
                for i in range(nx):
                    gz[i] = c2 * _F(ph[i], params)
                for b in range(nb):
                    bx = BX[q, b]
                    bz = BZ[q, b]
                    for i in range(nx):
                        acc[b, i] += (c1 * ph[i]) * bx + gz[i] * bz
            else:
                for b in range(nb):
                    bx = BX[q, b]
                    for i in range(nx):
                        acc[b, i] += (c1 * ph[i]) * bx
        for i in range(nx):
            for b in range(nb):
                out[j, i, b] = acc[b, i]
        for f in range(nf):
            for i in range(nx):
                tE[j, f, i] = 0.0
                tW[j, f, i] = 0.0
                tN[j, f, i] = 0.0
                tS[j, f, i] = 0.0
            for b in range(nb):
                te = TE[f, b]
                tw = TW[f, b]
                tn = TN[f, b]
                ts = TS[f, b]
                for i in range(nx):
                    u = Ut[b, i]
                    tE[j, f, i] += te * u
                    tW[j, f, i] += tw * u
                    tN[j, f, i] += tn * u
                    tS[j, f, i] += ts * u


def faces_2d(
    out,
    tE,
    tW,
    tN,
    tS,
    west,
    gW,
    east,
    gE,
    uf,
    wfx,
    Sf,
    wfz,
    params,
    ext,
    Fext,
    seg,
    LE,
    LW,
    LN,
    LS,
):
    """Add the lifted face fluxes to ``out``; returns the inflow rate (x = 0 minus x = L).

    x-faces: upwind flux of ``u phi``; at x = 0 and x = L the side's kind (``west``, ``east``:
    INFLOW with the exterior traces ``gW``/``gE``, OUTFLOW, WALL) gives the exterior trace or no
    flux.  z-faces: Godunov flux of ``-S F`` between rows, walls at z = 0, 1 carry none.  ``wfx``,
    ``wfz`` are the face weights times the face lengths, ``L* = T* Minv / (hx hz)``.  Each row
    computes its x-fluxes; the Godunov fluxes of the z-faces (the costly part: F and its
    extrema at every face point) are computed once per face first, into ``Gz``, and read by the
    two rows that share the face (no write conflicts; the same values as computed twice).
    """
    nz, nx, nb = out.shape
    nf = tE.shape[1]
    inflow = 0.0
    Gz = np.empty((max(nz - 1, 1), nf, nx))
    if seg:
        for jf in prange(nz - 1):
            bn = -Sf[jf]
            for f in range(nf):
                w = wfz[f]
                for i in range(nx):
                    G = _godunov_z_sel(tN[jf, f, i], tS[jf + 1, f, i], bn, params, ext, Fext)
                    Gz[jf, f, i] = w * G
    for j in prange(nz):
        acc = np.zeros((nb, nx))
        Fx = np.empty(nx + 1)
        Gs = np.zeros(nx)
        Gn = np.zeros(nx)
        row_in = 0.0
        for f in range(nf):
            a = uf[j, f]
            ap = max(a, 0.0) * wfx[f]
            am = min(a, 0.0) * wfx[f]
            inner = tW[j, f, 0]
            outer = gW[j, f] if west == INFLOW else inner
            Fx[0] = 0.0 if west == WALL else ap * outer + am * inner
            for i in range(1, nx):
                Fx[i] = ap * tE[j, f, i - 1] + am * tW[j, f, i]
            inner = tE[j, f, nx - 1]
            outer = gE[j, f] if east == INFLOW else inner
            Fx[nx] = 0.0 if east == WALL else ap * inner + am * outer
            row_in += Fx[0] - Fx[nx]
            if seg:
                if j > 0:
                    for i in range(nx):
                        Gs[i] = Gz[j - 1, f, i]
                if j < nz - 1:
                    for i in range(nx):
                        Gn[i] = Gz[j, f, i]
            for b in range(nb):
                lw = LW[f, b]
                le = LE[f, b]
                ls = LS[f, b]
                ln = LN[f, b]
                for i in range(nx):
                    acc[b, i] += Fx[i] * lw - Fx[i + 1] * le + Gs[i] * ls - Gn[i] * ln
        for i in range(nx):
            for b in range(nb):
                out[j, i, b] += acc[b, i]
        inflow += row_in
    return inflow


class FluxKernels:
    """The four DG kernels compiled for one flux law (see :func:`flux_kernels`).

    ``volume_1d, faces_1d, volume_2d, faces_2d`` take the arguments of the templates of the same
    name in this module; ``args(flux)`` gives the flux's part of them.
    """

    def __init__(self, formula, nparams: int, tag: str):
        g = dict(globals())
        inline = {"fastmath": _FM, "inline": "always"}
        g["_formula"] = numba.njit(**inline)(formula)
        g["_F"] = numba.njit(**inline)(_copy(_ADAPTERS[nparams], g, ""))
        g["_godunov_z_sel"] = numba.njit(**inline)(_copy(_godunov_z_sel, g, ""))
        self.tag = tag
        self.volume_1d = _Kernel(volume_1d, g, tag)
        self.faces_1d = _Kernel(faces_1d, g, tag)
        self.volume_2d = _Kernel(volume_2d, g, tag)
        self.faces_2d = _Kernel(faces_2d, g, tag)

    @staticmethod
    def args(flux) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """``(params, ext, Fext)``: the parameters, the interior extrema of F and F there.

        A law without interior extremum gets the candidate phi = 0, an end of every interval
        that contains it (so it changes no min/max): numba wants no empty tuple there.
        """
        ext = tuple(float(e) for e in flux.extrema) or (0.0,)
        return tuple(flux.params), ext, tuple(float(flux.F(e)) for e in ext)


_FLUX_KERNELS: dict[tuple, FluxKernels] = {}


def flux_kernels(flux) -> FluxKernels:
    """The DG kernels for the flux law of ``flux`` (a ``dgseg.physics.FluxLaw``), memoised.

    One copy per ``formula``: its digest (bytecode, constants, names) is part of the cache name,
    so editing a formula never reuses stale object code.  The formula must be plain arithmetic
    on its arguments (it is inlined; a global helper it calls is not part of the digest).
    """
    formula = type(flux).formula
    nparams = len(flux.params)
    if nparams >= len(_ADAPTERS):
        raise ValueError(f"a flux law takes at most {len(_ADAPTERS) - 1} parameters")
    key = (formula, nparams)
    if key not in _FLUX_KERNELS:
        tag = f"__{type(flux).__name__}_{_digest(formula.__code__)[:12]}"
        _FLUX_KERNELS[key] = FluxKernels(formula, nparams, tag)
    return _FLUX_KERNELS[key]


def _digest(code: types.CodeType) -> str:
    """A digest of what a function computes (stable across processes, unlike ``id``)."""
    h = hashlib.sha256(code.co_code)
    h.update(repr((code.co_names, code.co_varnames, code.co_argcount)).encode())
    for c in code.co_consts:
        h.update(_digest(c).encode() if isinstance(c, types.CodeType) else repr(c).encode())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# Limiters: U viewed as (elements, nb) or (nz, nx, nb)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _transposed_block(U, e0, n):
    """Rows ``e0 .. e0 + n`` of (elements, nb) ``U`` as (nb, n): the inner loops then run over
    the elements of a block, which vectorises."""
    nb = U.shape[1]
    Ut = np.empty((nb, n))
    for i in range(n):
        for b in range(nb):
            Ut[b, i] = U[e0 + i, b]
    return Ut


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _block_range(Ut, Vc):
    """Smallest and largest value of each element of the block ``Ut`` (nb, n) at the check
    points ``Vc`` (nc, nb): what the bounds limiter and the local step both read."""
    nb, n = Ut.shape
    vmin = np.full(n, np.inf)
    vmax = np.full(n, -np.inf)
    v = np.empty(n)
    for c in range(Vc.shape[0]):
        v[:] = 0.0
        for b in range(nb):
            w = Vc[c, b]
            for i in range(n):
                v[i] += w * Ut[b, i]
        for i in range(n):
            vmin[i] = min(vmin[i], v[i])
            vmax[i] = max(vmax[i], v[i])
    return vmin, vmax


@_pjit
def bounds_kernel(U, Vc, mean, one, vcmax, lo, hi):
    """Zhang-Shu scaling into [lo, hi] in place (see ``limiters.bounds_limiter``); count.

    Blocks of ``BLOCK`` elements, transposed to (nb, block).  A cheap test first:
    ``|phi - mean| <= sum_b |U_b - mean one_b| max_c |Vc[c, b]|`` at the check points; a block
    whose elements all stay 1e-14 inside [lo, hi] by this bound is left alone.  Otherwise the
    values at the check points are computed for the block (vectorised) and the elements that
    leave [lo, hi] are scaled exactly as in the reference.
    """
    ne, nb = U.shape
    nblk = (ne + BLOCK - 1) // BLOCK
    count = 0
    for blk in prange(nblk):
        e0 = blk * BLOCK
        n = min(BLOCK, ne - e0)
        Ut = _transposed_block(U, e0, n)
        m = np.zeros(n)
        for b in range(nb):
            w = mean[b]
            for i in range(n):
                m[i] += w * Ut[b, i]
        dev = np.zeros(n)
        for b in range(nb):
            o = one[b]
            vm = vcmax[b]
            for i in range(n):
                dev[i] += abs(Ut[b, i] - m[i] * o) * vm
        inside = True
        for i in range(n):
            if not (m[i] - dev[i] > lo + 1e-14 and m[i] + dev[i] < hi - 1e-14):
                inside = False
        if inside:
            continue
        vmin, vmax = _block_range(Ut, Vc)
        for i in range(n):
            # NaN values compare False, as in the reference
            if not (vmin[i] < lo or vmax[i] > hi):
                continue
            mc = min(max(m[i], lo), hi)
            th_hi = (hi - mc) / (vmax[i] - mc) if vmax[i] > hi else 1.0
            th_lo = (mc - lo) / (mc - vmin[i]) if vmin[i] < lo else 1.0
            th = min(th_hi, th_lo)
            th = min(max(th, 0.0), 1.0)
            if not np.isfinite(th):
                th = 0.0
            for b in range(nb):
                mp = m[i] * one[b]  # keep the mean itself: mass is conserved exactly
                U[e0 + i, b] = mp + th * (Ut[b, i] - mp)
            count += 1
    return count


def _at(x, j):
    """``x[j]`` for one value per element, ``x`` itself for one value for all.

    A limiter threshold is one number on a uniform mesh and one per element on a graded one
    (``adaptive_column``); the kernels read it through ``_at`` and numba compiles each kind
    apart, so a number costs no array load and stays the code (and the bits) it was.
    """
    return x[j] if np.ndim(x) else x


@overload(_at, inline="always")
def _at_overload(x, j):
    if isinstance(x, numba.types.Array):
        return lambda x, j: x[j]
    return lambda x, j: x


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _minmod_tvb(s, dp, dm, Mh2):
    """``limiters.minmod_tvb`` for scalars (signs compared without ``np.sign``)."""
    if abs(s) <= Mh2:
        return s
    if s > 0.0 and dp > 0.0 and dm > 0.0:
        return min(s, min(dp, dm))
    if s < 0.0 and dp < 0.0 and dm < 0.0:
        return max(s, max(dp, dm))
    return 0.0


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _ratio(new, old):
    r = new / old if old != 0.0 else 1.0
    return min(max(r, 0.0), 1.0)


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _differences(mc, lo, hi, has_lo, has_hi):
    """Forward and backward differences of cell means at one cell (``limiters._differences``):
    a missing neighbour reuses the other difference; with neither, both are 0."""
    dp = hi - mc if has_hi else 0.0
    dm = mc - lo if has_lo else 0.0
    if not has_hi:
        dp = dm
    if not has_lo:
        dm = dp
    return dp, dm


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _restore_mean(u, mean, one, m0):
    """Give the coefficients ``u`` of one element back the mean ``m0`` it had before the
    limiter, when the limited mean came out beyond [0, 1].

    The limited coefficients ``m0 one + ...`` have the mean ``m0`` only up to an ulp, and next
    to 1 the error has a sign bias (doubles are twice as far apart above 1 as below): applied
    at every stage to cells at 1 (fed by the top wall), the means of a fine column crept above
    1 by 1e-10 within a few thousand steps (nz = 3200, p = 1).  Adding the defect along ``one``
    (whose mean is 1) restores ``m0``; three rounds leave at most an ulp of the defect.  Only an
    element whose mean left [0, 1] is touched: every other keeps its bits (the stored layout
    reference runs TVB).
    """
    nb = u.shape[0]
    for _ in range(3):
        t = 0.0
        for b in range(nb):
            t += mean[b] * u[b]
        if (0.0 <= t <= 1.0) or t == m0:
            return
        d = m0 - t
        for b in range(nb):
            u[b] += d * one[b]


@_pjit
def tvb_1d_kernel(U, mean, slope, one, lin, Mh2, m):
    """TVB minmod of the column (see ``limiters.tvb_limiter_1d``), in place; count.

    ``Mh2`` is the threshold ``M h^2``: one number (a uniform column) or one per element (a
    graded one, ``adaptive_column``); see :func:`_at`.  ``m`` is scratch for the cell means
    (computed first: the limiter keeps them).
    """
    nz, nb = U.shape
    for j in prange(nz):
        s = 0.0
        for b in range(nb):
            s += mean[b] * U[j, b]
        m[j] = s
    count = 0
    for j in prange(nz):
        s = 0.0
        for b in range(nb):
            s += slope[b] * U[j, b]
        dp, dm = _differences(
            m[j], m[j - 1] if j > 0 else 0.0, m[j + 1] if j < nz - 1 else 0.0, j > 0, j < nz - 1
        )
        sn = _minmod_tvb(s, dp, dm, _at(Mh2, j))
        if sn != s:
            th = _ratio(sn, s)
            mj = m[j]
            for b in range(nb):
                mp = mj * one[b]
                U[j, b] = mp + sn * lin[b] + th * (U[j, b] - mp - s * lin[b])
            _restore_mean(U[j], mean, one, mj)
            count += 1
    return count


@_pjit
def tvb_2d_kernel(U, mean, slope_x, slope_z, one, lin_x, lin_z, Mh2x, Mh2z, inflow_means, m):
    """TVB minmod in x and z (see ``limiters.tvb_limiter_2d``), in place; count."""
    nz, nx, nb = U.shape
    for j in prange(nz):
        for i in range(nx):
            s = 0.0
            for b in range(nb):
                s += mean[b] * U[j, i, b]
            m[j, i] = s
    count = 0
    for j in prange(nz):
        for i in range(nx):
            sx = 0.0
            sz = 0.0
            for b in range(nb):
                u = U[j, i, b]
                sx += slope_x[b] * u
                sz += slope_z[b] * u
            mij = m[j, i]
            left = inflow_means[j] if i == 0 else m[j, i - 1]  # the inflow data before column 0
            right = m[j, i + 1] if i < nx - 1 else 0.0
            dpx, dmx = _differences(mij, left, right, True, i < nx - 1)
            below = m[j - 1, i] if j > 0 else 0.0
            above = m[j + 1, i] if j < nz - 1 else 0.0
            dpz, dmz = _differences(mij, below, above, j > 0, j < nz - 1)
            sxn = _minmod_tvb(sx, dpx, dmx, Mh2x)
            szn = _minmod_tvb(sz, dpz, dmz, Mh2z)
            if sxn != sx or szn != sz:
                th = min(_ratio(sxn, sx), _ratio(szn, sz))
                for b in range(nb):
                    mp = mij * one[b]
                    ln = sx * lin_x[b] + sz * lin_z[b]
                    lnn = sxn * lin_x[b] + szn * lin_z[b]
                    U[j, i, b] = mp + lnn + th * (U[j, i, b] - mp - ln)
                _restore_mean(U[j, i], mean, one, mij)
                count += 1
    return count


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _venkat(s, dp, dm, eps2):
    """``limiters.venkat_factor`` for scalars: min over both faces of psi, in [0, 1]."""
    a = abs(s)
    sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    out = 1.0
    for d in (dp, dm):
        b = max(d * sg, 0.0)
        num = b * b + eps2 + 2.0 * a * b
        den = b * b + 2.0 * a * a + a * b + eps2
        f = num / den if den > 0.0 else 1.0
        out = min(out, f)
    return min(out, 1.0)


@_pjit
def venkat_1d_kernel(U, mean, slope, one, eps2, m):
    """Smooth (Venkatakrishnan) slope limiter of the column, in place; count of cells changed.

    Same computation as ``limiters.venkat_limiter_1d`` (the numpy reference), which
    rescales every cell (by 1 where the factor is 1).  ``eps2`` is ``(K h)^3``, one number or
    one per element (see :func:`_at`); ``m`` is scratch for the means.
    """
    nz, nb = U.shape
    for j in prange(nz):
        t = 0.0
        for b in range(nb):
            t += mean[b] * U[j, b]
        m[j] = t
    count = 0
    for j in prange(nz):
        s = 0.0
        for b in range(nb):
            s += slope[b] * U[j, b]
        dp, dm = _differences(
            m[j], m[j - 1] if j > 0 else 0.0, m[j + 1] if j < nz - 1 else 0.0, j > 0, j < nz - 1
        )
        f = _venkat(s, dp, dm, _at(eps2, j))
        mj = m[j]
        for b in range(nb):
            mp = mj * one[b]
            U[j, b] = mp + f * (U[j, b] - mp)
        if f < 1.0:
            count += 1
    return count


@_pjit
def venkat_2d_kernel(U, mean, slope_x, slope_z, one, lin_x, lin_z, eps2x, eps2z, inflow_means, m):
    """Smooth slope limiter in x and z, in place (``limiters.venkat_limiter_2d``); count."""
    nz, nx, nb = U.shape
    for j in prange(nz):
        for i in range(nx):
            t = 0.0
            for b in range(nb):
                t += mean[b] * U[j, i, b]
            m[j, i] = t
    count = 0
    for j in prange(nz):
        for i in range(nx):
            sx = 0.0
            sz = 0.0
            for b in range(nb):
                u = U[j, i, b]
                sx += slope_x[b] * u
                sz += slope_z[b] * u
            mij = m[j, i]
            left = inflow_means[j] if i == 0 else m[j, i - 1]  # the inflow data before column 0
            right = m[j, i + 1] if i < nx - 1 else 0.0
            dpx, dmx = _differences(mij, left, right, True, i < nx - 1)
            below = m[j - 1, i] if j > 0 else 0.0
            above = m[j + 1, i] if j < nz - 1 else 0.0
            dpz, dmz = _differences(mij, below, above, j > 0, j < nz - 1)
            fx = _venkat(sx, dpx, dmx, eps2x)
            fz = _venkat(sz, dpz, dmz, eps2z)
            th = min(fx, fz)
            for b in range(nb):
                mp = mij * one[b]
                lx = sx * lin_x[b]
                lz = sz * lin_z[b]
                U[j, i, b] = mp + fx * lx + fz * lz + th * (U[j, i, b] - mp - lx - lz)
            if th < 1.0:
                count += 1
    return count


@numba.njit(cache=True, fastmath=_FM, inline="always")
def _venkat_lean(s, dp, dm, eps2):
    """:func:`_venkat` without its divisions where a face's factor is 1 (``num >= den``, the
    room ``b`` to the neighbour at least twice the moment ``a``: flat parts of a section)."""
    a = abs(s)
    sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    out = 1.0
    for d in (dp, dm):
        b = max(d * sg, 0.0)
        num = b * b + eps2 + 2.0 * a * b
        den = b * b + 2.0 * a * a + a * b + eps2
        if num < den:
            out = min(out, num / den)
    return out


@_pjit
def venkat_bounds_2d_kernel(
    U, mean, slope_x, slope_z, one, lin_x, lin_z, eps2x, eps2z, inflow_means, m, lo, hi
):
    """The smooth slope limiter and the Zhang-Shu bounds in one pass, for a basis whose
    coefficients bound the element's values (p = 1: the vertex hats; ``solver.limiter =
    "venkat_fused"``, ``limiters.venkat_bounds_limiter_2d``), in place; count of the elements
    changed by either (as ``venkat`` then ``bounds`` count them).

    The same two maps as :func:`venkat_2d_kernel` followed by :func:`bounds_kernel`, equal to
    round-off (not bit for bit), without the work that a segregated section does not need:

    * an element whose two factors are 1 (its slopes have room to both neighbouring means: most
      of the section, flat at 0 or 1) is not rewritten (``venkat`` rewrites it as
      ``mean + (U - mean)``, which moves it by round-off), and no division is made for it;
    * the bounds step works on the element in registers, with the mean of before the slope
      limiter (the limiter keeps it; ``bounds`` recomputes it from the limited coefficients);
    * the element's range at the check points is that of its coefficients: every check point's
      row of ``Vc`` is a convex combination and the vertices are check points, so the
      smallest and largest coefficient are the range, exactly.  (``bounds_kernel`` skips only
      blocks of 128 elements proven inside by a bound with a margin of 1e-14; in a section,
      where a third of the elements sit at 0 or 1 to round-off, it evaluates all 25 check
      points of every element.)
    """
    nz, nx, nb = U.shape
    for j in prange(nz):
        for i in range(nx):
            t = 0.0
            for b in range(nb):
                t += mean[b] * U[j, i, b]
            m[j, i] = t
    count = 0
    for j in prange(nz):
        w = np.empty(nb)
        for i in range(nx):
            sx = 0.0
            sz = 0.0
            for b in range(nb):
                u = U[j, i, b]
                w[b] = u
                sx += slope_x[b] * u
                sz += slope_z[b] * u
            mij = m[j, i]
            left = inflow_means[j] if i == 0 else m[j, i - 1]
            right = m[j, i + 1] if i < nx - 1 else 0.0
            dpx, dmx = _differences(mij, left, right, True, i < nx - 1)
            below = m[j - 1, i] if j > 0 else 0.0
            above = m[j + 1, i] if j < nz - 1 else 0.0
            dpz, dmz = _differences(mij, below, above, j > 0, j < nz - 1)
            fx = _venkat_lean(sx, dpx, dmx, eps2x)
            fz = _venkat_lean(sz, dpz, dmz, eps2z)
            th = min(fx, fz)
            changed = th < 1.0
            if changed:
                for b in range(nb):
                    mp = mij * one[b]
                    lx = sx * lin_x[b]
                    lz = sz * lin_z[b]
                    w[b] = mp + fx * lx + fz * lz + th * (w[b] - mp - lx - lz)
                count += 1
            vmin = w[0]
            vmax = w[0]
            for b in range(1, nb):
                vmin = min(vmin, w[b])
                vmax = max(vmax, w[b])
            if vmin < lo or vmax > hi:  # NaN compares False: it survives, as in the reference
                mc = min(max(mij, lo), hi)
                th_hi = (hi - mc) / (vmax - mc) if vmax > hi else 1.0
                th_lo = (mc - lo) / (mc - vmin) if vmin < lo else 1.0
                tb = min(max(min(th_hi, th_lo), 0.0), 1.0)
                if not np.isfinite(tb):
                    tb = 0.0
                for b in range(nb):
                    mp = mij * one[b]  # keep the mean: mass is conserved exactly
                    w[b] = mp + tb * (w[b] - mp)
                changed = True
                count += 1
            if changed:
                for b in range(nb):
                    U[j, i, b] = w[b]
    return count


# ---------------------------------------------------------------------------------------------
# Runge-Kutta stage: out = c1 (Ui + dt L) + c0 U
# ---------------------------------------------------------------------------------------------


@_pjit
def stage_update(out, U, Ui, L, c0, c1, dt):
    """The Shu-Osher stage of ``timestepping.ssp_step`` on flat arrays, in one pass."""
    n = out.shape[0]
    if c0 != 0.0:
        for i in prange(n):
            out[i] = c1 * (Ui[i] + dt * L[i]) + c0 * U[i]
    else:
        for i in prange(n):
            out[i] = c1 * (Ui[i] + dt * L[i])


@_pjit
def combine(out, arrays, weights, tiny):
    """``out = sum_k weights[k] arrays[k]`` on flat arrays (a tuple), in one pass: the stage of
    a Shu-Osher row of ``timestepping.SCHEMES``; |out| < tiny set to 0 (``set_flush``)."""
    n = out.shape[0]
    m = len(arrays)
    for i in prange(n):
        s = 0.0
        for k in range(m):
            s += weights[k] * arrays[k][i]
        out[i] = s if abs(s) >= tiny else 0.0


@_pjit
def two_n_update(u, du, L, a, b, dt, tiny):
    """One 2N-storage stage in place, in one pass: ``du = a du + dt L``, ``u += b du``; |u| <
    tiny set to 0 (``set_flush``)."""
    n = u.shape[0]
    for i in prange(n):
        d = a * du[i] + dt * L[i]
        du[i] = d
        v = u[i] + b * d
        u[i] = v if abs(v) >= tiny else 0.0


@_pjit
def value_range_kernel(U, Vc, lo, hi):
    """Smallest and largest value of each element at the check points ``Vc`` (``U`` viewed as
    (elements, nb)), into ``lo`` and ``hi``: the range the local step (``stepsize``) reads.

    Blocks of ``BLOCK`` elements, transposed to (nb, block) so the inner loops vectorise.
    """
    ne = U.shape[0]
    nblk = (ne + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        e0 = blk * BLOCK
        n = min(BLOCK, ne - e0)
        vmin, vmax = _block_range(_transposed_block(U, e0, n), Vc)
        for i in range(n):
            lo[e0 + i] = vmin[i]
            hi[e0 + i] = vmax[i]


@numba.njit(cache=True, fastmath=_FM)
def local_rate_kernel(lo, hi, u, S, table, inv_hx, inv_hz, reach):
    """``max_e (u_e / hx + S_e max|F'| on I_e / hz)`` over the (nz, nx) elements (``stepsize``).

    ``lo``/``hi`` are each element's value range (boundary data already merged in), ``I_e`` the
    hull over the window of ``reach`` elements each way in both directions, ``table[i, j]`` the
    largest |F'| over the bins i..j of [0, 1]; ``u``, ``S`` per row.
    """
    nz, nx = lo.shape
    nbins = table.shape[0]
    worst = 0.0
    for j in range(nz):
        j0 = max(j - reach, 0)
        j1 = min(j + reach, nz - 1)
        for i in range(nx):
            i0 = max(i - reach, 0)
            i1 = min(i + reach, nx - 1)
            a = np.inf
            b = -np.inf
            for jj in range(j0, j1 + 1):
                for ii in range(i0, i1 + 1):
                    a = min(a, lo[jj, ii])
                    b = max(b, hi[jj, ii])
            a = min(max(a, 0.0), 1.0)
            b = min(max(b, 0.0), 1.0)
            ia = min(int(a * nbins), nbins - 1)
            ib = min(int(b * nbins), nbins - 1)
            r = u[j] * inv_hx + S[j] * table[ia, max(ia, ib)] * inv_hz
            worst = max(worst, r)
    return worst


# ---------------------------------------------------------------------------------------------
# Flushing tiny values: a segregated state decays geometrically towards 0 in its pure phases,
# and once coefficients reach the subnormal range (< 2.2e-308) every operation on them takes
# ~100 cycles: the RHS of a 3200-element column at t = 1 costs 17x the one at t = 0.02
# (measured, benchmarks/integrator_pid.py and docs/numerics.md).  With ``set_flush(tiny)`` the
# stage updates set every |value| < tiny to 0 (1e-150 keeps products of two such values out of
# the subnormal range too); the change to mass and bounds is below 1e-150 absolute.  On by
# default (FLUSH_DEFAULT; ``DGSEG_FLUSH_TINY=0`` or ``set_flush(0)`` switches it off): the
# uniform 3200-element column of benchmarks/flush.py runs 4.7x faster with it (docs/numerics.md).
# ---------------------------------------------------------------------------------------------

FLUSH_DEFAULT = 1e-150
_state["flush"] = float(os.environ.get("DGSEG_FLUSH_TINY", str(FLUSH_DEFAULT)) or 0.0)


def flush_tiny() -> float:
    """The flush threshold of the stage updates (0: off; :data:`FLUSH_DEFAULT` unless set)."""
    return _state["flush"]


def set_flush(tiny: float) -> None:
    """Flush |values| < ``tiny`` to 0 in every stage update (0 switches it off)."""
    _state["flush"] = max(float(tiny), 0.0)


@_pjit
def stage_update_flush(out, U, Ui, L, c0, c1, dt, tiny):
    """:func:`stage_update`, then |out| < tiny set to 0."""
    n = out.shape[0]
    for i in prange(n):
        v = c1 * (Ui[i] + dt * L[i]) + c0 * U[i]
        out[i] = v if abs(v) >= tiny else 0.0
