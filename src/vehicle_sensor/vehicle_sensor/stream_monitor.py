"""
The checks of an incoming sample stream: rate, gaps, stamp order and time jumps.

One place for the rules that ``vehicle_sensor_node`` applies to ``/bridge_sim/imu`` (and the
offline ``simulate`` to the stream it generates, so both measure the rate the same way):

- the rate is the median interval of the first ``check_samples`` stamps of a stream, or the
  given rate, checked against them (over ``tolerance`` apart raises :class:`RateError`);
- an interval longer than ``gap_factor`` nominal periods is a gap; its missing samples are
  counted as lost (:attr:`StreamMonitor.lost`, :attr:`StreamMonitor.loss_fraction`);
- a stamp that does not follow every earlier one of the stream is dropped (reordered or
  repeated sample);
- a stamp more than ``jump_back_s`` before the newest one starts a new stream (a new drive,
  a bag played again): the counters of the stream restart, the rate is measured again and
  the caller resets its models (one event, not one dropped sample per message).

ROS-free: :meth:`StreamMonitor.check` takes int64 ns stamps and returns what to keep.
"""
from __future__ import annotations

from typing import NamedTuple, Optional, Tuple

import numpy as np

from vehicle_sensor.errors import ConfigError, RateError

RATE_TOLERANCE = 0.01
"""Largest relative difference between a given and the measured input rate."""
JUMP_BACK_S = 0.5
"""A stamp this far (s) before the newest one starts a new stream; less is a reordering."""


class Gap(NamedTuple):
    """Samples missing between two consecutive kept stamps."""

    start_ns: int
    end_ns: int
    missing: int


class StreamCheck(NamedTuple):
    """What :meth:`StreamMonitor.check` found in a chunk of stamps."""

    stop: int
    """The chunk's stamps ``[0, stop)`` were examined; from ``stop`` on a new stream
    starts (call :meth:`StreamMonitor.check` again with the rest)."""
    keep: np.ndarray
    """Mask over ``[0, stop)``: the samples in stamp order, to process."""
    restarted: bool
    """These samples begin a new stream after a time jump back (reset the models first)."""
    dropped: Tuple[Tuple[int, int], ...]
    """``(stamp, newest stamp before it)`` of the samples dropped as out of order, ns."""
    gaps: Tuple[Gap, ...]
    measured_hz: Optional[float]
    """The rate, when it became known with this chunk (else None)."""


class StreamMonitor:
    """
    Check a stream of stamps chunk by chunk.

    Parameters
    ----------
    rate_hz : float
        Expected rate, Hz; 0 = measure it from the first stamps of each stream.
    check_samples : int
        Number of first stamps whose median interval gives the rate (>= 3).
    gap_factor : float
        An interval longer than this many nominal periods is a gap (> 1).
    jump_back_s : float
        A stamp this much (s) before the newest one starts a new stream (> 0).
    tolerance : float
        Largest relative mismatch of a given rate and the measured one.
    name : str
        Stream name for messages (topic).

    Raises
    ------
    ConfigError
        A parameter outside its range.

    """

    def __init__(self, *, rate_hz: float = 0.0, check_samples: int = 20,
                 gap_factor: float = 1.5, jump_back_s: float = JUMP_BACK_S,
                 tolerance: float = RATE_TOLERANCE, name: str = 'stream'):
        if not (rate_hz >= 0.0 and check_samples >= 3 and gap_factor > 1.0
                and jump_back_s > 0.0):
            msg = (f'{name}: rate_hz={rate_hz} (>= 0), check_samples={check_samples} (>= 3), '
                   f'gap_factor={gap_factor} (> 1), jump_back_s={jump_back_s} (> 0)')
            raise ConfigError(msg)
        self.given_hz = float(rate_hz)
        self.check_samples = int(check_samples)
        self.gap_factor = float(gap_factor)
        self.jump_back_ns = int(jump_back_s * 1e9)
        self.tolerance = float(tolerance)
        self.name = name
        self.streams = 0
        """Streams seen so far (1 after the first stamp; each time jump adds one)."""
        self._reset()

    def _reset(self) -> None:
        self.rate_hz = None
        self.received = 0
        self.lost = 0
        self.dropped = 0
        self.gap_count = 0
        self.last_ns = None
        self._first = np.empty(0, np.int64)

    @property
    def loss_fraction(self) -> float:
        """Lost samples over the samples the stream should have had (0 with none)."""
        total = self.received + self.lost
        return self.lost / total if total else 0.0

    def summary(self) -> str:
        """One line on the current stream: samples, gaps, losses, drops."""
        return (f'{self.name}: {self.received} samples, {self.gap_count} gap(s), '
                f'{self.lost} lost ({100.0 * self.loss_fraction:.2f} %), {self.dropped} '
                'out of order')

    def check(self, t_ns: np.ndarray) -> StreamCheck:
        """
        Examine a chunk of stamps (up to the first time jump back).

        Parameters
        ----------
        t_ns : numpy.ndarray
            Stamps in arrival order, int64 ns.

        Returns
        -------
        StreamCheck

        Raises
        ------
        RateError
            A given rate differs from the measured one by more than the tolerance.

        """
        t = np.asarray(t_ns, dtype=np.int64)
        restarted = bool(t.size) and self.last_ns is not None and (
            int(t[0]) < self.last_ns - self.jump_back_ns)
        if restarted:
            self._reset()
        if t.size and (restarted or not self.streams):
            self.streams += 1
        floor = np.iinfo(np.int64).min if self.last_ns is None else self.last_ns
        before = np.maximum.accumulate(np.concatenate(([floor], t[:-1])))
        jumps = np.flatnonzero(t[1:] < before[1:] - self.jump_back_ns) + 1
        stop = int(jumps[0]) if jumps.size else t.size
        t, before = t[:stop], before[:stop]
        keep = t > before
        if self.last_ns is None and stop:
            keep[0] = True
        dropped = tuple((int(a), int(b)) for a, b in zip(t[~keep], before[~keep]))
        kept = t[keep]
        self.dropped += len(dropped)
        self.received += kept.size
        prev = self.last_ns
        if kept.size:
            self.last_ns = int(kept[-1])
        measured = None
        if self.rate_hz is None:
            self._first = np.concatenate((self._first, kept))
            if self._first.size < self.check_samples:
                return StreamCheck(stop, keep, restarted, dropped, (), None)
            measured = self._measure(self._first[:self.check_samples])
            kept, prev = self._first, None
            self._first = self._first[:0]
        gaps = self._gaps(prev, kept)
        return StreamCheck(stop, keep, restarted, dropped, gaps, measured)

    def _measure(self, t: np.ndarray) -> float:
        measured_hz = 1e9 / float(np.median(np.diff(t)))
        given = self.given_hz
        if given > 0.0 and abs(measured_hz - given) > self.tolerance * given:
            msg = (f'input_rate_hz={given:g} Hz but {self.name} stamps give '
                   f'{measured_hz:.6g} Hz (median of {t.size - 1} intervals); set '
                   'input_rate_hz to 0.0 to use the measured rate')
            raise RateError(msg)
        self.rate_hz = given if given > 0.0 else measured_hz
        return measured_hz

    def _gaps(self, prev_ns: Optional[int], t: np.ndarray) -> Tuple[Gap, ...]:
        stamps = t if prev_ns is None else np.concatenate(([prev_ns], t))
        period_ns = 1e9 / self.rate_hz
        d = np.diff(stamps)
        gaps = []
        for i in np.flatnonzero(d > self.gap_factor * period_ns):
            a, b = int(stamps[i]), int(stamps[i + 1])
            gaps.append(Gap(a, b, int(round((b - a) / period_ns)) - 1))
        self.gap_count += len(gaps)
        self.lost += sum(g.missing for g in gaps)
        return tuple(gaps)
