"""The assembled multi-body system: state layout, initial placement, right-hand side.

State vector y (13 N): positions p (N, 3, NED, m), quaternions u (N, 4), body velocities
nu (N, 6), each block stored module after module: y = [p.ravel(), u.ravel(), nu.ravel()].
The right-hand side per module is p_dot = R(u) v, u_dot = T_u(u) w (eqs. 2-4, with a
norm-keeping term), nu_dot from the Udwadia–Kalaba solve (eq. 16) of the Fossen dynamics
(eq. 10) under the rigid joints' rows, with Baumgarte stabilisation
b <- b - 2 alpha A s - alpha^2 c (c: joint position and attitude errors).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from model.dynamics import ModuleSet, module_forces
from model.errors import ScenarioError
from model.joints import (
    Joint,
    JointSet,
    constraint_blocks,
    constraint_errors,
    constraint_rates,
    dense_matrix,
)
from model.rotation import quat_conjugate, quat_multiply, quat_rate, rotation_matrix
from model.scenario import InitialState, Scenario
from model.solver import (
    BandedSolver,
    ReferenceSolver,
    independent_joints,
    multipliers_reference,
    solve_reference,
)

Array = NDArray[np.float64]
QUAT_GAIN = 1.0  # 1/s, gamma of the quaternion norm-keeping term
CONSISTENCY_TOL = 1e-6  # m / rad: given initial states must satisfy the joints this well


@dataclass(frozen=True)
class StateView:
    """The state split into per-module arrays (views into y where possible)."""

    p: Array
    u: Array
    nu: Array
    R: Array


class System:
    """A scenario compiled for integration.

    Attributes:
        modules: ModuleSet (stacked parameters); joints: JointSet (all joints);
        tree: indices of the independent joints (a spanning forest) used by the fast solve.
    """

    def __init__(self, scenario: Scenario, path: str | None = None,
                 baumgarte: float | None = None) -> None:
        self.scenario = scenario
        self.names = tuple(scenario.modules)
        self.modules = ModuleSet.build(self.names, list(scenario.modules.values()))
        self.joints = JointSet.build(scenario.joints, self.names)
        self.n = len(self.names)
        self.tree = independent_joints(self.n, self.joints.ia, self.joints.ib)
        self.tree_joints = JointSet.build([scenario.joints[j] for j in self.tree], self.names)
        settings = scenario.solver
        self.path = settings.path if path is None else path
        self.alpha = settings.baumgarte if baumgarte is None else baumgarte
        self.current = np.array(scenario.current, dtype=float)
        self.banded = BandedSolver(self.modules, self.tree_joints)
        if self.path == "reference":
            self.solver: BandedSolver | ReferenceSolver = ReferenceSolver(self.modules,
                                                                          self.joints)
            self.rows = self.joints
        else:
            self.solver = self.banded
            self.rows = self.tree_joints
        self._kernel_args = self._pack_kernel() if self.path == "fast" else None
        self._lam = np.empty((self.tree_joints.n, 6))
        self._kernel_loads: tuple[Array, NDArray[np.intp]] | None = None
        self._zero_tau = np.zeros((self.n, 6))
        self._inputs = []
        for k, key in enumerate(self.modules.thruster_names):
            signal = scenario.inputs.get(key)
            if signal is None:
                continue
            mod, _, thr = key.partition(".")
            curve = scenario.modules[mod].thruster(thr).curve
            self._inputs.append((k, signal, curve))

    # ------------------------------------------------------------------ state helpers

    def split(self, y: Array) -> StateView:
        n = self.n
        p = y[: 3 * n].reshape(n, 3)
        u = y[3 * n : 7 * n].reshape(n, 4)
        nu = y[7 * n :].reshape(n, 6)
        return StateView(p, u, nu, rotation_matrix(u))

    def pack(self, p: Array, u: Array, nu: Array) -> Array:
        return np.concatenate([np.ravel(p), np.ravel(u), np.ravel(nu)])

    def thrusts(self, t: float) -> Array:
        """Thrust of every thruster (T,), N, at time t."""
        f = np.zeros(len(self.modules.thruster_names))
        for k, signal, curve in self._inputs:
            v = signal(t)
            f[k] = curve.thrust(v) if signal.kind == "pwm" else v
        return f

    def applied(self, t: float) -> Array:
        """Thruster wrenches per module (N, 6), body frame."""
        if not self._inputs:
            return self._zero_tau
        return (self.modules.thruster_map @ self.thrusts(t)).reshape(self.n, 6)

    def breakpoints(self) -> Array:
        """Input discontinuity times (s)."""
        times = [sig.breakpoints() for _, sig, _ in self._inputs]
        return np.unique(np.concatenate(times)) if times else np.empty(0)

    # ------------------------------------------------------------------ the internals

    def unconstrained(self, t: float, y: Array) -> tuple[Array, Array]:
        """Per-module forces F (N, 6) (M nu_dot = F) and unconstrained accelerations
        a = M^{-1} F (N, 6), body frame, for state y at time t."""
        return self._unconstrained(t, self.split(y))

    def _unconstrained(self, t: float, s: StateView) -> tuple[Array, Array]:
        F = module_forces(self.modules, s.R, s.nu, self.current, self.applied(t))
        return F, np.einsum("nij,nj->ni", self.modules.M_inv, F)

    def constraint_rows(self, y: Array, stabilised: bool = False,
                        joints: JointSet | None = None) -> tuple[Array, Array]:
        """Dense constraint matrix A (6J, 6N) and vector b (6J,) of eq. 14 at state y, for
        all joints (or ``joints``), optionally with the Baumgarte terms in b."""
        js = self.joints if joints is None else joints
        s = self.split(y)
        A_a, A_b, b = constraint_blocks(js, s.R, s.nu)
        if stabilised and self.alpha:
            b = b - self._baumgarte(js, s, A_a, A_b)
        return dense_matrix(js, A_a, A_b, self.n), b.ravel()

    def _baumgarte(self, js: JointSet, s: StateView, A_a: Array, A_b: Array) -> Array:
        pos, att = constraint_errors(js, s.p, s.u, s.R)
        rates = constraint_rates(js, A_a, A_b, s.nu)
        a = self.alpha
        return 2.0 * a * rates + a * a * np.concatenate([pos, att], axis=1)

    def residuals(self, y: Array) -> tuple[Array, Array]:
        """Joint position (m) and attitude (rad) error norms (J,) at state y."""
        s = self.split(y)
        pos, att = constraint_errors(self.joints, s.p, s.u, s.R)
        return np.linalg.norm(pos, axis=1), np.linalg.norm(att, axis=1)

    def accelerations(self, t: float, y: Array) -> Array:
        """Constrained nu_dot (N, 6) at state y (the chosen solver, stabilised rows)."""
        return self._accelerations(t, self.split(y))

    def _accelerations(self, t: float, s: StateView) -> Array:
        _, a_u = self._unconstrained(t, s)
        if self.rows.n == 0:
            return a_u
        A_a, A_b, b = constraint_blocks(self.rows, s.R, s.nu)
        if self.alpha:
            b = b - self._baumgarte(self.rows, s, A_a, A_b)
        return self.solver.accelerations(A_a, A_b, b, a_u)

    def _pack_kernel(self, alpha: float | None = None) -> tuple[Array, NDArray[np.intp]]:
        from model.kernels import pack

        ms, js, bs = self.modules, self.tree_joints, self.banded
        pairs = (bs.row_j, bs.row_s, bs.col_j, bs.col_s)
        return pack(ms.M_RB, ms.M_A, ms.M_inv, ms.D_L, ms.D_Q, ms.r_g, ms.r_b, ms.W, ms.B,
                    self.current, float(self.alpha if alpha is None else alpha),
                    float(QUAT_GAIN), js.ia, js.ib,
                    js.r_a, js.r_b, js.q_rel_conj, bs.pos, int(bs.bw), *pairs)

    def rhs_fast(self, t: float, y: Array, lam: Array | None = None) -> Array:
        """dy/dt by the compiled kernel (model.kernels); fills ``lam`` (J_tree, 6) with
        the multipliers of the independent joints when given."""
        from model.kernels import rhs_packed

        if self._kernel_args is None:
            self._kernel_args = self._pack_kernel()
        fbuf, ibuf = self._kernel_args
        dy = np.empty_like(y)
        out = self._lam if lam is None else lam
        rhs_packed(y, self.applied(t), fbuf, ibuf, dy, out)
        return dy

    def ode_function(self) -> Callable[[float, Array], Array]:
        """The fastest callable f(t, y) -> dy/dt on the chosen path (what the integrators
        call: on the fast path a closure straight onto the compiled kernel)."""
        if self._kernel_args is None:
            return self.rhs
        from model.kernels import rhs_packed

        fbuf, ibuf = self._kernel_args
        lam = self._lam
        applied = self.applied
        zero = self._zero_tau if not self._inputs else None

        def f(t: float, y: Array) -> Array:
            dy = np.empty(y.shape[0])
            rhs_packed(y, applied(t) if zero is None else zero, fbuf, ibuf, dy, lam)
            return dy

        return f

    def rhs(self, t: float, y: Array) -> Array:
        """dy/dt for scipy.integrate.solve_ivp (the solver path of the settings)."""
        if self._kernel_args is not None:
            return self.rhs_fast(t, y)
        s = self.split(y)
        nu_dot = self._accelerations(t, s)
        p_dot = np.einsum("nij,nj->ni", s.R, s.nu[:, :3])
        u_dot = quat_rate(s.u, s.nu[:, 3:], QUAT_GAIN)
        return np.concatenate([p_dot.ravel(), u_dot.ravel(), nu_dot.ravel()])

    def joint_loads(self, t: float, y: Array) -> Array:
        """Per joint (J, 6): force (N) and moment (N m) that the joint exerts on module A at
        the joint point, in A's body frame (lambda of eq. 15 from the unstabilised rows; the
        joint exerts the opposite wrench on B). Without redundant joints lambda is unique
        and comes from the compiled kernel on the fast path; with a closed loop it is the
        minimum-norm lambda of the dense reference."""
        loads: Array = self.joint_loads_batch(np.array([t]), y[None])[0]
        return loads

    def joint_loads_batch(self, t: Array, Y: Array) -> Array:
        """joint_loads for samples t (K,) and states Y (K, 13N) -> (K, J, 6)."""
        K, nj = len(t), self.joints.n
        if nj == 0:
            return np.zeros((K, 0, 6))
        lam = np.empty((K, nj, 6))
        if self.path == "fast" and len(self.tree) == nj:
            from model.kernels import lambdas_batch

            if self._kernel_loads is None:
                self._kernel_loads = self._pack_kernel(alpha=0.0)  # plain rows of eq. 14
            fbuf, ibuf = self._kernel_loads
            tau = np.array([self.applied(tk) for tk in t]).reshape(K, self.n, 6)
            lam_t = np.empty((K, nj, 6))
            lambdas_batch(np.ascontiguousarray(Y), tau, fbuf, ibuf, lam_t)
            lam[:, self.tree] = lam_t
        else:
            for k in range(K):
                _, a_u = self.unconstrained(t[k], Y[k])
                A, b = self.constraint_rows(Y[k], stabilised=False)
                lam[k] = multipliers_reference(self.modules, A, b, a_u.ravel()).reshape(-1, 6)
        n = self.n
        R = rotation_matrix(Y[:, 3 * n : 7 * n].reshape(K, n, 4))
        return loads_from_multipliers(self.joints, R, lam)

    def reference_accelerations(self, t: float, y: Array) -> tuple[Array, Array]:
        """(nu_dot, S_c) from the dense eq. 16/15 with all joints, stabilised rows."""
        _, a_u = self.unconstrained(t, y)
        A, b = self.constraint_rows(y, stabilised=True)
        s_dot, S_c = solve_reference(self.modules, A, b, a_u.ravel())
        return s_dot.reshape(-1, 6), S_c.reshape(-1, 6)

    # ------------------------------------------------------------------ initial state

    def initial_state(self) -> Array:
        """y0 from the scenario: given modules as stated, the others placed by the joints
        (rigidly: pose and velocity of the rigid assembly). Raises ScenarioError when a
        module cannot be reached or given states contradict a joint."""
        sc = self.scenario
        states: dict[str, InitialState] = dict(sc.initial)
        adjacency: dict[str, list[tuple[Joint, str]]] = {n: [] for n in self.names}
        for j in sc.joints:
            adjacency[j.a].append((j, j.b))
            adjacency[j.b].append((j, j.a))
        queue = deque(states)
        while queue:
            cur = queue.popleft()
            for joint, other in adjacency[cur]:
                if other in states:
                    continue
                states[other] = _place(joint, cur, states[cur])
                queue.append(other)
        missing = [n for n in self.names if n not in states]
        if missing:
            raise ScenarioError(sc.source, f"modules {missing} have no initial state and no "
                                "joint path to one; add [initial.NAME] or a joint")
        p = np.array([states[n].position for n in self.names])
        u = np.array([states[n].quaternion for n in self.names])
        nu = np.array([states[n].velocity for n in self.names])
        y0 = self.pack(p, u, nu)
        pos, att = self.residuals(y0)
        A, _ = self.constraint_rows(y0)
        rate = np.abs(A @ nu.ravel()).reshape(-1, 6).max(axis=1) if self.joints.n else []
        for k, joint in enumerate(sc.joints):
            if pos[k] > CONSISTENCY_TOL or att[k] > CONSISTENCY_TOL or rate[k] > CONSISTENCY_TOL:
                raise ScenarioError(
                    sc.source, f"initial states violate joint {joint.name!r} (position error "
                    f"{pos[k]:.3g} m, attitude error {att[k]:.3g} rad, rate error {rate[k]:.3g}); "
                    "give [initial] for one module of each rigid group only, or make the loop close"
                )
        return y0


def loads_from_multipliers(js: JointSet, R: Array, lam: Array) -> Array:
    """Joint wrenches on module A (..., J, 6) from lambda (..., J, 6) with S_c = A^T lambda:
    the position rows carry the NED force lambda_pos on A at the joint point, the attitude
    rows the moment -R_B lambda_att (NED) on A; both returned in A's body frame.
    R: (..., N, 3, 3)."""
    Ra, Rb = R[..., js.ia, :, :], R[..., js.ib, :, :]
    force = np.einsum("...jki,...jk->...ji", Ra, lam[..., :3])
    moment = -np.einsum("...jki,...jkl,...jl->...ji", Ra, Rb, lam[..., 3:])
    return np.concatenate([force, moment], axis=-1)


def _place(joint: Joint, known: str, state: InitialState) -> InitialState:
    """The initial state of the module at the other end of ``joint`` from ``known``."""
    R_rel = joint.R_rel
    Rk = rotation_matrix(state.quaternion)
    v, w = state.velocity[:3], state.velocity[3:]
    if known == joint.a:
        q = quat_multiply(state.quaternion, joint.q_rel)
        Ro = Rk @ R_rel
        point = state.position + Rk @ joint.r_a
        v_point = Rk @ (v + np.cross(w, joint.r_a))
        r_other = joint.r_b
    else:
        q = quat_multiply(state.quaternion, quat_conjugate(joint.q_rel))
        Ro = Rk @ R_rel.T
        point = state.position + Rk @ joint.r_b
        v_point = Rk @ (v + np.cross(w, joint.r_b))
        r_other = joint.r_a
    w_other = Ro.T @ Rk @ w
    position = point - Ro @ r_other
    v_other = Ro.T @ v_point - np.cross(w_other, r_other)
    q = q / np.linalg.norm(q)
    return InitialState(position, q, np.concatenate([v_other, w_other]))
