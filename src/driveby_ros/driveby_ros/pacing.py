"""
Flow control of the drive publishers: acknowledgement windows and even spreading.

A RELIABLE, KEEP_LAST writer drops what a reader has not acknowledged once its history is
full; a publisher that can wait (the simulator) therefore keeps at most a window of
unacknowledged messages in flight (:class:`AckGate`, on rclpy's
``Publisher.wait_for_all_acked``), so it slows down instead of overrunning a reader. A node
that processes its input in chunks (the sensor node) spreads each chunk's output evenly over
the next processing period (:class:`Spreader`), so that every sample leaves close to its own
time and not in bursts that a best-effort reader of depth 5 (``ros2 topic hz``) would lose.
"""
from __future__ import annotations

from typing import Optional, Sequence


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
