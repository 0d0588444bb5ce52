"""
The step fit (``amplitude_steps``, :mod:`modeshape_estimator.events`) on closed-form records.

Record: ``sum_n A_n sin(n pi x / L) Re{Q_n(t) exp(i w_n t)}`` plus the vehicle's own tone,
at 2 m/s over 30 m. At each step time ``t_s`` every mode's ``Q_n`` gains free vibration
that starts from zero displacement (the leaving vehicle's kick is a velocity):
``Q_n += i r_n exp(-i w_n t_s)``, so the record stays continuous (a vehicle leaving a
real deck does not make the acceleration jump). Truth: ``sin(n pi x / L)`` and the step
times.
"""
import numpy as np
import pytest

from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import simply_supported_reference

NS = 1_000_000_000
L = 30.0
V = 2.0
FREQS = (3.83, 15.3, 34.4)
STEP_TIME_TOL_S = 0.05         # the band of mode 1 is ~1 Hz wide: steps smeared over ~1 s


def stepped_drive(amps, steps, *, fs=1000.0, margin_m=5.0):
    """Closed-form passage; ``steps`` = [(t_s after entry, (r_1, r_2, r_3)), ...]."""
    t = np.arange(-margin_m / V, (L + margin_m) / V, 1.0 / fs)
    x = V * t
    on = (x >= 0) & (x <= L)
    f = 9.81 + 4e-3 * np.sin(2 * np.pi * 2.075 * t + 0.3)
    for n, (fn, an) in enumerate(zip(FREQS, amps), start=1):
        w = 2 * np.pi * fn
        q = np.full(t.size, np.exp(1j * 0.7 * n), dtype=complex)
        for ts, r in steps:
            q = np.where(t >= ts, q + 1j * r[n - 1] * np.exp(-1j * w * ts), q)
        f = f + an * np.where(on, np.sin(n * np.pi * x / L), 0.0) * np.real(
            q * np.exp(1j * w * t))
    t_ns = 5 * NS + np.round((t - t[0]) * NS).astype(np.int64)
    k = np.arange(0, t.size, int(fs / 50))
    (p,) = extract_passages(t_ns, f, t_ns[k], x[k], np.full(k.size, V), bridge_length_m=L)
    return p


def near_cancel_time(t_near, n=1, residual=0.1):
    """Step time near ``t_near`` at which r = sin(w t) leaves |Q| = |cos(w t)| = residual."""
    w = 2 * np.pi * FREQS[n - 1]
    phase = 0.5 * np.pi - np.arcsin(residual) - 0.7 * n     # Q_0 = exp(0.7 i n)
    k = np.round((w * t_near - phase) / (2 * np.pi))
    return float((phase + 2 * np.pi * k) / w)


def step_times(result):
    """Step times (s after entry) from the estimator's note, or ()."""
    import re
    for w in result.warnings:
        if 'free vibration of the bridge changed' in w:
            got = re.search(r' at ([-0-9., e]+) s after entry', w).group(1)
            return tuple(float(v) for v in got.split(','))
    return ()


def run(amps, steps):
    p = stepped_drive(amps, steps)
    ref = simply_supported_reference(L, 3, FREQS)
    plain = estimate(p, EstimatorConfig(amplitude_steps=False), ref)
    fitted = estimate(p, EstimatorConfig(), ref)          # the step fit is the default
    return plain, fitted


def _near_cancel_case():
    ts1 = near_cancel_time(7.0)
    w1 = 2 * np.pi * FREQS[0]
    q0 = np.exp(0.7j)
    r1 = -float(np.imag(q0 * np.exp(1j * w1 * ts1)))  # leaves |Q| = |cos(w t)| = 0.1
    return [(ts1, (r1, 0.7, -0.8)), (9.0, (2.5, -1.0, 1.3))]


CASES = {
    'one step, equal': ((1e-3, 1e-3, 1e-3), [(6.0, (1.5, -0.8, 2.0))]),
    'one step, unequal': ((1e-3, 5e-4, 2.5e-4), [(6.0, (1.5, -0.8, 2.0))]),
    'two steps, unequal': ((1e-3, 5e-4, 2.5e-4),
                           [(5.0, (0.8, 1.2, -1.5)), (10.0, (-1.5, 0.6, 2.0))]),
    # mode 1's free vibration falls to a tenth at ~7.1 s, then grows at 9 s: the paper's
    # envelope (and the tracked phase) take the dip for a node
    'near-cancelling': ((1e-3, 1e-3, 1e-3), _near_cancel_case()),
}


@pytest.mark.parametrize('case', CASES)
def test_steps_in_all_three_modes(case):
    amps, steps = CASES[case]
    plain, fitted = run(amps, steps)
    # the envelope alone cannot follow the shapes
    assert min(m.paper_mac for m in plain.modes) < 0.96
    assert [m.mode for m in fitted.modes] == [1, 2, 3]
    for m in fitted.modes:
        assert m.paper_mac >= 0.999, (case, m.mode, m.paper_mac)
    found = step_times(fitted)
    assert len(found) == len(steps), found
    for got, (ts, _) in zip(found, steps):
        assert abs(got - ts) <= STEP_TIME_TOL_S, (case, found)


def test_no_step_without_traffic():
    # one vehicle: the free vibration is constant, the fit does not run (phase-spread gate)
    plain, fitted = run((1e-3, 1e-3, 1e-3), [])
    assert step_times(fitted) == ()
    for a, b in zip(plain.modes, fitted.modes):
        assert a.shape == b.shape and a.paper_mac >= 0.9999


def test_radix2_band_pass_matches_the_dft():
    # the compiled G (radix-2 FFT, gain in bit-reversed order, rows, projection) against
    # numpy's FFT of the zero-padded columns and an explicit projector
    from modeshape_estimator import events as ev
    rng = np.random.default_rng(4)
    n, nfft, r0, r1 = 150, 256, 7, 141
    rev, tw_re, tw_im = ev._fft_plan(nfft)
    gain = rng.random(nfft)
    cols = rng.standard_normal((n, 5)) + 1j * rng.standard_normal((n, 5))
    want = np.fft.ifft(np.fft.fft(cols, nfft, axis=0) * gain[:, None], axis=0)[r0:r1]
    none = np.zeros((r1 - r0, 0), dtype=complex)
    got = ev._g_rows(cols, gain[rev] / nfft, tw_re, tw_im, r0, r1, none, none)
    assert np.allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    u = np.linalg.qr(rng.standard_normal((r1 - r0, 3))
                     + 1j * rng.standard_normal((r1 - r0, 3)))[0]
    uh = np.ascontiguousarray(u.conj().T)
    got = ev._g_rows(cols, gain[rev] / nfft, tw_re, tw_im, r0, r1, u, uh)
    assert np.allclose(got, want - u @ (uh @ want), rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize('n, nfft, r0, r1', [
    (1, 2, 0, 1), (3, 4, 1, 3), (5, 8, 0, 5), (200, 256, 3, 190), (304, 512, 12, 292),
    (512, 512, 0, 512), (100, 512, 40, 100)])
def test_radix2_passes_match_the_dft(n, nfft, r0, r1):
    # the compiled G runs two radix-2 stages per pass (an odd count leaves one alone), reads
    # the columns as zero past their end and writes only the rows kept: every length, with
    # columns shorter than half the length and longer, rows kept on either half
    from modeshape_estimator import events as ev
    rng = np.random.default_rng(n + nfft)
    rev, tw_re, tw_im = ev._fft_plan(nfft)
    gain = rng.random(nfft)
    for m in (1, 4, 13):
        cols = rng.standard_normal((n, m)) + 1j * rng.standard_normal((n, m))
        want = np.fft.ifft(np.fft.fft(cols, nfft, axis=0) * gain[:, None], axis=0)[r0:r1]
        none = np.zeros((r1 - r0, 0), dtype=complex)
        got = ev._g_rows(cols, gain[rev] / nfft, tw_re, tw_im, r0, r1, none, none)
        assert got.shape == (r1 - r0, m)
        assert np.allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_compiled_refinement_matches_numpy():
    # one mode with a step, a drifting phase and kinks (closed form at baseband): the numba
    # kernel and the numpy path run the same Levenberg-Marquardt; both recover the shape
    from modeshape_estimator import events as ev
    rng = np.random.default_rng(5)
    fs_b, n, nfft, v = 20.0, 200, 256, 3.0
    t = np.arange(n) / fs_b
    x = v * (t - 0.2)
    nu = np.fft.fftfreq(nfft, 1.0 / fs_b)
    gain = 1.0 / (1.0 + (nu / 1.5) ** 8) * (1.0 + 0.2 * nu / 1.5)
    kw = dict(x_m=x, t_s=t, i0=4, i1=n - 4, gain=gain, length_m=L, knot_spacing_m=v / 0.5,
              window=(0, n), supported_ends=True, drift_terms=0, fs_b_hz=fs_b,
              half_width_hz=1.5, transients_s=(0.2, 0.2 + L / v), drift_knot_s=L / v / 3)
    ts = 5.0
    probe = ev._Mode(w=np.zeros(n), **kw)
    shape = np.where((x >= 0) & (x <= L), np.sin(np.pi * x / L), 0.0)
    q = np.where(t >= ts, 0.3 - 0.9j, 1.0 + 0.2j) * np.exp(0.4j * np.sin(t / 3.0))
    w = probe.G((shape * q)[:, None])[:, 0]
    w = w + 1e-3 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    mode = ev._Mode(w=w, **kw)
    assert mode.compiled
    start = mode.starts([ts])[0]
    fast = mode.refine([ts], start, compiled=True)
    slow = mode.refine([ts], start, compiled=False)
    assert abs(fast.rss - slow.rss) <= 1e-9 * slow.rss
    for a, b in ((fast.coef, slow.coef), (fast.drift, slow.drift), (fast.steps, slow.steps)):
        assert np.allclose(a, b, rtol=0, atol=1e-7 * max(1.0, np.abs(b).max()))
    xs = np.linspace(0.0, L, 21)
    got = mode.shape_at(fast, xs)
    truth = np.sin(np.pi * xs / L)
    assert abs(got @ truth) / np.linalg.norm(got) / np.linalg.norm(truth) >= 0.9999
    assert ev._Mode(w=w, **dict(kw, gain=gain[:250])).compiled is False   # not radix 2


def test_warm_up_runs_the_compiled_kernel():
    # the node calls it at start-up: afterwards the kernel is compiled (or loaded)
    from modeshape_estimator import events as ev
    assert ev.warm_up() is True
    assert ev._refine_kernel.signatures


def test_step_fit_runs_on_traffic_not_on_sensor_noise(monkeypatch):
    # The trigger (step_shapes.STEP_NOISE_FACTOR): a phase turn well above what the sensor
    # noise alone gives. The sample bags have the default MEMS sensor: paper_2ms / paper_8ms
    # (one vehicle: noise only) must not start the fit, paper_traffic (exits) must.
    from pathlib import Path
    from modeshape_estimator import events as ev
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    from driveby_common.drive_bag import read_drive
    calls = []
    real = ev.fit_steps
    monkeypatch.setattr(ev, 'fit_steps', lambda *a, **k: calls.append(1) or real(*a, **k))
    bags = Path(__file__).resolve().parents[1] / 'bags'
    for name, runs in (('paper_2ms', False), ('paper_8ms', False), ('paper_traffic', True)):
        d = read_drive(bags / name)
        p = extract_passages(d.imu_t_ns, d.imu_z, d.odom_t_ns, d.odom_x_m, d.odom_v_m_s,
                             bridge_length_m=30.0, source=name)[0]
        calls.clear()
        r = estimate(p, EstimatorConfig())
        assert bool(calls) is runs, name
        assert any('piecewise-constant' in w for w in r.warnings) is runs, name
