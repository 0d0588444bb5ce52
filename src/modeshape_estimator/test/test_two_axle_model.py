"""
Model-based two-axle estimate against closed forms: the oscillator step and a synthetic record.

The synthetic records are made from the modal equations themselves, solved by an
independent integrator (``scipy.integrate.solve_ivp``, DOP853, tolerance 1e-12), with a
known frequency, damping ratio and mass-normalised shape, two wheels at constant speed and
wheel forces with a dynamic part; the deck acceleration under each wheel follows by the
chain rule. The shapes have zero slope at both supports (``sin(a x) - sin(3 a x) / 3``-like
pairs), so the contact acceleration is continuous when a wheel rolls on or off: the record
is then smooth enough for the fit to be compared with the truth to ~1e-6. One mode per
record, except for the record of both modes whose bands each hold the other mode's forced
response: the modes fitted before are taken from each later band, a higher mode's response
in a lower band is left in its residual.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modeshape_estimator.errors import ConfigError
from modeshape_estimator.vehicles.modal_model import (BandOperator, modal_response,
                                                      sine_basis)
from modeshape_estimator.vehicles.model_fit import (band_edges_hz, basis_size, fit_modes,
                                                    shape_at, WheelRecord)

LENGTH, SPEED, WHEELBASE, FS = 30.0, 4.0, 4.0, 1000.0
#: (frequency Hz, damping ratio, sine coefficients of psi in kg^-1/2) of the two modes
MODES = ((3.8, 0.01, {1: 8e-3, 3: -8e-3 / 3}), (15.3, 0.02, {2: 6e-3, 4: -3e-3}))


def _psi(coef, x, order=0):
    """Return psi or its derivative of ``order`` along the deck (zero off it)."""
    on = (x >= 0) & (x <= LENGTH)
    out = np.zeros_like(x)
    for a, c in coef.items():
        k = a * np.pi / LENGTH
        out += c * k ** order * [np.sin, np.cos, lambda z: -np.sin(z)][order](k * x)
    return np.where(on, out, 0.0)


#: Dynamic wheel forces of the records: (front N, rear N, Hz, phase rad) per tone
TONES = ((600.0, 600.0, 2.1, 0.0), (250.0, -150.0, 7.3, 0.4))


def _synthetic(modes=MODES, tones=TONES):
    t = np.arange(0.0, (LENGTH + WHEELBASE + 10.0) / SPEED, 1.0 / FS)
    x = np.stack([SPEED * t - 5.0, SPEED * t - 5.0 - WHEELBASE], axis=1)

    def p_of(tt):
        tt = np.asarray(tt)[..., None]
        return np.array([5.0e4, 4.0e4]) + sum(
            np.array([front, rear]) * np.sin(2 * np.pi * f_hz * tt + phase)
            for front, rear, f_hz, phase in tones)

    force = p_of(t)

    acc = np.zeros_like(x)

    for f_hz, zeta, coef in modes:
        w = 2 * np.pi * f_hz

        def g(tt):
            xx = np.array([SPEED * tt - 5.0, SPEED * tt - 5.0 - WHEELBASE])
            return float(np.sum(_psi(coef, xx) * p_of(tt)))

        sol = solve_ivp(lambda tt, s: [s[1], -w * w * s[0] - 2 * zeta * w * s[1] - g(tt)],
                        (t[0], t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-16,
                        method='DOP853', max_step=0.01)
        r, rd = sol.y
        gt = np.sum(_psi(coef, x) * force, axis=1)
        rdd = -w * w * r - 2 * zeta * w * rd - gt
        for j in range(2):
            acc[:, j] += (_psi(coef, x[:, j], 2) * SPEED ** 2 * r
                          + 2 * _psi(coef, x[:, j], 1) * SPEED * rd
                          + _psi(coef, x[:, j]) * rdd)
    return WheelRecord(FS, x, force, acc, LENGTH)


@pytest.fixture(scope='module')
def records():
    return [_synthetic((m,)) for m in MODES]


def test_oscillator_step_is_fourth_order():
    # the cubic-forcing step against a tight ODE solve; halving the step divides the
    # error by 2^4 (fourth order), and at 1 kHz it is below 1e-8
    w, zeta = 2 * np.pi * 3.8, 0.02

    def g(t):
        return np.where(t > 0, np.sin(0.7 * t) + 0.3 * np.cos(5.0 * t) * t, 0.0)

    errors = []
    for dt in (1 / 40.0, 1 / 80.0, 1e-3):
        t = np.arange(0.0, 5.0, dt)
        ref = solve_ivp(lambda tt, s: [s[1], -w * w * s[0] - 2 * zeta * w * s[1] - g(tt)],
                        (0.0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-15,
                        method='DOP853').y[0]
        r = modal_response(g(t), w, zeta, dt)
        errors.append(np.max(np.abs(r - ref)) / np.max(np.abs(ref)))
    assert 10.0 < errors[0] / errors[1] < 24.0
    assert errors[2] < 1e-8


def test_band_operator_differentiates_a_tone():
    # the second derivative of a tone is -(2 pi f)^2 times it: exact inside the band, and
    # a tone outside the band keeps the edge's Butterworth gain, (20 / 60)^16. The record
    # is mirrored about half a sample past each end, so a tone even about those points is
    # its own extension
    fs, n = 200.0, 4000
    t = (np.arange(n) + 0.5) / fs
    op = BandOperator(n, fs, 2.0, 20.0)
    x = np.cos(2 * np.pi * 5.0 * t)
    assert np.allclose(op.accel(x), -(2 * np.pi * 5.0) ** 2 * x, rtol=0, atol=1e-9)
    y = np.cos(2 * np.pi * 60.0 * t)
    assert np.allclose(op.band(y), y / np.sqrt(1.0 + 3.0 ** 32), rtol=0, atol=1e-12)


def _errors(records, factor, **kw):
    """
    Fit each mode from its own record; (frequency, damping, shape) errors per mode.

    A record holds one mode: the others' fits have nothing to take from its band.
    """
    pos = np.linspace(0.0, LENGTH, 21)
    loaded = [f * factor for f, _, _ in MODES]
    starts = [np.sin((i + 1) * np.pi * pos / LENGTH) for i in range(len(MODES))]
    out = []
    for k, (rec, (f_hz, zeta, coef)) in enumerate(zip(records, MODES)):
        # mode k + 1 in its band among the modes' (start) frequencies
        fit = fit_modes(rec, loaded, starts, pos, subtract_fitted=False, **kw)[k]
        truth = _psi(coef, pos)
        est = shape_at(fit, pos, LENGTH)
        est *= np.sign(np.sum(est * truth))
        out.append((abs(fit.frequency_hz / f_hz - 1.0), abs(fit.damping_ratio - zeta),
                    np.max(np.abs(est - truth)) / np.max(np.abs(truth)), fit.residual))
    return np.array(out)


def test_synthetic_record_is_recovered(records):
    # fitted at the record's own rate from 0.5 % off (the scan kept within that: its
    # undamped start model is what a 1 % damped mode is fitted from): frequency and
    # damping to ~1e-6, shape at 21 points to ~1e-5 of its peak
    err = _errors(records, 1.005, rate_per_edge=np.inf, search=0.005)
    assert np.all(err[:, 0] < 1e-6) and np.all(err[:, 1] < 1e-6)
    assert np.all(err[:, 2] < 1e-5) and np.all(err[:, 3] < 1e-4)


def test_synthetic_record_at_the_default_rate(records):
    # the default rates (integration at 7, fit at 3 or more samples per upper band edge):
    # the forcing's cubic interpolation (~1e-3 at the band edge), its anti-aliasing and the
    # decimation together are budgeted at 3e-3 in frequency, damping and shape, a third
    # of the 1 % frequency target
    err = _errors(records, 0.995, search=0.005)
    assert np.all(err[:, :3] < 3e-3)


#: Forces of the two-mode record: a tone near mode 1 and one inside mode 2's band (11 Hz,
#: between the two modes: it drives mode 1 there, off resonance, about as much as mode 2)
OVERLAP_TONES = ((600.0, 600.0, 3.4, 0.0), (250.0, -150.0, 11.0, 0.4))


def _band_rms(rec, band):
    """RMS of a record's contact accelerations in one fitted band (the fit's own gain)."""
    from modeshape_estimator.vehicles.model_fit import _Band, _Spectra
    return float(np.sqrt(np.mean(_Band(_Spectra(rec, 1, None, 1), band, 1, np.inf).target ** 2)))


def test_a_lower_mode_inside_a_higher_band_is_taken_out_first():
    # both modes in one record (superposed: the modal equations are linear), mode 1's
    # forced response about as large as mode 2's in mode 2's band. With the modes fitted
    # before taken from each band's target, mode 2 is held to the default-rate budget
    # (3e-3) plus what the first fit passes on: mode 2's own response inside mode 1's band,
    # left in that band's residual (``leak``), times mode 1's share of mode 2's band.
    # Without it, mode 1's response is fitted as part of mode 2: its shape is biased
    pos = np.linspace(0.0, LENGTH, 21)
    alone = [_synthetic((m,), OVERLAP_TONES) for m in MODES]
    both = alone[0]._replace(contact_m_s2=alone[0].contact_m_s2 + alone[1].contact_m_s2)
    loaded = [f * 0.995 for f, _, _ in MODES]
    bands = band_edges_hz(loaded)
    share = _band_rms(alone[0], bands[1]) / _band_rms(alone[1], bands[1])
    leak = _band_rms(alone[1], bands[0]) / _band_rms(alone[0], bands[0])
    assert share > 0.5 and leak < 0.02, (share, leak)
    starts = [np.sin((i + 1) * np.pi * pos / LENGTH) for i in range(len(MODES))]
    truth = _psi(MODES[1][2], pos)
    errors, firsts = [], []
    for subtract in (True, False):
        first, fit = fit_modes(both, loaded, starts, pos, search=0.005,
                               subtract_fitted=subtract)
        est = shape_at(fit, pos, LENGTH)
        est *= np.sign(np.sum(est * truth))
        errors.append((abs(fit.frequency_hz / MODES[1][0] - 1.0),
                       np.max(np.abs(est - truth)) / np.max(np.abs(truth))))
        firsts.append(first.coefficients)
    budget = 3e-3 + 2.0 * leak * share
    assert errors[0][0] < budget and errors[0][1] < budget, (errors, budget)
    assert errors[1][1] > 3.0 * budget, (errors, budget)
    assert np.array_equal(firsts[0], firsts[1])      # the first mode has nothing to take


def test_bands_and_basis_size():
    edges = band_edges_hz([4.0, 16.0, 36.0])
    assert edges[0] == pytest.approx((2.0, 8.0))
    assert edges[1] == pytest.approx((8.0, 24.0))
    assert edges[2][0] == pytest.approx(24.0) and edges[2][1] == pytest.approx(36 * 1.5 ** 0.5)
    # a sideband a v / (2 L) must stay inside the band: 2 L D / v terms at most
    assert basis_size(1, 4.0, (2.0, 8.0), 60.0, 30.0) == 2     # 2 * 30 * 2 / 60
    assert basis_size(1, 4.0, (2.0, 8.0), 2.0, 30.0) == 4      # capped at 2 n + 2
    assert basis_size(3, 36.0, (35.0, 37.0), 60.0, 30.0) == 3  # never below n
    assert np.allclose(sine_basis(np.array([-1.0, 15.0, 31.0]), 30.0, 1)[0], [0, 1, 0])


def test_bad_input(records):
    record = records[0]
    pos = np.linspace(0.0, LENGTH, 21)
    starts = [np.sin(np.pi * pos / LENGTH)]
    with pytest.raises(ConfigError, match='ascending'):
        fit_modes(record, [-1.0], starts, pos)
    with pytest.raises(ConfigError, match='search'):
        fit_modes(record, [3.8], starts, pos, search=0.9)
    with pytest.raises(ConfigError, match='start_shapes'):
        fit_modes(record, [3.8, 15.3], starts, pos)
    cut = record._replace(chainage_m=record.chainage_m[2000:],
                          force_n=record.force_n[2000:],
                          contact_m_s2=record.contact_m_s2[2000:])
    with pytest.raises(ConfigError, match='whole crossing'):
        fit_modes(cut, [3.8], starts, pos)


def test_modal_response_is_linear_and_row_by_row():
    # the oscillator is linear: the response of a sum is the sum of the responses, and each
    # row of a stack of forcings is its own history
    rng = np.random.default_rng(1)
    g = rng.normal(size=(3, 2, 400))
    w, zeta, dt = 2 * np.pi * 3.8, 0.02, 0.01
    stacked = modal_response(g, w, zeta, dt)
    assert stacked.shape == g.shape and np.all(stacked[..., 0] == 0.0)
    assert np.allclose(stacked[1, 0], modal_response(g[1, 0], w, zeta, dt), rtol=0, atol=1e-14)
    mix = modal_response(2.0 * g[0] - 0.5 * g[2], w, zeta, dt)
    assert np.allclose(mix, 2.0 * stacked[0] - 0.5 * stacked[2], rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match='2 samples'):
        modal_response(np.ones(1), w, zeta, dt)


def test_sine_basis_is_the_sines():
    x = np.linspace(-2.0, 32.0, 3401)
    k = np.arange(1, 13)[:, None]
    truth = np.where((x >= 0) & (x <= 30.0), np.sin(k * np.pi * np.clip(x, 0, 30.0) / 30.0), 0)
    assert np.allclose(sine_basis(x, 30.0, 12), truth, rtol=0, atol=1e-12)
    assert sine_basis(x, 30.0, 0).shape == (0, x.size)


@pytest.mark.parametrize('multiple, factor', [(6, 6), (1, 4)])
def test_band_records_at_a_lower_rate_are_the_samples(multiple, factor):
    # a smooth record that starts and ends at rest (a windowed tone far below the lower
    # rate's Nyquist frequency), read at every factor-th sample from the spectrum's lowest
    # bins (a transform length that the factor divides) or in time (one it does not): the
    # same as taking every factor-th sample
    from modeshape_estimator.vehicles.model_fit import _Spectra
    n, fs = 6001, 600.0
    t = np.arange(n) / fs
    tone = np.sin(np.pi * t / t[-1]) ** 4 * np.cos(2 * np.pi * 7.0 * t)
    x = np.stack([np.linspace(-5.0, 40.0, n)] * 2, axis=1)
    rec = WheelRecord(fs, x, np.ones((n, 2)), np.stack([tone, -tone], axis=1), 30.0)
    spec = _Spectra(rec, 2, None, multiple)
    assert spec.op.nfft >= 2 * n and (spec.op.nfft % factor == 0) == (multiple == factor)
    out = spec.decimated(spec.contact, factor)
    assert out.shape == (2, -(-n // factor))
    assert np.allclose(out, np.stack([tone, -tone])[:, ::factor], rtol=0, atol=1e-9)
