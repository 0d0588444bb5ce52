"""
Carrier refinement of one mode component: frequency, its drift with the shape, phase.

The spectrum peak of an even mode is one of its two shifted lines, off by ``n v / (2 L)``
(1.7 % for mode 2 at 8 m/s on a 30 m bridge), and the test vehicle itself raises the
frequency of a mode while it sits where the mode's shape is large (1.3 % for mode 1 of
the paper's case at mid-span). :func:`fit_carrier` handles both: the band-passed component
is ``s(t) cos(theta(t))`` with a signed, slowly varying ``s`` (the mode shape under the
moving sensor), so the square of its analytic signal, ``s^2 exp(2 i theta)``, has no sign
flips; the model ``theta' / 2 pi = f0 + f2 s^2 / max(s^2)`` is fitted by maximising the
coherent sum of ``z^2 exp(-2 i theta)``. It gives the mean frequency during the crossing
(``loaded_frequency_hz``, reported as the mode's frequency), its extrapolation to the
vehicle at a node (``f0``, reported as ``unloaded_frequency_hz``; less robust on short
passages) and the phase track used to recover the signs.
"""
from typing import NamedTuple, Optional

import numpy as np
from scipy import fft as sp_fft
from scipy import optimize

__all__ = ['CarrierFit', 'fit_carrier', 'weight_integral']


class CarrierFit(NamedTuple):
    """Carrier of one mode component over the bridge part (see :func:`fit_carrier`)."""

    frequency_hz: float        # f0: the bridge alone (shape under the sensor -> 0)
    shift_hz: float            # f2: frequency rise where the shape is at its maximum
    loaded_frequency_hz: float  # f0 + f2 * mean(s^2): mean frequency during the crossing
    phase_rad: float           # phi at the first bridge sample (modulo pi)
    found: bool                # False: no line inside the search range (coarse kept)

    def phase_track(self, weight_integral_s: np.ndarray, fs_hz: float, i0: int) -> np.ndarray:
        """
        Carrier phase (rad) at every record sample.

        ``weight_integral_s`` is ``G`` (s) at every record sample (see :func:`fit_carrier`);
        sample ``i0`` is t = 0.
        """
        t = (np.arange(weight_integral_s.size) - i0) / fs_hz
        return (2.0 * np.pi * (self.frequency_hz * t + self.shift_hz * weight_integral_s)
                + self.phase_rad)


def weight_integral(z: np.ndarray, fs_hz: float, i0: int, i1: int) -> np.ndarray:
    """
    ``G(t) = int_0^t s^2 / max(s^2) dt`` (s) over the record, ``s = |z|`` on the bridge.

    Constant before entry (0) and after exit; the carrier model's frequency rises by
    ``shift_hz`` times ``s^2 / max(s^2)``.

    Parameters
    ----------
    z : ndarray (complex)
        Analytic signal of the component over the record.
    fs_hz : float
        Sample rate, Hz.
    i0, i1 : int
        The bridge part of the record.

    Returns
    -------
    ndarray
        ``G`` at every record sample, s.

    """
    w = np.abs(z[i0:i1]) ** 2
    peak = float(np.max(w)) if w.size else 0.0
    w = w / peak if peak > 0 else np.zeros_like(w)
    g = np.zeros(z.size)
    g[i0:i1] = np.cumsum(w) / fs_hz
    g[i1:] = g[i1 - 1] if i1 > i0 else 0.0
    return g


def _coherent(yd, gd, shifts, pad, fs_d, search_hz):
    """|sum y exp(-2 i 2 pi (df t + f2 G))| over df (FFT bins) and the f2 rows."""
    rows = yd[None, :] * np.exp(-4j * np.pi * shifts[:, None] * gd[None, :])
    mag = np.abs(sp_fft.fft(rows, pad, axis=1))
    freq = sp_fft.fftfreq(pad, 1.0 / fs_d) / 2.0       # offset of f0 from f_hz (Hz)
    allowed = np.abs(freq) <= search_hz
    mag[:, ~allowed] = 0.0
    return mag, freq, allowed


def fit_carrier(z: np.ndarray, fs_hz: float, f_hz: float, search_hz: float, i0: int, i1: int,
                *, max_shift: float = 0.05, weights: Optional[np.ndarray] = None,
                polish: bool = True) -> 'CarrierFit':
    """
    Fit the carrier of a band-passed component: frequency, its drift with the shape, phase.

    Model: the component is ``s(t) cos(theta(t))`` with a signed, slowly varying ``s`` and
    ``theta' / 2 pi = f0 + f2 s^2 / max(s^2)``. The drift term is the test vehicle's own
    effect: a sprung mass at a point where the mode's shape is ``phi`` shifts the coupled
    frequency by an amount proportional to ``phi^2`` (first-order perturbation of the
    mode; upward when the vehicle's frequency is below the bridge's). ``f0`` is therefore
    the frequency of the bridge alone.

    The square of the analytic signal, ``s^2 exp(2 i theta)``, loses the signs of ``s``;
    ``(f0, f2)`` maximise the coherent sum ``|sum z^2 exp(-2 i theta)|`` (a zoom FFT in
    ``f0`` for each ``f2`` on a grid over ``+/- max_shift f``, on the baseband ``z^2``
    decimated to ~10 samples per pass-band width), refined by parabolic interpolation in
    both directions; the phase of the sum gives ``phi`` (modulo pi).

    Parameters
    ----------
    z : ndarray (complex)
        Analytic signal of the component over the whole record.
    fs_hz : float
        Sample rate, Hz.
    f_hz : float
        Coarse carrier (spectrum peak), Hz.
    search_hz : float
        Half-width of the pass band (search range for ``f0``), Hz.
    i0, i1 : int
        Bridge part of the record.
    max_shift : float
        Largest drift searched, as a fraction of ``f_hz``.
    weights : ndarray, optional
        ``G`` of :func:`weight_integral` (computed if None).
    polish : bool
        Refine the grid maximum with Nelder-Mead on the exact sum (else parabolic
        interpolation on the grid only, biased by up to a few per cent of a cell).

    Returns
    -------
    CarrierFit

    """
    if weights is None:
        weights = weight_integral(z, fs_hz, i0, i1)
    n = i1 - i0
    zb = np.asarray(z[i0:i1])
    t = np.arange(n) / fs_hz
    y = zb ** 2 * np.exp(-4j * np.pi * f_hz * t)
    step = max(1, int(fs_hz / (10.0 * 2.0 * search_hz)))
    dec = _Decimated(y[::step], weights[i0:i1][::step], t[::step], n / fs_hz)
    grid = _grid_search(dec, fs_hz / step, f_hz=f_hz, search_hz=search_hz,
                        max_shift=max_shift)
    if grid is None:
        line = np.sum(y)
        return CarrierFit(float(f_hz), 0.0, float(f_hz), 0.5 * float(np.angle(line)), False)
    f_off, shift = _refine(grid, dec, f_hz=f_hz, max_shift=max_shift, polish=polish)
    if abs(f_off) > search_hz or abs(shift) > max(max_shift * f_hz, 0.0) * 1.05:
        f_off, shift = float(grid.freq[grid.k]), float(grid.shifts[grid.i])
    f0 = f_hz + f_off
    theta = 2.0 * np.pi * (f_off * t + shift * weights[i0:i1])
    line = np.sum(y * np.exp(-2j * theta))
    phi = 0.5 * float(np.angle(line))
    mean_w = dec.g_max / dec.duration if dec.duration > 0 else 0.0
    return CarrierFit(float(f0), float(shift), float(f0 + shift * mean_w), phi, True)


class _Decimated(NamedTuple):
    """Baseband ``z^2`` of the bridge part, decimated, with its weights and times."""

    yd: np.ndarray
    gd: np.ndarray
    td: np.ndarray
    duration: float

    @property
    def g_max(self) -> float:
        return float(self.gd[-1]) if self.gd.size else 0.0


class _Grid(NamedTuple):
    """The coherent sum on the fine (shift, frequency) grid and its maximum (i, k)."""

    mag: np.ndarray
    freq: np.ndarray
    shifts: np.ndarray
    i: int
    k: int
    pad: int


def _grid_search(dec, fs_d, *, f_hz, search_hz, max_shift):
    """Coarse then fine grid maximum of the coherent sum; None if it is on the band edge."""
    g_max = dec.g_max
    # f2 grid: 1/8 cycle of phase change over the crossing between fine grid points;
    # a coarse pass (4x the step, 4x zero padding) then a fine one around its best.
    if g_max > 0 and max_shift > 0:
        d2 = 0.125 / (2.0 * g_max)
        m2 = int(min(32, np.ceil(max_shift * f_hz / (4 * d2))))
        coarse = np.arange(-m2, m2 + 1) * (max_shift * f_hz / max(m2, 1))
    else:
        d2 = 0.0
        coarse = np.zeros(1)
    base = max(dec.yd.size, int(np.ceil(2 * 2 * search_hz * dec.duration)))
    mag, freq, allowed = _coherent(dec.yd, dec.gd, coarse, sp_fft.next_fast_len(4 * base),
                                   fs_d, search_hz)
    i, k = np.unravel_index(int(np.argmax(mag)), mag.shape)
    if d2 > 0:
        fine = coarse[i] + np.arange(-4, 5) * (coarse[1] - coarse[0]) / 8.0
    else:
        fine = coarse
    pad = sp_fft.next_fast_len(8 * base)
    mag, freq, allowed = _coherent(dec.yd, dec.gd, fine, pad, fs_d, search_hz)
    i, k = np.unravel_index(int(np.argmax(mag)), mag.shape)
    if not (allowed[(k - 1) % pad] and allowed[(k + 1) % pad]):
        return None
    return _Grid(mag, freq, fine, int(i), int(k), pad)


def _vertex(a, b, c):
    """Offset (cells, within +/- 0.5) of the vertex of a parabola through three points."""
    den = a - 2.0 * b + c
    return 0.0 if den >= 0 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def _refine(grid, dec, *, f_hz, max_shift, polish):
    """Return (f_off, shift) refined from the grid maximum (Nelder-Mead or parabolas)."""
    mag, freq, fine, i, k, pad = grid
    yd, gd, td, duration = dec
    g_max = dec.g_max
    # polish the grid maximum: Nelder-Mead on the exact coherent sum (decimated samples),
    # variables scaled to about one resolution cell (1 / T in f0, 1 / G_max in f2)
    u_f = 1.0 / duration
    u_s = 1.0 / g_max if g_max > 0 and max_shift > 0 else 0.0

    def neg(p):
        ph = 4j * np.pi * (p[0] * u_f * td + p[1] * u_s * gd)
        return -abs(np.sum(yd * np.exp(-ph)))

    x0 = np.array([freq[k] / u_f, fine[i] / u_s if u_s else 0.0])
    if not polish:
        lm = np.log(np.maximum(mag, 1e-300))
        f_off = freq[k] + _vertex(lm[i, (k - 1) % pad], lm[i, k], lm[i, (k + 1) % pad]) * (
            freq[1] - freq[0])
        shift = fine[i]
        if 0 < i < fine.size - 1:
            shift += _vertex(lm[i - 1, k], lm[i, k], lm[i + 1, k]) * (fine[1] - fine[0])
        return f_off, shift
    if u_s:
        res = optimize.minimize(neg, x0, method='Nelder-Mead',
                                options={'xatol': 5e-3, 'fatol': 1e-12, 'maxiter': 120,
                                         'initial_simplex': x0 + np.array([[0, 0], [0.05, 0],
                                                                           [0, 0.05]])})
        return float(res.x[0] * u_f), float(res.x[1] * u_s)
    res = optimize.minimize_scalar(lambda q: neg([q, 0.0]), method='bounded',
                                   bounds=(x0[0] - 0.25, x0[0] + 0.25),
                                   options={'xatol': 1e-4})
    return float(res.x * u_f), 0.0
