"""Physical parameter sets of one module (vehicle): frozen, validated on construction.

SI units throughout. The rigid-body inertia follows Fossen (2011) eq. 3.44 (M_RB with the
CG at r_g from the body origin); the added mass M_A is a symmetric 6x6 matrix (Assumption 3
gives a diagonal one); damping per eq. 27, D(nu) = D_L + D_Q |nu| (diagonal magnitudes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from model.errors import ParameterError
from model.rotation import skew

G_STANDARD = 9.80665  # m/s^2
SNAME_LINEAR = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")
SNAME_QUADRATIC = ("X_uu", "Y_vv", "Z_ww", "K_pp", "M_qq", "N_rr")


def _frozen(a: ArrayLike, shape: tuple[int, ...], what: str, owner: str) -> NDArray[np.float64]:
    arr = np.array(a, dtype=float)
    if arr.shape != shape:
        raise ParameterError(owner, f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(owner, f"{what} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _check_spd(m: NDArray[np.float64], what: str, owner: str, allow_zero: bool = False) -> None:
    scale = max(float(np.max(np.abs(m))), 1e-300)
    if np.max(np.abs(m - m.T)) > 1e-9 * scale:
        raise ParameterError(owner, f"{what} must be symmetric, got {m.tolist()}")
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    ok = eig.min() >= -1e-12 * scale if allow_zero else eig.min() > 1e-12 * scale
    if not ok:
        kind = "positive semi-definite" if allow_zero else "positive definite"
        raise ParameterError(
            owner, f"{what} must be {kind}; its eigenvalues are {np.round(eig, 6).tolist()}"
        )


DEADBAND_FORMS = ("zeroed", "shifted")


@dataclass(frozen=True)
class ThrustCurve:
    """Thrust of one thruster, f = K_L n + K_Q |n| n with n = PWM - neutral (Table IV, eq. 34).

    Attributes:
        K_L: linear coefficient, N/us.
        K_Q: quadratic coefficient, N/us^2.
        neutral: PWM of zero thrust, us.
        deadband: half-width d (us) around neutral where the thrust is zero.
        reverse: optional (K_L, K_Q) used for n < 0 (a separately fitted reverse branch).
        deadband_form: outside the deadband the curve is evaluated at ``"zeroed"``: the
            unshifted n, or ``"shifted"``: m = sign(n) (|n| - d), n measured from the
            deadband's edge (the thrust stage's default fit form, see pipeline/thrust/fit.py).
    """

    K_L: float
    K_Q: float
    neutral: float = 1500.0
    deadband: float = 0.0
    reverse: tuple[float, float] | None = None
    deadband_form: str = "zeroed"

    def __post_init__(self) -> None:
        vals = [self.K_L, self.K_Q, self.neutral, self.deadband, *(self.reverse or ())]
        if not all(math.isfinite(float(v)) for v in vals):
            raise ParameterError("thrust curve", f"coefficients must be finite, got {vals}")
        if self.deadband < 0:
            raise ParameterError("thrust curve", f"deadband must be >= 0 us, got {self.deadband}")
        if self.deadband_form not in DEADBAND_FORMS:
            raise ParameterError("thrust curve", f"deadband_form must be one of "
                                 f"{DEADBAND_FORMS}, got {self.deadband_form!r}")

    def thrust(self, pwm: ArrayLike) -> NDArray[np.float64] | float:
        """Thrust (N) for PWM command(s) (us)."""
        if isinstance(pwm, (float, int)):
            return self.thrust_scalar(float(pwm))
        n = np.asarray(pwm, dtype=float) - self.neutral
        kl = np.full_like(n, self.K_L)
        kq = np.full_like(n, self.K_Q)
        if self.reverse is not None:
            kl = np.where(n < 0, self.reverse[0], kl)
            kq = np.where(n < 0, self.reverse[1], kq)
        inside = np.abs(n) <= self.deadband
        if self.deadband_form == "shifted":
            n = np.sign(n) * np.maximum(np.abs(n) - self.deadband, 0.0)
        f = kl * n + kq * np.abs(n) * n
        f = np.where(inside, 0.0, f)
        return float(f) if f.ndim == 0 else f

    def thrust_scalar(self, pwm: float) -> float:
        """:meth:`thrust` of one command (us) in plain floats: the integrator calls it at
        every right-hand-side evaluation, where numpy's per-call overhead dominated a thrust
        step's simulation. Tested equal to the array path."""
        n = pwm - self.neutral
        if abs(n) <= self.deadband:
            return 0.0
        kl, kq = self.reverse if self.reverse is not None and n < 0 else (self.K_L, self.K_Q)
        if self.deadband_form == "shifted":
            n = math.copysign(abs(n) - self.deadband, n)
        return kl * n + kq * abs(n) * n

    @classmethod
    def from_fit(cls, document: Mapping[str, Any]) -> ThrustCurve:
        """Build from a thrust-fit JSON document (docs/formats.md: K_L, K_Q, neutral_pwm,
        deadband, optional reverse)."""
        try:
            reverse = document.get("reverse")
            rev = None if not reverse else (float(reverse["K_L"]), float(reverse["K_Q"]))
            return cls(
                K_L=float(document["K_L"]),
                K_Q=float(document["K_Q"]),
                neutral=float(document.get("neutral_pwm", 1500.0)),
                deadband=float(document.get("deadband", 0.0) or 0.0),
                reverse=rev,
                deadband_form=str(document.get("deadband_form", "zeroed")),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ParameterError(
                "thrust fit", f"not a thrust-fit document (needs K_L and K_Q numbers): {err}"
            ) from err


@dataclass(frozen=True, eq=False)
class Thruster:
    """One thruster: position (m, body frame, from the body origin) and positive-thrust
    direction (unit vector, body frame; normalised on construction)."""

    name: str
    position: NDArray[np.float64]
    direction: NDArray[np.float64]
    curve: ThrustCurve

    def __post_init__(self) -> None:
        owner = f"thruster {self.name}"
        object.__setattr__(self, "position", _frozen(self.position, (3,), "position", owner))
        d = np.array(self.direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ParameterError(owner, f"direction must be a non-zero 3-vector, got {d.tolist()}")
        object.__setattr__(self, "direction", _frozen(d / np.linalg.norm(d), (3,), "direction",
                                                      owner))

    @property
    def wrench(self) -> NDArray[np.float64]:
        """Body wrench [force; moment] per newton of thrust (6,)."""
        return np.concatenate([self.direction, np.cross(self.position, self.direction)])


@dataclass(frozen=True, eq=False)
class ModuleParams:
    """Parameters of one module (Fossen 6-DOF, eq. 10), SI units.

    Attributes:
        name: vehicle name.
        mass: m, kg.
        inertia: I_g about the CG, 3x3, kg m^2 (symmetric positive definite).
        added_mass: M_A, 6x6 symmetric (kg, kg m, kg m^2); M = M_RB + M_A must be
            positive definite.
        linear_damping: D_L diagonal [X_u, Y_v, Z_w, K_p, M_q, N_r] magnitudes.
        quadratic_damping: D_Q diagonal [X_|u|u, ..., N_|r|r] magnitudes.
        r_g: CG in the body frame, m (the body origin; usually zero).
        r_b: CB in the body frame, m (z down: a CB above the CG has r_b[2] < 0).
        weight: W, N.
        buoyancy: B, N.
        thrusters: the module's thrusters.
    """

    mass: float
    inertia: NDArray[np.float64]
    added_mass: NDArray[np.float64]
    linear_damping: NDArray[np.float64]
    quadratic_damping: NDArray[np.float64]
    r_g: NDArray[np.float64]
    r_b: NDArray[np.float64]
    weight: float
    buoyancy: float
    thrusters: tuple[Thruster, ...] = ()
    name: str = "module"
    M_RB: NDArray[np.float64] = field(init=False, repr=False)
    M: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        owner = f"module {self.name}"
        set_ = object.__setattr__
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ParameterError(owner, f"mass must be > 0 kg, got {self.mass}")
        inertia = np.array(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        inertia = _frozen(inertia, (3, 3), "inertia", owner)
        _check_spd(inertia, "inertia", owner)
        added = np.array(self.added_mass, dtype=float)
        if added.shape == (6,):
            added = np.diag(added)
        added = _frozen(added, (6, 6), "added_mass", owner)
        scale = max(float(np.max(np.abs(added))), 1e-300)
        if np.max(np.abs(added - added.T)) > 1e-9 * scale:
            raise ParameterError(owner, f"added_mass must be symmetric, got {added.tolist()}")
        set_(self, "inertia", inertia)
        set_(self, "added_mass", added)
        for key in ("linear_damping", "quadratic_damping"):
            d = _frozen(getattr(self, key), (6,), key, owner)
            if np.any(d < 0):
                raise ParameterError(owner, f"{key} must be magnitudes >= 0, got {d.tolist()}")
            set_(self, key, d)
        set_(self, "r_g", _frozen(self.r_g, (3,), "r_g", owner))
        set_(self, "r_b", _frozen(self.r_b, (3,), "r_b", owner))
        for key in ("weight", "buoyancy"):
            v = float(getattr(self, key))
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(owner, f"{key} must be >= 0 N, got {v}")
            set_(self, key, v)
        names = [t.name for t in self.thrusters]
        if len(set(names)) != len(names):
            raise ParameterError(owner, f"thruster names must be unique, got {names}")
        set_(self, "thrusters", tuple(self.thrusters))
        m = self.mass
        s = skew(self.r_g)
        m_rb = np.block([[m * np.eye(3), -m * s], [m * s, inertia - m * s @ s]])
        m_rb.setflags(write=False)
        total = m_rb + added
        _check_spd(total, "M = M_RB + M_A", owner)
        total.setflags(write=False)
        set_(self, "M_RB", m_rb)
        set_(self, "M", total)

    def thruster(self, name: str) -> Thruster:
        """The thruster called ``name`` (KeyError if none)."""
        for t in self.thrusters:
            if t.name == name:
                return t
        raise KeyError(name)
