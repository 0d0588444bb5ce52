"""
Cut bridge passages out of a drive: the sensor's entry (chainage 0) to exit (chainage L).

Inputs are what a recorded drive or the live topics give (stamps in integer nanoseconds):

* IMU: ``imu_t_ns`` (int64), ``imu_f`` (vertical specific force, m/s^2, +g at rest);
* odometry: ``odom_t_ns`` (int64), ``odom_x_m`` (chainage along the deck from the entry
  support) and ``odom_v_m_s`` (speed).

Two entry points share one implementation (the streaming :class:`PassageBuffer`;
:func:`extract_passages` feeds a whole drive through it):

* ``extract_passages(imu_t_ns, imu_f, odom_t_ns, odom_x_m, odom_v_m_s, *,
  bridge_length_m, config=None, source='') -> list[Passage]`` for a recorded drive, which
  may hold several crossings (the chainage resets to < 0 before each approach);
* ``PassageBuffer(bridge_length_m=..., config=None, source='live')`` for a node:
  ``add_imu(t_ns, f)`` and ``add_odom(t_ns, x_m, v_m_s)`` accept one sample or arrays and
  return the passages completed by that call; ``finish()`` flushes at the end of a drive.

What the cutter does (:class:`PassageConfig` holds the options):

1. Crossings are found on the odometry with a small state machine: entry is the last
   upward crossing of chainage 0 before the vehicle moves on (a dip below 0 shorter than
   ``reverse_tolerance_m`` right after entry is position noise), exit the first crossing
   of ``bridge_length_m``; both are interpolated linearly in time between odometry samples.
   A vehicle whose chainage falls by more than ``reverse_tolerance_m`` below its maximum on
   the bridge has *reversed*, one slower than ``min_speed_m_s`` for ``stop_duration_s`` has
   *stopped*; such crossings come out with ``status='rejected'`` (estimating them raises
   :class:`~modeshape_estimator.errors.VehicleMotionError`). A crossing whose entry (record
   starts on the bridge) or exit (record ends on the bridge) was not seen comes out with
   ``status='partial'`` and is never estimated as a whole one.
2. The IMU record is cut from ``entry - margin`` to ``exit + margin`` (margin =
   ``margin_fraction`` x crossing time, clipped to [``min_margin_s``, ``max_margin_s``],
   less where the recording does not reach so far). The margins let the band-pass filter
   and the Hilbert transform settle outside the bridge part; the estimator filters the long
   record and only then cuts the bridge part.
3. Stamps are checked: a stamp older than its predecessor raises
   :class:`~modeshape_estimator.errors.TimeOrderError`; repeated stamps are dropped (first
   kept) and counted; an interval longer than ``gap_factor`` nominal periods is a gap
   (reported with its start stamp and duration). Stamps that deviate from a uniform clock by
   more than ``jitter_tolerance`` of a period (or gaps) trigger resampling onto a uniform
   clock at the nominal rate (cubic spline; linear across gaps). Uniform stamps are copied
   unchanged.
4. Chainage and speed are interpolated at the IMU stamps (linear in time) - the estimator
   maps time to chainage with these measured positions, never with x = v t. A known delay
   of the accelerometer data behind its stamps (``imu_delay_s``: the group delay of its
   anti-alias filter, driver latency) is taken off the IMU stamps first; uncorrected, it
   shifts the shapes by ``v x delay``.
5. The mean over the cut record is removed (it holds gravity, +9.81 m/s^2, and the sensor
   bias).

The buffer's memory is bounded: off the bridge it keeps ``max_margin_s`` of samples; on the
bridge at most ``max_crossing_s`` (a longer crossing is rejected as stopped).
"""
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional

import numpy as np
from scipy.interpolate import CubicSpline
from driveby_common.config import check_fields, DictConfig, param

from .errors import (ConfigError, InsufficientDataError, PartialPassageError, PassageError,
                     TimeOrderError, VehicleMotionError)

__all__ = ['Gap', 'Passage', 'PassageBuffer', 'PassageConfig', 'extract_passages']

STATUS_COMPLETE = 'complete'
STATUS_PARTIAL = 'partial'
STATUS_REJECTED = 'rejected'

_NS = 1_000_000_000
#: Consecutive samples flat at the record's extreme that count as a saturated sensor.
SATURATION_RUN = 8
#: Larger IMU values (about 1e8 g) are no measurement: dropped like NaN (they would overflow).
MAX_ABS_M_S2 = 1e9


@dataclass(frozen=True)
class PassageConfig(DictConfig):
    """Options of the passage cutter (validated on construction; ROS parameters)."""

    error_cls = ConfigError

    margin_fraction: float = param(
        0.5, 'Record kept before entry and after exit, as a fraction of the crossing time',
        lo=0.0, hi=10.0)
    min_margin_s: float = param(2.0, 'Lower bound of the margin kept each side, s', lo=0.0,
                                hi=600.0)
    max_margin_s: float = param(30.0, 'Upper bound of the margin kept each side, s', lo=0.0,
                                hi=600.0)
    gap_factor: float = param(
        1.5, 'An interval longer than this many nominal sample periods is a gap', lo=1.01,
        hi=100.0)
    jitter_tolerance: float = param(
        0.01, 'Stamp deviation from a uniform clock (fraction of a period) tolerated without '
        'resampling', lo=0.0, hi=0.5)
    min_speed_m_s: float = param(
        0.05, 'Below this speed on the bridge the vehicle counts as stopped, m/s', lo=0.0,
        hi=100.0)
    stop_duration_s: float = param(
        1.0, 'Time below min_speed_m_s after which the crossing is rejected, s', lo=0.0,
        hi=3600.0)
    reverse_tolerance_m: float = param(
        1.0, 'Chainage decrease on the bridge tolerated as position noise, m', lo=0.0,
        hi=1000.0)
    max_crossing_s: float = param(
        1800.0, 'Longest crossing accepted (bounds the buffer memory), s', lo=1.0, hi=86400.0)
    imu_timeout_s: float = param(
        5.0, 'Cut a crossing without its full exit margin when the IMU lags the odometry by '
        'this much beyond the margin, s', lo=0.0, hi=600.0)
    min_samples: int = param(32, 'Fewest IMU samples on the bridge for a complete passage',
                             lo=4, hi=10**9)
    imu_delay_s: float = param(
        0.0, 'Delay of the accelerometer data behind its stamps (anti-alias filter group '
        'delay, driver latency), s; subtracted from the IMU stamps', lo=-1.0, hi=1.0)
    max_gap_s: float = param(
        0.5, 'A passage with a gap in the IMU stamps on the bridge longer than this is '
        'unusable (rejected), s', lo=0.0, hi=3600.0)
    max_lost_fraction: float = param(
        0.05, 'A passage that lost more than this fraction of its IMU samples on the bridge '
        '(gaps, non-finite values) is unusable (rejected)', lo=0.0, hi=1.0)

    def __post_init__(self):
        check_fields(self, ConfigError)
        if self.min_margin_s > self.max_margin_s:
            msg = (f'min_margin_s={self.min_margin_s} must not exceed '
                   f'max_margin_s={self.max_margin_s}')
            raise ConfigError(msg)

    def margin_s(self, crossing_s):
        """Return the margin wanted each side of a crossing that lasts ``crossing_s``."""
        return float(np.clip(self.margin_fraction * crossing_s, self.min_margin_s,
                             self.max_margin_s))


class Gap(NamedTuple):
    """A gap in the IMU stamps: start stamp (ns, last sample before it) and its length."""

    start_stamp_ns: int
    duration_s: float


@dataclass(frozen=True, eq=False)
class Passage:
    """
    One crossing of the bridge, on a uniform clock, margins included.

    Arrays cover the whole cut record (margins + bridge part); ``on_bridge`` slices the
    samples between entry and exit. Times in seconds are relative to ``t0_ns``, the stamp
    of sample 0.

    Attributes
    ----------
    index : int
        Running number of the crossing in the drive (0, 1, ...).
    t0_ns : int
        Stamp of sample 0, ns.
    fs_hz : float
        Sample rate of the uniform clock, Hz.
    accel_m_s2 : ndarray
        Vertical specific force with its mean (gravity, bias) removed, m/s^2.
    chainage_m, speed_m_s : ndarray
        Odometry interpolated at the samples (linear in time; held flat beyond its ends).
    entry_index, exit_index : int
        ``accel_m_s2[entry_index:exit_index]`` is the part between entry and exit.
    entry_ns, exit_ns : int or None
        Interpolated crossing stamps of chainage 0 and ``bridge_length_m`` (None if not
        observed).
    bridge_length_m : float
        Bridge length used to cut, m.
    gaps : tuple of Gap
        Gaps in the IMU stamps inside the record.
    duplicates : int
        Samples dropped because their stamp repeated the previous one.
    resampled : bool
        True when the stamps were jittered (or had gaps) and the record was resampled.
    status : str
        'complete', 'partial' or 'rejected'.
    problem : str
        '' when complete; else 'partial_entry', 'partial_exit', 'reversed', 'stopped',
        'too_long' or 'insufficient'.
    reason : str
        Plain sentence explaining ``problem``.
    warnings : tuple of str
        Plain sentences (gaps, duplicates, resampling, speed spread).
    source : str
        'live' or the bag path.
    unusable : str
        '' or why the samples of a complete crossing cannot be estimated ('<kind>: <reason>',
        kind 'gaps', 'constant' or 'saturated'); :meth:`require_complete` then raises.

    """

    index: int
    t0_ns: int
    fs_hz: float
    accel_m_s2: np.ndarray
    chainage_m: np.ndarray
    speed_m_s: np.ndarray
    entry_index: int
    exit_index: int
    entry_ns: Optional[int]
    exit_ns: Optional[int]
    bridge_length_m: float
    gaps: tuple = ()
    duplicates: int = 0
    resampled: bool = False
    status: str = STATUS_COMPLETE
    problem: str = ''
    reason: str = ''
    warnings: tuple = ()
    source: str = ''
    unusable: str = ''

    def __post_init__(self):
        for name in ('accel_m_s2', 'chainage_m', 'speed_m_s'):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.flags.writeable:       # own, read-only copy: a passage is immutable
                a = a.copy()
                a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def ok(self):
        """Return True for a complete passage that may be estimated."""
        return self.status == STATUS_COMPLETE

    @property
    def on_bridge(self):
        """Slice of the samples between entry and exit."""
        return slice(self.entry_index, self.exit_index)

    @property
    def samples(self):
        """Return the number of samples between entry and exit."""
        return max(0, self.exit_index - self.entry_index)

    @property
    def t_s(self):
        """Sample times relative to ``t0_ns``, s."""
        return np.arange(self.accel_m_s2.size) / self.fs_hz

    @property
    def start_stamp_ns(self):
        """Entry stamp (ns), or the first bridge sample's stamp for a partial passage."""
        if self.entry_ns is not None:
            return int(self.entry_ns)
        return self.stamp_ns(self.entry_index)

    @property
    def end_stamp_ns(self):
        """Exit stamp (ns), or the last bridge sample's stamp for a partial passage."""
        if self.exit_ns is not None:
            return int(self.exit_ns)
        return self.stamp_ns(max(self.exit_index - 1, 0))

    @property
    def speed_mean_m_s(self):
        """Mean speed between entry and exit, m/s (nan without samples)."""
        v = self.speed_m_s[self.on_bridge]
        return float(np.mean(v)) if v.size else float('nan')

    @property
    def speed_std_m_s(self):
        """Return the standard deviation of the speed between entry and exit, m/s."""
        v = self.speed_m_s[self.on_bridge]
        return float(np.std(v)) if v.size else float('nan')

    @property
    def margin_before_s(self):
        """Return the recorded time kept before entry, s."""
        return self.entry_index / self.fs_hz if self.fs_hz > 0 else 0.0

    @property
    def margin_after_s(self):
        """Return the recorded time kept after exit, s."""
        if self.fs_hz <= 0:
            return 0.0
        return (self.accel_m_s2.size - self.exit_index) / self.fs_hz

    def stamp_ns(self, i):
        """Return the stamp (ns) of sample ``i``."""
        return int(self.t0_ns + round(i * _NS / self.fs_hz)) if self.fs_hz > 0 else self.t0_ns

    def require_complete(self):
        """Raise the typed error that forbids estimating this passage, if any."""
        if self.status == STATUS_COMPLETE:
            if self.unusable:
                msg = f'passage {self.index} is unusable: {self.unusable}'
                raise InsufficientDataError(msg)
            return
        msg = f'passage {self.index} is {self.status}: {self.reason}'
        if self.status == STATUS_PARTIAL:
            raise PartialPassageError(msg)
        if self.problem in ('reversed', 'stopped', 'too_long'):
            raise VehicleMotionError(msg)
        if self.problem == 'insufficient':
            raise InsufficientDataError(msg)
        raise PassageError(msg)


class _Crossing(NamedTuple):
    entry_ns: Optional[int]
    exit_ns: Optional[int]
    end_ns: int          # last stamp the cut needs IMU data up to (before the margin)
    problem: str
    reason: str
    start_limit_ns: Optional[int] = None   # first odometry stamp of this approach
    end_limit_ns: Optional[int] = None     # last odometry stamp before the next reset


def _cross_time(tp, xp, t, x, level):
    """Stamp (int ns) where chainage crosses ``level`` between two odometry samples."""
    if x == xp:
        return int(t)
    frac = (level - xp) / (x - xp)
    return int(tp + round(min(max(frac, 0.0), 1.0) * (t - tp)))


class _CrossingTracker:
    """State machine over odometry samples that emits entry/exit/rejection events."""

    def __init__(self, length_m, config):
        self.length_m = length_m
        self.cfg = config
        self.state = 'unknown'
        self.last = None            # (t_ns, x_m)
        self.entry_ns = None
        self.start_ns = None        # first stamp of a partial crossing
        self.x_max = -math.inf
        self.slow_since = None
        self.approach_since = None  # stamp of the chainage reset that began this approach
        self.on_reset = None        # callback(last stamp before the reset)

    def feed(self, t_ns, x_m, v_m_s):
        """Process one odometry sample; return a _Crossing or None."""
        event = self._feed(t_ns, x_m, v_m_s)
        if event is not None and self.approach_since is not None:
            event = event._replace(start_limit_ns=self.approach_since)
        return event

    def _reset(self, t_prev, t_ns):
        self.state = 'approach'
        self.approach_since = t_ns
        if self.on_reset is not None:
            self.on_reset(t_prev)

    def _feed(self, t_ns, x_m, v_m_s):
        L = self.length_m
        cfg = self.cfg
        prev = self.last
        self.last = (t_ns, x_m)
        st = self.state
        if st == 'unknown':
            if x_m <= 0.0:      # a record that starts exactly at the entry has seen it
                self.state = 'approach'
            elif x_m <= L:
                self.state = 'partial'
                self.start_ns = t_ns
            else:
                self.state = 'after'
            return None
        tp, xp = prev
        if st == 'approach':
            if 0.0 <= x_m <= L:
                self._enter(_cross_time(tp, xp, t_ns, x_m, 0.0), x_m)
            elif x_m > L:   # jumped over the whole bridge between two samples
                self.state = 'after'
            return None
        if st == 'on':
            if x_m >= L:
                self.state = 'after'
                exit_ns = _cross_time(tp, xp, t_ns, x_m, L)
                return _Crossing(self.entry_ns, exit_ns, exit_ns, '', '')
            if x_m < self.x_max - cfg.reverse_tolerance_m:
                if x_m < 0.0 and self.x_max <= cfg.reverse_tolerance_m:
                    self.state = 'approach'      # position noise around the entry
                    return None
                self.state = 'rejected'
                reason = (f'vehicle reversed on the bridge: chainage fell from '
                          f'{self.x_max:.2f} m to {x_m:.2f} m (tolerance '
                          f'{cfg.reverse_tolerance_m} m)')
                return _Crossing(self.entry_ns, None, t_ns, 'reversed', reason)
            self.x_max = max(self.x_max, x_m)
            if v_m_s < cfg.min_speed_m_s:
                if self.slow_since is None:
                    self.slow_since = t_ns
                if (t_ns - self.slow_since) / _NS >= cfg.stop_duration_s:
                    self.state = 'rejected'
                    reason = (f'vehicle stopped on the bridge at chainage {x_m:.2f} m: speed '
                              f'{v_m_s:.3f} m/s below min_speed_m_s={cfg.min_speed_m_s} for '
                              f'{cfg.stop_duration_s} s')
                    return _Crossing(self.entry_ns, None, t_ns, 'stopped', reason)
            else:
                self.slow_since = None
            if (t_ns - self.entry_ns) / _NS > cfg.max_crossing_s:
                self.state = 'rejected'
                reason = (f'crossing longer than max_crossing_s={cfg.max_crossing_s} s '
                          f'(at chainage {x_m:.2f} m)')
                return _Crossing(self.entry_ns, None, t_ns, 'too_long', reason)
            return None
        if st == 'partial':
            if x_m > L:
                self.state = 'after'
                exit_ns = _cross_time(tp, xp, t_ns, x_m, L)
                reason = 'recording started with the vehicle on the bridge (entry not seen)'
                return _Crossing(None, exit_ns, exit_ns, 'partial_entry', reason)
            if x_m < 0.0:
                self._reset(tp, t_ns)
            return None
        # 'after' or 'rejected': wait for a new approach (chainage reset) or the far side.
        if x_m < 0.0:
            self._reset(tp, t_ns)
        elif x_m > L:
            self.state = 'after'
        return None

    def _enter(self, entry_ns, x_m):
        self.state = 'on'
        self.entry_ns = entry_ns
        self.x_max = x_m
        self.slow_since = None

    def finish(self):
        """Close an open crossing at the end of the drive."""
        if self.state in ('on', 'partial') and self.last is not None:
            t_ns = self.last[0]
            entry = self.entry_ns if self.state == 'on' else None
            state = self.state
            self.state = 'after'
            if state == 'on':
                reason = 'recording ended with the vehicle on the bridge (exit not seen)'
                return _Crossing(entry, None, t_ns, 'partial_exit', reason)
            reason = 'recording started and ended with the vehicle on the bridge'
            return _Crossing(None, None, t_ns, 'partial_entry', reason)
        return None

    def keep_from_ns(self):
        """Oldest stamp the open state may still need (before subtracting the margin)."""
        if self.state == 'on':
            return self.entry_ns
        if self.state == 'partial':
            return self.start_ns
        return self.last[0] if self.last is not None else None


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


def _as_stamps(t_ns, name):
    t = np.atleast_1d(np.asarray(t_ns))
    if t.dtype.kind not in 'iu':
        if t.size and not np.all(np.isfinite(t)):
            msg = f'{name} holds non-finite stamps'
            raise TimeOrderError(msg)
        t = np.round(t.astype(np.float64))
    return t.astype(np.int64)


def _check_order(t, name, last=None):
    if t.size == 0:
        return
    if last is not None and t[0] < last:
        msg = (f'{name}: stamp {int(t[0])} ns is older than the previous one {int(last)} ns '
               f'(time must not go backwards)')
        raise TimeOrderError(msg)
    d = np.diff(t)
    bad = np.flatnonzero(d < 0)
    if bad.size:
        i = int(bad[0]) + 1
        msg = (f'{name}: stamp[{i}]={int(t[i])} ns is older than stamp[{i - 1}]='
               f'{int(t[i - 1])} ns (time must not go backwards)')
        raise TimeOrderError(msg)


def _uniform_clock(t_ns, f, cfg):
    """
    Drop duplicates, find gaps, resample onto a uniform clock.

    Returns (t0_ns, fs_hz, values, gaps, duplicates, resampled, jitter_rel).
    """
    keep = np.ones(t_ns.size, bool)
    keep[1:] = np.diff(t_ns) > 0
    duplicates = int(t_ns.size - np.count_nonzero(keep))
    t_ns = t_ns[keep]
    f = f[keep]
    t0 = int(t_ns[0])
    if t_ns.size < 2:
        return t0, 0.0, f.astype(np.float64), (), duplicates, False, 0.0
    rel_ns = (t_ns - t0).astype(np.float64)
    d = np.diff(rel_ns)
    dt0 = float(np.median(d))
    # nominal clock: least-squares line through (sample number, stamp), robust to jitter
    # sample numbers from the intervals (each one period, or several across a gap), so a
    # jitter below half a period never miscounts; then a least-squares line through them
    k = np.concatenate([[0.0], np.cumsum(np.maximum(np.round(d / dt0), 1.0))])
    km = k.mean()
    dk = k - km
    dt = float(np.sum(dk * (rel_ns - rel_ns.mean())) / max(np.sum(dk ** 2), 1e-300))
    b = float(rel_ns.mean() - dt * km)
    n_int = int(k[-1])
    gap_idx = np.flatnonzero(d > cfg.gap_factor * dt)
    gaps = tuple(Gap(int(t_ns[i]), float(d[i] / _NS)) for i in gap_idx)
    jitter = float(np.max(np.abs(rel_ns - (b + k * dt))) / dt)
    if not gaps and t_ns.size == n_int + 1 and jitter <= cfg.jitter_tolerance:
        return t0, _NS / dt, f.astype(np.float64), gaps, duplicates, False, jitter
    # uniform grid inside the recorded span
    k_first = int(np.ceil(-b / dt - 1e-9))
    k_last = int(np.floor((rel_ns[-1] - b) / dt + 1e-9))
    grid = b + np.arange(k_first, k_last + 1) * dt
    t0_grid = t0 + int(round(grid[0]))
    grid = grid - (t0_grid - t0)
    rel_ns = rel_ns - (t0_grid - t0)
    t0 = t0_grid
    rel_s = rel_ns / _NS
    grid_s = grid / _NS
    if t_ns.size >= 4:
        values = CubicSpline(rel_s, f, bc_type='not-a-knot')(grid_s)
    else:
        values = np.interp(grid_s, rel_s, f)
    for i in gap_idx:     # no spline overshoot across gaps: linear there
        inside = (grid > rel_ns[i]) & (grid < rel_ns[i + 1])
        values[inside] = np.interp(grid[inside], rel_ns[i:i + 2], f[i:i + 2])
    return t0, _NS / dt, values, gaps, duplicates, True, jitter


def _longest_run(mask):
    """Return (length, start) of the longest run of True in ``mask``."""
    if not mask.any():
        return 0, 0
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return int(ends[k] - starts[k]), int(starts[k])


def _sample_problem(f_on, f_all, on_gaps, samples, fs, cfg):
    """
    Check the raw samples of a crossing; return ((problem, reason) or None, units warning).

    ``f_on`` are the (finite) raw samples between entry and exit, ``f_all`` those of the cut
    record. A constant signal, a run of >= ``SATURATION_RUN`` samples flat at the extreme
    value entered with steps larger than the quantisation (a clipped sensor), a gap longer
    than ``max_gap_s`` or more than ``max_lost_fraction`` of the samples lost make the
    passage unusable. A mean near 1 (not 9.81) suggests the data are in g.
    """
    units = ''
    mean = float(np.mean(f_all)) if f_all.size else 0.0
    if 0.5 <= abs(mean) <= 2.0:
        units = (f'mean specific force {mean:.4g} on the record: the acceleration looks like '
                 f'it is in g, not m/s^2 (expected ~9.81 at rest, z up); frequencies and '
                 f'normalised shapes hold, envelopes are 9.81 times too small')
    if on_gaps:
        longest = max(g.duration_s for g in on_gaps)
        lost = sum(max(round(g.duration_s * fs) - 1, 0) for g in on_gaps)
        if longest > cfg.max_gap_s:
            return ('gaps', f'gap of {longest:.3f} s in the IMU stamps on the bridge, longer '
                    f'than max_gap_s={cfg.max_gap_s} s'), units
        if samples > 0 and lost > cfg.max_lost_fraction * samples:
            return ('gaps', f'{lost} IMU samples lost on the bridge ({lost / samples:.1%}), '
                    f'more than max_lost_fraction={cfg.max_lost_fraction}'), units
    if f_on.size < 2:
        return None, units
    hi, lo = float(np.max(f_on)), float(np.min(f_on))
    if hi == lo:
        return ('constant', f'the IMU signal is constant ({hi:.6g} m/s^2) on the bridge: '
                'sensor stuck or not connected'), units
    steps = np.abs(np.diff(f_on))
    q = float(np.min(steps[steps > 0]))       # quantisation step (or smallest change)
    for level in (hi, lo):
        run, start = _longest_run(f_on == level)
        if run < SATURATION_RUN:
            continue
        before = f_on[max(start - 3, 0):start + 1]
        after = f_on[start + run - 1:start + run + 3]
        approach = max(float(np.max(np.abs(np.diff(before)), initial=0.0)),
                       float(np.max(np.abs(np.diff(after)), initial=0.0)))
        if approach > 2.0 * q:
            return ('saturated', f'{run} consecutive IMU samples flat at {level:.6g} m/s^2 '
                    f'on the bridge: the sensor saturated (range limit); the bridge '
                    f'response is clipped'), units
    return None, units


def _empty_passage(index, crossing, length_m, source, status, problem, reason):
    t0 = crossing.entry_ns if crossing.entry_ns is not None else crossing.end_ns
    z = np.empty(0)
    return Passage(index=index, t0_ns=int(t0), fs_hz=0.0, accel_m_s2=z, chainage_m=z,
                   speed_m_s=z, entry_index=0, exit_index=0, entry_ns=crossing.entry_ns,
                   exit_ns=crossing.exit_ns, bridge_length_m=length_m, status=status,
                   problem=problem, reason=reason, source=source)


def _cut(index, crossing, imu_t, imu_f, odom_t, odom_x, odom_v, length_m, cfg, source):
    """Cut one crossing from the buffered data (the one implementation of cutting)."""
    if crossing.problem in ('reversed', 'stopped', 'too_long'):
        return _empty_passage(index, crossing, length_m, source, STATUS_REJECTED,
                              crossing.problem, crossing.reason)
    partial = crossing.problem.startswith('partial')
    status = STATUS_PARTIAL if partial else STATUS_COMPLETE
    lo_ns = crossing.entry_ns if crossing.entry_ns is not None else None
    hi_ns = crossing.exit_ns if crossing.exit_ns is not None else crossing.end_ns
    if lo_ns is not None:
        margin = cfg.margin_s((hi_ns - lo_ns) / _NS)
        w0 = lo_ns - int(margin * _NS)
    else:
        margin = cfg.max_margin_s
        w0 = int(imu_t[0]) if imu_t.size else hi_ns
    w1 = hi_ns + int(margin * _NS) if crossing.exit_ns is not None else hi_ns
    if crossing.start_limit_ns is not None:     # not before this approach began
        w0 = max(w0, crossing.start_limit_ns)
    if crossing.end_limit_ns is not None:       # not into the next approach
        w1 = min(w1, max(crossing.end_limit_ns, hi_ns))
    i0 = int(np.searchsorted(imu_t, w0, side='left'))
    i1 = int(np.searchsorted(imu_t, w1, side='right'))
    t = imu_t[i0:i1]
    f = imu_f[i0:i1]
    if t.size < 2:
        reason = (f'only {t.size} IMU sample(s) between {w0} ns and {w1} ns '
                  f'(no IMU data over the crossing)')
        if imu_t.size and (imu_t[-1] < w0 or imu_t[0] > w1):
            reason += (f'; the IMU stamps span {int(imu_t[0])}..{int(imu_t[-1])} ns, outside '
                       f'the crossing: are IMU and odometry stamped by different clocks '
                       f'(e.g. wall time and sim time)?')
        return _empty_passage(index, crossing, length_m, source, STATUS_REJECTED,
                              'insufficient', reason)
    _check_order(t, 'imu_t_ns')
    finite = np.abs(f) < MAX_ABS_M_S2      # False for NaN/Inf and absurd values
    non_finite = int(f.size - np.count_nonzero(finite))
    if non_finite:          # NaN/Inf samples are dropped: they become gaps
        t, f = t[finite], f[finite]
        if t.size < 2:
            reason = (f'all but {t.size} of the IMU samples over the crossing are NaN, Inf '
                      f'or absurd (|value| >= {MAX_ABS_M_S2:.0e} m/s^2)')
            return _empty_passage(index, crossing, length_m, source, STATUS_REJECTED,
                                  'insufficient', reason)
    t0, fs, values, gaps, duplicates, resampled, jitter = _uniform_clock(t, f, cfg)
    n = values.size
    rel_s = np.arange(n) / fs
    o_rel = (odom_t - t0) / _NS
    if odom_t.size:
        chain = np.interp(rel_s, o_rel, odom_x)
        speed = np.interp(rel_s, o_rel, odom_v)
    else:
        chain = np.full(n, np.nan)
        speed = np.full(n, np.nan)
    if lo_ns is not None:
        entry_index = int(np.ceil((lo_ns - t0) / _NS * fs - 1e-6))
    else:
        entry_index = 0
    entry_index = min(max(entry_index, 0), n)
    if crossing.exit_ns is not None:
        exit_index = int(np.floor((crossing.exit_ns - t0) / _NS * fs + 1e-6)) + 1
    else:
        exit_index = n
    exit_index = min(max(exit_index, entry_index), n)
    accel = values - np.mean(values)
    warnings = []
    problem = crossing.problem
    reason = crossing.reason
    on_gaps = [g for g in gaps if crossing.entry_ns is None or crossing.entry_ns
               <= g.start_stamp_ns <= hi_ns]
    if on_gaps:
        longest = max(g.duration_s for g in on_gaps)
        warnings.append(f'{len(on_gaps)} gap(s) in the IMU stamps on the bridge (longest '
                        f'{longest:.4f} s), filled by interpolation')
    if duplicates:
        warnings.append(f'{duplicates} IMU sample(s) with a repeated stamp dropped')
    if resampled:
        warnings.append(f'IMU stamps deviate from a uniform clock by up to {jitter:.3g} '
                        f'periods: resampled to {fs:.6g} Hz')
    samples = exit_index - entry_index
    if non_finite:
        warnings.append(f'{non_finite} non-finite (NaN/Inf) or absurd (|value| >= '
                        f'{MAX_ABS_M_S2:.0e} m/s^2) IMU sample(s) dropped')
    on_lo = crossing.entry_ns if crossing.entry_ns is not None else int(t[0])
    on = (t >= on_lo) & (t <= hi_ns)
    bad, units = _sample_problem(f[on], f, on_gaps, samples, fs, cfg)
    if units:
        warnings.append(units)
    if status == STATUS_COMPLETE and samples < cfg.min_samples:
        status = STATUS_REJECTED
        problem = 'insufficient'
        reason = (f'{samples} IMU samples on the bridge, fewer than '
                  f'min_samples={cfg.min_samples}')
    unusable = f'{bad[0]}: {bad[1]}' if status == STATUS_COMPLETE and bad else ''
    v_on = speed[entry_index:exit_index]
    if v_on.size and np.all(np.isfinite(v_on)):
        mean_v = float(np.mean(v_on))
        if mean_v > 0 and np.std(v_on) > 0.1 * mean_v:
            warnings.append(f'speed varies on the bridge by {np.std(v_on) / mean_v:.0%} of its '
                            f'mean {mean_v:.3f} m/s: the envelope scales with speed')
    return Passage(index=index, t0_ns=t0, fs_hz=float(fs), accel_m_s2=accel,
                   chainage_m=chain, speed_m_s=speed, entry_index=entry_index,
                   exit_index=exit_index, entry_ns=crossing.entry_ns,
                   exit_ns=crossing.exit_ns, bridge_length_m=float(length_m), gaps=gaps,
                   duplicates=duplicates, resampled=resampled, status=status,
                   problem=problem, reason=reason, warnings=tuple(warnings), source=source,
                   unusable=unusable)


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

    def __init__(self, *, bridge_length_m, config=None, source='live', _bounded=True):
        if not (isinstance(bridge_length_m, (int, float)) and math.isfinite(bridge_length_m)
                and bridge_length_m > 0):
            msg = f'bridge_length_m={bridge_length_m!r} must be a finite number > 0'
            raise ConfigError(msg)
        self.length_m = float(bridge_length_m)
        self.config = config if config is not None else PassageConfig()
        self.source = source
        self._imu = _Store(1)
        self._odom = _Store(2)
        self._tracker = _CrossingTracker(self.length_m, self.config)
        self._tracker.on_reset = self._on_reset
        self._pending = []
        self._count = 0
        self._imu_last = None
        self._odom_last = None
        self._bounded = _bounded     # False: offline use, keep everything, no timeouts

    @property
    def state(self):
        """Tracker state: 'unknown', 'approach', 'on', 'partial', 'after' or 'rejected'."""
        return self._tracker.state

    @property
    def buffered_samples(self):
        """IMU samples currently held (bounded, see the module notes)."""
        return len(self._imu)

    def progress(self):
        """Return the fraction of the bridge covered in an open crossing (0-1), or None."""
        if self._tracker.state != 'on' or self._tracker.last is None:
            return None
        return float(np.clip(self._tracker.last[1] / self.length_m, 0.0, 1.0))

    def add_imu(self, t_ns, f_m_s2):
        """Add IMU samples (stamps ns, specific force m/s^2); return completed passages."""
        t = _as_stamps(t_ns, 'imu_t_ns') - int(round(self.config.imu_delay_s * _NS))
        f = np.atleast_1d(np.asarray(f_m_s2, dtype=np.float64))
        if f.shape != t.shape:
            msg = f'imu_f has shape {f.shape}, stamps have {t.shape}'
            raise PassageError(msg)
        _check_order(t, 'imu_t_ns', self._imu_last)
        if t.size:
            self._imu.append(t, [f])
            self._imu_last = int(t[-1])
        return self._process()

    def add_odom(self, t_ns, x_m, v_m_s):
        """Add odometry samples (stamps ns, chainage m, speed m/s); return passages."""
        t = _as_stamps(t_ns, 'odom_t_ns')
        x = np.atleast_1d(np.asarray(x_m, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v_m_s, dtype=np.float64))
        if x.shape != t.shape or v.shape != t.shape:
            msg = f'odometry shapes differ: t {t.shape}, x {x.shape}, v {v.shape}'
            raise PassageError(msg)
        _check_order(t, 'odom_t_ns', self._odom_last)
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

    def finish(self):
        """End of the drive: close an open crossing and return everything still pending."""
        event = self._tracker.finish()
        if event is not None:
            self._pending.append(event)
        return self._process(final=True)

    def _on_reset(self, t_prev_ns):
        """Chainage reset: no pending crossing's record may reach past ``t_prev_ns``."""
        self._pending = [c if c.end_limit_ns is not None else c._replace(end_limit_ns=t_prev_ns)
                         for c in self._pending]

    def _ready(self, c):
        if c.exit_ns is None or c.problem in ('reversed', 'stopped', 'too_long'):
            return True
        if self._imu_last is None:
            lag_ok = False
        else:
            margin = self.config.margin_s(
                (c.exit_ns - c.entry_ns) / _NS if c.entry_ns is not None else 0.0)
            w1 = c.exit_ns + int(margin * _NS)
            if c.end_limit_ns is not None:
                lag_ok = self._imu_last >= min(w1, c.end_limit_ns)
            else:
                lag_ok = (self._imu_last >= w1 and self._odom_last is not None
                          and self._odom_last >= w1)
        timed_out = (self._bounded and self._odom_last is not None and self._odom_last
                     >= c.exit_ns + int((self.config.max_margin_s
                                         + self.config.imu_timeout_s) * _NS))
        return lag_ok or timed_out

    def _process(self, final=False):
        out = []
        while self._pending and (final or self._ready(self._pending[0])):
            c = self._pending.pop(0)
            imu_t, (imu_f,) = self._imu.view()
            odom_t, (odom_x, odom_v) = self._odom.view()
            out.append(_cut(self._count, c, imu_t, imu_f, odom_t, odom_x, odom_v,
                            self.length_m, self.config, self.source))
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
        if self._imu_last is not None and self._tracker.state not in ('on', 'partial'):
            candidates.append(self._imu_last)
        if not candidates:
            return
        keep_from = min(candidates) - int(self.config.max_margin_s * _NS)
        cap = int((self.config.max_crossing_s + 2 * self.config.max_margin_s
                   + self.config.imu_timeout_s) * _NS)
        if self._imu_last is not None:
            keep_from = max(keep_from, self._imu_last - cap)
        self._imu.trim_before(keep_from)
        # keep one odometry sample before the window for interpolation
        ot, _ = self._odom.view()
        if ot.size:
            k = int(np.searchsorted(ot, keep_from, side='left'))
            self._odom.start += max(k - 1, 0)


def extract_passages(imu_t_ns, imu_f, odom_t_ns, odom_x_m, odom_v_m_s, *, bridge_length_m,
                     config=None, source=''):
    """
    Cut every crossing of a recorded drive (same implementation as PassageBuffer).

    Parameters
    ----------
    imu_t_ns, imu_f : array_like
        IMU stamps (int ns, non-decreasing) and vertical specific force (m/s^2).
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
        In crossing order, complete, partial and rejected ones alike (check ``p.ok``).

    Raises
    ------
    TimeOrderError
        If either stream's stamps go backwards.

    """
    imu_t = _as_stamps(imu_t_ns, 'imu_t_ns')
    odom_t = _as_stamps(odom_t_ns, 'odom_t_ns')
    _check_order(imu_t, 'imu_t_ns')
    _check_order(odom_t, 'odom_t_ns')
    buf = PassageBuffer(bridge_length_m=bridge_length_m, config=config, source=source,
                        _bounded=False)
    out = buf.add_odom(odom_t, odom_x_m, odom_v_m_s)
    out += buf.add_imu(imu_t, imu_f)
    out += buf.finish()
    return out
