"""
Find crossings of the bridge on the odometry: a small state machine over chainage samples.

A crossing runs between the two supports in either direction: forward (chainage rising,
entry at 0, exit at ``L``) or reverse (chainage falling, entry at ``L``, exit at 0), as a
vehicle driving back and forth, or a fleet vehicle, does half the time. The tracker follows
the *progress* ``s`` over the bridge (``x`` forward, ``L - x`` in reverse), so one set of
rules serves both directions:

* entry is the last crossing of a support before the vehicle moves on; a dip back over the
  entry support shorter than ``reverse_tolerance_m`` right after entry is position noise;
* exit is the first crossing of the far support; both are interpolated linearly in time;
* progress that falls by more than ``reverse_tolerance_m`` below its maximum is a vehicle
  that *reversed*; one slower than ``min_speed_m_s`` for ``stop_duration_s`` *stopped*;
  one on the bridge longer than ``max_crossing_s`` is *too long*;
* a record that starts on the bridge gives a partial crossing (entry not seen).

A chainage reset (the chainage jumps from beyond ``L`` back below 0: a new approach) or a
confirmed entry of the next crossing ends the record of the crossings still waiting for
their exit margin, so two passages never share samples.
"""
from driveby_common.kinds import StrEnum
import math
from typing import Callable, NamedTuple, Optional

from .record import Direction, NS, PassageConfig, Problem

__all__ = ['Crossing', 'CrossingTracker', 'VehicleState']


class VehicleState(StrEnum):
    """Where the vehicle is relative to the bridge (compares equal to its string value)."""

    UNKNOWN = 'unknown'     # no odometry yet
    APPROACH = 'approach'   # before the chainage-0 support (chainage < 0)
    ON = 'on'               # on the bridge, entry seen
    PARTIAL = 'partial'     # on the bridge, entry not seen (record started there)
    AFTER = 'after'         # beyond the chainage-L support (chainage > L)
    REJECTED = 'rejected'   # on the bridge after a rejected crossing


class Crossing(NamedTuple):
    """
    One crossing found on the odometry (stamps in ns).

    ``end_ns`` is the last stamp the cut needs IMU data up to (before the margin);
    ``start_limit_ns`` / ``end_limit_ns`` bound the record to this crossing's approach and
    departure (None: unbounded).
    """

    entry_ns: Optional[int]
    exit_ns: Optional[int]
    end_ns: int
    problem: Problem
    reason: str
    start_limit_ns: Optional[int] = None
    end_limit_ns: Optional[int] = None
    direction: Direction = Direction.FORWARD


def cross_time(tp: int, xp: float, t: int, x: float, level: float) -> int:
    """
    Return the stamp where the chainage crosses ``level`` between two odometry samples.

    Parameters
    ----------
    tp, t : int
        Stamps of the two samples, ns.
    xp, x : float
        Their chainages, m.
    level : float
        Chainage crossed, m.

    Returns
    -------
    int
        Linearly interpolated stamp (clipped to [tp, t]), ns.

    """
    if x == xp:
        return int(t)
    frac = (level - xp) / (x - xp)
    return int(tp + round(min(max(frac, 0.0), 1.0) * (t - tp)))


class CrossingTracker:
    """
    State machine over odometry samples that emits :class:`Crossing` events.

    Parameters
    ----------
    length_m : float
        Bridge length, m.
    config : PassageConfig
        Tolerances (reverse, stop, longest crossing).
    on_reset : callable, optional
        Called with a stamp (ns) past which no pending crossing's record may reach (a
        chainage reset or the confirmed entry of the next crossing).

    """

    def __init__(self, length_m: float, config: PassageConfig, *,
                 on_reset: Optional[Callable[[int], None]] = None):
        self.length_m = length_m
        self.cfg = config
        self.on_reset = on_reset
        self.state = VehicleState.UNKNOWN
        self.last = None            # (t_ns, x_m)
        self.entry_ns = None
        self.start_ns = None        # first stamp of a partial crossing
        self.direction = Direction.FORWARD
        self.s_max = -math.inf      # furthest progress over the bridge, m
        self.committed = False      # progress beyond the noise tolerance: a real crossing
        self.slow_since = None
        self.approach_since = None  # stamp that began this approach (reset or last exit)

    @property
    def progress_m(self) -> Optional[float]:
        """Return the distance covered over the bridge in an open crossing, m (or None)."""
        if self.state != VehicleState.ON or self.last is None:
            return None
        return self._progress(self.last[1])

    def _progress(self, x_m: float) -> float:
        return x_m if self.direction == Direction.FORWARD else self.length_m - x_m

    def feed(self, t_ns: int, x_m: float, v_m_s: float) -> Optional[Crossing]:
        """
        Process one odometry sample.

        Parameters
        ----------
        t_ns : int
            Stamp, ns (non-decreasing over calls).
        x_m, v_m_s : float
            Chainage (m) and speed (m/s).

        Returns
        -------
        Crossing or None
            The crossing this sample ended, if any.

        """
        prev, self.last = self.last, (t_ns, x_m)
        since = self.approach_since     # this approach's start, before the sample moves it
        if self.state == VehicleState.UNKNOWN:
            self._first(t_ns, x_m)
            return None
        if self.state == VehicleState.ON:
            event = self._on(prev, t_ns, x_m, v_m_s)
        else:
            event = self._off(prev, t_ns, x_m)
        if event is not None and since is not None:
            event = event._replace(start_limit_ns=since)
        return event

    def _first(self, t_ns, x_m):
        if x_m <= 0.0:      # a record that starts exactly at the entry has seen it
            self.state = VehicleState.APPROACH
        elif x_m <= self.length_m:
            self.state = VehicleState.PARTIAL
            self.start_ns = t_ns
        else:
            self.state = VehicleState.AFTER

    def _reset(self, t_prev, t_ns):
        self.state = VehicleState.APPROACH
        self.approach_since = t_ns
        if self.on_reset is not None:
            self.on_reset(t_prev)

    def _off(self, prev, t_ns, x_m):
        """Off the bridge (or partial / rejected on it): wait for an entry or a reset."""
        L = self.length_m
        tp, xp = prev
        st = self.state
        if st == VehicleState.APPROACH:
            if 0.0 <= x_m <= L:
                self._enter(cross_time(tp, xp, t_ns, x_m, 0.0), x_m, Direction.FORWARD)
            elif x_m > L:   # jumped over the whole bridge between two samples
                self.state = VehicleState.AFTER
            return None
        if st == VehicleState.AFTER and 0.0 <= x_m <= L and xp > L:
            self._enter(cross_time(tp, xp, t_ns, x_m, L), x_m, Direction.REVERSE)
            return None
        if st == VehicleState.PARTIAL:
            if x_m > L:
                self.state = VehicleState.AFTER
                exit_ns = cross_time(tp, xp, t_ns, x_m, L)
                reason = 'recording started with the vehicle on the bridge (entry not seen)'
                return Crossing(None, exit_ns, exit_ns, Problem.PARTIAL_ENTRY, reason)
            if x_m < 0.0:
                self._reset(tp, t_ns)
            return None
        # 'after' or 'rejected': wait for a new approach (chainage reset) or the far side
        if x_m < 0.0:
            self._reset(tp, t_ns)
        elif x_m > L:
            self.state = VehicleState.AFTER
        return None

    def _on(self, prev, t_ns, x_m, v_m_s):
        """On the bridge after an entry: exit, noise, reversal, stop or a too long crossing."""
        cfg = self.cfg
        L = self.length_m
        forward = self.direction == Direction.FORWARD
        s = self._progress(x_m)
        if s >= L:
            self._commit()
            self.state = VehicleState.AFTER if forward else VehicleState.APPROACH
            exit_ns = cross_time(prev[0], prev[1], t_ns, x_m, L if forward else 0.0)
            self.approach_since = exit_ns     # a crossing back begins where this one ended
            return Crossing(self.entry_ns, exit_ns, exit_ns, Problem.NONE, '',
                            direction=self.direction)
        if s < self.s_max - cfg.reverse_tolerance_m:
            if s < 0.0 and self.s_max <= cfg.reverse_tolerance_m:
                # position noise around the entry support
                self.state = VehicleState.APPROACH if forward else VehicleState.AFTER
                return None
            self.state = VehicleState.REJECTED
            reason = (f'vehicle reversed on the bridge: chainage {"fell" if forward else "rose"} '
                      f'from {self._progress(self.s_max):.2f} m to {x_m:.2f} m (tolerance '
                      f'{cfg.reverse_tolerance_m} m)')
            return self._rejected(t_ns, Problem.REVERSED, reason)
        self.s_max = max(self.s_max, s)
        if self.s_max > cfg.reverse_tolerance_m:
            self._commit()
        speed = v_m_s if forward else abs(v_m_s)
        if speed < cfg.min_speed_m_s:
            if self.slow_since is None:
                self.slow_since = t_ns
            if (t_ns - self.slow_since) / NS >= cfg.stop_duration_s:
                self.state = VehicleState.REJECTED
                reason = (f'vehicle stopped on the bridge at chainage {x_m:.2f} m: speed '
                          f'{v_m_s:.3f} m/s below min_speed_m_s={cfg.min_speed_m_s} for '
                          f'{cfg.stop_duration_s} s')
                return self._rejected(t_ns, Problem.STOPPED, reason)
        else:
            self.slow_since = None
        if (t_ns - self.entry_ns) / NS > cfg.max_crossing_s:
            self.state = VehicleState.REJECTED
            reason = (f'crossing longer than max_crossing_s={cfg.max_crossing_s} s '
                      f'(at chainage {x_m:.2f} m)')
            return self._rejected(t_ns, Problem.TOO_LONG, reason)
        return None

    def _rejected(self, t_ns, problem, reason):
        return Crossing(self.entry_ns, None, t_ns, problem, reason, direction=self.direction)

    def _enter(self, entry_ns, x_m, direction):
        self.state = VehicleState.ON
        self.entry_ns = entry_ns
        self.direction = direction
        self.s_max = self._progress(x_m)
        self.committed = False
        self.slow_since = None

    def _commit(self):
        """Confirm the open crossing: records of earlier crossings end at its entry."""
        if not self.committed:
            self.committed = True
            if self.on_reset is not None:
                self.on_reset(self.entry_ns)

    def finish(self) -> Optional[Crossing]:
        """
        Close an open crossing at the end of the drive.

        Returns
        -------
        Crossing or None
            A partial crossing when the vehicle was on the bridge, else None.

        """
        if self.state not in (VehicleState.ON, VehicleState.PARTIAL) or self.last is None:
            return None
        t_ns = self.last[0]
        state, self.state = self.state, VehicleState.AFTER
        if state == VehicleState.ON:
            reason = 'recording ended with the vehicle on the bridge (exit not seen)'
            return Crossing(self.entry_ns, None, t_ns, Problem.PARTIAL_EXIT, reason,
                            direction=self.direction)
        reason = 'recording started and ended with the vehicle on the bridge'
        return Crossing(None, None, t_ns, Problem.PARTIAL_ENTRY, reason)

    def keep_from_ns(self) -> Optional[int]:
        """Return the oldest stamp the open state may still need (before the margin), ns."""
        if self.state == VehicleState.ON:
            return self.entry_ns
        if self.state == VehicleState.PARTIAL:
            return self.start_ns
        return self.last[0] if self.last is not None else None
