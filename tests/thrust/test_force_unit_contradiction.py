"""A unit stated in a force column's name against the declared unit
(:func:`pipeline.core.forceunits.unit_contradiction`), the names that must not trip it, and
the fit's plausibility rules (:mod:`pipeline.thrust.plausibility`) at their thresholds."""

from __future__ import annotations

import pytest

from pipeline.core.errors import IngestError
from pipeline.core.forceunits import G0, force_unit_from_name, unit_contradiction, unit_note
from pipeline.core.manifest import LoadCellCalibration
from pipeline.ingest.loadcell import check_cell_units
from pipeline.thrust.plausibility import (
    MAX_THRUST_TO_WEIGHT,
    MIN_PEAK_TO_NOISE,
    peak_thrust_n,
    plausibility,
)


def _check(column: str, declared: str) -> str | None:
    return unit_contradiction([column], declared, f'units = "{declared}"',
                              'set units = "{unit}"')


@pytest.mark.parametrize(("column", "stated"), [
    ("weight[g]", "gf"), ("thrust (kgf)", "kgf"), ("Thrust (kg)", "kgf"), ("F_lbf", "lbf"),
    ("load [mN]", "mN"), ("thrust_mN", "mN"), ("Force (ozf)", "ozf"), ("cell1_g", "gf"),
    ("thrust lbs", "lbf"), ("Thrust [gf] (filtered)", "gf"),
])
def test_a_name_stating_another_unit_than_n_is_refused_naming_both(column, stated):
    message = _check(column, "N")
    assert message is not None and repr(column) in message, message
    assert f"({stated})" in message and 'units = "N" declares newtons' in message
    assert f'set units = "{stated}"' in message  # the remedy with the stated unit


@pytest.mark.parametrize(("column", "declared"), [
    ("force_N", "gf"), ("Thrust (N)", "kgf"), ("thrust_newtons", "lbf"), ("Force [N]", "mN"),
])
def test_newtons_in_the_name_against_another_declared_unit_is_refused(column, declared):
    message = _check(column, declared)
    assert message is not None and "states newtons (N)" in message, message


@pytest.mark.parametrize(("column", "declared"), [
    ("force_N", "N"), ("weight[g]", "gf"), ("Thrust (kgf)", "kgf"), ("F_lbf", "lbf"),
    ("load [mN]", "mN"), ("Thrust (Kg f)", "kgf"),
])
def test_a_name_stating_the_declared_unit_is_fine(column, declared):
    assert _check(column, declared) is None


@pytest.mark.parametrize("column", [
    # units of other quantities, and indices
    "time_s", "t", "pwm_us", "ESC signal (µs)", "cell_1", "cell_2", "thrust_1", "rpm1",
    "vbat[V]", "i[A]", "p[W]", "Current (A)", "Vibration",
    # torque: N in N·m / Nm / N.m is not a force unit
    "torque_Nm", "Torque (N·m)", "Torque (N⋅m)", "Torque [Nm]", "Nm", "torque_N_m",
    # N as a word or a count, not a unit
    "N", "N_samples", "cell_N_raw", "N thrust", "thrust (N samples)", "Number",
    # no unit at all; MN (meganewtons) is no load cell's, not mN
    "thrust", "load", "weight", "Force", "thrust_MN", "Force [MN]",
])
def test_names_stating_no_force_unit_never_trip_the_check(column):
    assert force_unit_from_name(column) is None, column
    for declared in ("N", "gf", "kgf"):
        assert _check(column, declared) is None


def test_raw_counts_are_never_contradicted():
    # counts are scaled by the user's own factor: a name's unit is what the factor gives
    assert _check("weight[g]", "counts") is None
    cal = LoadCellCalibration(cells=("weight[g]",), units="counts", scale=(0.001,))
    check_cell_units(cal, "log.csv")


def test_every_cell_is_checked_and_the_error_names_the_file():
    cal = LoadCellCalibration(cells=("cell_1", "cell_2[g]", "cell_3"), units="N")
    with pytest.raises(IngestError) as info:
        check_cell_units(cal, "rig.csv", 'loadcell.units = "N"')
    assert "rig.csv" in str(info.value) and "'cell_2[g]'" in info.value.message
    assert 'loadcell.units = "N" declares newtons' in info.value.message


def test_the_note_says_what_was_assumed():
    assert "the unit its name states" in unit_note(["weight[g]"], "gf", "loadcell.units")
    note = unit_note(["load"], "N", "loadcell.units")
    assert "newtons (N), the default" in note and "loadcell.units is not set" in note
    assert unit_note(["weight[g]"], "N", "loadcell.units") is None  # a contradiction instead
    assert unit_note(["cell_1"], "counts", "loadcell.units") is None


# --- plausibility ---------------------------------------------------------------------------


def _doc(k_q: float, std: float | None = None) -> dict:
    """A quadratic forward curve f = K_Q n^2 over 1500..1700 us (peak K_Q 200^2)."""
    plateaus = [] if std is None else [{"pwm": 1500.0 + 50 * i, "mean": 0.0, "std": std}
                                       for i in range(5)]
    return {"K_L": 0.0, "K_Q": k_q, "neutral_pwm": 1500.0, "deadband": 0.0,
            "pwm_range": [1500.0, 1700.0], "plateaus": plateaus, "loadcell": {"units": "N"}}


def test_peak_is_the_largest_fitted_thrust_over_the_fitted_commands():
    assert peak_thrust_n(_doc(1e-4)) == pytest.approx(4.0)  # 1e-4 N/us^2 x 200^2 us^2
    # both branches: a reverse curve stronger than the forward one sets the peak
    doc = {**_doc(1e-4), "pwm_range": [1300.0, 1700.0],
           "reverse": {"K_L": 0.0, "K_Q": 2e-4}}
    assert peak_thrust_n(doc) == pytest.approx(8.0)


@pytest.mark.parametrize(("ratio", "warns"), [(0.5, False), (0.98, False), (1.02, True),
                                              (102.0, True)])
def test_thrust_beyond_ten_times_the_vehicles_weight_warns(ratio, warns):
    mass = 4.0 / (ratio * MAX_THRUST_TO_WEIGHT * G0)  # peak 4 N = ratio x the threshold
    check = plausibility(_doc(1e-4), mass)
    assert check.weight_n == pytest.approx(mass * G0)
    assert bool(check.warnings) is warns, check
    if warns:
        assert "times the vehicle's weight" in check.warnings[0]
        assert "the force was read in N" in check.warnings[0]


def test_no_vehicle_mass_no_weight_check():
    check = plausibility(_doc(1e3), None)  # 4e7 N, but nothing to hold it against
    assert check.weight_n is None and check.warnings == ()


@pytest.mark.parametrize(("ratio", "warns"), [(0.3, True), (0.98, True), (1.02, False),
                                              (100.0, False)])
def test_peak_below_three_times_the_plateau_noise_warns(ratio, warns):
    std = 4.0 / (ratio * MIN_PEAK_TO_NOISE)  # peak 4 N = ratio x the threshold
    check = plausibility(_doc(1e-4, std), None)
    assert check.noise_n == pytest.approx(std)
    assert bool(check.warnings) is warns, check
    if warns:
        assert "drawn through noise" in check.warnings[0]


def test_the_thresholds_are_in_the_document():
    block = plausibility(_doc(1e-4, 0.01), 1.0).as_dict()
    assert block["max_thrust_to_weight"] == 10.0 and block["min_peak_to_noise"] == 3.0
    assert block["peak_n"] == pytest.approx(4.0) and block["warnings"] == []
