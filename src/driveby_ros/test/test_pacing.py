"""AckGate and Spreader with stand-in publishers (no DDS)."""
from hypothesis import given, settings, strategies as st
import pytest

from driveby_ros.pacing import AckGate, Spreader


class FakePublisher:
    """Acknowledges everything once ``acked`` is set; counts the calls."""

    def __init__(self):
        self.acked = False
        self.timeouts = []

    def wait_for_all_acked(self, timeout):
        self.timeouts.append(timeout.nanoseconds)
        return self.acked


def test_gate_limit_moves_only_when_every_publisher_acknowledged():
    a, b = FakePublisher(), FakePublisher()
    gate = AckGate([a, b], 100)
    assert gate.limit() == 100 and gate.poll() and not a.timeouts   # nothing sent: no call
    gate.published(80)
    a.acked = True
    assert not gate.poll(0.002) and gate.limit() == 100 and gate.waits == 1
    assert a.timeouts == [2_000_000]
    b.acked = True
    assert gate.poll() and gate.limit() == 180 and gate.in_flight == 0


def test_keep_window_looks_at_half_and_waits_only_when_full():
    pub = FakePublisher()
    gate = AckGate([pub], 10)
    gate.published(4)
    assert gate.keep_window(1.0) and not pub.timeouts     # under half: no look
    gate.published(2)
    assert gate.keep_window(1.0) and pub.timeouts == [0]  # half: look, do not wait
    gate.published(4)
    assert not gate.keep_window(1.0) and pub.timeouts[-1] == 1_000_000_000
    pub.acked = True
    assert gate.keep_window(1.0) and gate.limit() == 20


def test_gate_refuses_an_empty_window():
    with pytest.raises(ValueError, match='window 0'):
        AckGate([], 0)


@settings(max_examples=60, deadline=None)
@given(pushes=st.lists(st.tuples(st.integers(0, 40), st.floats(0.0, 0.05)), min_size=1,
                       max_size=30),
       tick=st.floats(0.0002, 0.01))
def test_spreader_releases_every_item_once_never_ahead_of_the_even_schedule(pushes, tick):
    period = 0.02
    s = Spreader(period)
    now, released, done = 0.0, 0, []

    def schedule(t):
        return sum(min(n, int((t - t0) / period * n + 1e-9)) for n, t0 in done)

    for n, wait in pushes:
        until = now + wait
        while now < until:
            now += tick
            released += s.due(now)
            assert released <= schedule(now)
        s.push(n, now)
        done.append((n, now))
    now += len(pushes) * period + tick
    released += s.due(now)
    assert released == sum(n for n, _ in done) and s.queued == 0


def test_spreader_spreads_one_push_evenly():
    s = Spreader(0.02)
    s.push(20, 0.0)
    counts = [s.due(0.001 * (k + 1)) for k in range(20)]
    assert counts == [1] * 20                                # one per millisecond


def test_spreader_refuses_a_zero_period():
    with pytest.raises(ValueError, match='period 0'):
        Spreader(0.0)
