"""A fit document drives the model's thruster exactly as the thrust stage evaluates it."""

from __future__ import annotations

import numpy as np
import pytest
from thrust_data import t200_points

from model import ThrustCurve
from pipeline.thrust import FitOptions, ThrustPoints, fit_calibration
from pipeline.thrust.document import curve_from_document, fit_document


@pytest.mark.parametrize("reverse", ["joint", "separate"])
@pytest.mark.parametrize("form", ["shifted", "zeroed"])
def test_model_curve_equals_the_fitted_curve_with_a_deadband(reverse, form):
    pwm, force = t200_points(16)
    cal = fit_calibration(ThrustPoints(pwm, force),
                          FitOptions(deadband_us="auto", reverse=reverse, deadband_form=form))
    doc = fit_document(cal)
    assert doc["deadband"] > 20  # the T200's zero-force band
    grid = np.linspace(1100, 1900, 801)
    np.testing.assert_allclose(ThrustCurve.from_fit(doc).thrust(grid),
                               curve_from_document(doc, grid), rtol=1e-12, atol=1e-12)


def test_shifted_form_is_continuous_at_the_deadband_edge():
    c = ThrustCurve(K_L=0.03, K_Q=2.5e-4, deadband=25.0, deadband_form="shifted")
    assert c.thrust(1525.0) == 0.0
    assert abs(c.thrust(1525.0 + 1e-6)) < 1e-7
    assert c.thrust(1600.0) == pytest.approx(0.03 * 75 + 2.5e-4 * 75**2)
