"""
Estimation methods beyond the seed paper: options of one pipeline, the paper's kept as baseline.

Every method turns one passage (arrays on a uniform clock, see :class:`PassageArrays`) and
coarse bridge frequencies into signed mode shapes at given chainages. They differ in the
signal they demodulate, in how they demodulate it and in the corrections applied after.

Signals
-------
``body``
    The measured vertical acceleration ``a`` of the sprung mass (the paper).
``contact``
    The acceleration of the contact point, recovered from ``a`` with the known vehicle:
    ``m a + c (q' - u_c') + k (q - u_c) = 0`` gives, in the frequency domain,
    ``U_c'' = A (1 - m w^2 / (k + i w c))`` (undamped: ``A (1 - (w / w_v)^2)``).
    :func:`contact_acceleration` applies it in the time domain,
    ``u_c'' = a + (m / k) L[a'']`` with ``L = 1 / (1 + (c / k) s)`` (identity when
    ``c = 0``), ``a''`` by central differences. The vehicle's own frequency drops out of the
    spectrum (it is a zero of the transfer), the bridge lines are no longer weighted by the
    vehicle's response ``w_v^2 / (w_v^2 - w^2)`` that varies across a pass band, and the
    pass bands need not avoid the vehicle frequency.
``residual``
    Two sprung masses at a known spacing ``d`` on the same wheel path (two connected
    vehicles, or two axles): the second one's contact acceleration is read at the instant
    it stood where the first one is (chainage domain, measured positions) and subtracted.
    The road's contribution, a function of chainage only, cancels; the bridge part
    ``phi(x) (q(t) - q(t + tau))`` with ``tau = d / v`` keeps the shape times the known
    factor ``1 - exp(i w tau)`` (magnitude ``2 |sin(w d / (2 v))|``, :func:`spacing_factor`),
    which is divided out (complex) sample by sample. Choose ``d`` so that no mode sits on a
    zero of the factor (:func:`recommend_spacing`).

Demodulation
------------
``envelope`` (paper)
    The pipeline itself (:func:`paper_pipeline`: ``pipeline.estimate`` with the default
    ``EstimatorConfig``, one code path for the baseline): band-pass, Hilbert envelope,
    carrier fit, signed component. ``paper`` is its shape as a user gets it (automatic
    peak picking; search bands around the given frequencies only where that fails);
    ``speed`` / ``amplification`` divide its envelope by the correction and take the signs
    of its shape; ``contact`` runs it on the contact acceleration around the given
    frequencies.
``regression``
    Least squares in the chainage domain, one mode at a time on its band (twice the
    pass-band rule's width; with ``band_factor <= 1``, for noisy sensors, the rule's width,
    narrowed where the contact transfer would more than double the noise), filtered over
    the long record. Over the bridge part the component is fitted by
    ``Re(c_n(x(t)) exp(i theta_n(t)))`` where ``c_n`` (complex) is a cubic B-spline in the
    measured chainage ``x(t)`` and ``theta_n`` the baseline's carrier
    phase (with its drift while the vehicle loads the mode; without a carrier fit, a fixed
    carrier refined so that ``c_n`` keeps a fixed phase: the line of ``c_n^2`` at zero
    frequency). The signed shape is the in-phase part ``Re(c_n exp(-i psi_n))``; the
    quadrature part (``2 v phi' / w``, behind the paper's amplification factor ``R_m``) is
    left out by construction, so nodes are zeros crossed with a sign change: signed shapes
    without judgment, for any number of nodal points. The shape is pinned to zero at both
    ends (``ZERO_ENDS``: the deck rests on abutments; interior supports are not assumed),
    which keeps entry/exit transients out of the end coefficients.
``force_model``
    The bridge mode as a modal oscillator driven by the measured wheel forces
    ``m (g + a_j)`` at the wheels' measured chainages, weighted by the unknown shape itself
    (:func:`force_model_shape`): ``q'' + 2 zeta w q' + w^2 q = -sum_j phi(x_j) m (g + a_j)``,
    observed as ``d^2/dt^2 [phi(x_0) q]`` (pair: minus mass 1 at the same chainage). ``phi``
    (zero at both ends), ``w`` and ``zeta`` are fitted in the band's FFT bins (a band
    centred on the given frequency; damping probes and a frequency scan scored by the
    scaled model, the scan's ``FM_SCAN_FULL`` best points by one alternating step, then
    Levenberg-Marquardt on shape, frequency and damping together), on a record decimated
    to ``FM_PAIR_SAMPLES`` / ``FM_SINGLE_SAMPLES`` samples per period of the band edge
    (the regression runs only for the modes that need it: kept, or as a starting shape).
    Before any fit, a mode whose modal amplitude, driven by
    the measured wheel forces with the starting shape, is predicted steady
    (< ``STEADY_PREDICT``; no damping probe explains the band better than none) keeps the
    regression's shape (measured: a free vibration, e.g. mode 3 on ISO class A, predicts
    1.7-2.4, pumped modes >= 6). It explains what the other
    methods cannot: bridge vibration that the road pumps in along the crossing (amplitude
    growing 10-30x on ISO class A), and the decay of a damped bridge's free vibration. Where
    the fitted modal amplitude is steady (ratio < ``STEADY_RATIO``) or the model misfits
    (> ``FIT_LIMIT``), the regression's shape is kept. Needs the vehicle's masses, no
    unmeasured traffic, the bridge at rest before the first wheel enters. The fit is only as
    good as its starting basin: starts are ``sin(n pi x / L)`` (``n`` from ``mode_numbers``),
    the regression's shape and optional ``start_shapes`` (e.g. FE modes); on a two-span
    rough road the default starts miss modes 2 and 4, FE starts reach >= 0.997.

Corrections (paper Sec. 4)
--------------------------
``speed``
    Eq. 35: ``R_A = alpha (1 - S_n^2) / (1 - alpha^2 S_n^2)`` with ``alpha = v(t) / v_ref``
    from the measured speed; the envelope is divided by ``R_A``.
``amplification``
    Eqs. 36-38: ``R_m = sqrt(1 + 16 S_n^2 / ((1 - S_n^2)^2 sin^2(n pi x / L)))`` (simply
    supported span); the envelope is divided by ``R_m``.

Fusion of passages
------------------
:func:`fuse_shapes` averages signed shapes of several passages (e.g. different speeds, so
that the roughness wavelengths that fall into a pass band differ) on the common chainage
grid, after aligning their signs and scales, and reports the spread as an uncertainty band.

Which works when (measured; ``tests/test_beyond_paper.py``, :func:`study_roughness`,
:func:`study_accuracy_table`; paper's bridge and vehicle, FE reference, paper's Eq. 39;
"paper" is the pipeline's default, :func:`paper_pipeline`)
-----------------------------------------------------------------------------------------
* Smooth road, ideal sensor, 1 s margins: the paper 0.99998+ at 2-8 m/s, 0.9998 / 0.9996 /
  0.9999 at 16 m/s; ``contact_ls`` >= 0.9999 at 2-8 m/s and 0.9995 / 0.9999 / 1.0000 at
  16 m/s; with the margins cut away (the paper's band-pass loses accuracy: 0.9956 /
  0.9998 / 0.9996 at 8 m/s) ``contact_ls`` keeps 0.9999; also +/- 20 % speed and a
  two-span bridge (4 signed modes >= 0.9999). With margins of 0.3 s (16 m/s, 5 m run-in)
  the baseline cannot identify the vehicle frequency and takes mode 1 for it (0.008).
* Speed varying +/- 20 %: the bridge's free vibration keeps the amplitude it got at entry;
  the paper's ``R_A`` (Eq. 35) then *distorts* the envelope (1.0000 -> 0.99): do not use
  it; mapping with the measured chainage is enough.
* Higher speeds: ``R_m`` (Eq. 38) on the baseline's envelope at 16 m/s helps modes 2-3
  (0.9995 / 0.9989 -> 0.9996 / 0.9996) and over-corrects mode 1 (0.9998 -> 0.9984; the
  baseline's end mirror already removes most of the quadrature part near the supports);
  the in-phase part of ``regression`` removes that term for any shape.
* Rough road (ISO A, 2 m/s), one sensor: the road dominates the bands of modes 1-2 and
  the bridge vibration it pumps in is not a shape (``contact_ls`` 0.23 / 0.30 / 0.9996);
  fusing passages at 2, 2.5, 3 m/s only firms up mode 3 (worst of 10 roads 0.9978 ->
  0.9999: the roughness band, 0.01-10 cycles/m, ends below it). Use two sprung masses.
  The baseline's automatic peak picking fails on all 10 roads (it finds the vehicle only);
  with search bands it gives 0.19 / 0.18 / 0.94 (median).
* Rough road, two sprung masses 0.725 m apart (:func:`recommend_spacing`):
  ``residual_fm`` (road cancelled, pumping modelled), 10 roads: median 1.0000 / 0.9999 /
  1.0000, worst 0.9999 / 0.9996 / 0.9999; ``residual_ls`` alone: 0.89 / 0.82 / 1.0000
  (mode 3 is not pumped). Peaks picked automatically on the residual (vehicle band kept
  out, ``min_snr`` 5) are right on 7 of 10 roads only: the pumped modes 1-2 stand 7-43
  times above their floor, as do lines at 1.0 and 8.9 Hz on three roads, so the FE (or
  smooth-road) frequencies are given.
* Bridge damping 2 %: the free vibration set off at entry decays by exp(-zeta w L / v)
  over the crossing (mode 1 at 2 m/s: 7e-4); nothing single-passage recovers the far half;
  faster crossings help. With a 1 ug/rtHz sensor ``contact_fm`` models the decay of mode 1
  (0.996 / 0.9997 / 0.9997 at 4 / 8 / 16 m/s, paper 0.858 / 0.956 / 0.988); from
  10 ug/rtHz on, the band's noise hides the decay and it falls back to ``contact_ls``.
  Modes 2-3 of a 2 %-damped bridge are not resolved by any method here (< 0.81).
  :func:`study_accuracy_table` lists what speed and sensor noise give what accuracy.

Nothing here imports rclpy; :func:`study_accuracy_table` imports ``bridge_sim`` and
``vehicle_sensor`` (simulated drives) when called.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from scipy import fft as sp_fft, interpolate, signal, sparse

from .envelope import analytic_signal, band_component, pass_band
from .errors import ConfigError, EstimatorError
from .reference import mac, paper_mac
from . import identification as _ident

__all__ = ['FusedShape', 'METHODS', 'MethodSpec', 'ModeShapes', 'PassageArrays',
           'VehicleParams', 'amplification_factor', 'apply_method', 'as_passage', 'as_vehicle',
           'compare_table', 'comparison_figure', 'contact_acceleration', 'contact_transfer',
           'correct_amplification', 'correct_speed', 'estimate_shapes', 'force_model_shape',
           'format_table', 'fuse_shapes', 'paper_mac', 'paper_pipeline',
           'passage_from_simulation', 'postprocess', 'preprocess', 'recommend_spacing',
           'regression_components', 'reproduce_studies', 'residual_signal', 'spacing_factor',
           'speed_parameter', 'speed_ratio_factor', 'study_accuracy_table', 'study_roughness',
           'study_smooth']


# ---------------------------------------------------------------------------------------
# inputs

class VehicleParams(NamedTuple):
    """Sprung mass of the instrumented vehicle (SI units)."""

    mass_kg: float
    stiffness_n_m: float
    damping_n_s_m: float = 0.0


def as_vehicle(vehicle):
    """Return :class:`VehicleParams` from a ``SprungMass``-like object, mapping or tuple."""
    if isinstance(vehicle, VehicleParams):
        v = vehicle
    elif isinstance(vehicle, dict):
        v = VehicleParams(float(vehicle['mass_kg']), float(vehicle['stiffness_n_m']),
                          float(vehicle.get('damping_n_s_m', 0.0)))
    elif hasattr(vehicle, 'mass_kg') and hasattr(vehicle, 'stiffness_n_m'):
        v = VehicleParams(float(vehicle.mass_kg), float(vehicle.stiffness_n_m),
                          float(getattr(vehicle, 'damping_n_s_m', 0.0)))
    else:
        v = VehicleParams(*(float(a) for a in vehicle))
    if not (v.mass_kg > 0 and v.stiffness_n_m > 0 and v.damping_n_s_m >= 0):
        msg = (f'vehicle mass_kg={v.mass_kg} and stiffness_n_m={v.stiffness_n_m} must be '
               f'> 0 and damping_n_s_m={v.damping_n_s_m} >= 0')
        raise ConfigError(msg)
    return v


class PassageArrays(NamedTuple):
    """
    One passage on a uniform clock (``passage.Passage`` has the same field names).

    ``accel_m_s2`` and ``chainage_m`` are (N,) for the sensor's sprung mass, or (N, a) for
    ``a`` sprung masses on one wheel path (column 0 first on the bridge) for ``residual``.
    ``accel_m_s2`` is acceleration (any constant offset such as gravity is harmless).
    ``accel_m_s2[entry_index:exit_index]`` is column 0's part between entry and exit.
    """

    fs_hz: float
    accel_m_s2: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    entry_index: int
    exit_index: int
    bridge_length_m: float


def passage_from_simulation(sim, *, accel_m_s2=None, margin_s=None):
    """
    Cut a :class:`PassageArrays` from a ``bridge_sim`` ``SimulationResult``-like record.

    Parameters
    ----------
    sim : SimulationResult
        Uses ``time_s``, ``chainage_m`` (N, a), ``speed_m_s``, ``body_acc_m_s2`` (N, a) and
        ``scenario.bridge.length_m``.
    accel_m_s2 : ndarray, optional
        Replaces the body accelerations (e.g. a sensor model's output), (N,) or (N, a).
    margin_s : float, optional
        Keep this much before entry and after exit (None: the whole run).

    """
    t = np.asarray(sim.time_s, dtype=np.float64)
    x = np.asarray(sim.chainage_m, dtype=np.float64)
    acc = np.asarray(sim.body_acc_m_s2 if accel_m_s2 is None else accel_m_s2,
                     dtype=np.float64)
    length = float(sim.scenario.bridge.length_m)
    fs = 1.0 / float(np.median(np.diff(t)))
    x0 = x[:, 0] if x.ndim == 2 else x
    entry = int(np.searchsorted(x0, 0.0))
    exit_ = int(np.searchsorted(x0, length, side='right'))
    lo, hi = 0, t.size
    if margin_s is not None:
        m = int(round(margin_s * fs))
        lo, hi = max(0, entry - m), min(t.size, exit_ + m)
    if acc.ndim == 2 and acc.shape[1] == 1:
        acc, x = acc[:, 0], x[:, 0]
    elif x.ndim == 2 and acc.ndim == 1:
        x = x[:, 0]
    return PassageArrays(fs, acc[lo:hi], x[lo:hi], np.asarray(sim.speed_m_s)[lo:hi],
                         entry - lo, exit_ - lo, length)


def _check_passage(p):
    n = np.asarray(p.accel_m_s2).shape[0]
    if not (0 <= p.entry_index < p.exit_index <= n) or p.exit_index - p.entry_index < 16:
        msg = (f'passage entry_index={p.entry_index}, exit_index={p.exit_index} must satisfy '
               f'0 <= entry < exit <= {n} with >= 16 samples between')
        raise EstimatorError(msg)
    if not (p.fs_hz > 0 and p.bridge_length_m > 0):
        msg = f'fs_hz={p.fs_hz} and bridge_length_m={p.bridge_length_m} must be > 0'
        raise ConfigError(msg)


# ---------------------------------------------------------------------------------------
# contact-point response

def contact_transfer(freq_hz, vehicle, *, damped=True):
    """Return ``U_c'' / A = 1 - m w^2 / (k + i w c)`` at ``freq_hz`` (complex array)."""
    v = as_vehicle(vehicle)
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
    c = v.damping_n_s_m if damped else 0.0
    return 1.0 - v.mass_kg * w ** 2 / (v.stiffness_n_m + 1j * w * c)


def _second_difference(a, fs_hz):
    d2 = np.empty_like(a)
    d2[1:-1] = (a[2:] - 2.0 * a[1:-1] + a[:-2]) * fs_hz ** 2
    d2[0] = d2[1]
    d2[-1] = d2[-2]
    return d2


def contact_acceleration(accel_m_s2, fs_hz, vehicle, *, damped=True, lowpass_hz=None):
    """
    Contact-point acceleration from the sprung mass's acceleration (module notes).

    Parameters
    ----------
    accel_m_s2 : array_like (N,) or (N, a)
        Acceleration of the sprung mass (columns: one vehicle each, all ``vehicle``).
    fs_hz : float
        Sample rate, Hz.
    vehicle : VehicleParams or SprungMass-like
        Mass, stiffness and damping of the sprung mass.
    damped : bool
        Use the damper (``False``: the undamped form ``A (1 - (w / w_v)^2)``).
    lowpass_hz : float, optional
        Zero-phase low-pass (Butterworth, order 8) of ``a`` before differentiating: the
        transfer grows as ``w^2``, so sensor noise far above the bridge modes would
        otherwise dominate the record.

    Returns
    -------
    ndarray
        ``u_c''`` on the same clock; its transfer from ``a`` is :func:`contact_transfer`
        up to the central difference (relative error ``(w / fs)^2 / 12``).

    """
    v = as_vehicle(vehicle)
    a = np.asarray(accel_m_s2, dtype=np.float64)
    if a.ndim == 2:
        return np.stack([contact_acceleration(a[:, j], fs_hz, v, damped=damped,
                                              lowpass_hz=lowpass_hz)
                         for j in range(a.shape[1])], axis=1)
    if not fs_hz > 0:
        msg = f'fs_hz={fs_hz} must be positive'
        raise ConfigError(msg)
    if lowpass_hz is not None and lowpass_hz < 0.45 * fs_hz:
        sos = signal.butter(8, lowpass_hz, fs=fs_hz, output='sos')
        a = a[0] + signal.sosfiltfilt(sos, a - a[0])
    d2 = _second_difference(a, fs_hz)
    c = v.damping_n_s_m if damped else 0.0
    if c > 0.0:
        tau = c / v.stiffness_n_m
        b, den = signal.bilinear([1.0], [tau, 1.0], fs=fs_hz)
        zi = signal.lfilter_zi(b, den) * d2[0]
        d2, _ = signal.lfilter(b, den, d2, zi=zi)
    return a + v.mass_kg / v.stiffness_n_m * d2


# ---------------------------------------------------------------------------------------
# two sprung masses: residual

def spacing_factor(f_hz, spacing_m, speed_m_s):
    """Return ``2 |sin(pi f d / v)|``, the bridge part's gain in the residual of two masses."""
    return 2.0 * np.abs(np.sin(np.pi * np.asarray(f_hz) * spacing_m / speed_m_s))


def recommend_spacing(frequencies_hz, speed_m_s, *, min_m=0.5, max_m=6.0,
                      frequency_uncertainty=0.02, step_m=0.005):
    """
    Spacing in ``[min_m, max_m]`` whose worst :func:`spacing_factor` over the modes is best.

    Each mode's factor is taken at its worst over ``f (1 +/- frequency_uncertainty)``
    (speed errors act the same way), so that no mode lands near a zero of the factor.
    Returns (spacing_m, worst factor).
    """
    d = np.arange(min_m, max_m + 0.5 * step_m, step_m)
    worst = np.full(d.shape, np.inf)
    for f in np.atleast_1d(frequencies_hz):
        for r in np.linspace(-frequency_uncertainty, frequency_uncertainty, 9):
            worst = np.minimum(worst, spacing_factor(f * (1 + r), d, speed_m_s))
    k = int(np.argmax(worst))
    return float(d[k]), float(worst[k])


def residual_signal(signals, chainage_m, fs_hz):
    """
    Residual of two sprung masses on one wheel path, in the first one's clock.

    Parameters
    ----------
    signals : ndarray (N, 2)
        Contact accelerations (or any signal that is a function of chainage plus a bridge
        part) of the leading (column 0) and trailing (column 1) mass.
    chainage_m : ndarray (N, 2)
        Their measured chainages.
    fs_hz : float
        Sample rate, Hz.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        ``r(t) = s0(t) - s1(t1(x0(t)))``; the delay ``tau(t) = t1(x0(t)) - t`` (s); and a
        mask of the samples where the trailing mass's record covers ``x0(t)``.

    """
    s = np.asarray(signals, dtype=np.float64)
    x = np.asarray(chainage_m, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] < 2 or x.shape != s.shape:
        msg = f'residual needs signals and chainages of shape (N, 2), got {s.shape}, {x.shape}'
        raise ConfigError(msg)
    n = s.shape[0]
    idx = np.arange(n, dtype=np.float64)
    x1 = np.maximum.accumulate(x[:, 1])
    x1 = x1 + idx * 1e-12 * max(1.0, float(np.ptp(x1)))
    ok = (x[:, 0] >= x1[0]) & (x[:, 0] <= x1[-1])
    at = np.interp(x[:, 0], x1, idx)
    spline = interpolate.CubicSpline(idx, s[:, 1])
    r = s[:, 0] - spline(at)
    tau = (at - idx) / fs_hz
    return r, tau, ok


# ---------------------------------------------------------------------------------------
# paper Sec. 4 corrections

def speed_parameter(mode, speed_m_s, length_m, f_hz):
    """Speed parameter ``S_n = n pi v / (L w_n)`` (paper Eq. 19)."""
    return mode * np.asarray(speed_m_s) / (2.0 * length_m * f_hz)


def speed_ratio_factor(alpha, s_n):
    """Paper Eq. 35: ``R_A = alpha (1 - S_n^2) / (1 - alpha^2 S_n^2)``."""
    alpha = np.asarray(alpha, dtype=np.float64)
    return alpha * (1.0 - s_n ** 2) / (1.0 - alpha ** 2 * s_n ** 2)


def correct_speed(envelope, speed_m_s, mode, length_m, f_hz, *, reference_speed_m_s=None):
    """Divide an envelope by ``R_A`` of its measured speed history (paper Eqs. 34-35)."""
    v = np.asarray(speed_m_s, dtype=np.float64)
    vref = float(np.mean(v)) if reference_speed_m_s is None else float(reference_speed_m_s)
    s_n = float(speed_parameter(mode, vref, length_m, f_hz))
    return np.asarray(envelope) / speed_ratio_factor(v / vref, s_n)


def amplification_factor(x_m, mode, s_n, length_m, *, min_sin=0.05):
    """Paper Eq. 38: ``R_m`` at chainages ``x_m`` (``|sin|`` floored at ``min_sin``)."""
    sn = np.maximum(np.abs(np.sin(mode * np.pi * np.asarray(x_m) / length_m)), min_sin)
    return np.sqrt(1.0 + 16.0 * s_n ** 2 / ((1.0 - s_n ** 2) ** 2 * sn ** 2))


def correct_amplification(envelope, x_m, mode, speed_m_s, length_m, f_hz):
    """Divide an envelope by the paper's amplification factor ``R_m`` (Eqs. 36-38)."""
    s_n = float(speed_parameter(mode, speed_m_s, length_m, f_hz))
    return np.asarray(envelope) / amplification_factor(x_m, mode, s_n, length_m)


# ---------------------------------------------------------------------------------------
# regression demodulation in the chainage domain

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

    def complex_at(self, x_m):
        """Complex amplitude at chainages ``x_m``."""
        return _basis_sparse(x_m, self.knots) @ self.coef

    def signed_at(self, x_m):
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


def regression_components(sig, fs_hz, x_m, freqs_hz, length_m, *, speed_m_s=None,
                          intervals=None, low_intervals=None, refine_hz=None, iterations=2,
                          weights=None, zero_ends=False):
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
    sig = np.asarray(sig, dtype=np.float64)
    x = np.asarray(x_m, dtype=np.float64)
    freqs = np.array(freqs_hz, dtype=np.float64)
    m = freqs.size
    dur = sig.size / fs_hz
    v = float(speed_m_s) if speed_m_s is not None else float(np.ptp(x)) / dur
    # decimate (zero-phase FIR) to >= 5 samples per period of the highest carrier
    q = int(max(1, min(8, fs_hz // (5.0 * float(np.max(freqs))))))
    if q > 1 and sig.size > 64 * q:
        sig = _decimate(sig - np.mean(sig), q)
        x = x[::q][:sig.size]
        wts = (lambda f: weights(f)[::q][:sig.size]) if weights is not None else None
    else:
        q = 1
        wts = weights
    fs = fs_hz / q
    t = np.arange(sig.size) / fs
    if intervals is None:
        intervals = [_intervals(k, freqs, v, length_m) for k in range(m)]
    if low_intervals is None:
        low_intervals = int(np.clip(2.0 * length_m * 0.4 * float(np.min(freqs)) / v, 4, 8))
    knots = [_knots(length_m, k) for k in intervals]
    bases = [(_basis_sparse(x, k)[:, 1:-1].tocsr() if zero_ends else _basis_sparse(x, k))
             for k in knots]
    low = (_basis_sparse(x, _knots(length_m, low_intervals)) if low_intervals > 0
           else sparse.csr_matrix((x.size, 0)))
    y = sig - np.mean(sig)
    lo_f = freqs * (1 - 0.1)
    hi_f = freqs * (1 + 0.1)
    half = refine_hz if refine_hz is not None else 2.0 / dur
    sub = max(1, int(fs / 50.0))
    for it in range(iterations + 1):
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
        if it == iterations:
            break
        # refine: keep c_n(t) at a fixed phase (the line of c^2 at zero frequency)
        for i, (f, c, kn, b) in enumerate(comps):
            cc = (b[::sub] @ c) ** 2
            ts = t[::sub]
            span = max(half, 0.002 * f)
            grid = np.linspace(-span, span, 161)
            val = np.abs(np.exp(-4j * np.pi * np.outer(grid, ts)) @ cc)
            j = int(np.argmax(val))
            if 0 < j < grid.size - 1:
                la, lb, lc = np.log(val[j - 1:j + 2] + 1e-300)
                den = la - 2 * lb + lc
                p = 0.0 if den >= 0 else float(np.clip(0.5 * (la - lc) / den, -0.5, 0.5))
                shift = grid[j] + p * (grid[1] - grid[0])
            else:
                shift = grid[j]
            freqs[i] = float(np.clip(f + shift, lo_f[i], hi_f[i]))
    out = []
    for f, c, kn, b in comps:
        psi = _in_phase_angle(b[::sub] @ c)
        if zero_ends:
            c = np.concatenate([[0.0], c, [0.0]])
        out.append(Component(float(f), c, kn, psi))
    return out


# ---------------------------------------------------------------------------------------
# registry and entry points

class MethodSpec(NamedTuple):
    """One estimation method: the signal, the demodulation and the corrections."""

    name: str
    signal: str             # 'body' | 'contact' | 'residual'
    demodulation: str       # 'envelope' | 'regression'
    corrections: tuple      # of 'speed', 'amplification'
    description: str


METHODS = {
    'paper': MethodSpec('paper', 'body', 'envelope', (),
                        'seed paper: band-pass + Hilbert envelope of the body acceleration'),
    'speed': MethodSpec('speed', 'body', 'envelope', ('speed',),
                        'paper + speed correction R_A (Eq. 35) with the measured speed'),
    'amplification': MethodSpec('amplification', 'body', 'envelope', ('amplification',),
                                'paper + amplification correction R_m (Eqs. 36-38)'),
    'contact': MethodSpec('contact', 'contact', 'envelope', (),
                          'contact-point acceleration, band-pass + Hilbert envelope'),
    'contact_ls': MethodSpec('contact_ls', 'contact', 'regression', (),
                             'contact-point acceleration, chainage-domain regression'),
    'residual_ls': MethodSpec('residual_ls', 'residual', 'regression', (),
                              'residual of two sprung masses (road cancels), regression'),
    'contact_fm': MethodSpec('contact_fm', 'contact', 'force_model', (),
                             'contact-point acceleration, modal force model of the wheels'),
    'residual_fm': MethodSpec('residual_fm', 'residual', 'force_model', (),
                              'residual of two sprung masses, modal force model'),
}


def _spec(method):
    if isinstance(method, MethodSpec):
        return method
    try:
        return METHODS[method]
    except KeyError:
        msg = f'method={method!r} is not one of {", ".join(METHODS)}'
        raise ConfigError(msg) from None


class Preprocessed(NamedTuple):
    """Signal to demodulate, on the passage clock, with the residual's complex gain."""

    signal: np.ndarray              # (N,)
    gain: object                    # None or callable f_hz -> complex (N,) (residual)
    valid: np.ndarray               # bool (N,): samples where the signal is defined


def preprocess(method, passage, vehicle, *, max_hz=None):
    """
    Return the :class:`Preprocessed` signal of ``method`` for ``passage``.

    ``body``: column 0 of ``passage.accel_m_s2``; ``contact``: :func:`contact_acceleration`
    of it (low-passed at ``max_hz``, default ``0.2 fs``); ``residual``:
    :func:`residual_signal` of the contact accelerations of columns 0 and 1, with
    ``gain(f) = 1 - exp(i 2 pi f tau(t))``.
    """
    lp = float(max_hz) if max_hz is not None else 0.2 * float(passage.fs_hz)
    spec = _spec(method)
    acc = np.asarray(passage.accel_m_s2, dtype=np.float64)
    a0 = acc[:, 0] if acc.ndim == 2 else acc
    if spec.signal == 'body':
        return Preprocessed(a0 - np.mean(a0), None, np.ones(a0.size, bool))
    if spec.signal == 'contact':
        u = contact_acceleration(a0, passage.fs_hz, vehicle, lowpass_hz=lp)
        return Preprocessed(u - np.mean(u), None, np.ones(a0.size, bool))
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] < 2 or x.ndim != 2:
        msg = (f'method {spec.name!r} needs two sprung masses: accel_m_s2 and chainage_m of '
               f'shape (N, 2), got {acc.shape} and {x.shape}')
        raise ConfigError(msg)
    u = contact_acceleration(acc[:, :2], passage.fs_hz, vehicle, lowpass_hz=lp)
    r, tau, ok = residual_signal(u, x[:, :2], passage.fs_hz)

    def gain(f_hz):
        return 1.0 - np.exp(2j * np.pi * f_hz * tau)
    r = np.where(ok, r - (np.mean(r[ok]) if np.any(ok) else 0.0), 0.0)
    return Preprocessed(r, gain, ok)


def postprocess(method, envelope, *, speed_m_s, chainage_m, mode, frequency_hz, length_m):
    """Apply ``method``'s corrections (speed ``R_A``, amplification ``R_m``) to an envelope."""
    spec = _spec(method)
    e = np.asarray(envelope, dtype=np.float64)
    if 'speed' in spec.corrections:
        e = correct_speed(e, speed_m_s, mode, length_m, frequency_hz)
    if 'amplification' in spec.corrections:
        e = correct_amplification(e, chainage_m, mode, float(np.mean(speed_m_s)), length_m,
                                  frequency_hz)
    return e


class ModeShapes(NamedTuple):
    """Signed shapes (rows: modes) at ``positions_m``, ``max |value| = 1``."""

    method: str
    positions_m: np.ndarray
    frequencies_hz: np.ndarray
    shapes: np.ndarray          # (M, P), signed, normalised
    amplitudes: np.ndarray      # (M, P), raw |component| (m/s^2 of the demodulated signal)


def as_passage(passage, *, accel_m_s2=None):
    """
    Return a complete ``passage.Passage`` for the pipeline from a :class:`PassageArrays`.

    A ``passage.Passage`` is returned as it is (``accel_m_s2``, if given, replaces its
    samples). Column 0 is the sensor's sprung mass; the crossing stamps are interpolated
    where its chainage passes 0 and the bridge length.
    """
    from dataclasses import replace
    from .passage import Passage
    acc = np.asarray(passage.accel_m_s2 if accel_m_s2 is None else accel_m_s2,
                     dtype=np.float64)
    acc = acc[:, 0] if acc.ndim == 2 else acc
    acc = acc - np.mean(acc)
    if isinstance(passage, Passage):
        return passage if accel_m_s2 is None else replace(passage, accel_m_s2=acc)
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    x = x[:, 0] if x.ndim == 2 else x
    fs = float(passage.fs_hz)
    t_ns = np.arange(x.size) * (1e9 / fs)
    xm = np.maximum.accumulate(x) + np.arange(x.size) * 1e-12
    length = float(passage.bridge_length_m)
    cross = [int(round(float(np.interp(c, xm, t_ns)))) for c in (0.0, length)]
    return Passage(index=0, t0_ns=0, fs_hz=fs, accel_m_s2=acc, chainage_m=x,
                   speed_m_s=np.asarray(passage.speed_m_s, dtype=np.float64),
                   entry_index=int(passage.entry_index), exit_index=int(passage.exit_index),
                   entry_ns=cross[0], exit_ns=cross[1], bridge_length_m=length)


#: Search bands of the paper baseline when its automatic peak picking fails: +/- this
#: fraction around the given frequencies (as ``make reproduce`` does on the rough road)
PAPER_FALLBACK_BAND = 0.1


def paper_pipeline(passage, frequencies_hz, positions_m, *, accel_m_s2=None, auto=True,
                   max_hz=None):
    """
    Run the paper's method as a user gets it: ``estimate(passage, EstimatorConfig())``.

    One mode per given frequency (``modes``), automatic peak picking (``auto``); when that
    fails (no peak, or fewer modes than asked), or without ``auto``, search bands of
    +/- ``PAPER_FALLBACK_BAND`` around ``frequencies_hz`` (the same knowledge the other
    methods start from). ``accel_m_s2`` replaces the passage's samples (e.g. the contact
    acceleration, low-passed at ``max_hz``: then ``max_frequency_hz``, which also bounds
    the search for a vehicle line in the margins). Returns ``(EstimationResult, picking)``,
    ``picking`` 'auto' or 'bands'.
    """
    from .errors import IdentificationError
    from .pipeline import estimate, EstimatorConfig
    p = as_passage(passage, accel_m_s2=accel_m_s2)
    freqs = [float(f) for f in frequencies_hz]
    base = dict(bridge_length_m=float(p.bridge_length_m), modes=len(freqs))
    if max_hz is not None:
        base['max_frequency_hz'] = float(max_hz)
    if auto:
        try:
            res = estimate(p, EstimatorConfig(**base), positions_m=positions_m)
            if len(res.modes) == len(freqs):
                return res, 'auto'
        except IdentificationError:
            pass
    bands = []
    for f in freqs:
        bands += [f * (1.0 - PAPER_FALLBACK_BAND), f * (1.0 + PAPER_FALLBACK_BAND)]
    res = estimate(p, EstimatorConfig(search_bands_hz=tuple(bands), **base),
                   positions_m=positions_m)
    return res, 'bands'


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


REGRESSION_BAND_FACTOR = 2.0
ZERO_ENDS = True
NOISE_GAIN_LIMIT = 2.0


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


def _force_model(spec, pre, passage, vehicle, regress, k, freqs, modes, v_mean, fs, length,
                 zeta, start_shape=None):
    """
    Mode ``k`` by the force model; ``regress()`` gives the regression's component.

    The regression (its carrier track and fit) is computed only where it is needed: as
    the answer (steady free vibration, misfit) or as a starting shape after the others.
    The band is centred on the given frequency ``freqs[k]`` (the model fits the bare
    bridge's frequency; the regression's loaded carrier moves with the road's pumping).
    """
    f_given = freqs[k]
    others = [g for j, g in enumerate(freqs) if j != k]
    band = pass_band(f_given, modes[k], v_mean, length, neighbours_hz=others, fs_hz=fs)
    # the model explains the whole mode (quasi-static part included): a wider band helps
    half = max(band.half_width_hz, min([FM_BAND_FRACTION * f_given]
                                       + [0.3 * abs(f_given - g) for g in others]))
    band = band._replace(lo_hz=f_given - half, hi_hz=f_given + half, half_width_hz=half)
    grid = np.linspace(0.0, length, 201)

    def start(xq):
        init = regress().signed_at(grid)
        scale = float(np.max(np.abs(init))) or 1.0
        return np.interp(xq, grid, init / scale)

    def sine(xq):
        return np.sin(modes[k] * np.pi * np.asarray(xq) / length)
    acc = np.asarray(passage.accel_m_s2, dtype=np.float64)
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    best = None
    guesses = {'regression': start, 'sine': sine}
    tried = [guesses[g] for g in FM_GUESSES]
    if start_shape is not None:
        tried.insert(0, start_shape)
    # the decimated record, its band and the bases do not depend on the start: once
    intervals = _intervals(k, np.asarray(freqs, dtype=float), v_mean, length)
    prep = _fm_prepare(pre.signal, x, acc, fs, (band.lo_hz, band.hi_hz), length, vehicle,
                       intervals, FM_GRAVITY, spec.signal == 'residual')
    for i, guess in enumerate(tried):
        fit = _fm_fit(_fm_start(prep, guess), f_given, zeta=zeta, iterations=FM_ITERATIONS,
                      search=FM_SEARCH, steady_below=STEADY_PREDICT if i == 0 else None)
        if not np.isfinite(fit.residual):
            return regress()    # a steady free vibration: the regression's model holds
        if best is None or fit.residual < best.residual:
            best = fit
        if best.residual < GOOD_FIT:
            break
    if best.amplitude_ratio < STEADY_RATIO or best.residual > FIT_LIMIT:
        # the bridge vibrates with a steady amplitude (a free vibration set off at entry):
        # the regression's model holds and is the better-conditioned estimate; or the force
        # model does not explain the band (traffic, unknown forces): keep the regression
        return regress()
    return Component(best.frequency_hz, best.coef.astype(complex), best.knots, 0.0)


def estimate_shapes(method, passage, vehicle, frequencies_hz, positions_m, *,
                    mode_numbers=None, zeta=None, band_factor=None, start_shapes=None):
    """
    Estimate signed mode shapes of one passage with ``method`` (see :data:`METHODS`).

    Parameters
    ----------
    method : str or MethodSpec
        Key of :data:`METHODS`.
    passage : PassageArrays or passage.Passage
        The passage (margins optional; ``residual`` needs two columns).
    vehicle : VehicleParams or SprungMass-like
        The instrumented sprung mass (both masses of ``residual`` alike).
    frequencies_hz : sequence of float
        Coarse bridge frequencies (identified), one per mode, ascending.
    positions_m : array_like
        Chainages at which to return the shapes.
    mode_numbers : sequence of int, optional
        Half-waves of each mode over the crossing (pass-band rule, ``S_n``); default 1..M.
    zeta : float, optional
        Bridge damping ratio for the force-model methods (None: fitted per mode).
    band_factor : float, optional
        Regression band width in units of the pass-band rule's (default
        ``REGRESSION_BAND_FACTOR`` = 2: the shape's ends on a clean record). ``<= 1``: the
        setting for a noisy sensor, which halves the noise taken in and also narrows a
        contact-signal band where the contact transfer would more than double the noise
        (at some cost at the ends).
    start_shapes : sequence of callable, optional
        Force-model methods: an extra starting shape per mode, ``x_m -> shape`` (e.g. the
        modes of an FE model of the bridge); the fit with the smallest misfit is kept. By
        default the starts are the regression's shape and ``sin(n pi x / L)`` with
        ``n`` from ``mode_numbers``.

    Returns
    -------
    ModeShapes

    """
    from .envelope import normalise_shape
    spec = _spec(method)
    _check_passage(passage)
    # the body-signal methods (paper and its corrections) do not use the vehicle
    v = as_vehicle(vehicle) if spec.signal != 'body' or vehicle is not None else None
    pos = np.asarray(positions_m, dtype=np.float64)
    freqs = [float(f) for f in frequencies_hz]
    if not freqs or any(not f > 0 for f in freqs):
        msg = f'frequencies_hz={frequencies_hz!r} must hold positive values'
        raise ConfigError(msg)
    modes = list(mode_numbers) if mode_numbers is not None else list(range(1, len(freqs) + 1))
    fs = float(passage.fs_hz)
    i0, i1 = int(passage.entry_index), int(passage.exit_index)
    length = float(passage.bridge_length_m)
    x_all = np.asarray(passage.chainage_m, dtype=np.float64)
    x0 = x_all[:, 0] if x_all.ndim == 2 else x_all
    speed = np.asarray(passage.speed_m_s, dtype=np.float64)
    v_mean = float(np.mean(speed[i0:i1]))
    max_hz = min(0.4 * fs, 2.5 * max(freqs))
    pre = preprocess(spec, passage, v, max_hz=max_hz)
    acc_all = np.asarray(passage.accel_m_s2, dtype=np.float64)
    a_body = acc_all[:, 0] if acc_all.ndim == 2 else acc_all
    shapes, amps, f_out = [], [], []
    if spec.demodulation in ('regression', 'force_model'):
        sel = slice(i0, i1)
        ok = pre.valid[sel]
        if not np.all(ok):
            msg = (f'{np.count_nonzero(~ok)} bridge samples of the leading mass are not '
                   'covered by the trailing one (record too short after exit)')
            raise EstimatorError(msg)
        gain = _sliced(pre.gain, sel) if pre.gain is not None else None
        for k in range(len(freqs)):
            regress = functools.lru_cache(maxsize=1)(functools.partial(
                _band_regression, k, pre.signal, fs, x0, freqs, modes, length, v_mean, gain,
                i0, i1, use_track=True, vehicle=v if spec.signal != 'body' else None,
                band_factor=band_factor))
            if spec.demodulation == 'force_model':
                c = _force_model(spec, pre, passage, v, regress, k, freqs, modes, v_mean, fs,
                                 length, zeta, None if start_shapes is None else start_shapes[k])
            else:
                c = regress()
            s = c.signed_at(pos)
            shapes.append(s)
            amps.append(np.abs(c.complex_at(pos)))
            f_out.append(c.frequency_hz)
    else:
        # the paper's envelope is the pipeline's (one code path): on the body acceleration
        # ('paper' and its corrections, automatic peak picking as a user gets it) or on the
        # contact acceleration ('contact', around the given frequencies like the others)
        body = spec.signal == 'body'
        res, _ = paper_pipeline(passage, freqs, pos, accel_m_s2=a_body if body else pre.signal,
                                auto=body, max_hz=None if body else max_hz)
        shapes, amps, f_out = _corrected(spec, res.modes, pos, passage, modes)
    norm = np.array([normalise_shape(s)[0] for s in shapes])
    return ModeShapes(spec.name, pos, np.array(f_out), norm, np.array(amps))


def _corrected(spec, mode_results, positions, passage, mode_numbers):
    """
    Shapes, envelopes and frequencies of the pipeline's modes after ``spec``'s corrections.

    The corrections act on the envelope (Eqs. 34-38) and take the signs of the shape;
    without corrections the pipeline's signed shape is the answer.
    """
    i0, i1 = int(passage.entry_index), int(passage.exit_index)
    x = np.asarray(passage.chainage_m, dtype=np.float64)
    x0 = x[:, 0] if x.ndim == 2 else x
    speed = np.asarray(passage.speed_m_s, dtype=np.float64)
    v_at = np.interp(positions, x0[i0:i1], speed[i0:i1])
    shapes, amps, f_out = [], [], []
    for k, m in enumerate(mode_results):
        n = mode_numbers[k] if mode_numbers is not None else m.mode
        env = postprocess(spec, m.envelope, speed_m_s=v_at, chainage_m=positions, mode=n,
                          frequency_hz=m.frequency_hz,
                          length_m=float(passage.bridge_length_m))
        shape = np.asarray(m.shape, dtype=np.float64)
        shapes.append(np.where(shape < 0, -env, env) if spec.corrections else shape)
        amps.append(env)
        f_out.append(m.frequency_hz)
    return shapes, amps, f_out


def apply_method(result, method, passage, vehicle, *, mode_numbers=None, zeta=None,
                 band_factor=None):
    """
    Replace the shapes of a baseline ``EstimationResult`` by those of ``method``.

    The hook for ``pipeline.estimate``: the baseline identifies and refines the
    frequencies; ``method`` (a key of :data:`METHODS`) recomputes every mode's shape at the
    result's positions from the same passage, starting from those frequencies. Frequencies
    become the method's, ``envelope`` its raw amplitude, ``mac`` / ``paper_mac`` are
    recomputed against each mode's ``reference_shape``; a warning names the method. For
    ``'paper'`` the result is returned unchanged.
    """
    import dataclasses
    spec = _spec(method)
    if spec.name == 'paper' or not result.modes:
        return result
    from .envelope import normalise_shape
    pos = np.asarray(result.modes[0].positions_m, dtype=np.float64)
    freqs = [m.frequency_hz for m in result.modes]
    if spec.signal == 'body':
        # the paper's corrections: on the baseline's own envelope, no second estimate
        shapes, amps, f_out = _corrected(spec, result.modes, pos, passage, mode_numbers)
        ms = ModeShapes(spec.name, pos, np.array(f_out),
                        np.array([normalise_shape(s)[0] for s in shapes]), np.array(amps))
    else:
        ms = estimate_shapes(spec, passage, vehicle, freqs, pos, zeta=zeta,
                             mode_numbers=mode_numbers, band_factor=band_factor)
    modes = []
    for k, m in enumerate(result.modes):
        shape = ms.shapes[k]
        upd = dict(shape=tuple(float(v) for v in shape),
                   envelope=tuple(float(v) for v in ms.amplitudes[k]),
                   frequency_hz=float(ms.frequencies_hz[k]))
        if m.reference_shape is not None:
            ref = np.asarray(m.reference_shape, dtype=np.float64)
            upd.update(mac=mac(shape, ref), paper_mac=paper_mac(shape, ref))
        modes.append(dataclasses.replace(m, **upd))
    note = f'shapes by method {spec.name!r}: {spec.description}'
    return dataclasses.replace(result, modes=tuple(modes),
                               warnings=tuple(result.warnings) + (note,))


# ---------------------------------------------------------------------------------------
# fusion and accuracy

class FusedShape(NamedTuple):
    """Chainage-domain average of several passages' shapes with its spread."""

    mean: np.ndarray        # (P,) max |value| = 1
    std: np.ndarray         # (P,) spread of the passages about the mean (same scale)
    stderr: np.ndarray      # (P,) std / sqrt(n): uncertainty of the mean
    n: int


def fuse_shapes(shapes, weights=None):
    """
    Fuse signed shapes of one mode from several passages (same positions).

    Each shape is scaled to ``max |value| = 1``, its sign aligned with the first, then a
    (weighted) mean is taken and rescaled; ``std`` is the spread of the aligned shapes
    about it, ``stderr`` the uncertainty band of the mean.
    """
    from .envelope import normalise_shape
    s = np.array([normalise_shape(np.asarray(v, dtype=np.float64))[0] for v in shapes])
    if s.ndim != 2 or s.shape[0] < 1:
        msg = f'fuse_shapes needs a non-empty list of equal-length shapes, got {s.shape}'
        raise ConfigError(msg)
    for i in range(1, s.shape[0]):
        if s[i] @ s[0] < 0:
            s[i] = -s[i]
    w = np.ones(s.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    mean = (w[:, None] * s).sum(0) / w.sum()
    peak = float(np.max(np.abs(mean))) or 1.0
    mean = mean / peak
    s = s / peak
    std = s.std(axis=0, ddof=1) if s.shape[0] > 1 else np.zeros(s.shape[1])
    return FusedShape(mean, std, std / math.sqrt(s.shape[0]), int(s.shape[0]))


# ---------------------------------------------------------------------------------------
# force model: the bridge's modal response driven by the measured wheel forces

class ForceModelFit(NamedTuple):
    """Result of :func:`force_model_shape` for one mode (shape zero at both ends)."""

    frequency_hz: float     # bare-bridge frequency of the modal oscillator
    damping_ratio: float
    coef: np.ndarray        # real B-spline coefficients of the shape
    knots: np.ndarray
    residual: float         # relative misfit in the band (0 = perfect)
    amplitude_ratio: float  # max / min of the modal amplitude over the central 80 %

    def shape_at(self, x_m):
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


def force_model_shape(y, x_m, accel_m_s2, fs_hz, f_hz, band_hz, length_m, vehicle, *,
                      init_shape=None, intervals=12, zeta=None, gravity_m_s2=FM_GRAVITY,
                      residual=False, iterations=FM_ITERATIONS, search=FM_SEARCH,
                      steady_below=None):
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


# ---------------------------------------------------------------------------------------
# studies on simulated drives (``make reproduce``)

def _sim_modules():
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    return BeamModel, load_scenario, simulate


def _reference(scenario, n_modes, positions):
    beam_model, _, _ = _sim_modules()
    modes = beam_model(scenario.bridge).modes(n_modes)
    return modes.frequencies_hz, modes.shapes_at(positions).T


def _noisy(sim, noise_ug_rthz, seed):
    """Body acceleration seen through ``vehicle_sensor``'s accelerometer (noise only)."""
    from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig
    fs = 1.0 / float(np.median(np.diff(sim.time_s)))
    cfg = AccelerometerConfig(noise_density_ug_rthz=float(noise_ug_rthz), bias_ug=0.0,
                              bias_walk_ug_rts=0.0, scale_factor_error=0.0, resolution_bits=0,
                              range_g=100.0, output_rate_hz=fs)
    out = []
    acc = np.atleast_2d(np.asarray(sim.body_acc_m_s2).T).T
    for j in range(acc.shape[1]):
        sensor = Accelerometer(cfg, input_rate_hz=fs, seed=int(seed) * 7919 + j)
        _, f = sensor.process(sim.t_ns, acc[:, j] + sim.gravity_m_s2)
        out.append(np.asarray(f) - sim.gravity_m_s2)
    return np.stack(out, axis=1)


def _summary(rows, key, macs):
    m = np.array(macs)
    for i in range(m.shape[1]):
        rows.append(dict(key, mode=i + 1, median=float(np.median(m[:, i])),
                         worst=float(np.min(m[:, i])), n=int(m.shape[0])))


def study_accuracy_table(*, speeds_m_s=(2.0, 4.0, 8.0, 16.0), noise_ug_rthz=(1.0, 10.0, 100.0),
                         damping_ratio=0.02, speed_variation=0.2,
                         methods=('paper', 'contact_ls', 'contact_fm'), seeds=(0, 1, 2),
                         scenario='paper_2ms', n_modes=3, grid_points=21, band_factor=1.0,
                         margin_s=1.0):
    """
    Paper-MAC per mode for each method, speed and accelerometer noise density.

    Each drive is simulated once per speed (``bridge_sim``; bridge damping
    ``damping_ratio``, speed varying sinusoidally by ``+/- speed_variation`` over the run,
    smooth road), then seen through ``vehicle_sensor``'s accelerometer with white noise of
    each density (one draw per seed). Coarse frequencies are those of the FE model (each
    method refines them); ``band_factor`` is passed to :func:`estimate_shapes` (default 1,
    the setting for noisy sensors). The run starts and ends ``max(5 m, margin_s v)`` off
    the bridge (see :func:`study_smooth`). Returns rows (dicts) with ``method, speed_m_s,
    noise_ug_rthz, mode, median, worst, n``; :func:`format_table` prints them.
    """
    _, load_scenario, simulate = _sim_modules()
    rows = []
    for v in speeds_m_s:
        off = max(5.0, float(margin_s) * float(v))
        sc = load_scenario(scenario, speed_m_s=float(v), damping_ratio=damping_ratio,
                           speed_variation=speed_variation, approach_m=off, exit_m=off)
        sim = simulate(sc)
        length = sc.bridge.length_m
        pos = np.linspace(0.0, length, grid_points)
        freqs, ref = _reference(sc, n_modes, pos)
        veh = sc.vehicle.axles[0]
        for nd in noise_ug_rthz:
            macs = {m: [] for m in methods}
            for seed in seeds:
                acc = _noisy(sim, nd, seed)
                p = passage_from_simulation(sim, accel_m_s2=acc)
                for m in methods:
                    try:
                        out = estimate_shapes(m, p, veh, freqs, pos, band_factor=band_factor)
                        macs[m].append([paper_mac(out.shapes[i], ref[i])
                                        for i in range(n_modes)])
                    except EstimatorError:
                        macs[m].append([0.0] * n_modes)
            for m in methods:
                _summary(rows, dict(method=m, speed_m_s=float(v), noise_ug_rthz=float(nd)),
                         macs[m])
    return rows


def study_roughness(*, seeds=range(10), speed_m_s=2.0, road_class='A', spacing_m=None,
                    methods=('paper', 'contact_ls', 'fusion', 'residual_ls', 'residual_fm'),
                    fusion_speeds_m_s=(2.0, 2.5, 3.0), scenario='paper_rough_a', n_modes=3,
                    grid_points=21):
    """
    Paper-MAC per mode on rough roads (one road per seed), ideal sensor.

    The test vehicle is two equal sprung masses ``spacing_m`` apart (default
    :func:`recommend_spacing` for the FE frequencies); single-sensor methods use the first.
    ``fusion`` fuses ``contact_ls`` shapes of passages at ``fusion_speeds_m_s`` over the same
    road. ``paper`` is the pipeline's (:func:`paper_pipeline`: automatic peak picking, search
    bands around the FE frequencies where it fails); the others start from the FE
    frequencies. Returns rows with ``method, spacing_m, peaks, mode, median, worst, n``
    (``peaks``: 'auto k/n' = automatic picking worked on k of n roads, or 'given').
    """
    _, load_scenario, simulate = _sim_modules()
    base = load_scenario(scenario, roughness=road_class)
    length = base.bridge.length_m
    pos = np.linspace(0.0, length, grid_points)
    freqs, ref = _reference(base, n_modes, pos)
    if spacing_m is None:
        spacing_m, _ = recommend_spacing(freqs, speed_m_s, min_m=0.5, max_m=4.0)
    axle = base.vehicle.axles[0]
    ax = axle.to_dict() if hasattr(axle, 'to_dict') else dict(as_vehicle(axle)._asdict())
    two = {'axles': [ax, ax], 'offsets_m': [0.0, float(spacing_m)]}
    macs = {m: [] for m in methods}
    auto = 0
    for seed in seeds:
        sc = load_scenario(base, seed=int(seed), speed_m_s=float(speed_m_s), vehicle=two)
        p2 = passage_from_simulation(simulate(sc))
        p1 = p2._replace(accel_m_s2=p2.accel_m_s2[:, 0], chainage_m=p2.chainage_m[:, 0])
        for m in methods:
            if m == 'paper':
                res, picking = paper_pipeline(p1, freqs, pos)
                auto += picking == 'auto'
                macs[m].append([paper_mac(np.asarray(res.modes[i].shape), ref[i])
                                for i in range(n_modes)])
                continue
            if m == 'fusion':
                shapes = []
                for v in fusion_speeds_m_s:
                    pv = passage_from_simulation(simulate(
                        load_scenario(base, seed=int(seed), speed_m_s=float(v))))
                    shapes.append(estimate_shapes('contact_ls', pv, axle, freqs, pos).shapes)
                fused = [fuse_shapes([s[i] for s in shapes]).mean for i in range(n_modes)]
                macs[m].append([paper_mac(fused[i], ref[i]) for i in range(n_modes)])
                continue
            out = estimate_shapes(m, p2 if METHODS[m].signal == 'residual' else p1, axle,
                                  freqs, pos)
            macs[m].append([paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)])
    rows = []
    n = len(macs[methods[0]])
    for m in methods:
        picking = f'auto {auto}/{n}' if m == 'paper' else 'given'
        _summary(rows, dict(method=m, spacing_m=float(spacing_m), peaks=picking), macs[m])
    return rows


def study_smooth(*, speeds_m_s=(2.0, 4.0, 8.0, 16.0), speed_variations=(0.0, 0.2),
                 methods=('paper', 'speed', 'amplification', 'contact', 'contact_ls'),
                 scenario='paper_2ms', n_modes=3, grid_points=21, margin_s=1.0):
    """
    Paper-MAC per mode on a smooth road with an ideal sensor, per speed and speed variation.

    The run starts and ends ``max(5 m, margin_s v)`` off the bridge: the paper baseline
    identifies the vehicle frequency from these margins (with the scenario's 5 m, 0.3 s at
    16 m/s, it cannot, takes bridge mode 1 for the vehicle and loses it: paper-MAC 0.008).
    Rows: ``method, speed_m_s, speed_variation, mode, median, worst, n`` (one drive each, so
    median = worst).
    """
    _, load_scenario, simulate = _sim_modules()
    rows = []
    for var in speed_variations:
        for v in speeds_m_s:
            off = max(5.0, float(margin_s) * float(v))
            sc = load_scenario(scenario, speed_m_s=float(v), speed_variation=float(var),
                               approach_m=off, exit_m=off)
            pos = np.linspace(0.0, sc.bridge.length_m, grid_points)
            freqs, ref = _reference(sc, n_modes, pos)
            p = passage_from_simulation(simulate(sc))
            for m in methods:
                out = estimate_shapes(m, p, sc.vehicle.axles[0], freqs, pos)
                _summary(rows, dict(method=m, speed_m_s=float(v), speed_variation=float(var)),
                         [[paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)]])
    return rows


#: Methods compared with the paper in each study's summary ("ours": the best of them)
OURS = {'smooth': ('contact_ls',), 'rough': ('residual_fm', 'residual_ls', 'fusion'),
        'accuracy': ('contact_fm', 'contact_ls')}


def reproduce_studies(out=None, *, smooth=None, rough=None, accuracy=None):
    """
    Run, print and (with ``out``) write the studies of the methods beyond the paper.

    Called by ``make reproduce`` (``ros2_ws/scripts/reproduce.py``): smooth road per speed
    (and +/- 20 % speed), ISO class A with two sprung masses over 10 roads, and the
    damping / speed / sensor-noise table. Each study gives ``out/methods_<key>.txt`` (all
    rows and the summary "paper's method vs ours", :func:`compare_table`) and
    ``out/methods_<key>.png`` (:func:`comparison_figure`). ``smooth``, ``rough`` and
    ``accuracy`` are keyword arguments of the study functions (e.g. fewer seeds). Returns
    ``{key: rows}``.
    """
    from pathlib import Path
    studies = [
        ('smooth', 'Smooth road, ideal sensor (paper-MAC, FE reference)', study_smooth,
         smooth, ('speed_m_s', 'speed_variation')),
        ('rough', 'ISO 8608 class A, 2 m/s, two sprung masses, one road per seed',
         study_roughness, rough, ()),
        ('accuracy', 'Bridge damping 2 %, speed +/- 20 %, accelerometer noise (ug/rtHz)',
         study_accuracy_table, accuracy, ('speed_m_s', 'noise_ug_rthz')),
    ]
    done = {}
    for key, title, fn, kw, group in studies:
        rows = fn(**(kw or {}))
        done[key] = rows
        text = (f'== methods: {title} ==\n{format_table(rows)}\n\n'
                f"-- paper's method vs ours (ours: best of {', '.join(OURS[key])}) --\n"
                f'{compare_table(rows, group, OURS[key])}\n')
        print(text, flush=True)
        if out is not None:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f'methods_{key}.txt').write_text(text)
            path = Path(out) / f'methods_{key}.png'
            comparison_figure(rows, group, title).savefig(path, dpi=100)
            print(f'  wrote {path}', flush=True)
    return done


def _best_ours(rows, ours):
    """Row of the best of ``ours`` (by median, then worst) among ``rows``, or None."""
    cand = [r for r in rows if r['method'] in ours]
    return max(cand, key=lambda r: (r['median'], r['worst'])) if cand else None


def compare_table(rows, group, ours):
    """
    Summary table of the paper's method vs the best of ``ours``.

    Per case (``group`` keys) and mode: the paper's median and worst beside the best of
    ``ours`` (its name, median, worst).
    """
    cases = {}
    for r in rows:
        cases.setdefault(tuple(r[k] for k in group) + (r['mode'],), []).append(r)
    out = []
    for case, rs in cases.items():
        paper = next((r for r in rs if r['method'] == 'paper'), None)
        best = _best_ours(rs, ours)
        if paper is None or best is None:
            continue
        row = dict(zip(list(group) + ['mode'], case))
        row.update(paper_median=paper['median'], paper_worst=paper['worst'],
                   ours=best['method'], median=best['median'], worst=best['worst'],
                   n=best['n'])
        out.append(row)
    if not out:
        return ''
    keys = [k for k in out[0] if k not in ('median', 'worst', 'n')]
    for r in out:
        r['paper_median'] = f"{r['paper_median']:.4f}"
        r['paper_worst'] = f"{r['paper_worst']:.4f}"
    return format_table(out, keys)


_CASE_LABEL = {'speed_m_s': '{:g} m/s', 'speed_variation': '+/-{:.0%}',
               'noise_ug_rthz': '{:g} ug/rtHz'}


def comparison_figure(rows, group, title):
    """
    Figure "paper's method vs ours": ``1 - paper-MAC`` (log scale; lower is better) per mode.

    One panel per mode; x: the cases (``group`` keys, or the methods when there is no
    group); one line per method through the medians, the worst case dashed.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    modes = sorted({r['mode'] for r in rows})
    methods = list(dict.fromkeys(r['method'] for r in rows))
    cases = list(dict.fromkeys(tuple(r[k] for k in group) for r in rows)) if group else [()]
    fig = Figure(figsize=(max(6.0, 1.1 * len(cases) + 3.0), 2.4 * len(modes) + 0.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(modes), 1, squeeze=False)[:, 0]
    floor = 1e-6

    def err(v):
        return max(1.0 - v, floor)
    for ax, mode in zip(axes, modes):
        for j, m in enumerate(methods):
            sel = {tuple(r[k] for k in group): r for r in rows
                   if r['mode'] == mode and r['method'] == m}
            style = dict(color='k', lw=2.0) if m == 'paper' else dict(color=f'C{j}', lw=1.2)
            if group:
                xs = [i for i, c in enumerate(cases) if c in sel]
                med = [err(sel[cases[i]]['median']) for i in xs]
                worst = [err(sel[cases[i]]['worst']) for i in xs]
                ax.semilogy(xs, med, 'o-', ms=3.5, label=m, **style)
                if any(sel[cases[i]]['n'] > 1 for i in xs):
                    ax.semilogy(xs, worst, 'v--', ms=3.0, alpha=0.6, **style)
            else:
                r = sel.get(())
                if r is not None:
                    ax.bar(j, err(r['median']), color=style['color'], label=m)
                    ax.plot([j], [err(r['worst'])], 'v', color='k', ms=5)
        if group:
            ax.set_xticks(range(len(cases)))
            ax.set_xticklabels(['\n'.join(_CASE_LABEL.get(k, k + ' {:g}').format(c)
                                          for k, c in zip(group, cs)) for cs in cases],
                               fontsize=7)
        else:
            ax.set_xticks(range(len(methods)))
            ax.set_xticklabels(methods, fontsize=7)
            ax.set_yscale('log')
        ax.set_ylim(floor / 2, 2.0)
        ax.axhline(1e-3, color='0.6', lw=0.6, ls=':')
        ax.set_ylabel(f'mode {mode}: 1 - MAC')
        ax.legend(fontsize=6, ncol=3, loc='best')
    axes[0].set_title(f"{title}\npaper's method (black) vs ours; dashed / v: worst case",
                      fontsize=9)
    fig.tight_layout()
    return fig


def format_table(rows, keys=None):
    """Plain-text table of study rows (one line per row; MAC to 4 decimals)."""
    if not rows:
        return ''
    keys = keys or [k for k in rows[0] if k not in ('median', 'worst', 'n')]
    head = keys + ['median', 'worst', 'n']
    cells = [[(f'{r[k]:.4f}' if k in ('median', 'worst') else
               (f'{r[k]:g}' if isinstance(r[k], float) else str(r[k]))) for k in head]
             for r in rows]
    width = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    lines = ['  '.join(h.rjust(w) for h, w in zip(head, width))]
    lines += ['  '.join(c.rjust(w) for c, w in zip(row, width)) for row in cells]
    return '\n'.join(lines)
