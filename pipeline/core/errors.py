"""Domain errors of the pipeline layer, and the boundary that names the file at fault.

Every error that bad input can cause is a :class:`PipelineError`: it names the file at
fault and says what to do; the CLI turns it into one line, ``error: <file>: <message>``,
and exit status 2.

Library code (a filter, a fit, an alignment) often does not know which file its input came
from. It raises with ``path=None`` and, when a setting is at fault, ``key=`` the setting's
parameter name (``"mocap_cutoff_hz"``). The command that read the file wraps the call in
:func:`located`, which fills in the file and, for a setting that came from the manifest,
puts the error on the manifest with its full key and value::

    error: raw/demo/campaign.toml: runs.hydrostatic_1.filter.mocap_cutoff_hz = 200: above ...
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class PipelineError(ValueError):
    """Bad input for a pipeline stage.

    Args:
        path: the file at fault; ``None`` when the raising code does not know it (the
            caller's :func:`located` supplies it).
        message: what is wrong and what to do about it.
        key: the setting at fault, by its parameter name, when a setting is.
    """

    def __init__(self, path: str | Path | None, message: str, *, key: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        self.key = key
        super().__init__(f"{self.path or '<input>'}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        # picklable (a worker process raises it to its parent): the default pickles the
        # formatted args, which __init__ does not take
        return (_rebuild, (type(self), self.path, self.message, self.key))

    def at(self, path: str | Path, message: str | None = None) -> PipelineError:
        """The same error (same class) on ``path``, optionally with a new message."""
        err = type(self).__new__(type(self))
        PipelineError.__init__(err, path, self.message if message is None else message,
                               key=self.key)
        return err


def _rebuild(cls: type[PipelineError], path: str | None, message: str,
             key: str | None) -> PipelineError:
    err = cls.__new__(cls)
    PipelineError.__init__(err, path, message, key=key)
    return err


class ManifestError(PipelineError):
    """A campaign manifest (raw/<campaign>/campaign.toml) is malformed."""


class IngestError(PipelineError):
    """A raw log (bag, QTM export, CSV) cannot be read."""


class FilterError(PipelineError):
    """A table cannot be filtered with the given settings."""


class ThrustFitError(PipelineError):
    """A load-cell log or thrust table cannot be fitted."""


class CompareError(PipelineError):
    """A run cannot be simulated or compared with its measurement."""


class ReportError(PipelineError):
    """A report cannot be rendered from the processed outputs."""


@dataclass(frozen=True)
class Origin:
    """Where a setting's value came from: the manifest file, its dotted key, the value."""

    manifest: Path
    key: str
    value: Any

    def describe(self) -> str:
        """``key = value`` as written in TOML (strings quoted)."""
        value = f'"{self.value}"' if isinstance(self.value, str) else repr(self.value)
        value = {"True": "true", "False": "false"}.get(value, value)
        return f"{self.key} = {value}"


@contextmanager
def located(path: str | Path, origins: Mapping[str, Origin] | None = None) -> Iterator[None]:
    """Give the :class:`PipelineError` raised inside a file: ``path`` if it names none.

    An error whose ``key`` is a setting in ``origins`` (the settings that came from the
    manifest, by parameter name) is put on the manifest instead, with the key and value
    that set it. Errors that already name a file pass unchanged.
    """
    try:
        yield
    except PipelineError as err:
        origin = (origins or {}).get(err.key) if err.key else None
        if origin is not None:
            raise err.at(origin.manifest, f"{origin.describe()}: {err.message}") from err
        if err.path is None:
            raise err.at(path) from err
        raise
