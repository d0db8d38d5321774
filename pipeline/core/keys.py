"""The keys a campaign manifest takes, and its unknown keys found all at once, each with the
closest known key.

The lists below are the one place the manifest's keys are written: the manifest parser
(:mod:`pipeline.core.manifest`) and the stages that read their own tables (``[identify]``,
``[uncertainty]``, ``[runs.X.csv]``) take theirs from here. The keys of the settings tables
(``filter``, ``loadcell``, ``fit``) are the fields of their dataclasses, which
:func:`manifest_schema` is given.

A schema says which keys each table takes: a mapping key -> what its value is, where a value
of ``None`` is not looked into (a scalar, a list, or a table whose keys are names such as
``bodies``), a mapping is a table with those keys, and :class:`Each` a table of named
entries (``[runs.NAME]``) that all take one schema. Only tables are looked into: a value of
the wrong type is left to the parser, which names it.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Union

SUGGESTION_CUTOFF = 0.6
"""Least :class:`difflib.SequenceMatcher` ratio of a suggestion (difflib's default): one or
two letters wrong in a short key (``bodys`` -> ``bodies`` is 0.73), not an unrelated key."""


@dataclass(frozen=True)
class Each:
    """A table of named entries, each a table taking ``keys``."""

    keys: Schema


Schema = Mapping[str, Union["Schema", Each, None]]


@dataclass(frozen=True)
class UnknownKey:
    """An unknown key.

    Attributes:
        path: its full dotted path (``runs.husky.bodys``).
        closest: the closest key its table takes, or None when none is close.
        renamed: the key's new name when it is one renamed before 1.0 (else None).
    """

    path: str
    closest: str | None = None
    renamed: str | None = None

    def describe(self) -> str:
        """``runs.husky.bodys (did you mean `bodies`?)``; the bare path when nothing is close."""
        if self.renamed is not None:
            return f"{self.path} (renamed to {self.renamed})"
        return self.path + (f" (did you mean `{self.closest}`?)" if self.closest else "")


def closest_key(key: str, known: Any) -> str | None:
    """The known key closest to ``key`` (ignoring case), or None when none is as close as
    :data:`SUGGESTION_CUTOFF`."""
    by_folded = {k.casefold(): k for k in known}
    match = difflib.get_close_matches(key.casefold(), list(by_folded), n=1,
                                      cutoff=SUGGESTION_CUTOFF)
    return by_folded[match[0]] if match else None


def dotted(where: str, key: str) -> str:
    """``where.key``, the key quoted as TOML needs it (``uncertainty."a.b"``)."""
    part = key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else '"' + key.replace('"', '\\"') + '"'
    return f"{where}.{part}" if where else part


def unknown_keys(data: Mapping[str, Any], schema: Schema, where: str = "",
                 renamed: Mapping[tuple[str, str], str] | None = None) -> list[UnknownKey]:
    """Every key of ``data`` that ``schema`` does not know, in document order.

    Args:
        data: the parsed document (or a table of it).
        schema: what the table takes (module docstring).
        where: the table's dotted path ('' for the document).
        renamed: (table, old key) -> new key, for keys renamed: such a key is reported with
            its new name. The table is a table's last key, or ``"run"`` for ``runs.NAME``.
    """
    return list(_walk(data, schema, where, "", renamed or {}))


def _walk(data: Mapping[str, Any], schema: Schema, where: str, table: str,
          renamed: Mapping[tuple[str, str], str]) -> Iterator[UnknownKey]:
    for key, value in data.items():
        path = dotted(where, key)
        if key not in schema:
            new = renamed.get((table, key))
            yield UnknownKey(path, None if new else closest_key(key, schema), new)
            continue
        sub = schema[key]
        if not isinstance(value, Mapping) or sub is None:
            continue
        if isinstance(sub, Each):
            for name, entry in value.items():
                if isinstance(entry, Mapping):
                    inner = "run" if key == "runs" else name
                    yield from _walk(entry, sub.keys, dotted(path, name), inner, renamed)
        else:
            yield from _walk(value, sub, path, key, renamed)


# --- the manifest's keys -----------------------------------------------------------------
CAMPAIGN_KEYS = ("name", "description", "synthetic")
VEHICLE_KEYS = ("params", "description")
SCHEDULE_KEYS = ("start_s", "levels_pwm_us", "start_pwm_us", "stop_pwm_us", "step_pwm_us",
                 "return", "dwell_s")
RUN_KEYS = ("kind", "files", "scenario", "time_source", "release_time_s", "onset_time_s",
            "pwm_topic", "pwm_channels", "vehicle", "bodies", "thrust_fits", "csv", "format",
            "frozen_repeats", "notes", "loadcell", "filter", "fit", "pwm_schedule")
CSV_KEYS = ("time_column", "time_unit", "position_unit", "angle_unit", "rotation", "delimiter",
            "min_repeats", "columns")
IDENTIFY_KEYS = ("training", "validation", "max_evaluations", "correlation_limit",
                 "scheduler", "parameters")
IDENTIFY_PARAMETER_KEYS = ("bounds", "start", "prior", "prior_sd")
UNCERTAINTY_KEYS = ("samples", "seed", "engine", "scheduler", "chunk", "bootstrap",
                    "morris_trajectories", "runs", "parameters")
UNCERTAINTY_STATED_KEYS = ("dist", "rel", "sd", "low", "high")


def _table(keys: tuple[str, ...], **inner: Schema | Each) -> Schema:
    return {**dict.fromkeys(keys), **inner}


def manifest_schema(filter_keys: tuple[str, ...], loadcell_keys: tuple[str, ...],
                    fit_keys: tuple[str, ...]) -> Schema:
    """What each table of a campaign manifest takes (docs/formats.md), given the keys of the
    settings tables (campaign-wide and per run)."""
    filt, cell, fit = _table(filter_keys), _table(loadcell_keys), _table(fit_keys)
    return _table(
        # truth: a generated campaign's truth file, shown beside the identified values
        ("campaign", "vehicles", "filter", "loadcell", "fit", "runs", "identify",
         "uncertainty", "truth"),
        campaign=_table(CAMPAIGN_KEYS),
        vehicles=Each(_table(VEHICLE_KEYS)),
        filter=filt, loadcell=cell, fit=fit,
        runs=Each(_table(RUN_KEYS, loadcell=cell, filter=filt, fit=fit,
                         pwm_schedule=_table(SCHEDULE_KEYS),
                         csv=_table(CSV_KEYS))),  # bodies, thrust_fits, csv.columns: names
        identify=_table(IDENTIFY_KEYS, parameters=Each(_table(IDENTIFY_PARAMETER_KEYS))),
        # an uncertainty parameter is "fit", "identified" or a table (a stated distribution)
        uncertainty=_table(UNCERTAINTY_KEYS,
                           parameters=Each(_table(UNCERTAINTY_STATED_KEYS))),
    )
