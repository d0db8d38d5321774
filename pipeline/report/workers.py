"""Figures side by side in forked worker processes.

matplotlib draws in Python (the GIL): threads do not overlap, processes do. The report's
inputs are loaded once in the parent; ``fork`` gives each worker the loaded tables and the
imported modules for free (copy-on-write), and each worker builds and renders whole
figures, sending back only their bytes. Results come back in input order, so the outputs
do not depend on scheduling. ``RECONFLAB_THREADS=1`` (or a single usable core, or a
platform without ``fork``) runs everything in the calling process. The map is the
pipeline engine's (:func:`pipeline.core.engine.fork_map`), named here for the report's
modules.
"""

from __future__ import annotations

from pipeline.core.engine import fork_map

__all__ = ["fork_map"]
