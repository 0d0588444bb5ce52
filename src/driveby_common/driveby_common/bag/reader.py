"""
Reading a recorded drive (rosbag2, MCAP or sqlite3) into numpy arrays.

:func:`read_drive` returns a :class:`DriveRecord`: the chosen Imu topic's stamps and
specific force, the odometry's chainage and speed, the scenario text, every Imu stream of
a vehicle with several accelerometers (``imu_streams``: ``/vehicle/NAME/imu`` and the
truth ``/bridge_sim/NAME/imu``, besides ``/vehicle/imu`` and the chosen topic) and, for a recording
cut short, what was lost (``recovered``). :func:`iter_messages` and :func:`bag_info` serve
``play``. Messages are decoded by :mod:`driveby_common.bag.cdr`.

Time stamps are integer nanoseconds (``t_ns``, int64). This module imports no rclpy and no
``*_msgs`` package.
"""
from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Collection, Iterator

import numpy as np

from driveby_common.bag.cdr import (decode_messages, decode_string, frame_id_of,
                                    IMU_ACCEL_COLUMNS, ODOM_CHAINAGE_COLUMN, ODOM_SPEED_COLUMN)
from driveby_common.bag.index import TopicData
from driveby_common.bag.records import BagInfo, DriveRecord, frozen, ImuStream
from driveby_common.bag.recovery import recovered_messages, recovered_topics, recovery_of
from driveby_common.bag.storage import (collect, open_reader, reader_topics, reason,
                                        scan_damaged, storage_of)
from driveby_common.bag.topics import (BagTopic, IMU_TOPIC, IMU_TYPE, is_imu_stream_topic,
                                       ODOM_TOPIC, ODOM_TYPE, SCENARIO_TOPIC, STRING_TYPE)
from driveby_common.errors import (CorruptBagError, DriveBagError, EmptyBagError,
                                   MessageTypeError, MissingTopicError, NoOdometryError)


def read_drive(path, *, imu_topic: str = IMU_TOPIC, odom_topic: str = ODOM_TOPIC,
               require_odometry: bool = True) -> DriveRecord:
    """
    Read a recorded drive into numpy arrays.

    Indexed MCAP bags (what rosbags and ``ros2 bag record`` write) are read straight from
    their chunks with vectorised gathers; anything else (sqlite3, unindexed or otherwise
    unusual files, a storage file without ``metadata.yaml``) goes through rosbags' general
    reader. Both give the same record. A truncated MCAP file (no footer) is read up to its
    last intact record; the record's ``recovered`` and ``warnings`` say what was lost.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory (MCAP or sqlite3) or a single ``.mcap`` / ``.db3`` file.
    imu_topic : str
        ``sensor_msgs/msg/Imu`` topic of the accelerometer whose samples fill the
        single-stream fields (``imu_t_ns``, ``imu_f``...). It, ``/vehicle/imu`` and every
        accelerometer of several (``/vehicle/NAME/imu``, truth ``/bridge_sim/NAME/imu``)
        are read into ``imu_streams``.
    odom_topic : str
        ``nav_msgs/msg/Odometry`` topic of the position source.
    require_odometry : bool
        Raise :class:`NoOdometryError` when the odometry topic is absent or empty.

    Returns
    -------
    DriveRecord

    Raises
    ------
    BagNotFoundError, EmptyBagError, CorruptBagError, MissingTopicError,
    NoOdometryError, MessageTypeError
        All subclasses of :class:`DriveBagError` (a ``DrivebyError``), each with a
        one-line reason.

    """
    path = Path(path)

    def choose(found):
        return _choose_topics(path, found, imu_topic, odom_topic, require_odometry)

    got = collect(path, choose)
    try:
        return _record(path, got, imu_topic, odom_topic)
    except DriveBagError:
        raise
    except Exception as exc:  # noqa: B902 - malformed message contents
        msg = f'{path}: cannot decode messages ({reason(exc)})'
        raise CorruptBagError(msg) from exc


def _choose_topics(path, found, imu_topic, odom_topic, require_odometry):
    """Check the bag's topics (typed errors) and return the set of topics to read."""
    topics = {t.name: (t.msgtype, t.message_count) for t in found}
    if sum(t.message_count for t in found) == 0:
        msg = f'{path}: bag holds no messages'
        raise EmptyBagError(msg)
    names = ', '.join(sorted(topics)) or 'none'
    if imu_topic not in topics:
        msg = f'{path}: no topic {imu_topic} (topics: {names}); pass --imu-topic'
        raise MissingTopicError(msg)
    if topics[imu_topic][0] != IMU_TYPE:
        msg = f'{path}: {imu_topic} holds {topics[imu_topic][0]}, expected {IMU_TYPE}'
        raise MessageTypeError(msg)
    if topics[imu_topic][1] == 0:
        msg = f'{path}: {imu_topic} holds no messages'
        raise MissingTopicError(msg)
    if odom_topic in topics and topics[odom_topic][0] != ODOM_TYPE:
        msg = f'{path}: {odom_topic} holds {topics[odom_topic][0]}, expected {ODOM_TYPE}'
        raise MessageTypeError(msg)
    has_odom = odom_topic in topics and topics[odom_topic][1] > 0
    if require_odometry and not has_odom:
        msg = (f'{path}: no odometry on {odom_topic} (topics: {names}); chainage is needed '
               'to map samples to the deck')
        raise NoOdometryError(msg)
    wanted = {imu_topic} | {name for name, (msgtype, count) in topics.items()
                            if msgtype == IMU_TYPE and count > 0
                            and (name == IMU_TOPIC or is_imu_stream_topic(name))}
    if has_odom:
        wanted.add(odom_topic)
    if topics.get(SCENARIO_TOPIC, ('', 0))[0] == STRING_TYPE:
        wanted.add(SCENARIO_TOPIC)
    return wanted


def _stamps(topic, stamp, raw, warnings):
    """Header stamps, or the bag times when every header stamp is zero (with a warning)."""
    if stamp.size and not np.any(stamp):
        warnings.append(f'{topic} header stamps are all zero; using bag receive times.')
        return raw.log_t_ns.copy()
    return stamp


def _imu_stream(topic, raw, warnings):
    stamp, doubles = decode_messages(IMU_TYPE, raw.payloads())
    return ImuStream(topic=topic, t_ns=frozen(_stamps(topic, stamp, raw, warnings)),
                     f_m_s2=frozen(doubles[:, IMU_ACCEL_COLUMNS]),
                     frame_id=frame_id_of(raw.first() or b''), log_t_ns=frozen(raw.log_t_ns))


def _record(path, got, imu_topic, odom_topic):
    data = got.data
    empty = TopicData(np.zeros(0, np.int64), None, [])
    odom = data.get(odom_topic, empty)
    scen = data.get(SCENARIO_TOPIC, empty)
    if len(data[imu_topic]) == 0:
        msg = f'{path}: {imu_topic} holds no messages'
        raise MissingTopicError(msg)
    warnings = []
    if got.recovery is not None:
        warnings.append(got.recovery.sentence(str(path)))
    imu_names = {t.name for t in got.found if t.msgtype == IMU_TYPE}
    streams = {topic: _imu_stream(topic, raw, warnings) for topic, raw in sorted(data.items())
               if topic in imu_names}
    imu = streams[imu_topic]
    odom_stamp, odom_dbl = decode_messages(ODOM_TYPE, odom.payloads() if len(odom) else [])
    odom_stamp = _stamps(odom_topic, odom_stamp, odom, warnings)
    scenario_yaml = None
    if len(scen):
        last = scen.rows[-1].tobytes() if scen.rows is not None else scen.datas[-1]
        scenario_yaml = decode_string(last)
    return DriveRecord(
        path=path,
        storage=got.storage,
        imu_topic=imu_topic,
        odom_topic=odom_topic,
        imu_t_ns=imu.t_ns,
        imu_f=imu.f_m_s2,
        odom_t_ns=frozen(odom_stamp),
        odom_x_m=frozen(odom_dbl[:, ODOM_CHAINAGE_COLUMN]),
        odom_v_m_s=frozen(odom_dbl[:, ODOM_SPEED_COLUMN]),
        scenario_yaml=scenario_yaml,
        topics=got.found,
        imu_log_t_ns=imu.log_t_ns,
        odom_log_t_ns=frozen(odom.log_t_ns),
        imu_frame_id=imu.frame_id,
        odom_frame_id=frame_id_of(odom.first()) if len(odom) else '',
        warnings=tuple(warnings),
        imu_streams=MappingProxyType(streams),
        recovered=got.recovery,
    )


def _close(reader):
    try:
        reader.close()
    except Exception:  # noqa: B902 - closing a damaged bag must not hide the reason
        pass


def iter_messages(path, *, topics: Collection[str] | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """
    Yield ``(topic, msgtype, log_t_ns, raw CDR bytes)`` of a bag in time order.

    Used by ``play``. A truncated MCAP file yields the messages of its intact records.

    Parameters
    ----------
    path : str or Path
        A bag directory or storage file.
    topics : collection of str, optional
        Restrict to these topic names.

    Yields
    ------
    tuple of (str, str, int, bytes)
        Topic, message type, bag time (ns) and the serialised message.

    Raises
    ------
    DriveBagError
        Subclasses naming why the bag cannot be read.

    """
    path = Path(path)
    try:
        reader = open_reader(path)
    except CorruptBagError as exc:
        scan, _, _ = scan_damaged(path, exc)
        yield from recovered_messages(scan, topics)
        return
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        for conn, t_ns, data in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, t_ns, data
    finally:
        _close(reader)


def bag_info(path) -> BagInfo:
    """
    Return the :class:`BagInfo` of a bag (a truncated MCAP file: of its intact records).

    Parameters
    ----------
    path : str or Path
        A bag directory or storage file.

    Returns
    -------
    BagInfo

    Raises
    ------
    DriveBagError
        Subclasses as :func:`read_drive`.

    """
    path = Path(path)
    try:
        reader = open_reader(path)
    except CorruptBagError as exc:
        scan, file_bytes, expected = scan_damaged(path, exc)
        t = np.concatenate([p[0] for parts in scan.parts.values() for p in parts])
        return BagInfo(recovered_topics(scan), int(t.min()), int(t.max()), int(t.size), 'mcap',
                       recovery_of(scan, file_bytes=file_bytes, expected=expected))
    try:
        topics = reader_topics(reader)
        count = reader.message_count
        start = reader.start_time if count else 0
        end = reader.end_time - 1 if count else 0
        return BagInfo(topics, int(start), int(end), int(count), storage_of(reader))
    finally:
        _close(reader)


def bag_topics(path) -> tuple[BagTopic, ...]:
    """Return the topics of a bag as a tuple of :class:`BagTopic` (see :func:`bag_info`)."""
    return bag_info(path).topics
