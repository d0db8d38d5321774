"""The ``[uncertainty]`` settings the sweep reads: parsed and checked when the manifest is
loaded (:mod:`pipeline.core.settings_uncertainty`), on the campaign as
``campaign.uncertainty``."""

from __future__ import annotations

from pipeline.core.settings_uncertainty import (
    DISTRIBUTIONS,
    ENGINES,
    SHARED,
    Shared,
    Stated,
    UncertaintyConfig,
    parse_parameter,
    parse_uncertainty,
)

__all__ = ["DISTRIBUTIONS", "ENGINES", "SHARED", "Shared", "Stated", "UncertaintyConfig",
           "parse_parameter", "parse_uncertainty"]
