"""A task of a sweep (a chunk of simulations of one run) and the store of finished chunks.

A task carries a chunk of simulations, not one (a Dask task costs about 2 ms of overhead).
Its result is written atomically as ``<digest>.npz`` under the sweep's chunk folder as soon
as it arrives; the digest covers everything that determines it (the run's set-up, the
parameter sets, the kept rows), so a killed sweep resumes from its finished chunks and a
changed one never reuses a stale chunk.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.core.io import atomic_open
from pipeline.uncertainty.batch import Values, parameter_buffers, simulate_values
from pipeline.uncertainty.outputs import RunTarget, evaluate


@dataclass(frozen=True)
class ChunkTask:
    """One task: ``values`` (vehicle values, module values) per simulation of ``run``;
    ``keep``: whether each simulation's channel series is kept (the band draws)."""

    digest: str
    run: str
    index: int
    target: RunTarget
    values: tuple[Values, ...]
    keep: tuple[bool, ...]


@dataclass(frozen=True)
class ChunkResult:
    """outputs: (n, O) scalar outputs; series: (kept, C, K) channel series."""

    outputs: np.ndarray
    series: np.ndarray


def target_fingerprint(target: RunTarget) -> str:
    """SHA-256 of what a run's simulations depend on (set-up, nominal buffers, measured)."""
    h = hashlib.sha256()
    plan = target.plan
    fbuf, taus = parameter_buffers(plan, ({}, {}))
    for a in (plan.t_out, plan.edges, plan.y0, plan.ibuf, fbuf, taus, target.measured):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps([target.run, target.kind, target.bodies, target.primary, target.decay,
                         plan.rtol, plan.atol, sorted(plan.scenario.modules)]).encode())
    return h.hexdigest()


def task_digest(fingerprint: str, values: Sequence[Values], keep: Sequence[bool]) -> str:
    """The digest naming a chunk's file."""
    doc = [fingerprint, [[dict(sorted(v.items())), {m: dict(sorted(x.items()))
                                                    for m, x in sorted(mv.items())}]
                         for v, mv in values], list(map(bool, keep))]
    return hashlib.sha256(json.dumps(doc, default=repr).encode()).hexdigest()[:32]


def simulate_chunk(task: ChunkTask) -> ChunkResult:
    """Simulate a chunk (what a worker runs)."""
    states = simulate_values(task.target.plan, list(task.values))
    outputs, series = evaluate(task.target, states)
    return ChunkResult(outputs, series[np.asarray(task.keep, dtype=bool)])


class ChunkStore:
    """Finished chunks under ``folder`` (``<digest>.npz``, each written atomically)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, task: ChunkTask) -> Path:
        return self.folder / f"{task.digest}.npz"

    def load(self, task: ChunkTask) -> ChunkResult | None:
        p = self.path(task)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                return ChunkResult(z["outputs"], z["series"])
        except (OSError, ValueError, KeyError):
            return None  # unreadable: simulate it again

    def save(self, task: ChunkTask, result: ChunkResult) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        with atomic_open(self.path(task), "wb") as fh:
            np.savez(fh, outputs=result.outputs, series=result.series)

    def prune(self, keep: Sequence[ChunkTask]) -> None:
        """Remove chunk files of other sweeps (a changed configuration)."""
        if not self.folder.is_dir():
            return
        names = {self.path(t).name for t in keep}
        for p in self.folder.glob("*.npz"):
            if p.name not in names:
                p.unlink()
