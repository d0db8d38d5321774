"""The fast path: the whole right-hand side compiled with numba (cached on disk).

A line-by-line mirror of the readable numpy path (model.dynamics, model.joints,
model.solver.BandedSolver), fused into loops so that one evaluation costs microseconds:

- per module: R(u) (eq. 2), the Fossen forces F (eq. 10, model.dynamics.module_forces),
  a = M^{-1} F with M^{-1} constant (computed once per module);
- per independent joint: the rows A_a, A_b, b (model.joints), Baumgarte terms;
- K = A M^{-1} A^T assembled block-wise straight into banded storage (joint order from
  reverse Cuthill-McKee: block-tridiagonal for a chain) and solved by a banded Cholesky
  factorisation, O(N bw^2); nu_dot = a + M^{-1} A^T lambda (eq. 16 in its M^{-1} form, see
  model.solver).

Compiled once per machine (``cache=True`` writes to ``__pycache__``); later imports load
the cached machine code.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]
Index = NDArray[np.intp]


@njit(cache=True, fastmath=False)
def _rot(q: Array, R: Array) -> None:
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def _cross(a: Array, b: Array, out: Array) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _qmul(p: Array, q: Array, out: Array) -> None:
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]


@njit(cache=True)
def _kirchhoff(m: Array, nu: Array, out: Array) -> None:
    """out = C(nu) nu for a symmetric 6x6 m (Kirchhoff form, model.dynamics.kirchhoff)."""
    h = np.zeros(6)
    for i in range(6):
        s = 0.0
        for k in range(6):
            s += m[i, k] * nu[k]
        h[i] = s
    c = np.zeros(3)
    _cross(nu[3:], h[:3], c)
    out[0], out[1], out[2] = c[0], c[1], c[2]
    _cross(nu[:3], h[:3], c)
    out[3], out[4], out[5] = c[0], c[1], c[2]
    _cross(nu[3:], h[3:], c)
    out[3] += c[0]
    out[4] += c[1]
    out[5] += c[2]


@njit(cache=True)
def _banded_cholesky_solve(ab: Array, bw: int, x: Array) -> None:
    """Solve K x = rhs in place; ab[r - c, c] = K[r, c] (r >= c), overwritten by L."""
    n = x.shape[0]
    for j in range(n):
        s = ab[0, j]
        for k in range(max(0, j - bw), j):
            lik = ab[j - k, k]
            s -= lik * lik
        d = np.sqrt(s)
        ab[0, j] = d
        for i in range(j + 1, min(n, j + bw + 1)):
            s = ab[i - j, j]
            for k in range(max(0, i - bw), j):
                s -= ab[i - k, k] * ab[j - k, k]
            ab[i - j, j] = s / d
    for i in range(n):  # L z = rhs
        s = x[i]
        for k in range(max(0, i - bw), i):
            s -= ab[i - k, k] * x[k]
        x[i] = s / ab[0, i]
    for i in range(n - 1, -1, -1):  # L^T x = z
        s = x[i]
        for k in range(i + 1, min(n, i + bw + 1)):
            s -= ab[k - i, i] * x[k]
        x[i] = s / ab[0, i]


@njit(cache=True)
def rhs_kernel(y: Array, tau: Array, M_RB: Array, M_A: Array, M_inv: Array, D_L: Array,
               D_Q: Array, r_g: Array, r_b: Array, W: Array, B: Array, current: Array,
               alpha: float, qgain: float, ia: Index, ib: Index, ra: Array, rb: Array,
               q_rel_conj: Array, pos: Index, bw: int, row_j: Index, row_s: Index,
               col_j: Index, col_s: Index, dy: Array, lam_out: Array) -> None:
    """dy/dt of the system (see model.system) and the joint multipliers lambda (J, 6)."""
    n = W.shape[0]
    nj = ia.shape[0]
    R = np.zeros((n, 3, 3))
    a_u = np.zeros((n, 6))
    tmp = np.zeros(6)
    c3 = np.zeros(3)
    for i in range(n):
        q = y[3 * n + 4 * i : 3 * n + 4 * i + 4]
        nu = y[7 * n + 6 * i : 7 * n + 6 * i + 6]
        Ri = R[i]
        _rot(q, Ri)
        vc = np.zeros(3)
        for a in range(3):
            vc[a] = Ri[0, a] * current[0] + Ri[1, a] * current[1] + Ri[2, a] * current[2]
        nur = nu.copy()
        nur[0] -= vc[0]
        nur[1] -= vc[1]
        nur[2] -= vc[2]
        F = tau[i].copy()
        _kirchhoff(M_RB[i], nu, tmp)
        for k in range(6):
            F[k] -= tmp[k]
        _kirchhoff(M_A[i], nur, tmp)
        for k in range(6):
            F[k] -= tmp[k] + (D_L[i, k] + D_Q[i, k] * abs(nur[k])) * nur[k]
        # restoring forces g(eta), Fossen eq. 4.6
        fg = np.empty(3)
        fb = np.empty(3)
        for a in range(3):
            fg[a] = W[i] * Ri[2, a]
            fb[a] = -B[i] * Ri[2, a]
        for a in range(3):
            F[a] += fg[a] + fb[a]
        _cross(r_g[i], fg, c3)
        for a in range(3):
            F[3 + a] += c3[a]
        _cross(r_b[i], fb, c3)
        for a in range(3):
            F[3 + a] += c3[a]
        if current[0] != 0.0 or current[1] != 0.0 or current[2] != 0.0:
            _cross(nu[3:], vc, c3)
            for k in range(6):
                F[k] -= M_A[i, k, 0] * c3[0] + M_A[i, k, 1] * c3[1] + M_A[i, k, 2] * c3[2]
        for k in range(6):
            s = 0.0
            for m in range(6):
                s += M_inv[i, k, m] * F[m]
            a_u[i, k] = s
        # kinematics: p_dot = R v, u_dot = 1/2 u (x) [0, w] + gamma/2 (1 - |u|^2) u
        for a in range(3):
            dy[3 * i + a] = Ri[a, 0] * nu[0] + Ri[a, 1] * nu[1] + Ri[a, 2] * nu[2]
        wq = np.array([0.0, nu[3], nu[4], nu[5]])
        qd = np.empty(4)
        _qmul(q, wq, qd)
        nq = 1.0 - (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for a in range(4):
            dy[3 * n + 4 * i + a] = 0.5 * qd[a] + 0.5 * qgain * nq * q[a]
    if nj == 0:
        for i in range(n):
            for k in range(6):
                dy[7 * n + 6 * i + k] = a_u[i, k]
        return
    # joint rows
    Aab = np.zeros((nj, 2, 6, 6))
    G = np.zeros((nj, 2, 6, 6))
    rvec = np.zeros((nj, 6))
    size = 6 * nj
    ab = np.zeros((bw + 1, size))
    Sr = np.zeros((3, 3))
    for j in range(nj):
        a_, b_ = ia[j], ib[j]
        Ra, Rb = R[a_], R[b_]
        Aa, Ab = Aab[j, 0], Aab[j, 1]
        nua = y[7 * n + 6 * a_ : 7 * n + 6 * a_ + 6]
        nub = y[7 * n + 6 * b_ : 7 * n + 6 * b_ + 6]
        Rba = np.zeros((3, 3))
        for r in range(3):
            for c in range(3):
                Rba[r, c] = Rb[0, r] * Ra[0, c] + Rb[1, r] * Ra[1, c] + Rb[2, r] * Ra[2, c]
        # A_a = [[R_A, -R_A S(r_a)], [0, -R_BA]]
        Sr[0, 1], Sr[0, 2], Sr[1, 0] = -ra[j, 2], ra[j, 1], ra[j, 2]
        Sr[1, 2], Sr[2, 0], Sr[2, 1] = -ra[j, 0], -ra[j, 1], ra[j, 0]
        for r in range(3):
            for c in range(3):
                Aa[r, c] = Ra[r, c]
                Aa[r, 3 + c] = -(Ra[r, 0] * Sr[0, c] + Ra[r, 1] * Sr[1, c] + Ra[r, 2] * Sr[2, c])
                Aa[3 + r, 3 + c] = -Rba[r, c]
        Sr[0, 1], Sr[0, 2], Sr[1, 0] = -rb[j, 2], rb[j, 1], rb[j, 2]
        Sr[1, 2], Sr[2, 0], Sr[2, 1] = -rb[j, 0], -rb[j, 1], rb[j, 0]
        for r in range(3):
            for c in range(3):
                Ab[r, c] = -Rb[r, c]
                Ab[r, 3 + c] = Rb[r, 0] * Sr[0, c] + Rb[r, 1] * Sr[1, c] + Rb[r, 2] * Sr[2, c]
            Ab[3 + r, 3 + r] = 1.0
        # b
        ga = np.zeros(3)
        gb = np.zeros(3)
        t1 = np.zeros(3)
        t2 = np.zeros(3)
        _cross(nua[3:], nua[:3], ga)
        _cross(nua[3:], ra[j], t1)
        _cross(nua[3:], t1, t2)
        ga += t2
        _cross(nub[3:], nub[:3], gb)
        _cross(nub[3:], rb[j], t1)
        _cross(nub[3:], t1, t2)
        gb += t2
        bj = rvec[j]
        for r in range(3):
            bj[r] = -(Ra[r, 0] * ga[0] + Ra[r, 1] * ga[1] + Ra[r, 2] * ga[2]) + (
                Rb[r, 0] * gb[0] + Rb[r, 1] * gb[1] + Rb[r, 2] * gb[2])
        for r in range(3):
            t1[r] = Rba[r, 0] * nua[3] + Rba[r, 1] * nua[4] + Rba[r, 2] * nua[5]
        _cross(nub[3:], t1, t2)
        for r in range(3):
            bj[3 + r] = -t2[r]
        if alpha != 0.0:
            pa = y[3 * a_ : 3 * a_ + 3]
            pb = y[3 * b_ : 3 * b_ + 3]
            for r in range(3):
                e = (pa[r] + Ra[r, 0] * ra[j, 0] + Ra[r, 1] * ra[j, 1] + Ra[r, 2] * ra[j, 2]
                     - pb[r] - (Rb[r, 0] * rb[j, 0] + Rb[r, 1] * rb[j, 1] + Rb[r, 2] * rb[j, 2]))
                bj[r] -= alpha * alpha * e
            qa = y[3 * n + 4 * a_ : 3 * n + 4 * a_ + 4].copy()
            qb = y[3 * n + 4 * b_ : 3 * n + 4 * b_ + 4].copy()
            qa /= np.sqrt(np.sum(qa * qa))
            qb /= np.sqrt(np.sum(qb * qb))
            qa[1:] = -qa[1:]
            q1 = np.empty(4)
            q2 = np.empty(4)
            _qmul(qa, qb, q1)
            _qmul(q_rel_conj[j], q1, q2)
            sgn = -1.0 if q2[0] < 0 else 1.0
            for r in range(3):
                bj[3 + r] -= alpha * alpha * 2.0 * sgn * q2[1 + r]
            for r in range(6):
                s = 0.0
                for c in range(6):
                    s += Aa[r, c] * nua[c] + Ab[r, c] * nub[c]
                bj[r] -= 2.0 * alpha * s
        # r = b - A a_u ; G = A M^{-1}
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += Aa[r, c] * a_u[a_, c] + Ab[r, c] * a_u[b_, c]
            bj[r] -= s
        for side in range(2):
            m_ = a_ if side == 0 else b_
            As = Aab[j, side]
            Gs = G[j, side]
            for r in range(6):
                for c in range(6):
                    s = 0.0
                    for k in range(6):
                        s += As[r, k] * M_inv[m_, k, c]
                    Gs[r, c] = s
        # diagonal block, lower triangle, into banded storage
        o = 6 * pos[j]
        for r in range(6):
            for c in range(r + 1):
                s = 0.0
                for k in range(6):
                    s += G[j, 0, r, k] * Aa[c, k] + G[j, 1, r, k] * Ab[c, k]
                ab[r - c, o + c] = s
    for p in range(row_j.shape[0]):
        jr, sr, jc, sc = row_j[p], row_s[p], col_j[p], col_s[p]
        orow, ocol = 6 * pos[jr], 6 * pos[jc]
        for r in range(6):
            for c in range(6):
                s = 0.0
                for k in range(6):
                    s += G[jr, sr, r, k] * Aab[jc, sc, c, k]
                ab[orow + r - (ocol + c), ocol + c] = s
    x = np.empty(size)
    for j in range(nj):
        for r in range(6):
            x[6 * pos[j] + r] = rvec[j, r]
    _banded_cholesky_solve(ab, bw, x)
    Sc = np.zeros((n, 6))
    for j in range(nj):
        for side in range(2):
            m_ = ia[j] if side == 0 else ib[j]
            for c in range(6):
                s = 0.0
                for r in range(6):
                    s += Aab[j, side, r, c] * x[6 * pos[j] + r]
                Sc[m_, c] += s
        for r in range(6):
            lam_out[j, r] = x[6 * pos[j] + r]
    for i in range(n):
        for k in range(6):
            s = a_u[i, k]
            for m in range(6):
                s += M_inv[i, k, m] * Sc[i, m]
            dy[7 * n + 6 * i + k] = s


def pack(M_RB: Array, M_A: Array, M_inv: Array, D_L: Array, D_Q: Array, r_g: Array,
         r_b: Array, W: Array, B: Array, current: Array, alpha: float, qgain: float,
         ia: Index, ib: Index, ra: Array, rb: Array, q_rel_conj: Array, pos: Index, bw: int,
         row_j: Index, row_s: Index, col_j: Index, col_s: Index) -> tuple[Array, Index]:
    """Flatten the kernel's parameters into one float and one integer buffer (one numba
    dispatch per evaluation costs far less with 6 arguments than with 27)."""
    n, nj = len(W), len(ia)
    fbuf = np.concatenate([np.ravel(a) for a in (M_RB, M_A, M_inv, D_L, D_Q, r_g, r_b, W, B,
                                                  current, [alpha, qgain], ra, rb, q_rel_conj)])
    ibuf = np.concatenate([[n, nj, len(row_j), bw], ia, ib, pos, row_j, row_s, col_j,
                           col_s]).astype(np.intp)
    return np.ascontiguousarray(fbuf, dtype=np.float64), ibuf


@njit(cache=True)
def rhs_packed(y: Array, tau: Array, fbuf: Array, ibuf: Index, dy: Array,
               lam_out: Array) -> None:
    """rhs_kernel with its parameters unpacked from the buffers made by ``pack``."""
    n, nj, npairs, bw = ibuf[0], ibuf[1], ibuf[2], ibuf[3]
    o = 0
    M_RB = fbuf[o : o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    M_A = fbuf[o : o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    M_inv = fbuf[o : o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    D_L = fbuf[o : o + 6 * n].reshape((n, 6))
    o += 6 * n
    D_Q = fbuf[o : o + 6 * n].reshape((n, 6))
    o += 6 * n
    r_g = fbuf[o : o + 3 * n].reshape((n, 3))
    o += 3 * n
    r_b = fbuf[o : o + 3 * n].reshape((n, 3))
    o += 3 * n
    W = fbuf[o : o + n]
    o += n
    B = fbuf[o : o + n]
    o += n
    current = fbuf[o : o + 3]
    o += 3
    alpha, qgain = fbuf[o], fbuf[o + 1]
    o += 2
    ra = fbuf[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    rb = fbuf[o : o + 3 * nj].reshape((nj, 3))
    o += 3 * nj
    qrc = fbuf[o : o + 4 * nj].reshape((nj, 4))
    k = 4
    ia = ibuf[k : k + nj]
    k += nj
    ib = ibuf[k : k + nj]
    k += nj
    pos = ibuf[k : k + nj]
    k += nj
    row_j = ibuf[k : k + npairs]
    k += npairs
    row_s = ibuf[k : k + npairs]
    k += npairs
    col_j = ibuf[k : k + npairs]
    k += npairs
    col_s = ibuf[k : k + npairs]
    rhs_kernel(y, tau, M_RB, M_A, M_inv, D_L, D_Q, r_g, r_b, W, B, current, alpha, qgain,
               ia, ib, ra, rb, qrc, pos, bw, row_j, row_s, col_j, col_s, dy, lam_out)


@njit(cache=True)
def lambdas_batch(Y: Array, tau: Array, fbuf: Array, ibuf: Index, lam: Array) -> None:
    """The multipliers lambda (K, J, 6) for states Y (K, 13N) and wrenches tau (K, N, 6)."""
    dy = np.empty(Y.shape[1])
    for k in range(Y.shape[0]):
        rhs_packed(Y[k], tau[k], fbuf, ibuf, dy, lam[k])
