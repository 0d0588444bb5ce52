"""
Writing a drive as a rosbag2 bag (MCAP or sqlite3), atomically and durably.

:class:`DriveBagWriter` collects messages (encoded by :mod:`driveby_common.bag.cdr`) and
writes them in time order when its context closes. The bag is built under a hidden
temporary sibling directory (named with the writer's pid, so that the next writer removes
what a killed one left), its files are flushed to disk (fsync), and only then is it
renamed to the final name; an existing bag is swapped with the new one in one atomic
exchange (Linux ``renameat2``), so a process killed or a power cut at any moment leaves
either the previous complete bag or the new complete one under the final name, never a
half-written one. :func:`record_passage` writes one passage's raw messages this way.
"""
from __future__ import annotations

import ctypes
import errno
import os
from pathlib import Path
import shutil
import tempfile
from typing import Iterable, Mapping

import numpy as np

from driveby_common.bag.cdr import (encode_clock, encode_imu, encode_odometry, encode_string,
                                    imu_template, is_cdr, typestore)
from driveby_common.bag.topics import (CLOCK_TOPIC, CLOCK_TYPE, IMU_TOPIC, IMU_TYPE,
                                       ODOM_TOPIC, ODOM_TYPE, SCENARIO_TOPIC, STORAGES,
                                       STRING_TYPE)
from driveby_common.errors import DriveBagError, EmptyBagError


def _check_storage(storage):
    if storage not in STORAGES:
        msg = f'{storage=} is not supported; expected one of {STORAGES}'
        raise DriveBagError(msg)
    return storage


class DriveBagWriter:
    """
    Write a drive as a rosbag2 bag (metadata version 9), atomically.

    Use as a context manager. Messages are collected in memory and written in
    time order when the context closes without an exception; the bag is built in
    a hidden temporary directory beside ``path`` and renamed to ``path`` at the end.

    Parameters
    ----------
    path : str or Path
        The bag directory to create (must not exist unless ``overwrite``).
    storage : {'mcap', 'sqlite3'}
        Storage plugin. MCAP chunks are zstd-compressed when ``compress``.
    compress : bool
        Compress MCAP chunks (storage-level zstd; readable by ``ros2 bag``).
    overwrite : bool
        Replace an existing bag at ``path``.
    custom_data : mapping of str to str, optional
        Stored in ``metadata.yaml`` (``custom_data``), e.g. the command that made the bag.

    Examples
    --------
    >>> with DriveBagWriter('drive') as bag:                   # doctest: +SKIP
    ...     bag.write_imu(t_ns, f_m_s2)
    ...     bag.write_odometry(t_ns, x_m, v_m_s)
    ...     bag.write_scenario(yaml_text)

    """

    def __init__(self, path, *, storage: str = 'mcap', compress: bool = True,
                 overwrite: bool = False, custom_data: Mapping[str, str] | None = None):
        self.path = Path(path)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.storage = _check_storage(storage)
        self.compress = bool(compress)
        self.overwrite = bool(overwrite)
        self._topics = {}           # topic -> msgtype, in order of first use
        self._chunks = []           # (topic, t_ns array, list of bytes)
        self._scenario = None
        self._open = False

    # -- context
    def __enter__(self):
        if self.path.exists() and not self.overwrite:
            msg = f'{self.path} exists already; choose another path or pass overwrite'
            raise DriveBagError(msg)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            msg = f'cannot create the directory of {self.path}: {exc.strerror or exc}'
            raise DriveBagError(msg) from None
        self._open = True
        return self

    def __exit__(self, exc_type, exc, tb):
        self._open = False
        if exc_type is None:
            self._commit()
        self._chunks.clear()
        return False

    # -- message sources
    def _add(self, topic, msgtype, t_ns, datas):
        if not self._open:
            msg = 'DriveBagWriter is not open; use it as a context manager'
            raise DriveBagError(msg)
        known = self._topics.setdefault(topic, msgtype)
        if known != msgtype:
            msg = f'topic {topic} already holds {known}, cannot add {msgtype}'
            raise DriveBagError(msg)
        t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        if t_ns.size != len(datas):
            msg = f'{t_ns.size} stamps for {len(datas)} messages on {topic}'
            raise DriveBagError(msg)
        self._chunks.append((topic, t_ns, list(datas)))

    def write_imu(self, t_ns, specific_force_m_s2, *, topic: str = IMU_TOPIC,
                  template: bytes | None = None, frame_id: str | None = None) -> None:
        """
        Add Imu samples to a topic (any Imu topic, e.g. ``/vehicle/front/imu``).

        Parameters
        ----------
        t_ns : array_like of int, shape (N,)
            Header stamps and bag times, ns.
        specific_force_m_s2 : array_like, shape (N, 3) or (N,)
            ``linear_acceleration``, m/s^2; a 1-D array is the z component.
        topic : str
            Topic to write to.
        template : bytes, optional
            Serialised Imu giving every other field (:func:`imu_template`).
        frame_id : str, optional
            ``header.frame_id`` (a default template with this frame); not with ``template``.

        Raises
        ------
        DriveBagError
            On bad shapes or stamps, a topic holding another type, or both ``template``
            and ``frame_id``.

        """
        if frame_id is not None:
            if template is not None:
                msg = f'give write_imu a template or {frame_id=}, not both'
                raise DriveBagError(msg)
            template = imu_template(frame_id=frame_id)
        datas = encode_imu(t_ns, specific_force_m_s2, template=template)
        self._add(topic, IMU_TYPE, t_ns, datas)

    def write_odometry(self, t_ns, chainage_m, speed_m_s, *, topic: str = ODOM_TOPIC,
                       template: bytes | None = None) -> None:
        """Add Odometry samples: chainage from the entry support (m) and speed (m/s)."""
        datas = encode_odometry(t_ns, chainage_m, speed_m_s, template=template)
        self._add(topic, ODOM_TYPE, t_ns, datas)

    def write_clock(self, t_ns, *, topic: str = CLOCK_TOPIC) -> None:
        """Add ``/clock`` messages, one per stamp."""
        self._add(topic, CLOCK_TYPE, t_ns, encode_clock(t_ns))

    def write_scenario(self, yaml_text: str, *, topic: str = SCENARIO_TOPIC,
                       t_ns: int | None = None) -> None:
        """Add the scenario YAML as one String message (at the first stamp by default)."""
        self._topics.setdefault(topic, STRING_TYPE)
        self._scenario = (topic, None if t_ns is None else int(t_ns), encode_string(yaml_text))

    def write_raw(self, topic: str, msgtype: str, t_ns, datas) -> None:
        """Add already serialised CDR messages (``datas``) with bag times ``t_ns``."""
        if isinstance(datas, (bytes, bytearray, memoryview)):
            datas = [datas]
            t_ns = [t_ns]
        datas = [bytes(d) for d in datas]
        for d in datas:
            if not is_cdr(d):
                msg = f'message on {topic} is not CDR (header {d[:4]!r})'
                raise DriveBagError(msg)
        self._add(topic, msgtype, t_ns, datas)

    # -- output
    def _commit(self):
        from rosbags.rosbag2 import Writer, StoragePlugin
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        stamps = [c[1] for c in self._chunks]
        all_t = np.concatenate(stamps) if stamps else np.zeros(0, np.int64)
        if self._scenario is not None:
            topic, t_ns, data = self._scenario
            if t_ns is None:
                t_ns = int(all_t.min()) if all_t.size else 0
            self._chunks.append((topic, np.array([t_ns], np.int64), [data]))
            all_t = np.concatenate([all_t, [t_ns]])
        if all_t.size == 0:
            msg = f'nothing to write to {self.path}: no messages were added'
            raise EmptyBagError(msg)
        which = np.concatenate([np.full(c[1].size, k) for k, c in enumerate(self._chunks)])
        index = np.concatenate([np.arange(c[1].size) for c in self._chunks])
        # scenario first among equal stamps, then stable by insertion
        is_scenario = np.array([c[0] == SCENARIO_TOPIC for c in self._chunks])[which]
        order = np.lexsort((~is_scenario, all_t))

        parent = self.path.parent
        _sweep_stale(parent, self.path.name)
        tmp_parent = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.{os.getpid()}.',
                                           suffix='.tmp', dir=parent))
        tmp_bag = tmp_parent / self.path.name
        try:
            plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
            writer = Writer(tmp_bag, version=9, storage_plugin=plugin)
            if self.storage == 'mcap' and self.compress:
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, value)
            store = typestore()
            with writer:
                conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                         for topic, msgtype in self._topics.items()}
                chunk_conns = [conns[c[0]] for c in self._chunks]
                chunk_datas = [c[2] for c in self._chunks]
                write = writer.write
                for k, i, t in zip(which[order].tolist(), index[order].tolist(),
                                   all_t[order].tolist()):
                    write(chunk_conns[k], t, chunk_datas[k][i])
            self._replace(tmp_bag)
        finally:
            shutil.rmtree(tmp_parent, ignore_errors=True)

    def _replace(self, tmp_bag):
        """Move the finished bag ``tmp_bag`` to the final path (atomic; see the module)."""
        _sync_tree(tmp_bag)
        if self.path.exists():
            if not self.overwrite:
                msg = f'{self.path} appeared while writing; not overwriting'
                raise DriveBagError(msg)
            if not _exchange(tmp_bag, self.path):
                old = tmp_bag.parent / (self.path.name + '.old')
                os.replace(self.path, old)
                try:
                    os.replace(tmp_bag, self.path)
                except OSError:
                    os.replace(old, self.path)      # put the previous bag back
                    raise
        else:
            os.replace(tmp_bag, self.path)
        _sync_dir(self.path.parent)


def _sweep_stale(parent: Path, name: str) -> None:
    """Remove the temporary siblings of ``name`` left by writers that died (pid gone)."""
    for stale in parent.glob(f'.{name}.*.tmp'):
        pid = stale.name[len(name) + 2:].split('.', 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(stale, ignore_errors=True)
        except OSError:
            pass                # alive under another user: not ours to remove


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where that is unsupported."""
    func = getattr(ctypes.CDLL(None, use_errno=True), 'renameat2', None)
    if func is None:
        return False
    func.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                     ctypes.c_uint]
    if func(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _sync_dir(path: Path) -> None:
    """Flush a directory's entries to disk (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _sync_tree(bag: Path) -> None:
    """Flush every file of a bag directory, then the directory, to disk."""
    for item in bag.iterdir():
        if item.is_file():
            with open(item, 'rb+') as handle:
                os.fsync(handle.fileno())
    _sync_dir(bag)


def record_passage(path, imu_msgs_raw: Iterable[tuple[int, bytes]],
                   odom_msgs_raw: Iterable[tuple[int, bytes]], *, imu_topic: str = IMU_TOPIC,
                   odom_topic: str = ODOM_TOPIC, scenario_yaml: str | None = None,
                   extra: Iterable = (), storage: str = 'mcap',
                   overwrite: bool = False) -> Path:
    """
    Write the raw messages of one passage, as the node received them, to a bag.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (atomically).
    imu_msgs_raw, odom_msgs_raw : iterable of (int, bytes)
        ``(receive stamp ns, serialised CDR message)`` pairs, e.g. from
        ``rclpy.serialization.serialize_message`` or a subscription with ``raw=True``.
    imu_topic, odom_topic : str
        Topic names to record them under.
    scenario_yaml : str, optional
        Scenario text for ``/bridge_sim/scenario``.
    extra : iterable of (topic, msgtype, iterable of (int, bytes))
        Further topics to record.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.
    overwrite : bool
        Replace an existing bag.

    Returns
    -------
    Path
        The bag directory.

    Raises
    ------
    EmptyBagError
        When there is no Imu message.
    DriveBagError
        When a message is not CDR or the bag cannot be written.

    """
    imu = list(imu_msgs_raw)
    odom = list(odom_msgs_raw)
    if not imu:
        msg = f'no Imu messages to record to {path}'
        raise EmptyBagError(msg)
    with DriveBagWriter(path, storage=storage, overwrite=overwrite) as bag:
        bag.write_raw(imu_topic, IMU_TYPE, [t for t, _ in imu], [d for _, d in imu])
        if odom:
            bag.write_raw(odom_topic, ODOM_TYPE, [t for t, _ in odom], [d for _, d in odom])
        for topic, msgtype, msgs in extra:
            msgs = list(msgs)
            if msgs:
                bag.write_raw(topic, msgtype, [t for t, _ in msgs], [d for _, d in msgs])
        if scenario_yaml is not None:
            bag.write_scenario(scenario_yaml)
    return Path(path)
