"""
Compiled inner refinement of the step fit (numba): Levenberg-Marquardt with ``G`` as FFT.

The same iteration as the numpy path of :meth:`.model.StepMode.refine`, with the band-pass
``G`` applied by a radix-2 FFT over all columns at once, so that a trial costs no Python
call per array operation. Used where the FFT length is a power of two (the estimator pads
to one); the numpy path runs elsewhere, and a test holds the two equal. Two differences of
form, not of result: the FFT runs two radix-2 stages per pass over the data and keeps only
the window's rows (:func:`g_rows`), and the normal equations are formed from the
Jacobian's columns before the kink and step projections, the projections' Gram terms
subtracted (:func:`_normal`), instead of from a projected copy.
"""
import numpy as np

from driveby_common.compiled import jit as _jit

__all__ = ['GOOD_MODEL', 'fft_plan', 'g_rows', 'kink_basis', 'refine_kernel']

#: gain ratio (actual over predicted reduction) of an accepted Levenberg-Marquardt step from
#: which on the linear model is trusted to predict the next step (the classical trust-region
#: threshold for a very successful step)
GOOD_MODEL = 0.75


#: plans by FFT length (every mode of a passage, and every passage, uses the same few)
_PLANS = {}


def fft_plan(nfft):
    """
    Bit-reversal permutation and twiddles of a radix-2 FFT of length ``nfft``.

    The twiddles of the stage of half-length ``h`` are ``exp(-2 pi i k / (2 h))`` at
    ``h + k`` (real and imaginary parts). Computed once per length (:data:`_PLANS`): the
    arrays are shared, read them only.
    """
    got = _PLANS.get(int(nfft))
    if got is None:
        got = _plan(int(nfft))
        if len(_PLANS) < 64:
            _PLANS[int(nfft)] = got
    return got


def _plan(nfft):
    """Compute :func:`fft_plan` (permutation, twiddles' real and imaginary parts)."""
    bits = int(nfft).bit_length() - 1
    idx = np.arange(nfft)
    rev = np.zeros(nfft, dtype=np.int64)
    for b in range(bits):
        rev |= ((idx >> b) & 1) << (bits - 1 - b)
    tw = np.ones(max(2, nfft), dtype=complex)
    h = 1
    while h < nfft:
        tw[h:2 * h] = np.exp(-1j * np.pi * np.arange(h) / h)
        h *= 2
    return rev, np.ascontiguousarray(tw.real), np.ascontiguousarray(tw.imag)


@_jit
def g_rows(cols, gain_rev, tw_re, tw_im, r0, r1, u, uh):
    """
    ``G`` of the columns on rows ``r0:r1``, the span of ``u`` projected out.

    Radix-2 FFT of all columns at once (the innermost loop runs over the columns):
    decimation in frequency forward (output in bit-reversed order), the gain applied in
    that order (``gain_rev``, divided by the length), decimation in time back: no
    permutation. Two consecutive radix-2 stages run in one pass over the data
    (:func:`_dif_pass`, :func:`_dit_pass`: the same operations, half the loads and
    stores); only the rows ``r0:r1`` are kept.
    """
    n, m = cols.shape
    nfft = gain_rev.size
    xr = np.empty((nfft, m))
    xi = np.empty((nfft, m))
    if nfft >= 4:
        # the rows past the columns' end are zero: the first pass reads them as such
        _dif_first(cols, xr, xi, tw_re, tw_im, nfft // 2)
        h = nfft // 8
    else:
        for i in range(nfft):
            for c in range(m):
                xr[i, c] = cols[i, c].real if i < n else 0.0
                xi[i, c] = cols[i, c].imag if i < n else 0.0
        h = nfft // 2
    while h >= 2:
        _dif_pass(xr, xi, tw_re, tw_im, h)
        h //= 4
    if h == 1:
        _dif_single(xr, xi, tw_re, tw_im, 1)
    for i in range(nfft):
        g = gain_rev[i]
        for c in range(m):
            xr[i, c] *= g
            xi[i, c] *= g
    # back: pairs of stages, the last stage (half-length nfft / 2) alone, writing the rows
    # kept only
    stages = 0
    while (1 << stages) < nfft:
        stages += 1
    h = 1
    if stages % 2 == 0 and nfft >= 4:
        _dit_single(xr, xi, tw_re, tw_im, 1)
        h = 2
    while 4 * h <= nfft:
        _dit_pass(xr, xi, tw_re, tw_im, h)
        h *= 4
    out = np.empty((r1 - r0, m), dtype=np.complex128)
    _dit_last(xr, xi, tw_re, tw_im, r0, r1, out)
    if u.shape[1] > 0:
        out = _project(out, u, uh)
    return out


@_jit
def _dif_single(xr, xi, tw_re, tw_im, h):
    """One decimation-in-frequency stage of half-length ``h``, in place."""
    nfft, m = xr.shape
    for start in range(0, nfft, 2 * h):
        for k in range(h):
            i = start + k
            j = i + h
            wr, wi = tw_re[h + k], tw_im[h + k]
            for c in range(m):
                ar, ai, br, bi = xr[i, c], xi[i, c], xr[j, c], xi[j, c]
                xr[i, c] = ar + br
                xi[i, c] = ai + bi
                dr, di = ar - br, ai - bi
                xr[j, c] = dr * wr - di * wi
                xi[j, c] = dr * wi + di * wr


@_jit(inline=True)
def _dif4_store(xr, xi, e0, e1, e2, e3, c, a0r, a0i, a1r, a1i, a2r, a2i, a3r, a3i,
                wr0, wi0, wr1, wi1, vr, vi):
    """
    Two decimation-in-frequency stages on four elements, stored at rows ``e0..e3``, col ``c``.

    Stage ``h`` pairs (e0, e2) and (e1, e3) with twiddles ``w0``, ``w1``; stage ``h / 2``
    pairs (e0, e1) and (e2, e3) with ``v``.
    """
    y0r, y0i = a0r + a2r, a0i + a2i
    dr, di = a0r - a2r, a0i - a2i
    y2r, y2i = dr * wr0 - di * wi0, dr * wi0 + di * wr0
    y1r, y1i = a1r + a3r, a1i + a3i
    dr, di = a1r - a3r, a1i - a3i
    y3r, y3i = dr * wr1 - di * wi1, dr * wi1 + di * wr1
    xr[e0, c] = y0r + y1r
    xi[e0, c] = y0i + y1i
    dr, di = y0r - y1r, y0i - y1i
    xr[e1, c] = dr * vr - di * vi
    xi[e1, c] = dr * vi + di * vr
    xr[e2, c] = y2r + y3r
    xi[e2, c] = y2i + y3i
    dr, di = y2r - y3r, y2i - y3i
    xr[e3, c] = dr * vr - di * vi
    xi[e3, c] = dr * vi + di * vr


@_jit
def _dif_pass(xr, xi, tw_re, tw_im, h):
    """
    Run the decimation-in-frequency stages of half-lengths ``h`` and ``h / 2`` in one pass.

    The operations of :func:`_dif_single` for ``h`` then for ``h / 2``, on the four
    elements they combine, held in registers in between.
    """
    nfft, m = xr.shape
    q = h // 2
    for start in range(0, nfft, 2 * h):
        for k in range(q):
            e0 = start + k
            e1, e2, e3 = e0 + q, e0 + h, e0 + h + q
            wr0, wi0 = tw_re[h + k], tw_im[h + k]
            wr1, wi1 = tw_re[h + q + k], tw_im[h + q + k]
            vr, vi = tw_re[q + k], tw_im[q + k]
            for c in range(m):
                _dif4_store(xr, xi, e0, e1, e2, e3, c,
                            xr[e0, c], xi[e0, c], xr[e1, c], xi[e1, c],
                            xr[e2, c], xi[e2, c], xr[e3, c], xi[e3, c],
                            wr0, wi0, wr1, wi1, vr, vi)


@_jit
def _dit_single(xr, xi, tw_re, tw_im, h):
    """One decimation-in-time stage (inverse) of half-length ``h``, in place."""
    nfft, m = xr.shape
    for start in range(0, nfft, 2 * h):
        for k in range(h):
            i = start + k
            j = i + h
            wr, wi = tw_re[h + k], tw_im[h + k]
            for c in range(m):
                br = xr[j, c] * wr + xi[j, c] * wi
                bi = xi[j, c] * wr - xr[j, c] * wi
                ar, ai = xr[i, c], xi[i, c]
                xr[i, c] = ar + br
                xi[i, c] = ai + bi
                xr[j, c] = ar - br
                xi[j, c] = ai - bi


@_jit
def _dit_pass(xr, xi, tw_re, tw_im, h):
    """
    Run the decimation-in-time stages of half-lengths ``h`` and ``2 h`` in one pass.

    The operations of :func:`_dit_single` for ``h`` then for ``2 h``, on the four elements
    they combine, held in registers in between.
    """
    nfft, m = xr.shape
    for start in range(0, nfft, 4 * h):
        for k in range(h):
            e0 = start + k
            e1, e2, e3 = e0 + h, e0 + 2 * h, e0 + 3 * h
            wr0, wi0 = tw_re[h + k], tw_im[h + k]
            vr0, vi0 = tw_re[2 * h + k], tw_im[2 * h + k]
            vr1, vi1 = tw_re[3 * h + k], tw_im[3 * h + k]
            for c in range(m):
                # stage h: (e0, e1) and (e2, e3)
                ar, ai = xr[e0, c], xi[e0, c]
                br = xr[e1, c] * wr0 + xi[e1, c] * wi0
                bi = xi[e1, c] * wr0 - xr[e1, c] * wi0
                y0r, y0i, y1r, y1i = ar + br, ai + bi, ar - br, ai - bi
                ar, ai = xr[e2, c], xi[e2, c]
                br = xr[e3, c] * wr0 + xi[e3, c] * wi0
                bi = xi[e3, c] * wr0 - xr[e3, c] * wi0
                y2r, y2i, y3r, y3i = ar + br, ai + bi, ar - br, ai - bi
                # stage 2 h: (e0, e2) and (e1, e3)
                br = y2r * vr0 + y2i * vi0
                bi = y2i * vr0 - y2r * vi0
                xr[e0, c] = y0r + br
                xi[e0, c] = y0i + bi
                xr[e2, c] = y0r - br
                xi[e2, c] = y0i - bi
                br = y3r * vr1 + y3i * vi1
                bi = y3i * vr1 - y3r * vi1
                xr[e1, c] = y1r + br
                xi[e1, c] = y1i + bi
                xr[e3, c] = y1r - br
                xi[e3, c] = y1i - bi


@_jit
def _dif_first(cols, xr, xi, tw_re, tw_im, h):
    """
    :func:`_dif_pass` of half-length ``h = nfft / 2`` reading ``cols`` (zero past its rows).

    The same operations where all four elements are in ``cols``; where some are past its
    end, the terms that would add or subtract their zeros are left out.
    """
    n, m = cols.shape
    q = h // 2
    for k in range(q):
        e0 = k
        e1, e2, e3 = e0 + q, e0 + h, e0 + h + q
        wr0, wi0 = tw_re[h + k], tw_im[h + k]
        wr1, wi1 = tw_re[h + q + k], tw_im[h + q + k]
        vr, vi = tw_re[q + k], tw_im[q + k]
        in0, in1, in2, in3 = e0 < n, e1 < n, e2 < n, e3 < n
        for c in range(m):
            x0 = cols[e0, c] if in0 else 0j
            x1 = cols[e1, c] if in1 else 0j
            x2 = cols[e2, c] if in2 else 0j
            x3 = cols[e3, c] if in3 else 0j
            _dif4_store(xr, xi, e0, e1, e2, e3, c, x0.real, x0.imag, x1.real, x1.imag,
                        x2.real, x2.imag, x3.real, x3.imag, wr0, wi0, wr1, wi1, vr, vi)


@_jit
def _dit_last(xr, xi, tw_re, tw_im, r0, r1, out):
    """Run the last decimation-in-time stage (half-length ``nfft / 2``) into rows ``r0:r1``."""
    nfft, m = xr.shape
    h = nfft // 2
    for k in range(h):
        i = k
        j = k + h
        want_i = r0 <= i < r1
        want_j = r0 <= j < r1
        if not (want_i or want_j):
            continue
        wr, wi = tw_re[h + k], tw_im[h + k]
        for c in range(m):
            br = xr[j, c] * wr + xi[j, c] * wi
            bi = xi[j, c] * wr - xr[j, c] * wi
            ar, ai = xr[i, c], xi[i, c]
            if want_i:
                out[i - r0, c] = complex(ar + br, ai + bi)
            if want_j:
                out[j - r0, c] = complex(ar - br, ai - bi)


@_jit
def _project(out, u, uh):
    """``out`` with the span of the orthonormal columns ``u`` removed (``uh = u^H``)."""
    return out - u @ (uh @ out)


@_jit
def kink_basis(eg, wr):
    """
    Orthonormal basis of the kink columns ``eg`` and the data ``wr`` off their span.

    Gram-Schmidt, each column orthogonalised twice (to working precision); a column whose
    remainder is below ``1e-9`` of the largest column's norm adds nothing to the span and
    is dropped. Returns (u, u^H, projected data); ``u`` has no columns when ``eg`` is zero.
    """
    rows, p = eg.shape
    scale = 0.0
    for k in range(p):
        s = 0.0
        for i in range(rows):
            s += eg[i, k].real ** 2 + eg[i, k].imag ** 2
        scale = max(scale, np.sqrt(s))
    basis = np.empty((p, rows), dtype=np.complex128)     # u^H's conjugate, row by row
    keep = 0
    v = np.empty(rows, dtype=np.complex128)
    for k in range(p):
        for i in range(rows):
            v[i] = eg[i, k]
        for _ in range(2):
            for j in range(keep):
                z = 0.0j
                for i in range(rows):
                    z += basis[j, i].conjugate() * v[i]
                for i in range(rows):
                    v[i] -= z * basis[j, i]
        s = 0.0
        for i in range(rows):
            s += v[i].real ** 2 + v[i].imag ** 2
        s = np.sqrt(s)
        if s > 1e-9 * scale:
            for i in range(rows):
                basis[keep, i] = v[i] / s
            keep += 1
    u = np.ascontiguousarray(basis[:keep].T)
    uh = np.ascontiguousarray(basis[:keep].conj())
    w = _project(np.ascontiguousarray(wr).reshape((rows, 1)), u, uh)
    return u, uh, w[:, 0]


@_jit
def _chol_factor(g):
    """Cholesky factor ``low`` of Hermitian ``g`` (``g = low low^H``); (low, False) if not PD."""
    m = g.shape[0]
    low = np.zeros((m, m), dtype=np.complex128)
    for j in range(m):
        s = g[j, j].real
        for k in range(j):
            s -= abs(low[j, k]) ** 2
        if not s > 0.0:
            return low, False
        low[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            z = g[i, j]
            for k in range(j):
                z -= low[i, k] * low[j, k].conjugate()
            low[i, j] = z / low[j, j]
    return low, True


@_jit
def _forward(low, x):
    """Solve ``low y = x`` in place (lower triangular ``low``, every column of ``x``)."""
    m = low.shape[0]
    for c in range(x.shape[1]):
        for i in range(m):
            z = x[i, c]
            for k in range(i):
                z -= low[i, k] * x[k, c]
            x[i, c] = z / low[i, i]


@_jit
def _chol_apply(low, x):
    """Solve ``low low^H y = x`` in place (every column of ``x``)."""
    m = low.shape[0]
    _forward(low, x)
    for c in range(x.shape[1]):
        for i in range(m - 1, -1, -1):
            z = x[i, c]
            for k in range(i + 1, m):
                z -= low[k, i].conjugate() * x[k, c]
            x[i, c] = z / low[i, i].real


@_jit
def _chol_solve(g, b):
    """Solve ``g x = b`` for Hermitian ``g`` by Cholesky; (x, False) when not pos. def."""
    low, ok = _chol_factor(g)
    if not ok:
        return b, False
    x = b.copy()
    _chol_apply(low, x)
    return x, True


@_jit
def _gram(base, x):
    """``base^H x`` (the columns' inner products over the rows)."""
    return np.ascontiguousarray(base.conj().T) @ x


@_jit
def _normal(raw, r, u, uh, base, low):
    """
    Return the normal equations of the projected Jacobian from its unprojected ``raw``.

    ``J = P raw`` with ``P`` the projector off the kink basis ``u`` and the step columns
    ``base`` (orthogonal to ``u``; ``low`` the Cholesky factor of their Gram matrix):
    ``Re(J^H J) = Re(raw^H raw) - |u^H raw|^2 - |low^-1 base^H raw|^2`` and, the residual
    ``r`` being orthogonal to both, ``Re(J^H r) = Re(raw^H r)``. No projected copy of the
    Jacobian is formed. Returns (J^T J, J^T r, low^-1 base^H raw): the last projects a later
    residual (:func:`_jtr`).
    """
    m_r, npar = raw.shape
    js = np.empty((npar, 2 * m_r))
    rs = np.empty(2 * m_r)
    for i in range(m_r):
        for k in range(npar):
            js[k, i] = raw[i, k].real
            js[k, m_r + i] = raw[i, k].imag
        rs[i] = r[i].real
        rs[m_r + i] = r[i].imag
    jtj = js @ js.T
    jtr = js @ rs
    if u.shape[1] > 0:
        tu = uh @ raw
        jtj -= (np.ascontiguousarray(tu.conj().T) @ tu).real
    tb = _gram(base, raw)
    _forward(low, tb)
    jtj -= (np.ascontiguousarray(tb.conj().T) @ tb).real
    return jtj, jtr, tb


@_jit
def _jtr(raw, tb, base, low, r):
    """``Re(J^H r)`` of the Jacobian of :func:`_normal` for a residual ``r`` off ``u`` only."""
    m_r = raw.shape[0]
    rc = np.ascontiguousarray(r).reshape((m_r, 1))
    out = _gram(raw, rc)
    tr = _gram(base, rc)
    _forward(low, tr)
    out -= np.ascontiguousarray(tb.conj().T) @ tr
    return np.ascontiguousarray(out[:, 0].real)


@_jit
def _state(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh):
    """
    Residual for shape ``c`` and drift ``a``, the step amplitudes solved exactly.

    Returns (rss, residual, q, base, low, phi, ph): ``base`` spans the step columns and
    ``low`` is the Cholesky factor of its Gram matrix (``base = aq``; or the orthonormal
    ``qq`` of a QR and the identity when the Gram matrix is not positive definite).
    """
    n, nh = h.shape
    nc, na = c.size, a.size
    ph = np.empty(n, dtype=np.complex128)
    phi = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(na):
            s += pd[i, k] * a[k]
        ph[i] = np.exp(1j * s)
        s = 0.0
        for k in range(nc):
            s += bm[i, k] * c[k]
        phi[i] = s
    cols = np.empty((n, nh), dtype=np.complex128)
    for i in range(n):
        v = phi[i] * ph[i]
        for k in range(nh):
            cols[i, k] = v * h[i, k]
    aq = g_rows(cols, gain, tw_re, tw_im, r0, r1, u, uh)
    rows = aq.shape[0]
    low, ok = _chol_factor(_gram(aq, aq))
    if ok:
        # the few step columns' Gram matrix is positive definite: normal equations
        q = _gram(aq, wr.reshape((rows, 1)))
        _chol_apply(low, q)
        q = np.ascontiguousarray(q[:, 0])
        base, coef = aq, q
    else:
        qq, rq = np.linalg.qr(aq)
        base = np.ascontiguousarray(qq)
        low = np.eye(base.shape[1], dtype=np.complex128)
        coef = np.ascontiguousarray(_gram(base, wr.reshape((rows, 1)))[:, 0])
        eps = np.finfo(np.float64).eps * max(rq.shape[0], rq.shape[1])
        q = np.linalg.lstsq(rq, coef, rcond=eps)[0]
    r = wr - base @ coef
    rss = 0.0
    for i in range(rows):
        rss += r[i].real ** 2 + r[i].imag ** 2
    return rss, r, q, base, low, phi, ph


@_jit
def _damped_step(jtj, jtr, d, lam):
    """
    Return the Levenberg-Marquardt step and the reduction its linear model predicts.

    ``(J^T J + lam D) delta = J^T r``; the predicted reduction of the residual energy is
    ``delta . (J^T r + lam D delta)``. (delta, predicted, False) when the damped matrix is
    not positive definite.
    """
    npar = jtr.size
    damped = jtj.astype(np.complex128)
    for k in range(npar):
        damped[k, k] += lam * d[k]
    sol, ok = _chol_solve(damped, jtr.astype(np.complex128).reshape((npar, 1)))
    delta = sol[:, 0].real.copy()
    pred = 0.0
    for k in range(npar):
        pred += delta[k] * (jtr[k] + lam * d[k] * delta[k])
    return delta, pred, ok


@_jit
def refine_kernel(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh, iters, tol):
    """Levenberg-Marquardt of :meth:`.model.StepMode.refine`; (c, a, q, rss, residual, columns)."""
    n, nh = h.shape
    nc, na = c.size, a.size
    npar = nc + na
    rss, r, q, base, low, phi, ph = _state(c, a, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh)
    n_cols = nh                 # columns through G: the work of the refinement
    lam, nu_lam = 1e-3, 2.0
    cols = np.empty((n, npar), dtype=np.complex128)
    for _ in range(iters):
        for i in range(n):
            bq = 0.0j
            for k in range(nh):
                bq += h[i, k] * q[k]
            bq *= ph[i]
            for j in range(nc):
                cols[i, j] = bm[i, j] * bq
            v = 1j * phi[i] * bq
            for j in range(na):
                cols[i, nc + j] = v * pd[i, j]
        raw = g_rows(cols, gain, tw_re, tw_im, r0, r1, u[:, :0], uh[:0])
        n_cols += npar
        jtj, jtr, tb = _normal(raw, r, u, uh, base, low)
        base_j, low_j = base, low
        d = np.empty(npar)
        for k in range(npar):
            d[k] = jtj[k, k] if jtj[k, k] > 0 else 1.0
        improved = False
        rho = 0.0
        for _t in range(8):
            delta, pred, ok = _damped_step(jtj, jtr, d, lam)
            if not ok:
                lam *= nu_lam
                nu_lam *= 2.0
                continue
            # reduction the linear model predicts: below the tolerance, no trial of this
            # or a larger damping can lower the residual by more
            if not pred > tol * rss:
                break
            c1 = c + delta[:nc]
            a1 = a + delta[nc:]
            got = _state(c1, a1, wr, h, bm, pd, gain, tw_re, tw_im, r0, r1, u, uh)
            n_cols += nh
            if got[0] < rss:
                rho = (rss - got[0]) / pred if pred > 0 else 1.0
                improved = rss - got[0] > tol * rss
                c, a = c1, a1
                rss, r, q, base, low, phi, ph = got
                lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-9)
                nu_lam = 2.0
                break
            lam *= nu_lam
            nu_lam *= 2.0
        if not improved:
            break
        if rho < GOOD_MODEL:
            continue
        # the linear model predicted this step well: the next step predicted with this
        # Jacobian from the new residual; below the tolerance the fit has converged (no
        # new Jacobian for the last iteration)
        _, pred, ok = _damped_step(jtj, _jtr(raw, tb, base_j, low_j, r), d, lam)
        if ok and not pred > tol * rss:
            break
    return c, a, q, rss, r, n_cols
