"""The input of ``reconflab thrust``: read the file and tell what it is.

A Tyto / RCbenchmark export is a ``stand``; a CSV without the time column a ``table`` of
points (a ``log`` when its rate is given); a pipeline table with the time column is
``filtered`` or ``loadcell`` by the stage its provenance names (or by its metadata), any
other such file a raw ``log``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline.core.errors import ThrustFitError
from pipeline.core.io import read_table
from pipeline.ingest.thruststand import is_stand_export


def read_input(path: Path, kind: str = "auto", time_column: str = "t",
               sample_rate_hz: float | None = None) -> tuple[str, pd.DataFrame]:
    """(kind, table) of the input file; ``kind`` (:data:`pipeline.thrust.request.KINDS`) other than
    ``"auto"`` is taken as given.

    A CSV's header is cleaned (byte-order mark, spaces) and the empty column of a trailing
    comma dropped."""
    if not path.exists():
        raise ThrustFitError(path, "file not found")
    if path.suffix == ".parquet":
        df = read_table(path)
    elif path.suffix == ".csv":
        try:
            df = read_table(path)
        except (ValueError, pd.errors.ParserError) as err:
            raise ThrustFitError(path, f"not a readable CSV file ({err})") from err
        df.columns = [str(c).replace("\ufeff", "").strip() for c in df.columns]
        keep = [i for i, c in enumerate(df.columns) if (c and not c.startswith("Unnamed:"))
                or df.iloc[:, i].notna().any()]  # the empty column of a trailing comma
        df = df.iloc[:, keep]
    else:
        raise ThrustFitError(path, "expected a .csv or .parquet file")
    if df.empty:
        raise ThrustFitError(path, "no data rows")
    if kind != "auto":
        return kind, df
    if is_stand_export([str(c) for c in df.columns]):
        return "stand", df
    if time_column not in df.columns:
        return ("log" if sample_rate_hz is not None else "table"), df
    stage = (df.attrs.get("provenance") or {}).get("stage")
    meta = df.attrs.get("metadata") or {}
    if stage == "filter" or "filter" in meta:
        return "filtered", df
    if stage == "ingest" or "tare" in meta:
        return "loadcell", df
    return "log", df
