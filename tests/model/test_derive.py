"""The Section IV damping rules: closed forms, the damping ratio in a simulated free decay,
units, and monotonicity over positive inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from model_builders import SCENARIOS

import model
from model import InitialState, Scenario
from model.derive import (
    UNITS,
    DragInputs,
    RotationInputs,
    derive_damping,
    restoring_stiffness,
    sphere_area,
)
from model.errors import ParameterError
from model.params import SNAME_LINEAR, SNAME_QUADRATIC
from model.rotation import quat_from_rpy


def _vehicle(name: str) -> model.ModuleParams:
    return model.load_module(SCENARIOS / "vehicles" / f"{name}.toml")


def _derive(p, cd=(0.47, 0.47, 0.47), area=(0.05, 0.05, 0.05), rho=1000.0, xi=(0.05, 0.05),
            quad=(0.0082, 0.05, 0.108)):
    return derive_damping(p, DragInputs(cd=cd, area_m2=area, rho_kg_m3=rho),
                          RotationInputs(xi=xi, quadratic=quad))


def test_sphere_closed_form():
    r, rho, cd = 0.15, 1025.0, 0.47
    area = math.pi * r**2
    d = _derive(_vehicle("standard"), cd=(cd,) * 3, area=(area,) * 3, rho=rho)
    for name in ("X_uu", "Y_vv", "Z_ww"):
        assert d[name].value == pytest.approx(0.5 * rho * cd * math.pi * r**2, rel=1e-14)
        assert d[name].rule == "eq. 28"
    for lin, quad in zip(SNAME_LINEAR[:3], SNAME_QUADRATIC[:3], strict=True):
        assert d[lin].value == pytest.approx(0.16 * d[quad].value, rel=1e-14)
        assert d[lin].rule == "eq. 29"


def test_sphere_area_of_displaced_volume():
    p = _vehicle("hydrostatic")  # neutrally buoyant 14 kg: V = 0.014 m^3
    r = (3 * 0.014 / (4 * math.pi)) ** (1 / 3)
    assert sphere_area(p) == pytest.approx(math.pi * r**2, rel=1e-12)


def test_rotational_rules_and_table_iii():
    p = _vehicle("standard")
    d = _derive(p)
    k = 14.3 * 9.80665 * 0.0114  # B BG, N m/rad
    assert restoring_stiffness(p) == pytest.approx((k, k), rel=1e-12)
    assert d["K_p"].value == pytest.approx(2 * 0.05 * math.sqrt(k * (0.13 + 0.0074)), rel=1e-12)
    assert d["M_q"].value == pytest.approx(2 * 0.05 * math.sqrt(k * (0.16 + 0.0317)), rel=1e-12)
    assert d["N_r"].value == pytest.approx(d["K_p"].value / 0.0082 * 0.108, rel=1e-12)
    assert [d[n].rule for n in ("K_p", "M_q", "N_r", "K_pp")] == ["eq. 30", "eq. 30",
                                                                  "eq. 32", "input"]
    # xi = 0.05 gives Table III's K_p = 0.05 within 7 %
    assert d["K_p"].value == pytest.approx(0.05, rel=0.07)


def test_units_are_dimensionally_consistent():
    """D_L v and D_Q v^2 are forces (N) or moments (N m) for v in m/s or rad/s."""
    force = {"N s/m": "N", "N s^2/m^2": "N", "N m s/rad": "N m", "N m s^2/rad^2": "N m"}
    d = _derive(_vehicle("standard"))
    assert [c.name for c in d.coefficients] == [*SNAME_LINEAR, *SNAME_QUADRATIC]
    for c in d.coefficients:
        assert c.unit == UNITS[c.name]
        assert force[c.unit] == ("N" if c.name[0] in "XYZ" else "N m")


# (mass, length, time) exponents of the coefficients' units (rad is 1)
DIMENSIONS = {"N s/m": (1, 0, -1), "N m s/rad": (1, 2, -1), "N s^2/m^2": (1, -1, 0),
              "N m s^2/rad^2": (1, 2, 0)}


@pytest.mark.parametrize(("a", "b", "c"), [(1e3, 1.0, 1.0), (1.0, 0.01, 1.0), (1.0, 1.0, 60.0),
                                           (0.3, 7.0, 0.2)])
def test_rules_are_dimensionally_homogeneous(a, b, c):
    """Every input in new units (a kg, b m, c s) gives every coefficient in those units:
    a quantity of dimension M^i L^j T^k has the value x a^-i b^-j c^-k."""

    def f(i, j, k):
        return a**-i * b**-j * c**-k

    p = _vehicle("standard")
    added = np.diag(p.added_mass).copy()
    added[:3] *= f(1, 0, 0)
    added[3:] *= f(1, 2, 0)
    q = dataclasses.replace(p, mass=p.mass * f(1, 0, 0), inertia=p.inertia * f(1, 2, 0),
                            added_mass=np.diag(added), r_g=p.r_g * f(0, 1, 0),
                            r_b=p.r_b * f(0, 1, 0), weight=p.weight * f(1, 1, -2),
                            buoyancy=p.buoyancy * f(1, 1, -2), thrusters=())
    cd, area, rho, speed, xi, quad = (0.4, 0.5, 0.6), 0.05, 1000.0, 0.16, (0.05, 0.08), (
        0.0082, 0.05, 0.108)
    si = derive_damping(p, DragInputs(cd, (area,) * 3, rho, speed), RotationInputs(xi, quad))
    new = derive_damping(q, DragInputs(cd, (area * f(0, 2, 0),) * 3, rho * f(1, -3, 0),
                                       speed * f(0, 1, -1)),
                         RotationInputs(xi, tuple(v * f(1, 2, 0) for v in quad)))
    for coef in si.coefficients:
        expected = coef.value * f(*DIMENSIONS[coef.unit])
        assert new[coef.name].value == pytest.approx(expected, rel=1e-12)


def _log_decrement(t: np.ndarray, x: np.ndarray) -> float:
    """Mean log decrement over the positive peaks (parabolic peak interpolation)."""
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    a, b, c = x[i - 1], x[i], x[i + 1]
    peaks = b - 0.25 * (a - c) ** 2 / (a - 2 * b + c)
    assert len(peaks) >= 4
    return float(np.log(peaks[0] / peaks[-1]) / (len(peaks) - 1))


@pytest.mark.parametrize(("vehicle", "xi"), [("standard", 0.05), ("hydrostatic", 0.1)])
def test_free_decay_has_the_damping_ratio(vehicle, xi):
    """Roll free decay of the single module with the derived K_p (no quadratic damping,
    1e-3 rad): the log decrement is 2 pi xi / sqrt(1 - xi^2) within 1 % (measured: 1e-6)."""
    p = _vehicle(vehicle)
    d = _derive(p, xi=(xi, xi))
    p = dataclasses.replace(d.applied_to(p), quadratic_damping=np.zeros(6))
    sc = Scenario(modules={"A": p}, joints=(),
                  initial={"A": InitialState([0, 0, 1.0], quat_from_rpy(1e-3, 0.0, 0.0))},
                  duration=12.0, rate=200.0)
    table = model.simulate(sc)
    delta = _log_decrement(table["t"].to_numpy(), table["A.roll"].to_numpy())
    expected = 2 * math.pi * xi / math.sqrt(1 - xi**2)
    assert delta == pytest.approx(expected, rel=1e-3)


def test_no_restoring_stiffness_is_an_error():
    p = dataclasses.replace(_vehicle("standard"), r_b=np.zeros(3))
    with pytest.raises(ParameterError, match="restoring stiffness"):
        _derive(p)
    d = derive_damping(p, DragInputs(cd=(1, 1, 1), area_m2=(1, 1, 1)),
                       RotationInputs(xi=(0.05, 0.05), quadratic=(1, 1, 1), stiffness=(2, 2)))
    assert d["K_p"].value == pytest.approx(2 * 0.05 * math.sqrt(2 * (0.13 + 0.0074)))


@pytest.mark.parametrize("bad", [
    {"cd": (0.0, 1, 1)}, {"area_m2": (1, -1, 1)}, {"rho_kg_m3": float("nan")},
    {"cd": (1, 1)}])
def test_bad_drag_inputs(bad):
    kw = {"cd": (1, 1, 1), "area_m2": (1, 1, 1), **bad}
    with pytest.raises(ParameterError):
        DragInputs(**kw)


@pytest.mark.parametrize("bad", [{"xi": (0.0, 0.1)}, {"xi": (1.0, 0.1)},
                                 {"quadratic": (0, 1, 1)}, {"stiffness": (1.0, -1.0)}])
def test_bad_rotation_inputs(bad):
    kw = {"xi": (0.05, 0.05), "quadratic": (1, 1, 1), **bad}
    with pytest.raises(ParameterError):
        RotationInputs(**kw)


pos = st.floats(0.01, 10.0)
factor = st.floats(1.01, 10.0)


@settings(max_examples=60, deadline=None)
@given(cd=pos, rho=st.floats(500, 1500), area=pos, xi=st.floats(0.005, 0.5), f=factor,
       which=st.sampled_from(["cd", "rho", "area", "xi"]))
def test_monotonic_in_each_input(cd, rho, area, xi, f, which):
    p = _vehicle("standard")
    base = {"cd": cd, "rho": rho, "area": area, "xi": xi}
    more = {**base, which: base[which] * f}
    if which == "xi" and more["xi"] >= 1:
        more["xi"] = 0.999

    def run(v):
        return _derive(p, cd=(v["cd"],) * 3, area=(v["area"],) * 3, rho=v["rho"],
                       xi=(v["xi"],) * 2)

    lo, hi = run(base), run(more)
    assert np.all(lo.linear > 0) and np.all(lo.quadratic > 0)
    moved = ["K_p", "M_q", "N_r"] if which == "xi" else ["X_u", "Y_v", "Z_w", "X_uu", "Y_vv",
                                                         "Z_ww"]
    for c in lo.coefficients:
        if c.name in moved:
            assert hi[c.name].value > c.value
        else:
            assert hi[c.name].value == c.value
