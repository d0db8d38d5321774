"""Open a ROS bag of any kind: its topics, a typestore, and its raw messages in bulk.

ROS1 v2.0 bags are read by :mod:`.bag_bulk` from their own index; ROS2 sqlite3 storage
(a bag folder or a bare .db3) through :class:`.bag_bulk.Sqlite3Storage`; ROS2 mcap (a bag
folder or a bare .mcap) through rosbags' reader for the summary and :mod:`.bag_bulk` for
the chunks. Message types come from the bag's own definitions (ROS1 connection records,
sqlite3 message_definitions, mcap schemas), completed from the distribution's default
store for types the bag does not define.
"""

from __future__ import annotations

import contextlib
import shutil
import struct
import sys
from collections.abc import Collection, Generator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path, PurePath
from tempfile import TemporaryDirectory
from typing import Any

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore as _get_typestore
from rosbags.typesys.base import Nodetype
from rosbags.typesys.msg import normalize_msgtype
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from pipeline.core.errors import IngestError

from . import bag_bulk
from .bag_bulk import BagCorrupt, Piece

if sys.version_info >= (3, 14):  # pragma: no cover
    from compression import zstd
else:
    from backports import zstd


# ----------------------------------------------------------------------------- opening


@dataclass
class BagTopic:
    name: str
    msgtype: str


class Bag:
    """An open bag: topics, typestore and a way to fetch raw messages."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.stack = contextlib.ExitStack()
        self.topics: dict[str, BagTopic] = {}
        if not path.exists():
            raise IngestError(path, "no such file or directory; check the path")
        if path.is_file() and path.stat().st_size == 0:
            raise IngestError(path, "the file is empty; re-record or re-copy the bag")
        try:
            if bag_bulk.is_ros1(path):
                self._open_ros1()
            elif path.is_file() and path.suffix == ".bag":
                raise IngestError(path, "not a ROS1 v2.0 bag (bad magic line); is it a bag?")
            else:
                self._open_ros2()
        except IngestError:
            self.stack.close()
            raise
        except BagCorrupt as err:
            self.stack.close()
            raise IngestError(path, f"corrupt or truncated bag: {err}") from err
        except (OSError, ValueError, KeyError, struct.error, TypesysError) as err:
            self.stack.close()
            raise IngestError(path, f"cannot read bag: {err}") from err

    def close(self) -> None:
        self.stack.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- ROS1
    def _open_ros1(self) -> None:
        self.kind = "ros1"
        self.storage = "ros1"
        self.cdr = False
        self.file = self.stack.enter_context(self.path.open("rb"))
        self.index = bag_bulk.read_ros1_index(self.file)
        defs: set[tuple[str, str, str]] = set()
        for conn in self.index.connections:
            msgtype = normalize_msgtype(conn.msgtype)
            self.topics.setdefault(conn.topic, BagTopic(conn.topic, msgtype))
            if conn.msgdef:
                defs.add(("ros2msg", conn.msgdef, msgtype))
        self.typestore = self._store(Stores.ROS1_NOETIC, defs)

    # -- ROS2
    def _open_ros2(self) -> None:
        self.kind = "ros2"
        self.cdr = True
        self.message_compressed = False
        db_files = self._sqlite_files()
        if db_files is not None:
            self._open_sqlite(db_files)
            return
        try:
            self.reader = Reader2(self.path)
            self.reader.open()
        except Exception as err:
            raise BagCorrupt(str(err)) from err
        self.stack.callback(self.reader.close)
        storage = self.reader.storage
        if isinstance(storage, DirectoryReader):
            self.message_compressed = storage.metadata.compression_mode == "message"
            self.storages = list(storage.storages)
        else:
            self.storages = [storage]
        self.storage = "mcap"
        defs: set[tuple[str, str, str]] = set()
        fmt = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
        for conn in self.reader.connections:
            self.topics.setdefault(conn.topic, BagTopic(conn.topic, conn.msgtype))
            if conn.msgdef.data and conn.msgdef.format in fmt:
                defs.add((fmt[conn.msgdef.format], conn.msgdef.data, conn.msgtype))
        self.typestore = self._store(Stores.LATEST, defs)

    def _sqlite_files(self) -> list[Path] | None:
        """The .db3 files of a sqlite3 bag (decompressed when needed), None for other storage."""
        if self.path.is_file():
            return [self.path] if self.path.suffix == ".db3" else None
        if any(self.path.glob("*.mcap")) or any(self.path.glob("*.mcap.zstd")):
            return None  # mcap folder: rosbags reads its metadata
        meta_path = self.path / "metadata.yaml"
        if not meta_path.is_file():
            raise BagCorrupt("a ROS2 bag folder needs its metadata.yaml, which is missing")
        try:
            meta = YAML(typ="safe").load(meta_path.read_text())["rosbag2_bagfile_information"]
            storage_id = meta["storage_identifier"]
            files = [self.path / PurePath(x).name for x in meta["relative_file_paths"]]
        except (YAMLError, KeyError, TypeError) as err:
            raise BagCorrupt(f"metadata.yaml is malformed: {err}") from err
        if storage_id != "sqlite3":
            return None
        if missing := [f.name for f in files if not f.is_file()]:
            raise BagCorrupt(f"files named in metadata.yaml are missing: {', '.join(missing)}")
        mode = (meta.get("compression_mode") or "").lower()
        fmt = meta.get("compression_format") or ""
        if mode in ("file", "message") and fmt != "zstd":
            raise BagCorrupt(f"compression format {fmt!r} is not supported (only zstd)")
        self.message_compressed = mode == "message"
        if mode != "file":
            return files
        tmp = Path(self.stack.enter_context(TemporaryDirectory(prefix="reconflab-bag-")))
        plain = []
        for f in files:
            out = tmp / f.stem  # x.db3.zstd -> x.db3
            try:
                with f.open("rb") as src, zstd.open(src, "rb") as inp, out.open("wb") as dst:
                    shutil.copyfileobj(inp, dst)
            except Exception as err:
                raise BagCorrupt(f"{f.name} does not decompress: {err}") from err
            plain.append(out)
        return plain

    def _open_sqlite(self, files: list[Path]) -> None:
        self.storage = "sqlite3"
        self.sqlite_storages: list[bag_bulk.Sqlite3Storage] = []
        for f in files:
            st = bag_bulk.Sqlite3Storage(f)
            self.stack.callback(st.close)
            self.sqlite_storages.append(st)
        defs: set[tuple[str, str, str]] = set()
        for st in self.sqlite_storages:
            for t in st.topics:
                if t.serialization_format != "cdr":
                    raise BagCorrupt(
                        f"topic {t.name} is serialised as {t.serialization_format!r}, not cdr"
                    )
                self.topics.setdefault(t.name, BagTopic(t.name, t.msgtype))
            defs.update((enc, data, msgtype) for msgtype, enc, data in st.definitions if data)
        self.typestore = self._store(Stores.LATEST, defs)

    def _store(self, default: Stores, defs: set[tuple[str, str, str]]) -> Any:
        msgtypes = tuple(sorted({t.msgtype for t in self.topics.values()}))
        return _typestore(default, tuple(sorted(defs)), msgtypes)

    # -- raw messages
    def pieces(self, topics: Collection[str]) -> Generator[Piece]:
        """Raw messages of ``topics`` (bulk where the container allows)."""
        if self.kind == "ros1":
            yield from bag_bulk.ros1_pieces(self.file, self.index, topics)
            return
        if self.storage == "sqlite3":
            for st in self.sqlite_storages:
                yield from st.pieces(topics, self.message_compressed)
            return
        for storage in self.storages:
            it = bag_bulk.mcap_pieces(storage, topics, self.message_compressed)
            if it is None:
                conns = [c for c in storage.connections if c.topic in topics]
                if conns:
                    msgs = storage.messages(conns)
                    yield from bag_bulk.iterator_pieces(msgs, self.message_compressed)
            else:
                yield from it

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        if self.cdr:
            return self.typestore.deserialize_cdr(raw, msgtype)
        return self.typestore.deserialize_ros1(raw, msgtype)


@lru_cache(maxsize=256)
def _parse_definition(encoding: str, data: str, msgtype: str) -> dict[str, Any]:
    """Types of a stored definition: ``ros2msg`` (.msg text, ROS1 style) or ``ros2idl``.

    A definition that does not parse gives no types: a topic that needs them then fails
    with "no definition", the others are unaffected.
    """
    typs: dict[str, Any] = {}
    try:
        if encoding == "ros2msg":
            typs.update(get_types_from_msg(data, msgtype))
        elif encoding == "ros2idl":
            sep = "=" * 80 + "\n"
            if data.startswith(f"{sep}IDL: "):
                for part in data.split(sep)[1:]:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1]))
            else:
                typs.update(get_types_from_idl(data))
    except Exception:  # rosbags' parsers raise several kinds on malformed text
        return {}
    return typs


@lru_cache(maxsize=4)
def _default_store(default: Stores) -> Any:
    return _get_typestore(default)


@lru_cache(maxsize=32)
def _typestore(
    default: Stores, defs: tuple[tuple[str, str, str], ...], msgtypes: tuple[str, ...]
) -> Any:
    """A store of the bag's own definitions (encoding, text, type), completed from
    ``default`` for types without one; cached, as parsing and registering take a few ms
    per bag (callers only read the store).

    Only the types the bag uses are registered (registering a whole distribution costs
    about 0.2 s).
    """
    store = _get_typestore(Stores.EMPTY)
    need: dict[str, Any] = {}
    for encoding, data, msgtype in defs:
        need.update(_parse_definition(encoding, data, msgtype))
    missing = [t for t in msgtypes if t not in need]
    if missing:
        base = _default_store(default).fielddefs
        while missing:
            name = missing.pop()
            if name in need or name in store.fielddefs or name not in base:
                continue
            need[name] = base[name]
            for _, (nodetype, desc) in base[name][1]:
                if nodetype == Nodetype.NAME:
                    missing.append(desc)
                elif (
                    nodetype in (Nodetype.ARRAY, Nodetype.SEQUENCE) and desc[0][0] == Nodetype.NAME
                ):
                    missing.append(desc[0][1])
    if need:
        store.register(need)
    return store
