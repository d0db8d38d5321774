"""A small sweep with a chunk store, run as a subprocess by test_unc_engines (argv: store, out)."""

from __future__ import annotations

import sys

import numpy as np
from unc_helpers import config, design_for, free_decay, target_of

from pipeline.core.settings_uncertainty import Stated
from pipeline.uncertainty.chunks import ChunkStore
from pipeline.uncertainty.engine import run_tasks
from pipeline.uncertainty.sampling import designs
from pipeline.uncertainty.setup import RunSetup
from pipeline.uncertainty.sweep import _tasks


def tasks():
    sc = free_decay(3.0, 20.0)
    cfg = config(Stated("hydrostatic.linear_damping.K_p", "uniform", rel=0.3),
                 Stated("hydrostatic.r_b.z", "normal", sd=0.002))
    ctx, design = design_for(cfg, sc)
    ds = designs(design.problem(), 32, 5, 10)
    setup = RunSetup(ctx, target_of(sc), None, ())  # type: ignore[arg-type]
    return _tasks(setup, design, ds.rows, np.ones(len(ds.rows), bool), 4)


if __name__ == "__main__":
    store, out = sys.argv[1], sys.argv[2]
    res = run_tasks(tasks(), workers=0, store=ChunkStore(store))
    np.savez(out, outputs=np.concatenate([r.outputs for r in res]),
             series=np.concatenate([r.series for r in res]))
