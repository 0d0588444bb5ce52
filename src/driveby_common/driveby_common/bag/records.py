"""
Records returned by the bag reader: a drive, its IMU streams, a bag summary, a recovery.

All are immutable; their arrays are read-only numpy arrays. Time stamps are integer
nanoseconds (``t_ns``, int64); specific force is in m/s^2.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np

from driveby_common.bag.topics import BagTopic


def frozen(array) -> np.ndarray:
    """Return ``array`` as a C-contiguous read-only numpy array."""
    array = np.ascontiguousarray(array)
    array.flags.writeable = False
    return array


def _no_stamps():
    return frozen(np.zeros(0, np.int64))


class ImuStream(NamedTuple):
    """
    One accelerometer's samples as read from a ``sensor_msgs/msg/Imu`` topic.

    Attributes
    ----------
    topic : str
        The topic, e.g. ``/vehicle/imu`` or ``/vehicle/front/imu``.
    t_ns : ndarray of int64, shape (N,)
        Header stamps, ns (bag receive times when every header stamp is zero).
    f_m_s2 : ndarray of float64, shape (N, 3)
        ``linear_acceleration`` x, y, z (specific force in the sensor frame), m/s^2.
    frame_id : str
        ``header.frame_id`` of the first message.
    log_t_ns : ndarray of int64, shape (N,)
        Bag (receive) time of each message, ns.

    """

    topic: str
    t_ns: np.ndarray
    f_m_s2: np.ndarray
    frame_id: str
    log_t_ns: np.ndarray


class Recovery(NamedTuple):
    """
    What a truncated or damaged recording lost, as found by the chunk-by-chunk scan.

    Attributes
    ----------
    file_bytes : int
        Size of the storage file, bytes.
    intact_bytes : int
        Bytes from the start of the file up to the end of the last intact record.
    messages_read : int
        Messages recovered (every topic).
    messages_expected : int or None
        Messages the bag's ``metadata.yaml`` announces, if it has one.
    reason : str
        Why the scan stopped (e.g. ``'record at byte 1234 is incomplete'``).

    """

    file_bytes: int
    intact_bytes: int
    messages_read: int
    messages_expected: int | None
    reason: str

    @property
    def lost_bytes(self) -> int:
        """Bytes after the last intact record."""
        return self.file_bytes - self.intact_bytes

    @property
    def messages_lost(self) -> int | None:
        """Messages announced by ``metadata.yaml`` but not recovered (None if unknown)."""
        if self.messages_expected is None:
            return None
        return max(0, self.messages_expected - self.messages_read)

    def sentence(self, name: str) -> str:
        """One plain sentence for a reader's warnings, naming the file ``name``."""
        lost = ('' if self.messages_lost is None
                else f' and {self.messages_lost} of {self.messages_expected} messages')
        return (f'{name} is truncated or damaged ({self.reason}): read the '
                f'{self.messages_read} messages of its intact records, lost the last '
                f'{self.lost_bytes} of {self.file_bytes} bytes{lost}.')


@dataclass(frozen=True, eq=False)
class DriveRecord:
    """
    A recorded drive as numpy arrays (read-only), as returned by ``read_drive``.

    Attributes
    ----------
    path : Path
        The bag directory (or storage file) that was read.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    imu_topic, odom_topic : str
        The topics read.
    imu_t_ns : ndarray of int64, shape (N,)
        Imu header stamps (the publisher's clock), ns.
    imu_f : ndarray of float64, shape (N, 3)
        ``linear_acceleration`` (specific force in the sensor frame), m/s^2.
    odom_t_ns : ndarray of int64, shape (M,)
        Odometry header stamps, ns.
    odom_x_m : ndarray of float64, shape (M,)
        ``pose.pose.position.x``: chainage from the entry support, m.
    odom_v_m_s : ndarray of float64, shape (M,)
        ``twist.twist.linear.x``: speed, m/s.
    scenario_yaml : str or None
        The last ``/bridge_sim/scenario`` message, if the bag has one.
    topics : tuple of BagTopic
        Every topic found in the bag (message counts as read).
    imu_log_t_ns, odom_log_t_ns : ndarray of int64
        Bag (receive) time of each message, ns.
    imu_frame_id, odom_frame_id : str
        Frame id of the first message of each topic.
    warnings : tuple of str
        Plain sentences about what was noticed while reading.
    imu_streams : mapping of str to ImuStream
        Read-only, by topic: the chosen ``imu_topic``, ``/vehicle/imu`` and every
        ``/vehicle/NAME/imu`` and ``/bridge_sim/NAME/imu`` topic of the bag.
    recovered : Recovery or None
        Set when the storage file was truncated or damaged and was read up to its last
        intact record; ``warnings`` then holds the same in a sentence.

    """

    path: Path
    storage: str
    imu_topic: str
    odom_topic: str
    imu_t_ns: np.ndarray
    imu_f: np.ndarray
    odom_t_ns: np.ndarray
    odom_x_m: np.ndarray
    odom_v_m_s: np.ndarray
    scenario_yaml: str | None
    topics: tuple = ()
    imu_log_t_ns: np.ndarray = field(default_factory=_no_stamps)
    odom_log_t_ns: np.ndarray = field(default_factory=_no_stamps)
    imu_frame_id: str = ''
    odom_frame_id: str = ''
    warnings: tuple = ()
    imu_streams: Mapping[str, ImuStream] = field(
        default_factory=lambda: MappingProxyType({}))
    recovered: Recovery | None = None

    def with_main_stream(self, topic: str) -> 'DriveRecord':
        """
        Return the record with ``topic`` (one of :attr:`imu_streams`) as its main stream.

        The same record as ``read_drive(path, imu_topic=topic)`` gives (every stream is read
        whichever is the main one), without reading the bag again.
        """
        s = self.imu_streams[topic]
        return replace(self, imu_topic=topic, imu_t_ns=s.t_ns, imu_f=s.f_m_s2,
                       imu_log_t_ns=s.log_t_ns, imu_frame_id=s.frame_id)

    @property
    def imu_z(self) -> np.ndarray:
        """Vertical specific force ``linear_acceleration.z``, m/s^2, shape (N,)."""
        return self.imu_f[:, 2]

    @property
    def imu_t_s(self) -> np.ndarray:
        """Imu stamps in seconds relative to the first Imu stamp, float64."""
        if self.imu_t_ns.size == 0:
            return np.zeros(0)
        return (self.imu_t_ns - self.imu_t_ns[0]) * 1e-9

    @property
    def imu_rate_hz(self) -> float:
        """Median Imu sample rate, Hz (nan with fewer than two samples)."""
        if self.imu_t_ns.size < 2:
            return float('nan')
        return 1e9 / float(np.median(np.diff(self.imu_t_ns)))

    @property
    def topic_names(self) -> tuple:
        """Names of every topic in the bag."""
        return tuple(t.name for t in self.topics)


class BagInfo(NamedTuple):
    """
    Summary of a bag: topics, time span (bag time, ns) and storage.

    ``recovered`` is set when the storage file is truncated; the summary then covers the
    messages of its intact records.
    """

    topics: tuple[BagTopic, ...]
    start_ns: int
    end_ns: int
    message_count: int
    storage: str
    recovered: Recovery | None = None

    @property
    def duration_ns(self) -> int:
        """Span between the first and the last message, ns."""
        return max(0, self.end_ns - self.start_ns)
