"""
The force model's optimiser: one bridge mode driven by the measured wheel forces.

The mode is a modal oscillator ``q'' + 2 zeta w q' + w^2 q = -sum_j phi(x_j) m (g + a_j)``
driven by the wheel forces at the wheels' measured chainages, weighted by the unknown
shape itself, and observed as ``d^2/dt^2 [phi(x_0) q]`` (pair: minus mass 1 at the same
chainage). ``phi`` (a cubic B-spline, zero at both ends), ``w`` and ``zeta`` are fitted
in the band's FFT bins: damping probes and a frequency scan scored by the scaled model,
the scan's ``FM_SCAN_FULL`` best points by one alternating step, then Levenberg-Marquardt
on shape, frequency and damping together, on a record decimated to ``FM_PAIR_SAMPLES`` /
``FM_SINGLE_SAMPLES`` samples per period of the band edge. :func:`force_model_shape` is
the entry point; :mod:`.force_model` decides per mode whether its answer is kept.
"""
from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft, signal, sparse

from .inputs import as_vehicle
from .regression import _basis, _basis_sparse, _decimate, _knots

__all__ = ['ForceModelFit', 'force_model_shape']

FM_BAND_FRACTION = 0.1
STEADY_RATIO = 1.5
#: The force-model fit is skipped (regression kept) when the modal amplitude that the
#: measured wheel forces give the first starting shape is steadier than this (predicted
#: max / min over the central 80 % of the crossing, before any fit). Measured on 10 ISO
#: class A roads (two masses, 2 m/s): mode 3 (not pumped) predicts 1.7-2.4 and always ends
#: below ``STEADY_RATIO`` after the fit; modes 1-2 (pumped) predict >= 6.
STEADY_PREDICT = 3.0
SCAN_STARTS = 1
#: Points of the frequency scan scored by an alternating step (the best of the cheap score)
FM_SCAN_FULL = 3
FM_GUESSES = ('sine', 'regression')   # starting shapes of the force model, best kept
GOOD_FIT = 0.1                        # misfit below which no further start is tried
FIT_LIMIT = 0.3
#: Misfit of the frequency scan's best point (one alternating step) above which the fit is
#: not refined: measured on 10 ISO class A roads, the two-mass residual scans at <= 0.07,
#: one sensor's contact signal at >= 0.66 and ends above FIT_LIMIT after refinement
FM_HOPELESS = 2.0 * FIT_LIMIT
SCAN_FRACTION = 0.02
FM_MAX_DECIMATION = 32
FM_SCAN_STEP = 0.4          # frequency scan step, units of 1 / T
FM_FREQ_TOL = 0.01          # frequency line-search tolerance, units of 1 / T
FM_LM_STEPS = 6             # Levenberg-Marquardt steps per round (force_model_shape iterations)
FM_LM_GAIN = 1e-4           # ... ending when a step gains less than this of the misfit
FM_FREQ_REACH = 1.0         # frequency kept within this many 1 / T of the scan's best
FM_ZETA_STEP = 1e-4         # damping step of the forward difference
FM_MAX_ZETA = 0.1
FM_ZETA_PROBES = (0.0, 0.005, 0.01, 0.02, 0.04)
FM_PAIR_SAMPLES = 8.0
FM_SINGLE_SAMPLES = 6.0
FM_ITERATIONS = 2           # force_model_shape's default ``iterations``
FM_SEARCH = 3.0             # ... and ``search``
FM_GRAVITY = 9.81           # ... and ``gravity_m_s2``


class ForceModelFit(NamedTuple):
    """Result of :func:`force_model_shape` for one mode (shape zero at both ends)."""

    frequency_hz: float     # bare-bridge frequency of the modal oscillator
    damping_ratio: float
    coef: np.ndarray        # real B-spline coefficients of the shape
    knots: np.ndarray
    residual: float         # relative misfit in the band (0 = perfect)
    amplitude_ratio: float  # max / min of the modal amplitude over the central 80 %

    def shape_at(self, x_m: ArrayLike) -> np.ndarray:
        """Shape (unnormalised) at chainages ``x_m``."""
        return _basis(x_m, self.knots) @ self.coef


def _oscillator(force, fs_hz, f_hz, zeta):
    """
    Displacement of ``q'' + 2 zeta w q' + w^2 q = force`` from rest, along axis 0.

    Bilinear (Tustin) discretisation prewarped at ``w``: the resonance sits exactly at
    ``f_hz`` at any sample rate; closed-form coefficients (no matrix exponential per call).
    """
    w = 2.0 * np.pi * f_hz
    k = w / math.tan(w / (2.0 * fs_hz))
    a0 = k * k + 2.0 * zeta * w * k + w * w
    b = np.array([1.0, 2.0, 1.0]) / a0
    a = np.array([1.0, 2.0 * (w * w - k * k) / a0, (k * k - 2.0 * zeta * w * k + w * w) / a0])
    return signal.lfilter(b, a, force, axis=0)


class _FMData(NamedTuple):
    fs: float
    x: np.ndarray           # (n, a) chainages on the decimated clock
    force: np.ndarray       # (n, a) downward wheel forces m (g + a)
    bins: np.ndarray        # FFT bins of the band
    w2: np.ndarray          # -(2 pi f_bin)^2
    y: np.ndarray           # band bins of the data
    ops: object             # None or sparse (n, 2n) [D2, -S D2] (pair: observation)
    nfft: int


def _shift_matrix(x, fs):
    """Sparse 4-point (cubic Lagrange) interpolation of mass 1's clock onto mass 0's chainage."""
    n = x.shape[0]
    idx = np.arange(n, dtype=np.float64)
    x1 = np.maximum.accumulate(x[:, 1]) + idx * 1e-12
    at = np.clip(np.interp(x[:, 0], x1, idx), 1.0, n - 3.0)
    i = np.floor(at).astype(int)
    u = at - i
    w = np.stack([-u * (u - 1) * (u - 2) / 6, (u + 1) * (u - 1) * (u - 2) / 2,
                  -(u + 1) * u * (u - 2) / 2, (u + 1) * u * (u - 1) / 6], 1)
    rows = np.repeat(np.arange(n), 4)
    cols = (i[:, None] + np.arange(-1, 3)[None, :]).ravel()
    return sparse.csr_matrix((w.ravel(), (rows, cols)), shape=(n, n))


def _inner_basis(x_m, knots):
    """B-splines of ``knots`` without the two that are non-zero at the ends (phi = 0 there)."""
    return _basis_sparse(x_m, knots)[:, 1:-1]


def _second_difference_matrix(n, fs):
    """Sparse ``D2``: central second differences (rows 1..n-2), zero first and last rows."""
    i = np.arange(1, n - 1)
    rows = np.repeat(i, 3)
    cols = (i[:, None] + np.arange(-1, 2)[None, :]).ravel()
    vals = np.tile(np.array([1.0, -2.0, 1.0]) * fs ** 2, i.size)
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _pair_operator(x, fs):
    """Sparse (n, 2n) ``[D2, -S D2]``: mass 0's second difference minus mass 1's, shifted."""
    n = x.shape[0]
    d2 = _second_difference_matrix(n, fs)
    return sparse.hstack([d2, -(_shift_matrix(x, fs) @ d2)], format='csr')


def _fm_observe(d, gains, h):
    """
    Band bins of ``d^2/dt^2 [gain_j(t) h(t)]`` (pair: mass 0 minus mass 1 shifted).

    ``gains`` holds the masses' gains stacked along axis 0, (a n, K) or (a n, 1), and ``h``
    is (n,) or (n, K); returns (n_bins, K). Single mass: the derivative is exact (``-w^2``
    on the FFT bins). Pair: central second differences on the decimated clock (their gain
    ``1 - (w dt)^2 / 12`` is the same for both masses and nearly constant over a band, so
    it only scales the shape) before reading mass 1 where it stood at mass 0's chainage:
    one sparse product with the prepared ``[D2, -S D2]`` (``d.ops``).
    """
    h2 = h if h.ndim == 2 else h[:, None]
    if d.ops is None:
        spec = sp_fft.rfft(gains * h2, d.nfft, axis=0)
        return spec[d.bins] * d.w2[:, None]
    p = gains * np.concatenate([h2, h2], axis=0)
    return sp_fft.rfft(d.ops @ p, d.nfft, axis=0)[d.bins]


class _FMBasis(NamedTuple):
    gain: np.ndarray  # (a n, K) dense inner B-splines of each mass (stacked), 0 off the bridge
    load: np.ndarray  # (n, K) modal load of each basis function: -sum_j B_k(x_j) f_j
    gain_sp: list   # the same, sparse (CSR, <= 4 per row): products with a shape vector
    #                 without BLAS (whose threads cost more than they save at this size)


def _fm_basis(d, knots):
    gain_sp = []
    for j in range(d.x.shape[1]):
        b = _inner_basis(d.x[:, j], knots)
        off = (d.x[:, j] < knots[0]) | (d.x[:, j] > knots[-1])
        b.data[np.repeat(off, np.diff(b.indptr))] = 0.0     # zero off the bridge
        gain_sp.append(b)
    gain = [g.toarray() for g in gain_sp]
    load = -sum(g * d.force[:, j:j + 1] for j, g in enumerate(gain))
    return _FMBasis(np.concatenate(gain, axis=0), load, gain_sp)


def _fm_gains(d, fb, a_coef):
    """Per mass, the shape ``phi(x_j(t))`` of coefficients ``a_coef``, and the modal load."""
    ga = [g @ a_coef for g in fb.gain_sp]
    return ga, -sum(d.force[:, j] * g for j, g in enumerate(ga))


def _fm_columns(d, fb, a_coef, f_hz, zeta, *, jacobian=False):
    """Band bins of the model's columns: P (gain basis x h(a)) and, optionally, Q."""
    ga, load = _fm_gains(d, fb, a_coef)
    h = _oscillator(load, d.fs, f_hz, zeta)
    p = _fm_observe(d, fb.gain, h)
    if not jacobian:
        return p, None
    hk = _oscillator(fb.load, d.fs, f_hz, zeta)
    q = _fm_observe(d, np.concatenate(ga)[:, None], hk)
    return p, q


def _fm_model(d, fb, a_coef, f_hz, zeta):
    """Return the band bins of the model itself, ``P(a) a``, as one column (stacked)."""
    ga, load = _fm_gains(d, fb, a_coef)
    h = _oscillator(load, d.fs, f_hz, zeta)
    m = _fm_observe(d, np.concatenate(ga)[:, None], h)[:, 0]
    return np.concatenate([m.real, m.imag])


def _stack(c):
    return np.vstack([c.real, c.imag])


def _fm_score(d, fb, a_coef, f_hz, zeta, yv):
    """Return the misfit of the model of shape ``a_coef`` at its best scale (no gain fit)."""
    m = _fm_model(d, fb, a_coef, f_hz, zeta)
    mm = float(m @ m)
    return float(np.linalg.norm(yv - (float(m @ yv) / mm) * m)) if mm > 0 else np.inf


def _fm_solve(d, fb, a_coef, f_hz, zeta):
    """Gain coefficients ``b`` best for force weights ``a`` (linear), and the misfit."""
    g, _ = _fm_columns(d, fb, a_coef, f_hz, zeta)
    a = _stack(g)
    y = np.concatenate([d.y.real, d.y.imag])
    gram = a.T @ a
    gram[np.diag_indices_from(gram)] += 1e-9 * np.trace(gram) / gram.shape[0] + 1e-300
    b = np.linalg.solve(gram, a.T @ y)
    mis = float(np.linalg.norm(a @ b - y) / max(np.linalg.norm(y), 1e-300))
    return b, mis


def _fm_refine(d, fb, a_coef, f_fit, z_fit, zeta, dur, iterations):
    """
    Refine one start of the force-model fit: shape, frequency and damping together.

    Levenberg-Marquardt on the misfit in the band (damping only if ``zeta`` is None): the
    shape's columns are exact (:func:`_fm_columns` with ``jacobian``), frequency and
    damping by forward differences; at most ``FM_LM_STEPS * iterations`` steps, ending
    when a step gains less than ``FM_LM_GAIN`` of the misfit. The damping stays in
    ``[0, FM_MAX_ZETA]`` and the frequency within ``FM_FREQ_REACH / T`` of the start.
    """
    fit_zeta = zeta is None
    y = np.concatenate([d.y.real, d.y.imag])
    ny = max(float(np.linalg.norm(y)), 1e-300)

    def state(a, f, z):
        pc, qc = _fm_columns(d, fb, a, f, z, jacobian=True)
        return _stack(pc), _stack(qc)

    pm, qm = state(a_coef, f_fit, z_fit)
    m = pm @ a_coef
    mm = float(m @ m)
    if mm > 0 and float(m @ y) > 0:
        # the model is quadratic in a; its columns P and Q are linear in a
        s = math.sqrt(float(m @ y) / mm)
        a_coef, pm, qm = a_coef * s, pm * s, qm * s
    r = y - pm @ a_coef
    mis = float(np.linalg.norm(r)) / ny
    f_lo, f_hi = f_fit - FM_FREQ_REACH / dur, f_fit + FM_FREQ_REACH / dur
    df, dz = FM_FREQ_TOL / dur, FM_ZETA_STEP
    lam, jac = 1e-3, None
    nk = a_coef.size
    for _ in range(FM_LM_STEPS * max(int(iterations), 1)):
        if jac is None:
            if pm is None:
                pm, qm = state(a_coef, f_fit, z_fit)
            model = y - r
            cols = [pm + qm]
            # trial points and the difference quotients need the model only (one column)
            cols.append(((_fm_model(d, fb, a_coef, f_fit + df, z_fit) - model) / df)[:, None])
            if fit_zeta:
                pz = _fm_model(d, fb, a_coef, f_fit, z_fit + dz)
                cols.append(((pz - model) / dz)[:, None])
            jac = np.hstack(cols)
            jtj = jac.T @ jac
            grad = jac.T @ r
            dg = np.diag(jtj).copy() + 1e-300
        step = np.linalg.solve(jtj + lam * np.diag(dg), grad)
        a2 = a_coef + step[:nk]
        f2 = float(np.clip(f_fit + step[nk], f_lo, f_hi))
        z2 = float(np.clip(z_fit + step[nk + 1], 0.0, FM_MAX_ZETA)) if fit_zeta else z_fit
        r2 = y - _fm_model(d, fb, a2, f2, z2)
        mis2 = float(np.linalg.norm(r2)) / ny
        if mis2 < mis:
            gain = (mis - mis2) / max(mis, 1e-300)
            a_coef, f_fit, z_fit, r, mis = a2, f2, z2, r2, mis2
            lam, jac, pm, qm = max(lam / 10.0, 1e-9), None, None, None
            if gain < FM_LM_GAIN:
                break
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return a_coef, f_fit, z_fit, mis


class _FMSetup(NamedTuple):
    d: _FMData
    fb: '_FMBasis'
    bg: np.ndarray          # inner basis on a fine chainage grid (normalisation)
    a_coef: np.ndarray      # starting shape's coefficients (max |shape| = 1)
    x: np.ndarray           # (n, a) chainages on the decimated clock
    knots: np.ndarray
    n: int
    length_m: float


def _fm_rate(fs_hz, band_hi_hz, residual):
    """Decimation factor of the force model: >= 10 (pair) or 6 samples per band-edge period."""
    per = FM_PAIR_SAMPLES if residual else FM_SINGLE_SAMPLES
    return int(max(1, min(FM_MAX_DECIMATION, fs_hz // (per * band_hi_hz))))


def _fm_setup(y, x_m, accel_m_s2, fs_hz, band_hz, length_m, vehicle, intervals,
              gravity_m_s2, residual, init_shape):
    """Prepare one force-model fit: the crossing, decimated, its band bins and the bases."""
    st = _fm_prepare(y, x_m, accel_m_s2, fs_hz, band_hz, length_m, vehicle, intervals,
                     gravity_m_s2, residual)
    return _fm_start(st, init_shape)


def _fm_start(st, init_shape):
    """Return the prepared fit ``st`` with a starting shape's coefficients (max 1)."""
    xg = np.linspace(0.0, st.length_m, st.bg.shape[0])
    s0 = init_shape(xg) if init_shape is not None else np.sin(np.pi * xg / st.length_m)
    a_coef = np.linalg.lstsq(st.bg, s0, rcond=None)[0]
    a_coef /= max(np.max(np.abs(st.bg @ a_coef)), 1e-300)
    return st._replace(a_coef=a_coef)


def _fm_prepare(y, x_m, accel_m_s2, fs_hz, band_hz, length_m, vehicle, intervals,
                gravity_m_s2, residual):
    """Prepare the start-independent part of :func:`_fm_setup` (``a_coef`` None)."""
    v = as_vehicle(vehicle)
    x = np.atleast_2d(np.asarray(x_m, dtype=np.float64).T).T
    acc = np.atleast_2d(np.asarray(accel_m_s2, dtype=np.float64).T).T
    yd = np.asarray(y, dtype=np.float64)
    # keep the crossing of all masses plus 1 s (the bridge is at rest before the first)
    vmax = max(float(np.max(np.abs(np.diff(x[:, 0])))) * fs_hz, 1e-6)
    keep = np.flatnonzero((x[:, 0] >= -vmax) & (x[:, -1] <= length_m + vmax))
    if keep.size > 16:
        sl = slice(int(keep[0]), int(keep[-1]) + 1)
        x, acc, yd = x[sl], acc[sl], yd[sl]
    q = _fm_rate(fs_hz, band_hz[1], residual)
    force = v.mass_kg * (gravity_m_s2 + acc)
    if q > 1:
        yd = _decimate(yd, q)
        force = _decimate(force, q)
        x = x[::q][:yd.size]
    fs = fs_hz / q
    n = yd.size
    nfft = sp_fft.next_fast_len(n, real=True)
    freq = np.fft.rfftfreq(nfft, 1.0 / fs)
    bins = np.flatnonzero((freq >= band_hz[0]) & (freq <= band_hz[1]))
    w2 = -(2.0 * np.pi * freq[bins]) ** 2
    ybins = np.fft.rfft(yd, nfft)[bins]
    ops = _pair_operator(x, fs) if residual else None
    d = _FMData(fs, x, force, bins, w2, ybins, ops, nfft)
    knots = _knots(length_m, intervals)
    fb = _fm_basis(d, knots)
    xg = np.linspace(0.0, length_m, 8 * intervals + 1)
    bg = _inner_basis(xg, knots).toarray()
    return _FMSetup(d, fb, bg, None, x, knots, n, float(length_m))


def _amplitude_ratio(st, a_coef, f_hz, zeta):
    """
    Max / min of the modal amplitude (band-limited) over the central 80 % of the crossing.

    The modal response ``h`` of the shape ``a_coef`` driven by the measured wheel forces;
    near 1 for a free vibration set off at entry, large where the road pumps the mode.
    """
    d = st.d
    h = _oscillator(_fm_gains(d, st.fb, a_coef)[1], d.fs, f_hz, zeta)
    spec_h = np.fft.fft(h, d.nfft)
    keep_bins = np.zeros(d.nfft, bool)
    keep_bins[d.bins] = True
    env_h = np.abs(np.fft.ifft(np.where(keep_bins, 2.0 * spec_h, 0.0))[:st.n])
    length = st.length_m
    mid = (st.x[:, 0] >= 0.1 * length) & (st.x[:, 0] <= 0.9 * length)
    if not np.any(mid):
        return np.inf
    return float(np.max(env_h[mid]) / max(np.min(env_h[mid]), 1e-300))


def force_model_shape(y: ArrayLike, x_m: ArrayLike, accel_m_s2: ArrayLike, fs_hz: float,
                      f_hz: float, band_hz: tuple, length_m: float, vehicle: Any, *,
                      init_shape: Optional[Callable] = None, intervals: int = 12,
                      zeta: Optional[float] = None, gravity_m_s2: float = FM_GRAVITY,
                      residual: bool = False, iterations: int = FM_ITERATIONS,
                      search: float = FM_SEARCH,
                      steady_below: Optional[float] = None) -> ForceModelFit:
    """
    Shape of one mode from its band of ``y`` with the modal force of the measured wheels.

    Model: the bridge mode ``q'' + 2 zeta w q' + w^2 q = -sum_j phi(x_j) m (g + a_j)``
    (bare-bridge frequency ``w``, rest at the start of the record) seen by the sensor as
    ``d^2/dt^2 [phi(x_0(t)) q(t)]`` (``residual``: minus the same for mass 1 read where it
    stood at ``x_0(t)``). ``phi`` (a cubic B-spline) enters twice: as the sensor's gain and
    as the weight of the wheel forces; it is found by alternating least squares in the pass
    band of the record (FFT bins), with ``w`` (and ``zeta`` if None) fitted by a line
    search. The bridge vibration that the road roughness pumps in along the crossing, and
    its decay with damping, are thereby part of the model instead of distorting the shape.

    Parameters
    ----------
    y : ndarray (N,)
        Contact acceleration of mass 0, or the residual (whole record, margins included).
    x_m, accel_m_s2 : ndarray (N, a)
        Chainage and acceleration of every sprung mass of the test vehicle.
    fs_hz, f_hz : float
        Sample rate; loaded (identified) frequency of the mode.
    band_hz : (float, float)
        Pass band (lo, hi).
    length_m : float
        Bridge length.
    vehicle : VehicleParams-like
        Mass of each sprung mass (all alike).
    init_shape : callable, optional
        ``x -> shape`` to start from (default ``sin(pi x / L)``).
    intervals : int
        B-spline intervals of the shape.
    zeta : float, optional
        Bridge damping ratio of the mode; None: fitted in [0, 0.08].
    gravity_m_s2 : float
        Gravity: the wheel force is ``m (g + a)``.
    residual : bool
        ``y`` is the residual of masses 0 and 1.
    iterations : int
        Rounds of ``FM_LM_STEPS`` Levenberg-Marquardt steps (shape, frequency, damping).
    search : float
        Half-width of the first frequency scan around ``f_hz`` in units of ``1 / T``, at
        most ``SCAN_FRACTION`` (2 %) of ``f_hz`` (but at least ``1 / T``).
    steady_below : float, optional
        Skip the fit when the modal amplitude that the measured wheel forces give the
        starting shape at ``f_hz`` is steadier than this (max / min over the central 80 %
        of the crossing): returned with ``residual`` nan and that predicted ratio.

    Returns
    -------
    ForceModelFit

    """
    st = _fm_setup(y, x_m, accel_m_s2, fs_hz, band_hz, length_m, vehicle, intervals,
                   gravity_m_s2, residual, init_shape)
    return _fm_fit(st, f_hz, zeta=zeta, iterations=iterations, search=search,
                   steady_below=steady_below)


def _fm_fit(st, f_hz, *, zeta, iterations, search, steady_below):
    """:func:`force_model_shape` on a prepared, started fit ``st`` (:func:`_fm_setup`)."""
    d, fb, bg, a_coef = st.d, st.fb, st.bg, st.a_coef
    dur = st.n / d.fs
    f_fit = float(f_hz)
    z_fit = 0.0 if zeta is None else float(zeta)
    probes = {}

    def probe(z):
        if z not in probes:
            probes[z] = _fm_solve(d, fb, a_coef, f_fit, z)[1]
        return probes[z]
    if steady_below is not None:
        # a free vibration set off at entry (steady amplitude) is left to the regression:
        # predicted with the starting shape at the given frequency, without a fit; with
        # the damping unknown, only if the band is explained better without damping than
        # with the smallest probe (a damped bridge's free vibration decays: not steady)
        pred = _amplitude_ratio(st, a_coef, f_fit, z_fit)
        if pred < steady_below and (zeta is not None
                                    or probe(0.0) <= probe(FM_ZETA_PROBES[1])):
            full = np.concatenate([[0.0], a_coef, [0.0]])
            return ForceModelFit(f_fit, z_fit, full, st.knots, np.nan, pred)
    yv = np.concatenate([d.y.real, d.y.imag])
    if zeta is None:
        # starting damping: the probe whose scaled model (starting shape) explains the band
        # best (cheap score, one column)
        z_fit = min(FM_ZETA_PROBES, key=lambda z: _fm_score(d, fb, a_coef, f_fit, z, yv))

    # coarse scan: every point by the misfit of the scaled model (one column, cheap), the
    # FM_SCAN_FULL best of those by one alternating step (robust to a poor start)
    half = min(search / dur, max(SCAN_FRACTION * f_fit, 1.0 / dur))
    grid = f_fit + np.arange(-half, half + 1e-12, min(FM_SCAN_STEP / dur, half / 4))
    cheap = [_fm_score(d, fb, a_coef, g, z_fit, yv) for g in grid]
    keep = np.sort(np.argsort(cheap, kind='stable')[:FM_SCAN_FULL])
    scored = []
    for g in grid[keep]:
        b, m1 = _fm_solve(d, fb, a_coef, g, z_fit)
        pk = float(np.max(np.abs(bg @ b)))
        if pk > 0:
            scored.append((m1, float(g), b / pk))
    # refine from the best local minima of the scan; keep the best fit
    order = sorted(range(len(scored)), key=lambda k: scored[k][0])
    if order and scored[order[0]][0] > FM_HOPELESS:
        # the band is not the bridge answering the measured wheel forces (one sensor on a
        # rough road: the road's own lines): no refinement can bring it under FIT_LIMIT
        _, f0, a0 = scored[order[0]]
        full = np.concatenate([[0.0], a0, [0.0]])
        return ForceModelFit(f0, z_fit, full, st.knots, float(scored[order[0]][0]), np.nan)
    starts = []
    for k in order:
        if all(abs(k - j) > 1 for j in starts):
            starts.append(k)
        if len(starts) == SCAN_STARTS:
            break
    best = None
    for k in starts:
        _, f0, a0 = scored[k]
        fit = _fm_refine(d, fb, a0, f0, z_fit, zeta, dur, iterations)
        if best is None or fit[3] < best[3]:
            best = fit
    if best is None:
        best = (a_coef, f_fit, z_fit, np.inf)
    a_coef, f_fit, z_fit, mis = best
    a_coef = a_coef / max(float(np.max(np.abs(bg @ a_coef))), 1e-300)
    full = np.concatenate([[0.0], a_coef, [0.0]])
    ratio = _amplitude_ratio(st, a_coef, f_fit, z_fit)
    return ForceModelFit(f_fit, z_fit, full, st.knots, mis, ratio)
