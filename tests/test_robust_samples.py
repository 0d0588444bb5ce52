"""
Bad samples and bad motion: the core reports them instead of estimating a wrong shape.

The drive is the closed-form model of the paper's case (sum of A_n sin(n pi x / L)
sin(w_n t) over three modes, a vehicle line, gravity, white noise), so the clean passage is
known to give the three frequencies; each test spoils one thing and checks that the
passage is rejected with a typed error that names the problem, or carries a warning.
"""
import numpy as np
import pytest

from modeshape_estimator.errors import (EstimatorError, InsufficientDataError,
                                        PartialPassageError, VehicleMotionError)
from modeshape_estimator.passage import (extract_passages, PassageBuffer, PassageConfig,
                                         WarningKind)
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import simply_supported_reference
from modeshape_estimator.result import EstimationResult
from robust_drive import FREQS, L, NS, synthetic_drive, T0_NS


def one_passage(t, f, ot, ox, ov, **cfg):
    ps = extract_passages(t, f, ot, ox, ov, bridge_length_m=L,
                          config=PassageConfig(**cfg) if cfg else None)
    assert len(ps) == 1, [p.status for p in ps]
    return ps[0]


def on_bridge_index(t, ot, ox, x_m):
    """Index of the first IMU sample at chainage >= x_m."""
    return int(np.searchsorted(t, ot[np.searchsorted(ox, x_m)]))


def test_clean_drive_gives_the_three_frequencies():
    # the baseline the other tests spoil: must be estimated, else they prove nothing
    r = estimate(one_passage(*synthetic_drive()), EstimatorConfig())
    assert [m.mode for m in r.modes] == [1, 2, 3]
    assert np.allclose([m.frequency_hz for m in r.modes], FREQS, rtol=2e-3)
    kinds = {getattr(w, 'kind', None) for w in r.warnings}
    assert not kinds & {WarningKind.UNITS, WarningKind.NON_FINITE}


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_samples_are_dropped_and_reported(bad):
    t, f, ot, ox, ov = synthetic_drive()
    i = on_bridge_index(t, ot, ox, 10.0)
    f = f.copy()
    f[i:i + 3] = bad
    p = one_passage(t, f, ot, ox, ov)
    assert np.all(np.isfinite(p.accel_m_s2))
    (w,) = [w for w in p.warnings if w.kind == WarningKind.NON_FINITE]
    assert w.startswith('3 non-finite')
    assert len(p.gaps) == 1 and p.gaps[0].duration_s == pytest.approx(4e-3, abs=1e-6)
    r = estimate(p, EstimatorConfig())
    assert np.allclose([m.frequency_hz for m in r.modes], FREQS, rtol=2e-3)
    assert any('non-finite' in w for w in r.to_dict()['warnings'])


def test_all_samples_non_finite_is_rejected():
    t, f, ot, ox, ov = synthetic_drive()
    p = one_passage(t, np.full(t.size, np.nan), ot, ox, ov)
    assert not p.ok and 'NaN' in p.reason
    with pytest.raises(InsufficientDataError):
        estimate(p)


def test_a_saturated_sensor_is_not_estimated():
    t, f, ot, ox, ov = synthetic_drive()
    limit = 9.81 + 2e-3        # clips the vehicle line (4e-3 m/s^2) on every cycle
    p = one_passage(t, np.minimum(f, limit), ot, ox, ov)
    assert 'saturated' in p.unusable and f'{limit:.6g}' in p.unusable
    with pytest.raises(InsufficientDataError, match='saturated'):
        estimate(p)


def test_a_quantised_but_unclipped_signal_is_not_called_saturated():
    t, f, ot, ox, ov = synthetic_drive(noise=0.0)
    q = 39.24 / 2 ** 16            # 16-bit ADC over +/- 2 g: steps of 6e-4 m/s^2
    p = one_passage(t, np.round(f / q) * q, ot, ox, ov)
    assert p.unusable == ''
    estimate(p)


def test_a_constant_signal_is_not_estimated():
    t, f, ot, ox, ov = synthetic_drive()
    p = one_passage(t, np.full(t.size, 9.81), ot, ox, ov)
    with pytest.raises(InsufficientDataError, match='constant'):
        estimate(p)


def test_acceleration_in_g_is_flagged():
    t, f, ot, ox, ov = synthetic_drive()
    p = one_passage(t, f / 9.81, ot, ox, ov)
    r = estimate(p, EstimatorConfig())
    notes = [w for w in r.to_dict()['warnings'] if 'in g' in w]
    assert len(notes) == 1 and 'mean specific force 1' in notes[0]
    # the shapes are scale-free: the same frequencies as in m/s^2
    assert np.allclose([m.frequency_hz for m in r.modes], FREQS, rtol=2e-3)


def test_gap_longer_than_the_limit_makes_the_passage_unusable():
    t, f, ot, ox, ov = synthetic_drive()
    i = on_bridge_index(t, ot, ox, 12.0)
    keep = np.ones(t.size, bool)
    keep[i:i + 600] = False                   # 0.6 s lost (max_gap_s 0.5 s by default)
    p = one_passage(t[keep], f[keep], ot, ox, ov)
    assert p.unusable.startswith('gaps: gap of 0.601 s') and 'max_gap_s=0.5' in p.unusable
    with pytest.raises(InsufficientDataError, match='max_gap_s'):
        estimate(p)
    # a larger limit accepts it, still with the gap reported
    p = one_passage(t[keep], f[keep], ot, ox, ov, max_gap_s=1.0, max_lost_fraction=0.1)
    assert p.unusable == '' and WarningKind.GAPS in [w.kind for w in p.warnings]


def test_many_short_gaps_above_the_loss_fraction_make_the_passage_unusable():
    # DDS message loss: every 10th sample lost (10 %), no single gap is long
    t, f, ot, ox, ov = synthetic_drive()
    keep = np.arange(t.size) % 10 != 5
    p = one_passage(t[keep], f[keep], ot, ox, ov)
    assert p.unusable.startswith('gaps: ') and 'max_lost_fraction=0.05' in p.unusable
    lost = int(p.unusable.split(': ')[1].split()[0])
    assert lost == pytest.approx(0.1 * p.samples, rel=0.02)
    p = one_passage(t[keep], f[keep], ot, ox, ov, max_lost_fraction=0.2)
    assert p.unusable == ''


def test_a_sample_rate_too_low_names_the_mode_that_cannot_be_resolved():
    t, f, ot, ox, ov = synthetic_drive(fs=50.0)
    p = one_passage(t, f, ot, ox, ov)
    ref = simply_supported_reference(L, 3, FREQS)
    r = estimate(p, EstimatorConfig(), ref)
    notes = [w for w in r.warnings if 'cannot be resolved' in w]
    # 0.4 x 50 Hz = 20 Hz: mode 3 (34.4 Hz) cannot be resolved, mode 2 (15.3 Hz) can
    assert len(notes) == 1 and notes[0].startswith('mode 3 (reference 34.4 Hz)')
    assert '50 Hz' in notes[0] and '20 Hz' in notes[0]
    assert all(m.frequency_hz < 20.0 for m in r.modes)


def test_a_pass_band_above_nyquist_is_rejected_with_value_and_range():
    t, f, ot, ox, ov = synthetic_drive(fs=50.0)
    p = one_passage(t, f, ot, ox, ov)
    cfg = EstimatorConfig(search_bands_hz=(3.0, 5.0, 14.0, 17.0, 33.0, 36.0))
    with pytest.raises(EstimatorError, match=r'search_bands_hz=36.0 Hz .* allowed \(0, 25\)'):
        estimate(p, cfg)


def test_a_passage_too_short_for_the_resolution_is_rejected():
    # 30 m at 60 m/s: 0.5 s on the bridge, resolution 2 Hz; (3 + 2) x v/L = 10 Hz and
    # max_frequency_hz 8 Hz leave no band
    t, f, ot, ox, ov = synthetic_drive(v=60.0, margin_m=120.0)
    p = one_passage(t, f, ot, ox, ov)
    with pytest.raises(InsufficientDataError, match='too short'):
        estimate(p, EstimatorConfig(max_frequency_hz=8.0))


def test_stop_reverse_and_early_exit_are_never_estimated():
    t, f, ot, ox, ov = synthetic_drive()
    # vehicle leaves the record before the far end: partial
    end = ox < 20.0
    p = one_passage(t[t <= ot[end][-1]], f[t <= ot[end][-1]], ot[end], ox[end], ov[end])
    assert p.status == 'partial'
    with pytest.raises(PartialPassageError):
        estimate(p)
    # stops at mid-span for 3 s (position frozen, speed 0)
    stop = np.searchsorted(ox, 15.0)
    hold = int(3 * 50)
    ox_s = np.concatenate([ox[:stop], np.full(hold, ox[stop]), ox[stop:]])
    ov_s = np.concatenate([ov[:stop], np.zeros(hold), ov[stop:]])
    ot_s = T0_NS + np.arange(ox_s.size) * (NS // 50)
    t_s = T0_NS + np.arange(int((ot_s[-1] - T0_NS) / 1e6) + 1) * 1_000_000
    p = one_passage(t_s, np.resize(f, t_s.size), ot_s, ox_s, ov_s)
    assert p.problem == 'stopped'
    with pytest.raises(VehicleMotionError, match='stopped'):
        estimate(p)


def test_streaming_buffer_never_mixes_two_passages_after_a_restart():
    # an estimator restarted mid-passage sees the far half only: partial, then the next
    # whole crossing is complete and holds none of the first crossing's samples
    t, f, ot, ox, ov = synthetic_drive()
    span = t[-1] - t[0] + 1_000_000
    half = ot >= ot[np.searchsorted(ox, 15.0)]
    buf = PassageBuffer(bridge_length_m=L)
    out = buf.add_odom(ot[half], ox[half], ov[half])
    out += buf.add_imu(t[t >= ot[half][0]], f[t >= ot[half][0]])
    out += buf.add_odom(ot + span, ox, ov)
    out += buf.add_imu(t + span, f + 100.0)     # the second crossing marked by +100
    out += buf.finish()
    assert [p.status for p in out] == ['partial', 'complete']
    with pytest.raises(PartialPassageError):
        estimate(out[0])
    second = out[1]
    assert second.t0_ns >= t[-1]               # not a sample of the first crossing
    r = estimate(second)
    assert isinstance(r, EstimationResult)
    assert np.allclose([m.frequency_hz for m in r.modes], FREQS, rtol=2e-3)
