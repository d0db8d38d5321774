"""Bulk access to the raw message bytes of chosen topics, one format at a time.

- ROS1 (v2.0): the bag's own index — connection and chunk-info records at ``index_pos``,
  and the index-data records after each chunk — parsed with numpy; each chunk that holds
  a wanted connection is read and decompressed once (none, bz2, lz4) and its message
  records located from the index offsets in one vectorised pass.
- ROS2 sqlite3: one SQL query per topic for its blobs (topics fetched in parallel threads).
- ROS2 mcap: the chunk indexes (via rosbags' McapReader) and the per-chunk message-index
  records; each chunk decompressed once, message records located from the offsets.

Every reader yields :class:`Piece` objects (a :class:`~pipeline.ingest.bag_decode.RawBatch`
plus each message's record time and topic) that the caller decodes piece by piece, so
memory stays near one decompressed chunk plus the decoded arrays.
"""

from __future__ import annotations

import bz2
import io
import mmap
import sqlite3
import struct
import sys
from collections.abc import Callable, Collection, Generator, Iterator
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
from lz4.frame import decompress as lz4_decompress  # type: ignore[import-untyped]

from pipeline.core.threads import ordered_map, usable_cpus

from .bag_decode import RawBatch, record_runs

if sys.version_info >= (3, 14):  # pragma: no cover
    from compression import zstd
else:
    from backports import zstd

if TYPE_CHECKING:
    from rosbags.interfaces import Connection


class BagCorrupt(Exception):
    """The container (records, chunks, index) is damaged or truncated."""


@dataclass(frozen=True)
class Piece:
    """Raw messages of one topic from one chunk (or one query)."""

    topic: str
    batch: RawBatch
    record_ns: np.ndarray  # (n,) int64 record (receive) time, ns since the epoch


# ----------------------------------------------------------------------------- ROS1

ROS1_MAGIC = b"#ROSBAG V2.0\n"


@dataclass(frozen=True)
class Ros1Connection:
    """A ROS1 connection record."""

    id: int
    topic: str
    msgtype: str  # ROS1 spelling, e.g. geometry_msgs/PoseStamped
    md5sum: str
    msgdef: str


@dataclass(frozen=True)
class Ros1ChunkInfo:
    """A ROS1 chunk-info record."""

    pos: int
    counts: dict[int, int]


@dataclass(frozen=True)
class Ros1Index:
    """What the end of a ROS1 bag says about its content."""

    connections: list[Ros1Connection]
    chunks: list[Ros1ChunkInfo]
    size: int


def _read_exact(f: BinaryIO, n: int, what: str) -> bytes:
    data = f.read(n)
    if len(data) != n:
        msg = f"file ends inside {what} (wanted {n} bytes, got {len(data)})"
        raise BagCorrupt(msg)
    return data


def _parse_fields(raw: bytes, what: str) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    pos = 0
    while pos < len(raw):
        if pos + 4 > len(raw):
            raise BagCorrupt(f"{what}: truncated header field")
        (size,) = struct.unpack_from("<I", raw, pos)
        pos += 4
        if pos + size > len(raw):
            raise BagCorrupt(f"{what}: header field longer than its header")
        name, sep, value = raw[pos : pos + size].partition(b"=")
        if not sep:
            raise BagCorrupt(f"{what}: header field without '='")
        fields[name.decode("latin-1")] = value
        pos += size
    return fields


def _read_record(f: BinaryIO, what: str, data: bool = True) -> tuple[dict[str, bytes], bytes, int]:
    """Read one record: (header fields, data (empty unless ``data``), data length)."""
    (hlen,) = struct.unpack("<I", _read_exact(f, 4, what))
    header = _parse_fields(_read_exact(f, hlen, what), what)
    (dlen,) = struct.unpack("<I", _read_exact(f, 4, what))
    if data:
        return header, _read_exact(f, dlen, what), dlen
    f.seek(dlen, 1)
    return header, b"", dlen


def _field_int(header: dict[str, bytes], name: str, fmt: str, what: str) -> int:
    try:
        return int(struct.unpack(fmt, header[name])[0])
    except (KeyError, struct.error) as err:
        raise BagCorrupt(f"{what}: field {name!r} missing or malformed") from err


def _op(header: dict[str, bytes], what: str) -> int:
    return _field_int(header, "op", "<B", what)


def read_ros1_index(f: BinaryIO) -> Ros1Index:
    """Parse the bag header, connection records and chunk-info records."""
    f.seek(0, 2)
    size = f.tell()
    f.seek(0)
    magic = f.read(len(ROS1_MAGIC))
    if magic != ROS1_MAGIC:
        raise BagCorrupt("not a ROS1 v2.0 bag (bad magic line)")
    header, _, _ = _read_record(f, "bag header")
    if _op(header, "bag header") != 3:
        raise BagCorrupt("first record is not the bag header")
    if header.get("encryptor"):
        raise BagCorrupt(f"encrypted bags ({header['encryptor'].decode()}) are not supported")
    index_pos = _field_int(header, "index_pos", "<Q", "bag header")
    conn_count = _field_int(header, "conn_count", "<I", "bag header")
    chunk_count = _field_int(header, "chunk_count", "<I", "bag header")
    if index_pos == 0 or index_pos > size:
        raise BagCorrupt(
            "bag is not indexed or its index lies beyond the end of the file "
            "(truncated during recording?); run `rosbag reindex` on it"
        )
    f.seek(index_pos)
    connections = []
    for _ in range(conn_count):
        hdr, data, _ = _read_record(f, "connection record")
        if _op(hdr, "connection record") != 7:
            raise BagCorrupt("expected a connection record in the index")
        fields = _parse_fields(data, "connection record")
        connections.append(
            Ros1Connection(
                _field_int(hdr, "conn", "<I", "connection record"),
                _normalize_topic(hdr.get("topic", b"").decode()),
                fields.get("type", b"").decode(),
                fields.get("md5sum", b"").decode(),
                fields.get("message_definition", b"").decode(),
            )
        )
    chunks = []
    for _ in range(chunk_count):
        hdr, data, _ = _read_record(f, "chunk info record")
        if _op(hdr, "chunk info record") != 6:
            raise BagCorrupt("expected a chunk info record in the index")
        count = _field_int(hdr, "count", "<I", "chunk info record")
        if len(data) != 8 * count:
            raise BagCorrupt("chunk info record has the wrong size")
        pairs = np.frombuffer(data, dtype="<u4").reshape(-1, 2)
        chunks.append(
            Ros1ChunkInfo(
                _field_int(hdr, "chunk_pos", "<Q", "chunk info record"),
                {int(c): int(n) for c, n in pairs},
            )
        )
    return Ros1Index(connections, chunks, size)


def _normalize_topic(name: str) -> str:
    """rosbags' topic normalisation (leading slash kept, repeated slashes collapsed)."""
    return f"{'/' * name.startswith('/')}{'/'.join(x for x in name.split('/') if x)}"


_DECOMPRESS = {"none": lambda b: b, "bz2": bz2.decompress, "lz4": lz4_decompress}


def _ros1_locate(
    chunk: np.ndarray, offsets: np.ndarray, conns: np.ndarray, limit: np.ndarray | None = None
) -> np.ndarray:
    """(n, 2) start and end of the message data of the records at ``offsets``.

    The records' headers are checked against the first one's layout in one pass; a record
    that does not match (another field order, a connection record in front of it) is
    parsed on its own. ``limit``: where each record's chunk ends (default: ``chunk``'s end).
    """
    n = offsets.shape[0]
    out = np.empty((2, n), dtype=np.int64).T  # columns contiguous: written and read as such
    if limit is None:
        limit = np.full(n, chunk.shape[0], dtype=np.int64)
    if n == 0:
        return out
    if np.any(offsets + 4 > limit):
        raise BagCorrupt("index offset beyond the end of its chunk")
    (h0,) = struct.unpack_from("<I", chunk.data, int(offsets[0]))
    first = int(offsets[0])
    raw0 = chunk[first + 4 : min(first + 4 + h0, int(limit[0]))].tobytes()
    template, op_at, conn_at = _header_template(raw0)
    ok = np.zeros(n, dtype=bool)
    if template is not None:
        width = h0 + 8  # header length, header, data length
        fits = offsets + width <= limit
        every = bool(fits.all())
        room: np.ndarray | slice = slice(None) if every else np.flatnonzero(fits)
        # the header length, "op=\x02" and the connection id where the first record has
        # them (a record laid out otherwise is parsed on its own below): four words read
        # in place through structured views of the records, run by run of equal stride
        fields = np.dtype({
            "names": ["hlen", "op", "conn", "dlen"],
            "formats": ["<u4"] * 4,
            "offsets": [0, 4 + op_at - 3, 4 + conn_at, width - 4],
            "itemsize": width,
        })  # fmt: skip
        (op_tag,) = struct.unpack("<I", b"op=\x02")
        at = offsets[room]
        want = conns[room]
        match = np.empty(at.shape[0], dtype=bool)
        lens = np.empty(at.shape[0], dtype=np.int64)
        for a, b, words in record_runs(chunk, at, fields):
            m = match[a:b]
            np.equal(words["hlen"], h0, out=m)
            m &= words["op"] == op_tag
            m &= words["conn"] == want[a:b]
            lens[a:b] = words["dlen"]
        # records that do not match get their span from _ros1_locate_one below
        ok[room] = match
        dstart = at + width
        lens += dstart
        out[room, 0] = dstart
        out[room, 1] = lens
    for i in np.flatnonzero(~ok).tolist():
        out[i] = _ros1_locate_one(chunk, int(offsets[i]), int(conns[i]), int(limit[i]))
    if np.any(out[:, 1] > limit):
        raise BagCorrupt("message data runs past the end of its chunk")
    return out


def _header_template(raw: bytes) -> tuple[bytes | None, int, int]:
    """Layout of a message-data record header: (header, offset of op value, of conn value)."""
    try:
        fields = _parse_fields(raw, "message record")
    except BagCorrupt:
        return None, 0, 0
    if fields.get("op") != b"\x02" or len(fields.get("conn", b"")) != 4:
        return None, 0, 0
    pos = 0
    at: dict[bytes, int] = {}
    while pos < len(raw):
        (size,) = struct.unpack_from("<I", raw, pos)
        name = raw[pos + 4 : pos + 4 + size].partition(b"=")[0]
        at[name] = pos + 4 + len(name) + 1
        pos += 4 + size
    return raw, at[b"op"], at[b"conn"]


def _ros1_locate_one(chunk: np.ndarray, off: int, conn: int, size: int) -> tuple[int, int]:
    view = chunk.data
    while True:
        if off + 4 > size:
            raise BagCorrupt("message record runs past the end of its chunk")
        (hlen,) = struct.unpack_from("<I", view, off)
        if off + 8 + hlen > size:
            raise BagCorrupt("message record runs past the end of its chunk")
        fields = _parse_fields(bytes(view[off + 4 : off + 4 + hlen]), "message record")
        (dlen,) = struct.unpack_from("<I", view, off + 4 + hlen)
        op = fields.get("op")
        if op == b"\x07":  # connection record in front of the message: skip it
            off += 8 + hlen + dlen
            continue
        if op != b"\x02":
            raise BagCorrupt("index points at a record that is not message data")
        if _field_int(fields, "conn", "<I", "message record") != conn:
            raise BagCorrupt("index points at a message of another connection")
        start = off + 8 + hlen
        return start, start + dlen


BATCH_BYTES = 8 << 20
"""Decompressed chunks are gathered into batches of about this size before decoding."""


@dataclass
class _Batcher:
    """Located messages per topic, gathered into pieces for decoding.

    Decompressed chunks are merged into one buffer per batch; messages of uncompressed
    chunks are taken where they lie in the memory-mapped file (``mapped``, positions in
    file coordinates), without any copy.
    """

    chunks: list[np.ndarray]
    spans: dict[str, list[tuple[int, np.ndarray, np.ndarray]]]  # topic -> (chunk, span, ns)
    size: int = 0
    mapped: np.ndarray | None = None
    direct: dict[str, list[tuple[np.ndarray, np.ndarray]]] | None = None

    def add(self, chunk: np.ndarray, topic: str, span: np.ndarray, stamp: np.ndarray) -> None:
        if not self.chunks or self.chunks[-1] is not chunk:
            self.chunks.append(chunk)
            self.size += chunk.shape[0]
        self.spans.setdefault(topic, []).append((len(self.chunks) - 1, span, stamp))

    def add_mapped(self, topic: str, span: np.ndarray, stamp: np.ndarray) -> None:
        if self.direct is None:
            self.direct = {}
        self.direct.setdefault(topic, []).append((span, stamp))

    def locate_mapped(
        self,
        parts: dict[str, list[tuple[np.ndarray, ...]]],
        locate: Callable[..., np.ndarray],
    ) -> None:
        """The messages of the uncompressed chunks, located all at once per topic from
        ``parts`` (topic -> per chunk: file offsets, channel ids, chunk ends, record ns):
        ``locate(buf, offsets, ids, ends)`` gives their (n, 2) spans. Each topic's index
        arrays are let go as soon as its spans are known."""
        if not parts:
            return
        assert self.mapped is not None
        for topic in list(parts):
            off, ids, limit, stamp = (
                np.concatenate(x) for x in zip(*parts.pop(topic), strict=True)
            )
            span = locate(self.mapped, off, ids, limit)
            del off, ids, limit
            self.add_mapped(topic, span, stamp)

    def flush(self, final: bool = False) -> Iterator[Piece]:
        if final and self.direct and self.mapped is not None:
            for topic in list(self.direct):  # each topic's parts let go once it is a piece
                parts = self.direct.pop(topic)
                span, stamp = parts[0] if len(parts) == 1 else (
                    np.concatenate([sp for sp, _ in parts]),
                    np.concatenate([ns for _, ns in parts]),
                )  # fmt: skip
                del parts
                yield Piece(topic, RawBatch(self.mapped, span[:, 0], span[:, 1]), stamp)
        if not self.chunks:
            return
        if len(self.chunks) == 1:
            buf, base = self.chunks[0], np.zeros(1, np.int64)
        else:
            buf = np.concatenate(self.chunks)
            base = np.concatenate([[0], np.cumsum([c.shape[0] for c in self.chunks])[:-1]])
        for topic, spans in self.spans.items():
            start = np.concatenate([base[k] + sp[:, 0] for k, sp, _ in spans])
            end = np.concatenate([base[k] + sp[:, 1] for k, sp, _ in spans])
            stamp = np.concatenate([ns for _, _, ns in spans])
            yield Piece(topic, RawBatch(buf, start, end), stamp)
        self.chunks, self.spans, self.size = [], {}, 0


def _map_file(f: BinaryIO) -> np.ndarray | None:
    """The whole file as a read-only uint8 array (memory-mapped), None where mmap fails."""
    try:
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError, io.UnsupportedOperation):
        return None
    return np.frombuffer(mm, dtype=np.uint8)


def ros1_pieces(f: BinaryIO, index: Ros1Index, topics: Collection[str]) -> Iterator[Piece]:
    """Raw messages of ``topics`` in chunk order (index order within each chunk).

    Each chunk is read and decompressed once and its messages located from the index;
    decompressed chunks are merged into batches of about ``BATCH_BYTES`` for decoding,
    uncompressed ones are used in place in the memory-mapped file.
    """
    topic_of = {c.id: c.topic for c in index.connections if c.topic in topics}
    batcher = _Batcher([], {}, mapped=_map_file(f))
    mapped: dict[str, list[tuple[np.ndarray, ...]]] = {}
    for info in index.chunks:
        if not any(cid in topic_of for cid in info.counts):
            continue
        chunk, entries, base = _ros1_chunk(f, info, topic_of, batcher.mapped)
        if not entries:
            continue
        by_topic: dict[str, list[tuple[int, np.ndarray]]] = {}
        for conn, ent in entries.items():
            by_topic.setdefault(topic_of[conn], []).append((conn, ent))
        for topic, group in by_topic.items():
            ent = np.concatenate([e for _, e in group])
            conns = np.concatenate([np.full(e.shape[0], c, dtype=np.uint32) for c, e in group])
            stamp = ent[:, 0].astype(np.int64) * 1_000_000_000 + ent[:, 1].astype(np.int64)
            if len(group) > 1:
                order = np.argsort(stamp, kind="stable")
                ent, conns, stamp = ent[order], conns[order], stamp[order]
            if base is None:
                span = _ros1_locate(chunk, ent[:, 2].astype(np.int64), conns)
                batcher.add(chunk, topic, span, stamp)
            else:  # located below, all chunks at once, in file coordinates
                offsets = ent[:, 2].astype(np.int64) + base
                limit = np.full(offsets.shape[0], base + chunk.shape[0], dtype=np.int64)
                mapped.setdefault(topic, []).append((offsets, conns, limit, stamp))
        if batcher.size >= BATCH_BYTES:
            yield from batcher.flush()
    batcher.locate_mapped(mapped, _ros1_locate)
    yield from batcher.flush(final=True)


def _ros1_chunk(
    f: BinaryIO, info: Ros1ChunkInfo, topic_of: dict[int, str], mapped: np.ndarray | None
) -> tuple[np.ndarray, dict[int, np.ndarray], int | None]:
    """A chunk's bytes, the index entries (sec, nsec, offset) of ``topic_of``, and, for an
    uncompressed chunk inside ``mapped``, its data's file offset (None: a decompressed copy).
    """
    f.seek(info.pos)
    hdr, _, dlen = _read_record(f, "chunk record", data=False)
    if _op(hdr, "chunk record") != 5:
        raise BagCorrupt(f"no chunk record at offset {info.pos}")
    data_pos = f.tell() - dlen
    compression = hdr.get("compression", b"").decode()
    if compression not in _DECOMPRESS:
        raise BagCorrupt(f"chunk compression {compression!r} is not supported")
    usize = _field_int(hdr, "size", "<I", "chunk record")
    entries: dict[int, np.ndarray] = {}
    for _ in range(len(info.counts)):
        ihdr, idata, _ = _read_record(f, "index data record")
        if _op(ihdr, "index data record") != 4:
            raise BagCorrupt("expected an index data record after a chunk")
        conn = _field_int(ihdr, "conn", "<I", "index data record")
        count = _field_int(ihdr, "count", "<I", "index data record")
        if len(idata) != 12 * count:
            raise BagCorrupt("index data record has the wrong size")
        if conn in topic_of:
            entries[conn] = np.frombuffer(idata, dtype="<u4").reshape(-1, 3)
    if not entries:
        return np.zeros(0, np.uint8), entries, None
    if compression == "none" and mapped is not None:
        if data_pos + dlen > mapped.shape[0] or dlen != usize:
            raise BagCorrupt(f"chunk at offset {info.pos} runs past the end of the file")
        return mapped[data_pos : data_pos + dlen], entries, data_pos
    f.seek(data_pos)
    raw = _read_exact(f, dlen, "chunk data")
    try:
        plain = _DECOMPRESS[compression](raw)
    except Exception as err:  # bz2/lz4 raise OSError, ValueError, RuntimeError
        raise BagCorrupt(f"chunk at offset {info.pos} does not decompress: {err}") from err
    if len(plain) != usize:
        raise BagCorrupt(f"chunk at offset {info.pos} has the wrong decompressed size")
    return np.frombuffer(plain, dtype=np.uint8), entries, None


# ----------------------------------------------------------------------------- ROS2


try:  # rosbags' own sqlite binding, with a recent SQLite
    import apsw

    DB_ERRORS: tuple[type[Exception], ...] = (sqlite3.DatabaseError, apsw.Error)
    TOO_BIG: tuple[type[Exception], ...] = (sqlite3.DataError, apsw.TooBigError)
except ImportError:  # pragma: no cover - rosbags depends on apsw
    apsw = None  # type: ignore[assignment]  # the module, or None without it
    DB_ERRORS = (sqlite3.DatabaseError,)
    TOO_BIG = (sqlite3.DataError,)


MMAP_BYTES = 1 << 34  # let SQLite map the file instead of copying pages (read-only, ~20 % faster)


def _connect(path: Path) -> Any:
    """A read-only connection to an immutable database file, memory-mapped."""
    if apsw is not None:
        flags = apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI
        db = apsw.Connection(f"file:{path}?immutable=1", flags=flags)
    else:
        db = sqlite3.connect(f"file:{path}?immutable=1&mode=ro", uri=True)
    db.execute(f"PRAGMA mmap_size={MMAP_BYTES}")
    return db


@dataclass(frozen=True)
class Sqlite3Topic:
    """A topic of a ROS2 sqlite3 storage file."""

    id: int
    name: str
    msgtype: str
    serialization_format: str


class Sqlite3Storage:
    """A ROS2 .db3 file opened read-only (apsw's bundled SQLite when present, it is about
    twice as fast at the concatenating query as the standard library's older one).

    rosbags' own reader counts every topic's messages with a join over the whole message
    table on opening; this one reads only the topics and message definitions.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.db = _connect(path)
            tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master")}
            if not {"topics", "messages"} <= tables:
                raise BagCorrupt("no topics/messages tables: not a ROS2 sqlite3 bag")
            self.topics = [
                Sqlite3Topic(int(i), str(n), str(t), str(f))
                for i, n, t, f in self.db.execute(
                    "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
                )
            ]
            self.definitions: list[tuple[str, str, str]] = []
            if "message_definitions" in tables:
                self.definitions = [
                    (str(t), str(e), str(d))
                    for t, e, d in self.db.execute(
                        "SELECT topic_type, encoding, encoded_message_definition "
                        "FROM message_definitions ORDER BY id"
                    )
                ]
        except DB_ERRORS as err:
            raise BagCorrupt(f"{path.name} is not a readable sqlite3 database: {err}") from err

    def close(self) -> None:
        self.db.close()

    def pieces(self, topics: Collection[str], message_compressed: bool) -> Generator[Piece]:
        """One piece per topic, each from one query that concatenates its blobs in SQLite.

        With several topics and cores, the next topics' queries run ahead in worker
        threads, each on a connection of its own (SQLite releases the GIL while it steps
        through the table), at most one topic per core in flight.
        """
        ids = {t.id: t.name for t in self.topics if t.name in topics}
        if not ids:
            return
        try:
            # timestamps are fetched relative to the earliest (found via the index): less text
            (t0,) = self.db.execute("SELECT min(timestamp) FROM messages").fetchone()
            fetch = partial(_fetch, t0=t0 or 0, decompress=message_compressed)
            own = partial(_on_own_connection, self.path, fetch)
            with closing(ordered_map(own, ids, min(len(ids), usable_cpus()))) as results:
                yield from self._ordered(ids, results)
        except DB_ERRORS as err:
            raise BagCorrupt(f"{self.path.name}: cannot read messages: {err}") from err

    @staticmethod
    def _ordered(
        ids: dict[int, str], results: Iterator[tuple[np.ndarray, RawBatch]]
    ) -> Iterator[Piece]:
        """The fetched topics as pieces, each in arrival (record time) order."""
        for tid, (stamps, batch) in zip(ids, results, strict=True):
            if stamps.shape[0] == 0:
                continue
            # rows come in insertion order; arrival order is by timestamp
            order = np.argsort(stamps, kind="stable")
            if not np.all(order[1:] > order[:-1]):
                stamps = stamps[order]
                batch = RawBatch(batch.buf, batch.start[order], batch.end[order])
            yield Piece(ids[tid], batch, stamps)


def _on_own_connection(
    path: Path, fetch: Callable[[Any, int], tuple[np.ndarray, RawBatch]], tid: int
) -> tuple[np.ndarray, RawBatch]:
    """``fetch(db, tid)`` through a connection of this thread's own."""
    db = _connect(path)
    try:
        return fetch(db, tid)
    finally:
        db.close()


def _fetch(db: Any, tid: int, t0: int, decompress: bool) -> tuple[np.ndarray, RawBatch]:
    """Record times and raw messages of topic ``tid`` through connection ``db``."""
    if decompress:
        return _rows(db, tid, decompress=True)
    return _concat(db, tid, t0)


def _concat(db: Any, tid: int, t0: int) -> tuple[np.ndarray, RawBatch]:
    """All blobs of a topic concatenated inside SQLite (no Python object per message).

    The blobs are split by their lengths: when the concatenation is n times the longest
    (in bytes), every blob has that length (the usual case); otherwise the lengths are
    fetched too.
    """
    query = (
        "SELECT CAST(group_concat(data, '') AS BLOB), max(length(CAST(data AS BLOB))), "
        "group_concat(timestamp - ?) FROM messages WHERE topic_id = ?"
    )
    try:
        blob, longest, stamps = db.execute(query, (t0, tid)).fetchone()
    except TOO_BIG:  # result beyond SQLITE_MAX_LENGTH: row by row
        return _rows(db, tid, decompress=False)
    if blob is None:
        empty = np.zeros(0, np.int64)
        return empty, RawBatch(np.zeros(0, np.uint8), empty, empty)
    times = _ints(stamps) + np.int64(t0)
    n = times.shape[0]
    if n * longest == len(blob):
        end = np.arange(1, n + 1, dtype=np.int64) * longest
        return times, RawBatch(np.frombuffer(blob, dtype=np.uint8), end - longest, end)
    (lengths,) = db.execute(
        "SELECT group_concat(length(data)) FROM messages WHERE topic_id = ?", (tid,)
    ).fetchone()
    sizes = _ints(lengths)
    end = np.cumsum(sizes)
    if sizes.shape[0] != n or end[-1] != len(blob):  # TEXT counts characters: row by row
        return _rows(db, tid, decompress=False)
    return times, RawBatch(np.frombuffer(blob, dtype=np.uint8), end - sizes, end)


def _rows(db: Any, tid: int, decompress: bool) -> tuple[np.ndarray, RawBatch]:
    """Record times and blobs of a topic, row by row (data held as TEXT: its bytes)."""
    rows = db.execute(
        "SELECT timestamp, CAST(data AS BLOB) FROM messages WHERE topic_id = ?", (tid,)
    ).fetchall()
    if any(r[1] is None for r in rows):
        raise BagCorrupt("a message row holds no data")
    stamps = np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows))
    blobs = [_zstd(r[1]) if decompress else bytes(r[1]) for r in rows]
    return stamps, RawBatch.from_list(blobs)


def _ints(text: str) -> np.ndarray:
    """Comma-separated integers (as group_concat writes them) to int64, parsed in C."""
    try:  # numpy stops at the first non-integer (and warns; later versions raise)
        values = np.fromstring(text, dtype=np.int64, sep=",")
    except ValueError:
        values = np.zeros(0, np.int64)
    if values.shape[0] != text.count(",") + 1:
        raise BagCorrupt("message table holds non-integer timestamps or lengths")
    return values


def _zstd(data: bytes) -> bytes:
    try:
        return zstd.decompress(data)
    except Exception as err:  # zstd.ZstdError
        raise BagCorrupt(f"message does not decompress: {err}") from err


_MCAP_DECOMPRESS = {"": lambda b: b, "zstd": _zstd, "lz4": lz4_decompress}


def mcap_pieces(
    storage: Any, topics: Collection[str], message_compressed: bool
) -> Iterator[Piece] | None:
    """Raw messages of ``topics`` from rosbags' open McapReader, chunk by chunk.

    Returns None when the file has no chunk/message index to work from (the caller then
    collects the messages through rosbags' own iterator).
    """
    cids = {c.id: c.topic for c in storage.connections if c.topic in topics}
    chunks = [ch for ch in storage.chunks if any(ch.channel_count.get(c, 0) for c in cids)]
    if not storage.chunks or any(
        ch.channel_count.get(c, 0) and c not in ch.message_index_offsets
        for ch in chunks
        for c in cids
    ):
        return None
    return _mcap_iter(storage.bio, chunks, cids, message_compressed)


def _mcap_iter(
    bio: BinaryIO, chunks: list[Any], cids: dict[int, str], message_compressed: bool
) -> Iterator[Piece]:
    batcher = _Batcher([], {}, mapped=None if message_compressed else _map_file(bio))
    mapped: dict[str, list[tuple[np.ndarray, ...]]] = {}
    for ch in chunks:
        offsets: dict[int, np.ndarray] = {}
        for cid in cids:
            if not ch.channel_count.get(cid, 0):
                continue
            bio.seek(ch.message_index_offsets[cid])
            head = _read_exact(bio, 15, "message index record")
            op, _, chan, rlen = struct.unpack("<BQHI", head)
            if op != 0x07 or chan != cid:
                raise BagCorrupt("message index record expected")
            offsets[cid] = np.frombuffer(_read_exact(bio, rlen, "message index"), "<u8").reshape(
                -1, 2
            )
        bio.seek(ch.chunk_start_offset)
        head = _read_exact(bio, 9 + 28, "chunk record")
        op, _clen, _t0, _t1, usize, _crc = struct.unpack("<BQQQQI", head)
        if op != 0x06:
            raise BagCorrupt(f"no chunk record at offset {ch.chunk_start_offset}")
        (nlen,) = struct.unpack("<I", _read_exact(bio, 4, "chunk record"))
        compression = _read_exact(bio, nlen, "chunk record").decode()
        (csize,) = struct.unpack("<Q", _read_exact(bio, 8, "chunk record"))
        if compression not in _MCAP_DECOMPRESS:
            raise BagCorrupt(f"chunk compression {compression!r} is not supported")
        base: int | None = None
        if compression == "" and batcher.mapped is not None:
            base = bio.tell()
            if base + csize > batcher.mapped.shape[0] or csize != usize:
                raise BagCorrupt("chunk runs past the end of the file")
            chunk = batcher.mapped[base : base + csize]
        else:
            try:
                plain = _MCAP_DECOMPRESS[compression](_read_exact(bio, csize, "chunk data"))
            except BagCorrupt:
                raise
            except Exception as err:
                raise BagCorrupt(f"chunk does not decompress: {err}") from err
            if len(plain) != usize:
                raise BagCorrupt("chunk has the wrong decompressed size")
            chunk = np.frombuffer(plain, dtype=np.uint8)
        by_topic: dict[str, list[tuple[int, np.ndarray]]] = {}
        for cid, ent in offsets.items():
            by_topic.setdefault(cids[cid], []).append((cid, ent))
        for topic, group in by_topic.items():
            ent = np.concatenate([e for _, e in group])
            chan = np.concatenate([np.full(e.shape[0], c, dtype=np.uint16) for c, e in group])
            order = np.argsort(ent[:, 0], kind="stable")
            if not np.all(order[1:] > order[:-1]):  # already in log-time order: no copy
                ent, chan = ent[order], chan[order]
            off = ent[:, 1].astype(np.int64)
            stamp = ent[:, 0].astype(np.int64)
            if base is not None:  # checked below, all chunks at once, in file coordinates
                limit = np.full(off.shape[0], base + chunk.shape[0], dtype=np.int64)
                mapped.setdefault(topic, []).append((off + base, chan, limit, stamp))
                continue
            start, end = _mcap_locate(chunk, off, chan, np.full(off.shape[0], chunk.shape[0]))
            if message_compressed:
                batch = RawBatch(chunk, start, end)
                batch = RawBatch.from_list([_zstd(batch.message(i)) for i in range(batch.count)])
                yield Piece(topic, batch, stamp)
            else:
                batcher.add(chunk, topic, np.column_stack([start, end]), stamp)
        if batcher.size >= BATCH_BYTES:
            yield from batcher.flush()
    batcher.locate_mapped(mapped, _mcap_spans)
    yield from batcher.flush(final=True)


_MCAP_MESSAGE_HEAD = np.dtype({
    "names": ["op", "length", "channel"],
    "formats": ["u1", "<u8", "<u2"],
    "offsets": [0, 1, 9],
    "itemsize": 11,
})  # fmt: skip


def _mcap_spans(
    buf: np.ndarray, off: np.ndarray, chan: np.ndarray, limit: np.ndarray
) -> np.ndarray:
    """:func:`_mcap_locate` as (n, 2) spans."""
    start, end = _mcap_locate(buf, off, chan, limit)
    return np.column_stack([start, end])


def _mcap_locate(
    buf: np.ndarray, off: np.ndarray, chan: np.ndarray, limit: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) of the message data of the message records at ``off``, checked: opcode
    0x05, the channel the index names, a length that fits ``limit`` (its chunk's end)."""
    if np.any(off + 31 > limit):
        raise BagCorrupt("message index offset beyond the end of its chunk")
    rlen = np.empty(off.shape[0], dtype=np.int64)
    for a, b, head in record_runs(buf, off, _MCAP_MESSAGE_HEAD):
        rlen[a:b] = head["length"]
        if (head["op"] != 0x05).any() or (head["channel"] != chan[a:b]).any():
            raise BagCorrupt("message index points at a record that is not its message")
    if (rlen < 22).any():
        raise BagCorrupt("message index points at a record that is not its message")
    start = off + 31
    end = off + 9 + rlen
    if np.any(end > limit):
        raise BagCorrupt("message record runs past the end of its chunk")
    return start, end


def iterator_pieces(
    messages: Iterator[tuple[Connection, int, bytes]], message_compressed: bool = False
) -> Iterator[Piece]:
    """Pieces from rosbags' message iterator (when no index can be used), one per topic."""
    raw: dict[str, list[bytes]] = {}
    stamps: dict[str, list[int]] = {}
    for conn, stamp, data in messages:
        raw.setdefault(conn.topic, []).append(_zstd(data) if message_compressed else data)
        stamps.setdefault(conn.topic, []).append(stamp)
    for topic, blobs in raw.items():
        yield Piece(topic, RawBatch.from_list(blobs), np.asarray(stamps[topic], dtype=np.int64))


def is_ros1(path: Path) -> bool:
    """Whether ``path`` is a ROS1 bag (by its magic line)."""
    if not path.is_file():
        return False
    with path.open("rb") as f:
        return f.read(len(ROS1_MAGIC)) == ROS1_MAGIC
