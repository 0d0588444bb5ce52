"""
Opening a bag and collecting the raw messages of chosen topics, whatever its storage.

Three paths give the same raw messages. An indexed MCAP file is read straight from its
chunks (:mod:`driveby_common.bag.index`); anything else (sqlite3, unindexed or unusual
MCAP, a storage file without ``metadata.yaml``) goes through rosbags' ``Reader``; and an
MCAP file that rosbags cannot open because it was cut short (recorder killed, power lost)
is read as far as it is intact by :mod:`driveby_common.bag.recovery`, with a
:class:`Recovery` saying what was lost.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
import yaml

from driveby_common.bag.index import (collect_mcap_buffer, FAST_PATH_MAX_BYTES, NoFastPath,
                                      TopicData)
from driveby_common.bag.records import Recovery
from driveby_common.bag.recovery import McapScan, recover_mcap, scan_mcap
from driveby_common.bag.topics import BagTopic
from driveby_common.errors import (BagNotFoundError, CorruptBagError, DriveBagError,
                                   EmptyBagError)


class Collected(NamedTuple):
    """Raw messages read from a bag: storage, topics, messages by topic, recovery."""

    storage: str
    found: tuple
    data: dict
    recovery: Recovery | None = None


def reason(exc: BaseException) -> str:
    """First line of an exception's text (its class name if it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def locate(path: Path) -> Path:
    """Return the rosbags target (directory or storage file); typed errors if none."""
    if not path.exists():
        msg = f'{path}: no such bag'
        raise BagNotFoundError(msg)
    target = path
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        files = sorted([*path.glob('*.mcap'), *path.glob('*.db3')])
        if len(files) != 1:
            msg = f'{path}: not a rosbag2 bag (no metadata.yaml)'
            raise BagNotFoundError(msg)
        target = files[0]
    elif path.is_file() and path.suffix not in ('.mcap', '.db3'):
        msg = f'{path}: not a rosbag2 bag (expected a directory, .mcap or .db3)'
        raise BagNotFoundError(msg)
    if target.is_file() and target.stat().st_size == 0:
        msg = f'{target}: storage file is empty'
        raise EmptyBagError(msg)
    return target


def open_reader(path: Path):
    """Open a rosbags Reader on a bag directory or a storage file, with typed errors."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    target = locate(path)
    try:
        reader = Reader(target)
        reader.open()
    except Exception as exc:  # rosbags, apsw, zstd, struct, yaml all raise their own
        msg = f'{path}: cannot read bag ({reason(exc)})'
        raise CorruptBagError(msg) from exc
    return reader


def storage_of(reader) -> str:
    """Storage plugin name of an open rosbags Reader."""
    storage = getattr(reader.storage, 'metadata', None)
    name = type(reader.storage).__name__.lower()
    if 'sqlite' in name:
        return 'sqlite3'
    if 'mcap' in name:
        return 'mcap'
    files = getattr(reader.storage, 'storages', [])
    if files:
        return 'sqlite3' if 'sqlite' in type(files[0]).__name__.lower() else 'mcap'
    return str(storage)


def reader_topics(reader) -> tuple[BagTopic, ...]:
    """Topics of an open rosbags Reader, connections of one topic merged (counts summed)."""
    topics = {}
    for c in reader.connections:
        ty, count = topics.get(c.topic, (c.msgtype, 0))
        topics[c.topic] = (ty, count + c.msgcount)
    return tuple(BagTopic(t, ty, n) for t, (ty, n) in topics.items())


def _collect_rosbags(path, choose):
    """Read the topics ``choose(found)`` names with rosbags' Reader (any storage)."""
    reader = open_reader(path)
    try:
        found = reader_topics(reader)
        wanted = choose(found)
        conns = [c for c in reader.connections if c.topic in wanted]
        stamps = {t: [] for t in wanted}
        datas = {t: [] for t in wanted}
        topic_of = {c.id: c.topic for c in conns}
        if conns:
            for conn, t_ns, data in reader.messages(connections=conns):
                topic = topic_of[conn.id]
                stamps[topic].append(t_ns)
                datas[topic].append(data)
        out = {t: TopicData(np.asarray(stamps[t], np.int64), None, datas[t]) for t in wanted}
        return Collected(storage_of(reader), found, out)
    except DriveBagError:
        raise
    except Exception as exc:  # a damaged chunk surfaces only while iterating
        msg = f'{path}: cannot read bag ({reason(exc)})'
        raise CorruptBagError(msg) from exc
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902 - closing a damaged bag must not hide the reason
            pass


def _collect_mcap(path, target, choose):
    """Read the chosen topics straight from an indexed MCAP file (vectorised gathers)."""
    storage_file = target
    meta_topics = None
    if target.is_dir():
        try:
            loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
            meta = yaml.load((target / 'metadata.yaml').read_text(), Loader=loader)
            info = meta['rosbag2_bagfile_information']
            files = info['relative_file_paths']
            if (info.get('storage_identifier') != 'mcap' or len(files) != 1
                    or int(info.get('version', 0)) > 9
                    or (info.get('compression_mode') or '').lower() not in ('', 'none')):
                raise NoFastPath('not a single uncompressed-container MCAP bag')
            meta_topics = [(t['topic_metadata']['name'], t['topic_metadata']['type'],
                            int(t['message_count'])) for t in info['topics_with_message_count']]
            if any(t['topic_metadata'].get('serialization_format', 'cdr') != 'cdr'
                   for t in info['topics_with_message_count']):
                raise NoFastPath('non-CDR topics')
        except NoFastPath:
            raise
        except Exception as exc:  # noqa: B902 - let rosbags report a damaged metadata file
            raise NoFastPath(f'metadata: {exc}') from None
        storage_file = target / Path(files[0]).name
        if not storage_file.is_file():
            raise NoFastPath('storage file missing')
    elif target.suffix != '.mcap':
        raise NoFastPath('not an MCAP file')
    try:
        if storage_file.stat().st_size > FAST_PATH_MAX_BYTES:
            raise NoFastPath('large file: read chunk by chunk with rosbags')
        buf = storage_file.read_bytes()
    except OSError as exc:
        raise NoFastPath(str(exc)) from None
    return Collected('mcap', *collect_mcap_buffer(buf, meta_topics, choose))


def _mcap_file(target: Path) -> Path | None:
    """Return the MCAP storage file of a bag target (directory or file), if exactly one."""
    if target.is_file():
        return target if target.suffix == '.mcap' else None
    files = sorted(target.glob('*.mcap'))
    return files[0] if len(files) == 1 else None


def _expected_messages(target: Path) -> int | None:
    """Message count announced by the bag's ``metadata.yaml`` (None if unreadable)."""
    meta = target / 'metadata.yaml' if target.is_dir() else target.parent / 'metadata.yaml'
    try:
        loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
        info = yaml.load(meta.read_text(), Loader=loader)['rosbag2_bagfile_information']
        return int(info['message_count'])
    except Exception:  # noqa: B902 - a missing or damaged metadata file only loses the count
        return None


def scan_damaged(path: Path, error: CorruptBagError) -> tuple[McapScan, int, int | None]:
    """
    Scan the MCAP file of a bag rosbags could not read, or re-raise rosbags' error.

    Parameters
    ----------
    path : Path
        The bag directory or storage file.
    error : CorruptBagError
        The error rosbags' reader gave; raised again when there is nothing to recover
        (not MCAP, structurally complete, or no intact message).

    Returns
    -------
    scan : McapScan
    file_bytes : int
    expected : int or None
        Messages announced by ``metadata.yaml``.

    Raises
    ------
    CorruptBagError
        When nothing can be recovered.

    """
    target = locate(path)
    storage_file = _mcap_file(target)
    if storage_file is None:
        raise error
    try:
        buf = storage_file.read_bytes()
    except OSError:
        raise error from None
    scan = scan_mcap(buf)
    if scan.complete:
        raise error
    if scan.message_count() == 0:
        msg = f'{error}; no intact message to recover ({scan.reason})'
        raise CorruptBagError(msg) from None
    return scan, len(buf), _expected_messages(target)


def collect(path: Path, choose: Callable[[tuple], set]) -> Collected:
    """
    Topics of the bag and the raw messages of the topics ``choose(found)`` returns.

    Parameters
    ----------
    path : Path
        A bag directory or storage file.
    choose : callable
        ``choose(found)`` checks the topics (raising typed errors) and names those to read.

    Returns
    -------
    Collected
        Storage, topics, raw messages of the chosen topics and any recovery.

    Raises
    ------
    DriveBagError
        Typed (missing, empty, corrupt...) with a one-line reason.

    """
    target = locate(path)
    try:
        return _collect_mcap(path, target, choose)
    except DriveBagError:
        raise
    except Exception:  # noqa: B902 - NoFastPath or anything odd: rosbags reads it (or says why)
        pass
    try:
        return _collect_rosbags(path, choose)
    except CorruptBagError as exc:
        scan, file_bytes, expected = scan_damaged(path, exc)
    found, data, recovery = recover_mcap(scan, file_bytes=file_bytes, expected=expected,
                                         choose=choose)
    return Collected('mcap', found, data, recovery)
