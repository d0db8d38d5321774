"""Vectorised decoding of many serialised ROS messages of one type at once.

The message bytes of a topic lie in one uint8 buffer (``RawBatch``: buffer, start and
end offset per message). The type's field definitions (from a rosbags typestore) are
flattened into a token list — runs of fixed-size primitives merged into *blocks*,
variable-length strings and sequences in between — and the tokens are walked with one
cursor **array** (one position per message): each block is read for all messages with a
single fancy index into a sliding-window view of the buffer, so frame_id strings of
different lengths just give different offsets. This is the ROS1 layout (packed, little
endian) and CDR (XCDR1: 4-byte encapsulation header, little or big endian, every
primitive aligned to its size relative to the end of that header), the same rules rosbags'
generated deserialisers implement; the test-suite checks the equivalence.

Anything outside what this handles (wstrings, mixed endianness in one batch, ragged
primitive sequences that are asked for) raises :class:`LayoutUnsupported` and the caller
falls back to per-message deserialisation; data that does not fit its message (truncated,
a length beyond the end) raises :class:`CorruptMessages`.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from rosbags.typesys.base import Nodetype

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

SIZES = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8,
}  # fmt: skip
DTYPES = {
    "bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "i2",
    "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8", "uint64": "u8",
    "float32": "f4", "float64": "f8",
}  # fmt: skip


class LayoutUnsupported(Exception):
    """The batch cannot be decoded in bulk; deserialise message by message instead."""


class CorruptMessages(Exception):
    """Some message's bytes do not fit its declared layout."""


@dataclass(frozen=True)
class RawBatch:
    """Serialised messages of one type in one buffer.

    Attributes:
        buf: uint8 buffer.
        start: (n,) int64 offset of each message's first byte in ``buf``.
        end: (n,) int64 offset one past each message's last byte.
    """

    buf: np.ndarray
    start: np.ndarray
    end: np.ndarray

    @property
    def count(self) -> int:
        """Number of messages."""
        return int(self.start.shape[0])

    def message(self, i: int) -> bytes:
        """The bytes of message ``i``."""
        return self.buf[int(self.start[i]) : int(self.end[i])].tobytes()

    @classmethod
    def from_list(cls, messages: list[bytes]) -> RawBatch:
        """Pack a list of message byte strings."""
        sizes = np.fromiter(map(len, messages), dtype=np.int64, count=len(messages))
        end = np.cumsum(sizes)
        buf = np.frombuffer(b"".join(messages), dtype=np.uint8)
        return cls(buf, end - sizes, end)


@dataclass(frozen=True)
class Strings:
    """String field of every message: byte offset and length (without terminator).

    ``same``: when known, the bytes every one of the strings holds (all equal).
    """

    buf: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    same: bytes | None = field(default=None, compare=False)

    def equals(self, value: str) -> np.ndarray:
        """(n,) bool mask of the strings equal to ``value``."""
        target = np.frombuffer(value.encode(), dtype=np.uint8)
        mask: np.ndarray = self.length == target.shape[0]
        if target.shape[0] == 0 or not mask.any():
            return mask
        idx = np.flatnonzero(mask)
        win = _window(self.buf, target.shape[0])
        mask[idx] = np.all(win[self.offset[idx]] == target, axis=1)
        return mask

    def categorize(self) -> tuple[list[str], np.ndarray]:
        """(distinct values, (n,) int64 code of each string), decoding each value once."""
        cats: list[str] = []
        codes = np.zeros(self.length.shape[0], dtype=np.int64)
        if self.length.shape[0] == 0:
            return cats, codes
        if self.same is not None:
            return [_utf8(self.same)], codes
        first = int(self.length[0])
        lengths = [first] if (self.length == first).all() else np.unique(self.length).tolist()
        for n in lengths:
            idx = np.flatnonzero(self.length == n)
            if n == 0:
                codes[idx] = len(cats)
                cats.append("")
                continue
            rows = gather_rows(self.buf, self.offset[idx], n, copy=False)
            if (rows == rows[0]).all():  # the usual case: one frame id throughout
                codes[idx] = len(cats)
                cats.append(_utf8(rows[0].tobytes()))
                continue
            flat = np.ascontiguousarray(rows).view(f"V{n}").ravel()
            uniq, inverse = np.unique(flat, return_inverse=True)
            codes[idx] = len(cats) + inverse.ravel()
            cats.extend(_utf8(u.tobytes()) for u in uniq)
        return cats, codes

    def decode(self) -> list[str]:
        """All strings as Python str (UTF-8)."""
        cats, codes = self.categorize()
        return [cats[i] for i in codes.tolist()]

    def take(self, idx: np.ndarray) -> Strings:
        """The strings of the messages ``idx``."""
        return Strings(self.buf, self.offset[idx], self.length[idx], self.same)


def _utf8(raw: bytes) -> str:
    try:
        return raw.decode()
    except UnicodeDecodeError as err:
        msg = f"string is not UTF-8: {err}"
        raise CorruptMessages(msg) from err


def gather_rows(buf: np.ndarray, pos: np.ndarray, width: int, copy: bool = True) -> np.ndarray:
    """(n, width) contiguous copy of ``buf[pos[i] : pos[i] + width]`` for every i.

    With ``copy=False`` a single constant-stride run comes back as a read-only strided
    view (for reading a column or two once).

    Messages of one size, one after the other (or interleaved with another topic's
    equal-sized ones), sit at a constant stride: each such run is copied from a strided
    view in one streaming pass; irregular positions take one fancy index into a
    sliding-window view.
    """
    n = pos.shape[0]
    if n == 0 or width == 0:
        return np.zeros((n, width), dtype=np.uint8)
    runs = _stride_runs(pos)
    if runs is None:
        gathered: np.ndarray = _window(buf, width)[pos]
        return gathered
    if not copy and len(runs) == 1:
        return as_strided(buf[int(pos[0]) :], shape=(n, width), strides=(runs[0][2], 1),
                          writeable=False)  # fmt: skip
    out = np.empty((n, width), dtype=np.uint8)
    for a, b, stride in runs:
        view = as_strided(buf[int(pos[a]) :], shape=(b - a, width), strides=(stride, 1),
                          writeable=False)  # fmt: skip
        out[a:b] = view
    return out


def record_runs(
    buf: np.ndarray, pos: np.ndarray, dtype: np.dtype
) -> list[tuple[int, int, np.ndarray]]:
    """Structured records of ``dtype`` at ``buf[pos[i]:]``, as (start, stop, records) runs.

    Records at a constant stride come back as read-only strided views into ``buf`` (no
    copy: a field test then reads only the cache lines that field lies in); irregular
    positions as one gathered copy. The caller checks that every record fits ``buf``.
    """
    n = pos.shape[0]
    width = dtype.itemsize
    runs = _stride_runs(pos) if n else None
    if runs is None or buf.strides != (1,) or int(pos[-1]) + width > buf.shape[0]:
        return [(0, n, gather_rows(buf, pos, width).reshape(-1).view(dtype))]
    out = []
    for a, b, stride in runs:
        head = buf[int(pos[a]) :]
        view = np.ndarray((b - a,), dtype=dtype, buffer=head, strides=(stride,))
        view.flags.writeable = False
        out.append((a, b, view))
    return out


def _stride_runs(pos: np.ndarray) -> list[tuple[int, int, int]] | None:
    """Split increasing positions into runs of constant positive stride: (start, stop, stride).

    None when the runs are short (fewer than 128 rows on average: a fancy index is then
    as fast) or the positions do not increase.
    """
    n = pos.shape[0]
    max_runs = max(8, n // 128)
    if n == 1:
        return [(0, 1, 1)]
    d = np.diff(pos)
    if d.min() <= 0:
        return None
    change = np.flatnonzero(d[1:] != d[:-1]) + 1  # d[c] != d[c - 1]
    if change.shape[0] > 2 * max_runs:
        return None
    runs: list[tuple[int, int, int]] = []
    a = 0
    cuts = change.tolist()
    k = 0
    while a < n:
        if a == n - 1:
            runs.append((a, n, 1))
            break
        while k < len(cuts) and cuts[k] <= a:
            k += 1
        b = cuts[k] if k < len(cuts) else n - 1  # rows a..b share stride d[a]
        runs.append((a, b + 1, int(d[a])))
        a = b + 1
        if len(runs) > max_runs:
            return None
    return runs


def _window(buf: np.ndarray, width: int) -> np.ndarray:
    if buf.shape[0] < width:
        return np.zeros((0, width), dtype=np.uint8)
    return sliding_window_view(buf, width)


# ----------------------------------------------------------------------------- tokens


@dataclass(frozen=True)
class _Prim:
    path: str
    dtype: str  # numpy kind+size without byte order, e.g. "f8"
    size: int  # element size, bytes
    count: int  # 1 for a scalar, n for a fixed array
    rel: int  # offset inside the block


@dataclass(frozen=True)
class _Block:
    prims: tuple[_Prim, ...]
    size: int
    align: int


@dataclass(frozen=True)
class _String:
    path: str


@dataclass(frozen=True)
class _PrimSeq:
    path: str
    dtype: str
    size: int


@dataclass(frozen=True)
class _StructSeq:
    path: str
    tokens: tuple[Any, ...]
    align: int


def _flatten_fields(
    typestore: Typestore, typename: str, prefix: str, cdr: bool, out: list[Any]
) -> None:
    fields = typestore.fielddefs[typename][1]
    if not fields:
        # an empty ROS2 struct serialises one uint8 (structure_needs_at_least_one_member)
        if cdr:
            out.append(_Prim(f"{prefix}_", "u1", 1, 1, 0))
        return
    # the descriptors are matched whole (desc[0] is the node type): so they narrow
    for name, desc in fields:
        path = f"{prefix}{name}"
        if desc[0] == Nodetype.BASE:
            _flatten_base(desc[1][0], path, 1, out)
        elif desc[0] == Nodetype.NAME:
            _flatten_fields(typestore, desc[1], f"{path}.", cdr, out)
        elif desc[0] == Nodetype.ARRAY:
            sub, length = desc[1]
            if sub[0] == Nodetype.BASE and sub[1][0] in SIZES:
                _flatten_base(sub[1][0], path, length, out)
            else:
                for i in range(length):
                    if sub[0] == Nodetype.BASE:
                        _flatten_base(sub[1][0], f"{path}[{i}]", 1, out)
                    else:
                        _flatten_fields(typestore, sub[1], f"{path}[{i}].", cdr, out)
        else:
            sub, _bound = desc[1]
            if sub[0] == Nodetype.BASE and sub[1][0] in SIZES:
                out.append(_PrimSeq(path, DTYPES[sub[1][0]], SIZES[sub[1][0]]))
            elif sub[0] == Nodetype.BASE:
                if sub[1][0] != "string":
                    raise LayoutUnsupported(f"sequence of {sub[1][0]}")
                out.append(_StructSeq(path, (_String(f"{path}[]"),), 4))
            else:
                inner: list[Any] = []
                _flatten_fields(typestore, sub[1], f"{path}[].", cdr, inner)
                tokens = _merge_blocks(inner, cdr)
                out.append(_StructSeq(path, tokens, _first_align(tokens)))


def _flatten_base(typ: str, path: str, count: int, out: list[Any]) -> None:
    if typ == "string":
        for i in range(count):
            out.append(_String(path if count == 1 else f"{path}[{i}]"))
    elif typ in SIZES:
        out.append(_Prim(path, DTYPES[typ], SIZES[typ], count, 0))
    else:
        raise LayoutUnsupported(f"field type {typ}")


def _first_align(tokens: tuple[Any, ...]) -> int:
    first = tokens[0] if tokens else None
    if isinstance(first, _Block):
        return first.align
    return 4 if first is not None else 1


def _merge_blocks(tokens: list[Any], cdr: bool) -> tuple[Any, ...]:
    """Merge runs of primitives into blocks whose internal padding is static.

    A block starts aligned to its first element's size a0 (CDR; 1 for ROS1); a later
    element of size s <= a0 sits at a statically known padded offset, a larger one starts
    a new block.
    """
    out: list[Any] = []
    run: list[_Prim] = []
    align = 1
    rel = 0

    def close() -> None:
        nonlocal run, rel
        if run:
            out.append(_Block(tuple(run), rel, align))
        run, rel = [], 0

    for tok in tokens:
        if not isinstance(tok, _Prim):
            close()
            out.append(tok)
            continue
        a = tok.size if cdr else 1
        if run and a > align:
            close()
        if not run:
            align = a
        rel = -(-rel // a) * a
        run.append(_Prim(tok.path, tok.dtype, tok.size, tok.count, rel))
        rel += tok.size * tok.count
    close()
    return tuple(out)


def type_tokens(typestore: Typestore, typename: str, cdr: bool) -> tuple[Any, ...]:
    """The flattened token list of ``typename`` (ROS1 layout, or CDR when ``cdr``)."""
    flat: list[Any] = []
    _flatten_fields(typestore, typename, "", cdr, flat)
    return _merge_blocks(flat, cdr)


def field_paths(typestore: Typestore, typename: str) -> dict[str, str]:
    """Every leaf field path of ``typename`` with its ROS type name (``float64``, ``string``)."""
    out: dict[str, str] = {}

    def walk(name: str, prefix: str) -> None:
        for fname, desc in typestore.fielddefs[name][1]:
            path = f"{prefix}{fname}"
            if desc[0] == Nodetype.BASE:
                out[path] = desc[1][0]
            elif desc[0] == Nodetype.NAME:
                walk(desc[1], f"{path}.")
            else:
                sub, n = desc[1]
                suffix = "[]" if desc[0] == Nodetype.SEQUENCE else f"[{n}]"
                if sub[0] == Nodetype.BASE:
                    out[path + suffix] = sub[1][0]
                else:
                    walk(sub[1], f"{path}[].")

    walk(typename, "")
    return out


# ----------------------------------------------------------------------------- walking


class _Cursor:
    """Per-message read positions over one buffer."""

    def __init__(self, buf: np.ndarray, pos: np.ndarray, end: np.ndarray, origin: np.ndarray,
                 cdr: bool, order: str) -> None:  # fmt: skip
        self.buf = buf
        self.pos = pos
        self.end = end
        self.origin = origin
        self.cdr = cdr
        self.order = order

    def align(self, a: int) -> None:
        if self.cdr and a > 1:
            rel = self.pos - self.origin
            if (rel & (a - 1)).any():  # sizes are powers of two: round up with a mask
                self.pos = self.origin + ((rel + (a - 1)) & -a)

    def need(self, nbytes: np.ndarray | int, what: str) -> None:
        if np.any(self.pos + nbytes > self.end):
            bad = int(np.argmax(self.pos + nbytes > self.end))
            msg = f"message {bad} ends inside field {what!r}"
            raise CorruptMessages(msg)

    def gather(self, width: int, skip: int = 0) -> np.ndarray:
        """(n, width) bytes at ``skip`` bytes past the cursor, a contiguous copy."""
        return gather_rows(self.buf, self.pos + skip if skip else self.pos, width)

    def read_u32(self, what: str) -> np.ndarray:
        self.align(4)
        self.need(4, what)
        raw = gather_rows(self.buf, self.pos, 4, copy=False).copy()
        return raw.view(f"{self.order}u4").ravel().astype(np.int64)

    def subset(self, idx: np.ndarray) -> _Cursor:
        return _Cursor(self.buf, self.pos[idx], self.end[idx], self.origin[idx], self.cdr,
                       self.order)  # fmt: skip


def _read_block(cur: _Cursor, block: _Block, wanted: _Wanted, out: dict[str, Any]) -> None:
    cur.align(block.align)
    cur.need(block.size, block.prims[0].path)
    hits, lo, width = _block_hits(block, wanted)
    if hits:
        _block_values(cur.gather(width, lo), hits, lo, cur.order, out)
    cur.pos = cur.pos + block.size


def _block_hits(block: _Block, wanted: _Wanted) -> tuple[list[_Prim], int, int]:
    """The wanted primitives of a block and the byte span (offset, width) they lie in."""
    hits = [p for p in block.prims if wanted.wants(p.path)]
    if not hits:
        return hits, 0, 0
    lo = min(p.rel for p in hits)
    return hits, lo, max(p.rel + p.size * p.count for p in hits) - lo


def _block_values(
    raw: np.ndarray, hits: list[_Prim], lo: int, order: str, out: dict[str, Any]
) -> None:
    """The primitives ``hits`` from (n, width) contiguous bytes starting at block offset ``lo``."""
    width = raw.shape[1]
    views: dict[str, np.ndarray] = {}
    for p in hits:
        r = p.rel - lo
        if width % p.size == 0 and r % p.size == 0:
            if p.dtype not in views:
                views[p.dtype] = raw.view(f"{order}{p.dtype}")
            vals = views[p.dtype][:, r // p.size : r // p.size + p.count]
        else:
            cols = np.ascontiguousarray(raw[:, r : r + p.size * p.count])
            vals = cols.view(f"{order}{p.dtype}")
        if vals.dtype != np.dtype(p.dtype):  # non-native byte order
            vals = vals.astype(p.dtype)
        out[p.path] = vals[:, 0] if p.count == 1 else vals


def _read_string(cur: _Cursor, tok: _String, wanted: _Wanted, out: dict[str, Any]) -> None:
    length = cur.read_u32(tok.path)
    if cur.cdr:
        if np.any(length < 1):
            msg = f"string {tok.path!r} without terminator"
            raise CorruptMessages(msg)
        body = length - 1
    else:
        body = length
    cur.need(4 + length, tok.path)
    if wanted.wants(tok.path):
        out[tok.path] = Strings(cur.buf, cur.pos + 4, body)
    cur.pos = cur.pos + 4 + length


def _read_primseq(cur: _Cursor, tok: _PrimSeq, wanted: _Wanted, out: dict[str, Any]) -> None:
    count = cur.read_u32(tok.path)
    cur.pos = cur.pos + 4
    nonempty = count > 0
    if cur.cdr and tok.size > 1 and nonempty.any():
        rel = cur.pos - cur.origin
        aligned = cur.origin + ((rel + (tok.size - 1)) & -tok.size)
        cur.pos = np.where(nonempty, aligned, cur.pos)
    nbytes = count * tok.size
    cur.need(nbytes, tok.path)
    if wanted.wants(tok.path):
        k = int(count[0]) if count.shape[0] else 0
        if np.any(count != k):
            raise LayoutUnsupported(f"sequence {tok.path!r} length varies")
        raw = np.ascontiguousarray(cur.gather(k * tok.size)) if k else None
        if raw is None:
            out[tok.path] = np.zeros((count.shape[0], 0), dtype=tok.dtype)
        else:
            out[tok.path] = raw.view(f"{cur.order}{tok.dtype}").astype(tok.dtype).reshape(-1, k)
    cur.pos = cur.pos + nbytes


def _read_structseq(cur: _Cursor, tok: _StructSeq, wanted: _Wanted, out: dict[str, Any]) -> None:
    count = cur.read_u32(tok.path)
    cur.pos = cur.pos + 4
    # each element needs at least one byte: a count beyond the message is corrupt
    cur.need(count, tok.path)
    want_inner = wanted.wants_under(f"{tok.path}[]")
    pieces: list[tuple[np.ndarray, np.ndarray, dict[str, Any]]] = []
    kmax = int(count.max()) if count.shape[0] else 0
    for k in range(max(kmax, 1 if want_inner else 0)):  # one empty pass gives empty fields
        idx = np.flatnonzero(count > k)
        sub = cur.subset(idx)
        sub.align(tok.align)
        got: dict[str, Any] = {}
        _walk(sub, tok.tokens, wanted, got, stop_early=False)
        cur.pos[idx] = sub.pos
        if want_inner:
            pieces.append((idx, np.full(idx.shape[0], k), got))
    if want_inner:
        out[f"{tok.path}[]#msg"], out[f"{tok.path}[]#index"], merged = _merge_pieces(pieces)
        out.update(merged)


def _merge_pieces(
    pieces: list[tuple[np.ndarray, np.ndarray, dict[str, Any]]],
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Concatenate per-element-index pieces into message-major order."""
    if not pieces:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), {}
    msg = np.concatenate([p[0] for p in pieces])
    index = np.concatenate([p[1] for p in pieces])
    order = np.lexsort((index, msg))
    merged: dict[str, Any] = {}
    for key in pieces[0][2]:
        vals = [p[2][key] for p in pieces]
        if isinstance(vals[0], Strings):
            merged[key] = Strings(
                vals[0].buf,
                np.concatenate([v.offset for v in vals])[order],
                np.concatenate([v.length for v in vals])[order],
            )
        else:
            merged[key] = np.concatenate(vals)[order]
    return msg[order], index[order], merged


class _Wanted:
    def __init__(self, paths: Collection[str] | None) -> None:
        self.paths = None if paths is None else frozenset(paths)
        self.prefixes = (
            None
            if self.paths is None
            else frozenset(p[: i + 1] for p in self.paths for i in range(len(p)))
        )

    def wants(self, path: str) -> bool:
        return self.paths is None or path in self.paths

    def wants_under(self, prefix: str) -> bool:
        return self.prefixes is None or prefix in self.prefixes


@lru_cache(maxsize=64)
def _wanted(paths: frozenset[str] | None) -> _Wanted:
    return _Wanted(paths)


def _token_paths(tok: Any) -> list[str]:
    if isinstance(tok, _Block):
        return [p.path for p in tok.prims]
    if isinstance(tok, _StructSeq):
        return [tok.path + "[]"]
    return [tok.path]


def _last_needed(tokens: tuple[Any, ...], wanted: _Wanted) -> int:
    """Index of the last token holding a wanted field (-1: none); all when all are wanted."""
    if wanted.paths is None:
        return len(tokens) - 1
    need = [
        i
        for i, tok in enumerate(tokens)
        if any(wanted.wants(p) or wanted.wants_under(p) for p in _token_paths(tok))
    ]
    return max(need) if need else -1


def _walk(
    cur: _Cursor, tokens: tuple[Any, ...], wanted: _Wanted, out: dict[str, Any], stop_early: bool
) -> None:
    last = _last_needed(tokens, wanted) if stop_early else len(tokens) - 1
    for tok in tokens[: last + 1]:
        if isinstance(tok, _Block):
            _read_block(cur, tok, wanted, out)
        elif isinstance(tok, _String):
            _read_string(cur, tok, wanted, out)
        elif isinstance(tok, _PrimSeq):
            _read_primseq(cur, tok, wanted, out)
        else:
            _read_structseq(cur, tok, wanted, out)


def _compact(batch: RawBatch) -> RawBatch:
    """Equal-sized messages scattered through a large buffer (a memory-mapped bag, chunks
    holding other topics too) copied next to each other in one pass, so that the field
    reads that follow stream through n x size bytes, not the whole buffer."""
    n = batch.count
    if n < 1024:
        return batch
    size = batch.end - batch.start
    width = int(size[0])
    if width == 0 or width * n * 3 > 2 * batch.buf.shape[0] or not (size == width).all():
        return batch
    packed = gather_rows(batch.buf, batch.start, width).reshape(-1)
    start = np.arange(n, dtype=np.int64) * width
    return RawBatch(packed, start, start + width)


def _uniform(
    batch: RawBatch,
    tokens: tuple[Any, ...],
    wanted: _Wanted,
    cdr: bool,
    order: str,
    views: bool = False,
) -> dict[str, Any] | None:
    """:func:`decode_batch` for the usual batch: messages of one size at a few constant
    strides, every string and sequence as long as in the first message. Then every field
    sits at the same offset in every message: the layout is worked out on the first
    message, the length words of all messages are checked against it, and each wanted
    field is copied once, straight from the messages, through strided structured views
    (with ``views``, when the messages lie at one stride, not copied: the strided views
    themselves are returned).

    None when the batch is not like that (the general walk then decodes it, and reports
    any damage).
    """
    n = batch.count
    if n < 64 or any(isinstance(t, _StructSeq) for t in tokens) or batch.buf.strides != (1,):
        return None
    size = batch.end - batch.start
    width = int(size[0])
    if not (size == width).all() or int(batch.end.max()) > batch.buf.shape[0]:
        return None
    first = batch.buf[int(batch.start[0]) : int(batch.start[0]) + width]
    origin = 4 if cdr else 0
    pos = origin
    u32 = np.dtype(f"{order}u4")
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    prims: list[tuple[str, str, int]] = []  # field name, dtype, count
    checks: list[tuple[str, int]] = []  # field name, value it has in every message
    strings: list[tuple[str, int, int]] = []  # path, offset of the text, its length
    blocks: list[tuple[str, list[_Prim], int, int]] = []  # field name, wanted, offset, width
    texts: dict[str, tuple[list[tuple[str, int]], bytes]] = {}  # path -> words, first's bytes

    def align(a: int) -> None:
        nonlocal pos
        if cdr and a > 1:
            pos = origin + ((pos - origin + a - 1) & -a)

    def word() -> int | None:
        align(4)
        if pos + 4 > width:
            return None
        value = int(first[pos : pos + 4].view(u32)[0])
        names.append(f"#{len(names)}")
        formats.append(u32)
        offsets.append(pos)
        checks.append((names[-1], value))
        return value

    for tok in tokens[: _last_needed(tokens, wanted) + 1]:
        if isinstance(tok, _Block):
            align(tok.align)
            if pos + tok.size > width:
                return None
            hits, lo, span = _block_hits(tok, wanted)
            if hits:  # the span of the wanted fields copied as bytes, viewed as _read_block does
                names.append(f"#{len(names)}")
                formats.append(np.dtype(f"V{span}"))  # copied as void items: memcpy each
                offsets.append(pos + lo)
                blocks.append((names[-1], hits, lo, span))
            pos += tok.size
        elif isinstance(tok, _String):
            length = word()
            if length is None or (cdr and length < 1) or pos + 4 + length > width:
                return None
            if wanted.wants(tok.path):
                body = length - 1 if cdr else length
                strings.append((tok.path, pos + 4, body))
                if body:  # its bytes compared with the first message's, as words
                    words = []
                    at = pos + 4
                    for k in (8, 4, 2, 1) if body <= 64 else ():
                        while at + k <= pos + 4 + body:
                            names.append(f"#{len(names)}")
                            formats.append(np.dtype(f"<u{k}"))
                            offsets.append(at)
                            words.append((names[-1], int(first[at : at + k].view(f"<u{k}")[0])))
                            at += k
                    if words:
                        texts[tok.path] = (words, first[pos + 4 : pos + 4 + body].tobytes())
            pos += 4 + length
        else:  # _PrimSeq
            count = word()
            if count is None:
                return None
            pos += 4
            if cdr and tok.size > 1 and count > 0:
                align(tok.size)
            if pos + count * tok.size > width:
                return None
            if wanted.wants(tok.path):
                if count == 0:
                    prims.append((tok.path, tok.dtype, 0))
                else:
                    names.append(tok.path)
                    formats.append((np.dtype(f"{order}{tok.dtype}"), (count,)))
                    offsets.append(pos)
                    prims.append((tok.path, tok.dtype, count))
            pos += count * tok.size
    layout = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": width})
    runs = record_runs(batch.buf, batch.start, layout)
    for _, _, rec in runs:
        for name, value in checks:
            if (rec[name] != value).any():
                return None
    same = {path: raw for path, (words, raw) in texts.items()
            if all((rec[name] == v).all() for _, _, rec in runs for name, v in words)}  # fmt: skip
    out: dict[str, Any] = {}
    if views and len(runs) == 1:
        _strided_values(runs[0][2], layout, blocks, prims, order, out)
    else:
        cols: dict[str, np.ndarray] = {}
        for name, _, _, span in blocks:
            cols[name] = np.empty(n, dtype=f"V{span}")
        for path, dtype, count in prims:
            cols[path] = np.empty((n, abs(count)), dtype=dtype)
        for a, b, rec in runs:
            for name, col in cols.items():
                if col.ndim == 1 or col.shape[1]:
                    col[a:b] = rec[name]
        for name, hits, lo, _ in blocks:
            _block_values(cols[name].view(np.uint8).reshape(n, -1), hits, lo, order, out)
        for path, _, _ in prims:
            out[path] = cols[path]
    for path, at, length in strings:
        out[path] = Strings(
            batch.buf, batch.start + at, np.full(n, length, dtype=np.int64),
            b"" if length == 0 else same.get(path),
        )  # fmt: skip
    return {k: out[k] for k in _in_token_order(tokens, out)}


def _strided_values(
    rec: np.ndarray,
    layout: np.dtype,
    blocks: list[tuple[str, list[_Prim], int, int]],
    prims: list[tuple[str, str, int]],
    order: str,
    out: dict[str, Any],
) -> None:
    """The wanted primitives as read-only strided views of the records ``rec`` (one run of
    messages at one stride, in the batch's buffer): no copy, but for a foreign byte order."""
    offsets = layout.fields
    if offsets is None:
        raise TypeError(f"a message layout is a structured dtype, not {layout}")
    fields: dict[str, tuple[np.dtype, int]] = {}
    for name, hits, lo, _ in blocks:
        at = offsets[name][1] - lo  # where the block starts in the message
        for p in hits:
            shape = () if p.count == 1 else (p.count,)
            fields[p.path] = (np.dtype((f"{order}{p.dtype}", shape)), at + p.rel)
    for path, dtype, count in prims:
        if count:
            fields[path] = (np.dtype((f"{order}{dtype}", (count,))), offsets[path][1])
    typed = np.dtype({
        "names": list(fields), "formats": [f for f, _ in fields.values()],
        "offsets": [o for _, o in fields.values()], "itemsize": layout.itemsize,
    })  # fmt: skip
    view = rec.view(typed)  # same item size: a view of the same records, other fields
    for path in fields:
        vals = view[path]
        if not vals.dtype.isnative:  # a foreign byte order: converted, so a copy
            vals = vals.astype(vals.dtype.newbyteorder("="))
        out[path] = vals
    for path, dtype, count in prims:
        if count == 0:
            out[path] = np.empty((rec.shape[0], 0), dtype=dtype)


def _in_token_order(tokens: tuple[Any, ...], out: dict[str, Any]) -> list[str]:
    order = [p for tok in tokens for p in _token_paths(tok) if p in out]
    return order


_CDR_HEAD = np.dtype({"names": ["zero", "kind"], "formats": ["u1", "u1"], "offsets": [0, 1],
                      "itemsize": 2})  # fmt: skip
"""The first two bytes of a CDR encapsulation header (0, then 0 big / 1 little endian)."""


def decode_batch(
    batch: RawBatch,
    typestore: Typestore,
    typename: str,
    cdr: bool,
    wanted: Collection[str] | None = None,
    views: bool = False,
) -> dict[str, Any]:
    """Decode the fields ``wanted`` (leaf paths, default all) of every message in ``batch``.

    Returns path -> (n,) array (fixed arrays (n, k)), :class:`Strings` for strings; inside
    a sequence of messages ``seq[].field`` holds one entry per element, in message-major
    order, with ``seq[]#msg`` (message index) and ``seq[]#index`` (element index).
    ``views``: arrays may be read-only views into ``batch.buf`` (no copy; valid while the
    buffer is: for a caller that copies what it keeps).

    Raises:
        LayoutUnsupported: the batch needs per-message deserialisation.
        CorruptMessages: a message is shorter than its layout.
    """
    tokens = type_tokens(typestore, typename, cdr)
    start = batch.start.astype(np.int64, copy=False)
    end = batch.end.astype(np.int64, copy=False)
    if cdr:
        if np.any(end - start < 4):
            raise CorruptMessages("message shorter than its CDR header")
        # the encapsulation header read in place, run by run of equal stride
        seen = set()
        for _, _, head in record_runs(batch.buf, start, _CDR_HEAD):
            if np.any(head["zero"] != 0) or np.any(head["kind"] > 1):
                raise CorruptMessages("invalid or unsupported CDR encapsulation")
            little = head["kind"] == 1
            if little.shape[0]:
                seen.update({bool(little.all()), bool(little.any())})
        if len(seen) > 1:
            raise LayoutUnsupported("mixed endianness")
        order = "<" if (not seen or True in seen) else ">"
    else:
        order = "<"
    want = _wanted(None if wanted is None else frozenset(wanted))
    fast = _uniform(batch, tokens, want, cdr, order, views)
    if fast is not None:
        return fast
    batch = _compact(batch)
    start = batch.start.astype(np.int64, copy=False)
    end = batch.end.astype(np.int64, copy=False)
    origin = start + 4 if cdr else start
    cur = _Cursor(batch.buf, origin.copy(), end, origin, cdr, order)
    out: dict[str, Any] = {}
    _walk(cur, tokens, want, out, True)
    return out


# ----------------------------------------------------------------------------- categorical text


@dataclass(frozen=True)
class Text:
    """A string field of many messages as categories + codes."""

    categories: tuple[str, ...]
    codes: np.ndarray

    @classmethod
    def from_strings(cls, s: Strings) -> Text:
        cats, codes = s.categorize()
        return cls(tuple(cats), codes)

    @classmethod
    def from_list(cls, values: list[str]) -> Text:
        cats = tuple(dict.fromkeys(values))
        lookup = {c: i for i, c in enumerate(cats)}
        return cls(cats, np.fromiter((lookup[v] for v in values), np.int64, len(values)))

    def equals(self, value: str) -> np.ndarray:
        if value not in self.categories:
            return np.zeros(self.codes.shape[0], dtype=bool)
        mask: np.ndarray = self.codes == self.categories.index(value)
        return mask

    def used(self) -> set[str]:
        """The categories that occur."""
        if len(self.categories) == 1:
            return set(self.categories) if self.codes.shape[0] else set()
        hits = np.bincount(self.codes, minlength=len(self.categories))
        return {self.categories[i] for i in np.flatnonzero(hits).tolist()}

    def values(self) -> list[str]:
        return [self.categories[i] for i in self.codes.tolist()]

    def take(self, idx: np.ndarray) -> Text:
        return Text(self.categories, self.codes[idx])

    @staticmethod
    def concat(parts: list[Text]) -> Text:
        cats = tuple(dict.fromkeys(c for p in parts for c in p.categories))
        lookup = {c: i for i, c in enumerate(cats)}
        codes = [np.array([lookup[c] for c in p.categories], np.int64)[p.codes] for p in parts]
        return Text(cats, np.concatenate(codes) if codes else np.zeros(0, np.int64))
