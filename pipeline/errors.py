"""Domain errors of the pipeline layer.

Every error that bad input can cause is a :class:`PipelineError`: it names the file (or
key) at fault and says what to do. The CLI turns it into one line and exit status 2.
"""

from __future__ import annotations

from pathlib import Path


class PipelineError(ValueError):
    """Bad input for a pipeline stage.

    Args:
        path: the file (or manifest key path) at fault.
        message: what is wrong and what to do about it.
    """

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        # picklable (a worker process can raise it to its parent): the default pickles
        # the formatted args, which __init__ does not take
        return (type(self), (self.path, self.message))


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
