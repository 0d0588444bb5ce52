"""
Compiled Newmark (average acceleration) step of a banded bridge coupled with vehicles.

The bridge's effective matrix ``A = K + (2/dt) C + (4/dt^2) M`` is constant, banded
(half-bandwidth 3 for Hermite beam elements) and Cholesky-factorised once. The vehicles
are linear systems of their own (mass, damping and stiffness matrices, block-diagonal
over the vehicles) joined to the deck only through contact springs and dampers ``k_j,
c_j`` between vehicle DOF ``p_j`` and the contact point ``N_j u + r_j``. Condensing the
vehicle DOFs out of each step leaves ``A + U E U^T``: ``U`` holds the Hermite rows
``N_j`` of the contacts on the deck and ``E = S - S P D^-1 P^T S`` (``S = diag(k_j + (2/dt)
c_j)``, ``D`` the vehicles' own effective matrix with the contact springs) is constant,
so each step costs one banded solve plus a low-rank Woodbury correction whose rank is
the number of contacts on the deck. The vehicle DOFs follow from ``q = D^-1 (r_v + P^T
S N u)``.

Array layout: ``bridge = (mrows, krows, fwd, bwd, dinv, ainv, alpha, beta)`` (row bands
of ``M`` and ``K``, Cholesky substitution rows, dense ``A^-1`` or an empty array, Rayleigh
coefficients); ``veh = (vm, vc, vdinv, blo, bhi, pdof, kt, ct, wload, emat)`` (vehicle
mass and damping, ``D^-1``, each DOF's block bounds, contact DOF, contact stiffness and
damping, static contact load, ``E``); ``contact = (dofs, shp, road, road_v)`` with free
DOF indices (-1 constrained) and shape values (N, w, 4) and road elevation/velocity
(N, w).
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
def _bridge_load(bridge, dt, u, v, a, hb, xp, hp, rb):
    # Effective bridge load M (c0 u + c2 v + a + alpha h) + beta K h, h = c1 u + v.
    mrows, krows = bridge[0], bridge[1]
    alpha, beta = bridge[6], bridge[7]
    c0, c1, c2 = 4.0 / (dt * dt), 2.0 / dt, 4.0 / dt
    for m in range(u.size):
        h = c1 * u[m] + v[m]
        hb[m] = h
        xp[m + 3] = c0 * u[m] + c2 * v[m] + a[m] + alpha * h
        hp[m + 3] = beta * h
    _band_matvec2(mrows, xp, krows, hp, beta != 0.0, rb)


@_jit
def _blockmat(mat, blo, bhi, x, out, accumulate):
    # out (+)= mat @ x for a block-diagonal mat (DOF r couples with blo[r]..bhi[r]-1).
    for r in range(x.size):
        s = 0.0
        for c in range(blo[r], bhi[r]):
            s += mat[r, c] * x[c]
        out[r] = out[r] + s if accumulate else s


@_jit
def _vehicle_load(veh, contact, i, dt, hb, q, qd, qdd, rv, xq, gj, on):
    # Vehicle right-hand side rv and the known part gj of each contact force on the deck.
    vm, vc, blo, bhi = veh[0], veh[1], veh[3], veh[4]
    pdof, kt, ct, wload = veh[5], veh[6], veh[7], veh[8]
    dofs, shp, road, road_v = contact
    c0, c1, c2 = 4.0 / (dt * dt), 2.0 / dt, 4.0 / dt
    for r in range(q.size):
        xq[r] = c0 * q[r] + c2 * qd[r] + qdd[r]
    _blockmat(vm, blo, bhi, xq, rv, False)
    for r in range(q.size):
        xq[r] = c1 * q[r] + qd[r]
    _blockmat(vc, blo, bhi, xq, rv, True)
    for j in range(pdof.size):
        nth = 0.0
        on[j] = False
        for k in range(4):
            d = dofs[i, j, k]
            if d >= 0 and shp[i, j, k] != 0.0:
                nth += shp[i, j, k] * hb[d]
                on[j] = True
        p = pdof[j]
        hq = c1 * q[p] + qd[p]
        rv[p] += ct[j] * (hq - nth) + kt[j] * road[i, j] + ct[j] * road_v[i, j]
        gj[j] = (ct[j] * (nth - hq) - wload[j] - kt[j] * road[i, j]
                 - ct[j] * road_v[i, j])


@_jit
def _contact_forces(veh, contact, i, dt, rv, xq, gj, on, rb, act):
    # Add the condensed contact forces to the bridge load; list the contacts on the deck.
    vdinv, blo, bhi = veh[2], veh[3], veh[4]
    pdof, kt, ct, emat = veh[5], veh[6], veh[7], veh[9]
    dofs, shp = contact[0], contact[1]
    c1 = 2.0 / dt
    _blockmat(vdinv, blo, bhi, rv, xq, False)
    nact = 0
    for j in range(pdof.size):
        if on[j]:
            fj = gj[j] + (kt[j] + c1 * ct[j]) * xq[pdof[j]]
            for k in range(4):
                d = dofs[i, j, k]
                if d >= 0:
                    rb[d] += shp[i, j, k] * fj
            if emat[j, j] > 0.0:
                act[nact] = j
                nact += 1
    return nact


@_jit
def _contact_columns(bridge, contact, i, act, nact, e, yp, z):
    # Z = A^-1 U for the active contacts (rows of the dense inverse, or banded solves).
    fwd, bwd, dinv, ainv = bridge[2], bridge[3], bridge[4], bridge[5]
    dofs, shp = contact[0], contact[1]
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
                d = dofs[i, j, k]
                if d >= 0:
                    e[d] += shp[i, j, k]
            _band_solve(fwd, bwd, dinv, e, yp, z[p])
            for k in range(4):
                d = dofs[i, j, k]
                if d >= 0:
                    e[d] = 0.0


@_jit
def _row_dot(dofs, shp, i, j, x):
    # N_j x for contact j at step i.
    t = 0.0
    for k in range(4):
        d = dofs[i, j, k]
        if d >= 0:
            t += shp[i, j, k] * x[d]
    return t


@_jit
def _woodbury(emat, contact, i, act, nact, z, yb, tmat, smat, ya, gam):
    # (A + U E U^T)^-1 b = y - Z (I + E_aa U^T Z)^-1 E_aa U^T y with y = A^-1 b, Z = A^-1 U.
    dofs, shp = contact[0], contact[1]
    for p in range(nact):
        ya[p] = _row_dot(dofs, shp, i, act[p], yb)
        for r in range(nact):
            tmat[p, r] = _row_dot(dofs, shp, i, act[p], z[r])
    for p in range(nact):
        t = 0.0
        for r in range(nact):
            t += emat[act[p], act[r]] * ya[r]
        gam[p] = t
        for r in range(nact):
            t = 1.0 if p == r else 0.0
            for s in range(nact):
                t += emat[act[p], act[s]] * tmat[s, r]
            smat[p, r] = t
    if nact == 1:
        gam[0] = gam[0] / smat[0, 0]
    else:
        _small_solve(smat, gam, nact)
    for p in range(nact):
        gp = gam[p]
        for m in range(yb.size):
            yb[m] -= z[p, m] * gp


@_jit
def _advance(x, xv, xa, xn, dt):
    # Newmark average-acceleration update of displacement, velocity and acceleration.
    c0, c2 = 4.0 / (dt * dt), 4.0 / dt
    for m in range(x.size):
        an = c0 * (xn[m] - x[m]) - c2 * xv[m] - xa[m]
        xv[m] += 0.5 * dt * (xa[m] + an)
        xa[m] = an
        x[m] = xn[m]


@_jit
def _vehicle_step(veh, contact, i, dt, u, rv, xq, q, qd, qdd):
    # q_{n+1} = D^-1 (r_v + P^T S N u_{n+1}), then the Newmark update of the vehicles.
    vdinv, blo, bhi = veh[2], veh[3], veh[4]
    pdof, kt, ct = veh[5], veh[6], veh[7]
    c1 = 2.0 / dt
    for j in range(pdof.size):
        cu = _row_dot(contact[0], contact[1], i, j, u)
        rv[pdof[j]] += (kt[j] + c1 * ct[j]) * cu
    _blockmat(vdinv, blo, bhi, rv, xq, False)
    _advance(q, qd, qdd, xq, dt)


@_jit
def _record(veh, contact, i, g, u, v, q, qd, qdd, rec, outs):
    # Store vehicle DOFs, contact displacement/force (+ down) and nodal bridge motion.
    pdof, kt, ct, wload = veh[5], veh[6], veh[7], veh[8]
    dofs, shp, road, road_v = contact
    out_q, out_qd, out_qdd, out_c, out_f, out_b = outs
    for r in range(q.size):
        out_q[i, r] = q[r]
        out_qd[i, r] = qd[r]
        out_qdd[i, r] = qdd[r]
    for j in range(pdof.size):
        cu = _row_dot(dofs, shp, i, j, u)
        cv = _row_dot(dofs, shp, i, j, v)
        p = pdof[j]
        out_c[i, j] = cu + road[i, j]
        out_f[i, j] = (wload[j] - kt[j] * (q[p] - cu - road[i, j])
                       - ct[j] * (qd[p] - cv - road_v[i, j]))
    if out_b.shape[0] == out_q.shape[0]:
        for r in range(rec.size):
            out_b[i, r] = u[rec[r]] if rec[r] >= 0 else 0.0


@_jit
def newmark_kernel(bridge, veh, contact, fext, fidx, g, dt, state, rec, outs):
    """Integrate all steps in place (see the module docstring for the array layout)."""
    u, v, a, q, qd, qdd = state
    n_steps, nw = contact[0].shape[0], contact[0].shape[1]
    n, nq = u.size, q.size
    fwd, bwd, dinv = bridge[2], bridge[3], bridge[4]
    hb, rb, e = np.empty(n), np.empty(n), np.zeros(n)
    xp, hp = np.zeros(n + 6), np.zeros(n + 6)
    yp, yb = np.zeros(n + 3), np.zeros(n + 3)
    z = np.zeros((nw, n + 3))
    rv, xq, gj = np.empty(nq), np.empty(nq), np.empty(nw)
    on = np.zeros(nw, np.bool_)
    act = np.empty(nw, np.int64)
    tmat, smat = np.empty((nw, nw)), np.empty((nw, nw))
    ya, gam = np.empty(nw), np.empty(nw)
    for i in range(n_steps):
        if i > 0:
            _bridge_load(bridge, dt, u, v, a, hb, xp, hp, rb)
            if fext.shape[0] == n_steps:
                for r in range(fidx.size):
                    rb[fidx[r]] += fext[i, r]
            _vehicle_load(veh, contact, i, dt, hb, q, qd, qdd, rv, xq, gj, on)
            nact = _contact_forces(veh, contact, i, dt, rv, xq, gj, on, rb, act)
            _band_solve(fwd, bwd, dinv, rb, yp, yb)
            if nact > 0:
                _contact_columns(bridge, contact, i, act, nact, e, yp, z)
                _woodbury(veh[9], contact, i, act, nact, z, yb, tmat, smat, ya, gam)
            _advance(u, v, a, yb, dt)
            _vehicle_step(veh, contact, i, dt, u, rv, xq, q, qd, qdd)
        _record(veh, contact, i, g, u, v, q, qd, qdd, rec, outs)
