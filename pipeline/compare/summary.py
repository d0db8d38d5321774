"""The campaign summary: the MSE table across runs (like the paper's Table II) and the
thrust fits (like Table IV).

Pure functions over already-read documents (comparison and thrust-fit JSON); the CLI reads
the files. Runs are the table's columns; mean and spread (sample standard deviation, min,
max) are over the runs of one kind, because a free decay's primary MSE (rad^2) and a thrust
step's (m^2) are different quantities.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.compare.compare import PAPER_TABLE_II
from pipeline.core.errors import CompareError

FIT_KEYS = ("K_L", "K_Q", "K_L_se", "K_Q_se", "K_L_ci95", "K_Q_ci95", "R2", "rmse",
            "neutral_pwm", "deadband")


def _spread(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    v = np.asarray(values, dtype=float)
    return {"n": len(v), "mean": float(v.mean()),
            "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max())}


def mse_table(comparisons: Mapping[str, Mapping[str, Any]], kind: str) -> dict[str, Any]:
    """Primary MSE of the runs of one kind, runs as columns, with mean and spread.

    Args:
        comparisons: run name -> comparison document (manifest order).
        kind: ``hydrostatic`` (rad^2, Table II) or ``hydrodynamic`` (m^2).
    """
    runs: dict[str, float] = {}
    units = set()
    definition = ""
    for name, doc in comparisons.items():
        if doc.get("kind") != kind:
            continue
        try:
            mse = doc["mse"]
            runs[name] = float(mse["primary"])
        except (KeyError, TypeError, ValueError) as err:
            raise CompareError(name, f"comparison document has no mse.primary ({err}); "
                                     "rebuild it with `reconflab compare-run`") from err
        units.add(mse.get("primary_unit", "rad^2" if kind == "hydrostatic" else "m^2"))
        definition = str(mse.get("primary_definition", ""))
    if len(units) > 1:
        raise CompareError(kind, f"runs of one kind report primary MSEs in different units "
                                 f"({sorted(units)}); rebuild their comparisons")
    unit = units.pop() if units else ("rad^2" if kind == "hydrostatic" else "m^2")
    stats = _spread(list(runs.values()))
    return {"metric": "primary", "kind": kind, "unit": unit, "definition": definition,
            "columns": list(runs), "runs": runs, **stats, "spread": "sample std (ddof=1)"}


def paper_table_ii() -> dict[str, Any]:
    """The paper's Table II (five hydrostatic runs) with its mean and spread."""
    return {"values": list(PAPER_TABLE_II), **_spread(list(PAPER_TABLE_II)),
            "unit": "rad^2 (inferred: the paper states none; see pipeline.compare.compare)",
            "source": "Nielsen et al., Table II: Mean Square Error between simulation and data"}


def summarize(campaign: str, synthetic: bool, runs: Mapping[str, Mapping[str, Any]],
              comparisons: Mapping[str, Mapping[str, Any]],
              fits: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The summary document (docs/formats.md, "Campaign summary") without provenance.

    Args:
        campaign: campaign name. synthetic: the manifest's flag.
        runs: run name -> {"kind", "slug", "comparison" | "fit": path} (manifest order).
        comparisons: run name -> comparison document.
        fits: run name -> thrust-fit document (and its "vehicle").
    """
    run_block: dict[str, Any] = {}
    for name, info in runs.items():
        entry = dict(info)
        if name in comparisons:
            c = comparisons[name]
            fa = c.get("frame_alignment", {})
            entry.update(
                primary_mse=c.get("mse", {}).get("primary"),
                primary_unit=c.get("mse", {}).get("primary_unit"),
                t_event=c.get("time_alignment", {}).get("t_event"),
                event_from_manifest=c.get("time_alignment", {}).get("from_manifest"),
                frame_alignment={k: fa.get(k) for k in ("method", "rpy_deg", "translation_m",
                                                        "rms_residual_m")},
                joints_ok=all(j.get("ok", True) for j in c.get("joint_integrity", {}).values()),
                warnings=list(c.get("warnings", [])),
            )
        run_block[name] = entry
    table = mse_table(comparisons, "hydrostatic")
    table["paper_table_ii"] = list(PAPER_TABLE_II)
    thrust = {}
    for name, doc in fits.items():
        missing = [k for k in ("K_L", "K_Q") if k not in doc]
        if missing:
            raise CompareError(name, f"thrust fit has no {missing[0]}; rebuild it with "
                                     "`reconflab thrust-run`")
        thrust[name] = {"vehicle": doc.get("vehicle"),
                        **{k: doc[k] for k in FIT_KEYS if k in doc}}
    return {
        "campaign": campaign,
        "synthetic": synthetic,
        "runs": run_block,
        "mse_table": table,
        "paper_table_ii": paper_table_ii(),
        "mse_table_hydrodynamic": mse_table(comparisons, "hydrodynamic"),
        "thrust_fits": thrust,
    }
