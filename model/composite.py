"""A rigid assembly of modules as ONE rigid body: the independent check of the multi-body model.

The composite's body frame is a reference module's frame. Module i sits at r_i (m) in that
frame with attitude Q_i (R_i = R_c Q_i), so its velocity is nu_i = T_i nu_c with

    T_i = [[Q_i^T, -Q_i^T S(r_i)], [0, Q_i^T]]        (Fossen 2011 eq. 7.x, H(r) with a rotation)

The inertia is moved to the composite frame, M_c = sum T_i^T M_i T_i (rigid-body and added
mass separately), and the forces are summed, tau_c = sum T_i^T tau_i. With added mass the
composite's Coriolis and centripetal terms follow from its total M by Kirchhoff's form (the
same C(nu) nu as model.dynamics, applied to M_RB,c with nu_c and to M_A,c with nu_r,c).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from model.dynamics import ModuleSet, cross, kirchhoff, restoring
from model.rotation import quat_rate, rotation_matrix, skew

Array = NDArray[np.float64]


def transform(r: Array, Q: Array) -> Array:
    """T (6, 6) mapping the composite's nu_c to a module's nu at r with attitude Q."""
    T = np.zeros((6, 6))
    T[:3, :3] = Q.T
    T[:3, 3:] = -Q.T @ skew(r)
    T[3:, 3:] = Q.T
    return T


@dataclass(frozen=True, eq=False)
class Composite:
    """N modules rigidly fixed in one frame.

    Attributes:
        ms: the modules; r: (N, 3) module origins in the composite frame, m;
        Q: (N, 3, 3) module attitudes in the composite frame; T: (N, 6, 6) velocity maps;
        M_RB, M_A: (6, 6) composite inertia in the composite frame.
    """

    ms: ModuleSet
    r: Array
    Q: Array
    T: Array
    M_RB: Array
    M_A: Array

    @classmethod
    def build(cls, ms: ModuleSet, r: ArrayLike, Q: ArrayLike) -> Composite:
        r_, Q_ = np.asarray(r, dtype=float), np.asarray(Q, dtype=float)
        T = np.array([transform(ri, Qi) for ri, Qi in zip(r_, Q_, strict=True)])
        m_rb = np.einsum("nji,njk,nkl->il", T, ms.M_RB, T)
        m_a = np.einsum("nji,njk,nkl->il", T, ms.M_A, T)
        return cls(ms, r_, Q_, T, m_rb, m_a)

    def module_states(self, p: Array, u_R: Array, nu: Array) -> tuple[Array, Array, Array]:
        """Module positions (N, 3), rotations (N, 3, 3) and nu (N, 6) from the composite's
        position p, rotation matrix u_R and nu."""
        pos = p + self.r @ u_R.T
        Rm = np.einsum("ij,njk->nik", u_R, self.Q)
        return pos, Rm, np.einsum("nij,j->ni", self.T, nu)

    def rhs(self, t: float, y: Array, current: Array, applied: Callable[[float], Array]
            ) -> Array:
        """d/dt [p (3), u (4), nu (6)] of the composite; ``applied(t)`` gives the thruster
        wrenches per module (N, 6) in the module frames."""
        p, u, nu = y[:3], y[3:7], y[7:]
        R = rotation_matrix(u)
        _, Rm, nu_m = self.module_states(p, R, nu)
        vc_m = np.einsum("nji,j->ni", Rm, current)
        nur_m = nu_m.copy()
        nur_m[:, :3] -= vc_m
        damping = (self.ms.D_L + self.ms.D_Q * np.abs(nur_m)) * nur_m
        tau_m = applied(t) - damping - restoring(self.ms, Rm)
        tau = np.einsum("nji,nj->i", self.T, tau_m)
        vc = R.T @ current
        nur = nu.copy()
        nur[:3] -= vc
        tau = tau - kirchhoff(self.M_RB[None], nu[None])[0]
        tau = tau - kirchhoff(self.M_A[None], nur[None])[0]
        if np.any(current):
            tau = tau - self.M_A[:, :3] @ cross(nu[3:], vc)
        nu_dot = np.linalg.solve(self.M_RB + self.M_A, tau)
        return np.concatenate([R @ nu[:3], quat_rate(u, nu[3:], 1.0), nu_dot])

    def integrate(self, y0: Array, t_eval: Array, current: Array,
                  applied: Callable[[float], Array],
                  rtol: float = 1e-11, atol: float = 1e-13) -> Array:
        """States (K, 13) at t_eval (DOP853)."""
        sol = solve_ivp(self.rhs, (0.0, float(t_eval[-1])), y0, method="DOP853",
                        t_eval=t_eval, rtol=rtol, atol=atol, args=(current, applied))
        return sol.y.T
