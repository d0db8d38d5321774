"""The command unit of an input of ``reconflab thrust`` and its neutral command."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pipeline.core.command import CommandUnit
from pipeline.core.errors import PipelineError, ThrustFitError
from pipeline.ingest.thruststand import STAND_NEUTRAL_US
from pipeline.thrust.request import FileRequest
from pipeline.thrust.series import command_from_metadata


def command_unit(request: FileRequest, meta: Mapping[str, Any]) -> CommandUnit:
    """The command unit from the request, else the table's metadata, else us."""
    if request.command_unit is None and request.command_full_scale is None:
        return command_from_metadata(meta)
    try:
        return CommandUnit(request.command_unit or "us", request.command_full_scale)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err


def neutral_command(request: FileRequest, meta: Mapping[str, Any], command: CommandUnit,
                    kind: str) -> float:
    """The neutral command: as requested, else the table's ``neutral_pwm``, else a thrust
    stand's one-way ESC zero (us), else the unit's default."""
    if request.neutral is not None:
        return request.neutral
    if "neutral_pwm" in meta:
        return float(meta["neutral_pwm"])
    if kind == "stand" and command.unit == "us":
        return STAND_NEUTRAL_US
    return command.neutral
