"""Connector bodies: a passive part between two modules, derived from its geometry.

A ``[connectors.NAME]`` table of a scenario (docs/connectors.md, docs/formats.md) describes
a rod, tube, box or sphere fixed between modules ``a`` and ``b``. Its mass, inertia about
the CG, weight, buoyancy, added mass (strip theory for the slender shapes) and quadratic
drag over the exposed length are derived here; any of them can be replaced by a measured
value. The connector becomes one more model module with no thrusters, rigidly joined to
both modules, so the Udwadia-Kalaba system simulates it as one more body.

The connector's frame has its origin at the CG (the centroid: uniform material) and is
aligned with module ``a``'s frame unless ``rpy_deg`` turns it; a cylinder's or tube's axis is
one of its frame axes (``axis``). SI units throughout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from model.errors import ModelError, ParameterError, ScenarioError
from model.joints import Joint
from model.params import G_STANDARD, SNAME_LINEAR, SNAME_QUADRATIC, ModuleParams
from model.rotation import quat_conjugate, quat_from_rpy, quat_multiply
from model.scenario import _attitude, _check_keys, _matrix, _number, _sname, _vector

Array = NDArray[np.float64]
SHAPES = ("cylinder", "tube", "box", "sphere")
AXES = ("x", "y", "z")
RHO_WATER = 1000.0  # kg/m^3, the default water density
LINEAR_SPEED = 0.16  # m/s, eq. 29: D_L = 0.16 m/s * D_Q

COMMON_KEYS = {
    "description", "shape", "a", "b", "r_a", "r_b", "end_a", "end_b", "rpy_deg",
    "rpy_rel_deg", "q_rel", "density", "mass_kg", "drag_coefficient", "water_density",
    "linear_speed", "weight_N", "buoyancy_N", "inertia_kgm2", "added_mass",
    "linear_damping", "quadratic_damping", "centre_of_buoyancy",
}
SHAPE_KEYS = {
    "cylinder": {"diameter", "length", "axis", "exposed_length", "skin_friction_coefficient"},
    "tube": {"diameter", "inner_diameter", "length", "axis", "exposed_length",
             "skin_friction_coefficient", "flooded"},
    "box": {"size"},
    "sphere": {"diameter"},
}
# the keys each shape's geometry needs
SHAPE_REQUIRED = {"cylinder": ("diameter", "length", "axis"),
                  "tube": ("diameter", "inner_diameter", "length", "axis"),
                  "box": ("size",), "sphere": ("diameter",)}


@dataclass(frozen=True)
class Geometry:
    """A connector's shape and dimensions, m.

    Attributes:
        shape: ``cylinder`` (solid), ``tube`` (hollow cylinder), ``box`` or ``sphere``.
        diameter: outer diameter (cylinder, tube, sphere).
        inner_diameter: a tube's bore (< diameter); 0 otherwise.
        length: a cylinder's or tube's length along ``axis``.
        axis: 0, 1, 2: the cylinder's or tube's axis in the connector frame (x, y, z).
        size: a box's edges along x, y, z.
    """

    shape: str
    diameter: float = 0.0
    inner_diameter: float = 0.0
    length: float = 0.0
    axis: int = 1
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        owner = f"{self.shape} connector"
        if self.shape not in SHAPES:
            raise ParameterError("connector", f"shape must be one of {SHAPES}, got {self.shape!r}")
        dims: dict[str, Any] = {"diameter": self.diameter, "length": self.length}
        if self.shape in ("box", "sphere"):
            dims = {"size": self.size} if self.shape == "box" else {"diameter": self.diameter}
        for key, value in dims.items():
            for v in np.atleast_1d(value):
                if not (math.isfinite(v) and v > 0):
                    raise ParameterError(owner, f"{key} must be > 0 m, got {value}")
        if self.shape == "tube" and not 0 < self.inner_diameter < self.diameter:
            raise ParameterError(owner, f"inner_diameter (the bore) must be > 0 and below the "
                                 f"diameter {self.diameter:g} m, got {self.inner_diameter:g}")
        if self.axis not in (0, 1, 2):
            raise ParameterError(owner, f"axis must be 0, 1 or 2, got {self.axis}")

    @property
    def slender(self) -> bool:
        """A cylinder or tube (strip theory along its axis)."""
        return self.shape in ("cylinder", "tube")

    @property
    def outer_volume(self) -> float:
        """The volume inside the outer surface, m^3 (what a sealed part displaces)."""
        if self.slender:
            return math.pi * self.diameter**2 / 4 * self.length
        if self.shape == "box":
            return float(np.prod(self.size))
        return math.pi * self.diameter**3 / 6

    @property
    def bore_volume(self) -> float:
        """A tube's bore volume, m^3 (0 for the solid shapes)."""
        return math.pi * self.inner_diameter**2 / 4 * self.length if self.shape == "tube" else 0.0

    @property
    def material_volume(self) -> float:
        """The material's volume, m^3."""
        return self.outer_volume - self.bore_volume

    def unit_inertia(self) -> Array:
        """Inertia per kg of uniform material about the centroid, frame axes, m^2 (3,).

        Cylinder/tube (a, b outer/inner radius, L length): axial (a^2 + b^2)/2, transverse
        (3 (a^2 + b^2) + L^2)/12; box: (l_j^2 + l_k^2)/12; sphere: 2 r^2/5.
        """
        if self.slender:
            a2 = (self.diameter / 2) ** 2 + (self.inner_diameter / 2) ** 2
            out = np.full(3, (3 * a2 + self.length**2) / 12)
            out[self.axis] = a2 / 2
            return out
        if self.shape == "box":
            sq = np.square(self.size)
            box: NDArray[np.float64] = np.array([sq[1] + sq[2], sq[0] + sq[2],
                                                 sq[0] + sq[1]]) / 12
            return box
        return np.full(3, 0.4 * (self.diameter / 2) ** 2)

    def slug_unit_inertia(self) -> Array:
        """Inertia per kg of the water filling a tube's bore, m^2 (3,): a solid cylinder of
        the bore's radius about its transverse axes, nothing about the axis (inviscid water
        does not spin with the tube)."""
        out = np.full(3, (3 * (self.inner_diameter / 2) ** 2 + self.length**2) / 12)
        out[self.axis] = 0.0
        return out


def strip_added_mass(diameter: float, exposed_length: float, axis: int,
                     rho: float = RHO_WATER) -> Array:
    """Diagonal added mass of a slender cylinder by strip theory (6,), kg and kg m^2.

    Each section moving across the axis carries a circle's 2-D added mass rho pi a^2 per unit
    length (a = D/2); along the axis a slender body carries none. Integrated over the exposed
    length l centred on the CG: rho pi a^2 l across, rho pi a^2 l^3/12 for rotation about the
    transverse axes, 0 about the axis (Newman 1977, sec. 4.13 and 7.2).
    """
    per_length = rho * math.pi * (diameter / 2) ** 2
    out = np.zeros(6)
    for j in range(3):
        if j != axis:
            out[j] = per_length * exposed_length
            out[3 + j] = per_length * exposed_length**3 / 12
    return out


def sphere_added_mass(diameter: float, rho: float = RHO_WATER) -> Array:
    """A sphere's added mass (6,): half the displaced mass in every translation, none in
    rotation (potential flow; Newman 1977, sec. 4.13)."""
    m = 0.5 * rho * math.pi * diameter**3 / 6
    return np.array([m, m, m, 0.0, 0.0, 0.0])


def slender_drag(diameter: float, exposed_length: float, axis: int, cd: float,
                 cf: float = 0.0, rho: float = RHO_WATER) -> Array:
    """Quadratic damping magnitudes (6,) of a slender cylinder over its exposed length l.

    Across the axis 1/2 rho C_d D l (eq. 28 with the projected area D l); along it the skin
    friction 1/2 rho C_f pi D l; rotation about a transverse axis through the centre
    1/2 rho C_d D * 2 int_0^{l/2} s^3 ds = rho C_d D (l/2)^4 / 4; none about the axis.
    """
    out = np.zeros(6)
    for j in range(3):
        if j == axis:
            out[j] = 0.5 * rho * cf * math.pi * diameter * exposed_length
        else:
            out[j] = 0.5 * rho * cd * diameter * exposed_length
            out[3 + j] = rho * cd * diameter * (exposed_length / 2) ** 4 / 4
    return out


def bluff_drag(geometry: Geometry, cd: float, rho: float = RHO_WATER) -> Array:
    """Translational quadratic damping 1/2 rho C_d A of a box (A: the face normal to the
    motion) or a sphere (A = pi D^2/4) (6,); no rotational drag is derived for them."""
    if geometry.shape == "sphere":
        area = np.full(3, math.pi * geometry.diameter**2 / 4)
    else:
        lx, ly, lz = geometry.size
        area = np.array([ly * lz, lx * lz, lx * ly])
    return np.concatenate([0.5 * rho * cd * area, np.zeros(3)])


@dataclass(frozen=True, eq=False)
class ConnectorBody:
    """A connector's derived (or measured) rigid body and how it is fixed.

    Attributes:
        name: connector name (its module's name in the simulation).
        a, b: the modules it joins.
        geometry: its shape.
        mass: rigid-body mass, kg (material plus the water carried in a flooded bore).
        material_mass: the part's own mass, kg.
        entrained_water: water in a flooded bore moving with it, kg.
        inertia: about the CG, connector frame, kg m^2 (3, 3).
        weight, buoyancy: N. centre_of_buoyancy: from the CG, connector frame, m.
        added_mass: (6, 6). linear_damping, quadratic_damping: SNAME magnitudes (6,).
        joint_a, joint_b: the rigid joints a-connector and connector-b.
        measured: the quantities given as measured values instead of derived.
    """

    name: str
    a: str
    b: str
    geometry: Geometry
    mass: float
    material_mass: float
    entrained_water: float
    inertia: Array
    weight: float
    buoyancy: float
    centre_of_buoyancy: Array
    added_mass: Array
    linear_damping: Array
    quadratic_damping: Array
    joint_a: Joint
    joint_b: Joint
    measured: tuple[str, ...] = ()
    module: ModuleParams = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "module", ModuleParams(
            mass=self.mass, inertia=self.inertia, added_mass=self.added_mass,
            linear_damping=self.linear_damping, quadratic_damping=self.quadratic_damping,
            r_g=np.zeros(3), r_b=self.centre_of_buoyancy, weight=self.weight,
            buoyancy=self.buoyancy, name=self.name))


# --------------------------------------------------------------------------- the file


def _positive(path: Path, where: str, value: Any, unit: str) -> float:
    v = _number(path, where, value)
    if not v > 0:
        raise ScenarioError(path, f"{where} must be > 0 {unit}, got {v:g}")
    return v


def _geometry(path: Path, where: str, table: Mapping[str, Any]) -> Geometry:
    shape = table["shape"]
    if shape not in SHAPES:
        raise ScenarioError(path, f"{where}.shape must be one of {', '.join(SHAPES)}, "
                                  f"got {shape!r}")
    _check_keys(path, where, table, COMMON_KEYS | SHAPE_KEYS[shape], SHAPE_REQUIRED[shape])
    if shape == "box":
        size = _vector(path, f"{where}.size", table["size"], 3)
        for v in size:
            if not v > 0:
                raise ScenarioError(path, f"{where}.size must be > 0 m, got {size.tolist()}")
        return Geometry("box", size=(float(size[0]), float(size[1]), float(size[2])))
    diameter = _positive(path, f"{where}.diameter", table["diameter"], "m")
    if shape == "sphere":
        return Geometry("sphere", diameter=diameter)
    length = _positive(path, f"{where}.length", table["length"], "m")
    if table["axis"] not in AXES:
        raise ScenarioError(path, f"{where}.axis must be one of {', '.join(AXES)}, "
                                  f"got {table['axis']!r}")
    inner = 0.0
    if shape == "tube":
        inner = _positive(path, f"{where}.inner_diameter", table["inner_diameter"], "m")
        if inner >= diameter:
            raise ScenarioError(path, f"{where}.inner_diameter (the bore) must be below the "
                                      f"diameter {diameter:g} m, got {inner:g}")
    return Geometry(shape, diameter=diameter, inner_diameter=inner, length=length,
                    axis=AXES.index(table["axis"]))


def connector_from_mapping(table: Mapping[str, Any], name: str, modules: Mapping[str, Any],
                           path: str | Path = "<scenario>") -> ConnectorBody:
    """Derive one connector from its parsed ``[connectors.NAME]`` table.

    ``modules`` are the scenario's modules (the ends must be among them). Every error names
    the file and the key.
    """
    path = Path(path)
    where = f"connectors.{name}"
    _check_keys(path, where, table, COMMON_KEYS | set().union(*SHAPE_KEYS.values()),
                ("shape", "a", "b", "r_a", "r_b"))
    geo = _geometry(path, where, table)
    for end in ("a", "b"):
        if table[end] not in modules:
            raise ScenarioError(path, f"{where}.{end} names module {table[end]!r}, which is "
                                f"not in the scenario; use one of {', '.join(modules)}")
    a, b = str(table["a"]), str(table["b"])
    if a == b:
        raise ScenarioError(path, f"{where}: a and b are both {a!r}; a connector joins two "
                                  "modules")
    rho = _positive(path, f"{where}.water_density", table.get("water_density", RHO_WATER),
                    "kg/m^3")
    measured = []

    if ("density" in table) == ("mass_kg" in table):
        raise ScenarioError(path, f"{where}: give density (kg/m^3) or mass_kg (measured), "
                                  "one of them")
    if "density" in table:
        material = _positive(path, f"{where}.density", table["density"], "kg/m^3") \
            * geo.material_volume
    else:
        material = _positive(path, f"{where}.mass_kg", table["mass_kg"], "kg")
        measured.append("mass")
    flooded = table.get("flooded", False)
    if not isinstance(flooded, bool):
        raise ScenarioError(path, f"{where}.flooded must be true or false, got {flooded!r}")
    # flooded: the bore's water rides along (in the rigid-body mass), its weight balanced by
    # its own buoyancy, so only the material displaces; sealed: the whole outer volume does
    water = rho * geo.bore_volume if flooded else 0.0
    mass = material + water
    inertia = np.diag(material * geo.unit_inertia()
                      + (water * geo.slug_unit_inertia() if flooded else 0.0))
    weight = material * G_STANDARD
    buoyancy = rho * G_STANDARD * (geo.material_volume if flooded else geo.outer_volume)
    if "weight_N" in table:
        weight = _number(path, f"{where}.weight_N", table["weight_N"])
        measured.append("weight")
    if "buoyancy_N" in table:
        buoyancy = _number(path, f"{where}.buoyancy_N", table["buoyancy_N"])
        measured.append("buoyancy")
    if "inertia_kgm2" in table:
        inertia = _matrix(path, f"{where}.inertia_kgm2", table["inertia_kgm2"], 3)
        measured.append("inertia")
    cob = np.zeros(3)
    if "centre_of_buoyancy" in table:
        cob = _vector(path, f"{where}.centre_of_buoyancy", table["centre_of_buoyancy"], 3)
        measured.append("centre_of_buoyancy")

    exposed = geo.length
    if "exposed_length" in table:
        exposed = _positive(path, f"{where}.exposed_length", table["exposed_length"], "m")
        if exposed > geo.length:
            raise ScenarioError(path, f"{where}.exposed_length must not exceed the length "
                                      f"{geo.length:g} m, got {exposed:g}")
    if "added_mass" in table:
        added = _matrix(path, f"{where}.added_mass", table["added_mass"], 6)
        measured.append("added_mass")
    elif geo.slender:
        added = np.diag(strip_added_mass(geo.diameter, exposed, geo.axis, rho))
    elif geo.shape == "sphere":
        added = np.diag(sphere_added_mass(geo.diameter, rho))
    else:
        raise ScenarioError(path, f"{where}: a box's added mass is not derived; give the "
                                  "measured added_mass (6 numbers or 6x6)")

    if "quadratic_damping" in table:
        quad = _sname(path, f"{where}.quadratic_damping", table["quadratic_damping"],
                      SNAME_QUADRATIC)
        measured.append("quadratic_damping")
    else:
        if "drag_coefficient" not in table:
            raise ScenarioError(path, f"{where}: missing drag_coefficient (cross-flow C_d); "
                                      "or give the measured quadratic_damping")
        cd = _number(path, f"{where}.drag_coefficient", table["drag_coefficient"])
        if cd < 0:
            raise ScenarioError(path, f"{where}.drag_coefficient must be >= 0, got {cd:g}")
        if geo.slender:
            cf = _number(path, f"{where}.skin_friction_coefficient",
                         table.get("skin_friction_coefficient", 0.0))
            if cf < 0:
                raise ScenarioError(path, f"{where}.skin_friction_coefficient must be >= 0, "
                                          f"got {cf:g}")
            quad = slender_drag(geo.diameter, exposed, geo.axis, cd, cf, rho)
        else:
            quad = bluff_drag(geo, cd, rho)
    if "linear_damping" in table:
        lin = _sname(path, f"{where}.linear_damping", table["linear_damping"], SNAME_LINEAR)
        measured.append("linear_damping")
    else:
        speed = _number(path, f"{where}.linear_speed", table.get("linear_speed", LINEAR_SPEED))
        if speed < 0:
            raise ScenarioError(path, f"{where}.linear_speed must be >= 0 m/s, got {speed:g}")
        lin = speed * quad

    if geo.slender:
        half = np.zeros(3)
        half[geo.axis] = geo.length / 2
        end_defaults: dict[str, Any] = {"end_a": -half, "end_b": half}
    else:
        end_defaults = {}
    ends = {}
    for key in ("end_a", "end_b"):
        if key not in table and key not in end_defaults:
            raise ScenarioError(path, f"{where}: missing {key} (the point fixed to module "
                                      f"{table[key[-1]]!r}, connector frame from its CG, m)")
        ends[key] = _vector(path, f"{where}.{key}", table[key], 3) if key in table \
            else end_defaults[key]
    q_conn = (quat_from_rpy(*np.radians(_vector(path, f"{where}.rpy_deg", table["rpy_deg"], 3)))
              if "rpy_deg" in table else np.array([1.0, 0.0, 0.0, 0.0]))
    q_rel = _attitude(path, where, table, "rpy_rel_deg", "q_rel", required=False)
    try:
        joint_a = Joint(f"{a}-{name}", a, name, _vector(path, f"{where}.r_a", table["r_a"], 3),
                        ends["end_a"], q_conn)
        joint_b = Joint(f"{name}-{b}", name, b, ends["end_b"],
                        _vector(path, f"{where}.r_b", table["r_b"], 3),
                        quat_multiply(quat_conjugate(q_conn), q_rel))
        return ConnectorBody(
            name=name, a=a, b=b, geometry=geo, mass=mass, material_mass=material,
            entrained_water=water, inertia=inertia, weight=weight, buoyancy=buoyancy,
            centre_of_buoyancy=cob, added_mass=added, linear_damping=lin,
            quadratic_damping=quad, joint_a=joint_a, joint_b=joint_b,
            measured=tuple(measured))
    except ModelError as err:
        raise ScenarioError(path, f"{where}: {err.message}") from err


def connectors_from_mapping(doc: Any, modules: Mapping[str, Any], joints: Any,
                            path: str | Path = "<scenario>") -> dict[str, ConnectorBody]:
    """All connectors of a scenario's ``[connectors]`` table (name -> body).

    A connector replaces the joint between its modules: a scenario joining the same pair
    by a joint as well is an error, and so is a connector named like a module.
    """
    path = Path(path)
    table = _check_keys(path, "[connectors]", doc, set(doc) if isinstance(doc, Mapping) else set())
    out = {}
    for name, sub in table.items():
        if name in modules:
            raise ScenarioError(path, f"connectors.{name} has the name of a module; "
                                      "name it differently")
        body = connector_from_mapping(sub, name, modules, path)
        for j in joints:
            if {j.a, j.b} == {body.a, body.b}:
                raise ScenarioError(path, f"connectors.{name} joins {body.a} and {body.b}, "
                                    f"which joint {j.name!r} joins too; a connector replaces "
                                    "the joint: remove it")
        out[name] = body
    return out

