"""
Chainage-domain regression (B-splines), and the ``contact_ls`` method built on it.

Least squares in the chainage domain, one mode at a time on its band (twice the pass-band
rule's width; with ``band_factor <= 1``, for noisy sensors, the rule's width, narrowed
where the contact transfer would more than double the noise), filtered over the long
record. Over the bridge part the component is fitted by ``Re(c_n(x(t)) exp(i theta_n(t)))``
where ``c_n`` (complex) is a cubic B-spline in the measured chainage ``x(t)`` and
``theta_n`` the baseline's carrier phase (with its drift while the vehicle loads the mode;
without a carrier fit, a fixed carrier refined so that ``c_n`` keeps a fixed phase: the
line of ``c_n^2`` at zero frequency). The signed shape is the in-phase part
``Re(c_n exp(-i psi_n))``; the quadrature part (``2 v phi' / w``, behind the paper's
amplification factor ``R_m``) is left out by construction, so nodes are zeros crossed
with a sign change: signed shapes without judgment, for any number of nodal points. The
shape is pinned to zero at both ends (``ZERO_ENDS``: the deck rests on abutments; interior
supports are not assumed), which keeps entry/exit transients out of the end coefficients.

Measured (``driveby_studies.methods_study``, paper's bridge and vehicle, FE reference,
paper's Eq. 39): smooth road, ideal sensor, ``contact_ls`` >= 0.9999 at 2-8 m/s and
0.9995 / 0.9999 / 1.0000 at 16 m/s, also with the margins cut away, +/- 20 % speed and a
two-span bridge; on a rough road (ISO A) with one sensor the road dominates the bands of
modes 1-2 (0.23 / 0.30 / 0.9996): use two sprung masses (:mod:`.residual`).
"""
from __future__ import annotations

import functools
from typing import Callable, NamedTuple, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import interpolate, signal, sparse

from .. import identification as _ident
from ..envelope import analytic_signal, band_component, pass_band
from ..errors import EstimatorError
from .contact import band_limit_hz, contact_signal, contact_transfer
from .registry import register, RawShapes, ShapeRequest

__all__ = ['Component', 'Preprocessed', 'regress_modes', 'regression_components']

REGRESSION_BAND_FACTOR = 2.0
ZERO_ENDS = True
NOISE_GAIN_LIMIT = 2.0


def _knots(length_m, n_intervals):
    inner = np.linspace(0.0, length_m, int(n_intervals) + 1)
    return np.concatenate([[0.0] * 3, inner, [length_m] * 3])


def _basis_sparse(x_m, knots):
    lo, hi = knots[0], knots[-1]
    xc = np.clip(np.asarray(x_m, dtype=np.float64), lo, hi)
    return interpolate.BSpline.design_matrix(xc, knots, 3).tocsr()


def _basis(x_m, knots):
    return _basis_sparse(x_m, knots).toarray()


class Component(NamedTuple):
    """Complex amplitude ``c(x)`` of one mode: B-spline coefficients over ``knots``."""

    frequency_hz: float
    coef: np.ndarray        # complex (n_basis,)
    knots: np.ndarray
    phase_rad: float        # psi: signed shape = Re(c exp(-i psi))

    def complex_at(self, x_m: ArrayLike) -> np.ndarray:
        """Complex amplitude at chainages ``x_m``."""
        return _basis_sparse(x_m, self.knots) @ self.coef

    def signed_at(self, x_m: ArrayLike) -> np.ndarray:
        """In-phase (signed) part at ``x_m``."""
        return np.real(self.complex_at(x_m) * np.exp(-1j * self.phase_rad))


def _intervals(k, freqs, speed_m_s, length_m):
    f = freqs[k]
    gap = min([f] + [abs(f - g) for j, g in enumerate(freqs) if j != k])
    cap = int(2.0 * length_m * 0.4 * gap / speed_m_s)
    return int(np.clip(cap, 4, 4 * (k + 3)))


def _decimate(x, q):
    """
    Decimate by ``q`` along axis 0 after a zero-phase low-pass.

    Order-8 Butterworth at 0.8 x the new Nyquist, run forward and backward with odd
    extension at the ends (no edge step); steep enough for the ``w^2``-amplified noise of a
    contact acceleration.
    """
    return signal.sosfiltfilt(_lowpass_sos(int(q)), x, axis=0)[::q]


@functools.lru_cache(maxsize=64)
def _lowpass_sos(q):
    return signal.butter(8, 0.8 / q, output='sos')


def _in_phase_angle(c):
    return 0.5 * float(np.angle(np.sum(c ** 2)))


def regression_components(sig: ArrayLike, fs_hz: float, x_m: ArrayLike,
                          freqs_hz: Sequence[float], length_m: float, *,
                          speed_m_s: Optional[float] = None,
                          intervals: Optional[Sequence[int]] = None,
                          low_intervals: Optional[int] = None,
                          refine_hz: Optional[float] = None, iterations: int = 2,
                          weights: Optional[Callable] = None,
                          zero_ends: bool = False) -> list:
    """
    Fit ``sum_n Re(c_n(x) exp(i 2 pi f_n t)) + b(x)`` to one passage (module notes).

    Parameters
    ----------
    sig : ndarray (N,)
        Signal over the bridge part only (sample 0 is t = 0).
    fs_hz : float
        Sample rate, Hz.
    x_m : ndarray (N,)
        Measured chainage of each sample (monotonic up to noise).
    freqs_hz : sequence of float
        Coarse carrier of each mode, Hz.
    length_m : float
        Bridge length.
    speed_m_s : float, optional
        Mean speed (for the default refinement range).
    intervals : sequence of int, optional
        B-spline intervals over the bridge for each mode's ``c_n``. Default: ``4 (k + 3)``
        for the k-th given frequency (k = 0, 1, ...), but no more than keep the band the
        spline spans in time (``v / (2 h)`` for knot spacing ``h``) within 0.4 times the
        distance to the nearest other line (0 Hz or another mode).
    low_intervals : int, optional
        Intervals of the quasi-static part ``b(x)`` (default 4-8 by the same rule; 0: no
        quasi-static part, for a band-passed signal).
    refine_hz : float, optional
        Half-width of the carrier search (default ``max(2 / T, 0.01 f)``).
    iterations : int
        Fit-and-refine rounds (the last fit uses the refined carriers).
    weights : ndarray (N,), optional
        Complex per-sample factor ``g(t)`` multiplying each mode's term (residual method:
        ``1 - exp(i w tau(t))``); given as a callable ``g(f_hz) -> (N,)``.
    zero_ends : bool
        Shapes vanish at both ends (the deck rests on abutments there): the two end
        B-splines are left out.

    Returns
    -------
    list of Component

    """
    sig, x = np.asarray(sig, dtype=np.float64), np.asarray(x_m, dtype=np.float64)
    freqs = np.array(freqs_hz, dtype=np.float64)
    dur = sig.size / fs_hz
    v = float(speed_m_s) if speed_m_s is not None else float(np.ptp(x)) / dur
    sig, x, wts, q = _decimated_input(sig, x, weights, fs_hz, freqs)
    fs = fs_hz / q
    t = np.arange(sig.size) / fs
    if intervals is None:
        intervals = [_intervals(k, freqs, v, length_m) for k in range(freqs.size)]
    if low_intervals is None:
        low_intervals = int(np.clip(2.0 * length_m * 0.4 * float(np.min(freqs)) / v, 4, 8))
    knots = [_knots(length_m, k) for k in intervals]
    bases = [(_basis_sparse(x, k)[:, 1:-1].tocsr() if zero_ends else _basis_sparse(x, k))
             for k in knots]
    low = (_basis_sparse(x, _knots(length_m, low_intervals)) if low_intervals > 0
           else sparse.csr_matrix((x.size, 0)))
    y = sig - np.mean(sig)
    lo_f, hi_f = freqs * (1 - 0.1), freqs * (1 + 0.1)
    half = refine_hz if refine_hz is not None else 2.0 / dur
    sub = max(1, int(fs / 50.0))
    for it in range(iterations + 1):
        comps = _fit_components(y, t, freqs, bases, knots, low, wts)
        if it == iterations:
            break
        # refine: keep c_n(t) at a fixed phase (the line of c^2 at zero frequency)
        for i, (f, c, kn, b) in enumerate(comps):
            shift = _phase_line(b[::sub] @ c, t[::sub], max(half, 0.002 * f))
            freqs[i] = float(np.clip(f + shift, lo_f[i], hi_f[i]))
    return [_component(f, c, kn, b[::sub] @ c, zero_ends) for f, c, kn, b in comps]


def _component(f_hz, coef, knots, samples, zero_ends):
    """One fitted mode as a :class:`Component` (end coefficients restored with zero_ends)."""
    psi = _in_phase_angle(samples)
    if zero_ends:
        coef = np.concatenate([[0.0], coef, [0.0]])
    return Component(float(f_hz), coef, knots, psi)


def _decimated_input(sig, x, weights, fs_hz, freqs):
    """Decimate (zero-phase) to >= 5 samples per period of the highest carrier."""
    q = int(max(1, min(8, fs_hz // (5.0 * float(np.max(freqs))))))
    if q > 1 and sig.size > 64 * q:
        sig = _decimate(sig - np.mean(sig), q)
        x = x[::q][:sig.size]
        wts = (lambda f: weights(f)[::q][:sig.size]) if weights is not None else None
        return sig, x, wts, q
    return sig, x, weights, 1


def _fit_components(y, t, freqs, bases, knots, low, wts):
    """One least-squares fit of all modes' complex B-spline amplitudes at ``freqs``."""
    cols = [low]
    for f, b in zip(freqs, bases):
        e = np.exp(2j * np.pi * f * t)
        if wts is not None:
            e = e * wts(f)
        cols.append(b.multiply(e.real[:, None]))
        cols.append(b.multiply(-e.imag[:, None]))
    a = sparse.hstack(cols, format='csr')
    at = a.T.tocsr()
    g = (at @ a).toarray()
    g[np.diag_indices_from(g)] += 1e-10 * np.trace(g) / g.shape[0]
    coef = np.linalg.solve(g, at @ y)
    comps = []
    k0 = low.shape[1]
    for f, b, kn in zip(freqs, bases, knots):
        nb = b.shape[1]
        c = coef[k0:k0 + nb] + 1j * coef[k0 + nb:k0 + 2 * nb]
        k0 += 2 * nb
        comps.append([f, c, kn, b])
    return comps


def _phase_line(c, ts, span):
    """Frequency offset (Hz, within ``+/- span``) of the line of ``c(t)^2`` nearest 0."""
    cc = c ** 2
    grid = np.linspace(-span, span, 161)
    val = np.abs(np.exp(-4j * np.pi * np.outer(grid, ts)) @ cc)
    j = int(np.argmax(val))
    if 0 < j < grid.size - 1:
        la, lb, lc = np.log(val[j - 1:j + 2] + 1e-300)
        den = la - 2 * lb + lc
        p = 0.0 if den >= 0 else float(np.clip(0.5 * (la - lc) / den, -0.5, 0.5))
        return grid[j] + p * (grid[1] - grid[0])
    return grid[j]


def _band_regression(k, sig, fs, x0, freqs, modes, length, v_mean, gain, i0, i1, *,
                     use_track=True, vehicle=None, band_factor=None):
    """
    Regress mode ``k`` on its own band of ``sig`` (margins used by the filter).

    The contact and residual signals carry sensor noise weighted by ``w^2``: fitted on the
    whole record, the noise far above a mode (orders of magnitude stronger than the mode)
    leaks into its columns through the ends of the record. Each mode is therefore fitted
    on its band (the pass-band rule's half-width times ``REGRESSION_BAND_FACTOR``, clipped
    at half the distance to the other modes), one mode at a time; the quasi-static part is
    filtered out with the rest.
    """
    sel = slice(i0, i1)
    f, n = freqs[k], modes[k]
    others = [g for j, g in enumerate(freqs) if j != k]
    band = pass_band(f, n, v_mean, length, neighbours_hz=others, fs_hz=fs,
                     envelope_factor=4.0 * (band_factor or REGRESSION_BAND_FACTOR))
    if vehicle is not None and band_factor is not None and band_factor <= 1.0:
        band = _noise_clip(band, f, vehicle)
    y, _, _ = band_component(sig, fs, band, margins=(i0, sig.size - i1))
    ints = [_intervals(k, np.asarray(freqs, dtype=float), v_mean, length)]
    # a quasi-static part only where the band reaches down towards 0 Hz
    low = 0 if band.lo_hz > 0.5 * f else None
    track = _carrier_track(y, fs, f, band.half_width_hz, i0, i1) if use_track else None
    if track is None:
        return regression_components(y[sel], fs, x0[sel], [f], length, speed_m_s=v_mean,
                                     weights=gain, intervals=ints, iterations=1,
                                     low_intervals=low, zero_ends=ZERO_ENDS)[0]
    f_c, dphase = track
    t_b = np.arange(i1 - i0) / fs

    def wts(g, dphase=dphase, f_c=f_c, t_b=t_b):
        e = np.exp(1j * (dphase[sel] - 2.0 * np.pi * (g - f_c) * t_b))
        return e * gain(g) if gain is not None else e
    return regression_components(y[sel], fs, x0[sel], [f_c], length, speed_m_s=v_mean,
                                 weights=wts, intervals=ints, iterations=0, low_intervals=low,
                                 zero_ends=ZERO_ENDS)[0]


def _noise_clip(band, f, vehicle):
    """
    Narrow a contact-signal band where the contact transfer amplifies the sensor's noise.

    The noise of ``U_c''`` grows as ``|1 - m w^2 / (k + i w c)|``: the band is kept where
    that gain is at most ``NOISE_GAIN_LIMIT`` times its value at the carrier.
    """
    g0 = abs(contact_transfer(f, vehicle))
    half = band.half_width_hz
    while half > 1e-3 and abs(contact_transfer(f + half, vehicle)) > NOISE_GAIN_LIMIT * g0:
        half *= 0.9
    if half == band.half_width_hz:
        return band
    return band._replace(lo_hz=f - half, hi_hz=f + half, half_width_hz=half,
                         limited_by='contact-transfer noise gain')


def _carrier_track(y, fs, f, search_hz, i0, i1):
    """Baseline carrier model (``identification.fit_carrier``): (f_mean, phase - 2 pi f t)."""
    if not hasattr(_ident, 'fit_carrier'):
        return None
    z = analytic_signal(y)
    w = _ident.weight_integral(z, fs, i0, i1)
    fit = _ident.fit_carrier(z, fs, f, search_hz, i0, i1, weights=w)
    if not fit.found:
        return None
    f_c = float(fit.loaded_frequency_hz)
    t = (np.arange(y.size) - i0) / fs
    return f_c, fit.phase_track(w, fs, i0) - 2.0 * np.pi * f_c * t


def _sliced(fn, sel):
    def part(f_hz):
        return fn(f_hz)[sel]
    return part


class Preprocessed(NamedTuple):
    """Signal to demodulate, on the passage clock, with the residual's complex gain."""

    signal: np.ndarray              # (N,)
    gain: object                    # None or callable f_hz -> complex (N,) (residual)
    valid: np.ndarray               # bool (N,): samples where the signal is defined


def regress_modes(req: ShapeRequest, pre: Preprocessed,
                  solve: Optional[Callable] = None) -> RawShapes:
    """
    Shapes of every mode of ``req`` from the band regression of ``pre``'s signal.

    Parameters
    ----------
    req : ShapeRequest
        The passage, the coarse frequencies and the chainages.
    pre : Preprocessed
        The signal to demodulate (contact acceleration or residual).
    solve : callable, optional
        ``solve(k, regress) -> Component`` for mode ``k``, where ``regress()`` gives the
        regression's component (computed once, when called); default: the regression.

    Returns
    -------
    RawShapes

    Raises
    ------
    EstimatorError
        If the signal is not defined over the whole bridge part.

    """
    p = req.passage
    freqs = list(req.frequencies_hz)
    modes = req.numbers()
    fs = float(p.fs_hz)
    i0, i1 = int(p.entry_index), int(p.exit_index)
    length = float(p.bridge_length_m)
    x_all = np.asarray(p.chainage_m, dtype=np.float64)
    x0 = x_all[:, 0] if x_all.ndim == 2 else x_all
    v_mean = float(np.mean(np.asarray(p.speed_m_s, dtype=np.float64)[i0:i1]))
    sel = slice(i0, i1)
    ok = pre.valid[sel]
    if not np.all(ok):
        msg = (f'{np.count_nonzero(~ok)} bridge samples of the leading mass are not '
               'covered by the trailing one (record too short after exit)')
        raise EstimatorError(msg)
    gain = _sliced(pre.gain, sel) if pre.gain is not None else None
    shapes, amps, f_out = [], [], []
    for k in range(len(freqs)):
        regress = functools.lru_cache(maxsize=1)(functools.partial(
            _band_regression, k, pre.signal, fs, x0, freqs, modes, length, v_mean, gain,
            i0, i1, use_track=True, vehicle=req.vehicle, band_factor=req.band_factor))
        c = solve(k, regress) if solve is not None else regress()
        shapes.append(c.signed_at(req.positions_m))
        amps.append(np.abs(c.complex_at(req.positions_m)))
        f_out.append(c.frequency_hz)
    return RawShapes(f_out, shapes, amps)


def contact_preprocessed(req: ShapeRequest) -> Preprocessed:
    """Return the contact acceleration of ``req``'s passage as the signal to demodulate."""
    u = contact_signal(req.passage, req.vehicle,
                       band_limit_hz(req.passage.fs_hz, req.frequencies_hz))
    return Preprocessed(u, None, np.ones(u.size, bool))


@register('contact_ls', summary='contact response, chainage regression',
          description='contact-point acceleration, chainage-domain regression')
def contact_ls(req: ShapeRequest) -> RawShapes:
    """Return the chainage-domain regression shapes of the contact acceleration."""
    return regress_modes(req, contact_preprocessed(req))
