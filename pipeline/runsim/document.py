"""Strict reading of the stage documents (run simulation, comparison): typed fields or one
:class:`~pipeline.core.errors.CompareError` naming the document and the field at fault.

:class:`Fields` wraps one JSON object; ``path`` is the file it came from (None: the
caller's :func:`~pipeline.core.errors.located` names it). :class:`TransformRecord` is a
rigid transform as the documents store it. :func:`concerning` says which file the data of
a block of computation came from.
"""

from __future__ import annotations

import builtins
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from pipeline.core.errors import CompareError, PipelineError
from pipeline.core.frames import RigidTransform

REBUILD = "rebuild it with the stage that writes it (make, or reconflab simulate-run / compare-run)"


def _kind(v: Any) -> str:
    return "null" if v is None else type(v).__name__


@dataclass(frozen=True)
class Fields:
    """One JSON object of a document, read field by field.

    Attributes:
        doc: the object.
        path: the document's file, or None.
        where: dotted location of the object in the document (for messages).
    """

    doc: Any
    path: str | Path | None = None
    where: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.doc, Mapping):
            self.fail(f"expected a JSON object, got {_kind(self.doc)}")

    def fail(self, message: str, key: str | None = None) -> NoReturn:
        at = ".".join(x for x in (self.where, key) if x)
        raise CompareError(self.path, f"{at + ': ' if at else ''}{message}; {REBUILD}")

    def raw(self, key: str, optional: bool = False) -> Any:
        if key not in self.doc:
            if optional:
                return None
            self.fail("missing", key)
        return self.doc[key]

    def num(self, key: str) -> float:
        """A number (int or float, not bool)."""
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(f"expected a number, got {_kind(v)}", key)
        return float(v)

    def opt_num(self, key: str) -> float | None:
        """A number or null (or absent)."""
        return None if self.raw(key, optional=True) is None else self.num(key)

    def int(self, key: str) -> int:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(f"expected an integer, got {_kind(v)}", key)
        return int(v)

    def text(self, key: str) -> str:
        v = self.raw(key)
        if not isinstance(v, str):
            self.fail(f"expected a string, got {_kind(v)}", key)
        return v

    def flag(self, key: str) -> bool:
        v = self.raw(key)
        if not isinstance(v, bool):
            self.fail(f"expected true or false, got {_kind(v)}", key)
        return v

    def texts(self, key: str) -> tuple[str, ...]:
        v = self.raw(key)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.fail("expected a list of strings", key)
        return tuple(v)

    def nums(self, key: str, n: builtins.int | None = None) -> tuple[float, ...]:
        v = self.raw(key)
        if not isinstance(v, list) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) or (
                n is not None and len(v) != n):
            self.fail(f"expected a list of {n or 'some'} numbers", key)
        return tuple(float(x) for x in v)

    def obj(self, key: str) -> Fields:
        return Fields(self.raw(key), self.path, ".".join(x for x in (self.where, key) if x))

    def opt_obj(self, key: str) -> Fields | None:
        return None if self.raw(key, optional=True) is None else self.obj(key)

    def objs(self, key: str) -> Iterator[tuple[str, Fields]]:
        """The members of an object of objects, in order."""
        block = self.obj(key)
        for name in block.doc:
            yield name, block.obj(name)

    def list_of_objs(self, key: str) -> Iterator[Fields]:
        v = self.raw(key)
        if not isinstance(v, list):
            self.fail("expected a list", key)
        for i, item in enumerate(v):
            yield Fields(item, self.path, f"{self.where + '.' if self.where else ''}{key}[{i}]")

    def schema(self, expected: builtins.int, what: str) -> None:
        """Check the document's ``schema_version``: an old or newer document is refused."""
        v = self.doc.get("schema_version")
        if v != expected:
            found = "none (written before typed documents)" if v is None else repr(v)
            raise CompareError(self.path, f"{what} of schema_version {found}; this reconflab "
                                          f"reads version {expected}: {REBUILD}")


def _floats(v: Sequence[float] | np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in np.asarray(v, dtype=float).ravel())


@dataclass(frozen=True)
class TransformRecord:
    """A rigid transform ``tracking = R model + t`` as stored in documents.

    Attributes:
        quaternion: R as [w, x, y, z] (w >= 0).
        rpy_deg: R as ZYX Euler angles [roll, pitch, yaw], degrees.
        translation_m: t, m.
        angle_deg: rotation angle of R, degrees.
    """

    quaternion: tuple[float, float, float, float]
    rpy_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    angle_deg: float

    @classmethod
    def of(cls, tr: RigidTransform) -> TransformRecord:
        doc = tr.document()
        return cls(_floats(doc["quaternion"]), _floats(doc["rpy_deg"]),  # type: ignore[arg-type]
                   _floats(doc["translation_m"]), float(doc["angle_deg"]))  # type: ignore[arg-type]

    @property
    def transform(self) -> RigidTransform:
        return RigidTransform.from_quaternion(self.quaternion, self.translation_m)

    def to_document(self) -> dict[str, Any]:
        return {"quaternion": list(self.quaternion), "rpy_deg": list(self.rpy_deg),
                "translation_m": list(self.translation_m), "angle_deg": self.angle_deg}

    @classmethod
    def from_fields(cls, f: Fields) -> TransformRecord:
        return cls(f.nums("quaternion", 4), f.nums("rpy_deg", 3),  # type: ignore[arg-type]
                   f.nums("translation_m", 3), f.num("angle_deg"))  # type: ignore[arg-type]


@contextmanager
def concerning(path: str | Path | None) -> Iterator[None]:
    """Errors raised inside are about the data of ``path`` (the block reads no file).

    A :class:`PipelineError` that names a setting (``key``) passes unchanged, for the
    command's :func:`~pipeline.core.errors.located` to put on the manifest; any other is
    given ``path`` (None: the caller's ``located`` names it), replacing the description
    some core helpers put in place of a file.
    """
    try:
        yield
    except PipelineError as err:
        if err.key is not None and err.path is None:
            raise
        raise err.at(path) from err  # type: ignore[arg-type]
