"""
Coupled vehicle-bridge time integration (Newmark average acceleration).

Equations (vertical displacements positive up; ``N_j`` the Hermite shape-function row of
wheel j at its chainage, zero off the bridge; ``r_j`` road elevation under wheel j):

    M u'' + C u' + K u = sum_j N_j f_j + f_ext(t)
    m_j q_j'' + c_j (q_j' - N_j u' - r_j') + k_j (q_j - N_j u - r_j) = 0
    f_j = -m_j g + k_j (q_j - N_j u - r_j) + c_j (q_j' - N_j u' - r_j')

``q_j`` is the absolute vertical displacement of sprung mass j from its static
equilibrium on a rigid, smooth road. The damper acts on the bridge velocity under the
wheel (the convective term ``v du/dx`` is neglected; it vanishes for undamped vehicles).
The wheels are massless and never lose contact (``contact_force_n`` may turn negative).
``f_ext`` holds optional nodal forces, e.g. the ambient deck load of
:func:`ambient_forces`.

Each step solves the full coupled system at ``t_{n+1}`` with Newmark's average
acceleration rule (gamma = 1/2, beta = 1/4). The fast path (numba) condenses each
vehicle DOF into a rank-one correction ``eps_j N_j N_j^T`` of the constant, banded
effective bridge matrix ``A = K + (2/dt) C + (4/dt^2) M``, which is Cholesky-factorised
once; the corrections are applied with the Woodbury identity. ``reference=True`` solves
the same equations with dense matrices assembled at every step (slow; for tests).
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.optimize

from bridge_sim.beam import BeamModel
from bridge_sim.errors import SimulationError
from bridge_sim.roughness import RoadProfile
from bridge_sim.traffic import draw_stream, draw_traffic
from driveby_common.compiled import jit as _jit


ROUGHNESS_STREAM = 1
TRAFFIC_STREAM = 2
AMBIENT_STREAM = 3
STREAM_STREAM = 4


class CoupledState(NamedTuple):
    """
    State of the coupled system: bridge free DOFs ``u, v, a``; wheels ``q, qd, qdd``.

    Accelerations may be ``None`` in an initial state; they are then computed from the
    equations of motion.
    """

    u: np.ndarray
    v: np.ndarray
    a: np.ndarray | None
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray | None


class CoupledResponse(NamedTuple):
    """
    Histories (N steps, w wheels) returned by :func:`integrate`.

    ``q, qd, qdd`` sprung-mass motion; ``contact_disp_m`` road + bridge under each wheel;
    ``contact_force_n`` force of each wheel on the deck, positive downward (compression,
    ``m g`` at rest); ``bridge_disp_m`` (N, n_nodes) nodal vertical displacement or
    ``None``; ``final`` the state at the last step.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    contact_disp_m: np.ndarray
    contact_force_n: np.ndarray
    bridge_disp_m: np.ndarray | None
    final: CoupledState


def _band_rows(sb):
    """Row-wise band (n, 7) of a symmetric matrix given in lower storage (4, n)."""
    n = sb.shape[1]
    rows = np.zeros((n, 7))
    rows[:, 3] = sb[0]
    for k in range(1, 4):
        rows[:n - k, 3 + k] = sb[k, :n - k]
        rows[k:, 3 - k] = sb[k, :n - k]
    return rows


def _cholesky_rows(cb):
    """
    Forward/backward substitution coefficients from a lower Cholesky band (4, n).

    ``fwd[i, k] = L[i, i - k]`` and ``bwd[i, k] = L[i + k, i]`` (k = 1..3, zero outside),
    ``inv_diag[i] = 1 / L[i, i]``.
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
def _newmark_kernel(mrows, krows, fwd, bwd, dinv, ainv, alpha, beta, dofs, shp, mass, stiff,
                    damp, road, road_v, g, dt, fext, fidx, u, v, a, q, qd, qdd, rec, out_q,
                    out_qd, out_qdd, out_c, out_f, out_b):
    n_steps = dofs.shape[0]
    nw = mass.size
    n = u.size
    use_inv = ainv.shape[0] == n
    use_k = beta != 0.0
    c0 = 4.0 / (dt * dt)
    c1 = 2.0 / dt
    c2 = 4.0 / dt
    hb = np.empty(n)
    xp = np.zeros(n + 6)
    hp = np.zeros(n + 6)
    rb = np.empty(n)
    yp = np.zeros(n + 3)
    yb = np.zeros(n + 3)
    z = np.zeros((nw, n + 3))
    e = np.zeros(n)
    rq = np.empty(nw)
    sv = np.empty(nw)
    dv = np.empty(nw)
    eps = np.empty(nw)
    act = np.empty(nw, np.int64)
    smat = np.empty((nw, nw))
    gam = np.empty(nw)
    for j in range(nw):
        sv[j] = stiff[j] + c1 * damp[j]
        dv[j] = sv[j] + c0 * mass[j]
        eps[j] = sv[j] - sv[j] * sv[j] / dv[j]
    nrec = rec.size if out_b.shape[0] == n_steps else 0
    for i in range(n_steps):
        if i > 0:
            # Effective load: M (c0 u + c2 v + a + alpha h) + beta K h, h = c1 u + v.
            for m in range(n):
                h = c1 * u[m] + v[m]
                hb[m] = h
                xp[m + 3] = c0 * u[m] + c2 * v[m] + a[m] + alpha * h
                hp[m + 3] = beta * h
            _band_matvec2(mrows, xp, krows, hp, use_k, rb)
            if fext.shape[0] == n_steps:
                for r in range(fidx.size):
                    rb[fidx[r]] += fext[i, r]
            nact = 0
            for j in range(nw):
                nth = 0.0
                on = False
                for k in range(4):
                    d = dofs[i, j, k]
                    if d >= 0 and shp[i, j, k] != 0.0:
                        nth += shp[i, j, k] * hb[d]
                        on = True
                hq = c1 * q[j] + qd[j]
                rq[j] = (mass[j] * (c0 * q[j] + c2 * qd[j] + qdd[j]) + damp[j] * (hq - nth)
                         + stiff[j] * road[i, j] + damp[j] * road_v[i, j])
                if on:
                    fj = (damp[j] * (nth - hq) - mass[j] * g - stiff[j] * road[i, j]
                          - damp[j] * road_v[i, j] + sv[j] * rq[j] / dv[j])
                    for k in range(4):
                        d = dofs[i, j, k]
                        if d >= 0:
                            rb[d] += shp[i, j, k] * fj
                    if eps[j] > 0.0:
                        act[nact] = j
                        nact += 1
            _band_solve(fwd, bwd, dinv, rb, yp, yb)
            if nact > 0:
                # Woodbury: (A + U E U^T)^-1 b = y - Z (E^-1 + U^T Z)^-1 U^T y, Z = A^-1 U.
                for p in range(nact):
                    j = act[p]
                    if use_inv:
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
                for p in range(nact):
                    jp = act[p]
                    t = 0.0
                    for k in range(4):
                        d = dofs[i, jp, k]
                        if d >= 0:
                            t += shp[i, jp, k] * yb[d]
                    gam[p] = t
                    for r in range(nact):
                        t = 0.0
                        for k in range(4):
                            d = dofs[i, jp, k]
                            if d >= 0:
                                t += shp[i, jp, k] * z[r, d]
                        smat[p, r] = t
                    smat[p, p] += 1.0 / eps[jp]
                if nact == 1:
                    gam[0] = gam[0] / smat[0, 0]
                else:
                    _small_solve(smat, gam, nact)
                for p in range(nact):
                    gp = gam[p]
                    for m in range(n):
                        yb[m] -= z[p, m] * gp
            for m in range(n):
                an = c0 * (yb[m] - u[m]) - c2 * v[m] - a[m]
                v[m] += 0.5 * dt * (a[m] + an)
                a[m] = an
                u[m] = yb[m]
        for j in range(nw):
            cu = 0.0
            cv = 0.0
            for k in range(4):
                d = dofs[i, j, k]
                if d >= 0:
                    cu += shp[i, j, k] * u[d]
                    cv += shp[i, j, k] * v[d]
            if i > 0:
                qn = (rq[j] + sv[j] * cu) / dv[j]
                an = c0 * (qn - q[j]) - c2 * qd[j] - qdd[j]
                qd[j] += 0.5 * dt * (qdd[j] + an)
                qdd[j] = an
                q[j] = qn
            out_q[i, j] = q[j]
            out_qd[i, j] = qd[j]
            out_qdd[i, j] = qdd[j]
            out_c[i, j] = cu + road[i, j]
            out_f[i, j] = (mass[j] * g - stiff[j] * (q[j] - cu - road[i, j])
                           - damp[j] * (qd[j] - cv - road_v[i, j]))
        for r in range(nrec):
            out_b[i, r] = u[rec[r]] if rec[r] >= 0 else 0.0


def _wheel_rows(model, chainage_m):
    """Free-DOF indices (-1 constrained) and shape values, shape (N, w, 4)."""
    dofs, shp = model.shape_functions(chainage_m)
    return model.free_index[dofs], np.ascontiguousarray(shp)


def _dense_matrices(model, rows, vals, mass, stiff, damp):
    """Full coupled ``M, C, K`` (bridge free DOFs then wheels) for one step's wheel rows."""
    n = model.n_free
    nw = mass.size
    nmat = np.zeros((nw, n))
    for j in range(nw):
        for d, s in zip(rows[j], vals[j]):
            if d >= 0:
                nmat[j, d] += s
    big_m = np.zeros((n + nw, n + nw))
    big_c = np.zeros_like(big_m)
    big_k = np.zeros_like(big_m)
    big_m[:n, :n] = model.mass_free
    big_c[:n, :n] = model.damping_free
    big_k[:n, :n] = model.stiffness_free
    for j in range(nw):
        for big, coef in ((big_k, stiff[j]), (big_c, damp[j])):
            big[:n, :n] += coef * np.outer(nmat[j], nmat[j])
            big[:n, n + j] -= coef * nmat[j]
            big[n + j, :n] -= coef * nmat[j]
            big[n + j, n + j] += coef
        big_m[n + j, n + j] = mass[j]
    return big_m, big_c, big_k, nmat


def _dense_load(nmat, mass, stiff, damp, road, road_v, g):
    f_q = stiff * road + damp * road_v
    f_b = nmat.T @ (-mass * g - f_q)
    return np.concatenate([f_b, f_q])


def _reference_integrate(model, rows, vals, mass, stiff, damp, road, road_v, g, dt, state,
                         rec, fext, fidx):
    """Dense Newmark solve of the assembled coupled system at every step (slow)."""
    n = model.n_free
    n_steps, nw = road.shape
    c0, c1, c2 = 4.0 / dt ** 2, 2.0 / dt, 4.0 / dt
    x = np.concatenate([state.u, state.q])
    xv = np.concatenate([state.v, state.qd])
    xa = np.concatenate([state.a, state.qdd])
    out = np.zeros((5, n_steps, nw))
    out_b = np.zeros((n_steps, rec.size))
    for i in range(n_steps):
        big_m, big_c, big_k, nmat = _dense_matrices(model, rows[i], vals[i], mass, stiff, damp)
        if i > 0:
            f = _dense_load(nmat, mass, stiff, damp, road[i], road_v[i], g)
            if fext.shape[0] == n_steps:
                f[fidx] += fext[i]
            rhs = f + big_m @ (c0 * x + c2 * xv + xa) + big_c @ (c1 * x + xv)
            xn = np.linalg.solve(big_k + c1 * big_c + c0 * big_m, rhs)
            an = c0 * (xn - x) - c2 * xv - xa
            xv = xv + 0.5 * dt * (xa + an)
            xa = an
            x = xn
        cu = nmat @ x[:n]
        cv = nmat @ xv[:n]
        q, qd = x[n:], xv[n:]
        out[0, i], out[1, i], out[2, i] = q, qd, xa[n:]
        out[3, i] = cu + road[i]
        out[4, i] = mass * g - stiff * (q - cu - road[i]) - damp * (qd - cv - road_v[i])
        out_b[i] = np.where(rec >= 0, x[np.maximum(rec, 0)], 0.0)
    final = CoupledState(x[:n].copy(), xv[:n].copy(), xa[:n].copy(), x[n:].copy(),
                         xv[n:].copy(), xa[n:].copy())
    return out, out_b, final


def static_state(model, mass_kg, chainage_m, road_m, road_vel_m_s, *, gravity_m_s2=9.81):
    """
    Return the static equilibrium of bridge and wheels under gravity at ``chainage_m``.

    Bridge velocity zero; each sprung mass moves with its road (``qd = road_vel``) so
    that no damper force acts; all accelerations zero.
    """
    mass = np.asarray(mass_kg, float)
    rows, vals = _wheel_rows(model, np.asarray(chainage_m, float))
    nmat = np.zeros((mass.size, model.n_free))
    for j in range(mass.size):
        for d, s in zip(rows[j], vals[j]):
            if d >= 0:
                nmat[j, d] += s
    u = np.linalg.solve(model.stiffness_free, nmat.T @ (-mass * gravity_m_s2))
    q = nmat @ u + np.asarray(road_m, float)
    n = model.n_free
    return CoupledState(u, np.zeros(n), np.zeros(n), q, np.asarray(road_vel_m_s, float).copy(),
                        np.zeros(mass.size))


def _complete_state(model, rows, vals, mass, stiff, damp, road, road_v, g, state, f_ext):
    if state.a is not None and state.qdd is not None:
        return state
    big_m, big_c, big_k, nmat = _dense_matrices(model, rows, vals, mass, stiff, damp)
    f = _dense_load(nmat, mass, stiff, damp, road, road_v, g)
    f[:model.n_free] += f_ext
    x = np.concatenate([state.u, state.q])
    xv = np.concatenate([state.v, state.qd])
    acc = np.linalg.solve(big_m, f - big_c @ xv - big_k @ x)
    n = model.n_free
    return state._replace(a=acc[:n], qdd=acc[n:])


#: Largest number of free DOFs for which the inverse effective matrix is stored densely
#: (n^2 doubles, 32 MB at 2000); above it each wheel costs one banded solve per step.
DENSE_INVERSE_MAX_DOF = 2000


def _effective_factors(model, dt):
    """Cholesky substitution rows of ``A = K + (2/dt) C + (4/dt^2) M`` and maybe A^-1."""
    c0, c1 = 4.0 / dt ** 2, 2.0 / dt
    a_free = model.stiffness_free + c1 * model.damping_free + c0 * model.mass_free
    cb = scipy.linalg.cholesky_banded(model.banded(a_free), lower=True)
    fwd, bwd, dinv = _cholesky_rows(cb)
    n = a_free.shape[0]
    if n <= DENSE_INVERSE_MAX_DOF:
        ainv = scipy.linalg.cho_solve_banded((cb, True), np.eye(n))
        ainv = np.ascontiguousarray(0.5 * (ainv + ainv.T))
    else:
        ainv = np.zeros((0, 0))
    return fwd, bwd, dinv, ainv


def integrate(model, mass_kg, stiffness_n_m, damping_n_s_m, chainage_m, road_m=None,
              road_vel_m_s=None, *, dt_s, gravity_m_s2=9.81, bridge_force_n=None,
              record_bridge=False, initial=None, reference=False):
    """
    Integrate bridge and wheels over prescribed wheel chainage histories.

    Parameters
    ----------
    model : BeamModel
        The bridge.
    mass_kg, stiffness_n_m, damping_n_s_m : array_like (w,)
        Sprung masses. ``stiffness_n_m = damping_n_s_m = 0`` gives a moving constant
        force ``m g``.
    chainage_m : array_like (N, w)
        Chainage of each wheel at each step (off the bridge: no load on the deck).
    road_m, road_vel_m_s : array_like (N, w), optional
        Road elevation under each wheel and its time derivative (default smooth).
    dt_s : float
        Time step (s); step i is at ``i * dt_s`` from the initial state.
    gravity_m_s2 : float
        Gravitational acceleration (m/s^2) acting on the sprung masses.
    bridge_force_n : array_like (N, n_nodes), optional
        External vertical force (N, up) at each node and step (e.g. ambient excitation);
        forces at restrained nodes are ignored.
    record_bridge : bool
        Record nodal vertical displacements (N, n_nodes).
    initial : CoupledState, optional
        State at step 0 (default: static equilibrium, see :func:`static_state`).
    reference : bool
        Use the dense reference solver instead of the fast path (slow).

    Returns
    -------
    CoupledResponse

    """
    x = np.atleast_2d(np.asarray(chainage_m, float))
    n_steps, nw = x.shape
    mass = np.asarray(mass_kg, float).reshape(-1)
    stiff = np.asarray(stiffness_n_m, float).reshape(-1)
    damp = np.asarray(damping_n_s_m, float).reshape(-1)
    if not (mass.size == stiff.size == damp.size == nw):
        msg = (f'wheel arrays have sizes {mass.size}, {stiff.size}, {damp.size} but '
               f'chainage_m has {nw} columns')
        raise SimulationError(msg)
    if np.any(mass <= 0) or np.any(stiff < 0) or np.any(damp < 0):
        msg = f'need mass_kg > 0, stiffness and damping >= 0; got {mass}, {stiff}, {damp}'
        raise SimulationError(msg)
    if not (dt_s > 0 and math.isfinite(dt_s)):
        msg = f'dt_s={dt_s!r} must be positive'
        raise SimulationError(msg)
    road = np.zeros_like(x) if road_m is None else np.asarray(road_m, float)
    road_v = np.zeros_like(x) if road_vel_m_s is None else np.asarray(road_vel_m_s, float)
    if road.shape != x.shape or road_v.shape != x.shape:
        msg = f'road arrays {road.shape}, {road_v.shape} must match chainage_m {x.shape}'
        raise SimulationError(msg)
    rows, vals = _wheel_rows(model, x)
    n_nodes = model.nodes_x_m.size
    if bridge_force_n is None:
        fext, fidx = np.zeros((0, 0)), np.zeros(0, np.int64)
    else:
        fext = np.asarray(bridge_force_n, float)
        if fext.shape != (n_steps, n_nodes):
            msg = f'bridge_force_n has shape {fext.shape}; expected {(n_steps, n_nodes)}'
            raise SimulationError(msg)
        free_w = model.free_index[0::2]
        keep = free_w >= 0
        fext = np.ascontiguousarray(fext[:, keep])
        fidx = free_w[keep].astype(np.int64)
    g = float(gravity_m_s2)
    if initial is None:
        initial = static_state(model, mass, x[0], road[0], road_v[0], gravity_m_s2=g)
    f0 = np.zeros(model.n_free)
    if fext.shape[0] == n_steps:
        f0[fidx] = fext[0]
    initial = _complete_state(model, rows[0], vals[0], mass, stiff, damp, road[0], road_v[0],
                              g, initial, f0)
    rec = model.free_index[0::2].astype(np.int64)
    if reference:
        out, out_b, final = _reference_integrate(model, rows, vals, mass, stiff, damp, road,
                                                 road_v, g, float(dt_s), initial, rec, fext,
                                                 fidx)
        return CoupledResponse(out[0], out[1], out[2], out[3], out[4],
                               out_b if record_bridge else None, final)
    fwd, bwd, dinv, ainv = _effective_factors(model, float(dt_s))
    mrows = _band_rows(model.banded(model.mass_free))
    krows = _band_rows(model.banded(model.stiffness_free))
    state = [np.array(s, float, copy=True) for s in initial]
    outs = [np.empty((n_steps, nw)) for _ in range(5)]
    out_b = np.empty((n_steps, rec.size)) if record_bridge else np.empty((0, 0))
    _newmark_kernel(mrows, krows, fwd, bwd, dinv, ainv, float(model.rayleigh_alpha),
                    float(model.rayleigh_beta), rows, vals, mass, stiff, damp,
                    np.ascontiguousarray(road), np.ascontiguousarray(road_v), g, float(dt_s),
                    fext, fidx, *state, rec, *outs, out_b)
    return CoupledResponse(*outs, out_b if record_bridge else None, CoupledState(*state))


class SimulationResult(NamedTuple):
    """
    Output of :func:`simulate` (N steps, ``a`` test-vehicle axles, ``t`` traffic cars).

    Attributes
    ----------
    time_s : (N,)
        Time from the start of the run (s); the first axle is at ``-approach_m`` at 0.
    chainage_m : (N, a)
        Chainage of each test-vehicle axle (m, 0 at the entry support).
    speed_m_s : (N,)
        Speed of the test vehicle (m/s).
    body_disp_m, body_vel_m_s, body_acc_m_s2 : (N, a)
        Absolute vertical motion of each sprung mass from its static equilibrium on a
        smooth rigid road (positive up).
    contact_disp_m : (N, a)
        Road elevation plus bridge displacement under each wheel (m).
    contact_force_n : (N, a)
        Force of each wheel on the road/deck, positive downward (``m g`` at rest).
    road_m : (N, a)
        Road elevation under each wheel (m).
    bridge_disp_m : (N, n_nodes) or None
        Nodal vertical bridge displacement (``record_bridge=True``).
    nodes_x_m : (n_nodes,)
        Node chainages of the bridge mesh.
    traffic_chainage_m, traffic_contact_force_n : (N, t)
        Other vehicles: the Table-2 traffic first, then the traffic stream (empty second
        axis without traffic).
    traffic_speed_m_s : (t,)
        Their drawn speeds, negative for stream vehicles in the reverse lane.
    entry_time_s, exit_time_s : float
        Times at which the first axle reaches chainage 0 and L.
    gravity_m_s2 : float
    pass_index : int
    scenario : Scenario

    """

    time_s: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    body_disp_m: np.ndarray
    body_vel_m_s: np.ndarray
    body_acc_m_s2: np.ndarray
    contact_disp_m: np.ndarray
    contact_force_n: np.ndarray
    road_m: np.ndarray
    bridge_disp_m: np.ndarray | None
    nodes_x_m: np.ndarray
    traffic_chainage_m: np.ndarray
    traffic_contact_force_n: np.ndarray
    traffic_speed_m_s: np.ndarray
    entry_time_s: float
    exit_time_s: float
    gravity_m_s2: float
    pass_index: int
    scenario: object

    @property
    def t_ns(self):
        """Time stamps as int64 nanoseconds from the start of the run."""
        return np.round(self.time_s * 1e9).astype(np.int64)

    @property
    def specific_force_m_s2(self):
        """Ideal accelerometer output on the first sprung mass: acceleration + gravity."""
        return self.body_acc_m_s2[:, 0] + self.gravity_m_s2


class Kinematics(NamedTuple):
    """Prescribed motion of the test vehicle's first axle."""

    time_s: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    entry_time_s: float
    exit_time_s: float


def lead_axle_motion(*, speed_m_s, start_m, distance_m, dt_s, variation=0.0, cycles=1.0,
                     bridge_length_m):
    """
    Time, chainage and speed of the first axle over ``distance_m`` from ``start_m``.

    Speed ``v(t) = v0 (1 + variation sin(2 pi cycles t / T0))`` with ``T0 = distance/v0``;
    chainage is its integral. The run ends at the first step at or after the time the
    distance is covered.
    """
    v0 = float(speed_m_s)
    t0 = distance_m / v0
    om = 2.0 * np.pi * cycles / t0

    def pos(t):
        t = np.asarray(t, float)
        if variation == 0.0:
            return start_m + v0 * t
        return start_m + v0 * t + v0 * variation / om * (1.0 - np.cos(om * t))

    def time_at(xq):
        if variation == 0.0:
            return (xq - start_m) / v0
        hi = (xq - start_m) / (v0 * (1.0 - variation)) + dt_s
        return scipy.optimize.brentq(lambda t: float(pos(t)) - xq, 0.0, hi, xtol=1e-12)

    t_end = time_at(start_m + distance_m)
    n_steps = int(math.ceil(t_end / dt_s - 1e-9)) + 1
    time = np.arange(n_steps) * dt_s
    speed = v0 * (1.0 + variation * np.sin(om * time)) if variation else np.full(n_steps, v0)
    return Kinematics(time, pos(time), speed, float(time_at(0.0)),
                      float(time_at(bridge_length_m)))


def ambient_forces(model, psd_n2_per_m_hz, band_hz, n_steps, dt_s, rng):
    """
    Random nodal forces (N, shape (n_steps, n_nodes)) of a spatially white deck load.

    Node i gets an independent sum of cosines at the FFT frequencies ``k / (n dt)``
    inside ``band_hz`` with amplitudes ``sqrt(2 psd h_i df)`` and random phases, i.e. a
    one-sided PSD ``psd * h_i`` (``h_i`` the node's tributary length); the series
    repeats after ``n_fft * dt_s`` (``n_fft >= n_steps``, a fast FFT length). See
    :class:`bridge_sim.scenario.AmbientConfig`.
    """
    x = model.nodes_x_m
    trib = np.zeros(x.size)
    h = np.diff(x)
    trib[:-1] += 0.5 * h
    trib[1:] += 0.5 * h
    n = scipy.fft.next_fast_len(int(n_steps), real=True)
    df = 1.0 / (n * dt_s)
    k = np.arange(n // 2 + 1)
    f = k * df
    sel = (f >= band_hz[0]) & (f <= band_hz[1]) & (k > 0) & (2 * k < n)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    phases = rng.uniform(0.0, 2.0 * np.pi, (x.size, int(np.sum(sel))))
    c = np.zeros((x.size, k.size), complex)
    amp = np.sqrt(2.0 * psd_n2_per_m_hz * trib * df)[:, None]
    c[:, sel] = 0.5 * n * amp * np.exp(1j * phases)
    return np.ascontiguousarray(np.fft.irfft(c, n=n, axis=1)[:, :int(n_steps)].T)


@functools.lru_cache(maxsize=8)
def _beam_model(config):
    """Return a (shared, read-only by convention) BeamModel of a frozen BeamConfig."""
    return BeamModel(config)


def _rng(scenario, stream, pass_index):
    p = int(pass_index) if scenario.redraw_per_pass else 0
    return np.random.default_rng(np.random.SeedSequence([int(scenario.seed), stream, p]))


def simulate(scenario, *, record_bridge=False, pass_index=0, reference=False):
    """
    Simulate one passage of the scenario's test vehicle (with its traffic and road).

    With an ambient load or a traffic stream, the run is preceded by a spin-up of
    ``max(ambient.spinup_s, traffic_stream.spinup_s)`` (of those enabled) in the same
    integration: the test vehicle and the Table-2 traffic wait at their start positions,
    the stream drives and the load acts; only the run is returned (its step 0 is the
    spin-up's last step), so the bridge starts in its stationary random state.

    Parameters
    ----------
    scenario : Scenario or str
        A :class:`bridge_sim.scenario.Scenario` or a name/path for ``load_scenario``.
    record_bridge : bool
        Also return nodal bridge displacements.
    pass_index : int
        Index of the passage; changes the roughness, traffic, stream and ambient draws
        (independent random streams per index) only when the scenario sets
        ``redraw_per_pass``.
    reference : bool
        Use the dense reference solver (slow; for tests).

    Returns
    -------
    SimulationResult

    """
    from bridge_sim.scenario import load_scenario, Scenario
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    model = _beam_model(scenario.bridge)
    train = scenario.vehicle
    offsets = np.asarray(train.offsets_m)
    length = scenario.bridge.length_m
    dt = scenario.dt_s
    start = -scenario.approach_m
    distance = scenario.approach_m + length + scenario.exit_m + train.length_m
    kin = lead_axle_motion(speed_m_s=scenario.speed_m_s, start_m=start, distance_m=distance,
                           dt_s=dt, variation=scenario.speed_variation,
                           cycles=scenario.speed_variation_cycles, bridge_length_m=length)
    n_steps = kin.time_s.size
    amb = scenario.ambient
    stream_cfg = scenario.traffic_stream
    spinup_s = max(amb.spinup_s if amb.enabled else 0.0,
                   stream_cfg.spinup_s if stream_cfg.enabled else 0.0)
    # Spin-up: steps [0, n_spin) precede the run; the test vehicle and the Table-2 traffic
    # are held at their start positions, the stream drives and the ambient load acts. The
    # run's step 0 is the spin-up's last held state.
    n_spin = int(math.ceil(spinup_s / dt - 1e-9)) if spinup_s > 0 else 0
    t_ext = (np.arange(n_spin + n_steps) - n_spin) * dt
    x_test = kin.chainage_m[:, None] - offsets[None, :]
    traffic = draw_traffic(scenario.traffic, _rng(scenario, TRAFFIC_STREAM, pass_index))
    x_traffic = np.stack([tv.chainage_m(kin.time_s, kin.entry_time_s) for tv in traffic],
                         axis=1) if traffic else np.zeros((n_steps, 0))
    x_fixed = np.concatenate([x_test, x_traffic], axis=1)
    v_fixed = np.concatenate([np.repeat(kin.speed_m_s[:, None], offsets.size, axis=1),
                              np.array([tv.speed_m_s for tv in traffic])[None, :]
                              * np.ones((n_steps, 1))], axis=1)
    if n_spin:
        x_fixed = np.concatenate([np.repeat(x_fixed[:1], n_spin, axis=0), x_fixed])
        v_fixed = np.concatenate([np.zeros((n_spin, v_fixed.shape[1])), v_fixed])
    stream = draw_stream(stream_cfg, _rng(scenario, STREAM_STREAM, pass_index),
                         t_end_s=float(kin.time_s[-1]), length_m=length)
    x_stream = np.zeros((t_ext.size, len(stream)))
    v_stream = np.zeros_like(x_stream)
    for j, sv in enumerate(stream):
        x_stream[:, j], v_stream[:, j] = sv.motion(t_ext, length, stream_cfg.lead_m)
    x_all = np.concatenate([x_fixed, x_stream], axis=1)
    speeds = np.concatenate([v_fixed, v_stream], axis=1)
    wheels = list(train.axles) + [tv.vehicle for tv in traffic] + [sv.vehicle for sv in stream]
    rough = scenario.roughness
    profile = RoadProfile(rough.road_class, seed=_rng(scenario, ROUGHNESS_STREAM, pass_index),
                          band_cycles_m=rough.band_cycles_m, start_m=start,
                          min_length_m=float(np.max(x_all) - start) + 1.0,
                          ramp_start_m=start, ramp_m=min(rough.ramp_m, scenario.approach_m))
    road, slope = profile.evaluate(x_all)
    wheel_args = ([w.mass_kg for w in wheels], [w.stiffness_n_m for w in wheels],
                  [w.damping_n_s_m for w in wheels])
    force = None
    if amb.enabled:
        force = ambient_forces(model, amb.psd_n2_per_m_hz, amb.band_hz, n_spin + n_steps, dt,
                               _rng(scenario, AMBIENT_STREAM, pass_index))
    resp = integrate(model, *wheel_args, x_all, road, slope * speeds,
                     dt_s=dt, gravity_m_s2=scenario.gravity_m_s2,
                     bridge_force_n=force, record_bridge=record_bridge, reference=reference)
    a = offsets.size
    run = slice(n_spin, None)
    bridge = resp.bridge_disp_m[run] if record_bridge else None
    other = slice(a, None)
    return SimulationResult(
        time_s=kin.time_s, chainage_m=x_test, speed_m_s=kin.speed_m_s,
        body_disp_m=resp.q[run, :a], body_vel_m_s=resp.qd[run, :a],
        body_acc_m_s2=resp.qdd[run, :a], contact_disp_m=resp.contact_disp_m[run, :a],
        contact_force_n=resp.contact_force_n[run, :a], road_m=road[run, :a],
        bridge_disp_m=bridge, nodes_x_m=model.nodes_x_m,
        traffic_chainage_m=x_all[run, other],
        traffic_contact_force_n=resp.contact_force_n[run, other],
        traffic_speed_m_s=np.concatenate([[tv.speed_m_s for tv in traffic],
                                          [sv.direction * sv.speed_m_s for sv in stream]]),
        entry_time_s=kin.entry_time_s, exit_time_s=kin.exit_time_s,
        gravity_m_s2=scenario.gravity_m_s2, pass_index=int(pass_index), scenario=scenario)
