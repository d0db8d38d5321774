"""The identification page's validation tables, from the identification JSON's
``validation`` block (:mod:`pipeline.identify.validation`): each validation run's MSE
predicted from data that is not its motion beside the MSE with the alignment fitted on the
predicted motion, and what was estimated on each run from which data."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pipeline.report.table import Column, Table

FITTED_LABEL = "alignment fitted on the predicted motion"


def validation_mse_table(doc: Mapping[str, Any]) -> Table | None:
    """Per validation run: the nominal MSE, the validation MSE (primary), the MSE with the
    alignment fitted on the predicted motion, their ratio and how far that fit moved the
    event time and the frame; None for a document without the block."""
    block = doc.get("validation")
    if not block or not block.get("runs"):
        return None
    rows = []
    for run, v in block["runs"].items():
        honest, fitted = v["mse"]["primary"], v["mse_fitted_alignment"]["primary"]
        before = doc.get("mse_before", {}).get(run, {}).get("primary")
        moved = v["fitted_minus_honest"]
        rows.append((run, v["mse"]["unit"], before, honest, fitted,
                     honest / fitted if fitted > 0 else None, 1e3 * moved["t_event_s"],
                     moved["frame_deg"], 1e3 * moved["frame_m"]))
    cal = block.get("calibration") or {}
    tilt = cal.get("tilt")
    frame_note = (f"A free decay's frame tilt: the mean static tilt of the training thrust "
                  f"steps {', '.join(cal.get('runs', []))} ({tilt['angle_deg']:.3f} deg), "
                  f"assuming {cal.get('assumption', 'a shared tracking frame')}."
                  if tilt else "A free decay's frame tilt: the run simulation's (level); "
                  + (cal.get("rejected") or "no training thrust step rests level") + ".")
    return Table(
        "identified-validation", "Validation MSE: predicted from data that is not the motion",
        (Column("run", "Run", fmt="text"), Column("unit", "Unit", fmt="text"),
         Column("before", "Nominal"), Column("honest", "Identified (validation)"),
         Column("fitted", f"Identified, {FITTED_LABEL}"),
         Column("ratio", "Ratio", digits=3),
         Column("dt", "Event moved by the fit", "ms", digits=3),
         Column("deg", "Frame turned by the fit", "deg", digits=3),
         Column("mm", "Frame shifted by the fit", "mm", digits=3)),
        tuple(rows), notes=(
            "Validation: the identified model's prediction with the event time, the frame "
            "and the initial attitude from data that is not the predicted motion (the held "
            "segment before the event, the campaign's frame calibration, the PWM step or the "
            "first 0.7 s of motion for the release); the next column is the MSE as the "
            "'Before and after' table gives it, with the release time refined on the first "
            "3 s of the motion and a free decay's frame fitted to its whole trajectory "
            f"({FITTED_LABEL}). Ratio: validation over {FITTED_LABEL}.", frame_note))


def estimated_table(doc: Mapping[str, Any]) -> Table | None:
    """What each validation prediction estimated on its run, and from which data."""
    block = doc.get("validation")
    if not block or not block.get("runs"):
        return None
    rows = tuple((run, e["quantity"], e["value"], e["source"])
                 for run, v in block["runs"].items() for e in v["estimated"])
    return Table("validation-estimated", "Estimated on each validation run, and from which data",
                 (Column("run", "Run", fmt="text"), Column("quantity", "Quantity", fmt="text"),
                  Column("value", "Value", fmt="text"), Column("source", "From", fmt="text")),
                 rows, notes=("Nothing here is fitted to the motion the validation MSE "
                              "measures, but the release time's first 0.7 s.",))
