"""
Compiled Newmark (average acceleration) step of a banded bridge coupled with vehicles.

The bridge's effective matrix ``A = K + (2/dt) C + (4/dt^2) M`` is constant, banded
(half-bandwidth 3 for Hermite beam elements) and Cholesky-factorised once. The vehicles
are linear systems of their own (mass, damping and stiffness matrices, block-diagonal
over the vehicles) joined to the deck only through contact springs and dampers ``k_j,
c_j`` between vehicle DOF ``p_j`` and the contact point ``N_j u + r_j``. Condensing the
vehicle DOFs out of each step leaves ``A + U E V^T``: ``U`` holds the Hermite rows
``N_j`` of the contacts on the deck, ``V`` the rows ``B_j = N_j + (c_j / s_j) v_j N_j'``
of the deck motion the vehicles feel (the damper acts on the convective rate ``v_j N_j'
u`` too, ``N_j'`` the slope row; ``B = N`` for undamped contacts) and ``E = S - S P D^-1
P^T S`` (``S = diag(s_j)``, ``s_j = k_j + (2/dt) c_j``, ``D`` the vehicles' own effective
matrix with the contact springs) is constant, so each step costs one banded solve plus
a general (non-symmetric) low-rank Woodbury correction whose rank is the number of
contacts on the deck. The vehicle DOFs follow from ``q = D^-1 (r_v + P^T S B u)``.

Array layout: ``bridge = (mrows, krows, fwd, bwd, dinv, ainv, alpha, beta)`` (row bands
of ``M`` and ``K``, Cholesky substitution rows, dense ``A^-1`` or an empty array, Rayleigh
coefficients); ``veh = (vm, vc, vdinv, vdiag, blo, bhi, pdof, kt, ct, wload, emat)``
(vehicle mass and damping, ``D^-1``, ``D`` of one-DOF blocks (divided by, as the paper's
sprung mass always was; 1 elsewhere), each DOF's block bounds, contact DOF, contact stiffness and
damping, static contact load, ``E``); ``contact = (dofs, shp, bsh, conv, road, road_v)``
with free DOF indices (-1 constrained), shape values ``N``, rows ``B`` and convective rows
``v N'`` (N, w, 4) and road elevation/velocity (N, w).
"""
import numpy as np

from driveby_common.compiled import jit as _jit


def band_rows(sb):
    """
    Return the row-wise band (n, 7) of a symmetric matrix given in lower storage (4, n).

    Parameters
    ----------
    sb : numpy.ndarray (4, n)
        Lower band storage (``scipy.linalg`` convention).

    Returns
    -------
    numpy.ndarray (n, 7)
        ``rows[i, 3 + k] = A[i, i + k]`` for k = -3..3 (zero outside the matrix).

    """
    n = sb.shape[1]
    rows = np.zeros((n, 7))
    rows[:, 3] = sb[0]
    for k in range(1, 4):
        rows[:n - k, 3 + k] = sb[k, :n - k]
        rows[k:, 3 - k] = sb[k, :n - k]
    return rows


def cholesky_rows(cb):
    """
    Return forward/backward substitution coefficients of a lower Cholesky band (4, n).

    Parameters
    ----------
    cb : numpy.ndarray (4, n)
        Lower Cholesky factor in band storage.

    Returns
    -------
    fwd, bwd, inv_diag : numpy.ndarray
        ``fwd[i, k] = L[i, i - k]`` and ``bwd[i, k] = L[i + k, i]`` (k = 1..3, zero
        outside), ``inv_diag[i] = 1 / L[i, i]``.

    """
    n = cb.shape[1]
    fwd = np.zeros((n, 4))
    bwd = np.zeros((n, 4))
    for k in range(1, 4):
        fwd[k:, k] = cb[k, :n - k]
        bwd[:n - k, k] = cb[k, :n - k]
    return fwd, bwd, 1.0 / cb[0]


@_jit
def _band_matvec2(mrows, xp, krows, hp, use_k, out):
    # out = M x + K h for row-banded M, K; xp, hp padded by 3 zeros on both sides.
    n = out.size
    for i in range(n):
        s = 0.0
        for k in range(7):
            s += mrows[i, k] * xp[i + k]
        if use_k:
            for k in range(7):
                s += krows[i, k] * hp[i + k]
        out[i] = s


@_jit
def _band_solve(fwd, bwd, dinv, b, yp, xb):
    # Solve L L^T x = b. Work vector yp (n + 3) has yp[:3] = 0; the solution goes to
    # xb[:n] with xb[n:n + 3] = 0 (padding, never written).
    n = b.size
    for i in range(n):
        s = b[i] - fwd[i, 3] * yp[i] - fwd[i, 2] * yp[i + 1]
        s -= fwd[i, 1] * yp[i + 2]
        yp[i + 3] = s * dinv[i]
    for i in range(n - 1, -1, -1):
        s = yp[i + 3] - bwd[i, 3] * xb[i + 3] - bwd[i, 2] * xb[i + 2]
        s -= bwd[i, 1] * xb[i + 1]
        xb[i] = s * dinv[i]


@_jit
def _small_solve(s, rhs, w):
    # Gaussian elimination with partial pivoting on the leading w x w block (in place).
    for c in range(w):
        p = c
        for r in range(c + 1, w):
            if abs(s[r, c]) > abs(s[p, c]):
                p = r
        if p != c:
            for k in range(w):
                tmp = s[c, k]
                s[c, k] = s[p, k]
                s[p, k] = tmp
            tmp = rhs[c]
            rhs[c] = rhs[p]
            rhs[p] = tmp
        for r in range(c + 1, w):
            f = s[r, c] / s[c, c]
            for k in range(c, w):
                s[r, k] -= f * s[c, k]
            rhs[r] -= f * rhs[c]
    for c in range(w - 1, -1, -1):
        t = rhs[c]
        for k in range(c + 1, w):
            t -= s[c, k] * rhs[k]
        rhs[c] = t / s[c, c]


@_jit
def _columns(dofs, shp, i, act, nact, bridge, e, yp, z):
    # Z = A^-1 U for the active contacts: rows of the dense inverse, or one banded solve
    # per contact (large models).
    fwd, bwd, dinv, ainv = bridge[2], bridge[3], bridge[4], bridge[5]
    n = e.size
    for p in range(nact):
        j = act[p]
        if ainv.shape[0] == n:
            for m in range(n):
                z[p, m] = 0.0
            for k in range(4):
                d = dofs[i, j, k]
                if d >= 0:
                    w = shp[i, j, k]
                    for m in range(n):
                        z[p, m] += w * ainv[d, m]
        else:
            for k in range(4):
                if dofs[i, j, k] >= 0:
                    e[dofs[i, j, k]] += shp[i, j, k]
            _band_solve(fwd, bwd, dinv, e, yp, z[p])
            for k in range(4):
                if dofs[i, j, k] >= 0:
                    e[dofs[i, j, k]] = 0.0


@_jit
def _capacitance(emat, act, nact, tmat, smat, gam, ya):
    # Woodbury weights in place: gam = U^T y in, (E_aa^-1 + U^T Z)^-1 U^T y out. With E_aa
    # diagonal (independent sprung masses) that capacitance matrix is formed directly;
    # otherwise (I + E_aa U^T Z) g = E_aa U^T y is solved, which needs no inverse of E_aa.
    diag = True
    for p in range(nact):
        for r in range(nact):
            if p != r and emat[act[p], act[r]] != 0.0:
                diag = False
    for p in range(nact):
        ya[p] = gam[p]
        for r in range(nact):
            if diag:
                smat[p, r] = tmat[p, r]
            else:
                smat[p, r] = 1.0 if p == r else 0.0
                for s in range(nact):
                    smat[p, r] += emat[act[p], act[s]] * tmat[s, r]
        if diag:
            smat[p, p] += 1.0 / emat[act[p], act[p]]
    if not diag:
        for p in range(nact):
            gam[p] = 0.0
            for r in range(nact):
                gam[p] += emat[act[p], act[r]] * ya[r]
    if nact == 1:
        gam[0] = gam[0] / smat[0, 0]
    else:
        _small_solve(smat, gam, nact)


@_jit
def newmark_kernel(bridge, veh, contact, fext, fidx, dt, state, rec, outs):
    """Integrate all steps in place (see the module docstring for the array layout)."""
    # One loop body on purpose (a numba kernel may reach 120 lines): a call of a helper
    # that takes a dozen arrays costs ~0.2 us (reference counts), ~40 % of a step.
    mrows, krows, fwd, bwd, dinv, ainv, alpha, beta = bridge
    vm, vc, vdinv, vdiag, blo, bhi, pdof, kt, ct, wload, emat = veh
    dofs, shp, bsh, conv, road, road_v = contact
    u, v, a, q, qd, qdd = state
    out_q, out_qd, out_qdd, out_c, out_f, out_b = outs
    n_steps, nw, n, nq = dofs.shape[0], dofs.shape[1], u.size, q.size
    c0, c1, c2 = 4.0 / (dt * dt), 2.0 / dt, 4.0 / dt
    hb, rb, e = np.empty(n), np.empty(n), np.zeros(n)
    xp, hp, yp, yb = np.zeros(n + 6), np.zeros(n + 6), np.zeros(n + 3), np.zeros(n + 3)
    z = np.zeros((nw, n + 3))
    rv, xq, gj, sv = np.empty(nq), np.empty(nq), np.empty(nw), kt + c1 * ct
    on, act = np.zeros(nw, np.bool_), np.empty(nw, np.int64)
    tmat, smat, gam, ya = np.empty((nw, nw)), np.empty((nw, nw)), np.empty(nw), np.empty(nw)
    nrec = rec.size if out_b.shape[0] == n_steps else 0
    for i in range(n_steps):
        if i > 0:
            # Bridge load M (c0 u + c2 v + a + alpha h) + beta K h, h = c1 u + v.
            for m in range(n):
                hb[m] = c1 * u[m] + v[m]
                xp[m + 3] = c0 * u[m] + c2 * v[m] + a[m] + alpha * hb[m]
                hp[m + 3] = beta * hb[m]
            _band_matvec2(mrows, xp, krows, hp, beta != 0.0, rb)
            if fext.shape[0] == n_steps:
                for r in range(fidx.size):
                    rb[fidx[r]] += fext[i, r]
            # Vehicle load r_v, the known part g_j of each contact force, contacts on deck.
            for r in range(nq):
                rv[r] = 0.0
                for cc in range(blo[r], bhi[r]):
                    rv[r] += (vm[r, cc] * (c0 * q[cc] + c2 * qd[cc] + qdd[cc])
                              + vc[r, cc] * (c1 * q[cc] + qd[cc]))
            for j in range(nw):
                nth = 0.0
                on[j] = False
                for k in range(4):
                    d = dofs[i, j, k]
                    if d >= 0 and (shp[i, j, k] != 0.0 or bsh[i, j, k] != 0.0):
                        nth += shp[i, j, k] * hb[d]
                        on[j] = True
                p = pdof[j]
                hq = c1 * q[p] + qd[p]
                rv[p] = rv[p] + ct[j] * (hq - nth) + kt[j] * road[i, j] + ct[j] * road_v[i, j]
                gj[j] = ct[j] * (nth - hq) - wload[j] - kt[j] * road[i, j] - ct[j] * road_v[i, j]
            for r in range(nq):
                if bhi[r] - blo[r] == 1:  # divided below, (s r_v) / d as a sprung mass is
                    xq[r] = rv[r]
                else:
                    xq[r] = 0.0
                    for cc in range(blo[r], bhi[r]):
                        xq[r] += vdinv[r, cc] * rv[cc]
            # Condensed contact forces g_j + s_j (D^-1 r_v)_pj on the deck; banded solve.
            nact = 0
            for j in range(nw):
                if on[j]:
                    for k in range(4):
                        if dofs[i, j, k] >= 0:
                            rb[dofs[i, j, k]] += shp[i, j, k] * (
                                gj[j] + sv[j] * xq[pdof[j]] / vdiag[pdof[j]])
                    if emat[j, j] > 0.0:
                        act[nact] = j
                        nact += 1
            _band_solve(fwd, bwd, dinv, rb, yp, yb)
            if nact > 0:
                # Woodbury: y -= Z (I + E_aa V^T Z)^-1 E_aa V^T y with Z = A^-1 U.
                _columns(dofs, shp, i, act, nact, bridge, e, yp, z)
                for p in range(nact):
                    gam[p] = 0.0
                    tmat[p, :nact] = 0.0
                    for k in range(4):
                        d = dofs[i, act[p], k]
                        if d >= 0:
                            gam[p] += bsh[i, act[p], k] * yb[d]
                            for r in range(nact):
                                tmat[p, r] += bsh[i, act[p], k] * z[r, d]
                if nact == 1:  # the common case, without a call
                    gam[0] = gam[0] / (tmat[0, 0] + 1.0 / emat[act[0], act[0]])
                else:
                    _capacitance(emat, act, nact, tmat, smat, gam, ya)
                for p in range(nact):
                    for m in range(n):
                        yb[m] -= z[p, m] * gam[p]
            for m in range(n):
                an = c0 * (yb[m] - u[m]) - c2 * v[m] - a[m]
                v[m] += 0.5 * dt * (a[m] + an)
                a[m] = an
                u[m] = yb[m]
        # Deck motion N u, its total rate N u' + v N' u under the contacts and B u; vehicle
        # q = D^-1 (r_v + P^T S B u); outputs.
        for j in range(nw):
            ya[j], gj[j], gam[j] = 0.0, 0.0, 0.0
            for k in range(4):
                d = dofs[i, j, k]
                if d >= 0:
                    ya[j] += shp[i, j, k] * u[d]
                    gj[j] += shp[i, j, k] * v[d] + conv[i, j, k] * u[d]
                    gam[j] += bsh[i, j, k] * u[d]
            out_c[i, j] = ya[j] + road[i, j]
            if i > 0:
                rv[pdof[j]] += sv[j] * gam[j]
        for r in range(nq):
            if i > 0:
                xn = rv[r] / vdiag[r] if bhi[r] - blo[r] == 1 else 0.0
                for cc in range(blo[r], bhi[r] if bhi[r] - blo[r] > 1 else blo[r]):
                    xn += vdinv[r, cc] * rv[cc]
                an = c0 * (xn - q[r]) - c2 * qd[r] - qdd[r]
                qd[r] += 0.5 * dt * (qdd[r] + an)
                qdd[r], q[r] = an, xn
            out_q[i, r], out_qd[i, r], out_qdd[i, r] = q[r], qd[r], qdd[r]
        for j in range(nw):
            p = pdof[j]
            out_f[i, j] = (wload[j] - kt[j] * (q[p] - ya[j] - road[i, j])
                           - ct[j] * (qd[p] - gj[j] - road_v[i, j]))
        for r in range(nrec):
            out_b[i, r] = u[rec[r]] if rec[r] >= 0 else 0.0
