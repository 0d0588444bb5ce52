"""
The bridge seen by a vehicle's wheels: modal oscillators driven by the measured wheel forces.

In modal coordinates (deck displacement ``u`` up, wheel forces ``P_j`` down on the deck)
one mode obeys

    r'' + 2 zeta w r' + w^2 r = -sum_j psi(x_j(t)) P_j(t),   u_j(t) = psi(x_j(t)) r(t),

with ``psi = phi / sqrt(M)`` the mass-normalised mode shape, the only scale the wheels can
identify. The shape is a smooth basis, ``psi(x) = sum_a c_a B_a(x)`` with
``B_a = sin(a pi x / L)`` (zero at the supports at both ends of the deck, any end slopes).

The oscillator is integrated exactly for a forcing that is cubic between samples (the cubic
through four neighbouring samples), so the error is fourth order in ``w dt`` and the free
vibration's frequency is exact at any step: a record can be fitted at a few samples per
period of the highest mode. The step's weights are closed forms: the damped oscillator's
transition matrix and the forcing's moments by parts, ``A gamma_m = gamma_{m-1} - b h^m /
m!`` (what Van Loan's augmented matrix exponential gives). The step is four forcing taps
and one second-order recursion, run
together over many forcing histories by one compiled kernel (:func:`_oscillator_run`).

:class:`BandOperator` turns a deck displacement history into what a band-limited
measurement of its acceleration holds: the second derivative times a zero-phase band gain,
evaluated with the record mirrored (even extension), exactly as
:func:`~.contact.wheel_contact_acceleration` treats the measured record. Kinks of
``u_j(t)`` (a wheel rolling onto a deck that already vibrates) then give the same smeared
pulse in the model as in the measurement. No rclpy here.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike
from driveby_common.compiled import jit
from scipy import fft

from ..errors import ConfigError

__all__ = ['advanced', 'band_gain', 'BandOperator', 'modal_response', 'oscillator_step',
           'sine_basis', 'warm_up']

#: Order of the Butterworth magnitude of each band edge (the gain is zero-phase)
BAND_ORDER = 16


class OscillatorStep(NamedTuple):
    """One sample step of a damped oscillator with cubic-interpolated forcing."""

    taps: np.ndarray        # (4, 2): weights of g[k-1], g[k], g[k+1], g[k+2] on the state
    transition: np.ndarray  # (2, 2): state transition over one step


def oscillator_step(omega_rad_s: float, zeta: float, dt_s: float) -> OscillatorStep:
    """
    Return the exact step of ``r'' + 2 zeta w r' + w^2 r = -g`` for cubic ``g`` (notes).

    Parameters
    ----------
    omega_rad_s : float
        Natural circular frequency, rad/s.
    zeta : float
        Damping ratio.
    dt_s : float
        Sample step, s.

    Returns
    -------
    OscillatorStep

    """
    w, h = float(omega_rad_s), float(dt_s)
    if not (w > 0 and h > 0 and abs(zeta) < 1.0):
        msg = f'need omega_rad_s > 0 (got {w}), dt_s > 0 (got {h}) and |zeta| < 1 (got {zeta})'
        raise ConfigError(msg)
    # scalar arithmetic: called once per model evaluation, where numpy's overhead on 2 x 2
    # arrays would dominate
    sigma, wd = zeta * w, w * math.sqrt(1.0 - zeta * zeta)
    decay = math.exp(-sigma * h)
    cos, sin = decay * math.cos(wd * h), decay * math.sin(wd * h)
    p11, p12 = cos + sigma / wd * sin, sin / wd
    p21, p22 = -w * w / wd * sin, cos - sigma / wd * sin
    i11, i12 = -2.0 * zeta / w, -1.0 / (w * w)      # A^-1 = [[i11, i12], [1, 0]], b = (0, -1)
    # gamma_m = int_0^h exp(A (h - s)) b s^m / m! ds; by parts A gamma_m = gamma_{m-1} - b h^m / m!
    v1, v2 = -p12, 1.0 - p22                        # (phi - I) b
    gam = [(i11 * v1 + i12 * v2, v1)]
    for m, fact in ((1, 1.0), (2, 2.0), (3, 6.0)):
        v1, v2 = gam[-1][0], gam[-1][1] + h ** m / fact
        gam.append((i11 * v1 + i12 * v2, v1))
    gam = np.array(gam).T                            # weights of g, g', g'', g''' at t_k
    phi = np.array([[p11, p12], [p21, p22]])
    # derivatives at t_k of the cubic through g[k-1], g[k], g[k+1], g[k+2]
    deriv = np.array([[0.0, 1.0, 0.0, 0.0],
                      [-2.0 / (6 * h), -3.0 / (6 * h), 6.0 / (6 * h), -1.0 / (6 * h)],
                      [1.0 / h ** 2, -2.0 / h ** 2, 1.0 / h ** 2, 0.0],
                      [-1.0 / h ** 3, 3.0 / h ** 3, -3.0 / h ** 3, 1.0 / h ** 3]])
    return OscillatorStep((gam @ deriv).T, phi)


def modal_response(forcing: ArrayLike, omega_rad_s: float, zeta: float,
                   dt_s: float) -> np.ndarray:
    """
    Response ``r`` of one mode at rest at the first sample to the forcing ``g`` (notes).

    Parameters
    ----------
    forcing : array_like (..., N)
        ``g(t)`` (N m^-1 kg^-1/2 for a mass-normalised shape) on a uniform clock, along the
        last axis; any leading axes are independent histories.
    omega_rad_s, zeta : float
        Natural circular frequency (rad/s) and damping ratio.
    dt_s : float
        Sample step, s.

    Returns
    -------
    ndarray (..., N)
        ``r(t_k)``, zero at ``k = 0``.

    """
    g = np.asarray(forcing, dtype=np.float64)
    if g.shape[-1] < 2:
        msg = f'forcing needs >= 2 samples along its last axis, got shape {g.shape}'
        raise ConfigError(msg)
    step = oscillator_step(omega_rad_s, zeta, dt_s)
    flat = np.ascontiguousarray(g.reshape(-1, g.shape[-1]))
    out = np.empty_like(flat)
    _oscillator_run(np.ascontiguousarray(step.taps), step.transition, flat, out)
    return out.reshape(g.shape)


@jit
def _oscillator_run(taps, phi, g, out):
    """
    Run the step over each row of ``g`` (H, N) into ``out``: ``s_k+1 = phi s_k + v_k``.

    ``v_k`` is the taps' sum over ``g[k-1] .. g[k+2]``, the forcing extrapolated linearly
    one sample before and two after the record; ``out[:, k]`` is ``s_k[0]`` from rest.
    """
    rows, n = g.shape
    for row in range(rows):
        x = g[row]
        ext1 = 2.0 * x[n - 1] - x[n - 2]
        ext2 = 3.0 * x[n - 1] - 2.0 * x[n - 2]
        s0, s1 = 0.0, 0.0
        for k in range(n):
            out[row, k] = s0
            gm = x[k - 1] if k > 0 else 2.0 * x[0] - x[1]
            g1 = x[k + 1] if k + 1 < n else ext1
            g2 = x[k + 2] if k + 2 < n else (ext1 if k + 2 == n else ext2)
            v0 = taps[0, 0] * gm + taps[1, 0] * x[k] + taps[2, 0] * g1 + taps[3, 0] * g2
            v1 = taps[0, 1] * gm + taps[1, 1] * x[k] + taps[2, 1] * g1 + taps[3, 1] * g2
            s0, s1 = phi[0, 0] * s0 + phi[0, 1] * s1 + v0, phi[1, 0] * s0 + phi[1, 1] * s1 + v1


def warm_up() -> bool:
    """
    Compile (or load from the cache) the kernel of :func:`modal_response` on a tiny input.

    Returns
    -------
    bool
        True when the response of a tiny forcing is finite.

    """
    return bool(np.all(np.isfinite(modal_response(np.ones((2, 8)), 1.0, 0.01, 0.1))))


def sine_basis(x_m: ArrayLike, length_m: float, size: int) -> np.ndarray:
    """
    Return ``sin(a pi x / L)``, ``a = 1..size``, zero off the deck.

    Parameters
    ----------
    x_m : array_like
        Chainages, m.
    length_m : float
        Deck length, m.
    size : int
        Number of basis functions.

    Returns
    -------
    ndarray (size, ...)
        One row per basis function.

    """
    x = np.asarray(x_m, dtype=np.float64)
    on = (x >= 0.0) & (x <= length_m)
    theta = np.pi * np.clip(x, 0.0, length_m) / length_m
    out = np.empty((size,) + x.shape)
    if size == 0:
        return out
    # sin((a + 1) t) = 2 cos(t) sin(a t) - sin((a - 1) t): one sine and one cosine per point
    out[0] = np.where(on, np.sin(theta), 0.0)
    twice_cos = 2.0 * np.cos(theta)
    for a in range(1, size):
        out[a] = twice_cos * out[a - 1] - (out[a - 2] if a > 1 else 0.0)
    return out


def band_gain(f_hz: ArrayLike, low_hz: float, high_hz: float) -> np.ndarray:
    """Return the zero-phase band gain (Butterworth magnitudes per edge; low_hz 0: low-pass)."""
    f = np.abs(np.asarray(f_hz, dtype=np.float64))
    hi = 1.0 / np.sqrt(1.0 + (f / high_hz) ** (2 * BAND_ORDER))
    if low_hz <= 0.0:
        return hi
    with np.errstate(divide='ignore'):
        return hi / np.sqrt(1.0 + (low_hz / f) ** (2 * BAND_ORDER))


def advanced(spec: np.ndarray, f_hz: np.ndarray, advance_s: Optional[float]) -> np.ndarray:
    """
    Return the front spectrum minus the rear one ``advance_s`` later (None: ``spec``).

    Parameters
    ----------
    spec : ndarray (..., 2, F)
        Spectra of front and rear records (axis -2), complex.
    f_hz : ndarray (F,)
        Their frequencies, Hz.
    advance_s : float or None
        Time by which the rear record lags the front one, s.

    Returns
    -------
    ndarray (..., F), or ``spec`` itself for None

    """
    if advance_s is None:
        return spec
    return spec[..., 0, :] - spec[..., 1, :] * np.exp(2j * np.pi * f_hz * advance_s)


class BandOperator:
    """
    Band-limited second derivative of records of ``n`` samples at ``fs_hz`` (notes).

    Parameters
    ----------
    n : int
        Samples per record.
    fs_hz : float
        Sample rate, Hz.
    low_hz, high_hz : float
        Band edges, Hz.
    multiple : int
        The transform length is a multiple of it (at least ``2 n``, mirror and zeros).

    """

    def __init__(self, n: int, fs_hz: float, low_hz: float, high_hz: float, *,
                 multiple: int = 1):
        self.n = int(n)
        m = max(1, int(multiple))
        self.nfft = m * fft.next_fast_len(-(-2 * self.n // m), real=True)
        self.f_hz = fft.rfftfreq(self.nfft, 1.0 / fs_hz)
        self.gain = band_gain(self.f_hz, low_hz, high_hz)
        self.accel_gain = -(2.0 * np.pi * self.f_hz) ** 2 * self.gain

    def spectrum(self, x: ArrayLike) -> np.ndarray:
        """Return the spectra of the mirrored records ``x`` (last axis: time)."""
        x = np.asarray(x, dtype=np.float64)
        pad = np.empty(x.shape[:-1] + (self.nfft,))
        pad[..., :self.n] = x
        pad[..., self.n:2 * self.n] = x[..., ::-1]
        pad[..., 2 * self.n:] = 0.0
        return fft.rfft(pad, axis=-1)

    def inverse(self, spec: np.ndarray, *, advance_s: Optional[float] = None) -> np.ndarray:
        """Return the records of spectra ``spec`` (``advance_s``: as :meth:`accel`)."""
        return fft.irfft(advanced(spec, self.f_hz, advance_s), self.nfft, axis=-1)[..., :self.n]

    def _apply(self, x, gain, advance_s):
        return self.inverse(self.spectrum(x) * gain, advance_s=advance_s)

    def accel(self, disp: ArrayLike, *, advance_s: Optional[float] = None) -> np.ndarray:
        """
        Return the band-limited acceleration of displacement records (last axis: time).

        With ``advance_s`` the records come in pairs (axis -2: front, rear wheel) and the
        result is the front one minus the rear one ``advance_s`` later: on a road that the
        rear wheel meets ``advance_s`` after the front one, the road cancels.
        """
        return self._apply(disp, self.accel_gain, advance_s)

    def band(self, accel: ArrayLike, *, advance_s: Optional[float] = None) -> np.ndarray:
        """Return the band-limited part of acceleration records (``advance_s``: as accel)."""
        return self._apply(accel, self.gain, advance_s)
