"""
Coupled vehicle-bridge time integration (Newmark average acceleration).

Equations (vertical displacements positive up; ``N_j`` the Hermite shape-function row of
contact j at its chainage, zero off the bridge; ``r_j`` road elevation under it; ``q``
the vehicle DOFs from static equilibrium on a smooth rigid road; contact j ties vehicle
DOF ``p_j`` to the deck through a spring ``k_j`` and damper ``c_j``):

    M u'' + C u' + K u = sum_j N_j f_j + f_ext(t)
    M_v q'' + C_v q' + K_v q + sum_j e_pj [k_j d_j + c_j d_j'] = 0,  d_j = q_pj - N_j u - r_j
    f_j = -W_j + k_j d_j + c_j d_j',  d_j' = q_pj' - N_j u' - v_j N_j' u - r_j'

``W_j`` is contact j's static load (``m g`` for a sprung mass). The damper acts on the
full rate of the contact deflection: ``N_j'`` is the slope row of the shape functions
and ``v_j`` the contact's speed, so the convective term ``v du/dx`` of a contact moving
over the deflected deck is included (it makes the coupling non-symmetric; it vanishes
for undamped contacts). Contacts never lose the road (``contact_force_n`` may
turn negative). ``f_ext`` holds optional nodal forces, e.g. an ambient deck load.

Each step solves the full coupled system at ``t_{n+1}`` with Newmark's average
acceleration rule (gamma = 1/2, beta = 1/4). The fast path (:mod:`bridge_sim.newmark`,
numba) factorises the constant banded effective bridge matrix once and adds the
condensed vehicles as a low-rank (Woodbury) correction per contact on the deck.
``reference=True`` solves the same equations with dense matrices assembled at every
step (slow; for tests). Vehicles come as :class:`~bridge_sim.vehicles.VehicleMatrices`
(one per vehicle, see :func:`combine_vehicles`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg

from bridge_sim.beam import BeamModel, shape_slopes
from bridge_sim.errors import SimulationError
from bridge_sim.newmark import band_rows, cholesky_rows, newmark_kernel
from bridge_sim.vehicles import sprung_mass_matrices, VehicleMatrices


class CoupledState(NamedTuple):
    """
    State of the coupled system: bridge free DOFs ``u, v, a``; vehicle DOFs ``q, qd, qdd``.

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
    Histories (N steps, n vehicle DOFs, w contacts) returned by :func:`integrate`.

    ``q, qd, qdd`` (N, n) vehicle motion (for sprung masses one DOF per wheel);
    ``contact_disp_m`` (N, w) road + bridge under each contact; ``contact_force_n`` (N, w)
    force of each contact on the deck, positive downward (compression, ``m g`` at rest;
    its damper part acts on the total rate of the contact deflection, convective term
    included);
    ``bridge_disp_m`` (N, n_nodes) nodal vertical displacement or ``None``; ``final`` the
    state at the last step.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    contact_disp_m: np.ndarray
    contact_force_n: np.ndarray
    bridge_disp_m: np.ndarray | None
    final: CoupledState


class VehicleSystem(NamedTuple):
    """All vehicles of a run as one block-diagonal system; ``blocks`` (start, stop) DOFs."""

    mats: VehicleMatrices
    blocks: tuple


def _split_blocks(v, start):
    """Contiguous DOF ranges of a vehicle that its matrices do not couple (e.g. a train)."""
    link = (np.abs(v.mass) + np.abs(v.damping) + np.abs(v.stiffness)) != 0.0
    n = v.mass.shape[0]
    cuts = [r for r in range(1, n) if not (link[:r, r:].any() or link[r:, :r].any())]
    edges = [0] + cuts + [n]
    return [(start + lo, start + hi) for lo, hi in zip(edges[:-1], edges[1:])]


def combine_vehicles(vehicles: list) -> VehicleSystem:
    """
    Stack vehicles into one block-diagonal system (contacts in the given order).

    Parameters
    ----------
    vehicles : sequence of VehicleMatrices
        One entry per vehicle, each its own block.

    Returns
    -------
    VehicleSystem
        ``contact_offset_m`` of the result is that of each contact in its own vehicle.

    """
    sizes = [v.mass.shape[0] for v in vehicles]
    nq = int(sum(sizes))
    big = [np.zeros((nq, nq)) for _ in range(3)]
    parts = [[] for _ in range(5)]
    blocks = []
    start = 0
    for v, size in zip(vehicles, sizes):
        sl = slice(start, start + size)
        for b, m in zip(big, (v.mass, v.damping, v.stiffness)):
            b[sl, sl] = m
        for p, arr in zip(parts, (np.asarray(v.contact_dof) + start, v.contact_stiffness_n_m,
                                  v.contact_damping_n_s_m, v.contact_offset_m,
                                  v.static_load_per_g)):
            p.append(np.asarray(arr))
        blocks.extend(_split_blocks(v, start))
        start += size
    cat = [np.concatenate(p) if p else np.zeros(0) for p in parts]
    mats = VehicleMatrices(*big, cat[0].astype(np.int64), *cat[1:])
    return VehicleSystem(mats, tuple(blocks))


def _wheel_rows(model, chainage_m):
    """Free-DOF indices (-1 constrained) and shape values, shape (N, w, 4)."""
    dofs, shp = model.shape_functions(chainage_m)
    return model.free_index[dofs], np.ascontiguousarray(shp)


def _convection(model, chainage_m, speed_m_s):
    """Convective rows ``v_j N_j'`` (N, w, 4): speed times the shape-function slopes."""
    slopes = shape_slopes(model.nodes_x_m, chainage_m)
    return np.ascontiguousarray(speed_m_s[..., None] * slopes)


def _nmat(model, rows, vals):
    """Dense contact rows ``N`` (w, n_free) of one step."""
    nmat = np.zeros((rows.shape[0], model.n_free))
    for j in range(rows.shape[0]):
        for d, s in zip(rows[j], vals[j]):
            if d >= 0:
                nmat[j, d] += s
    return nmat


def _dense_matrices(model, system, nmat, cmat):
    """Full coupled ``M, C, K`` for one step (``cmat``: convective rows ``v_j N_j'``)."""
    v = system.mats
    n, nq = model.n_free, v.mass.shape[0]
    pmat = np.zeros((v.contact_dof.size, nq))
    pmat[np.arange(v.contact_dof.size), v.contact_dof] = 1.0
    big_m = np.zeros((n + nq, n + nq))
    big_m[:n, :n] = model.mass_free
    big_m[n:, n:] = v.mass
    out = [big_m]
    for bridge, own, coefs in ((model.damping_free, v.damping, v.contact_damping_n_s_m),
                               (model.stiffness_free, v.stiffness, v.contact_stiffness_n_m)):
        big = np.zeros_like(big_m)
        big[:n, :n] = bridge
        big[n:, n:] = own
        for row, p, coef in zip(nmat, n + v.contact_dof, coefs):
            big[:n, :n] += coef * np.outer(row, row)
            big[:n, p] -= coef * row
            big[p, :n] -= coef * row
            big[p, p] += coef
        out.append(big)
    for row, crow, p, coef in zip(nmat, cmat, n + v.contact_dof, v.contact_damping_n_s_m):
        out[2][:n, :n] += coef * np.outer(row, crow)  # the damper on -v N' u
        out[2][p, :n] -= coef * crow
    return out[0], out[1], out[2], pmat


def _dense_load(system, nmat, pmat, road, road_v, g):
    v = system.mats
    f_c = v.contact_stiffness_n_m * road + v.contact_damping_n_s_m * road_v
    return np.concatenate([nmat.T @ (-v.static_load_per_g * g - f_c), pmat.T @ f_c])


def _contact_outputs(system, nmat, cmat, x, xv, n, road, road_v, g):
    v = system.mats
    cu, cv = nmat @ x[:n], nmat @ xv[:n] + cmat @ x[:n]
    p = v.contact_dof
    force = (v.static_load_per_g * g - v.contact_stiffness_n_m * (x[n:][p] - cu - road)
             - v.contact_damping_n_s_m * (xv[n:][p] - cv - road_v))
    return cu + road, force


def _reference_integrate(model, system, rows, vals, conv, road, road_v, g, dt, state, rec,
                         fext, fidx):
    """Dense Newmark solve of the assembled coupled system at every step (slow)."""
    n = model.n_free
    n_steps, nw = road.shape
    c0, c1, c2 = 4.0 / dt ** 2, 2.0 / dt, 4.0 / dt
    x = np.concatenate([state.u, state.q])
    xv = np.concatenate([state.v, state.qd])
    xa = np.concatenate([state.a, state.qdd])
    nq = x.size - n
    out_q = np.zeros((3, n_steps, nq))
    out_c = np.zeros((2, n_steps, nw))
    out_b = np.zeros((n_steps, rec.size))
    for i in range(n_steps):
        nmat, cmat = _nmat(model, rows[i], vals[i]), _nmat(model, rows[i], conv[i])
        big_m, big_c, big_k, pmat = _dense_matrices(model, system, nmat, cmat)
        if i > 0:
            f = _dense_load(system, nmat, pmat, road[i], road_v[i], g)
            if fext.shape[0] == n_steps:
                f[fidx] += fext[i]
            rhs = f + big_m @ (c0 * x + c2 * xv + xa) + big_c @ (c1 * x + xv)
            xn = np.linalg.solve(big_k + c1 * big_c + c0 * big_m, rhs)
            an = c0 * (xn - x) - c2 * xv - xa
            xv = xv + 0.5 * dt * (xa + an)
            xa = an
            x = xn
        out_q[0, i], out_q[1, i], out_q[2, i] = x[n:], xv[n:], xa[n:]
        out_c[:, i] = _contact_outputs(system, nmat, cmat, x, xv, n, road[i], road_v[i], g)
        out_b[i] = np.where(rec >= 0, x[np.maximum(rec, 0)], 0.0)
    final = CoupledState(x[:n].copy(), xv[:n].copy(), xa[:n].copy(), x[n:].copy(),
                         xv[n:].copy(), xa[n:].copy())
    return out_q, out_c, out_b, final


def _static_vehicles(system, contact_u, road, road_v):
    """Vehicle DOFs (and velocities) in equilibrium on contact displacements ``contact_u``."""
    v = system.mats
    nq = v.mass.shape[0]
    q, qd = np.zeros(nq), np.zeros(nq)
    for lo, hi in system.blocks:
        sel = (v.contact_dof >= lo) & (v.contact_dof < hi)
        p = v.contact_dof[sel] - lo
        if hi - lo == 1 and p.size == 1:  # a sprung mass rides on its contact
            q[lo] = contact_u[sel][0] + road[sel][0]
            qd[lo] = road_v[sel][0]
            continue
        kg = v.stiffness[lo:hi, lo:hi].copy()
        kt = v.contact_stiffness_n_m[sel]
        np.add.at(kg, (p, p), kt)
        for out, z in ((q, contact_u[sel] + road[sel]), (qd, road_v[sel])):
            rhs = np.zeros(hi - lo)
            np.add.at(rhs, p, kt * z)
            out[lo:hi] = np.linalg.solve(kg, rhs)
    return q, qd


def static_state_system(model: BeamModel, system: VehicleSystem, chainage_m, road_m,
                        road_vel_m_s, *, gravity_m_s2: float = 9.81) -> CoupledState:
    """
    Return the static equilibrium of bridge and vehicles under gravity at ``chainage_m``.

    Parameters
    ----------
    model : BeamModel
        The bridge.
    system : VehicleSystem
        The vehicles.
    chainage_m, road_m, road_vel_m_s : array_like (w,)
        Chainage (m), road elevation (m) and its rate (m/s) under each contact.
    gravity_m_s2 : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    CoupledState
        Bridge at rest under the static contact loads; vehicle DOFs in equilibrium on the
        deflected road (velocities following the road: a sprung mass moves with it, so
        that no damper force acts; the convective rate ``v du/dx`` of a contact moving on
        the deflected deck is not known here: moving vehicles start off the deck);
        accelerations zero.

    """
    rows, vals = _wheel_rows(model, np.asarray(chainage_m, float))
    nmat = _nmat(model, rows, vals)
    loads = -system.mats.static_load_per_g * gravity_m_s2
    u = np.linalg.solve(model.stiffness_free, nmat.T @ loads)
    q, qd = _static_vehicles(system, nmat @ u, np.asarray(road_m, float),
                             np.asarray(road_vel_m_s, float))
    n = model.n_free
    return CoupledState(u, np.zeros(n), np.zeros(n), q, qd, np.zeros(q.size))


def static_state(model: BeamModel, mass_kg, chainage_m, road_m, road_vel_m_s, *,
                 gravity_m_s2: float = 9.81) -> CoupledState:
    """
    Return the static equilibrium of bridge and sprung masses under gravity.

    Parameters
    ----------
    model : BeamModel
        The bridge.
    mass_kg, chainage_m, road_m, road_vel_m_s : array_like (w,)
        Sprung masses (kg), their chainages (m), road elevation (m) and rate (m/s).
    gravity_m_s2 : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    CoupledState
        Bridge velocity zero; each sprung mass moves with its road (``qd = road_vel``)
        so that no damper force acts; all accelerations zero.

    """
    mass = np.asarray(mass_kg, float).reshape(-1)
    system = combine_vehicles([sprung_mass_matrices(m, 1.0, 0.0) for m in mass])
    return static_state_system(model, system, chainage_m, road_m, road_vel_m_s,
                               gravity_m_s2=gravity_m_s2)


def _complete_state(model, system, rows, vals, conv, road, road_v, g, state, f_ext):
    if state.a is not None and state.qdd is not None:
        return state
    nmat = _nmat(model, rows, vals)
    big_m, big_c, big_k, pmat = _dense_matrices(model, system, nmat,
                                                _nmat(model, rows, conv))
    f = _dense_load(system, nmat, pmat, road, road_v, g)
    f[:model.n_free] += f_ext
    x = np.concatenate([state.u, state.q])
    xv = np.concatenate([state.v, state.qd])
    acc = np.linalg.solve(big_m, f - big_c @ xv - big_k @ x)
    n = model.n_free
    return state._replace(a=acc[:n], qdd=acc[n:])


#: Largest number of free DOFs for which the inverse effective matrix is stored densely
#: (n^2 doubles, 32 MB at 2000); above it each contact costs one banded solve per step.
DENSE_INVERSE_MAX_DOF = 2000


def _effective_factors(model, dt):
    """Cholesky substitution rows of ``A = K + (2/dt) C + (4/dt^2) M`` and maybe A^-1."""
    c0, c1 = 4.0 / dt ** 2, 2.0 / dt
    a_free = model.stiffness_free + c1 * model.damping_free + c0 * model.mass_free
    cb = scipy.linalg.cholesky_banded(model.banded(a_free), lower=True)
    fwd, bwd, dinv = cholesky_rows(cb)
    n = a_free.shape[0]
    if n <= DENSE_INVERSE_MAX_DOF:
        ainv = scipy.linalg.cho_solve_banded((cb, True), np.eye(n))
        ainv = np.ascontiguousarray(0.5 * (ainv + ainv.T))
    else:
        ainv = np.zeros((0, 0))
    return fwd, bwd, dinv, ainv


def _vehicle_factors(system, dt, g):
    """Kernel tuple of the vehicles: own matrices, D^-1, D, blocks, contacts, loads, E."""
    v = system.mats
    c0, c1 = 4.0 / dt ** 2, 2.0 / dt
    nq, nw = v.mass.shape[0], v.contact_dof.size
    s = v.contact_stiffness_n_m + c1 * v.contact_damping_n_s_m
    dmat = c0 * v.mass + c1 * v.damping + v.stiffness
    np.add.at(dmat, (v.contact_dof, v.contact_dof), s)
    vdinv, vdiag = np.zeros((nq, nq)), np.ones(nq)
    blo, bhi = np.zeros(nq, np.int64), np.zeros(nq, np.int64)
    for lo, hi in system.blocks:
        if hi - lo == 1:
            vdiag[lo] = dmat[lo, lo]
        vdinv[lo:hi, lo:hi] = (1.0 / dmat[lo, lo] if hi - lo == 1
                               else np.linalg.inv(dmat[lo:hi, lo:hi]))
        blo[lo:hi], bhi[lo:hi] = lo, hi
    emat = np.diag(s) - s[:, None] * vdinv[np.ix_(v.contact_dof, v.contact_dof)] * s[None, :]
    emat = np.ascontiguousarray(0.5 * (emat + emat.T)) if nw else np.zeros((0, 0))
    for j, p in enumerate(v.contact_dof):  # a sprung mass: s - s^2 / d, as divided
        if bhi[p] - blo[p] == 1:
            emat[j, j] = s[j] - s[j] * s[j] / dmat[p, p]
    return (np.ascontiguousarray(v.mass), np.ascontiguousarray(v.damping), vdinv,
            vdiag, blo, bhi, v.contact_dof,
            v.contact_stiffness_n_m.astype(float), v.contact_damping_n_s_m.astype(float),
            v.static_load_per_g * g, emat)


def _vehicle_rows(system, dt, vals, conv):
    """Rows ``N_j + (c_j / s_j) v_j N_j'`` (N, w, 4) of the deck motion the vehicles feel."""
    v = system.mats
    s = v.contact_stiffness_n_m + (2.0 / dt) * v.contact_damping_n_s_m
    ratio = np.divide(v.contact_damping_n_s_m, s, out=np.zeros(s.size), where=s > 0)
    return np.ascontiguousarray(vals + ratio[None, :, None] * conv)


def integrate(model: BeamModel, mass_kg, stiffness_n_m, damping_n_s_m, chainage_m,
              road_m=None, road_vel_m_s=None, *, dt_s: float, gravity_m_s2: float = 9.81,
              bridge_force_n=None, record_bridge: bool = False,
              initial: CoupledState | None = None, reference: bool = False) -> CoupledResponse:
    """
    Integrate bridge and sprung masses over prescribed wheel chainage histories.

    Parameters
    ----------
    model : BeamModel
        The bridge.
    mass_kg, stiffness_n_m, damping_n_s_m : array_like (w,)
        Sprung masses. ``stiffness_n_m = damping_n_s_m = 0`` gives a moving constant
        force ``m g``.
    chainage_m, road_m, road_vel_m_s, dt_s, gravity_m_s2, bridge_force_n, record_bridge, \
initial, reference
        As in :func:`integrate_vehicles`.

    Returns
    -------
    CoupledResponse

    Raises
    ------
    SimulationError
        Inconsistent array sizes, non-positive masses, negative springs or dampers, a
        bad time step.

    """
    x = np.atleast_2d(np.asarray(chainage_m, float))
    mass = np.asarray(mass_kg, float).reshape(-1)
    stiff = np.asarray(stiffness_n_m, float).reshape(-1)
    damp = np.asarray(damping_n_s_m, float).reshape(-1)
    if not (mass.size == stiff.size == damp.size == x.shape[1]):
        msg = (f'wheel arrays have sizes {mass.size}, {stiff.size}, {damp.size} but '
               f'chainage_m has {x.shape[1]} columns')
        raise SimulationError(msg)
    if np.any(mass <= 0) or np.any(stiff < 0) or np.any(damp < 0):
        msg = f'need mass_kg > 0, stiffness and damping >= 0; got {mass}, {stiff}, {damp}'
        raise SimulationError(msg)
    system = combine_vehicles([sprung_mass_matrices(m, k, c)
                               for m, k, c in zip(mass, stiff, damp)])
    return integrate_vehicles(model, system, x, road_m, road_vel_m_s, dt_s=dt_s,
                              gravity_m_s2=gravity_m_s2, bridge_force_n=bridge_force_n,
                              record_bridge=record_bridge, initial=initial,
                              reference=reference)


def _external_forces(model, bridge_force_n, n_steps):
    if bridge_force_n is None:
        return np.zeros((0, 0)), np.zeros(0, np.int64)
    fext = np.asarray(bridge_force_n, float)
    n_nodes = model.nodes_x_m.size
    if fext.shape != (n_steps, n_nodes):
        msg = f'bridge_force_n has shape {fext.shape}; expected {(n_steps, n_nodes)}'
        raise SimulationError(msg)
    free_w = model.free_index[0::2]
    keep = free_w >= 0
    return np.ascontiguousarray(fext[:, keep]), free_w[keep].astype(np.int64)


def _contact_speeds(x, speed_m_s, dt):
    """Contact speeds (N, w): given (broadcast), else the chainage rate (central differences)."""
    if speed_m_s is None:
        return np.gradient(x, dt, axis=0) if x.shape[0] > 1 else np.zeros_like(x)
    try:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(speed_m_s, float), x.shape))
    except ValueError:
        msg = (f'contact_speed_m_s has shape {np.shape(speed_m_s)}; expected chainage_m\'s '
               f'{x.shape}')
        raise SimulationError(msg) from None


def _checked_inputs(system, chainage_m, road_m, road_vel_m_s, dt_s):
    """Chainage, road and road-rate arrays (N, w) after checking shapes and the step."""
    x = np.atleast_2d(np.asarray(chainage_m, float))
    if x.shape[1] != system.mats.contact_dof.size:
        msg = (f'chainage_m has {x.shape[1]} columns but the vehicles have '
               f'{system.mats.contact_dof.size} contacts')
        raise SimulationError(msg)
    if not (dt_s > 0 and math.isfinite(dt_s)):
        msg = f'dt_s={dt_s!r} must be positive'
        raise SimulationError(msg)
    road = np.zeros_like(x) if road_m is None else np.asarray(road_m, float)
    road_v = np.zeros_like(x) if road_vel_m_s is None else np.asarray(road_vel_m_s, float)
    if road.shape != x.shape or road_v.shape != x.shape:
        msg = f'road arrays {road.shape}, {road_v.shape} must match chainage_m {x.shape}'
        raise SimulationError(msg)
    return x, road, road_v


def integrate_vehicles(model: BeamModel, system: VehicleSystem, chainage_m, road_m=None,
                       road_vel_m_s=None, *, dt_s: float, gravity_m_s2: float = 9.81,
                       bridge_force_n=None, record_bridge: bool = False,
                       initial: CoupledState | None = None, reference: bool = False,
                       contact_speed_m_s=None) -> CoupledResponse:
    """
    Integrate bridge and vehicles over prescribed contact chainage histories.

    Parameters
    ----------
    model : BeamModel
        The bridge.
    system : VehicleSystem
        The vehicles (:func:`combine_vehicles`); w contacts in all.
    chainage_m : array_like (N, w)
        Chainage of each contact at each step (off the bridge: no load on the deck).
    road_m, road_vel_m_s : array_like (N, w), optional
        Road elevation under each contact (m) and its time derivative (default smooth).
    dt_s : float
        Time step (s); step i is at ``i * dt_s`` from the initial state.
    gravity_m_s2 : float
        Gravitational acceleration (m/s^2).
    bridge_force_n : array_like (N, n_nodes), optional
        External vertical force (N, up) at each node and step; forces at restrained
        nodes are ignored.
    record_bridge : bool
        Record nodal vertical displacements (N, n_nodes).
    initial : CoupledState, optional
        State at step 0 (default: static equilibrium, :func:`static_state_system`).
    reference : bool
        Use the dense reference solver instead of the fast path (slow).
    contact_speed_m_s : array_like (N, w), optional
        Speed of each contact along the deck (m/s), for the convective part ``v du/dx``
        of the damper rate (default: the rate of ``chainage_m`` by central differences).

    Returns
    -------
    CoupledResponse

    Raises
    ------
    SimulationError
        Inconsistent shapes or a bad time step.

    """
    x, road, road_v = _checked_inputs(system, chainage_m, road_m, road_vel_m_s, dt_s)
    n_steps, nw = x.shape
    rows, vals = _wheel_rows(model, x)
    g, dt = float(gravity_m_s2), float(dt_s)
    conv = _convection(model, x, _contact_speeds(x, contact_speed_m_s, dt))
    fext, fidx = _external_forces(model, bridge_force_n, n_steps)
    if initial is None:
        initial = static_state_system(model, system, x[0], road[0], road_v[0],
                                      gravity_m_s2=g)
    f0 = np.zeros(model.n_free)
    if fext.shape[0] == n_steps:
        f0[fidx] = fext[0]
    initial = _complete_state(model, system, rows[0], vals[0], conv[0], road[0], road_v[0],
                              g, initial, f0)
    rec = model.free_index[0::2].astype(np.int64)
    if reference:
        out_q, out_c, out_b, final = _reference_integrate(
            model, system, rows, vals, conv, road, road_v, g, dt, initial, rec, fext, fidx)
        return CoupledResponse(*out_q, *out_c, out_b if record_bridge else None, final)
    fwd, bwd, dinv, ainv = _effective_factors(model, dt)
    bridge = (band_rows(model.banded(model.mass_free)),
              band_rows(model.banded(model.stiffness_free)), fwd, bwd, dinv, ainv,
              float(model.rayleigh_alpha), float(model.rayleigh_beta))
    veh = _vehicle_factors(system, dt, g)
    contact = (rows, vals, _vehicle_rows(system, dt, vals, conv), conv,
               np.ascontiguousarray(road), np.ascontiguousarray(road_v))
    state = tuple(np.array(s, float, copy=True) for s in initial)
    nq = state[3].size
    outs = tuple(np.empty((n_steps, k)) for k in (nq, nq, nq, nw, nw))
    out_b = np.empty((n_steps, rec.size)) if record_bridge else np.empty((0, 0))
    newmark_kernel(bridge, veh, contact, fext, fidx, dt, state, rec,
                   outs + (out_b,))
    return CoupledResponse(*outs, out_b if record_bridge else None, CoupledState(*state))
