"""
What a cut passage is: its options, its record, and the kinds that label it.

:class:`PassageConfig` holds the cutter's options (ROS parameters ``passage.*``);
:class:`Passage` is one crossing on a uniform clock, margins included, with its status
(:class:`Status`), the problem that made it partial or rejected (:class:`Problem`), the
direction it crossed the bridge in (:class:`Direction`) and typed warnings
(:class:`PassageWarning`, a string that also carries its :class:`WarningKind`).
Estimators read this record only; how it is cut lives in the sibling modules.
"""
from dataclasses import dataclass
from driveby_common.kinds import StrEnum
from typing import NamedTuple, Optional

import numpy as np
from driveby_common.config import check_fields, DictConfig, param

from ..errors import (ConfigError, InsufficientDataError, PartialPassageError, PassageError,
                      VehicleMotionError)

__all__ = ['Direction', 'Gap', 'MAX_TILT_DEG', 'Passage', 'PassageConfig', 'PassageWarning',
           'Problem', 'Status', 'WarningKind']

NS = 1_000_000_000
#: A three-axis IMU whose measured gravity direction leans further than this from its z
#: axis gets a warning (the vertical is taken from gravity either way), deg.
MAX_TILT_DEG = 5.0


class Status(StrEnum):
    """Whether a passage may be estimated (compares equal to its string value)."""

    COMPLETE = 'complete'
    PARTIAL = 'partial'
    REJECTED = 'rejected'


class Problem(StrEnum):
    """Why a passage is partial or rejected ('' when it is complete)."""

    NONE = ''
    PARTIAL_ENTRY = 'partial_entry'
    PARTIAL_EXIT = 'partial_exit'
    REVERSED = 'reversed'
    STOPPED = 'stopped'
    TOO_LONG = 'too_long'
    INSUFFICIENT = 'insufficient'

    @property
    def motion(self) -> bool:
        """Return True for a vehicle-motion problem (reversed, stopped, too long)."""
        return self in (Problem.REVERSED, Problem.STOPPED, Problem.TOO_LONG)


class Direction(StrEnum):
    """Direction of a crossing in bridge chainage."""

    FORWARD = 'forward'     # chainage rising: entry at chainage 0, exit at L
    REVERSE = 'reverse'     # chainage falling: entry at chainage L, exit at 0


class WarningKind(StrEnum):
    """Category of a :class:`PassageWarning` (filter on this, never on the text)."""

    GAPS = 'gaps'
    DUPLICATES = 'duplicates'
    RESAMPLED = 'resampled'
    NON_FINITE = 'non_finite'
    UNITS = 'units'
    SPEED = 'speed'
    TILT = 'tilt'


class PassageWarning(str):
    """
    A plain-sentence warning (a ``str``) that also carries its :class:`WarningKind`.

    Parameters
    ----------
    kind : WarningKind
        Category of the warning.
    text : str
        The sentence.

    """

    kind: WarningKind

    def __new__(cls, kind: WarningKind, text: str) -> 'PassageWarning':
        """Return the sentence ``text`` labelled with ``kind``."""
        obj = super().__new__(cls, text)
        obj.kind = WarningKind(kind)
        return obj

    def __getnewargs__(self):
        """Arguments that rebuild the warning (copy, pickle)."""
        return (self.kind, str(self))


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

    def margin_s(self, crossing_s: float) -> float:
        """
        Return the margin wanted each side of a crossing.

        Parameters
        ----------
        crossing_s : float
            Duration of the crossing, s.

        Returns
        -------
        float
            ``margin_fraction * crossing_s`` clipped to [min_margin_s, max_margin_s], s.

        """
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
        Vertical specific force with its mean (gravity, bias) removed, m/s^2. From a
        three-axis IMU, the specific force projected on the measured gravity direction.
    chainage_m, speed_m_s : ndarray
        Odometry interpolated at the samples (linear in time; held flat beyond its ends).
        Chainage is bridge chainage (0 at the chainage-0 support) in both directions; the
        speed of a reverse crossing is its magnitude.
    entry_index, exit_index : int
        ``accel_m_s2[entry_index:exit_index]`` is the part between entry and exit.
    entry_ns, exit_ns : int or None
        Interpolated stamps where the sensor entered and left the bridge (chainage 0 and
        ``bridge_length_m`` forward, the other way round in reverse; None if not observed).
    bridge_length_m : float
        Bridge length used to cut, m.
    gaps : tuple of Gap
        Gaps in the IMU stamps inside the record.
    duplicates : int
        Samples dropped because their stamp repeated the previous one.
    resampled : bool
        True when the stamps were jittered (or had gaps) and the record was resampled.
    status : Status
        Complete, partial or rejected.
    problem : Problem
        Empty when complete; else why the passage is partial or rejected.
    reason : str
        Plain sentence explaining ``problem``.
    warnings : tuple of PassageWarning
        Plain sentences (gaps, duplicates, resampling, speed spread, tilt), typed by kind.
    source : str
        'live' or the bag path.
    unusable : str
        '' or why the samples of a complete crossing cannot be estimated ('<kind>: <reason>',
        kind 'gaps', 'constant' or 'saturated'); :meth:`require_complete` then raises.
    direction : Direction
        Forward (chainage rising) or reverse (chainage falling).
    tilt_deg : float or None
        Angle between the measured gravity direction and the IMU's z axis, deg (None for a
        single-axis input, whose values are taken as vertical).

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
    status: Status = Status.COMPLETE
    problem: Problem = Problem.NONE
    reason: str = ''
    warnings: tuple = ()
    source: str = ''
    unusable: str = ''
    direction: Direction = Direction.FORWARD
    tilt_deg: Optional[float] = None

    def __post_init__(self):
        for name in ('accel_m_s2', 'chainage_m', 'speed_m_s'):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.flags.writeable:       # own, read-only copy: a passage is immutable
                a = a.copy()
                a.flags.writeable = False
            object.__setattr__(self, name, a)
        object.__setattr__(self, 'status', Status(self.status))
        object.__setattr__(self, 'problem', Problem(self.problem))
        object.__setattr__(self, 'direction', Direction(self.direction))

    @property
    def ok(self) -> bool:
        """Return True for a complete passage that may be estimated."""
        return self.status == Status.COMPLETE

    @property
    def on_bridge(self) -> slice:
        """Slice of the samples between entry and exit."""
        return slice(self.entry_index, self.exit_index)

    @property
    def samples(self) -> int:
        """Return the number of samples between entry and exit."""
        return max(0, self.exit_index - self.entry_index)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times relative to ``t0_ns``, s."""
        return np.arange(self.accel_m_s2.size) / self.fs_hz

    @property
    def start_stamp_ns(self) -> int:
        """Entry stamp (ns), or the first bridge sample's stamp for a partial passage."""
        if self.entry_ns is not None:
            return int(self.entry_ns)
        return self.stamp_ns(self.entry_index)

    @property
    def end_stamp_ns(self) -> int:
        """Exit stamp (ns), or the last bridge sample's stamp for a partial passage."""
        if self.exit_ns is not None:
            return int(self.exit_ns)
        return self.stamp_ns(max(self.exit_index - 1, 0))

    @property
    def speed_mean_m_s(self) -> float:
        """Mean speed between entry and exit, m/s (nan without samples)."""
        v = self.speed_m_s[self.on_bridge]
        return float(np.mean(v)) if v.size else float('nan')

    @property
    def speed_std_m_s(self) -> float:
        """Return the standard deviation of the speed between entry and exit, m/s."""
        v = self.speed_m_s[self.on_bridge]
        return float(np.std(v)) if v.size else float('nan')

    @property
    def margin_before_s(self) -> float:
        """Return the recorded time kept before entry, s."""
        return self.entry_index / self.fs_hz if self.fs_hz > 0 else 0.0

    @property
    def margin_after_s(self) -> float:
        """Return the recorded time kept after exit, s."""
        if self.fs_hz <= 0:
            return 0.0
        return (self.accel_m_s2.size - self.exit_index) / self.fs_hz

    def stamp_ns(self, i: int) -> int:
        """
        Return the stamp of a sample.

        Parameters
        ----------
        i : int
            Sample number (0 = ``t0_ns``).

        Returns
        -------
        int
            Stamp on the passage's uniform clock, ns.

        """
        return int(self.t0_ns + round(i * NS / self.fs_hz)) if self.fs_hz > 0 else self.t0_ns

    def require_complete(self) -> None:
        """
        Raise the typed error that forbids estimating this passage, if any.

        Raises
        ------
        PartialPassageError
            Entry or exit was not observed.
        VehicleMotionError
            The vehicle reversed, stopped or took too long on the bridge.
        InsufficientDataError
            Too few samples, or samples that cannot be estimated (``unusable``).
        PassageError
            Any other reason the passage is not complete.

        """
        if self.status == Status.COMPLETE:
            if self.unusable:
                msg = f'passage {self.index} is unusable: {self.unusable}'
                raise InsufficientDataError(msg)
            return
        msg = f'passage {self.index} is {self.status}: {self.reason}'
        if self.status == Status.PARTIAL:
            raise PartialPassageError(msg)
        if self.problem.motion:
            raise VehicleMotionError(msg)
        if self.problem == Problem.INSUFFICIENT:
            raise InsufficientDataError(msg)
        raise PassageError(msg)
