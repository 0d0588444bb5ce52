"""
Flow control of the drive publishers: acknowledgement windows, input holds, even spreading.

A RELIABLE, KEEP_LAST writer drops what a reader has not acknowledged once its history is
full; a publisher that can wait (the simulator) therefore keeps at most a window of
unacknowledged messages in flight (:class:`AckGate`, on rclpy's
``Publisher.wait_for_all_acked``), so it slows down instead of overrunning a reader. A node
that processes its input in chunks (the sensor node) spreads each chunk's output evenly over
the next processing period (:class:`Spreader`), so that every sample leaves close to its own
time and not in bursts that a best-effort reader of depth 5 (``ros2 topic hz``) would lose.
A node between a waiting source and a slow reader passes the wait on (:class:`Valve`): while
its own output backlog is over a limit, its input callbacks wait instead of taking more, so
its KEEP_ALL readers fill and stop acknowledging, and the source upstream waits in turn.
The publishing of a paced node runs on a thread of its own (:class:`TickThread`) that sleeps
until the next item is due: an executor timer at 1 kHz costs more and wakes late on a busy
machine, and the executor stays free for the input callbacks (which may wait) and services.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, Optional, Sequence, Tuple


class AckGate:
    """
    Keep at most ``window`` messages of a group of RELIABLE publishers unacknowledged.

    Count with :meth:`published`; :meth:`limit` is how far the sender may go (its counter
    units, e.g. samples of the main stream); :meth:`poll` asks the publishers whether every
    message so far was acknowledged by every matched reliable reader (best-effort readers
    never acknowledge and do not count).

    Parameters
    ----------
    publishers : sequence of rclpy.publisher.Publisher
        The publishers whose readers must keep up.
    window : int
        Most messages (counter units) in flight, >= 1.

    Raises
    ------
    ValueError
        ``window`` below 1.

    """

    def __init__(self, publishers: Sequence, window: int):
        if int(window) < 1:
            msg = f'ack window {window} must be >= 1'
            raise ValueError(msg)
        self.publishers = tuple(publishers)
        self.window = int(window)
        self.sent = 0
        self.acked = 0
        self.waits = 0
        """Calls of :meth:`poll` that found messages still unacknowledged."""

    def published(self, n: int) -> None:
        """Count ``n`` more messages sent."""
        self.sent += int(n)

    @property
    def in_flight(self) -> int:
        """Messages sent but not known to be acknowledged."""
        return self.sent - self.acked

    def limit(self) -> int:
        """Return the counter value the sender may reach now (acknowledged + window)."""
        return self.acked + self.window

    def poll(self, timeout_s: float = 0.0) -> bool:
        """
        Return True if every message sent so far is acknowledged (then it counts as such).

        Parameters
        ----------
        timeout_s : float
            Longest wait for the acknowledgements, s (0: look without waiting).

        """
        from rclpy.duration import Duration

        if self.sent == self.acked:
            return True
        timeout = Duration(nanoseconds=int(max(timeout_s, 0.0) * 1e9))
        sent = self.sent
        if all(pub.wait_for_all_acked(timeout) for pub in self.publishers):
            self.acked = sent
            return True
        self.waits += 1
        return False

    def keep_window(self, timeout_s: float) -> bool:
        """
        Look at the acknowledgements once half the window is in flight; wait if it is full.

        Parameters
        ----------
        timeout_s : float
            Longest wait when the whole window is in flight, s.

        Returns
        -------
        bool
            False if the window is still full (the sender should hold back).

        """
        if self.in_flight * 2 < self.window:
            return True
        full = self.in_flight >= self.window
        return self.poll(timeout_s if full else 0.0) or not full


class Spreader:
    """
    Release queued items evenly over a period, so that output follows the input's pace.

    :meth:`push` queues ``n`` items at wall time ``now_s`` to be released evenly over the
    next ``period_s``; :meth:`due` says how many of the queue's head are due at ``now_s``.
    Items pushed while older ones wait are scheduled after them (never reordered), and
    nothing is held longer than its own slot.

    Parameters
    ----------
    period_s : float
        Span over which one push is spread, s (> 0).

    """

    def __init__(self, period_s: float):
        if not period_s > 0.0:
            msg = f'spreading period {period_s} s must be > 0'
            raise ValueError(msg)
        self.period_s = float(period_s)
        self._slots = []        # (release time of the last item of a push, count) in order
        self._queued = 0

    @property
    def queued(self) -> int:
        """Items pushed and not released yet."""
        return self._queued

    def push(self, n: int, now_s: float, period_s: Optional[float] = None) -> None:
        """
        Queue ``n`` items, spread evenly over ``(now_s, now_s + period)``.

        Parameters
        ----------
        n : int
            Number of items.
        now_s : float
            Wall time of the push, s.
        period_s : float, optional
            Span of this push, s (e.g. the time since the previous push, so that the output
            keeps the input's pace); default the spreader's period.

        """
        period = self.period_s if period_s is None or not period_s > 0.0 else period_s
        if n > 0:
            self._slots.append([float(now_s), float(now_s) + period, int(n), int(n)])
            self._queued += int(n)

    def due(self, now_s: float) -> int:
        """Return how many queued items are due at wall time ``now_s`` (and release them)."""
        released = 0
        while self._slots:
            start, end, total, left = self._slots[0]
            frac = 1.0 if now_s >= end else max(now_s - start, 0.0) / (end - start)
            out = min(left, int(frac * total + 1e-9) - (total - left))
            if out > 0:
                released += out
                left -= out
                self._slots[0][3] = left
            if left:
                break
            self._slots.pop(0)
        self._queued -= released
        return released


class Valve:
    """
    Let an input thread wait while an output backlog is at or over a limit.

    The output side reports its backlog with :meth:`update` (any thread); the input side
    calls :meth:`wait` before it takes the next message: it returns at once while the
    backlog is under ``limit``, else when the backlog falls under it or after
    ``timeout_s`` (so that a reader stalled for good still lets the node serve its
    services and shut down). ``holds`` counts the waits and ``held_s`` their total time.

    Parameters
    ----------
    limit : int
        Backlog (items) at which the input waits, >= 1.

    Raises
    ------
    ValueError
        ``limit`` below 1.

    """

    def __init__(self, limit: int):
        if int(limit) < 1:
            msg = f'valve limit {limit} must be >= 1'
            raise ValueError(msg)
        self.limit = int(limit)
        self.backlog = 0
        self.holds = 0
        self.held_s = 0.0
        self._open = threading.Condition()

    @property
    def is_open(self) -> bool:
        """Return True while the backlog is under the limit."""
        return self.backlog < self.limit

    def update(self, backlog: int) -> None:
        """Set the output backlog (items); wake a waiting input once it is under the limit."""
        with self._open:
            self.backlog = int(backlog)
            if self.is_open:
                self._open.notify_all()

    def wait(self, timeout_s: float) -> bool:
        """
        Wait until the backlog is under the limit, at most ``timeout_s``.

        Parameters
        ----------
        timeout_s : float
            Longest wait, s.

        Returns
        -------
        bool
            True if the backlog is under the limit (False: the wait timed out).

        """
        if self.is_open:
            return True
        start = time.monotonic()
        with self._open:
            self.holds += 1
            opened = self._open.wait_for(lambda: self.is_open, timeout=max(timeout_s, 0.0))
        self.held_s += time.monotonic() - start
        return opened


class TickThread:
    """
    Call ``tick()`` on a thread of its own, each time again at the wall time it returns.

    ``tick()`` returns the monotonic time (s) at which it wants to run next (never sooner
    than ``period_s`` after it started), None to run again after ``idle_s``, or ``math.inf``
    when it has nothing more to do (the thread ends). An exception raised by ``tick`` ends
    the thread; :meth:`check` (called from the node's executor, e.g. by a timer) raises it
    there, so the node fails as if the executor had run the tick.

    Parameters
    ----------
    tick : callable
        ``tick() -> float | None``, see above.
    period_s : float
        Shortest interval between two ticks, s (> 0).
    idle_s : float, optional
        Interval when ``tick`` returns None, s; default ``period_s``.
    name : str
        Thread name.

    Raises
    ------
    ValueError
        ``period_s`` not > 0.

    """

    def __init__(self, tick: Callable[[], Optional[float]], *, period_s: float,
                 idle_s: Optional[float] = None, name: str = 'tick'):
        if not period_s > 0.0:
            msg = f'tick period {period_s} s must be > 0'
            raise ValueError(msg)
        self.period_s = float(period_s)
        self.idle_s = self.period_s if idle_s is None else float(idle_s)
        self._tick = tick
        self._stop = threading.Event()
        self._error = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    @property
    def alive(self) -> bool:
        """Return True while the thread runs."""
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                woke = time.monotonic()
                due = self._tick()
                if due is not None and math.isinf(due):
                    return
                wake = woke + self.idle_s if due is None else max(due, woke + self.period_s)
                delay = wake - time.monotonic()
                if delay > 0.0:
                    self._stop.wait(delay)
        except Exception as exc:        # noqa: B902 - handed to the executor by check()
            self._error = exc

    def check(self) -> None:
        """Raise the exception that ended the thread, once (in the caller's thread)."""
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop the thread and wait for it, at most ``timeout_s`` s."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)


def input_lag(clock_ns: int, newest_ns: int,
              warn_s: float) -> Tuple[Optional[float], Optional[str]]:
    """
    Return how far a node's newest input stamp is behind its clock, and a warning over it.

    Parameters
    ----------
    clock_ns : int
        The node's clock now (sim time with ``use_sim_time``), ns; 0 or less: no clock yet.
    newest_ns : int
        Stamp of the newest input sample taken, ns.
    warn_s : float
        Lag above which the warning text is returned, s.

    Returns
    -------
    (float or None, str or None)
        Lag (s, >= 0; None without a clock) and the warning (None at or under ``warn_s``).

    """
    if clock_ns <= 0:
        return None, None
    lag_s = max(clock_ns - newest_ns, 0) * 1e-9
    if lag_s <= warn_s:
        return lag_s, None
    return lag_s, (f'input is {lag_s:.2f} s behind the clock (newest stamp '
                   f'{newest_ns * 1e-9:.3f} s, clock {clock_ns * 1e-9:.3f} s)')
