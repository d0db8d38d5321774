"""The one module that writes outputs: atomic files with a provenance record.

Every stage output is written to a temporary file in the target folder and renamed into
place, so an interrupted run never leaves a file that looks complete. Each output gets a
provenance sidecar ``<file>.provenance.json`` (inputs with SHA-256, parameters, package
version, git revision); Parquet tables and JSON documents also carry it inside.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import functools
import hashlib
import json
import math
import os
import subprocess
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd
import pyarrow as pa

from pipeline import __version__
from pipeline.core.errors import PipelineError
from pipeline.core.schemas import check_schema_version, schema_version

METADATA_KEY = b"reconflab"
SIDECAR_SUFFIX = ".provenance.json"
TABLE_SUFFIXES = (".parquet", ".csv")


def sha256_file(path: str | Path) -> str:
    """SHA-256 hex digest of a file, or of every file below a directory in sorted order."""
    p = Path(path)
    h = hashlib.sha256()
    files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


@functools.cache
def git_revision() -> str | None:
    """The source tree's git revision (with ``-dirty`` when modified), or None."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{rev}-dirty" if dirty else rev


@dataclass(frozen=True)
class Provenance:
    """Where an output came from.

    Attributes:
        stage: the stage that made it (``ingest``, ``filter``, ``thrust``, ...).
        inputs: input paths; their SHA-256 is computed when the record is built.
        parameters: the stage's parameters (JSON-serialisable).
    """

    stage: str
    inputs: tuple[str, ...] = ()
    parameters: Mapping[str, Any] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """The JSON-ready record, hashing the inputs now (paths as :func:`to_jsonable`)."""
        record: dict[str, Any] = to_jsonable({
            "schema_version": schema_version("provenance"),
            "stage": self.stage,
            "inputs": [{"path": str(p), "sha256": sha256_file(p)} for p in self.inputs],
            "parameters": dict(self.parameters),
            "package": "reconflab",
            "version": __version__,
            "git_revision": git_revision(),
            "created_utc": created_utc(),
        })
        return record


SOURCE_DATE_EPOCH = "SOURCE_DATE_EPOCH"
"""The environment variable of reproducible builds: when set, the time every output records."""


def created_utc() -> str:
    """The build time an output records (ISO 8601, seconds, UTC).

    ``SOURCE_DATE_EPOCH`` (integer seconds since 1970, https://reproducible-builds.org/specs/
    source-date-epoch/) when it is set, so that two builds are byte-identical; else now.
    """
    value = os.environ.get(SOURCE_DATE_EPOCH, "").strip()
    if not value:
        return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    try:
        seconds = int(value)
        when = dt.datetime.fromtimestamp(seconds, dt.UTC)
    except (ValueError, OverflowError, OSError):
        raise PipelineError(None, f"{SOURCE_DATE_EPOCH}={value!r} is not a time: give integer "
                            "seconds since 1970-01-01 UTC, or unset it",
                            key=SOURCE_DATE_EPOCH) from None
    if seconds < 0:
        raise PipelineError(None, f"{SOURCE_DATE_EPOCH}={value!r} is before 1970: give "
                            "integer seconds since 1970-01-01 UTC, or unset it",
                            key=SOURCE_DATE_EPOCH)
    return when.isoformat(timespec="seconds")


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths, tuples and non-finite floats for JSON output.

    NaN and infinities become None (JSON has no such numbers). A path (or a string that is
    one) below the working directory, the project root where make runs, is written relative
    to it, so that the same build in another folder writes the same bytes.
    """
    try:
        base = os.getcwd().rstrip(os.sep) + os.sep
    except OSError:  # the working directory was removed: leave paths as they are
        base = "\0"
    return _jsonable(obj, base)


def _jsonable(obj: Any, base: str) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v, base) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, base) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), base)
    if isinstance(obj, np.generic):
        return _jsonable(obj.item(), base)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        obj = str(obj)
    if isinstance(obj, str) and obj.startswith(base):
        return obj[len(base):]
    return obj


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it onto ``path`` only on success.

    Args:
        path: the final file.
        mode: ``"w"`` (text, UTF-8) or ``"wb"``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open mode must be 'w' or 'wb', not {mode!r}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=TEMP_SUFFIX,
                               dir=target.parent)
    _OPEN_TEMPORARIES.add(tmp)
    try:
        fh: IO[Any] = (os.fdopen(fd, "w", encoding="utf-8", newline="") if mode == "w"
                       else os.fdopen(fd, "wb"))
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        _OPEN_TEMPORARIES.discard(tmp)


_OPEN_TEMPORARIES: set[str] = set()  # this process's temporaries not yet renamed or removed


def remove_own_temporaries() -> None:
    """Remove this process's open temporaries (for a process about to ``os._exit`` while its
    main thread is stuck in a write: the warm worker's child of a client that was killed)."""
    for tmp in list(_OPEN_TEMPORARIES):
        with contextlib.suppress(OSError):
            os.unlink(tmp)


TEMP_SUFFIX = ".tmp"
"""Temporary files of :func:`atomic_open` are ``.<name>.<pid>.<random>.tmp`` beside ``<name>``."""


def remove_stale_temporaries(target: Path) -> list[Path]:
    """Remove the temporary files of ``target`` whose writer is gone (killed by SIGKILL,
    which skips :func:`atomic_open`'s clean-up); a live writer's file is left. Returns the
    files removed. Being hidden and ``.tmp``, no rule or reader takes one for an output."""
    prefix = f".{target.name}."
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for e in entries:
        if not (e.name.startswith(prefix) and e.name.endswith(TEMP_SUFFIX)):
            continue
        pid = e.name[len(prefix):].split(".", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        with contextlib.suppress(FileNotFoundError):
            os.unlink(e.path)
            removed.append(Path(e.path))
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write_sidecar(path: Path, record: Mapping[str, Any]) -> None:
    with atomic_open(path.with_name(path.name + SIDECAR_SUFFIX)) as fh:
        json.dump(to_jsonable(record), fh, indent=2, sort_keys=True)
        fh.write("\n")


def write_bytes(path: str | Path, data: bytes, provenance: Provenance | None = None) -> None:
    """Write bytes atomically, with a provenance sidecar when one is given."""
    target = Path(path)
    if provenance is not None:
        _write_sidecar(target, to_jsonable(provenance.record()))
    with atomic_open(target, "wb") as fh:
        fh.write(data)


def write_text(path: str | Path, text: str, provenance: Provenance | None = None) -> None:
    """Write UTF-8 text atomically, with a provenance sidecar when one is given."""
    write_bytes(path, text.encode("utf-8"), provenance)


def write_json(path: str | Path, document: Mapping[str, Any], provenance: Provenance, *,
               kind: str) -> None:
    """Write a JSON document atomically; its provenance goes under ``"provenance"`` too.

    ``kind`` names the document's kind in pipeline.core.schemas: its ``schema_version`` is
    written with it (a document that states another version is a programming error)."""
    record = to_jsonable(provenance.record())
    body = dict(to_jsonable(document))
    version = schema_version(kind)
    if body.setdefault("schema_version", version) != version:
        raise ValueError(f"a {kind} document of schema_version {body['schema_version']!r}; "
                         f"the current one is {version}")
    body["provenance"] = record
    text = json.dumps(body, indent=2, sort_keys=True, allow_nan=False) + "\n"
    target = Path(path)
    _write_sidecar(target, record)
    with atomic_open(target) as fh:
        fh.write(text)


def read_json(path: str | Path, kind: str | None = None) -> dict[str, Any]:
    """Read a JSON document written by :func:`write_json` (or any JSON object); with a
    ``kind``, a document of another schema version is a PipelineError naming the file."""
    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError as err:
        raise PipelineError(p, "file not found; run the stage that makes it first") from err
    except json.JSONDecodeError as err:
        raise PipelineError(p, f"not valid JSON ({err.msg} at line {err.lineno})") from err
    if not isinstance(doc, dict):
        raise PipelineError(p, "expected a JSON object at the top level")
    if kind is not None:
        check_schema_version(doc, kind, p)
    return doc


def check_table_path(path: str | Path) -> None:
    """A PipelineError unless ``path`` names a table file this module reads and writes."""
    if Path(path).suffix not in TABLE_SUFFIXES:
        raise PipelineError(path, f"unknown table format; use one of {', '.join(TABLE_SUFFIXES)}")


def write_table(
    path: str | Path,
    table: pd.DataFrame,
    provenance: Provenance,
    metadata: Mapping[str, Any] | None = None,
) -> None:
    """Write a table as Parquet or CSV (by suffix), atomically, with provenance.

    Args:
        path: ``*.parquet`` or ``*.csv``.
        table: the table; column names follow DESIGN.md's contracts.
        provenance: where it came from.
        metadata: table metadata (e.g. ``absolute_start``); stored in the Parquet schema
            and in the sidecar (CSV has no metadata of its own).
    """
    import pyarrow.parquet as pq

    target = Path(path)
    check_table_path(target)
    record = to_jsonable(provenance.record())
    meta = to_jsonable(dict(metadata or {}))
    _write_sidecar(target, {**record, "metadata": meta})
    with atomic_open(target, "wb") as fh:
        if target.suffix == ".parquet":
            # pandas stores df.attrs in its own schema metadata: the metadata and provenance
            # are in ours (read_table restores them), the rest goes with portable paths
            frame = table.copy(deep=False)
            frame.attrs = to_jsonable({k: v for k, v in table.attrs.items()
                                       if k not in ("metadata", "provenance")})
            arrow = pa.Table.from_pandas(frame, preserve_index=False)
            blob = json.dumps({"provenance": record, "metadata": meta}, allow_nan=False)
            schema_meta = dict(arrow.schema.metadata or {})
            schema_meta[METADATA_KEY] = blob.encode()
            # float columns: byte-stream split, no dictionary (dictionary-encoding 150,000
            # distinct floats only to give it up cost 4x the write; this is smaller too)
            floats = [f.name for f in arrow.schema if pa.types.is_floating(f.type)]
            others = [f.name for f in arrow.schema if f.name not in floats]
            pq.write_table(arrow.replace_schema_metadata(schema_meta), fh, compression="zstd",
                           use_dictionary=others or False,
                           use_byte_stream_split=floats or False)
        else:
            fh.write(table.to_csv(index=False, float_format="%.10g").encode())


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a table written by :func:`write_table`.

    The stored metadata and provenance are in ``df.attrs["metadata"]`` and
    ``df.attrs["provenance"]`` (from the sidecar for CSV, when present).
    """
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.exists():
        raise PipelineError(p, "file not found; run the stage that makes it first")
    try:
        if p.suffix == ".parquet":
            arrow = pq.read_table(p)
            blob = (arrow.schema.metadata or {}).get(METADATA_KEY)
            info = json.loads(blob) if blob else {}
            df: pd.DataFrame = arrow.to_pandas()  # pyarrow is untyped
        elif p.suffix == ".csv":
            df = pd.read_csv(p)
            side = p.with_name(p.name + SIDECAR_SUFFIX)
            info = json.loads(side.read_text()) if side.exists() else {}
            info = {"provenance": info, "metadata": info.get("metadata", {})}
        else:
            check_table_path(p)
    except (OSError, ValueError) as err:
        if isinstance(err, PipelineError):
            raise
        raise PipelineError(p, f"cannot read table ({err})") from err
    df.attrs["metadata"] = info.get("metadata", {})
    df.attrs["provenance"] = info.get("provenance", {})
    return df


def existing(paths: Iterable[str | Path]) -> tuple[str, ...]:
    """The given paths that exist, as strings (for provenance input lists)."""
    return tuple(str(p) for p in paths if Path(p).exists())


def check_out(out: Path, inputs: list[Path]) -> None:
    """The output must be a table file and must not be one of the inputs."""
    check_table_path(out)
    resolved = out.resolve()
    for p in inputs:
        if p.exists() and p.resolve() == resolved:
            raise PipelineError(out, "the output would overwrite an input; choose another --out")
