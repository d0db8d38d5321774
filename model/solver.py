"""Udwadia–Kalaba constrained accelerations (eqs. 15-16): a dense reference and a fast path.

Reference (eq. 16, literally): with M^{-1/2} block-diagonal (computed once per module),

    s_dot = a + M^{-1/2} (A M^{-1/2})^+ (b - A a),    S_c = M^{1/2} (A M^{-1/2})^+ (b - A a)

where a = M^{-1} S are the unconstrained accelerations. For any factor L with M = L L^T,
L^{-T} (A L^{-T})^+ = M^{-1} A^T (A M^{-1} A^T)^+ (because X^+ = X^T (X X^T)^+), so eq. 16 is
also s_dot = a + M^{-1} A^T lambda with lambda the minimum-norm solution of
K lambda = b - A a, K = A M^{-1} A^T, and S_c = A^T lambda. The fast path uses this form:
M^{-1} is constant per module, K is block-sparse (6x6 blocks; joint j and k couple only when
they share a module), it is assembled with a fixed number of vectorised operations and
solved as a banded symmetric positive definite system (reverse Cuthill-McKee ordering of the
joints; block-tridiagonal for a chain), so its cost grows linearly with N for chains. Its
rows must be independent: redundant joints (those closing a loop) are left out of the fast
solve, which is exact on the constraint manifold (their rows are combinations of the
others'); the loads are always computed with the minimum-norm reference multipliers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import reverse_cuthill_mckee

from model.dynamics import ModuleSet
from model.joints import JointSet, dense_matrix

Array = NDArray[np.float64]
PINV_RCOND = 1e-9  # relative cut-off of the pseudo-inverses (redundant rows of closed loops)


def block_diag(blocks: Array) -> Array:
    """Block-diagonal matrix (6N, 6N) of (N, 6, 6) blocks."""
    return sla.block_diag(*blocks)


def solve_reference(
    ms: ModuleSet, A: Array, b: Array, a_u: Array, rcond: float = PINV_RCOND
) -> tuple[Array, Array]:
    """Eq. 16 and eq. 15 with dense matrices and M^{-1/2} precomputed per module.

    Args:
        ms: the modules (for M^{-1/2}, M^{1/2}).
        A: (m, 6N) constraint matrix; b: (m,) constraint vector.
        a_u: (6N,) unconstrained accelerations M^{-1} S.
    Returns:
        (s_dot (6N,) constrained accelerations, S_c (6N,) constraint forces).
    """
    m_is = block_diag(ms.M_inv_sqrt)
    corr = np.linalg.pinv(A @ m_is, rcond=rcond) @ (b - A @ a_u)
    return a_u + m_is @ corr, block_diag(ms.M_sqrt) @ corr


def solve_dense_baseline(M: Array, A: Array, b: Array, S: Array) -> Array:
    """Eq. 16 as printed, recomputing M^{-1} S, M^{-1/2} (scipy sqrtm) and the pseudo-inverse
    at every call: the plain dense baseline of the benchmark. M: (6N, 6N); S: (6N,) forces."""
    m_is = np.real(sla.sqrtm(np.linalg.inv(M)))
    a_u = np.linalg.solve(M, S)
    s_dot: Array = a_u + m_is @ np.linalg.pinv(A @ m_is, rcond=PINV_RCOND) @ (b - A @ a_u)
    return s_dot


def multipliers_reference(
    ms: ModuleSet, A: Array, b: Array, a_u: Array, rcond: float = PINV_RCOND
) -> Array:
    """Minimum-norm lambda (m,) with S_c = A^T lambda: lambda = (A M^{-1} A^T)^+ (b - A a).

    It reproduces eq. 15's S_c exactly (see the module docstring); for redundant rows
    (closed loops) the load is shared in the minimum-norm sense.
    """
    K = A @ block_diag(ms.M_inv) @ A.T
    return np.linalg.pinv(K, rcond=rcond, hermitian=True) @ (b - A @ a_u)


def independent_joints(n_modules: int, ia: Sequence[int] | NDArray[np.intp],
                       ib: Sequence[int] | NDArray[np.intp]) -> list[int]:
    """Indices of a spanning forest of the joint graph (the rest close loops), in order."""
    parent = list(range(n_modules))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    keep = []
    for j, (a, b) in enumerate(zip(ia, ib, strict=True)):
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
            keep.append(j)
    return keep


class ReferenceSolver:
    """Constrained accelerations by the dense eq. 16 (the readable reference path)."""

    def __init__(self, ms: ModuleSet, js: JointSet) -> None:
        self.ms, self.js = ms, js

    def accelerations(self, A_a: Array, A_b: Array, b: Array, a_u: Array) -> Array:
        """nu_dot (N, 6) from the joint blocks (J, 6, 6) x2, b (J, 6), a_u (N, 6)."""
        A = dense_matrix(self.js, A_a, A_b, self.ms.n)
        s_dot, _ = solve_reference(self.ms, A, b.ravel(), a_u.ravel())
        return s_dot.reshape(-1, 6)


class BandedSolver:
    """Fast path: K = A M^{-1} A^T assembled block-wise and solved as a banded SPD system.

    The joints given must be independent (a spanning forest: see independent_joints).
    Small systems (6J <= ``dense_below``) use a dense Cholesky factorisation of K instead.
    """

    def __init__(self, ms: ModuleSet, js: JointSet, dense_below: int = 36) -> None:
        self.ms, self.js = ms, js
        nj, n = js.n, ms.n
        self.dense = 6 * nj <= dense_below
        self.m_inv = ms.M_inv
        self.m_inv_a = ms.M_inv[js.ia]
        self.m_inv_b = ms.M_inv[js.ib]
        # incidence: module i receives A_a[j]^T lam_j (if ia[j] == i) and A_b[j]^T lam_j
        inc = np.zeros((n, 2 * nj))
        inc[js.ia, np.arange(nj)] = 1.0
        inc[js.ib, nj + np.arange(nj)] = 1.0
        self.incidence = inc
        # joint ordering (bandwidth) and coupling pairs
        adj = np.zeros((nj, nj))
        pairs = []  # (j, side_j, k, side_k) with j != k sharing a module
        ends = np.stack([js.ia, js.ib], axis=1)
        for j in range(nj):
            for k in range(j + 1, nj):
                for sj in range(2):
                    for sk in range(2):
                        if ends[j, sj] == ends[k, sk]:
                            pairs.append((j, sj, k, sk))
                            adj[j, k] = adj[k, j] = 1.0
        order = (
            reverse_cuthill_mckee(csr_matrix(adj), symmetric_mode=True)
            if nj > 1 else np.arange(nj)
        )
        pos = np.empty(nj, dtype=np.intp)
        pos[order] = np.arange(nj)  # joint -> block position in K
        self.order = np.asarray(order, dtype=np.intp)
        self.pos = pos
        self.pairs = np.array(pairs, dtype=np.intp).reshape(-1, 4)
        size = 6 * nj
        # bandwidth in scalar rows
        bw = 5
        for j, _, k, _ in pairs:
            bw = max(bw, 6 * abs(int(pos[j]) - int(pos[k])) + 5)
        self.bw = min(bw, size - 1) if size else 0
        ii, jj = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
        low = ii >= jj
        if self.dense:
            self.diag_idx = (6 * pos[:, None, None] + ii, 6 * pos[:, None, None] + jj)
        else:
            # banded lower storage ab[r - c, c] for r >= c, flat index (r - c) * size + c
            r = 6 * pos[:, None, None] + ii
            c = 6 * pos[:, None, None] + jj
            self.diag_flat = ((r - c) * size + c)[:, low]
            self.diag_low = low
        # the coupling blocks (empty without pairs)
        pj, pk = self.pairs[:, 0], self.pairs[:, 2]
        swap = pos[pj] < pos[pk]  # store block (row = later position, col = earlier)
        self.row_j = np.where(swap, pk, pj)
        self.row_s = np.where(swap, self.pairs[:, 3], self.pairs[:, 1])
        self.col_j = np.where(swap, pj, pk)
        self.col_s = np.where(swap, self.pairs[:, 1], self.pairs[:, 3])
        r = 6 * pos[self.row_j][:, None, None] + ii
        c = 6 * pos[self.col_j][:, None, None] + jj
        if self.dense:
            self.off_idx = (r, c)
        else:
            self.off_flat = (r - c) * size + c
        self.size = size

    def accelerations(self, A_a: Array, A_b: Array, b: Array, a_u: Array) -> Array:
        """nu_dot (N, 6): a + M^{-1} A^T lambda with K lambda = b - A a (banded SPD solve)."""
        js = self.js
        G_a = A_a @ self.m_inv_a  # (J, 6, 6) A_a M_a^{-1}
        G_b = A_b @ self.m_inv_b
        At_a = np.swapaxes(A_a, 1, 2)
        At_b = np.swapaxes(A_b, 1, 2)
        K_diag = G_a @ At_a + G_b @ At_b
        r = b - np.einsum("jik,jk->ji", A_a, a_u[js.ia]) - np.einsum("jik,jk->ji", A_b, a_u[js.ib])
        rhs = r[self.order].ravel()
        if len(self.pairs):
            G = np.stack([G_a, G_b])
            At = np.stack([At_a, At_b])
            K_off = G[self.row_s, self.row_j] @ At[self.col_s, self.col_j]
        if self.dense:
            K = np.zeros((self.size, self.size))
            K[self.diag_idx] = K_diag
            if len(self.pairs):
                K[self.off_idx] = K_off
                K[self.off_idx[1], self.off_idx[0]] = K_off
            lam_o = sla.cho_solve(sla.cho_factor(K, lower=True, check_finite=False), rhs,
                                  check_finite=False)
        else:
            ab = np.zeros((self.bw + 1, self.size))
            ab.flat[self.diag_flat] = K_diag[:, self.diag_low]
            if len(self.pairs):
                ab.flat[self.off_flat] = K_off
            lam_o = sla.solveh_banded(ab, rhs, lower=True, check_finite=False)
        lam = np.empty_like(r)
        lam[self.order] = lam_o.reshape(-1, 6)
        f_a = np.einsum("jik,jk->ji", At_a, lam)
        f_b = np.einsum("jik,jk->ji", At_b, lam)
        S_c = self.incidence @ np.concatenate([f_a, f_b])
        nu_dot: Array = a_u + np.einsum("nij,nj->ni", self.m_inv, S_c)
        return nu_dot
