"""
Contact-point response of each wheel of a two-axle vehicle from its accelerometers.

The vehicle's own dynamics are removed with its known parameters, so that what is left is
``w``, the road plus the bridge under each wheel. Axle ``i`` (unsprung mass ``m_a``,
suspension ``k_s, c_s``, tyre ``k_t, c_t``) obeys the tyre force balance

    m_a y'' = k_s (b - y) + c_s (b' - y') - k_t (y - w) - c_t (y' - w'),

``b`` the body point above the axle (heave + lever arm times pitch). In the frequency
domain, for accelerations ``A = -w^2 X``,

    W'' = Y'' - [(k_s + i w c_s) (B'' - Y'') + m_a w^2 Y''] / (k_t + i w c_t).

The body point's acceleration ``B''`` comes from the body accelerometers (heave and pitch by
least squares over their lever arms). Without an axle accelerometer, ``Y''`` follows from
the body's own balance (two axles): ``M z'' = -F_0 - F_1``, ``J theta'' = -a_0 F_0 - a_1 F_1``
with the suspension forces ``F_i = (k_s + i w c_s)(B_i - Y_i)`` (on the axle, up). The
transfers grow as ``w^2``, so every output is low-passed (zero-phase, Butterworth order 8
magnitude) at a given band limit. The record is zero-padded to twice its length so that the
FFT's wrap-around does not reach it; the pad is the record's mirror image, so that no step
at its end (a vehicle still moving) is differentiated.

The force of each wheel on the deck follows from the same balances and the masses alone:
``P_i = W_i + m_a y_i'' - F_i``, ``W_i`` the static wheel load (body weight shared by the
lever rule, plus the axle's), ``F_i`` the suspension force on axle ``i`` from the body's
heave and pitch balance above. Springs and dampers do not enter, so the forcing of the
bridge is measured, including what the dampers take out of it.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft

from ..errors import ConfigError

__all__ = ['AxleParams', 'TwoAxleParams', 'as_two_axle', 'body_point_acceleration',
           'rigid_ground_matrices', 'static_wheel_loads_n', 'wheel_contact_acceleration',
           'wheel_forces_n']


class AxleParams(NamedTuple):
    """One axle (SI units): position ahead of the centre of gravity, mass, springs."""

    position_m: float
    mass_kg: float
    suspension_stiffness_n_m: float
    tyre_stiffness_n_m: float
    suspension_damping_n_s_m: float = 0.0
    tyre_damping_n_s_m: float = 0.0


class TwoAxleParams(NamedTuple):
    """Rigid body on axles: body mass (kg), pitch inertia (kg m^2), axles front first."""

    body_mass_kg: float
    pitch_inertia_kg_m2: float
    axles: tuple

    @property
    def wheelbase_m(self) -> float:
        """Return the front-to-rear axle distance, m."""
        return self.axles[0].position_m - self.axles[-1].position_m


_AXLE_FIELDS = AxleParams._fields


def _get(obj, key, default=None):
    if isinstance(obj, dict):
        return obj.get(key, default)
    return getattr(obj, key, default)


def as_two_axle(vehicle: Any) -> TwoAxleParams:
    """
    Return :class:`TwoAxleParams` from a scenario ``vehicle:`` mapping or a vehicle object.

    Parameters
    ----------
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        With ``body_mass_kg``, ``pitch_inertia_kg_m2`` and ``axles`` (each with the fields
        of :class:`AxleParams`; dampers optional).

    Returns
    -------
    TwoAxleParams

    Raises
    ------
    ConfigError
        If a field is missing, a mass or stiffness is not > 0, a damping is negative or
        there are not exactly two axles, front first.

    """
    if isinstance(vehicle, TwoAxleParams):
        return vehicle
    try:
        axles = tuple(AxleParams(*(float(_get(a, k, 0.0 if 'damping' in k else None))
                                   for k in _AXLE_FIELDS)) for a in _get(vehicle, 'axles'))
        v = TwoAxleParams(float(_get(vehicle, 'body_mass_kg')),
                          float(_get(vehicle, 'pitch_inertia_kg_m2')), axles)
    except (TypeError, ValueError) as exc:
        msg = f'vehicle={vehicle!r} is not a two-axle vehicle model ({exc})'
        raise ConfigError(msg) from None
    if len(v.axles) != 2 or not v.axles[0].position_m > v.axles[1].position_m:
        msg = (f'vehicle needs exactly two axles, front first (position_m decreasing), got '
               f'{[a.position_m for a in v.axles]}')
        raise ConfigError(msg)
    positive = [v.body_mass_kg, v.pitch_inertia_kg_m2] + [
        x for a in v.axles for x in (a.mass_kg, a.suspension_stiffness_n_m,
                                     a.tyre_stiffness_n_m)]
    damping = [x for a in v.axles for x in (a.suspension_damping_n_s_m,
                                            a.tyre_damping_n_s_m)]
    if not (all(x > 0 for x in positive) and all(x >= 0 for x in damping)):
        msg = (f'vehicle masses, inertia and stiffnesses {positive} must be > 0 and '
               f'dampings {damping} >= 0')
        raise ConfigError(msg)
    return v


def rigid_ground_matrices(vehicle: Any) -> tuple:
    """
    Return the (M, C, K) of the vehicle on a rigid road (heave, pitch, front and rear axle).

    Degrees of freedom body heave ``z``, pitch ``theta`` (nose up) and the axles ``y_i``;
    suspension spring and damper between ``z + a_i theta`` and ``y_i``, tyre from ``y_i`` to
    the ground.
    """
    v = as_two_axle(vehicle)
    mass = np.diag([v.body_mass_kg, v.pitch_inertia_kg_m2] + [a.mass_kg for a in v.axles])

    def matrix(susp, tyre):
        out = np.zeros((4, 4))
        for i, a in enumerate(v.axles):
            link = np.zeros(4)
            link[[0, 1, 2 + i]] = 1.0, a.position_m, -1.0       # suspension stretch
            out += susp(a) * np.outer(link, link)
            out[2 + i, 2 + i] += tyre(a)
        return out
    damp = matrix(lambda a: a.suspension_damping_n_s_m, lambda a: a.tyre_damping_n_s_m)
    stiff = matrix(lambda a: a.suspension_stiffness_n_m, lambda a: a.tyre_stiffness_n_m)
    return mass, damp, stiff


def body_point_acceleration(body_accel_m_s2: ArrayLike, positions_m: Sequence[float],
                            at_m: Sequence[float]) -> np.ndarray:
    """
    Body acceleration at ``at_m`` from body accelerometers at ``positions_m`` (rigid body).

    Parameters
    ----------
    body_accel_m_s2 : array_like (N, s)
        Body accelerometers (gravity removed), m/s^2.
    positions_m : sequence of float (s,)
        Their positions ahead of the centre of gravity, m.
    at_m : sequence of float
        Where the body acceleration is wanted (e.g. above each axle), m.

    Returns
    -------
    ndarray (N, len(at_m))
        ``z'' + x theta''`` with heave and pitch fitted by least squares (one sensor: heave
        only, the pitch taken as zero).

    """
    a = np.asarray(body_accel_m_s2, dtype=np.float64).reshape(
        np.shape(body_accel_m_s2)[0], -1)
    p = np.asarray(positions_m, dtype=np.float64)
    if a.shape[1] != p.size or p.size == 0:
        msg = f'body accelerations of shape {a.shape} need one position each, got {p.size}'
        raise ConfigError(msg)
    if p.size == 1 or np.ptp(p) == 0.0:
        return np.repeat(a.mean(axis=1)[:, None], len(at_m), axis=1)
    design = np.stack([np.ones_like(p), p], axis=1)
    # z'', theta'' (2, N): the design's pseudo-inverse applied sample by sample (numpy's
    # loops; a multi-threaded LAPACK solve over N right-hand sides stalls on a busy core)
    coef = np.einsum('ps,ns->pn', np.linalg.pinv(design), a)
    at = np.stack([np.ones(len(at_m)), np.asarray(at_m, dtype=np.float64)], axis=1)
    return (at @ coef).T


def _mirror(x, nfft):
    """``x`` followed by its mirror image (and zeros) up to ``nfft`` samples."""
    out = np.zeros((nfft,) + x.shape[1:])
    out[:x.shape[0]] = x
    out[x.shape[0]:2 * x.shape[0]] = x[::-1]
    return out


def _lowpass_gain(f_hz, lowpass_hz):
    return 1.0 / np.sqrt(1.0 + (f_hz / lowpass_hz) ** 16)


def _pair(x, fs_hz, what):
    """``x`` as an (N, 2) float array (front, rear), with ``fs_hz`` checked."""
    x = np.asarray(x, dtype=np.float64)
    if not fs_hz > 0 or x.ndim != 2 or x.shape[1] != 2:
        msg = (f'need fs_hz > 0 (got {fs_hz}) and {what} accelerations of shape (N, 2), got '
               f'{x.shape}')
        raise ConfigError(msg)
    return x


def _grid(n, fs_hz):
    """FFT length of a mirrored record of ``n`` samples, its frequencies (Hz, rad/s)."""
    nfft = fft.next_fast_len(2 * n)
    f = fft.rfftfreq(nfft, 1.0 / fs_hz)
    return nfft, f, 2.0 * np.pi * f


def _suspensions(v, w):
    """Complex suspension stiffness ``k + i w c`` per frequency and axle, (F, 2)."""
    return np.array([a.suspension_stiffness_n_m + 1j * w * a.suspension_damping_n_s_m
                     for a in v.axles]).T


def wheel_contact_acceleration(body_point_m_s2: ArrayLike, fs_hz: float, vehicle: Any, *,
                               axle_accel_m_s2: Optional[ArrayLike] = None,
                               lowpass_hz: Optional[float] = None) -> np.ndarray:
    """
    Contact-point acceleration ``w''`` under each wheel (module notes).

    Parameters
    ----------
    body_point_m_s2 : array_like (N, 2)
        Body acceleration above the front and the rear axle (:func:`body_point_acceleration`),
        gravity removed, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    vehicle : TwoAxleParams or anything :func:`as_two_axle` reads
        The vehicle model.
    axle_accel_m_s2 : array_like (N, 2), optional
        Axle accelerometers (front, rear); None: the axle motion from the body's balance.
    lowpass_hz : float, optional
        Band limit of the output, Hz (default ``0.4 fs``).

    Returns
    -------
    ndarray (N, 2)
        ``w''`` of the front and the rear wheel, m/s^2, on the same clock.

    Raises
    ------
    ConfigError
        For a bad vehicle, sample rate or array shapes.

    """
    v = as_two_axle(vehicle)
    b = _pair(body_point_m_s2, fs_hz, 'body')
    n = b.shape[0]
    nfft, f, w = _grid(n, fs_hz)
    spec_b = fft.rfft(_mirror(b - b[0], nfft), axis=0)
    susp = _suspensions(v, w)                                   # (F, 2)
    tyre = np.array([a.tyre_stiffness_n_m + 1j * w * a.tyre_damping_n_s_m
                     for a in v.axles]).T
    if axle_accel_m_s2 is not None:
        y = np.asarray(axle_accel_m_s2, dtype=np.float64)
        if y.shape != b.shape:
            msg = f'axle accelerations of shape {y.shape} must match the body ones {b.shape}'
            raise ConfigError(msg)
        spec_y = fft.rfft(_mirror(y - y[0], nfft), axis=0)
    else:
        spec_y = _axle_from_body(spec_b, w, susp, v)
    m_a = np.array([a.mass_kg for a in v.axles])
    spec_w = spec_y - (susp * (spec_b - spec_y) + m_a * (w ** 2)[:, None] * spec_y) / tyre
    spec_w *= _lowpass_gain(f, lowpass_hz or 0.4 * fs_hz)[:, None]
    return fft.irfft(spec_w, nfft, axis=0)[:n]


def _axle_from_body(spec_b, w, susp, v):
    """Axle acceleration spectra from the body's heave and pitch balance (two axles)."""
    lever = np.stack([np.ones(2), np.array([a.position_m for a in v.axles])])   # (2, 2)
    heave_pitch = np.linalg.solve(lever.T, spec_b.T)             # B_i = Z'' + a_i Theta''
    # suspension forces F_i on the body (up): sum F = M z'', sum a_i F_i = J theta''
    force = np.linalg.solve(lever, np.stack([v.body_mass_kg * heave_pitch[0],
                                             v.pitch_inertia_kg_m2 * heave_pitch[1]]))
    # F_i = susp_i (Y_i - B_i) in displacements, i.e. Y_i'' = B_i'' - w^2 F_i / susp_i
    return spec_b - (w ** 2)[:, None] * force.T / susp


def body_from_axles(axle_accel_m_s2: ArrayLike, fs_hz: float, vehicle: Any, *,
                    lowpass_hz: Optional[float] = None) -> np.ndarray:
    """
    Return the body acceleration above each axle from the axle accelerometers alone.

    The body (mass ``M``, pitch inertia ``J``) is driven through the suspensions only:
    with ``S_i = k_i + i w c_i``, ``q = (z'', theta'')`` and the lever ``L = [[1, 1],
    [a_0, a_1]]``, ``(L S L^T - w^2 diag(M, J)) q = L S y''`` at each frequency, and the
    body above axle ``i`` is ``z'' + a_i theta''`` (the inverse of the relation that gives
    the axles from the body). An undamped suspension leaves the body's own modes
    undetermined (the matrix is singular at their frequencies), so a damping is required.

    Parameters
    ----------
    axle_accel_m_s2 : array_like (N, 2)
        Front and rear axle accelerometers (gravity removed), m/s^2.
    fs_hz : float
        Sample rate, Hz.
    vehicle : TwoAxleParams or anything :func:`as_two_axle` reads
        The vehicle model.
    lowpass_hz : float, optional
        Band limit of the output, Hz (default ``0.4 fs``).

    Returns
    -------
    ndarray (N, 2)
        Body acceleration above the front and the rear axle, m/s^2.

    Raises
    ------
    ConfigError
        For bad shapes or sample rate, or a suspension without damping.

    """
    v = as_two_axle(vehicle)
    y = _pair(axle_accel_m_s2, fs_hz, 'axle')
    if not all(a.suspension_damping_n_s_m > 0 for a in v.axles):
        msg = ('axle accelerometers alone need a damped suspension (suspension_damping_n_s_m '
               '> 0): without damping the body modes are not determined by the axles')
        raise ConfigError(msg)
    n = y.shape[0]
    nfft, f, w = _grid(n, fs_hz)
    susp = _suspensions(v, w)                                   # (F, 2)
    lever = np.stack([np.ones(2), np.array([a.position_m for a in v.axles])])   # (2, 2)
    system = np.einsum('ij,fj,kj->fik', lever, susp, lever)
    system[:, 0, 0] -= w ** 2 * v.body_mass_kg
    system[:, 1, 1] -= w ** 2 * v.pitch_inertia_kg_m2
    spec_y = fft.rfft(_mirror(y - y[0], nfft), axis=0)
    rhs = np.einsum('ij,fj->fi', lever, susp * spec_y)
    heave_pitch = np.linalg.solve(system, rhs[:, :, None])[:, :, 0]
    spec_b = heave_pitch @ lever                                # (F, 2): z'' + a_i theta''
    spec_b *= _lowpass_gain(f, lowpass_hz or 0.4 * fs_hz)[:, None]
    return fft.irfft(spec_b, nfft, axis=0)[:n] + y[0]


def static_wheel_loads_n(vehicle: Any, gravity_m_s2: float = 9.81) -> np.ndarray:
    """
    Return the static force of each wheel on a level deck (lever rule), N.

    Parameters
    ----------
    vehicle : TwoAxleParams or anything :func:`as_two_axle` reads
        The vehicle model.
    gravity_m_s2 : float
        Gravity, m/s^2.

    Returns
    -------
    ndarray (2,)
        Front and rear wheel load, N (down on the deck).

    """
    v = as_two_axle(vehicle)
    a0, a1 = (a.position_m for a in v.axles)
    share = np.array([-a1, a0]) / (a0 - a1)
    return gravity_m_s2 * (v.body_mass_kg * share + np.array([a.mass_kg for a in v.axles]))


def wheel_forces_n(body_accel_m_s2: ArrayLike, body_positions_m: Sequence[float],
                   fs_hz: float, vehicle: Any, *,
                   axle_accel_m_s2: Optional[ArrayLike] = None,
                   gravity_m_s2: float = 9.81,
                   lowpass_hz: Optional[float] = None) -> np.ndarray:
    """
    Return each wheel's force on the deck from the accelerometers and masses (module notes).

    Parameters
    ----------
    body_accel_m_s2 : array_like (N, s)
        Body accelerometers (gravity removed), m/s^2.
    body_positions_m : sequence of float (s,)
        Their positions ahead of the centre of gravity, m (one sensor: no pitch).
    fs_hz : float
        Sample rate, Hz.
    vehicle : TwoAxleParams or anything :func:`as_two_axle` reads
        The vehicle model.
    axle_accel_m_s2 : array_like (N, 2), optional
        Axle accelerometers (front, rear); None: the axle motion from the body's balance
        (then low-passed at ``lowpass_hz``, default ``0.4 fs``).
    gravity_m_s2 : float
        Gravity, m/s^2.
    lowpass_hz : float, optional
        Band limit of the axle motion derived without axle accelerometers, Hz.

    Returns
    -------
    ndarray (N, 2)
        Front and rear wheel force, N, positive down on the deck.

    Raises
    ------
    ConfigError
        For a bad vehicle, sample rate or array shapes.

    """
    v = as_two_axle(vehicle)
    arms = [a.position_m for a in v.axles]
    hp = body_point_acceleration(body_accel_m_s2, body_positions_m, [0.0, 1.0])
    heave, pitch = hp[:, 0], hp[:, 1] - hp[:, 0]
    lever = np.stack([np.ones(2), np.array(arms)])
    susp = np.einsum('ij,jn->ni', np.linalg.inv(lever),
                     -np.stack([v.body_mass_kg * heave, v.pitch_inertia_kg_m2 * pitch]))
    if axle_accel_m_s2 is None:
        if not fs_hz > 0:
            msg = f'fs_hz={fs_hz} must be > 0'
            raise ConfigError(msg)
        b = body_point_acceleration(body_accel_m_s2, body_positions_m, arms)
        n = b.shape[0]
        nfft, f, w = _grid(n, fs_hz)
        spec = _axle_from_body(fft.rfft(_mirror(b - b[0], nfft), axis=0), w,
                               _suspensions(v, w), v)
        spec *= _lowpass_gain(f, lowpass_hz or 0.4 * fs_hz)[:, None]
        y = fft.irfft(spec, nfft, axis=0)[:n]
    else:
        y = np.asarray(axle_accel_m_s2, dtype=np.float64)
        if y.shape != susp.shape:
            msg = f'axle accelerations of shape {y.shape} must be (N, 2) with N = {len(susp)}'
            raise ConfigError(msg)
    mass = np.array([a.mass_kg for a in v.axles])
    return static_wheel_loads_n(v, gravity_m_s2) + mass * y - susp
