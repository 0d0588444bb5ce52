"""
Indexed reading of MCAP files: the summary, the chunk indexes and the message indexes.

What rosbags and ``ros2 bag record`` write is an indexed MCAP file: its summary lists the
channels, schemas and one index per chunk, and each chunk is followed by one message index
per channel giving every message's offset inside the (decompressed) chunk. With these a
topic's payloads are gathered into one (N, L) uint8 array by numpy fancy indexing, without
a Python loop over messages. Anything this fast path does not handle raises
:class:`NoFastPath`, and the caller reads the file with rosbags' general reader instead.
"""
from __future__ import annotations

import struct
from typing import Callable, NamedTuple

import numpy as np

from driveby_common.bag.topics import BagTopic


class TopicData(NamedTuple):
    """Raw messages of one topic: bag times (ns) and either equal-length rows or bytes."""

    log_t_ns: np.ndarray
    rows: object            # ndarray (N, L) uint8, or None
    datas: object           # list of bytes, or None

    def payloads(self):
        """Messages in the form :func:`decode_messages` takes."""
        return self.rows if self.rows is not None else self.datas

    def first(self):
        """First message as bytes (None if there is none)."""
        if self.rows is not None:
            return self.rows[0].tobytes() if len(self.rows) else None
        return bytes(self.datas[0]) if self.datas else None

    def __len__(self):
        return int(self.log_t_ns.size)


class NoFastPath(Exception):
    """The MCAP fast path does not apply; rosbags' general reader is used instead."""


def decompress_chunk(records: bytes, compression: str, size: int, crc: int) -> bytes:
    """Decompress a chunk's records and check their size and CRC (rosbags' decoder)."""
    from rosbags.rosbag2.storage_mcap import decompress

    return decompress(records, compression, size, crc)


MCAP_MAGIC = b'\x89MCAP0\r\n'
#: Larger MCAP files are read by rosbags chunk by chunk instead of at once.
FAST_PATH_MAX_BYTES = 1 << 30


def mcap_string(buf, pos):
    n = int.from_bytes(buf[pos:pos + 4], 'little')
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf-8'), pos + 4 + n


def gather(arr, starts, width):
    """Bytes ``arr[s:s + width]`` for every start, as an (N, width) uint8 array."""
    if starts.size == 0:
        return np.zeros((0, width), np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    return windows[starts]


def mcap_summary(buf):
    """Parse an indexed MCAP file's summary: (channels, schemas, chunk indexes, counts)."""
    size = len(buf)
    if size < 2 * len(MCAP_MAGIC) + 29 or buf[:8] != MCAP_MAGIC or buf[-8:] != MCAP_MAGIC:
        raise NoFastPath('no MCAP magic at both ends')
    footer = size - 8 - 29
    op, length, summary_start, summary_offset_start = struct.unpack_from('<BQQQ', buf, footer)
    if op != 0x02 or length != 20 or summary_start == 0:
        raise NoFastPath('no MCAP summary')
    end = summary_offset_start or footer
    channels, schemas, chunks, counts = {}, {}, [], None
    pos = summary_start
    while pos < end:
        op, length = struct.unpack_from('<BQ', buf, pos)
        body = pos + 9
        if op == 0x03:      # schema
            (sid,) = struct.unpack_from('<H', buf, body)
            name, _ = mcap_string(buf, body + 2)
            schemas[sid] = name
        elif op == 0x04:    # channel
            cid, sid = struct.unpack_from('<HH', buf, body)
            topic, q = mcap_string(buf, body + 4)
            encoding, _ = mcap_string(buf, q)
            channels[cid] = (topic, sid, encoding)
        elif op == 0x08:    # chunk index
            start_t, end_t, chunk_start, chunk_len, map_len = struct.unpack_from(
                '<QQQQI', buf, body)
            q = body + 36
            index_offsets = {}
            for k in range(map_len // 10):
                cid, off = struct.unpack_from('<HQ', buf, q + 10 * k)
                index_offsets[cid] = off
            q += map_len + 8
            compression, q = mcap_string(buf, q)
            chunks.append((start_t, chunk_start, index_offsets, compression))
        elif op == 0x0B:    # statistics
            q = body + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8
            (map_len,) = struct.unpack_from('<I', buf, q)
            counts = {}
            for k in range(map_len // 10):
                cid, n = struct.unpack_from('<HQ', buf, q + 4 + 10 * k)
                counts[cid] = n
        pos = body + length
    return channels, schemas, sorted(chunks, key=lambda c: c[0]), counts


def _mcap_chunk_messages(buf, chunk, cids):
    """Messages of channels ``cids`` in one chunk: {cid: (log_t_ns, payload starts, ends, buf)}."""
    _, chunk_start, index_offsets, _ = chunk
    op, _length = struct.unpack_from('<BQ', buf, chunk_start)
    if op != 0x06:
        raise NoFastPath('chunk index does not point at a chunk')
    body = chunk_start + 9
    _, _, uncompressed_size, crc = struct.unpack_from('<QQQI', buf, body)
    compression, q = mcap_string(buf, body + 28)
    (records_len,) = struct.unpack_from('<Q', buf, q)
    records = bytes(buf[q + 8:q + 8 + records_len])
    if compression:
        records = decompress_chunk(records, compression, uncompressed_size, crc)
    arr = np.frombuffer(records, np.uint8)
    out = {}
    for cid in cids:
        if cid not in index_offsets:
            continue
        pos = index_offsets[cid]
        op, _length, index_cid, pairs_len = struct.unpack_from('<BQHI', buf, pos)
        if op != 0x07 or index_cid != cid:
            raise NoFastPath('bad MCAP message index')
        pairs = np.frombuffer(buf, '<u8', count=pairs_len // 8, offset=pos + 15).reshape(-1, 2)
        offsets = pairs[:, 1].astype(np.int64)
        if offsets.size == 0:
            continue
        if offsets.max() + 31 > arr.size:
            raise NoFastPath('message index points past its chunk')
        head = gather(arr, offsets, 31)
        if np.any(head[:, 0] != 0x05):
            raise NoFastPath('message index does not point at messages')
        rec_len = head[:, 1:9].copy().view('<u8').ravel().astype(np.int64)
        channel = head[:, 9:11].copy().view('<u2').ravel()
        log_t = head[:, 15:23].copy().view('<u8').ravel().astype(np.int64)
        if np.any(channel != cid) or np.any(rec_len < 22):
            raise NoFastPath('message index does not match its messages')
        starts = offsets + 31
        ends = offsets + 9 + rec_len
        if ends.max() > arr.size:
            raise NoFastPath('message runs past its chunk')
        out[cid] = (log_t, starts, ends, arr)
    return out


def collect_mcap_buffer(buf, meta_topics: list | None,
                        choose: Callable[[tuple], set]) -> tuple[tuple, dict]:
    """
    Read the chosen topics of an indexed MCAP file held in memory.

    Parameters
    ----------
    buf : bytes
        The whole MCAP file.
    meta_topics : list of (name, msgtype, count), optional
        The topics ``metadata.yaml`` announces; from the file's statistics if None.
    choose : callable
        ``choose(found)`` returns the set of topic names to read.

    Returns
    -------
    found : tuple of BagTopic
    data : dict of str to TopicData

    Raises
    ------
    NoFastPath
        When the file is not a plain indexed CDR MCAP file.

    """
    try:
        channels, schemas, chunks, counts = mcap_summary(buf)
    except (struct.error, UnicodeDecodeError, IndexError) as exc:
        raise NoFastPath(f'summary: {exc}') from None
    if any(enc != 'cdr' for _, _, enc in channels.values()):
        raise NoFastPath('non-CDR channels')
    if meta_topics is None:
        if counts is None:
            raise NoFastPath('no statistics')
        merged = {}
        for cid, (topic, sid, _) in channels.items():
            ty, n = merged.get(topic, (schemas.get(sid, ''), 0))
            merged[topic] = (ty, n + counts.get(cid, 0))
        meta_topics = [(t, ty, n) for t, (ty, n) in merged.items()]
    found = tuple(BagTopic(t, ty, n) for t, ty, n in meta_topics)
    wanted = choose(found)
    types = {t.name: t.msgtype for t in found}
    cids = {cid: topic for cid, (topic, sid, _) in channels.items()
            if topic in wanted and schemas.get(sid) == types.get(topic)}
    parts = {t: [] for t in wanted}
    try:
        for chunk in chunks:
            got = _mcap_chunk_messages(buf, chunk, [c for c in cids if c in chunk[2]])
            for cid, part in got.items():
                parts[cids[cid]].append(part)
    except (struct.error, ValueError, IndexError) as exc:
        raise NoFastPath(f'chunks: {exc}') from None
    out = {}
    for topic in wanted:
        out[topic] = assemble(parts[topic])
        expected = next((t.message_count for t in found if t.name == topic), None)
        if expected is not None and len(out[topic]) != expected:
            raise NoFastPath(f'{topic}: {len(out[topic])} indexed messages, '
                             f'metadata says {expected}')
    return found, out


def assemble(parts):
    """Join per-chunk (log_t, starts, ends, arr) parts into a time-ordered TopicData."""
    if not parts:
        return TopicData(np.zeros(0, np.int64), np.zeros((0, 0), np.uint8), None)
    log_t = np.concatenate([p[0] for p in parts])
    lengths = np.concatenate([p[2] - p[1] for p in parts])
    order = np.argsort(log_t, kind='stable')
    sorted_already = bool(np.all(order == np.arange(order.size)))
    if lengths.size and np.all(lengths == lengths[0]):
        width = int(lengths[0])
        rows = np.concatenate([gather(p[3], p[1], width) for p in parts])
        if not sorted_already:
            rows = rows[order]
        return TopicData(log_t[order], rows, None)
    datas = [p[3][s:e].tobytes() for p in parts for s, e in zip(p[1].tolist(), p[2].tolist())]
    if not sorted_already:
        datas = [datas[i] for i in order.tolist()]
    return TopicData(log_t[order], None, datas)
