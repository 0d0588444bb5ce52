"""
Mode components: pass-band rule, zero-phase band-pass, Hilbert envelope, signed shape.

Physics of the component (seed paper Eqs. 22-33)
------------------------------------------------
While the sensor crosses a bridge of length ``L`` at speed ``v``, mode ``n`` (frequency
``f_n``) appears in the vehicle's acceleration as ``s(t) cos(2 pi f_n t + phi)`` where
``s(t) = A phi_n(x(t))`` follows the mode shape ``phi_n`` under the sensor. For a
simply supported span ``s = A sin(n pi v t / L)``: two lines at ``f_n +/- n v / (2 L)``
(Hz). The crossing lasts ``T = L / v`` only, so ``s`` is also truncated at entry and exit,
which spreads its spectrum around each line: the spectrum of ``sin(n pi t / T)`` on
``[0, T]`` has a main lobe ``1 / T = v / L`` wide on each side of the lines and tails
falling as ``1 / df^2``; the energy outside ``+/- (n / 2 + d) v / L`` is
``1.9e-4 / 5.6e-4 / 1.0e-3`` of the total for n = 1 / 2 / 3 at ``d = 4`` and
``6e-5 / 2.0e-4 / 3.8e-4`` at ``d = 6`` (it falls as ``n^2 / d^3``). What is cut away is
the sharp onset at the supports, so a narrower band rounds the shape off near the ends.

Pass-band rule (:func:`pass_band`)
----------------------------------
Half-width ``B_n = c * n v / (2 L) + d * v / L`` with

* ``c = 1``: the band is centred on ``f_n`` and must reach the two shifted lines at
  ``+/- n v / (2 L)``; ``c < 1`` would cut them, ``c > 1`` only adds noise.
* ``d = 6`` (default): six main-lobe widths beyond the lines keep >= 99.96 % of the
  component's energy for the first three modes (numbers above); on a pure
  ``sin(n pi x / L)`` envelope this bounds the paper-MAC loss from the end rounding to
  ``1e-4 / 2.5e-4 / 5e-4`` for n = 1 / 2 / 3. A larger ``d`` sharpens the ends but lets in
  noise in proportion to ``sqrt(B)``.

then clipped: at most ``neighbour_fraction`` (0.5) of the distance to the nearest other
peak (vehicle frequency, other modes), so each neighbour stays outside the band (a
Butterworth band of order 4 run forward and backward attenuates a line one half-width beyond
its edge by 40 dB or more: -39 dB above, -67 dB below the band for mode 1 of the paper's
case at 8 m/s); below ``f_n`` (band stays above 0 Hz) and below Nyquist. A clipped
band is reported (``PassBand.limited_by``), because the shape's ends then lose accuracy.
The same rule serves any bridge, speed and mode; nothing is tuned to one case.

Filter and envelope
-------------------
:func:`band_component` filters with ``scipy.signal.butter(order, [lo, hi], 'bandpass',
output='sos')`` and ``sosfiltfilt`` (zero phase: the envelope is not delayed). The record
given is the long one (bridge part plus margins). Where the margins are shorter than the
filter's settling time ``settle_cycles / B`` (plus the reach of the end mirror) the record
is extended by :func:`extend_record` (odd reflection under a long fade-out; the bridge
component is zero outside the bridge, so only the vehicle's response is continued); the
result is cut back to the record. :func:`analytic_signal` calls
``scipy.signal.hilbert`` on the filtered record zero-padded by a quarter of its length, so
the FFT's circular wrap cannot bend the envelope at the record ends.

Signs (:func:`signed_component`)
--------------------------------
``|z(t)|`` (instantaneous amplitude) is ``|phi_n|``. The sign comes from the phase: across a
node the envelope has a minimum and the phase jumps by pi. Both are captured at once by
demodulating with the fitted carrier phase ``theta(t)`` (``identification.fit_carrier``):
``Re(z(t) exp(-i theta(t)))`` is the signed component ``s(t)``; it passes smoothly through
zero at nodes. It also drops the quadrature part that the paper's factor ``R_m`` (Eq. 37)
adds to ``|z|`` near nodes.

Ends (:func:`mirror_extension`)
-------------------------------
The band-pass of a component switched on at entry (and off at exit) rounds the shape off
near the supports over about ``1 / B``. With ``end_mirror`` (default) the estimator makes
a second pass: it adds to the record, outside the bridge part, the odd mirror image of the
first pass's signed component (carried by the fitted carrier), so that the component
passes smoothly through zero at each support as the mode shape of a supported deck does,
and filters again. Measured on the paper's case this lifts the end nodes from errors of
~0.05-0.1 to ~0.01 and the paper-MAC from ~0.9990-0.9995 to >= 0.9999.

Normalisation (:func:`normalise_shape`)
---------------------------------------
``max |value| = 1``; sign fixed so that the first grid value with ``|value| >= 0.5`` is
positive ("first lobe positive", as ``sin(n pi x / L)``). The same function normalises the
reference shapes, so estimate and reference share the convention.
"""
import functools
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft
from scipy import ndimage
from scipy import signal

from .errors import ConfigError

__all__ = ['PassBand', 'analytic_signal', 'band_component', 'extend_record', 'margin_taper',
           'mirror_extension',
           'normalise_shape', 'pass_band', 'sample_at_chainage', 'signed_component',
           'tracked_phase']

SHIFT_FACTOR = 1.0
ENVELOPE_FACTOR = 6.0
NEIGHBOUR_FRACTION = 0.5


class PassBand(NamedTuple):
    """Pass band of one mode."""

    lo_hz: float
    hi_hz: float
    half_width_hz: float
    wanted_half_width_hz: float     # before clipping
    limited_by: str                 # '' or what clipped it (e.g. 'peak at 2.07 Hz')

    @property
    def centre_hz(self) -> float:
        """Centre of the band, Hz."""
        return 0.5 * (self.lo_hz + self.hi_hz)


def pass_band(f_hz: float, mode: int, speed_m_s: float, length_m: float, *,
              neighbours_hz: Sequence[float] = (), fs_hz: float,
              shift_factor: float = SHIFT_FACTOR, envelope_factor: float = ENVELOPE_FACTOR,
              neighbour_fraction: float = NEIGHBOUR_FRACTION) -> 'PassBand':
    """
    Pass band around ``f_hz`` for mode number ``mode`` (rule in the module notes).

    Parameters
    ----------
    f_hz : float
        Carrier (bridge frequency) estimate, Hz.
    mode : int
        Mode number ``n`` (number of half-waves over the crossing), >= 1.
    speed_m_s, length_m : float
        Crossing speed and bridge length.
    neighbours_hz : sequence of float
        Other peaks (vehicle frequency, other modes) the band must stay clear of.
    fs_hz : float
        Sample rate (the band must stay below Nyquist).
    shift_factor, envelope_factor, neighbour_fraction : float
        ``c``, ``d`` and the neighbour clip fraction.

    Returns
    -------
    PassBand

    """
    if not (f_hz > 0 and speed_m_s > 0 and length_m > 0 and mode >= 1 and fs_hz > 0):
        msg = (f'pass_band needs f_hz={f_hz} > 0, speed_m_s={speed_m_s} > 0, '
               f'length_m={length_m} > 0, mode={mode} >= 1, fs_hz={fs_hz} > 0')
        raise ConfigError(msg)
    rate = speed_m_s / length_m
    wanted = shift_factor * mode * rate / 2.0 + envelope_factor * rate
    half = wanted
    limited = ''
    for g in neighbours_hz:
        if g is None or not np.isfinite(g) or abs(g - f_hz) < 1e-12:
            continue
        lim = neighbour_fraction * abs(g - f_hz)
        if lim < half:
            half, limited = lim, f'peak at {g:.4g} Hz'
    nyq = 0.5 * fs_hz
    if f_hz + half >= 0.98 * nyq:
        half, limited = 0.98 * nyq - f_hz, 'Nyquist'
    if f_hz - half <= 0.02 * f_hz:
        half, limited = 0.98 * f_hz, '0 Hz'
    if half <= 0:
        msg = f'no pass band fits around {f_hz:.4g} Hz (fs_hz={fs_hz:g})'
        raise ConfigError(msg)
    return PassBand(f_hz - half, f_hz + half, half, wanted, limited)


@functools.lru_cache(maxsize=64)
def _bandpass_sos(order, lo_hz, hi_hz, fs_hz):
    return signal.butter(order, [lo_hz, hi_hz], btype='bandpass', fs=fs_hz, output='sos')


def band_component(x: ArrayLike, fs_hz: float, band: 'PassBand', *, order: int = 4,
                   settle_cycles: float = 2.5,
                   margins: Tuple = (None, None)) -> Tuple[np.ndarray, int, int]:
    """
    Zero-phase Butterworth band-pass of the long record ``x``.

    Parameters
    ----------
    x : ndarray
        Record (bridge part + margins), mean removed.
    fs_hz : float
        Sample rate, Hz.
    band : PassBand
        Pass band.
    order : int
        Butterworth order (of the low-pass prototype; the band-pass has twice as many poles;
        run forward and backward).
    settle_cycles : float
        Settling time of the filter in units of ``1 / half_width``.
    margins : (int or None, int or None)
        Samples before entry / after exit in ``x``; where fewer than the settling time, the
        record is extended with zeros for filtering.

    Returns
    -------
    (ndarray, int, int)
        Filtered record (same length as ``x``) and the zeros added before / after.

    """
    sos = _bandpass_sos(int(order), float(band.lo_hz), float(band.hi_hz), float(fs_hz)).copy()
    settle = int(np.ceil(settle_cycles / band.half_width_hz * fs_hz))
    before = margins[0] if margins[0] is not None else 0
    after = margins[1] if margins[1] is not None else 0
    pad0 = max(0, settle - before)
    pad1 = max(0, settle - after)
    if pad0 or pad1:
        xp = np.concatenate([np.zeros(pad0), x, np.zeros(pad1)])
    else:
        xp = x
    y = signal.sosfiltfilt(sos, xp)
    return y[pad0:pad0 + x.size], pad0, pad1


def analytic_signal(y: ArrayLike, *, pad_fraction: float = 0.25) -> np.ndarray:
    """
    Analytic signal ``y + i H(y)`` via ``scipy.signal.hilbert``.

    The record is zero-padded by ``pad_fraction`` of its length (to a fast FFT length) so
    the circular wrap of the FFT cannot couple its two ends; the estimator's records end in
    settled margins or zeros, where the filtered signal is already small.

    Parameters
    ----------
    y : array_like
        Real record.
    pad_fraction : float
        Zero padding as a fraction of the length.

    Returns
    -------
    ndarray (complex)
        Analytic signal, same length as ``y``.

    """
    n = y.size
    z = signal.hilbert(y, N=sp_fft.next_fast_len(int(n * (1.0 + pad_fraction)) + 1))
    return z[:n]


def signed_component(z: np.ndarray, theta_rad: ArrayLike) -> np.ndarray:
    """
    Signed component ``Re(z exp(-i theta))`` for the carrier phase ``theta`` (rad).

    Parameters
    ----------
    z : ndarray (complex)
        Analytic signal.
    theta_rad : array_like
        Carrier phase, rad.

    Returns
    -------
    ndarray
        The signed component.

    """
    return np.real(z * np.exp(-1j * np.asarray(theta_rad)))


def tracked_phase(z: np.ndarray, theta_rad: np.ndarray, fs_hz: float, half_width_hz: float,
                  i0: int, i1: int) -> np.ndarray:
    """
    Carrier phase ``theta`` corrected by the measured phase of the component on the bridge.

    The component is ``phi(x(t)) Q(t) exp(i theta(t))`` with a real shape ``phi``: the phase
    of the demodulated ``w = z exp(-i theta)`` is ``arg Q`` modulo pi. The carrier model
    (:func:`~modeshape_estimator.identification.fit_carrier`: the bridge's frequency and
    the test vehicle's own mass loading) makes ``arg Q`` constant; other vehicles on the
    deck load it too (they raise or lower the frequency while they cross) and each one
    entering or leaving adds free vibration of its own phase, so ``arg Q`` drifts and
    jumps. The correction ``delta(t) = arg(<w^2>) / 2`` follows it: ``w^2`` has no sign
    flips at the nodes (``phi^2 >= 0``), and ``<.>`` is a triangular average over
    ``1 / B`` (a running mean over ``1 / (2 B)``, twice; ``B`` the pass band's half-width:
    the band-limited ``w`` cannot change much faster), which weights each sample by
    ``|w|^2`` so that the noisy samples near a node take the phase of their neighbours.
    ``delta`` is unwrapped along the bridge part ``[i0, i1)`` and held at its end values
    outside it (where the component is zero, the carrier runs on). With a constant
    ``arg Q`` (one vehicle on the deck) ``delta`` is the constant fit residual and
    ``Re(z exp(-i (theta + delta)))`` the same shape.

    Returns ``theta + delta`` (rad), same length as ``z``.

    Parameters
    ----------
    z : ndarray (complex)
        Analytic signal of the component over the record.
    theta_rad : ndarray
        Carrier phase of the model, rad.
    fs_hz, half_width_hz : float
        Sample rate and pass-band half-width, Hz.
    i0, i1 : int
        The bridge part of the record.

    Returns
    -------
    ndarray
        ``theta + delta``, rad.

    """
    theta = np.asarray(theta_rad, dtype=np.float64)
    w = np.asarray(z) * np.exp(-1j * theta)
    i0, i1 = max(0, int(i0)), min(w.size, int(i1))
    if i1 - i0 < 2:
        return theta.copy()
    w2 = w[i0:i1] ** 2
    size = int(round(0.5 / float(half_width_hz) * float(fs_hz)))
    if size >= 2:
        re, im = w2.real, w2.imag
        for _ in range(2):
            re = ndimage.uniform_filter1d(re, size, mode='nearest')
            im = ndimage.uniform_filter1d(im, size, mode='nearest')
        w2 = re + 1j * im
    delta = 0.5 * np.unwrap(np.angle(w2))
    full = np.empty(w.size)
    full[:i0] = delta[0]
    full[i0:i1] = delta
    full[i1:] = delta[-1]
    return theta + full


def _tone_continuation(seg, fs_hz, tone_hz, n_ext):
    """
    Least-squares tone [cos, sin, 1] of ``seg`` continued for ``n_ext`` samples after it.

    The mismatch at the junction (``seg``'s last value minus the fit's) decays over a
    quarter period so the continuation starts at the recorded value.
    """
    m = seg.size
    t = np.arange(m) / fs_hz
    a = np.column_stack([np.cos(2 * np.pi * tone_hz * t), np.sin(2 * np.pi * tone_hz * t),
                         np.ones(m)])
    coef, *_ = np.linalg.lstsq(a, seg, rcond=None)
    te = (m + np.arange(n_ext)) / fs_hz
    fit_end = a[-1] @ coef
    ext = (coef[0] * np.cos(2 * np.pi * tone_hz * te) + coef[1] * np.sin(2 * np.pi * tone_hz * te)
           + coef[2])
    tau = 0.25 / tone_hz * fs_hz
    return ext + (seg[-1] - fit_end) * np.exp(-(np.arange(n_ext) + 1) / tau)


def extend_record(x: ArrayLike, before: int, after: int, *, fs_hz: Optional[float] = None,
                  tone_hz: Optional[float] = None) -> np.ndarray:
    """
    Extend ``x`` by ``before`` / ``after`` samples that fade out smoothly.

    The record of a passage starts and ends in the middle of the vehicle's response; cut
    off and padded with zeros, its ends would be steps that the band-pass turns into
    transients in every band. The extension continues the vehicle's response: with
    ``tone_hz`` (the vehicle frequency) a least-squares sinusoid fitted to the last up to
    four periods of the record is continued; otherwise the record is reflected (odd, about
    its end sample: continuous in value and slope). A half-cosine fades the continuation
    from 1 at the record to 0 at the outer end; the fade is as long as the extension, so
    its spectral spreading (~1 / length) stays narrow, and the recorded samples are
    untouched. (A reflection repeated over a margin much shorter than the extension would
    be periodic in the margin's length and put lines near the vehicle frequency: hence
    the tone.) The bridge component is zero outside the bridge, so only the vehicle's
    response is continued.

    Parameters
    ----------
    x : array_like
        The record.
    before, after : int
        Samples added before its start and after its end.
    fs_hz, tone_hz : float, optional
        Sample rate and vehicle frequency, Hz (both needed to continue the tone).

    Returns
    -------
    ndarray
        ``before + len(x) + after`` samples.

    """
    x = np.asarray(x, dtype=np.float64)
    if before <= 0 and after <= 0:
        return x.copy()
    xe = np.pad(x, (before, after), mode='reflect', reflect_type='odd')
    if tone_hz and fs_hz and x.size >= 8:
        m = int(min(x.size, max(8, 4.0 / tone_hz * fs_hz)))
        if after > 0:
            xe[before + x.size:] = _tone_continuation(x[-m:], fs_hz, tone_hz, after)
        if before > 0:
            xe[:before] = _tone_continuation(x[:m][::-1], fs_hz, tone_hz, before)[::-1]
    if before > 0:
        xe[:before] *= 0.5 * (1.0 - np.cos(np.pi * (np.arange(before) + 0.5) / before))
    if after > 0:
        xe[before + x.size:] *= 0.5 * (1.0 + np.cos(np.pi * (np.arange(after) + 0.5) / after))
    return xe


def margin_taper(n: int, i0: int, i1: int) -> np.ndarray:
    """
    Window that is 1 on the bridge part ``[i0, i1)`` and falls to 0 across each margin.

    A half-cosine from the record end to the support. The record of a passage starts and
    ends in the middle of the vehicle's response; cut off there and extended with zeros,
    its ends would be steps that the band-pass turns into transients in every band. The
    bridge component is zero in the margins, so tapering them changes nothing of it.

    Parameters
    ----------
    n : int
        Record length.
    i0, i1 : int
        The bridge part.

    Returns
    -------
    ndarray
        The window, ``n`` samples.

    """
    w = np.ones(n)
    if i0 > 0:
        w[:i0] = 0.5 * (1.0 - np.cos(np.pi * (np.arange(i0) + 0.5) / i0))
    m = n - i1
    if m > 0:
        w[i1:] = 0.5 * (1.0 + np.cos(np.pi * (np.arange(m) + 0.5) / m))
    return w


def mirror_extension(signed: np.ndarray, theta_rad: np.ndarray, entry_pos: float,
                     exit_pos: float, reach: int) -> np.ndarray:
    """
    Odd mirror of the component about entry and exit, outside the bridge part.

    Returns an array (record length) that is zero on the bridge and, within ``reach``
    samples before entry / after exit, ``-s(2 t_e - t) cos(theta(t))`` (``t_e`` the
    fractional entry / exit position in samples, ``s`` the signed component, ``theta`` the
    carrier phase, which runs on linearly outside the bridge). Its outer half is tapered to
    zero (half cosine), far from the supports, so the extension adds no edge of its own.

    Added to the record before band-pass filtering, it makes the bridge component an odd,
    smooth function through each support instead of one switched on with a kink: the
    band-pass then no longer rounds the shape off near the supports. Valid where the shape
    passes through zero at chainage 0 and L (supported ends; exact to all orders for a
    pinned end of a uniform beam, whose even derivatives vanish there).

    Parameters
    ----------
    signed : ndarray
        Signed component over the record.
    theta_rad : ndarray
        Carrier phase, rad.
    entry_pos, exit_pos : float
        Fractional sample positions of entry and exit.
    reach : int
        Samples mirrored on each side.

    Returns
    -------
    ndarray
        The extension (record length).

    """
    s = np.asarray(signed, dtype=np.float64)
    n = s.size
    out = np.zeros(n)
    reach = int(reach)
    if reach < 2:
        return out
    idx = np.arange(n, dtype=np.float64)

    def taper(u):
        return np.where(u < 0.5, 1.0, 0.5 * (1.0 + np.cos(np.pi * (2.0 * u - 1.0))))

    jb = np.arange(max(0, int(np.floor(entry_pos)) - reach), int(np.ceil(entry_pos)))
    jb = jb[jb < entry_pos]
    out[jb] = -np.interp(2.0 * entry_pos - jb, idx, s) * taper((entry_pos - jb) / reach)
    ja = np.arange(int(np.floor(exit_pos)) + 1, min(n, int(np.floor(exit_pos)) + reach))
    ja = ja[ja > exit_pos]
    out[ja] = -np.interp(2.0 * exit_pos - ja, idx, s) * taper((ja - exit_pos) / reach)
    return out * np.cos(np.asarray(theta_rad))


def sample_at_chainage(values: np.ndarray, chainage_m: ArrayLike, positions_m: ArrayLike,
                       i0: int, i1: int) -> Tuple[np.ndarray, np.ndarray]:
    """
    Sample ``values`` (per record sample) where the chainage equals ``positions_m``.

    Uses the measured chainage of samples ``i0:i1`` (the bridge part), made monotonic
    (position noise), and interpolates linearly in sample index - never ``x = v t``.
    Positions outside the covered chainage get the nearest end value. A crossing in
    either direction is sampled in bridge chainage (a falling chainage is read mirrored).

    Parameters
    ----------
    values : ndarray
        One value per record sample.
    chainage_m : ndarray
        Measured chainage of each record sample, m (rising or falling over ``i0:i1``).
    positions_m : array_like
        Chainages to sample at, m.
    i0, i1 : int
        The bridge part of the record.

    Returns
    -------
    (ndarray, ndarray)
        The values at ``positions_m`` and the (fractional) sample index of each.

    """
    chainage_m = np.asarray(chainage_m, dtype=np.float64)
    if i1 - i0 >= 2 and chainage_m[i1 - 1] < chainage_m[i0]:     # a crossing in reverse
        return sample_at_chainage(values, -chainage_m, -np.asarray(positions_m, np.float64),
                                  i0, i1)
    x = np.maximum.accumulate(np.asarray(chainage_m[i0:i1], dtype=np.float64))
    idx = np.arange(i0, i1, dtype=np.float64)
    # strictly increasing abscissa for inversion: tiny ramp on flat stretches
    x = x + np.arange(x.size) * 1e-12 * max(1.0, float(np.ptp(x)) if x.size else 1.0)
    # include the sample just before entry / after exit so that 0 and L are bracketed
    if i0 > 0 and np.isfinite(chainage_m[i0 - 1]) and chainage_m[i0 - 1] < x[0]:
        x = np.concatenate([[chainage_m[i0 - 1]], x])
        idx = np.concatenate([[i0 - 1.0], idx])
    if i1 < len(chainage_m) and np.isfinite(chainage_m[i1]) and chainage_m[i1] > x[-1]:
        x = np.concatenate([x, [chainage_m[i1]]])
        idx = np.concatenate([idx, [float(i1)]])
    at = np.interp(np.asarray(positions_m, dtype=np.float64), x, idx)
    return np.interp(at, np.arange(len(values), dtype=np.float64), values), at


def normalise_shape(shape: ArrayLike, *, lobe_level: float = 0.5) -> Tuple[np.ndarray, float]:
    """
    Scale to ``max |value| = 1``, first value with ``|value| >= lobe_level`` positive.

    Returns (normalised copy, scale) with ``normalised = shape / scale``; a zero shape is
    returned unchanged with scale 0.

    Parameters
    ----------
    shape : array_like
        Shape values.
    lobe_level : float
        Level (of the peak) of the first value whose sign is made positive.

    Returns
    -------
    (ndarray, float)
        Normalised copy and scale.

    """
    s = np.asarray(shape, dtype=np.float64)
    peak = float(np.max(np.abs(s))) if s.size else 0.0
    if not peak > 0:
        return s.copy(), 0.0
    u = s / peak
    first = int(np.flatnonzero(np.abs(u) >= lobe_level)[0])
    sign = 1.0 if u[first] > 0 else -1.0
    return sign * u, sign * peak
