"""Unit tests of the shape methods (modeshape_estimator.shapes) against closed forms."""
import math

from modeshape_estimator import methods as M
from modeshape_estimator import shapes as registry
from modeshape_estimator.errors import ConfigError
from modeshape_estimator.shapes import force_model_fit as F
import numpy as np
import pytest

FS = 1000.0
VEH = M.VehicleParams(1000.0, 170e3, 0.0)
VEH_D = M.VehicleParams(1000.0, 170e3, 2.0e3)


def steady_body_accel(t, f_hz, vehicle, amp_m=1e-3):
    """
    Steady-state body acceleration of a sprung mass whose wheel follows A sin(w t).

    Closed form of m q'' + c (q' - u') + k (q - u) = 0: Q = U (k + i w c) / (k + i w c - m w^2).
    """
    w = 2 * np.pi * f_hz
    m, k, c = vehicle
    h = (k + 1j * w * c) / (k + 1j * w * c - m * w * w)
    u_dd = -w * w * amp_m * np.exp(1j * w * t)     # contact acceleration (complex)
    return np.imag(h * u_dd), np.imag(u_dd)


@pytest.mark.parametrize('vehicle', [VEH, VEH_D])
@pytest.mark.parametrize('f_hz', [0.7, 3.9, 15.3, 34.4])
def test_contact_acceleration_inverts_the_sprung_mass(vehicle, f_hz):
    t = np.arange(int(8 * FS)) / FS
    a, u_dd = steady_body_accel(t, f_hz, vehicle)
    rec = M.contact_acceleration(a, FS, vehicle)
    core = slice(int(2 * FS), -10)        # after the first-order filter's start
    err = np.max(np.abs(rec[core] - u_dd[core])) / np.max(np.abs(u_dd))
    # central second difference: relative error (w / fs)^2 / 12 of the (m/k) a'' term
    bound = 3 * (2 * np.pi * f_hz / FS) ** 2 / 12 * abs(1 - M.contact_transfer(f_hz, vehicle))
    assert err < bound + 2e-4


def test_contact_transfer_zero_at_vehicle_frequency():
    f_v = math.sqrt(VEH.stiffness_n_m / VEH.mass_kg) / (2 * math.pi)
    assert abs(M.contact_transfer(f_v, VEH)) < 1e-12
    # damped: 1 - m w^2 / (k + i w c) closed form at one frequency
    w = 2 * np.pi * 5.0
    expect = 1 - VEH_D.mass_kg * w ** 2 / (VEH_D.stiffness_n_m + 1j * w * VEH_D.damping_n_s_m)
    assert M.contact_transfer(5.0, VEH_D) == pytest.approx(expect)


def test_contact_acceleration_removes_vehicle_free_vibration():
    t = np.arange(int(10 * FS)) / FS
    w_v = math.sqrt(VEH.stiffness_n_m / VEH.mass_kg)
    a = 0.3 * np.cos(w_v * t + 0.4)      # free vibration on a rigid road: contact at rest
    rec = M.contact_acceleration(a, FS, VEH)
    assert np.max(np.abs(rec[2:-2])) < 1e-4 * 0.3


def road(x):
    """Return a smooth, broadband test road elevation (m)."""
    return 1e-3 * (np.sin(2.1 * x) + 0.5 * np.sin(7.3 * x + 1.0) + 0.2 * np.sin(31.0 * x))


def test_residual_cancels_the_road_with_varying_speed():
    t = np.arange(int(20 * FS)) / FS
    x0 = -2.0 + 2.0 * t + 3.0 * (1 - np.cos(2 * np.pi * t / 20.0)) / (2 * np.pi / 20.0) * 0.2
    d = 1.3
    x = np.stack([x0, x0 - d], 1)
    s = road(x)
    r, tau, ok = M.residual_signal(s, x, FS)
    # cubic-spline reading of the trailing record: error ~ (w dt)^4, 1e-5 of the road here
    assert np.max(np.abs(r[ok])) < 2e-5 * np.max(np.abs(s))
    # the delay is the time the trailing mass needs to cover the spacing: x0(t + tau) - d = x0
    assert np.max(np.abs(np.interp(t[ok] + tau[ok], t, x0) - d - x0[ok])) < 1e-5


def test_residual_keeps_bridge_part_with_the_spacing_factor():
    v, d, f = 2.0, 0.9, 3.9
    t = np.arange(int(20 * FS)) / FS
    x0 = 2.0 * t
    x = np.stack([x0, x0 - d], 1)
    s = np.cos(2 * np.pi * f * t)[:, None] * np.ones((1, 2))     # same bridge motion
    r, tau, ok = M.residual_signal(s, x, FS)
    amp = np.max(np.abs(r[ok][2000:-2000]))
    assert amp == pytest.approx(M.spacing_factor(f, d, v), rel=1e-4)


def test_spacing_factor_zeros_and_recommendation():
    v = 2.0
    freqs = (3.87, 15.3, 34.3)
    for f in freqs:
        assert M.spacing_factor(f, 3 * v / f, v) < 1e-9      # d = k v / f
        assert M.spacing_factor(f, 0.5 * v / f, v) == pytest.approx(2.0)
    d, worst = M.recommend_spacing(freqs, v, min_m=0.5, max_m=4.0)
    assert 0.5 <= d <= 4.0
    assert worst > 1.0
    # worst factor over +/- 2 % frequency error is what recommend_spacing reports
    check = min(M.spacing_factor(f * (1 + r), d, v) for f in freqs
                for r in np.linspace(-0.02, 0.02, 9))
    assert check == pytest.approx(worst)


def test_speed_ratio_factor_closed_form():
    assert M.speed_ratio_factor(1.0, 0.1) == pytest.approx(1.0)
    a, s = 1.2, 0.15
    assert M.speed_ratio_factor(a, s) == pytest.approx(a * (1 - s * s) / (1 - a * a * s * s))
    assert M.speed_ratio_factor(0.8, 0.01) == pytest.approx(0.8, rel=1e-3)   # small S: alpha
    assert M.speed_parameter(2, 4.0, 30.0, 15.3) == pytest.approx(2 * 4.0 / (2 * 30 * 15.3))
    env = np.full(5, 2.0)
    speed = np.array([2.0, 2.2, 2.4, 1.8, 1.6])
    out = M.correct_speed(env, speed, 1, 30.0, 3.9, reference_speed_m_s=2.0)
    sn = M.speed_parameter(1, 2.0, 30.0, 3.9)
    assert np.allclose(out, 2.0 / M.speed_ratio_factor(speed / 2.0, sn))


def test_amplification_factor_closed_form():
    x = np.array([7.5, 15.0])
    assert np.allclose(M.amplification_factor(x, 1, 0.0, 30.0), 1.0)
    s = 0.05
    r = M.amplification_factor(np.array([15.0]), 1, s, 30.0)[0]
    assert r == pytest.approx(math.sqrt(1 + 16 * s * s / (1 - s * s) ** 2))
    # Eq. 36: an envelope R_m A_m |sin| corrected back to A_m |sin|
    xs = np.linspace(1.0, 29.0, 50)
    env = M.amplification_factor(xs, 2, s, 30.0) * np.abs(np.sin(2 * np.pi * xs / 30.0))
    out = M.correct_amplification(env, xs, 2, s * 2 * 30.0 * 15.3 / 2, 30.0, 15.3)
    assert np.allclose(out, np.abs(np.sin(2 * np.pi * xs / 30.0)))


def synthetic_passage(speed_var=0.2, seed=0):
    """Modulated carriers of known shapes + quasi-static part, speed varying +/- 20 %."""
    rng = np.random.default_rng(seed)
    length, v0 = 30.0, 2.0
    n = int(length / v0 * FS)
    t = np.arange(n) / FS
    om = 2 * np.pi / (length / v0)
    x = v0 * t + v0 * speed_var / om * (1 - np.cos(om * t))
    x = x * length / x[-1]
    freqs = (3.9, 15.3, 34.4)
    shapes = [lambda q: np.sin(np.pi * q / length),
              lambda q: np.sin(2 * np.pi * q / length) + 0.3 * np.sin(4 * np.pi * q / length),
              lambda q: np.sin(4 * np.pi * q / length)]       # three nodal points inside
    amps = (2e-3, 5e-5, 7e-6)
    psi = rng.uniform(0, 2 * np.pi, 3)
    sig = 0.05 * (x / length) ** 2 * (1 - x / length) ** 2
    for f, sh, a, p in zip(freqs, shapes, amps, psi):
        sig = sig + a * sh(x) * np.cos(2 * np.pi * f * t + p)
    return t, x, sig, freqs, shapes, length


def test_regression_recovers_signed_shapes_and_frequencies():
    t, x, sig, freqs, shapes, length = synthetic_passage()
    coarse = [f * 1.004 for f in freqs]           # 0.4 % off, as a spectrum peak may be
    comps = M.regression_components(sig, FS, x, coarse, length, speed_m_s=2.0)
    pos = np.linspace(0, length, 41)
    for c, f, sh in zip(comps, freqs, shapes):
        est = c.signed_at(pos)
        est = est / np.max(np.abs(est))
        ref = sh(pos) / np.max(np.abs(sh(pos)))
        if est @ ref < 0:
            est = -est
        assert c.frequency_hz == pytest.approx(f, abs=2e-3)
        assert M.paper_mac(est, ref) > 0.99999
        # signs without judgment: every point away from the nodes has the reference's sign
        big = np.abs(ref) > 0.1
        assert np.all(np.sign(est[big]) == np.sign(ref[big]))


def test_fuse_shapes_aligns_signs_and_reports_spread():
    rng = np.random.default_rng(3)
    pos = np.linspace(0, 30, 21)
    truth = np.sin(2 * np.pi * pos / 30)
    sigma = 0.02
    shapes = []
    for i in range(40):
        s = truth + sigma * rng.standard_normal(pos.size)
        shapes.append(-s if i % 2 else s)          # arbitrary signs and scales
    fused = M.fuse_shapes([s * (1 + i) for i, s in enumerate(shapes)])
    assert fused.n == 40
    assert M.paper_mac(fused.mean, truth) > M.paper_mac(shapes[0], truth)
    assert np.max(np.abs(fused.mean - truth)) < 4 * sigma / math.sqrt(40) + 0.01
    assert np.median(fused.std) == pytest.approx(sigma, rel=0.35)
    assert np.allclose(fused.stderr, fused.std / math.sqrt(40))


def test_registry_and_errors():
    assert {'paper', 'contact', 'contact_ls', 'speed', 'amplification', 'residual_ls',
            'residual_fm', 'contact_fm'} <= set(registry.names())
    t, x, sig, freqs, shapes, length = synthetic_passage()
    p = M.passage_from_arrays(FS, sig, x, np.full(t.size, 2.0), 0, t.size, length)
    with pytest.raises(ConfigError, match='not one of'):
        M.estimate_shapes('magic', p, VEH, freqs, np.linspace(0, length, 21))
    with pytest.raises(ConfigError, match='two sprung masses'):
        M.estimate_shapes('residual_ls', p, VEH, freqs, np.linspace(0, length, 21))
    with pytest.raises(ConfigError, match='must be'):
        M.as_vehicle({'mass_kg': -1.0, 'stiffness_n_m': 1.0})
    assert M.as_vehicle({'mass_kg': 2.0, 'stiffness_n_m': 3.0}) == M.VehicleParams(2.0, 3.0)


def test_oscillator_matches_closed_form_steady_state():
    f, zeta, f_force = 3.9, 0.05, 3.6
    t = np.arange(int(30 * FS)) / FS
    w, om = 2 * np.pi * f, 2 * np.pi * f_force
    h = F._oscillator(np.cos(om * t), FS, f, zeta)
    # steady state of q'' + 2 zeta w q' + w^2 q = cos(om t) (transient decays as exp(-zeta w t))
    exact = np.real(np.exp(1j * om * t) / (w * w - om * om + 2j * zeta * w * om))
    late = t > 20
    assert np.max(np.abs(h[late] - exact[late])) < 1e-3 * np.max(np.abs(exact))


def _pair_record(fs, n, speed=2.0, spacing=0.725, start=-5.0):
    t = np.arange(n) / fs
    x0 = start + speed * t
    return t, np.stack([x0, x0 - spacing], axis=1)


def test_pair_operator_is_a_second_difference_read_where_the_leader_stood():
    # [D2, -S D2] on (p0; p1): D2 p0 exactly, and mass 1's second difference read at the
    # instant it stood where mass 0 is (t + d / v); closed forms for a sinusoid: the second
    # difference of sin(w t) is -(2 - 2 cos(w dt)) fs^2 sin(w t); the 4-point Lagrange
    # read-out at 20 samples per period is within 3e-4 of the amplitude (bound 1e-3)
    fs, f, speed, spacing = 100.0, 5.0, 2.0, 0.725
    t, x = _pair_record(fs, 3000, speed, spacing)
    ops = F._pair_operator(x, fs)
    w = 2 * np.pi * f
    lam = (2 - 2 * np.cos(w / fs)) * fs ** 2
    p = np.sin(w * t)
    zero = np.zeros_like(p)
    d0 = ops @ np.concatenate([p, zero])
    assert np.max(np.abs(d0[1:-1] + lam * p[1:-1])) < 1e-9 * lam
    assert d0[0] == 0.0 and d0[-1] == 0.0
    d1 = ops @ np.concatenate([zero, p])
    lag = int(spacing / speed * fs) + 4
    inner = slice(4, t.size - lag)
    expect = lam * np.sin(w * (t + spacing / speed))
    assert np.max(np.abs(d1[inner] - expect[inner])) < 1e-3 * lam


@pytest.mark.parametrize('residual', [False, True])
def test_force_model_columns_are_linear_in_the_shape(residual):
    # the model m(a) = P(a) a with P linear in a: the one-column model equals P(a) a, the
    # Jacobian's second block Q(a) d equals P(d) a, and the central difference of the
    # (quadratic) model is (P + Q) d exactly (up to rounding)
    rng = np.random.default_rng(7)
    fs, n = 1000.0, 20000
    t, x = _pair_record(fs, n)
    acc = rng.standard_normal((n, 2))
    y = rng.standard_normal(n)
    if not residual:
        x, acc = x[:, :1], acc[:, :1]
    st = F._fm_prepare(y, x, acc, fs, (13.8, 16.9), 30.0, VEH, 8, 9.81, residual)
    d, fb = st.d, st.fb
    k = st.bg.shape[1]
    a, dv = rng.standard_normal(k), rng.standard_normal(k)
    f, z = 15.3, 0.01
    p, q = F._fm_columns(d, fb, a, f, z, jacobian=True)
    pm, qm = F._stack(p), F._stack(q)
    m = F._fm_model(d, fb, a, f, z)
    scale = np.max(np.abs(m))
    assert np.max(np.abs(m - pm @ a)) < 1e-10 * scale
    pd, _ = F._fm_columns(d, fb, dv, f, z)
    assert np.max(np.abs(qm @ dv - F._stack(pd) @ a)) < 1e-10 * scale
    eps = 1e-3
    cd = (F._fm_model(d, fb, a + eps * dv, f, z) - F._fm_model(d, fb, a - eps * dv, f, z))
    assert np.max(np.abs(cd / (2 * eps) - (pm + qm) @ dv)) < 1e-7 * scale
