"""The thrust stage without its command line: ``reconflab thrust`` only parses, calls
:func:`pipeline.thrust.from_file.fit_file` and writes what it returns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.core.errors import ThrustFitError
from pipeline.core.io import to_jsonable
from pipeline.thrust.from_file import fit_file
from pipeline.thrust.points import ThrustPoints
from pipeline.thrust.repeats import LOG_RUN_ROWS, repeats_warning
from pipeline.thrust.request import FileRequest
from pipeline.thrust.rig import per_cell


def test_the_command_writes_the_stages_document(cli, t200_16v: Path, tmp_path: Path):
    """The T200 chart (vendored, tests/data/t200): the document the command writes is the
    stage's, with the options given as settings."""
    out = tmp_path / "fit.json"
    assert cli("thrust", t200_16v, "--out", out, "--deadband-us", "auto",
               "--vehicle", "t200") == (0, "")
    written = json.loads(out.read_text(encoding="utf-8"))
    result = fit_file(t200_16v, FileRequest(vehicle="t200"), {"deadband_us": "auto"})
    assert result.inputs == (str(t200_16v),)
    assert written["provenance"]["parameters"] == to_jsonable(result.parameters)
    written.pop("provenance")
    written.pop("schema_version")
    assert written == to_jsonable(result.document)  # paths as written: from the root
    assert written["vehicle"] == "t200" and written["deadband"] > 0  # the settings applied


def test_a_setting_the_stage_refuses_names_its_key(t200_16v: Path):
    with pytest.raises(ThrustFitError) as err:
        fit_file(t200_16v, FileRequest(), {"deadband_us": -3.0})
    assert err.value.key == "deadband_us"


def _held(rows: int, levels: int = 6) -> ThrustPoints:
    pwm = np.repeat(1500.0 + 40.0 * np.arange(levels), rows)
    return ThrustPoints(pwm, 0.01 * (pwm - 1500.0))


def test_commands_held_row_after_row_are_a_log_without_time():
    """Held for LOG_RUN_ROWS rows (median): refused when the kind was guessed, fitted with
    a warning when asked for; one row fewer is a table of replicates."""
    assert repeats_warning(_held(LOG_RUN_ROWS - 1), True, "t", "x.csv") is None
    assert repeats_warning(_held(1), True, "t", "x.csv") is None
    with pytest.raises(ThrustFitError, match="a log without time stamps"):
        repeats_warning(_held(LOG_RUN_ROWS), True, "t", "x.csv")
    warning = repeats_warning(_held(LOG_RUN_ROWS), False, "t", "x.csv")
    assert warning is not None and warning.startswith("fitted point by point")


def test_one_value_is_every_cells():
    assert per_cell((0.5,), 3, "scale") == (0.5, 0.5, 0.5)
    assert per_cell((), 3, "scale") == ()
    assert per_cell((1.0, 2.0), 2, "scale") == (1.0, 2.0)
    with pytest.raises(ThrustFitError, match=r"one per cell \(3\), got 2") as err:
        per_cell((1.0, 2.0), 3, "offset_counts")
    assert err.value.key == "offset_counts"
