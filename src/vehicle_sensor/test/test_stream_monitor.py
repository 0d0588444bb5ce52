"""StreamMonitor: rate, gaps, stamp order and time jumps, chunk by chunk."""
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from vehicle_sensor.errors import ConfigError, RateError
from vehicle_sensor.stream_monitor import StreamMonitor

DT = 1_000_000          # 1 kHz


def stamps(n, t0=10**9, dt=DT):
    return t0 + dt * np.arange(n, dtype=np.int64)


def run(monitor, t, cuts):
    """Feed ``t`` in chunks cut at ``cuts``; return the kept stamps and the checks."""
    kept, checks = [], []
    for chunk in np.split(t, cuts):
        start = 0
        while start < chunk.size:
            c = monitor.check(chunk[start:])
            kept.append(chunk[start:start + c.stop][c.keep])
            checks.append(c)
            start += c.stop
    return np.concatenate(kept) if kept else t[:0], checks


def test_rate_is_the_median_of_the_first_intervals():
    t = stamps(30, dt=500_000)
    t[3] += 200_000                       # one jittered stamp does not move the median
    m = StreamMonitor(check_samples=20)
    c = m.check(t[:10])
    assert m.rate_hz is None and c.measured_hz is None
    c = m.check(t[10:])
    assert c.measured_hz == pytest.approx(2000.0) and m.rate_hz == pytest.approx(2000.0)


def test_given_rate_is_checked_against_the_stamps():
    with pytest.raises(RateError, match='input_rate_hz=4000 Hz.*2000 Hz'):
        StreamMonitor(rate_hz=4000.0, name='/x').check(stamps(25, dt=500_000))
    m = StreamMonitor(rate_hz=2005.0)     # within 1 %: the given rate is kept
    m.check(stamps(25, dt=500_000))
    assert m.rate_hz == 2005.0


@settings(max_examples=40, deadline=None)
@given(missing=st.lists(st.integers(30, 990), max_size=6, unique=True),
       cuts=st.lists(st.integers(1, 999), max_size=8, unique=True))
def test_gaps_count_exactly_the_missing_samples_whatever_the_chunking(missing, cuts):
    t = np.delete(stamps(1000), missing)
    m = StreamMonitor()
    kept, checks = run(m, t, sorted(c for c in cuts if c < t.size))
    np.testing.assert_array_equal(kept, t)
    assert m.lost == len(missing) and m.received == t.size
    runs = np.flatnonzero(np.diff(np.sort(missing)) != 1).size + 1 if missing else 0
    assert m.gap_count == runs == sum(len(c.gaps) for c in checks)
    assert m.loss_fraction == pytest.approx(len(missing) / 1000)
    assert sum(g.missing for c in checks for g in c.gaps) == len(missing)


def test_reordered_and_repeated_stamps_are_dropped():
    t = stamps(100)
    arrived = np.concatenate((t[:50], [t[40], t[49]], t[50:]))   # a late one and a repeat
    m = StreamMonitor()
    kept, checks = run(m, arrived, [30, 51, 70])
    np.testing.assert_array_equal(kept, t)
    dropped = [d for c in checks for d in c.dropped]
    assert dropped == [(int(t[40]), int(t[49])), (int(t[49]), int(t[49]))]
    assert m.dropped == 2 and m.lost == 0 and m.streams == 1


@pytest.mark.parametrize('cut', [0, 1, 150, 299])
def test_a_jump_back_starts_a_new_stream_once(cut):
    first, second = stamps(300), stamps(200, t0=10**9 + 5 * DT)   # 0.295 s... back to 1.005
    m = StreamMonitor(jump_back_s=0.1)
    both = np.concatenate((first, second))
    kept, checks = run(m, both, [300 + cut] if 0 < cut < 200 else [])
    np.testing.assert_array_equal(kept, both)             # nothing dropped
    assert [c.restarted for c in checks].count(True) == 1 and m.streams == 2
    assert m.received == second.size and m.lost == 0 and m.dropped == 0
    assert m.rate_hz == pytest.approx(1000.0)             # measured again on the new stream


def test_a_small_step_back_is_a_reordering_not_a_new_stream():
    t = np.concatenate((stamps(100), stamps(5, t0=10**9 + 90 * DT), stamps(50, 10**9 + 100 * DT)))
    m = StreamMonitor(jump_back_s=0.5)
    kept, _ = run(m, t, [])
    assert m.streams == 1 and m.dropped == 5 and kept.size == 150


def test_bad_settings_are_refused_with_their_values():
    with pytest.raises(ConfigError, match='gap_factor=1.0'):
        StreamMonitor(gap_factor=1.0)
    with pytest.raises(ConfigError, match='check_samples=2'):
        StreamMonitor(check_samples=2)
