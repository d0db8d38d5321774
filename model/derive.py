"""Damping from the paper's Section IV rules of thumb: a prior for an identification.

Per module, SNAME names, magnitudes (the model applies D(nu) = D_L nu + D_Q |nu| nu, eq. 27):

- eq. 28 (Morison): ``X_uu, Y_vv, Z_ww = 1/2 rho C_d A`` per axis, N s^2/m^2.
- eq. 29: ``X_u, Y_v, Z_w = 0.16 D_Q``, N s/m. As printed the factor 0.16 is
  dimensionless, but D_L (N s/m) and D_Q (N s^2/m^2) differ by a velocity: the 0.16 is
  really 0.16 m/s, the speed at which the linear and the quadratic drag are equal. It is
  ``DragInputs.linear_speed_m_s``.
- eq. 30: ``K_p, M_q = 2 xi sqrt(k (I + I_A))``, N m s/rad: critical damping of the small-angle
  oscillator ``(I + I_A) phi'' + D phi' + k phi = 0`` times the damping ratio xi, so the
  oscillator's damping ratio is exactly xi. The paper prints ``2 xi m sqrt(r / (m + m_a))``
  with m "the mass" and r "the restoring force": read with I for m and the stiffness
  k = dg/dphi for r it is ``2 xi I omega_n``, which gives the ratio ``xi I / (I + I_A)``,
  not xi; we use the total inertia, as the brief asks.
- eq. 32 (yaw has no restoring stiffness): ``N_r = (K_p / K_|p|p) N_|r|r``, N m s/rad. As
  printed it is dimensionally sound (K_p / K_|p|p is an angular speed, rad/s): yaw is
  assumed to have roll's crossover speed between linear and quadratic damping.
- ``K_pp, M_qq, N_rr`` are not given by a rule (the paper has them from CFD): they are
  inputs, N m s^2/rad^2.

The restoring stiffness of roll and pitch for small angles from Fossen's g(eta) about the
upright attitude: ``k = z_g W - z_b B`` N m/rad (``B * BG`` for r_g = 0, a CB BG above the
CG). For an assembly give the stiffness the scenario has (``RotationInputs.stiffness``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from model.errors import ParameterError
from model.parameters import unit_of
from model.params import G_STANDARD, SNAME_LINEAR, SNAME_QUADRATIC, ModuleParams

OWNER = "damping rules"
RULES = {
    "eq. 28": "Morison D_Q = 1/2 rho C_d A",
    "eq. 29": "D_L = 0.16 m/s * D_Q",
    "eq. 30": "D_L = 2 xi sqrt(k (I + I_A))",
    "eq. 32": "N_r = K_p / K_|p|p * N_|r|r",
    "input": "given (CFD or the vehicle file)",
}
UNITS = {**{n: unit_of(f"linear_damping.{n}") for n in SNAME_LINEAR},
         **{n: unit_of(f"quadratic_damping.{n}") for n in SNAME_QUADRATIC}}


def _positive(values: tuple[float, ...], what: str, allow_zero: bool = False) -> None:
    for v in values:
        ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
        if not ok:
            bound = ">= 0" if allow_zero else "> 0"
            raise ParameterError(OWNER, f"{what} must be finite and {bound}, got {list(values)}")


@dataclass(frozen=True)
class DragInputs:
    """Translational drag (eqs. 28-29).

    Attributes:
        cd: drag coefficient C_d per axis (x, y, z), 1.
        area_m2: projected area A per axis (x, y, z), m^2.
        rho_kg_m3: water density, kg/m^3.
        linear_speed_m_s: the 0.16 of eq. 29, m/s.
    """

    cd: tuple[float, float, float]
    area_m2: tuple[float, float, float]
    rho_kg_m3: float = 1000.0
    linear_speed_m_s: float = 0.16

    def __post_init__(self) -> None:
        for key in ("cd", "area_m2"):
            v = tuple(float(x) for x in getattr(self, key))
            if len(v) != 3:
                raise ParameterError(OWNER, f"{key} must have 3 values (x, y, z), got {list(v)}")
            _positive(v, key)
            object.__setattr__(self, key, v)
        _positive((float(self.rho_kg_m3),), "rho_kg_m3")
        _positive((float(self.linear_speed_m_s),), "linear_speed_m_s", allow_zero=True)


@dataclass(frozen=True)
class RotationInputs:
    """Rotational damping (eqs. 30, 32).

    Attributes:
        xi: damping ratio (roll, pitch), 1 (the paper: 0.02-0.10).
        quadratic: K_|p|p, M_|q|q, N_|r|r, N m s^2/rad^2 (CFD; not from a rule).
        stiffness: restoring stiffness (roll, pitch), N m/rad; None: the module's own,
            ``z_g W - z_b B``.
    """

    xi: tuple[float, float]
    quadratic: tuple[float, float, float]
    stiffness: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        xi = tuple(float(x) for x in self.xi)
        quad = tuple(float(x) for x in self.quadratic)
        if len(xi) != 2 or len(quad) != 3:
            raise ParameterError(OWNER, "xi needs (roll, pitch), quadratic (K_pp, M_qq, N_rr)")
        _positive(xi, "xi (damping ratio)")
        if max(xi) >= 1:
            raise ParameterError(OWNER, f"xi (damping ratio) must be < 1, got {list(xi)}")
        _positive(quad, "quadratic rotational damping (K_pp, M_qq, N_rr)")
        object.__setattr__(self, "xi", xi)
        object.__setattr__(self, "quadratic", quad)
        if self.stiffness is not None:
            k = tuple(float(x) for x in self.stiffness)
            if len(k) != 2:
                raise ParameterError(OWNER, f"stiffness needs (roll, pitch), got {list(k)}")
            _positive(k, "restoring stiffness (roll, pitch)")
            object.__setattr__(self, "stiffness", k)


@dataclass(frozen=True)
class Coefficient:
    """One derived damping coefficient: SNAME name, value, unit, the rule that gave it."""

    name: str
    value: float
    unit: str
    rule: str


@dataclass(frozen=True)
class DerivedDamping:
    """The 12 damping coefficients, X_u..N_r then X_uu..N_rr (see :data:`UNITS`)."""

    coefficients: tuple[Coefficient, ...]

    def __getitem__(self, name: str) -> Coefficient:
        for c in self.coefficients:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def linear(self) -> np.ndarray:
        """D_L diagonal [X_u, Y_v, Z_w, K_p, M_q, N_r]."""
        return np.array([self[n].value for n in SNAME_LINEAR])

    @property
    def quadratic(self) -> np.ndarray:
        """D_Q diagonal [X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr]."""
        return np.array([self[n].value for n in SNAME_QUADRATIC])

    def applied_to(self, params: ModuleParams) -> ModuleParams:
        """``params`` with this damping."""
        return dataclasses.replace(params, linear_damping=self.linear,
                                   quadratic_damping=self.quadratic)


def restoring_stiffness(params: ModuleParams) -> tuple[float, float]:
    """Small-angle restoring stiffness of roll and pitch, ``z_g W - z_b B``, N m/rad."""
    k = float(params.r_g[2] * params.weight - params.r_b[2] * params.buoyancy)
    return k, k


def sphere_area(params: ModuleParams, rho_kg_m3: float = 1000.0) -> float:
    """Projected area of a sphere of the module's displaced volume B / (rho g), m^2."""
    volume = params.buoyancy / (rho_kg_m3 * G_STANDARD)
    radius = (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    return float(math.pi * radius**2)  # float ** float is typed Any (it may be complex)


def derive_damping(params: ModuleParams, drag: DragInputs,
                   rotation: RotationInputs) -> DerivedDamping:
    """The Section IV damping of one module (eqs. 28, 29, 30, 32); units in :data:`UNITS`.

    Raises:
        ParameterError: roll or pitch without a positive restoring stiffness (eq. 30 needs
            one; give ``RotationInputs.stiffness``).
    """
    out: list[Coefficient] = []
    quad = [0.5 * drag.rho_kg_m3 * cd * a for cd, a in zip(drag.cd, drag.area_m2, strict=True)]
    for name, q in zip(SNAME_LINEAR[:3], quad, strict=True):
        out.append(Coefficient(name, drag.linear_speed_m_s * q, UNITS[name], "eq. 29"))
    stiffness = rotation.stiffness or restoring_stiffness(params)
    if min(stiffness) <= 0:
        raise ParameterError(OWNER, f"roll/pitch restoring stiffness is {list(stiffness)} "
                             "N m/rad (CB not above CG): eq. 30 needs a positive one; give the "
                             "stiffness (--stiffness-roll, --stiffness-pitch)")
    for i, name in enumerate(SNAME_LINEAR[3:5]):
        inertia = params.inertia[i, i] + params.added_mass[3 + i, 3 + i]
        value = 2.0 * rotation.xi[i] * math.sqrt(stiffness[i] * inertia)
        out.append(Coefficient(name, value, UNITS[name], "eq. 30"))
    k_p = out[3].value
    k_pp, _, n_rr = rotation.quadratic
    out.append(Coefficient("N_r", k_p / k_pp * n_rr, UNITS["N_r"], "eq. 32"))
    for name, q in zip(SNAME_QUADRATIC[:3], quad, strict=True):
        out.append(Coefficient(name, q, UNITS[name], "eq. 28"))
    for name, q in zip(SNAME_QUADRATIC[3:], rotation.quadratic, strict=True):
        out.append(Coefficient(name, q, UNITS[name], "input"))
    return DerivedDamping(tuple(out))
