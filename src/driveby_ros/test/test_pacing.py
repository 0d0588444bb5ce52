"""AckGate, Spreader, Valve, TickThread and the input QoS, without DDS."""
import threading
import time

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


# --- Valve: an input waits while the output backlog is at its limit ----------------------

def test_valve_is_open_under_the_limit_and_waits_at_it():
    from driveby_ros.pacing import Valve
    valve = Valve(10)
    assert valve.wait(5.0) and valve.holds == 0          # open: no wait at all
    valve.update(10)
    assert not valve.is_open
    t0 = time.monotonic()
    assert not valve.wait(0.05)                          # still full after the timeout
    assert time.monotonic() - t0 >= 0.05 and valve.holds == 1
    assert valve.held_s >= 0.05


def test_valve_wakes_the_waiting_input_when_the_backlog_drains():
    from driveby_ros.pacing import Valve
    valve = Valve(3)
    valve.update(5)
    opened = []
    waiter = threading.Thread(target=lambda: opened.append(valve.wait(30.0)))
    waiter.start()
    time.sleep(0.05)
    valve.update(3)                                      # at the limit: still closed
    time.sleep(0.05)
    assert waiter.is_alive() and not opened
    valve.update(2)
    waiter.join(timeout=5.0)
    assert opened == [True] and valve.holds == 1


def test_valve_refuses_a_zero_limit():
    from driveby_ros.pacing import Valve
    with pytest.raises(ValueError, match='valve limit 0'):
        Valve(0)


# --- TickThread: ticks at the times asked, errors passed on ------------------------------

def test_tick_thread_runs_at_the_time_the_tick_asks_and_ends_on_inf():
    import math
    from driveby_ros.pacing import TickThread
    times = []

    def tick():
        times.append(time.monotonic())
        if len(times) == 5:
            return math.inf
        return times[-1] + 0.02                          # 20 ms from now
    thread = TickThread(tick, period_s=0.001)
    thread.start()
    deadline = time.monotonic() + 10.0
    while thread.alive and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not thread.alive and len(times) == 5          # ended by inf, not by stop()
    assert min(b - a for a, b in zip(times, times[1:])) >= 0.02


def test_tick_thread_passes_its_exception_to_check_once():
    from driveby_ros.pacing import TickThread

    def tick():
        raise RuntimeError('bad sample')
    thread = TickThread(tick, period_s=0.001)
    thread.start()
    deadline = time.monotonic() + 10.0
    while thread.alive and time.monotonic() < deadline:
        time.sleep(0.01)
    with pytest.raises(RuntimeError, match='bad sample'):
        thread.check()
    thread.check()                                        # raised once only
    thread.stop()


def test_tick_thread_idles_when_the_tick_returns_none_and_stops_on_request():
    from driveby_ros.pacing import TickThread
    calls = []
    thread = TickThread(lambda: calls.append(time.monotonic()), period_s=0.001, idle_s=0.05)
    thread.start()
    deadline = time.monotonic() + 10.0
    while len(calls) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    thread.stop()
    assert not thread.alive and len(calls) >= 3
    # None: the next tick idle_s later, never after the 1 ms period
    assert min(b - a for a, b in zip(calls, calls[1:])) >= 0.05
    with pytest.raises(ValueError, match='tick period 0'):
        TickThread(lambda: None, period_s=0.0)


# --- input_lag ---------------------------------------------------------------------------

def test_input_lag_is_the_clock_minus_the_newest_stamp_and_warns_over_the_limit():
    from driveby_ros.pacing import input_lag
    assert input_lag(0, 5, 1.0) == (None, None)           # no clock yet
    lag, text = input_lag(12_500_000_000, 10_000_000_000, 3.0)
    assert lag == pytest.approx(2.5) and text is None
    lag, text = input_lag(12_500_000_000, 10_000_000_000, 2.0)
    assert lag == pytest.approx(2.5) and '2.50 s behind the clock' in text
    assert input_lag(1_000, 2_000, 0.0) == (0.0, None)    # input ahead of the clock: 0


# --- the QoS of the drive readers --------------------------------------------------------

def test_input_qos_is_keep_all_with_backpressure_and_keep_last_without():
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy
    from driveby_ros.qos import input_qos
    lossless = input_qos(100, backpressure=True)
    assert lossless.history == HistoryPolicy.KEEP_ALL
    assert lossless.reliability == ReliabilityPolicy.RELIABLE
    lossy = input_qos(100, backpressure=False)
    assert (lossy.history, lossy.depth) == (HistoryPolicy.KEEP_LAST, 100)
    assert lossy.reliability == ReliabilityPolicy.RELIABLE
