"""
The streaming passage cutter and its offline front, one implementation.

:class:`PassageBuffer` is fed sample by sample; :func:`extract_passages` feeds a whole
drive through the same buffer.

Inputs are what a recorded drive or the live topics give (stamps in integer nanoseconds):

* IMU: stamps and specific force, either vertical only ``(N,)`` (m/s^2, +g at rest) or
  the sensor's three axes ``(N, 3)`` (the vertical is then the measured gravity direction);
* odometry: stamps, chainage along the deck from the chainage-0 support (m) and speed (m/s).

The buffer's memory is bounded: off the bridge it keeps ``max_margin_s`` of samples; on the
bridge at most ``max_crossing_s`` (a longer crossing is rejected as too long). A known delay
of the accelerometer data behind its stamps (``imu_delay_s``) is taken off the IMU stamps
first; uncorrected, it shifts the shapes by ``v x delay``.
"""
import math
from typing import List, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, PassageError
from .checks import as_stamps, check_order, MAX_ABS_M_S2
from .cutting import cut_crossing, Samples
from .record import NS, Passage, PassageConfig
from .tracker import CrossingTracker, VehicleState

__all__ = ['extract_passages', 'PassageBuffer']


class _Store:
    """Growable, trimmable column store (int64 stamps + float64 columns)."""

    def __init__(self, n_cols):
        self.t = np.empty(0, np.int64)
        self.cols = [np.empty(0) for _ in range(n_cols)]
        self.start = 0
        self.end = 0

    def __len__(self):
        return self.end - self.start

    def append(self, t, cols):
        n = t.size
        if self.end + n > self.t.size:
            size = len(self)
            cap = max(2 * (size + n), 1024)
            new_t = np.empty(cap, np.int64)
            new_t[:size] = self.t[self.start:self.end]
            self.t = new_t
            for i, c in enumerate(self.cols):
                new_c = np.empty(cap)
                new_c[:size] = c[self.start:self.end]
                self.cols[i] = new_c
            self.start, self.end = 0, size
        self.t[self.end:self.end + n] = t
        for c, v in zip(self.cols, cols):
            c[self.end:self.end + n] = v
        self.end += n

    def view(self):
        sl = slice(self.start, self.end)
        return self.t[sl], [c[sl] for c in self.cols]

    def last_t(self):
        return int(self.t[self.end - 1]) if len(self) else None

    def trim_before(self, t_ns):
        if len(self) == 0:
            return
        k = int(np.searchsorted(self.t[self.start:self.end], t_ns, side='left'))
        self.start += k


def _imu_values(f_m_s2, t: np.ndarray) -> np.ndarray:
    """Return the specific force as (N,) or (N, 3) float64, checked against the stamps."""
    f = np.asarray(f_m_s2, dtype=np.float64)
    if f.ndim == 1 and f.shape == (3,) and t.shape == (1,):
        f = f.reshape(1, 3)         # one three-axis sample
    f = np.atleast_1d(f)
    if f.shape[:1] != t.shape or (f.ndim == 2 and f.shape[1] != 3) or f.ndim > 2:
        msg = (f'imu_f has shape {f.shape}, stamps have {t.shape}: expected ({t.size},) '
               f'(vertical) or ({t.size}, 3) (sensor axes)')
        raise PassageError(msg)
    return f


class PassageBuffer:
    """
    Streaming passage cutter for a node: feed samples, get completed passages.

    Parameters
    ----------
    bridge_length_m : float
        Length of the bridge along the chainage, m (> 0).
    config : PassageConfig, optional
        Cutter options (defaults if None).
    source : str
        Recorded in each passage ('live' or a bag path).

    Raises
    ------
    ConfigError
        If ``bridge_length_m`` is not a finite number > 0.

    Notes
    -----
    ``add_imu`` and ``add_odom`` take one sample (scalars) or arrays, in time order per
    stream (the two streams may interleave in any order). Each returns the list of
    passages completed by the call, in crossing order: complete ones once the IMU has
    covered the exit margin (or lags the odometry by ``imu_timeout_s``), partial and
    rejected ones as soon as they are known. A call whose stamps go backwards raises
    :class:`~modeshape_estimator.errors.TimeOrderError` and leaves the buffer unchanged.
    Two passages are never mixed: each cut only uses samples inside its own window.

    """

    def __init__(self, *, bridge_length_m: float, config: Optional[PassageConfig] = None,
                 source: str = 'live', _bounded: bool = True):
        if not (isinstance(bridge_length_m, (int, float)) and math.isfinite(bridge_length_m)
                and bridge_length_m > 0):
            msg = f'bridge_length_m={bridge_length_m!r} must be a finite number > 0'
            raise ConfigError(msg)
        self.length_m = float(bridge_length_m)
        self.config = config if config is not None else PassageConfig()
        self.source = source
        self._imu = None            # _Store of 1 (vertical) or 3 (sensor axes) columns
        self._odom = _Store(2)
        self._tracker = CrossingTracker(self.length_m, self.config, on_reset=self._on_reset)
        self._pending = []
        self._count = 0
        self._imu_last = None
        self._odom_last = None
        self._bounded = _bounded     # False: offline use, keep everything, no timeouts

    @property
    def state(self) -> VehicleState:
        """Where the vehicle is: unknown, approach, on, partial, after or rejected."""
        return self._tracker.state

    @property
    def holds_crossing(self) -> bool:
        """Return True while a crossing is open or waits for its cut (a flush would emit)."""
        return bool(self._pending) or self.state in (VehicleState.ON, VehicleState.AFTER,
                                                     VehicleState.PARTIAL)

    @property
    def buffered_samples(self) -> int:
        """IMU samples currently held (bounded, see the module notes)."""
        return len(self._imu) if self._imu is not None else 0

    @property
    def last_stamps_ns(self) -> Tuple[Optional[int], Optional[int]]:
        """Return the last accepted (IMU, odometry) stamps, ns (None before the first)."""
        return self._imu_last, self._odom_last

    def progress(self) -> Optional[float]:
        """Return the fraction of the bridge covered in an open crossing (0-1), or None."""
        s = self._tracker.progress_m
        return None if s is None else float(np.clip(s / self.length_m, 0.0, 1.0))

    def add_imu(self, t_ns: ArrayLike, f_m_s2: ArrayLike) -> List[Passage]:
        """
        Add IMU samples; return the passages they complete.

        Parameters
        ----------
        t_ns : int or array_like
            Stamps, ns.
        f_m_s2 : float or array_like
            Specific force, m/s^2: vertical ``(N,)`` or sensor axes ``(N, 3)`` (the same
            layout on every call).

        Returns
        -------
        list of Passage
            Passages completed by this call, in crossing order.

        Raises
        ------
        TimeOrderError
            If the stamps go backwards (the buffer is left unchanged).
        PassageError
            If the shapes do not match or the layout changes between calls.

        """
        t = as_stamps(t_ns, 'imu_t_ns') - int(round(self.config.imu_delay_s * NS))
        f = _imu_values(f_m_s2, t)
        axes = 1 if f.ndim == 1 else 3
        if t.size and self._imu is not None and len(self._imu.cols) != axes:
            msg = (f'imu_f has {axes} axis(es) per sample, earlier calls had '
                   f'{len(self._imu.cols)}: one layout per drive')
            raise PassageError(msg)
        check_order(t, 'imu_t_ns', self._imu_last)
        if t.size:
            if self._imu is None:
                self._imu = _Store(axes)
            self._imu.append(t, [f] if axes == 1 else list(f.T))
            self._imu_last = int(t[-1])
        return self._process()

    def add_odom(self, t_ns: ArrayLike, x_m: ArrayLike, v_m_s: ArrayLike) -> List[Passage]:
        """
        Add odometry samples; return the passages they complete.

        Parameters
        ----------
        t_ns : int or array_like
            Stamps, ns.
        x_m, v_m_s : float or array_like
            Chainage (m, from the chainage-0 support) and speed (m/s).

        Returns
        -------
        list of Passage
            Passages completed by this call (partial and rejected ones at once).

        Raises
        ------
        TimeOrderError
            If the stamps go backwards (the buffer is left unchanged).
        PassageError
            If the shapes differ.

        """
        t = as_stamps(t_ns, 'odom_t_ns')
        x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v_m_s, dtype=np.float64))
        if x.shape != t.shape or v.shape != t.shape:
            msg = f'odometry shapes differ: t {t.shape}, x {x.shape}, v {v.shape}'
            raise PassageError(msg)
        check_order(t, 'odom_t_ns', self._odom_last)
        keep = np.ones(t.size, bool)
        keep[1:] = np.diff(t) > 0
        if t.size and self._odom_last is not None and t[0] == self._odom_last:
            keep[0] = False
        keep &= (np.abs(x) < MAX_ABS_M_S2) & (np.abs(v) < MAX_ABS_M_S2)   # NaN/Inf: dropped
        t, x, v = t[keep], x[keep], v[keep]
        if t.size:
            self._odom.append(t, [x, v])
            self._odom_last = int(t[-1])
        feed = self._tracker.feed
        for ti, xi, vi in zip(t.tolist(), x.tolist(), v.tolist()):
            event = feed(ti, xi, vi)
            if event is not None:
                self._pending.append(event)
        return self._process()

    def finish(self) -> List[Passage]:
        """
        End of the drive: close an open crossing (as partial) and cut everything pending.

        Returns
        -------
        list of Passage
            The passages still pending, in crossing order.

        """
        event = self._tracker.finish()
        if event is not None:
            self._pending.append(event)
        return self._process(final=True)

    def _on_reset(self, t_prev_ns):
        """No pending crossing's record may reach past ``t_prev_ns``."""
        self._pending = [c if c.end_limit_ns is not None else c._replace(end_limit_ns=t_prev_ns)
                         for c in self._pending]

    def _ready(self, c):
        if c.exit_ns is None or c.problem.motion:
            return True
        if self._imu_last is None:
            lag_ok = False
        else:
            margin = self.config.margin_s(
                (c.exit_ns - c.entry_ns) / NS if c.entry_ns is not None else 0.0)
            w1 = c.exit_ns + int(margin * NS)
            if c.end_limit_ns is not None:
                lag_ok = self._imu_last >= min(w1, c.end_limit_ns)
            else:
                lag_ok = (self._imu_last >= w1 and self._odom_last is not None
                          and self._odom_last >= w1)
        timed_out = (self._bounded and self._odom_last is not None and self._odom_last
                     >= c.exit_ns + int((self.config.max_margin_s
                                         + self.config.imu_timeout_s) * NS))
        return lag_ok or timed_out

    def _samples(self) -> Samples:
        if self._imu is None:
            imu_t, imu_f = np.empty(0, np.int64), np.empty(0)
        else:
            imu_t, cols = self._imu.view()
            imu_f = cols[0] if len(cols) == 1 else np.column_stack(cols)
        odom_t, (odom_x, odom_v) = self._odom.view()
        return Samples(imu_t, imu_f, odom_t, odom_x, odom_v)

    def _process(self, final=False):
        out = []
        while self._pending and (final or self._ready(self._pending[0])):
            c = self._pending.pop(0)
            out.append(cut_crossing(c, self._samples(), index=self._count,
                                    length_m=self.length_m, config=self.config,
                                    source=self.source))
            self._count += 1
        self._trim()
        return out

    def _trim(self):
        if not self._bounded:
            return
        candidates = [c.entry_ns if c.entry_ns is not None else c.end_ns
                      for c in self._pending]
        k = self._tracker.keep_from_ns()
        if k is not None:
            candidates.append(k)
        if self._imu_last is not None and self.state not in (VehicleState.ON,
                                                             VehicleState.PARTIAL):
            candidates.append(self._imu_last)
        if not candidates:
            return
        keep_from = min(candidates) - int(self.config.max_margin_s * NS)
        cap = int((self.config.max_crossing_s + 2 * self.config.max_margin_s
                   + self.config.imu_timeout_s) * NS)
        if self._imu_last is not None:
            keep_from = max(keep_from, self._imu_last - cap)
        if self._imu is not None:
            self._imu.trim_before(keep_from)
        # keep one odometry sample before the window for interpolation
        ot, _ = self._odom.view()
        if ot.size:
            k = int(np.searchsorted(ot, keep_from, side='left'))
            self._odom.start += max(k - 1, 0)


def extract_passages(imu_t_ns: ArrayLike, imu_f: ArrayLike, odom_t_ns: ArrayLike,
                     odom_x_m: ArrayLike, odom_v_m_s: ArrayLike, *,
                     bridge_length_m: float, config: Optional[PassageConfig] = None,
                     source: str = '') -> List[Passage]:
    """
    Cut every crossing of a recorded drive (same implementation as PassageBuffer).

    Parameters
    ----------
    imu_t_ns, imu_f : array_like
        IMU stamps (int ns, non-decreasing) and specific force (m/s^2): vertical ``(N,)``
        or the sensor's three axes ``(N, 3)`` (vertical = measured gravity direction).
    odom_t_ns, odom_x_m, odom_v_m_s : array_like
        Odometry stamps (int ns), chainage (m) and speed (m/s).
    bridge_length_m : float
        Bridge length, m.
    config : PassageConfig, optional
        Cutter options.
    source : str
        Recorded in each passage (e.g. the bag path).

    Returns
    -------
    list of Passage
        In crossing order (either direction), complete, partial and rejected ones alike
        (check ``p.ok``).

    Raises
    ------
    TimeOrderError
        If either stream's stamps go backwards.

    """
    imu_t = as_stamps(imu_t_ns, 'imu_t_ns')
    odom_t = as_stamps(odom_t_ns, 'odom_t_ns')
    check_order(imu_t, 'imu_t_ns')
    check_order(odom_t, 'odom_t_ns')
    buf = PassageBuffer(bridge_length_m=bridge_length_m, config=config, source=source,
                        _bounded=False)
    out = buf.add_odom(odom_t, odom_x_m, odom_v_m_s)
    out += buf.add_imu(imu_t, imu_f)
    out += buf.finish()
    return out
