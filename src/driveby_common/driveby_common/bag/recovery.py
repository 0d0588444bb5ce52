"""
Recovery of truncated or damaged MCAP recordings, chunk by chunk.

A recorder killed or a power cut leaves an MCAP file without its summary, footer and end
magic, although every chunk written before the cut is intact. Like MCAP's own recovery,
:func:`scan_mcap` reads the file's records from the start, keeps every complete record
(chunks are decompressed and their CRC checked; schemas, channels and messages inside them
are kept) and stops at the first incomplete or damaged record. The result says how many
bytes were intact and why the scan stopped, so a reader can report what was lost.
"""
from __future__ import annotations

import struct
from typing import Callable, NamedTuple

import numpy as np

from driveby_common.bag.index import (assemble, decompress_chunk, MCAP_MAGIC, mcap_string,
                                      TopicData)
from driveby_common.bag.records import Recovery
from driveby_common.bag.topics import BagTopic

_HEAD = 9                       # opcode (1) + record length (8)
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OPCODES = frozenset(range(0x01, 0x10))
_MESSAGE_HEAD = 22              # channel id, sequence, log time, publish time


class McapScan(NamedTuple):
    """
    What :func:`scan_mcap` found in an MCAP file.

    Attributes
    ----------
    channels : dict of int to (str, int, str)
        Channel id -> (topic, schema id, message encoding).
    schemas : dict of int to str
        Schema id -> message type name.
    parts : dict of int to list
        Channel id -> ``(log_t_ns, payload starts, payload ends, byte array)`` per chunk.
    intact_bytes : int
        End of the last intact record, bytes from the start of the file.
    complete : bool
        The file ends with a footer and the end magic, every record intact.
    reason : str
        Why the scan stopped before the end (``''`` when complete).

    """

    channels: dict
    schemas: dict
    parts: dict
    intact_bytes: int
    complete: bool
    reason: str

    def message_count(self) -> int:
        """Messages recovered, every channel."""
        return sum(int(p[0].size) for parts in self.parts.values() for p in parts)


class _Damaged(Exception):
    """A record is malformed; the scan stops before it."""


def _records(buf, start, end):
    """Yield (opcode, body start, body end) of complete records in ``buf[start:end]``."""
    pos = start
    while pos + _HEAD <= end:
        op, length = struct.unpack_from('<BQ', buf, pos)
        if op not in _OPCODES:
            raise _Damaged(f'byte {pos} holds no MCAP record (opcode {op:#04x})')
        body = pos + _HEAD
        if length > end - body:
            raise _Damaged(f'record at byte {pos} is incomplete')
        yield op, body, body + length
        pos = body + length
    if pos != end:
        raise _Damaged(f'record at byte {pos} is incomplete')


def _definition(op, buf, body, schemas, channels):
    """Keep a schema or channel record."""
    if op == _OP_SCHEMA:
        (sid,) = struct.unpack_from('<H', buf, body)
        schemas[sid], _ = mcap_string(buf, body + 2)
    else:
        cid, sid = struct.unpack_from('<HH', buf, body)
        topic, q = mcap_string(buf, body + 4)
        encoding, _ = mcap_string(buf, q)
        channels[cid] = (topic, sid, encoding)


def _messages(buf, start, end, schemas, channels):
    """Schemas, channels and messages of ``buf[start:end]``: {cid: (log_t, starts, ends)}."""
    found = {}
    for op, body, stop in _records(buf, start, end):
        if op in (_OP_SCHEMA, _OP_CHANNEL):
            _definition(op, buf, body, schemas, channels)
        elif op == _OP_MESSAGE:
            if stop - body < _MESSAGE_HEAD:
                raise _Damaged(f'message at byte {body - _HEAD} is too short')
            cid, _, log_t = struct.unpack_from('<HIQ', buf, body)
            found.setdefault(cid, []).append((log_t, body + _MESSAGE_HEAD, stop))
    return {cid: tuple(np.array(col, np.int64) for col in zip(*rows))
            for cid, rows in found.items()}


def _chunk(buf, body, stop, schemas, channels):
    """Decompress one chunk record and return its messages and their byte array."""
    _, _, size, crc = struct.unpack_from('<QQQI', buf, body)
    compression, q = mcap_string(buf, body + 28)
    (records_len,) = struct.unpack_from('<Q', buf, q)
    if q + 8 + records_len > stop:
        raise _Damaged(f'chunk at byte {body - _HEAD} overruns its record')
    try:
        records = decompress_chunk(bytes(buf[q + 8:q + 8 + records_len]), compression,
                                   size, crc)
    except Exception as exc:  # noqa: B902 - zstd, lz4 and rosbags raise their own errors
        text = str(exc).strip().splitlines()
        raise _Damaged(f'chunk at byte {body - _HEAD} is damaged '
                       f'({text[0] if text else type(exc).__name__})') from None
    local_schemas, local_channels = dict(schemas), dict(channels)
    found = _messages(records, 0, len(records), local_schemas, local_channels)
    schemas.update(local_schemas)
    channels.update(local_channels)
    return found, np.frombuffer(records, np.uint8)


def scan_mcap(buf: bytes) -> McapScan:
    """
    Read an MCAP file's records from the start up to the first incomplete or damaged one.

    Parameters
    ----------
    buf : bytes
        The file's content (possibly cut anywhere).

    Returns
    -------
    McapScan
        Channels, schemas and the messages of every intact record.

    """
    size = len(buf)
    if size < len(MCAP_MAGIC) or bytes(buf[:len(MCAP_MAGIC)]) != MCAP_MAGIC:
        return McapScan({}, {}, {}, 0, False, 'no MCAP magic at the start')
    schemas, channels, parts = {}, {}, {}
    whole = np.frombuffer(buf, np.uint8)
    intact = len(MCAP_MAGIC)
    try:
        for op, body, stop in _records(buf, intact, size):
            if op == _OP_CHUNK:
                found, arr = _chunk(buf, body, stop, schemas, channels)
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                found, arr = _messages(buf, body - _HEAD, stop, schemas, channels), whole
            else:
                found, arr = {}, None
            for cid, (log_t, starts, ends) in found.items():
                parts.setdefault(cid, []).append((log_t, starts, ends, arr))
            intact = stop
            if op == _OP_FOOTER:
                if bytes(buf[stop:]) != MCAP_MAGIC:
                    raise _Damaged(f'no MCAP end magic after the footer at byte {stop}')
                return McapScan(channels, schemas, parts, size, True, '')
        raise _Damaged(f'file ends at byte {size} without a footer')
    except (_Damaged, struct.error, UnicodeDecodeError) as exc:
        reason = (str(exc) if isinstance(exc, _Damaged)
                  else f'record at byte {intact} is malformed')
        return McapScan(channels, schemas, parts, intact, False, reason)


def scan_topics(scan: McapScan) -> dict:
    """Return {topic: (msgtype, parts)} of a scan, channels of one topic merged."""
    by_topic = {}
    for cid, (topic, sid, _) in scan.channels.items():
        entry = by_topic.setdefault(topic, (scan.schemas.get(sid, ''), []))
        entry[1].extend(scan.parts.get(cid, []))
    return by_topic


def recovered_topics(scan: McapScan) -> tuple:
    """Topics of a scan as :class:`BagTopic` with the number of messages recovered."""
    return tuple(BagTopic(t, ty, sum(int(p[0].size) for p in ps))
                 for t, (ty, ps) in scan_topics(scan).items())


def recovered_messages(scan: McapScan, topics=None) -> list:
    """
    Recovered messages as ``(topic, msgtype, log_t_ns, bytes)`` in bag-time order.

    Parameters
    ----------
    scan : McapScan
        The scan of the file.
    topics : collection of str, optional
        Restrict to these topics.

    Returns
    -------
    list of tuple
        Stable-sorted by bag time (file order among equal times).

    """
    out = []
    for topic, (msgtype, parts) in scan_topics(scan).items():
        if topics is not None and topic not in topics:
            continue
        for log_t, starts, ends, arr in parts:
            out.extend((int(t), topic, msgtype, arr[s:e].tobytes())
                       for t, s, e in zip(log_t.tolist(), starts.tolist(), ends.tolist()))
    out.sort(key=lambda m: m[0])
    return [(topic, msgtype, t, data) for t, topic, msgtype, data in out]


def recovery_of(scan: McapScan, *, file_bytes: int, expected: int | None) -> Recovery:
    """
    Summarise what a scan kept and lost.

    Parameters
    ----------
    scan : McapScan
        The scan of the file.
    file_bytes : int
        Size of the file, bytes.
    expected : int, optional
        Messages the bag's ``metadata.yaml`` announces.

    Returns
    -------
    Recovery

    """
    return Recovery(file_bytes=file_bytes, intact_bytes=scan.intact_bytes,
                    messages_read=scan.message_count(), messages_expected=expected,
                    reason=scan.reason or 'complete')


def recover_mcap(scan: McapScan, *, file_bytes: int, expected: int | None,
                 choose: Callable[[tuple], set]) -> tuple[tuple, dict, Recovery]:
    """
    Read the chosen topics of a truncated MCAP file as far as it is intact.

    Parameters
    ----------
    scan : McapScan
        The scan of the file (:func:`scan_mcap`).
    file_bytes : int
        Size of the file, bytes.
    expected : int, optional
        Messages the bag's ``metadata.yaml`` announces.
    choose : callable
        ``choose(found)`` returns the set of topic names to read (it raises the reader's
        typed errors, e.g. when a needed topic was not recovered).

    Returns
    -------
    found : tuple of BagTopic
        Topics with the number of messages recovered.
    data : dict of str to TopicData
        Raw messages of the chosen topics, in bag-time order.
    recovery : Recovery
        What was lost.

    """
    by_topic = scan_topics(scan)
    found = recovered_topics(scan)
    recovery = recovery_of(scan, file_bytes=file_bytes, expected=expected)
    wanted = choose(found)
    empty = TopicData(np.zeros(0, np.int64), None, [])
    data = {t: assemble(by_topic[t][1]) if t in by_topic else empty for t in wanted}
    return found, data, recovery
