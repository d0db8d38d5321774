"""What a thrust fit hands to its command for writing: the document, checked for
plausibility, with what it was made from."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.thrust.plausibility import plausibility


@dataclass(frozen=True)
class FitOutput:
    """A finished thrust fit.

    Attributes:
        document: the thrust-fit JSON of docs/formats.md (its plausibility check included).
        inputs: the files it was made from, for the provenance.
        parameters: the provenance's parameters.
    """

    document: dict[str, Any]
    inputs: tuple[str, ...]
    parameters: dict[str, Any]


def fit_output(doc: Mapping[str, Any], inputs: list[str], params: dict[str, Any],
               vehicle_mass_kg: float | None = None) -> FitOutput:
    """The fit with its plausibility check (:mod:`plausibility`; ``vehicle_mass_kg``: the
    vehicle's mass, kg, None to skip the weight rule); its warnings join the document's."""
    check = plausibility(doc, vehicle_mass_kg)
    out = {**doc, "plausibility": check.as_dict()}
    if check.warnings:
        out["warnings"] = [*(doc.get("warnings") or []), *check.warnings]
    return FitOutput(out, tuple(inputs), params)
