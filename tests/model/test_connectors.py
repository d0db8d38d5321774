"""Connector bodies (model.connectors): derived values against closed forms written here,
the assembly against the composite rigid body, and bad input named by file and key."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from model_builders import SCENARIOS, assert_matches_composite

import model
from model.connectors import Geometry, connector_from_mapping
from model.errors import ParameterError, ScenarioError
from model.joints import Joint
from model.parameters import scenario_with
from model.simulation import integrate, sample_times
from model.system import System

DATA = Path(__file__).resolve().parents[1] / "data" / "connectors"
G = 9.80665
RHO = 1000.0
MODULES = {"A": None, "B": None}
dim = st.floats(0.005, 2.0, allow_nan=False)


def derive(**table):
    """A connector between A and B at their CGs, with ``table``'s geometry."""
    return connector_from_mapping({"a": "A", "b": "B", "r_a": [0, 0, 0], "r_b": [0, 0, 0],
                                   "drag_coefficient": 1.0, **table}, "c", MODULES, "t.toml")


@settings(max_examples=40, deadline=None)
@given(D=dim, L=dim, rho=st.floats(100.0, 20000.0), axis=st.sampled_from("xyz"))
def test_solid_cylinder_inertia(D, L, rho, axis):
    c = derive(shape="cylinder", diameter=D, length=L, axis=axis, density=rho)
    a = D / 2
    m = rho * math.pi * a**2 * L
    k = "xyz".index(axis)
    expected = np.full(3, m * (3 * a**2 + L**2) / 12)
    expected[k] = m * a**2 / 2
    assert c.mass == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(np.diag(c.inertia), expected, rtol=1e-12)
    assert np.count_nonzero(c.inertia - np.diag(np.diag(c.inertia))) == 0
    assert c.weight == pytest.approx(m * G, rel=1e-12)
    assert c.buoyancy == pytest.approx(RHO * G * math.pi * a**2 * L, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(D=dim, ratio=st.floats(0.01, 0.99), L=dim, rho=st.floats(100.0, 20000.0),
       flooded=st.booleans())
def test_hollow_cylinder_inertia_and_buoyancy(D, ratio, L, rho, flooded):
    d = ratio * D
    c = derive(shape="tube", diameter=D, inner_diameter=d, length=L, axis="y", density=rho,
               flooded=flooded)
    a, b = D / 2, d / 2
    m = rho * math.pi * (a**2 - b**2) * L
    water = RHO * math.pi * b**2 * L  # the bore's water, carried when flooded
    i_axial = m * (a**2 + b**2) / 2
    i_trans = m * (3 * (a**2 + b**2) + L**2) / 12
    if flooded:  # a solid water cylinder of radius b across, none about the axis
        i_trans += water * (3 * b**2 + L**2) / 12
    np.testing.assert_allclose(np.diag(c.inertia), [i_trans, i_axial, i_trans], rtol=1e-12)
    assert c.material_mass == pytest.approx(m, rel=1e-12)
    assert c.weight == pytest.approx(m * G, rel=1e-12)
    if flooded:  # only the material displaces; the water moves with it
        assert c.mass == pytest.approx(m + water, rel=1e-12)
        assert c.buoyancy == pytest.approx(RHO * G * math.pi * (a**2 - b**2) * L, rel=1e-12)
        assert c.weight - c.buoyancy == pytest.approx((rho - RHO) * G * math.pi
                                                      * (a**2 - b**2) * L, rel=1e-9, abs=1e-12)
    else:  # sealed: the whole outer volume displaces, nothing inside moves with it
        assert c.mass == pytest.approx(m, rel=1e-12)
        assert c.buoyancy == pytest.approx(RHO * G * math.pi * a**2 * L, rel=1e-12)
    np.testing.assert_array_equal(c.centre_of_buoyancy, 0.0)


def test_a_flooded_tube_floats_less_than_a_sealed_one():
    kw = dict(shape="tube", diameter=0.1, inner_diameter=0.09, length=1.0, axis="x",
              density=2700.0)
    sealed, flooded = derive(**kw), derive(**kw, flooded=True)
    # sealed aluminium tube: outer volume 7.8540e-3 m^3 -> 77.021 N; flooded: 1.4923e-3 -> 14.634 N
    assert sealed.buoyancy == pytest.approx(77.0212, rel=1e-5)
    assert flooded.buoyancy == pytest.approx(14.6340, rel=1e-5)
    assert sealed.weight == flooded.weight


@settings(max_examples=30, deadline=None)
@given(size=st.tuples(dim, dim, dim), rho=st.floats(100.0, 20000.0))
def test_box_inertia(size, rho):
    lx, ly, lz = size
    c = derive(shape="box", size=list(size), density=rho, added_mass=[1.0] * 6,
               end_a=[0, 0, 0], end_b=[0, 0, 0])
    m = rho * lx * ly * lz
    np.testing.assert_allclose(np.diag(c.inertia), [m * (ly**2 + lz**2) / 12,
                                                    m * (lx**2 + lz**2) / 12,
                                                    m * (lx**2 + ly**2) / 12], rtol=1e-12)
    assert c.buoyancy == pytest.approx(RHO * G * lx * ly * lz, rel=1e-12)
    # translational drag over each face: 1/2 rho C_d A
    np.testing.assert_allclose(c.quadratic_damping[:3], [0.5 * RHO * ly * lz, 0.5 * RHO * lx * lz,
                                                         0.5 * RHO * lx * ly], rtol=1e-12)


@settings(max_examples=30, deadline=None)
@given(D=dim, rho=st.floats(100.0, 20000.0))
def test_sphere_inertia_and_added_mass(D, rho):
    c = derive(shape="sphere", diameter=D, density=rho, end_a=[0, 0, 0], end_b=[0, 0, 0])
    r = D / 2
    volume = 4 / 3 * math.pi * r**3
    m = rho * volume
    np.testing.assert_allclose(np.diag(c.inertia), 2 / 5 * m * r**2, rtol=1e-12)
    np.testing.assert_allclose(np.diag(c.added_mass), [RHO * volume / 2] * 3 + [0.0] * 3,
                               rtol=1e-12)
    assert c.buoyancy == pytest.approx(RHO * G * volume, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(D=dim, L=dim, frac=st.floats(0.05, 1.0), axis=st.sampled_from("xyz"),
       cd=st.floats(0.1, 2.0), cf=st.floats(0.0, 0.02))
def test_slender_cylinder_strip_theory(D, L, frac, axis, cd, cf):
    le = frac * L
    c = derive(shape="cylinder", diameter=D, length=L, axis=axis, density=1000.0,
               exposed_length=le, drag_coefficient=cd, skin_friction_coefficient=cf)
    k = "xyz".index(axis)
    a = D / 2
    per_length = RHO * math.pi * a**2  # a circle's 2-D added mass across the axis
    across, along = [j for j in range(3) if j != k], k
    ma = np.diag(c.added_mass)
    np.testing.assert_allclose(ma[across], per_length * le, rtol=1e-12)
    np.testing.assert_allclose(ma[[3 + j for j in across]], per_length * le**3 / 12,
                               rtol=1e-12)
    assert ma[along] == 0.0 and ma[3 + along] == 0.0
    assert np.count_nonzero(c.added_mass - np.diag(ma)) == 0
    dq = c.quadratic_damping
    np.testing.assert_allclose(dq[across], 0.5 * RHO * cd * D * le, rtol=1e-12)
    # int_{-l/2}^{l/2} 1/2 rho C_d D |s| s^2 ds = rho C_d D l^4 / 64
    np.testing.assert_allclose(dq[[3 + j for j in across]], RHO * cd * D * le**4 / 64,
                               rtol=1e-12)
    assert dq[along] == pytest.approx(0.5 * RHO * cf * math.pi * D * le, rel=1e-12, abs=0)
    assert dq[3 + along] == 0.0
    np.testing.assert_allclose(c.linear_damping, 0.16 * dq, rtol=1e-12)


def test_measured_values_replace_derived_ones():
    c = derive(shape="cylinder", diameter=0.02, length=0.6, axis="y", mass_kg=0.5,
               weight_N=4.8, buoyancy_N=0.7, inertia_kgm2=[0.02, 1e-4, 0.021],
               added_mass=[0.1, 0.01, 0.1, 0.002, 0.0, 0.002],
               quadratic_damping={"X_uu": 4.0, "Y_vv": 0.1, "Z_ww": 4.0, "K_pp": 0.01,
                                  "M_qq": 0.0, "N_rr": 0.01},
               linear_damping={"X_u": 0.5, "Y_v": 0.0, "Z_w": 0.5, "K_p": 0.001, "M_q": 0.0,
                               "N_r": 0.001},
               centre_of_buoyancy=[0.0, 0.0, -0.001])
    assert (c.mass, c.weight, c.buoyancy) == (0.5, 4.8, 0.7)
    np.testing.assert_array_equal(np.diag(c.inertia), [0.02, 1e-4, 0.021])
    np.testing.assert_array_equal(np.diag(c.added_mass), [0.1, 0.01, 0.1, 0.002, 0.0, 0.002])
    np.testing.assert_array_equal(c.quadratic_damping, [4.0, 0.1, 4.0, 0.01, 0.0, 0.01])
    np.testing.assert_array_equal(c.linear_damping, [0.5, 0.0, 0.5, 0.001, 0.0, 0.001])
    np.testing.assert_array_equal(c.module.r_b, [0.0, 0.0, -0.001])
    assert set(c.measured) == {"mass", "weight", "buoyancy", "inertia", "added_mass",
                               "quadratic_damping", "linear_damping", "centre_of_buoyancy"}
    # a measured mass keeps the derived (uniform) inertia's shape
    m = derive(shape="cylinder", diameter=0.02, length=0.6, axis="y", mass_kg=0.5)
    assert m.inertia[0, 0] == pytest.approx(0.5 * (3 * 0.01**2 + 0.36) / 12, rel=1e-12)


def test_the_file_places_the_connector_between_the_modules():
    sc = model.load_scenario(DATA / "rod_pair.toml")
    assert list(sc.modules) == ["A", "B", "rod"] and list(sc.connectors) == ["rod"]
    assert [j.name for j in sc.joints] == ["A-rod", "rod-B"]
    assert sc.modules["rod"].thrusters == ()
    s = System(sc).split(System(sc).initial_state())
    # the 0.596 m tube along A's y from A's CG: its centre halfway, B's CG at its far end
    np.testing.assert_allclose(s.p[2], [0.0, 0.298, 1.0], atol=1e-12)
    np.testing.assert_allclose(s.p[1], [0.0, 0.596, 1.0], atol=1e-12)
    np.testing.assert_allclose(s.R[1], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(s.R[2], np.eye(3), atol=1e-12)


def test_scenarios_without_connectors_load_as_before():
    for path in sorted(SCENARIOS.glob("*.toml")):
        sc = model.load_scenario(path)
        assert dict(sc.connectors) == {}
        assert len(sc.modules) == 2 and [j.name for j in sc.joints] == ["rod"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rod_pair.toml", "cylinder_thrust.toml"])
def test_assembly_with_a_connector_equals_the_composite(name):
    """Hydrostatic swing (rod_pair: a flooded tube) and thrust with current
    (cylinder_thrust: a turned solid bar) against one rigid body, to 1e-6."""
    assert_matches_composite(model.load_scenario(DATA / name), 10.0, 1e-6)


@pytest.mark.slow
def test_the_connector_body_changes_the_motion():
    """The composite check would pass for a massless connector too; this pins that the
    body is really there: the same pair on a massless joint moves differently."""
    sc = model.load_scenario(DATA / "rod_pair.toml")
    joint = Joint("rod", "A", "B", np.array([0.0, 0.596, 0.0]), np.zeros(3),
                  sc.joints[1].q_rel)
    bare = dataclasses.replace(sc, modules={k: sc.modules[k] for k in ("A", "B")},
                               joints=(joint,), connectors={})
    t = sample_times(5.0, 5.0)
    with_rod, without = integrate(System(sc), t).y, integrate(System(bare), t).y
    np.testing.assert_allclose(with_rod[0, :6], without[0, :6], atol=1e-12)  # same start
    # the rod's net weight (4.5 N) sinks the neutral pair: metres apart in 5 s
    assert with_rod[-1, 2] - without[-1, 2] > 1.0


# --------------------------------------------------------------------------- bad input

GOOD = """duration = 1.0
rate = 10.0
[modules.A]
params = "{v}"
[modules.B]
params = "{v}"
[initial.A]
position = [0.0, 0.0, 1.0]
rpy_deg = [0.0, 0.0, 0.0]
[connectors.rod]
a = "A"
b = "B"
r_a = [0.0, 0.0, 0.0]
r_b = [0.0, 0.0, 0.0]
drag_coefficient = 1.2
"""
TUBE = 'shape = "tube"\naxis = "y"\nlength = 0.6\ndiameter = 0.02\ninner_diameter = 0.016\n'


def _load(tmp_path, body: str, extra: str = ""):
    path = tmp_path / "bad.toml"
    vehicle = SCENARIOS / "vehicles" / "hydrostatic.toml"
    path.write_text(GOOD.format(v=vehicle) + body + extra)
    return path, model.load_scenario(path)


def test_the_good_table_loads(tmp_path):
    _, sc = _load(tmp_path, TUBE + "density = 7850.0\n")
    assert "rod" in sc.connectors


@pytest.mark.parametrize(("body", "key"), [
    (TUBE.replace('"tube"', '"cone"') + "density = 7850.0\n", "connectors.rod.shape"),
    (TUBE.replace("0.6", "0.0") + "density = 7850.0\n", "connectors.rod.length"),
    (TUBE.replace("diameter = 0.02", "diameter = -0.02") + "density = 7850.0\n",
     "connectors.rod.diameter"),
    (TUBE + "density = 0.0\n", "connectors.rod.density"),
    (TUBE + "density = -7850.0\n", "connectors.rod.density"),
    (TUBE.replace("0.016", "0.02") + "density = 7850.0\n", "connectors.rod.inner_diameter"),
    (TUBE.replace("0.016", "0.03") + "density = 7850.0\n", "connectors.rod.inner_diameter"),
    ('shape = "box"\nsize = [0.1, 0.0, 0.1]\ndensity = 1000.0\n', "connectors.rod.size"),
    ('shape = "sphere"\ndiameter = 0.0\ndensity = 1000.0\n', "connectors.rod.diameter"),
    (TUBE + "mass_kg = 0.0\n", "connectors.rod.mass_kg"),
    (TUBE, "density"),
    (TUBE + "density = 7850.0\nexposed_length = 0.7\n", "connectors.rod.exposed_length"),
    (TUBE + "density = 7850.0\ncolour = 1\n", "colour"),
    ('shape = "box"\nsize = [0.1, 0.1, 0.1]\ndensity = 1000.0\nend_a = [0, 0, 0]\n'
     'end_b = [0, 0, 0]\n', "added_mass"),
    ('shape = "sphere"\ndiameter = 0.1\ndensity = 1000.0\n', "end_a"),
])
def test_bad_geometry_names_file_and_key(tmp_path, body, key):
    with pytest.raises(ScenarioError) as err:
        _load(tmp_path, body)
    assert str(tmp_path / "bad.toml") in str(err.value)
    assert key in err.value.message, err.value.message


def test_an_unknown_module_is_named(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace('a = "A"', 'a = "C"').format(
        v=SCENARIOS / "vehicles" / "hydrostatic.toml") + TUBE + "density = 7850.0\n")
    with pytest.raises(ScenarioError) as err:
        model.load_scenario(path)
    assert "connectors.rod.a" in err.value.message and "'C'" in err.value.message
    assert str(path) in str(err.value)


def test_a_connector_replaces_the_joint_and_its_name_is_free(tmp_path):
    joint = ('\n[[joints]]\na = "A"\nb = "B"\nr_a = [0.0, 0.596, 0.0]\n'
             'r_b = [0.0, 0.0, 0.0]\nrpy_rel_deg = [0.0, 0.0, 0.0]\n')
    with pytest.raises(ScenarioError, match="connector replaces the joint"):
        _load(tmp_path, TUBE + "density = 7850.0\n", joint)
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace("[connectors.rod]", "[connectors.A]").format(
        v=SCENARIOS / "vehicles" / "hydrostatic.toml") + TUBE + "density = 7850.0\n")
    with pytest.raises(ScenarioError, match=r"connectors\.A has the name of a module"):
        model.load_scenario(path)


@pytest.mark.parametrize("kwargs", [
    dict(shape="cone", diameter=0.1, length=1.0),
    dict(shape="cylinder", diameter=0.0, length=1.0),
    dict(shape="cylinder", diameter=0.1, length=-1.0),
    dict(shape="tube", diameter=0.1, inner_diameter=0.1, length=1.0),
    dict(shape="box", size=(0.1, 0.0, 0.1)),
    dict(shape="sphere", diameter=math.nan),
    dict(shape="cylinder", diameter=0.1, length=1.0, axis=3),
])
def test_geometry_refuses_what_is_not_a_body(kwargs):
    with pytest.raises(ParameterError):
        Geometry(**kwargs)


def test_a_connector_parameter_is_set_by_name_like_a_module_one():
    """The connector is a module named after it, so scenario_with reaches its parameters
    (``rod.quadratic_damping.X_uu``) and leaves the modules alone."""
    sc = model.load_scenario(DATA / "rod_pair.toml")
    changed = scenario_with(sc, {"rod.quadratic_damping.X_uu": 2.0, "rod.mass": 0.7})
    assert changed.modules["rod"].quadratic_damping[0] == 2.0
    assert changed.modules["rod"].mass == 0.7
    assert changed.modules["A"] is sc.modules["A"] or np.array_equal(
        changed.modules["A"].M, sc.modules["A"].M)
    assert list(changed.connectors) == ["rod"]
