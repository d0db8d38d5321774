"""reconflab pipeline: the stages that turn raw lab logs into validation reports.

``__version__`` is looked up on first use (PEP 562): importlib.metadata costs ~35 ms, and the
``reconflab`` client (pipeline.client) imports this package on every call.
"""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    if name != "__version__":
        raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("reconflab")
    except PackageNotFoundError:  # running from a source tree that was never installed
        value = "0.0.0+unknown"
    globals()["__version__"] = value
    return value
