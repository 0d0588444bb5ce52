"""Passage cutting: entry/exit, margins, stamps (jitter, gaps, duplicates, order), streaming."""
import numpy as np
import pytest

from modeshape_estimator.errors import (PartialPassageError, TimeOrderError,
                                        VehicleMotionError)
from modeshape_estimator.passage import extract_passages, PassageBuffer, PassageConfig

NS = 1_000_000_000
L = 30.0


def drive(v=5.0, approach=10.0, exit_=10.0, fs=200.0, odom_hz=50.0, t0_ns=1_700_000_000 * NS):
    """One constant-speed crossing; IMU value = chainage (a known function to check)."""
    dur = (approach + L + exit_) / v
    n = int(round(dur * fs)) + 1
    t_imu = t0_ns + np.round(np.arange(n) / fs * NS).astype(np.int64)
    m = int(round(dur * odom_hz)) + 1
    t_odom = t0_ns + np.round(np.arange(m) / odom_hz * NS).astype(np.int64)
    x_odom = -approach + v * (t_odom - t0_ns) / NS
    return t_imu, t_odom, x_odom, np.full(m, v)


def signal_of(t_ns, t0_ns, approach, v):
    """IMU test signal: 9.81 + a smooth function of time (to check resampling)."""
    t = (t_ns - t0_ns) / NS
    return 9.81 + 0.1 * np.sin(2 * np.pi * 0.7 * t) + 0.01 * t


def test_single_crossing_entry_exit_and_margins():
    v, fs = 5.0, 200.0
    t_imu, t_odom, x, sp = drive(v=v, fs=fs)
    t0 = t_imu[0]
    f = signal_of(t_imu, t0, 10.0, v)
    (p,) = extract_passages(t_imu, f, t_odom, x, sp, bridge_length_m=L)
    assert p.ok and p.status == 'complete'
    # entry at chainage 0 (t = 2 s), exit at L (t = 8 s), crossing time 6 s
    assert p.entry_ns == t0 + 2 * NS
    assert p.exit_ns == t0 + 8 * NS
    assert p.samples == int(6 * fs) + 1
    # margin = 0.5 x 6 s = 3 s each side, inside the 2 s recorded before entry -> 2 s
    assert p.margin_before_s == pytest.approx(2.0, abs=1 / fs)
    assert p.margin_after_s == pytest.approx(2.0, abs=1.5 / fs)
    # chainage of the samples is interpolated odometry: 0 at entry, L at the last sample
    assert p.chainage_m[p.entry_index] == pytest.approx(0.0, abs=1e-9)
    assert p.chainage_m[p.exit_index - 1] == pytest.approx(L, abs=1e-9)
    assert np.all(p.chainage_m[p.on_bridge] >= 0) and np.all(p.chainage_m[p.on_bridge] <= L)
    # gravity and mean removed, values otherwise untouched (uniform stamps: no resampling)
    assert not p.resampled and not p.gaps and p.duplicates == 0
    assert abs(np.mean(p.accel_m_s2)) < 1e-12
    ref = f[np.searchsorted(t_imu, p.t0_ns):][:p.accel_m_s2.size]
    assert np.allclose(p.accel_m_s2, ref - ref.mean(), atol=1e-12)
    assert p.speed_mean_m_s == pytest.approx(v) and p.speed_std_m_s == pytest.approx(0.0)


def test_jittered_stamps_are_resampled_onto_a_uniform_clock():
    rng = np.random.default_rng(1)
    fs = 200.0
    t_imu, t_odom, x, sp = drive(fs=fs)
    t0 = t_imu[0]
    jit = t_imu + np.round(rng.uniform(-0.2, 0.2, t_imu.size) / fs * NS).astype(np.int64)
    jit[0] = t_imu[0]
    jit[-1] = t_imu[-1]
    f = signal_of(jit, t0, 10.0, 5.0)
    (p,) = extract_passages(jit, f, t_odom, x, sp, bridge_length_m=L)
    assert p.resampled
    assert p.fs_hz == pytest.approx(fs, rel=1e-6)
    assert any('resampled' in w for w in p.warnings)
    # the resampled values follow the true function at the uniform stamps
    tt = np.array([p.stamp_ns(i) for i in range(p.accel_m_s2.size)])
    truth = signal_of(tt, t0, 10.0, 5.0)
    err = p.accel_m_s2 - (truth - truth.mean())
    assert np.max(np.abs(err - err.mean())) < 1e-5


def test_gaps_are_reported_and_duplicates_dropped():
    fs = 200.0
    t_imu, t_odom, x, sp = drive(fs=fs)
    f = signal_of(t_imu, t_imu[0], 10.0, 5.0)
    keep = np.ones(t_imu.size, bool)
    keep[1000:1040] = False              # 0.2 s gap on the bridge (t = 5 s)
    t_g, f_g = t_imu[keep], f[keep]
    dup = np.insert(t_g, 500, t_g[499])   # one repeated stamp
    f_d = np.insert(f_g, 500, 123.0)      # whose (wrong) value must be dropped
    (p,) = extract_passages(dup, f_d, t_odom, x, sp, bridge_length_m=L)
    assert p.duplicates == 1
    assert len(p.gaps) == 1
    g = p.gaps[0]
    assert g.start_stamp_ns == t_imu[999]
    assert g.duration_s == pytest.approx(41 / fs)
    assert any('gap' in w for w in p.warnings) and any('repeated' in w for w in p.warnings)
    assert np.max(p.accel_m_s2) < 1.0          # the 123.0 sample is not in
    assert p.fs_hz == pytest.approx(fs, rel=1e-6)


def test_non_monotonic_time_raises_and_leaves_the_buffer_usable():
    t_imu, t_odom, x, sp = drive()
    f = np.full(t_imu.size, 9.81)
    bad = t_imu.copy()
    bad[300], bad[301] = bad[301], bad[300]
    with pytest.raises(TimeOrderError, match='older'):
        extract_passages(bad, f, t_odom, x, sp, bridge_length_m=L)
    buf = PassageBuffer(bridge_length_m=L)
    buf.add_imu(t_imu[:100], f[:100])
    with pytest.raises(TimeOrderError):
        buf.add_imu(t_imu[50:60], f[50:60])
    assert buf.buffered_samples == 100
    buf.add_imu(t_imu[100:], f[100:])
    out = buf.add_odom(t_odom, x, sp) + buf.finish()
    assert [p.status for p in out] == ['complete']


def two_crossings():
    """Two crossings (chainage resets to -10 m in between); IMU value marks the crossing."""
    fs, v = 200.0, 5.0
    t_imu, t_odom, x, sp = drive(v=v, fs=fs)
    t0 = t_imu[0]
    span = t_imu[-1] - t0 + NS // fs
    t_imu2 = np.concatenate([t_imu, t_imu + span])
    f2 = np.concatenate([np.full(t_imu.size, 1.0), np.full(t_imu.size, 2.0)])
    t_odom2 = np.concatenate([t_odom, t_odom + span])
    return t_imu2, f2, t_odom2, np.concatenate([x, x]), np.concatenate([sp, sp])


def test_several_crossings_are_never_mixed():
    t_imu, f, t_odom, x, sp = two_crossings()
    ps = extract_passages(t_imu, f, t_odom, x, sp, bridge_length_m=L)
    assert [p.status for p in ps] == ['complete', 'complete']
    assert [p.index for p in ps] == [0, 1]
    for p in ps:
        # each record holds its own crossing only: a constant value, so zero after the mean
        assert np.max(np.abs(p.accel_m_s2)) < 1e-12
        assert p.samples == 6 * 200 + 1
    assert ps[1].entry_ns - ps[0].entry_ns == (t_imu[t_imu.size // 2] - t_imu[0])


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_streaming_in_random_chunks_equals_offline(seed):
    rng = np.random.default_rng(seed)
    t_imu, f, t_odom, x, sp = two_crossings()
    f = f + 0.01 * rng.standard_normal(f.size)
    offline = extract_passages(t_imu, f, t_odom, x, sp, bridge_length_m=L)
    buf = PassageBuffer(bridge_length_m=L, source='')
    out = []
    i = j = 0
    while i < t_imu.size or j < t_odom.size:
        if i < t_imu.size and (j >= t_odom.size or rng.random() < 0.8):
            k = int(rng.integers(1, 40))
            out += buf.add_imu(t_imu[i:i + k], f[i:i + k])
            i += k
        else:
            k = int(rng.integers(1, 10))
            out += buf.add_odom(t_odom[j:j + k], x[j:j + k], sp[j:j + k])
            j += k
    out += buf.finish()
    assert len(out) == len(offline) == 2
    for a, b in zip(out, offline):
        assert (a.entry_ns, a.exit_ns, a.t0_ns, a.status) == (
            b.entry_ns, b.exit_ns, b.t0_ns, b.status)
        assert np.array_equal(a.accel_m_s2, b.accel_m_s2)
        assert np.array_equal(a.chainage_m, b.chainage_m)


def test_memory_stays_bounded_off_the_bridge():
    cfg = PassageConfig(max_margin_s=5.0)
    buf = PassageBuffer(bridge_length_m=L, config=cfg)
    fs = 100.0
    for k in range(200):                       # 200 s parked before the bridge
        t = (k * 100 + np.arange(100)) * (NS // 100)
        buf.add_imu(t, np.full(100, 9.81))
        buf.add_odom(t[::10], np.full(10, -50.0), np.zeros(10))
        assert buf.buffered_samples <= (cfg.max_margin_s + 1.5) * fs
    assert buf.state == 'approach'


def test_partial_passage_at_start_is_never_estimated_as_whole():
    from modeshape_estimator.pipeline import estimate
    t_imu, t_odom, x, sp = drive()
    start = np.searchsorted(x, 12.0)           # recording starts on the bridge
    k0 = np.searchsorted(t_imu, t_odom[start])
    ps = extract_passages(t_imu[k0:], np.full(t_imu.size - k0, 9.81), t_odom[start:],
                          x[start:], sp[start:], bridge_length_m=L)
    assert [p.status for p in ps] == ['partial']
    assert ps[0].problem == 'partial_entry' and ps[0].entry_ns is None
    with pytest.raises(PartialPassageError):
        estimate(ps[0])


def test_partial_passage_at_end_is_reported_by_finish():
    t_imu, t_odom, x, sp = drive()
    stop = np.searchsorted(x, 20.0)
    k1 = np.searchsorted(t_imu, t_odom[stop])
    buf = PassageBuffer(bridge_length_m=L)
    assert buf.add_odom(t_odom[:stop], x[:stop], sp[:stop]) == []
    assert buf.add_imu(t_imu[:k1], np.full(k1, 9.81)) == []
    assert buf.progress() == pytest.approx(x[stop - 1] / L)
    (p,) = buf.finish()
    assert p.status == 'partial' and p.problem == 'partial_exit'


def test_stop_and_reverse_on_the_bridge_are_rejected_with_a_typed_error():
    from modeshape_estimator.pipeline import estimate
    t_imu, t_odom, x, sp = drive()
    f = np.full(t_imu.size, 9.81)
    # stop: speed 0 for 2 s at mid-span, position held
    xs, vs = x.copy(), sp.copy()
    mid = np.searchsorted(x, 15.0)
    vs[mid:mid + 100] = 0.0
    xs[mid:mid + 100] = xs[mid]
    xs[mid + 100:] -= xs[mid + 100] - xs[mid]
    (p,) = [q for q in extract_passages(t_imu, f, t_odom, xs, vs, bridge_length_m=L)]
    assert p.status == 'rejected' and p.problem == 'stopped'
    with pytest.raises(VehicleMotionError, match='stopped'):
        estimate(p)
    # reverse: chainage goes back 3 m at mid-span
    xr = x.copy()
    xr[mid:] = xr[mid] - 3.0 * np.minimum(np.arange(xr.size - mid) / 50.0, 1.0)
    ps = extract_passages(t_imu, f, t_odom, xr, sp, bridge_length_m=L)
    assert ps[0].status == 'rejected' and ps[0].problem == 'reversed'
    with pytest.raises(VehicleMotionError, match='reversed'):
        estimate(ps[0])


def test_position_noise_at_the_entry_is_not_a_reversal():
    rng = np.random.default_rng(3)
    t_imu, t_odom, x, sp = drive()
    xn = x + rng.normal(0.0, 0.05, x.size)
    ps = extract_passages(t_imu, np.full(t_imu.size, 9.81), t_odom, xn, sp, bridge_length_m=L)
    assert [p.status for p in ps] == ['complete']
    # entry found within a few noise/speed times of the true 2 s
    assert abs(ps[0].entry_ns - t_imu[0] - 2 * NS) < 0.1 * NS


def test_a_record_starting_and_ending_exactly_at_the_supports_is_complete():
    t_imu, t_odom, x, sp = drive(approach=0.0, exit_=0.0)
    assert x[0] == 0.0 and x[-1] == pytest.approx(L)
    (p,) = extract_passages(t_imu, np.full(t_imu.size, 9.81), t_odom, x, sp,
                            bridge_length_m=L)
    assert p.status == 'complete'
    assert p.entry_ns == t_imu[0] and p.margin_before_s == 0.0
    assert not p.accel_m_s2.flags.writeable          # a passage is immutable


def test_a_known_imu_delay_is_taken_off_the_stamps():
    # each IMU value was measured 0.1 s before its stamp (a sensor's filter delay); with
    # imu_delay_s the passage's clock is the true time of the values again
    delay = 0.1
    t_imu, t_odom, x, sp = drive()
    t_true = (t_imu - t_imu[0]) / NS - delay
    f = 9.81 + np.sin(2 * np.pi * 0.5 * t_true)
    for d, should_match in ((0.0, False), (delay, True)):
        (p,) = extract_passages(t_imu, f, t_odom, x, sp, bridge_length_m=L,
                                config=PassageConfig(imu_delay_s=d))
        tt = (np.array([p.stamp_ns(i) for i in range(p.accel_m_s2.size)]) - t_imu[0]) / NS
        truth = np.sin(2 * np.pi * 0.5 * tt)
        err = np.max(np.abs(p.accel_m_s2 - (truth - truth.mean())))
        assert (err < 1e-6) == should_match


# --- crossings in both directions ---------------------------------------------------------

def test_reverse_crossing_enters_at_L_and_leaves_at_0():
    t_imu, t_odom, x, sp = drive()          # 5 m/s, 200 Hz
    t0 = t_imu[0]
    f = signal_of(t_imu, t0, 10.0, 5.0)
    fwd, rev = (extract_passages(t_imu, f, t_odom, chain, sp, bridge_length_m=L)[0]
                for chain in (x, L - x))
    assert rev.ok and rev.direction == 'reverse' and fwd.direction == 'forward'
    # x' = L - x crosses L at t = 2 s and 0 at t = 8 s: the same stamps as forward
    assert rev.entry_ns == t0 + 2 * NS and rev.exit_ns == t0 + 8 * NS
    assert rev.samples == fwd.samples and rev.t0_ns == fwd.t0_ns
    np.testing.assert_array_equal(rev.accel_m_s2, fwd.accel_m_s2)
    # bridge chainage, falling: L at entry, 0 at the last bridge sample
    assert rev.chainage_m[rev.entry_index] == pytest.approx(L, abs=1e-9)
    assert rev.chainage_m[rev.exit_index - 1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(rev.chainage_m, L - fwd.chainage_m, atol=1e-12)


def test_reverse_speed_given_as_negative_velocity_is_a_speed():
    t_imu, t_odom, x, sp = drive()
    (rev,) = extract_passages(t_imu, np.full(t_imu.size, 9.81), t_odom, L - x, -sp,
                              bridge_length_m=L)
    assert rev.ok and rev.speed_mean_m_s == pytest.approx(5.0)


def test_back_and_forth_gives_two_passages_that_share_no_sample():
    fs, v = 200.0, 5.0
    # 0 -> L + 5 m (forward), turn at once, back to -5 m (reverse): a test run's two legs
    t = np.arange(0.0, 2 * (L + 10.0) / v, 1.0 / fs)
    half = (L + 10.0) / v
    x = np.where(t < half, -5.0 + v * t, L + 5.0 - v * (t - half))
    t_ns = (10 * NS + np.round(t * NS)).astype(np.int64)
    ps = extract_passages(t_ns, np.full(t.size, 9.81), t_ns[::4], x[::4],
                          np.full(t[::4].size, v), bridge_length_m=L)
    assert [(p.status, p.direction) for p in ps] == [('complete', 'forward'),
                                                     ('complete', 'reverse')]
    first, second = ps
    assert first.exit_ns == pytest.approx(10 * NS + (L + 5.0) / v * NS, abs=NS / fs)
    assert second.entry_ns == pytest.approx(10 * NS + (half + 5.0 / v) * NS, abs=NS / fs)
    last_of_first = first.stamp_ns(first.accel_m_s2.size - 1)
    assert last_of_first <= second.entry_ns      # the first record stops at the turn-back
    assert second.t0_ns >= first.exit_ns         # the second one starts after the exit
    assert first.margin_after_s <= 2.0 + 1.0 / fs and second.margin_before_s <= 2.0 + 1 / fs


def test_position_noise_around_the_exit_is_no_reverse_crossing():
    t_imu, t_odom, x, sp = drive(v=5.0)
    # after the exit, the position wobbles back over the support by less than 1 m
    wobble = (x > L + 0.2) & (x < L + 1.5) & (np.arange(x.size) % 2 == 0)
    xn = np.where(wobble, x - 0.9, x)
    assert np.count_nonzero((xn < L) & (x > L)) >= 3
    ps = extract_passages(t_imu, np.full(t_imu.size, 9.81), t_odom, xn, sp,
                          bridge_length_m=L)
    assert [(p.status, p.direction) for p in ps] == [('complete', 'forward')]


def test_vehicle_turning_back_on_a_reverse_crossing_is_rejected():
    t_imu, t_odom, x, sp = drive(v=5.0)
    xr = np.where(x < 15.0, x, 30.0 - x)       # drives up to 15 m, then back
    ps = extract_passages(t_imu, np.full(t_imu.size, 9.81), t_odom, L - xr, sp,
                          bridge_length_m=L)
    assert ps[0].status == 'rejected' and ps[0].problem == 'reversed'
    assert ps[0].direction == 'reverse' and 'rose from' in ps[0].reason
    with pytest.raises(VehicleMotionError):
        ps[0].require_complete()


# --- vertical from the measured gravity direction -------------------------------------------

def rotation_x(deg):
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


@pytest.mark.parametrize('rot, tilt', [(rotation_x(-90.0), 90.0), (rotation_x(30.0), 30.0),
                                       (rotation_x(30.0) @ np.array([[0, -1, 0], [1, 0, 0],
                                                                     [0, 0, 1.0]]), 30.0),
                                       (np.eye(3), 0.0)])
def test_three_axis_imu_any_way_up_gives_the_vertical_and_its_tilt(rot, tilt):
    from modeshape_estimator.passage import WarningKind
    t_imu, t_odom, x, sp = drive()
    f = signal_of(t_imu, t_imu[0], 10.0, 5.0)
    (p1,) = extract_passages(t_imu, f, t_odom, x, sp, bridge_length_m=L)
    xyz = np.column_stack([np.zeros_like(f), np.zeros_like(f), f]) @ rot.T   # sensor frame
    (p3,) = extract_passages(t_imu, xyz, t_odom, x, sp, bridge_length_m=L)
    assert p3.ok and p3.tilt_deg == pytest.approx(tilt, abs=1e-9) and p1.tilt_deg is None
    np.testing.assert_allclose(p3.accel_m_s2, p1.accel_m_s2, atol=1e-12)
    kinds = [w.kind for w in p3.warnings]
    assert (WarningKind.TILT in kinds) == (tilt > 5.0)


def test_vertical_from_gravity_projects_on_the_mean_direction():
    from modeshape_estimator.passage.checks import vertical_from_gravity
    from modeshape_estimator.errors import PassageError
    g = np.array([3.0, 4.0, 0.0])               # |g| = 5, in the x-y plane: tilt 90 deg
    f = np.outer(1.0 + 0.1 * np.sin(np.arange(50)), g)
    vert = vertical_from_gravity(f)
    np.testing.assert_allclose(vert.axis, g / 5.0)
    np.testing.assert_allclose(vert.values, 5.0 * (1.0 + 0.1 * np.sin(np.arange(50))))
    assert vert.tilt_deg == pytest.approx(90.0)
    with pytest.raises(PassageError, match='no direction'):
        vertical_from_gravity(np.zeros((4, 3)))
    with pytest.raises(PassageError, match=r'\(N, 3\)'):
        vertical_from_gravity(np.zeros((4, 2)))


def test_the_imu_layout_stays_one_per_drive():
    from modeshape_estimator.errors import PassageError
    buf = PassageBuffer(bridge_length_m=L)
    buf.add_imu(np.arange(3) * 5_000_000, np.full(3, 9.81))
    with pytest.raises(PassageError, match='one layout per drive'):
        buf.add_imu(np.arange(3, 6) * 5_000_000, np.full((3, 3), 9.81))
    buf.add_imu(np.arange(3, 6) * 5_000_000, np.full(3, 9.81))     # still usable
    assert buf.buffered_samples == 6


def test_warnings_carry_their_kind():
    from modeshape_estimator.passage import PassageWarning, WarningKind
    t_imu, t_odom, x, sp = drive()
    dup = np.insert(t_imu, 500, t_imu[500])
    f = np.insert(np.full(t_imu.size, 9.81), 500, 9.81)
    (p,) = extract_passages(dup, f, t_odom, x, sp, bridge_length_m=L)
    assert [w.kind for w in p.warnings] == [WarningKind.DUPLICATES]
    w = p.warnings[0]
    assert isinstance(w, PassageWarning) and w == str(w) and 'repeated stamp' in w
    import copy
    import pickle
    assert pickle.loads(pickle.dumps(w)).kind == w.kind and copy.copy(w).kind == w.kind


# --- a live clock that jumps back ---------------------------------------------------------

def make_stream(**kw):
    from modeshape_estimator.passage import LiveStream
    return LiveStream(lambda: PassageBuffer(bridge_length_m=L,
                                            config=PassageConfig(max_margin_s=2.0)), **kw)


def test_a_stamp_going_back_starts_a_new_stream_and_closes_the_open_passage():
    t_imu, t_odom, x, sp = drive(v=5.0)
    f = np.full(t_imu.size, 9.81)
    stream = make_stream()
    mid_o, mid_i = np.searchsorted(x, 15.0), np.searchsorted(t_imu, t_odom[np.searchsorted(
        x, 15.0)])
    first = stream.feed(imu=(t_imu[:mid_i], f[:mid_i]),
                        odom=(t_odom[:mid_o], x[:mid_o], sp[:mid_o]))
    assert first.passages == [] and stream.buffer.state == 'on'
    # the bag is played again from its start: both clocks jump back in one batch
    again = stream.feed(imu=(t_imu, f), odom=(t_odom, x, sp))
    assert len(again.restarts) == 1 and again.restarts[0].stream == 'odom'
    assert 'jumped back' in again.restarts[0].text and stream.restarts == 1
    closed, *rest = again.passages
    assert closed.status == 'partial' and closed.problem == 'partial_exit'
    assert again.epochs[0] == 0
    # the replayed crossing, whole, and only from the replay's samples
    (p,) = rest + stream.flush().passages
    assert p.ok and p.entry_ns == t_imu[0] + 2 * NS and p.samples == 6 * 200 + 1
    assert stream.dropped == 0


def test_the_other_stream_s_old_samples_are_dropped_until_it_jumps_too():
    t_imu, t_odom, x, sp = drive(v=5.0)
    f = np.full(t_imu.size, 9.81)
    stream = make_stream()
    k = np.searchsorted(t_imu, t_odom[-1])
    stream.feed(odom=(t_odom[:-10], x[:-10], sp[:-10]), imu=(t_imu[:k - 100], f[:k - 100]))
    # odometry jumps back first; then IMU samples of the old clock still arrive
    r = stream.feed(odom=(t_odom[:50], x[:50], sp[:50]))
    assert len(r.restarts) == 1 and r.restarts[0].stream == 'odom'
    late = stream.feed(imu=(t_imu[k - 100:k], f[k - 100:k]))
    assert late.dropped == 100 and late.restarts == []
    out = stream.feed(imu=(t_imu, f)).passages
    out += stream.feed(odom=(t_odom[50:], x[50:], sp[50:])).passages + stream.flush().passages
    assert [p.status for p in out] == ['complete'] and out[0].entry_ns == t_imu[0] + 2 * NS


def test_a_sample_slightly_out_of_order_is_dropped_not_a_new_stream():
    t_imu, t_odom, x, sp = drive(v=5.0)
    f = np.full(t_imu.size, 9.81)
    t = t_imu.copy()
    t[1000] = t[998]            # one late sample, 10 ms back
    stream = make_stream()
    r = stream.feed(odom=(t_odom, x, sp), imu=(t, f))
    assert r.restarts == [] and r.dropped == 1
    (p,) = r.passages + stream.flush().passages
    assert p.ok and p.duplicates == 0


def test_live_stream_without_jumps_cuts_what_the_offline_cutter_cuts():
    rng = np.random.default_rng(11)
    t_imu, t_odom, x, sp = drive(v=5.0)
    f = signal_of(t_imu, t_imu[0], 10.0, 5.0)
    span = int(t_imu[-1] - t_imu[0]) + NS
    # two legs: forward, then the same drive back (chainage falling), 1 s apart
    ti = np.concatenate([t_imu, t_imu + span])
    to = np.concatenate([t_odom, t_odom + span])
    xo = np.concatenate([x, L - x])
    fi = np.concatenate([f, f])
    so = np.concatenate([sp, sp])
    offline = extract_passages(ti, fi, to, xo, so, bridge_length_m=L,
                               config=PassageConfig(max_margin_s=2.0))
    stream = make_stream()
    live, i, j = [], 0, 0
    while i < ti.size or j < to.size:
        di, dj = int(rng.integers(1, 400)), int(rng.integers(1, 100))
        r = stream.feed(imu=(ti[i:i + di], fi[i:i + di]),
                        odom=(to[j:j + dj], xo[j:j + dj], so[j:j + dj]))
        assert r.restarts == [] and r.dropped == 0
        live += r.passages
        i, j = i + di, j + dj
    live += stream.flush().passages
    assert [p.direction for p in offline] == ['forward', 'reverse']
    assert [(p.status, p.direction, p.entry_ns, p.exit_ns) for p in live] == \
        [(p.status, p.direction, p.entry_ns, p.exit_ns) for p in offline]
    for a, b in zip(live, offline):
        np.testing.assert_array_equal(a.accel_m_s2, b.accel_m_s2)


def test_a_jump_in_one_topic_still_hands_the_other_topic_s_old_samples_to_the_old_stream():
    t_imu, t_odom, x, sp = drive(v=5.0)
    f = np.full(t_imu.size, 9.81)
    stream = make_stream()
    k = t_imu.size - 600                     # the IMU of the first play lags by 3 s
    first = stream.feed(imu=(t_imu[:k], f[:k]), odom=(t_odom, x, sp))
    # one batch: the odometry already replays, the IMU still ends the first play first
    again = stream.feed(odom=(t_odom, x, sp),
                        imu=(np.concatenate([t_imu[k:], t_imu]), np.concatenate([f[k:], f])))
    out = first.passages + again.passages + stream.flush().passages
    assert len(again.restarts) == 1 and stream.dropped == 0
    assert [(p.status, p.samples) for p in out] == [('complete', 1201), ('complete', 1201)]
