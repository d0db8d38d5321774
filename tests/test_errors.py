"""The error boundary: library errors get their file, manifest settings their key."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.core.errors import FilterError, Origin, PipelineError, located


def test_unlocated_error_gets_the_file():
    with pytest.raises(FilterError) as info, located("processed/x.parquet"):
        raise FilterError(None, "too short")
    assert info.value.path == "processed/x.parquet"
    assert info.value.message == "too short"


def test_located_error_passes_unchanged():
    err = FilterError("a.csv", "bad")
    with pytest.raises(FilterError) as info, located("b.parquet"):
        raise err
    assert info.value is err


def test_setting_from_the_manifest_names_the_key_and_value():
    origins = {"mocap_cutoff_hz": Origin(Path("raw/demo/campaign.toml"),
                                         "runs.hydrostatic_1.filter.mocap_cutoff_hz", 200.0)}
    with pytest.raises(FilterError) as info, located("processed/m.parquet", origins):
        raise FilterError(None, "above the Nyquist frequency", key="mocap_cutoff_hz")
    assert info.value.path == "raw/demo/campaign.toml"
    assert info.value.message == ("runs.hydrostatic_1.filter.mocap_cutoff_hz = 200.0: "
                                  "above the Nyquist frequency")
    assert info.value.key == "mocap_cutoff_hz"


def test_setting_not_from_the_manifest_stays_on_the_file():
    with pytest.raises(PipelineError) as info, located("t.parquet", {}):
        raise FilterError(None, "bad window", key="mean_window")
    assert info.value.path == "t.parquet"


@pytest.mark.parametrize(("value", "toml"), [("auto", '"auto"'), (True, "true"), (3, "3")])
def test_origin_writes_toml_values(value, toml):
    assert Origin(Path("m.toml"), "k", value).describe() == f"k = {toml}"
