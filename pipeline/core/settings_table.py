"""Settings parsed from a manifest table that keep the table as the manifest wrote it.

The stages read the typed fields. Provenance and the make rules' settings stamps record the
table itself (:attr:`Written.table`), so that they say what the manifest says and change only
when it does (a default filled in by the parser is no edit of the manifest).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Written:
    """Base of the settings parsed from one manifest table.

    Attributes:
        table: the table as written (TOML values; empty when built without a manifest).
    """

    table: Mapping[str, Any] = field(default_factory=dict, kw_only=True, compare=False,
                                     repr=False)
