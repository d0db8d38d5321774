"""Rigid joints between modules: configuration constraints and their acceleration rows.

A joint between modules A and B holds (body-frame lever arms r_a, r_b from each body
origin to the joint point, fixed relative attitude q_rel = u_A* (x) u_B, R_rel = R_A^T R_B):

    c_pos = p_A + R_A r_a - p_B - R_B r_b = 0                      (correct eq. 20)
    c_att: R_A^T R_B = R_rel, error quaternion q_err = q_rel* (x) u_A* (x) u_B = 1

Differentiating twice with d/dt(R x) = R (x_dot + w x x) gives A s_dot = b (eq. 14) with,
per joint (columns [nu_A, nu_B], R_BA = R_B^T R_A):

    A_pos = [R_A, -R_A S(r_a), -R_B, R_B S(r_b)]
    b_pos = -R_A (w_A x v_A + w_A x (w_A x r_a)) + R_B (w_B x v_B + w_B x (w_B x r_b))
    A_att = [0, -R_BA, 0, I]            (relative angular velocity in B's frame)
    b_att = -w_B x (R_BA w_A)

(The paper's eq. 22 applies S(p^n) to a body-frame rate, eq. 23 is missing, and the four
quaternion rows of eqs. 24-25 have rank 3; these rows replace them.) The attitude error is
reported as the rotation-vector-like 2 vec(q_err) (rad, B's frame), whose rate is A_att s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from model.dynamics import cross
from model.errors import ParameterError
from model.rotation import quat_conjugate, quat_multiply, rotation_matrix, skew

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Joint:
    """A rigid connection between modules ``a`` and ``b``.

    Attributes:
        name: joint name (columns ``NAME.fx`` ... ``NAME.mz``).
        a, b: module names.
        r_a: joint point from A's body origin, A's body frame, m.
        r_b: joint point from B's body origin, B's body frame, m.
        q_rel: relative attitude u_A* (x) u_B, unit quaternion [w, x, y, z] (normalised on
            construction; a zero quaternion is an error).
    """

    name: str
    a: str
    b: str
    r_a: NDArray[np.float64]
    r_b: NDArray[np.float64]
    q_rel: NDArray[np.float64]

    def __post_init__(self) -> None:
        owner = f"joint {self.name}"
        if self.a == self.b:
            raise ParameterError(owner,
                f"a joint needs two different modules, got {self.a!r} twice")
        for key in ("r_a", "r_b"):
            v = np.array(getattr(self, key), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ParameterError(owner, f"{key} must be a finite 3-vector, got {v.tolist()}")
            v.setflags(write=False)
            object.__setattr__(self, key, v)
        q = np.array(self.q_rel, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ParameterError(owner,
                f"q_rel must be a quaternion [w, x, y, z], got {q.tolist()}")
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            raise ParameterError(owner, "q_rel is the zero quaternion; give a unit quaternion")
        q = q / norm
        q.setflags(write=False)
        object.__setattr__(self, "q_rel", q)

    @property
    def R_rel(self) -> Array:
        """R_A^T R_B held by the joint (3, 3)."""
        return rotation_matrix(self.q_rel)


@dataclass(frozen=True, eq=False)
class JointSet:
    """Joints stacked into arrays over J joints, with module indices into a ModuleSet."""

    names: tuple[str, ...]
    ia: NDArray[np.intp]
    ib: NDArray[np.intp]
    r_a: Array
    r_b: Array
    S_ra: Array
    S_rb: Array
    q_rel: Array
    q_rel_conj: Array

    @classmethod
    def build(cls, joints: Sequence[Joint], module_names: Sequence[str]) -> JointSet:
        index = {n: i for i, n in enumerate(module_names)}
        ra = np.array([j.r_a for j in joints]).reshape(-1, 3)
        rb = np.array([j.r_b for j in joints]).reshape(-1, 3)
        q = np.array([j.q_rel for j in joints]).reshape(-1, 4)
        return cls(
            names=tuple(j.name for j in joints),
            ia=np.array([index[j.a] for j in joints], dtype=np.intp),
            ib=np.array([index[j.b] for j in joints], dtype=np.intp),
            r_a=ra,
            r_b=rb,
            S_ra=skew(ra),
            S_rb=skew(rb),
            q_rel=q,
            q_rel_conj=quat_conjugate(q),
        )

    @property
    def n(self) -> int:
        return len(self.names)


def constraint_blocks(js: JointSet, R: Array, nu: Array) -> tuple[Array, Array, Array]:
    """The acceleration rows of every joint: A_a (J, 6, 6), A_b (J, 6, 6), b (J, 6).

    Joint j's rows are ``A_a[j] @ nu_dot[ia[j]] + A_b[j] @ nu_dot[ib[j]] = b[j]``; rows 0-2
    are the NED position rows, rows 3-5 the attitude rows (B's frame).
    """
    Ra, Rb = R[js.ia], R[js.ib]
    va, wa = nu[js.ia, :3], nu[js.ia, 3:]
    vb, wb = nu[js.ib, :3], nu[js.ib, 3:]
    Rba = np.einsum("jki,jkl->jil", Rb, Ra)  # R_B^T R_A
    nj = js.n
    A_a = np.zeros((nj, 6, 6))
    A_b = np.zeros((nj, 6, 6))
    A_a[:, :3, :3] = Ra
    A_a[:, :3, 3:] = -Ra @ js.S_ra
    A_a[:, 3:, 3:] = -Rba
    A_b[:, :3, :3] = -Rb
    A_b[:, :3, 3:] = Rb @ js.S_rb
    A_b[:, 3:, 3:] = np.eye(3)
    ga = cross(wa, va) + cross(wa, cross(wa, js.r_a))
    gb = cross(wb, vb) + cross(wb, cross(wb, js.r_b))
    b = np.empty((nj, 6))
    b[:, :3] = -np.einsum("jik,jk->ji", Ra, ga) + np.einsum("jik,jk->ji", Rb, gb)
    b[:, 3:] = -cross(wb, np.einsum("jik,jk->ji", Rba, wa))
    return A_a, A_b, b


def constraint_errors(js: JointSet, p: Array, u: Array, R: Array) -> tuple[Array, Array]:
    """Configuration errors (..., J, 3) each: position c_pos (m, NED) and attitude
    2 vec(q_err) (rad, B's frame, q_err = q_rel* (x) u_A* (x) u_B in the hemisphere w >= 0).

    p (..., N, 3), u (..., N, 4), R (..., N, 3, 3): leading dimensions (samples) broadcast.
    """
    pos = (
        p[..., js.ia, :] + np.einsum("...jik,jk->...ji", R[..., js.ia, :, :], js.r_a)
        - p[..., js.ib, :] - np.einsum("...jik,jk->...ji", R[..., js.ib, :, :], js.r_b)
    )
    ua = u[..., js.ia, :] / np.linalg.norm(u[..., js.ia, :], axis=-1, keepdims=True)
    ub = u[..., js.ib, :] / np.linalg.norm(u[..., js.ib, :], axis=-1, keepdims=True)
    q_err = quat_multiply(js.q_rel_conj, quat_multiply(quat_conjugate(ua), ub))
    sign = np.where(q_err[..., :1] < 0, -1.0, 1.0)
    return pos, 2.0 * sign * q_err[..., 1:]


def constraint_rates(js: JointSet, A_a: Array, A_b: Array, nu: Array) -> Array:
    """Velocity-level constraint values A s (J, 6): rates of c_pos and of the attitude error."""
    rates: Array = (np.einsum("jik,jk->ji", A_a, nu[js.ia])
                    + np.einsum("jik,jk->ji", A_b, nu[js.ib]))
    return rates


def dense_matrix(js: JointSet, A_a: Array, A_b: Array, n_modules: int) -> Array:
    """The full constraint matrix A (6J, 6N) of eq. 14 from the per-joint blocks."""
    A = np.zeros((6 * js.n, 6 * n_modules))
    for j in range(js.n):
        a, b = js.ia[j], js.ib[j]
        A[6 * j : 6 * j + 6, 6 * a : 6 * a + 6] += A_a[j]
        A[6 * j : 6 * j + 6, 6 * b : 6 * b + 6] += A_b[j]
    return A
