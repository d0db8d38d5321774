"""reconflab pipeline: the stages that turn raw lab logs into validation reports.

``__version__`` is looked up on first use (PEP 562): importlib.metadata costs ~35 ms, and the
``reconflab`` client (pipeline.client) imports this package on every call.
"""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    if name != "__version__":
        raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
    value = _dist_info_version()
    if value is None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("reconflab")
        except PackageNotFoundError:  # running from a source tree that was never installed
            value = "0.0.0+unknown"
    globals()["__version__"] = value
    return value


def _dist_info_version() -> str | None:
    """The version in the name of the first ``reconflab-VERSION.dist-info`` on sys.path (the
    distribution importlib.metadata finds first), without importing it."""
    import os
    import sys

    for folder in sys.path:
        try:
            names = os.listdir(folder or ".")
        except OSError:
            continue
        found = [n for n in names if n.startswith("reconflab-") and n.endswith(".dist-info")]
        if found:
            return found[0][len("reconflab-"):-len(".dist-info")] if len(found) == 1 else None
    return None
