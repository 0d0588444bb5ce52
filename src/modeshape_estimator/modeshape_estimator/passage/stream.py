"""
A live feed whose clock may jump back: a stamp going back starts a new stream.

Sim time jumps back when a new drive starts or a bag is played again. Handing such stamps
to a :class:`~.buffer.PassageBuffer` would be an error (time must not go backwards);
:class:`LiveStream` instead closes the open stream - its open passage comes out as
partial, never mixed with the new samples - and starts a new buffer with the samples
from the jump on. It reports the restart once (:class:`StreamRestart`), not per sample.

The two topics jump at slightly different moments. After one stream jumped, samples of
the other that still continue the old clock (not older than its last stamp, and less than
the jump's size past it) are leftovers of the old stream: they are dropped and counted
until that stream jumps too (a stream that goes on past that span never jumps: its
samples are taken again).

A stamp that goes back by less than ``min_jump_s`` is a sample out of order, not a new
drive: it is dropped and counted.
"""
from typing import Callable, Dict, List, NamedTuple, Optional

import numpy as np

from .buffer import PassageBuffer
from .checks import as_stamps
from .record import NS, Passage

__all__ = ['FeedResult', 'LiveStream', 'StreamRestart']


class StreamRestart(NamedTuple):
    """A jump back of a stream's clock that started a new stream (stamps in ns)."""

    stream: str         # 'imu' or 'odom': the stream that jumped first
    from_ns: int        # its last stamp before the jump
    to_ns: int          # its first stamp after the jump
    closed: int         # passages the old stream still gave when it was closed

    @property
    def text(self) -> str:
        """Return the one log line of the restart."""
        return (f'{self.stream} stamps jumped back by {(self.from_ns - self.to_ns) / NS:.3f} s '
                f'({self.from_ns} -> {self.to_ns} ns): a new drive or a replay; new stream '
                f'started, the open stream closed ({self.closed} passage(s) flushed)')


class FeedResult(NamedTuple):
    """What one :meth:`LiveStream.feed` gave."""

    passages: List[Passage]             # completed passages, old stream's first
    epochs: List[int]                   # the stream (0, 1, ... restarts) each came from
    restarts: List[StreamRestart]       # new streams started by this call
    dropped: int                        # samples dropped (out of order, old-stream leftovers)


def _take(arrays, sl):
    return tuple(a[sl] for a in arrays)


def _first_back(t: np.ndarray, last: Optional[int]) -> Optional[int]:
    """Return the index of the first stamp older than its predecessor (or ``last``)."""
    if t.size == 0:
        return None
    if last is not None and t[0] < last:
        return 0
    bad = np.flatnonzero(np.diff(t) < 0)
    return int(bad[0]) + 1 if bad.size else None


class LiveStream:
    """
    Cut passages from a live feed whose clock may jump back.

    Parameters
    ----------
    make_buffer : callable
        Returns a new, empty :class:`~.buffer.PassageBuffer` (called at start and on every
        restart).
    min_jump_s : float
        A stamp going back by at least this much starts a new stream, s; by less, the
        sample is out of order and dropped.

    """

    def __init__(self, make_buffer: Callable[[], PassageBuffer], *, min_jump_s: float = 1.0):
        self._make = make_buffer
        self.min_jump_ns = int(round(min_jump_s * NS))
        self.buffer = make_buffer()
        self.dropped = 0                    # samples dropped so far
        self.restarts = 0                   # new streams started so far
        self._ceiling: Dict[str, tuple] = {}    # stream -> (its old last stamp, end of leftovers)

    def reset(self) -> None:
        """Start from an empty buffer (new settings), dropping what the old one held."""
        self.buffer = self._make()
        self._ceiling = {}

    def flush(self) -> FeedResult:
        """
        End the drive: close the open passage (as partial), cut what is pending, start anew.

        Returns
        -------
        FeedResult
            The passages the old buffer still held (no restart, nothing dropped).

        """
        closed = self.buffer.finish()
        epoch = self.restarts
        self.reset()
        return FeedResult(closed, [epoch] * len(closed), [], 0)

    def feed(self, *, imu: Optional[tuple] = None, odom: Optional[tuple] = None) -> FeedResult:
        """
        Hand a batch of samples of both streams to the buffer.

        Parameters
        ----------
        imu : tuple (t_ns, f_m_s2), optional
            IMU stamps (ns) and specific force ((N,) or (N, 3), m/s^2).
        odom : tuple (t_ns, x_m, v_m_s), optional
            Odometry stamps (ns), chainage (m) and speed (m/s).

        Returns
        -------
        FeedResult
            Passages completed, restarts, samples dropped by this call.

        Raises
        ------
        PassageError
            If the arrays are malformed (the buffer's own checks).

        """
        batch = {}
        for name, arrays in (('odom', odom), ('imu', imu)):
            if arrays is not None:
                batch[name] = (as_stamps(arrays[0], f'{name}_t_ns'),) + tuple(
                    np.asarray(a, dtype=np.float64) for a in arrays[1:])
        out = FeedResult([], [], [], 0)
        while batch:
            batch, out = self._step(batch, out)
        self.dropped += out.dropped
        return out

    def _step(self, batch, out: FeedResult):
        """Feed both streams up to the first jump; restart there; return what is left."""
        passages, epochs, restarts, dropped = out

        def emit(got):
            passages.extend(got)
            epochs.extend([self.restarts] * len(got))
        jumps = {}
        for name in list(batch):
            arrays = batch[name]
            k = self._leftovers(name, arrays)
            dropped += k
            arrays = _take(arrays, slice(k, None))
            while arrays[0].size:
                last = self._last(name)
                j = _first_back(arrays[0], last)
                if j is None:
                    emit(self._add(name, arrays))
                    arrays = _take(arrays, slice(0, 0))
                    break
                emit(self._add(name, _take(arrays, slice(0, j))))
                prev = int(arrays[0][j - 1]) if j > 0 else last
                if prev - int(arrays[0][j]) < self.min_jump_ns:     # out of order: drop it
                    dropped += 1
                    arrays = _take(arrays, slice(j + 1, None))
                    continue
                jumps[name] = (prev, int(arrays[0][j]))
                arrays = _take(arrays, slice(j, None))
                break
            batch[name] = arrays
        if not jumps:
            return {}, FeedResult(passages, epochs, restarts, dropped)
        closed = self.buffer.finish()
        emit(closed)
        first = 'odom' if 'odom' in jumps else 'imu'
        restarts.append(self._restart(first, *jumps[first], len(closed), jumped=set(jumps)))
        rest = {n: a for n, a in batch.items() if a[0].size}
        return rest, FeedResult(passages, epochs, restarts, dropped)

    def _last(self, name):
        imu_last, odom_last = self.buffer.last_stamps_ns
        return imu_last if name == 'imu' else odom_last

    def _add(self, name, arrays) -> List[Passage]:
        if arrays[0].size == 0:
            return []
        if name == 'imu':
            return self.buffer.add_imu(*arrays)
        return self.buffer.add_odom(*arrays)

    def _leftovers(self, name, arrays) -> int:
        """Count the leading samples of ``name`` that still continue the old clock."""
        if name not in self._ceiling:
            return 0
        ceiling, limit = self._ceiling[name]
        t = arrays[0]
        old = (t >= ceiling) & (t < limit)
        k = old.size if old.all() else int(np.argmax(~old))     # leading run on the old clock
        if k < old.size:
            del self._ceiling[name]     # this stream jumped too (or never will)
        return k

    def _restart(self, name, from_ns, to_ns, closed, *, jumped):
        jump = from_ns - to_ns
        ceilings = {s: (t, t + jump) for s, t in zip(('imu', 'odom'), self.buffer.last_stamps_ns)
                    if s not in jumped and t is not None}
        self.buffer = self._make()
        self._ceiling = ceilings
        self.restarts += 1
        return StreamRestart(name, from_ns, to_ns, closed)
