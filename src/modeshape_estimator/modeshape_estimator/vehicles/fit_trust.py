"""
Trust of a model-based two-axle fit: each shape's SNR and two independent estimates of it.

Why
---
The fit's relative residual in a mode's band (:class:`~.model_fit.ModeFit`) says how much of
the band the model explains, not how good the shape is: on an ISO class A road the road's
residue left after the wheels' cancellation fills the band (residual ~0.99) while the shape
is within MAC 0.98 of the FE one, since that residue lies off the mode's lobe. What bounds
a shape's error is the disturbance where the shape's information lies, and the
disagreement of two estimates whose errors are independent. The residual is reported, not
judged.

How
---
With the fitted mode's history ``r(t)`` fixed (its frequency, damping and the forcing of its
shape by the measured wheel forces, :mod:`.modal_model`), the deck under the wheels is
linear in the shape coefficients, so a shape is one linear least-squares solve over any
part of the data. A shape term ``sin(a pi v t / L)`` crossed at speed ``v`` moves the mode's
carrier ``f`` into two sidebands ``f +/- a v / (2 L)``; with ``K`` terms and the crossing's
window (``T`` on the deck, main lobe ``2 / T``) the shape lies in the lobe
``|f' - f| <= K v / (2 L) + 2 / T`` (:func:`lobe_half_width_hz`).

* **SNR** (``snr_db``): the fitted mode's energy in its lobe over the fit's residual there
  (the fit's signal, both wheels or their road-cancelled difference, while a wheel is on
  the deck), the residual scaled to an unbiased noise estimate by ``n / (n - K - 2)``
  (``n = 2 B T`` independent samples in the lobe, ``B`` its width, ``K + 2`` fitted
  parameters). ``K`` coefficients fitted to ``n`` samples at power ratio ``S`` err by
  ``|dc|^2 / |c|^2 = X / (n S)``, ``X`` chi-square with ``K`` degrees of freedom; the
  Eq. 39 MAC ``cos theta >= m`` (the user's target, :data:`SHAPE_MAC_TARGET`) allows
  ``tan^2 theta = (1 - m^2) / m^2``, so the least SNR is ``chi2_K(p) m^2 / (n (1 - m^2))``
  for the target met with probability ``p`` (:data:`CONFIDENCE`; :func:`least_snr`,
  ``least_snr_db``).
* **band halves** (``band_agreement``): the shape solved from the fit's signal in the band
  below the loaded frequency and from the band above it (:func:`_split_shapes`). Each half
  holds one sideband of every term, so the whole shape, while a stationary disturbance
  (road residue, sensor noise) is uncorrelated between disjoint frequency bands. Two
  estimates with independent errors of equal size, each from half of the data, differ by
  ``2 theta`` when the estimate from all of it is ``theta`` off (each errs
  ``sqrt(2) theta``; their errors add in quadrature), so the target needs them to agree to
  ``cos 2 theta = 2 m^2 - 1`` (:func:`agreement_limit`). (The front wheel alone against the
  rear one is no such pair: each alone leaves the shape ill-determined, MAC ~0.9 between
  them for a shape within 0.999 of the FE one on a smooth road, and on a road the two
  share its profile.)

Either below its limit makes the mode not trusted; so do the fit's condition number and
frequency error (:data:`FIT_TRUST`; the fit's own standard error, ``band_frequency_std_hz``,
takes its residual as white over the whole band, while the frequency's information lies in
the lobe: ``frequency_std_hz`` is the Cramer-Rao bound of a carrier at the lobe's SNR ``S``
over ``B`` and ``T``, ``sqrt(3 / (2 pi^2 S B T^3))``), a timing offset that was not corrected
(:mod:`.timing`) and a clipped accelerometer. Neither check catches an error that both
halves share and the residual does not show (a bias, e.g. a delay the timing check did not
correct). No rclpy here.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Optional, Sequence

import numpy as np

from scipy import stats

from ..reference import paper_mac
from .contact import wheel_forces_n
from .modal_model import band_gain, BandOperator, modal_response, sine_basis

__all__ = ['agreement_limit', 'CONFIDENCE', 'FIT_TRUST', 'fit_trust', 'least_snr',
           'lobe_half_width_hz', 'mode_checks', 'ModeChecks', 'SHAPE_MAC_TARGET',
           'top_snr_db']

#: Eq. 39 MAC against the true shape that a trusted mode is to reach (the least of the
#: issue's median targets: mode 3 of the truck on class A roads)
SHAPE_MAC_TARGET = 0.95
#: Probability with which a mode at the least SNR reaches the target (:func:`least_snr`)
CONFIDENCE = 0.95
#: Limits of a trusted fitted mode kept from the fit itself: condition number of the
#: scaled Jacobian, frequency standard error as a fraction of the frequency
FIT_TRUST = {'condition': 1e4, 'frequency_std': 0.01}
#: Largest damping ratio the shape solve's oscillator takes (the fit's own limit)
_ZETA_LIMIT = 0.5
#: Low-pass of the forcing, in upper band edges (as the fit's, :mod:`.model_fit`)
_FORCING_EDGE = 1.25


def agreement_limit(target: float = SHAPE_MAC_TARGET) -> float:
    """
    Return the least MAC between two half-data estimates for a target MAC (module notes).

    Parameters
    ----------
    target : float
        Eq. 39 MAC ``cos theta`` the estimate from all the data is to reach, in (0, 1].

    Returns
    -------
    float
        ``cos 2 theta = 2 target^2 - 1``.

    """
    return 2.0 * float(target) ** 2 - 1.0


class ModeChecks(NamedTuple):
    """What :func:`mode_checks` returns for one mode."""

    band_agreement: float               # MAC lower vs upper band half
    snr_db: float                       # fitted mode over its residual in its lobe, dB
    least_snr_db: float                 # the least for the target (:func:`least_snr`), dB
    frequency_std_hz: float             # the frequency's error at that SNR (Cramer-Rao), Hz


class _Record(NamedTuple):
    fs: float
    x: np.ndarray           # (2, N) chainages
    force: np.ndarray       # (2, N) wheel forces, N
    contact: np.ndarray     # (2, N) contact accelerations, m/s^2
    length: float
    advance: Optional[float]


def _record(streams: Any, vehicle: Any, contact_m_s2: np.ndarray, gravity_m_s2: float,
            cancel_road: bool) -> _Record:
    force = wheel_forces_n(streams.body_accel_m_s2, streams.body_positions_m, streams.fs_hz,
                           vehicle, axle_accel_m_s2=streams.axle_accel_m_s2,
                           gravity_m_s2=gravity_m_s2)
    x = np.asarray(streams.chainage_m, dtype=np.float64)
    advance = None
    if cancel_road:          # as the fit's: the wheelbase at the record's mean speed
        duration = (x.shape[0] - 1) / float(streams.fs_hz)
        advance = abs(float(np.median(x[:, 0] - x[:, 1]))) * duration / (x[-1, 0] - x[0, 0])
    return _Record(float(streams.fs_hz), x.T, np.asarray(force, dtype=np.float64).T,
                   np.asarray(contact_m_s2, dtype=np.float64).T,
                   float(streams.bridge_length_m), advance)


def _columns(rec: _Record, fit: Any, op: BandOperator) -> tuple:
    """Band-limited deck accelerations of each shape term with the fit's history fixed."""
    size = len(fit.coefficients)
    basis = sine_basis(rec.x, rec.length, size)                         # (K, 2, N)
    psi = np.einsum('k,kjn->jn', fit.coefficients, basis)
    g = np.sum(psi * rec.force, axis=0)
    g = op.inverse(op.spectrum(g) * band_gain(op.f_hz, 0.0, _FORCING_EDGE * fit.band_hz[1]))
    zeta = min(max(float(fit.damping_ratio), -_ZETA_LIMIT), _ZETA_LIMIT)
    r = modal_response(g, 2.0 * np.pi * float(fit.frequency_hz), zeta, 1.0 / rec.fs)
    return basis * r, psi


def _solve(cols: np.ndarray, target: np.ndarray) -> np.ndarray:
    a = cols.reshape(cols.shape[0], -1).T
    return np.linalg.lstsq(a, target.ravel(), rcond=None)[0]


def _split_shapes(rec: _Record, fit: Any, positions_m: Any) -> tuple:
    """
    Return the shapes of one fitted mode from its band below and above the mode (notes).

    Parameters
    ----------
    rec : _Record
        The wheels' forces and contact accelerations (:func:`mode_checks` builds it).
    fit : ModeFit
        The fitted mode (frequency, damping, shape coefficients, band).
    positions_m : array_like
        Chainages of the shapes, m.

    Returns
    -------
    (ndarray, ndarray)
        ``psi`` at ``positions_m`` from the band's part below the loaded frequency and
        from the part above it (the fit's signal: both wheels, or their road-cancelled
        difference).

    """
    n = rec.x.shape[1]
    lo, hi = fit.band_hz
    mid = float(fit.loaded_frequency_hz)
    at = sine_basis(np.asarray(positions_m, dtype=np.float64), rec.length,
                    len(fit.coefficients)).T
    out = []
    for band in ((lo, mid), (mid, hi)):
        op = BandOperator(n, rec.fs, *band)
        cols, _ = _columns(rec, fit, op)
        model = op.accel(cols, advance_s=rec.advance)
        target = op.inverse(op.spectrum(rec.contact) * op.gain, advance_s=rec.advance)
        out.append(at @ _solve(model, target))
    return tuple(out)


def lobe_half_width_hz(size: int, speed_m_s: float, length_m: float, on_s: float) -> float:
    """
    Return the half-width of a mode's lobe in the contact signal, Hz.

    ``size`` shape terms crossed at ``speed_m_s`` put sidebands up to ``size v / (2 L)``
    either side of the carrier, and the crossing's window (``on_s`` long) widens each by its
    main lobe, ``2 / on_s``.
    """
    return size * speed_m_s / (2.0 * length_m) + 2.0 / on_s


def least_snr(size: int, half_width_hz: float, on_s: float,
              target: float = SHAPE_MAC_TARGET, confidence: float = CONFIDENCE) -> float:
    """
    Return the least lobe SNR (power ratio) at which ``size`` coefficients reach ``target``.

    A least-squares fit of ``K`` coefficients to ``n = 2 B T`` independent samples (band
    ``B = 2 half_width_hz``, ``T = on_s``) at signal-to-noise power ratio ``S`` errs by
    ``|dc|^2 / |c|^2 = X / (n S)``, ``X`` chi-square with ``K`` degrees of freedom (mean
    ``K``); the Eq. 39 MAC ``cos theta >= target`` allows ``tan^2 theta = (1 - target^2) /
    target^2``. The least SNR meets it with probability ``confidence``:
    ``chi2_K(confidence) / (n tan^2 theta)``.
    """
    allowed = (1.0 - target ** 2) / target ** 2
    return float(stats.chi2.ppf(confidence, size)) / (2.0 * (2.0 * half_width_hz) * on_s
                                                      * allowed)


def _on_deck(rec: _Record) -> np.ndarray:
    """Return the samples of the fit's signal that hold a wheel on the deck."""
    on = np.any((rec.x >= 0.0) & (rec.x <= rec.length), axis=0)
    if rec.advance is not None:      # the rear wheel's record advance_s later is used too
        lag = int(round(rec.advance * rec.fs))
        on = on | np.r_[on[lag:], np.zeros(lag, bool)]
    return on


def _snr(rec: _Record, fit: Any) -> tuple:
    """Lobe SNR of the fitted mode over its residual on the deck, and the least (notes)."""
    n = rec.x.shape[1]
    op = BandOperator(n, rec.fs, *fit.band_hz)
    cols, _ = _columns(rec, fit, op)
    model = op.accel(np.einsum('k,kjn->jn', fit.coefficients, cols), advance_s=rec.advance)
    target = op.inverse(op.spectrum(rec.contact) * op.gain, advance_s=rec.advance)
    on = _on_deck(rec)
    on_s = on.sum() / rec.fs
    speed = (rec.length + abs(float(np.median(rec.x[0] - rec.x[1])))) / on_s
    size = len(fit.coefficients)
    half = lobe_half_width_hz(size, speed, rec.length, on_s)
    least = least_snr(size, half, on_s)
    # independent samples in the lobe, less the fitted parameters (shape, frequency, damping)
    samples = 2.0 * (2.0 * half) * on_s
    dof = samples - (size + 2)
    f = np.fft.rfftfreq(n, 1.0 / rec.fs)
    lobe = np.abs(f - float(fit.loaded_frequency_hz)) <= half

    def energy(x):
        return float(np.sum(np.abs(np.fft.rfft(np.where(on, x, 0.0), axis=-1)[..., lobe]) ** 2))
    power, rest = energy(model), energy(target - model)
    snr = 0.0 if dof <= 0 or not power > 0 else (
        power / (rest * samples / dof) if rest > 0 else np.inf)
    # Cramer-Rao: a carrier at power ratio S in a band B over T, sqrt(3 / (2 pi^2 S B T^3))
    std = float(np.sqrt(3.0 / (2.0 * np.pi ** 2 * max(snr, 1e-300) * 2.0 * half * on_s ** 3)))
    return snr, least, std


def mode_checks(streams: Any, vehicle: Any, est: Any, positions_m: Any, *,
                gravity_m_s2: float = 9.81, cancel_road: bool = False) -> tuple:
    """
    Return the :class:`ModeChecks` of every mode of a model-based estimate (module notes).

    Parameters
    ----------
    streams : WheelStreams
        The accelerometers the fit was made on (timing corrected, if it was).
    vehicle : TwoAxleParams, mapping or TwoAxleVehicle-like
        The vehicle model.
    est : TwoAxleEstimate
        The estimate (``method='model'``: its ``fits`` and ``contact_m_s2``).
    positions_m : array_like
        Chainages of the shapes, m.
    gravity_m_s2 : float
        Gravity of the static wheel loads, m/s^2.
    cancel_road : bool
        Whether the fit was made on the front minus the rear wheel.

    Returns
    -------
    tuple of ModeChecks

    """
    rec = _record(streams, vehicle, est.contact_m_s2, gravity_m_s2, cancel_road)
    out = []
    for fit in est.fits:
        band = paper_mac(*_split_shapes(rec, fit, positions_m))
        snr, least, std = _snr(rec, fit)
        out.append(ModeChecks(band, 10.0 * np.log10(max(snr, 1e-30)), 10.0 * np.log10(least),
                              std))
    return tuple(out)


def top_snr_db(streams: Any, vehicle: Any, est: Any, *, gravity_m_s2: float = 9.81,
               cancel_road: bool = False) -> float:
    """
    Return the lobe SNR of an estimate's top mode, dB (module notes; as :func:`mode_checks`).

    The mark of the timing on a road-cancelled fit (:func:`~.timing.timing_offset`): the
    road's residue fills the band, so the band's residual hardly moves with the timing,
    while the mode's lobe, where its phase against the odometry tells, does.
    """
    rec = _record(streams, vehicle, est.contact_m_s2, gravity_m_s2, cancel_road)
    return 10.0 * np.log10(max(_snr(rec, est.fits[-1])[0], 1e-30))


def _finite(x):
    return float(x) if x is not None and np.isfinite(x) else None


def fit_trust(fit: Any, checks: Optional[ModeChecks] = None, timing: Any = None,
              clipped: Sequence[str] = ()) -> dict:
    """
    Return the trust mapping of one fitted mode (the result's ``trust``).

    Parameters
    ----------
    fit : ModeFit
        The fitted mode.
    checks : ModeChecks, optional
        Its SNR and band-halves agreement (:func:`mode_checks`; None: not judged on them),
        against their limits for :data:`SHAPE_MAC_TARGET`.
    timing : TimingCheck, optional
        The record's timing (:func:`~.timing.timing_offset`): an offset that was not
        corrected (``corrected`` False, beyond half a sample) makes the mode not trusted;
        a corrected one is said in the reason.
    clipped : sequence of str
        Accelerometers that saturated: any makes the mode not trusted.

    Returns
    -------
    dict
        ``trusted``, ``reason``, the fit's ``residual``, ``condition``,
        ``frequency_std_hz``, ``damping_ratio``, the checks'
        ``band_agreement``, ``agreement_limit``, ``snr_db``, the timing's
        ``timing_offset_s`` / ``timing_corrected`` and ``saturated``.

    """
    target = SHAPE_MAC_TARGET
    limit = agreement_limit(target)
    bad = []
    std = fit.frequency_std_hz if checks is None else checks.frequency_std_hz
    if not (fit.condition < FIT_TRUST['condition']
            and std < FIT_TRUST['frequency_std'] * fit.frequency_hz):
        bad.append(f'model fit: condition {fit.condition:.3g} (< {FIT_TRUST["condition"]:g}) '
                   f'or frequency error {std:.3g} Hz '
                   f'(< {FIT_TRUST["frequency_std"]:g} f) out of limits')
    if checks is not None:
        if not checks.snr_db >= checks.least_snr_db:
            bad.append(f'SNR {checks.snr_db:.3g} dB of the mode over its residual in its lobe '
                       f'(>= {checks.least_snr_db:.3g} dB for MAC {target:g})')
        if not checks.band_agreement >= limit:
            bad.append(f'band halves disagree: MAC {checks.band_agreement:.3g} between the '
                       f'shapes below and above the mode (>= {limit:.3g} for MAC {target:g} '
                       f'to the true shape)')
    corrected = bool(timing is not None and getattr(timing, 'corrected', False))
    if timing is not None and not timing.consistent and not corrected:
        bad.append(f'timing: the fit prefers the accelerometers {timing.offset_s * 1e3:.3g} '
                   f'ms later than their stamps ({timing.offset_samples:.2g} samples, beyond '
                   f'the check\'s reach; set imu_delay_s to the sensor\'s delay)')
    if clipped:
        bad.append(f'saturated: accelerometer(s) {", ".join(clipped)} clipped at their '
                   f'range, the wheel forces and contact accelerations are wrong there')
    reason = '; '.join(bad) if bad else (
        'model fit: condition and frequency error within limits' + ('' if checks is None else (
            f'; SNR {checks.snr_db:.3g} dB (>= {checks.least_snr_db:.3g}) and band halves '
            f'agree (MAC {checks.band_agreement:.3g} >= {limit:.3g}) for MAC {target:g}')))
    if corrected:
        reason += (f'; accelerometer timing corrected by {timing.offset_s * 1e3:.3g} ms '
                   f'against the odometry; set imu_delay_s={timing.offset_s:.4g}')
    return {'trusted': not bad, 'reason': reason, 'residual': _finite(fit.residual),
            'condition': _finite(fit.condition),
            'frequency_std_hz': _finite(std),
            'band_frequency_std_hz': _finite(fit.frequency_std_hz),
            'damping_ratio': _finite(fit.damping_ratio),
            'band_agreement': None if checks is None else _finite(checks.band_agreement),
            'agreement_limit': limit,
            'snr_db': None if checks is None else _finite(checks.snr_db),
            'least_snr_db': None if checks is None else _finite(checks.least_snr_db),
            'timing_offset_s': None if timing is None else _finite(timing.offset_s),
            'timing_corrected': corrected, 'saturated': list(clipped)}
