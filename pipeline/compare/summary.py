"""The campaign summary: the MSE table across runs (like the paper's Table II) and the
thrust fits (like Table IV).

Pure functions over already-read comparisons (:class:`~pipeline.compare.result.Comparison`)
and thrust-fit documents; the CLI reads the files. Runs are the table's columns; mean and
spread (sample standard deviation, min, max) are over the runs of one kind, because a free
decay's primary MSE (rad^2) and a thrust step's (m^2) are different quantities.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.compare.paper import PAPER_TABLE_II, PAPER_TABLE_II_SOURCE, PAPER_TABLE_II_UNIT
from pipeline.compare.result import Comparison
from pipeline.core.errors import CompareError
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC

FIT_KEYS = ("K_L", "K_Q", "K_L_se", "K_Q_se", "K_L_ci95", "K_Q_ci95", "R2", "rmse",
            "neutral_pwm", "deadband")


def _spread(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    v = np.asarray(values, dtype=float)
    return {"n": len(v), "mean": float(v.mean()),
            "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max())}


def mse_table(comparisons: Mapping[str, Comparison], kind: str) -> dict[str, Any]:
    """Primary MSE of the runs of one kind, runs as columns, with mean and spread.

    Args:
        comparisons: run name -> comparison (manifest order).
        kind: ``hydrostatic`` (rad^2, Table II) or ``hydrodynamic`` (m^2).
    """
    runs = {name: c.mse.primary for name, c in comparisons.items() if c.kind == kind}
    units = {c.mse.primary_unit for c in comparisons.values() if c.kind == kind}
    definition = next((c.mse.primary_definition for c in reversed(list(comparisons.values()))
                       if c.kind == kind), "")
    if len(units) > 1:
        raise CompareError(None, f"the {kind} runs report primary MSEs in different units "
                                 f"({sorted(units)}); rebuild their comparisons")
    unit = units.pop() if units else ("rad^2" if kind == HYDROSTATIC else "m^2")
    stats = _spread(list(runs.values()))
    return {"metric": "primary", "kind": kind, "unit": unit, "definition": definition,
            "columns": list(runs), "runs": runs, **stats, "spread": "sample std (ddof=1)"}


def paper_table_ii() -> dict[str, Any]:
    """The paper's Table II (five hydrostatic runs) with its mean and spread."""
    return {"values": list(PAPER_TABLE_II), **_spread(list(PAPER_TABLE_II)),
            "unit": PAPER_TABLE_II_UNIT, "source": PAPER_TABLE_II_SOURCE}


def check_fit(doc: Mapping[str, Any]) -> None:
    """A thrust-fit document must give K_L and K_Q."""
    missing = [k for k in ("K_L", "K_Q") if k not in doc]
    if missing:
        raise CompareError(None, f"thrust fit has no {missing[0]}; rebuild it with "
                                 "`reconflab thrust-run`")


def run_entry(info: Mapping[str, Any], c: Comparison | None) -> dict[str, Any]:
    """A run's summary entry: the manifest's facts, plus its comparison's headline."""
    entry = dict(info)
    if c is not None:
        fa = c.frame_alignment.applied
        entry.update(
            primary_mse=c.mse.primary, primary_unit=c.mse.primary_unit,
            t_event=c.time_alignment.t_event,
            event_from_manifest=c.time_alignment.from_manifest,
            frame_alignment={"method": fa.method, "rpy_deg": list(fa.transform.rpy_deg),
                             "translation_m": list(fa.transform.translation_m),
                             "rms_residual_m": fa.rms_residual_m},
            joints_ok=c.joints_ok, warnings=list(c.warnings))
    return entry


def summarize(campaign: str, synthetic: bool, runs: Mapping[str, Mapping[str, Any]],
              comparisons: Mapping[str, Comparison],
              fits: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The summary document (docs/formats.md, "Campaign summary") without provenance.

    Args:
        campaign: campaign name. synthetic: the manifest's flag.
        runs: run name -> {"kind", "slug", "comparison" | "fit": path} (manifest order).
        comparisons: run name -> comparison.
        fits: run name -> thrust-fit document (and its "vehicle").
    """
    run_block = {name: run_entry(info, comparisons.get(name)) for name, info in runs.items()}
    table = mse_table(comparisons, HYDROSTATIC)
    table["paper_table_ii"] = list(PAPER_TABLE_II)
    thrust = {}
    for name, doc in fits.items():
        check_fit(doc)
        thrust[name] = {"vehicle": doc.get("vehicle"),
                        **{k: doc[k] for k in FIT_KEYS if k in doc}}
    return {
        "campaign": campaign,
        "synthetic": synthetic,
        "runs": run_block,
        "mse_table": table,
        "paper_table_ii": paper_table_ii(),
        "mse_table_hydrodynamic": mse_table(comparisons, HYDRODYNAMIC),
        "thrust_fits": thrust,
    }
