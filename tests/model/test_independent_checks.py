"""Independent physics checks of the simulator.

Each test compares the simulator with a law it must obey that is derived here without the
model's own helpers (model.composite shares kirchhoff/restoring with the simulator, so a
sign error in C(nu) or in the current terms would pass the composite test unnoticed):

- a free assembly (no gravity, no damping) keeps its NED linear and angular momentum: this
  fixes the sign and form of C(nu) nu (Kirchhoff, with r_g != 0 and a full 6x6 M_A) and
  that the joint forces are internal;
- a constant irrotational current is a Galilean shift: the motion in a current v_c equals
  the motion in still water started at the relative velocity, translated by v_c t (this
  fixes M_RB, C_RB on nu and M_A, C_A, D on nu_r, and the M_A [w x R^T v_c; 0] term);
- a damped assembly released at rest in a current reaches the current's velocity in NED;
- the hydrostatic pair's instantaneous roll acceleration off equilibrium is -k sin(d)/I with
  I and k derived by hand below.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from model_builders import SCENARIOS, chain_scenario

import model
from model import InitialState
from model.rotation import quat_from_rpy, rotation_matrix
from model.simulation import integrate, sample_times
from model.system import System


def _ned_momenta(system: System, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total NED linear momentum P = sum R_i (M nu)_1 and angular momentum about the NED
    origin L = sum R_i (M nu)_2 + p_i x R_i (M nu)_1 (body origin p_i), rigid + added mass."""
    n = system.n
    p = y[: 3 * n].reshape(n, 3)
    R = rotation_matrix(y[3 * n : 7 * n].reshape(n, 4))
    nu = y[7 * n :].reshape(n, 6)
    h = np.einsum("nij,nj->ni", system.modules.M, nu)
    P = np.einsum("nij,nj->ni", R, h[:, :3])
    L = np.einsum("nij,nj->ni", R, h[:, 3:]) + np.cross(p, P)
    return P.sum(axis=0), L.sum(axis=0)


@pytest.mark.parametrize("path", ["fast", "reference"])
def test_free_assembly_conserves_ned_momentum(path):
    """Kirchhoff: d/dt(R h1) = R(h1_dot + w x h1) = 0 and d/dt(R h2 + p x R h1) = 0 when no
    external force acts. Three heterogeneous modules (r_g != 0, full 6x6 added mass, skewed
    3-D joints) tumble for 10 s with W = B = 0 and no damping. Measured drift ~1e-10
    relative; flipping the sign of C(nu) nu gives ~1 relative, dropping its v x h1 term
    ~3e-2 relative in L."""
    rng = np.random.default_rng(3)
    sc = chain_scenario(3, rng, damping=False, skew=True)
    modules = {k: dataclasses.replace(m, weight=0.0, buoyancy=0.0)
               for k, m in sc.modules.items()}
    first = next(iter(sc.initial))
    init = sc.initial[first]
    spin = InitialState(init.position, init.quaternion, [0.3, -0.2, 0.1, 1.1, -0.8, 0.6])
    sc = dataclasses.replace(sc, modules=modules, initial={first: spin})
    assert all(np.abs(m.r_g).max() > 1e-3 for m in modules.values())
    assert all(np.abs(m.added_mass - np.diag(np.diag(m.added_mass))).max() > 1e-2
               for m in modules.values())
    system = System(sc, path=path)
    traj = integrate(system, sample_times(10.0, 5.0))
    P0, L0 = _ned_momenta(system, traj.y[0])
    w = traj.y[:, 7 * system.n + 3 : 7 * system.n + 6]
    assert np.min(w @ w[0]) < 0  # it tumbles: the first module's spin reverses direction
    dP = max(np.abs(_ned_momenta(system, y)[0] - P0).max() for y in traj.y)
    dL = max(np.abs(_ned_momenta(system, y)[1] - L0).max() for y in traj.y)
    print(f"momentum drift {dP:.2e} of {np.abs(P0).max():.3g}, {dL:.2e} of {np.abs(L0).max():.3g}")
    assert dP < 1e-7 * np.abs(P0).max()
    assert dL < 1e-7 * np.abs(L0).max()


@pytest.mark.parametrize("path", ["fast", "reference"])
def test_uniform_current_is_a_galilean_shift(path):
    """With a constant irrotational current v_c (Assumption 1) the motion relative to the
    water is the motion in still water: p_c(t) = p_s(t) + v_c t, u_c = u_s, where the
    still-water run starts at nu_0 - [R_0^T v_c; 0]. Damped, 3 heterogeneous modules,
    spinning (w != 0, so M_A [w x R^T v_c; 0] matters: without it the paths part by 0.8 m;
    with C_RB evaluated at nu_r instead of nu by 2 m). Measured agreement ~2e-10 m."""
    rng = np.random.default_rng(11)
    sc = chain_scenario(3, rng, damping=True, skew=True)
    vc = np.array([0.3, -0.2, 0.1])
    first = next(iter(sc.initial))
    init = sc.initial[first]
    nu0 = np.array([0.1, 0.2, -0.1, 0.8, -0.5, 0.4])
    R0 = rotation_matrix(init.quaternion)
    nu_still = nu0 - np.r_[R0.T @ vc, 0.0, 0.0, 0.0]
    in_current = dataclasses.replace(
        sc, current=tuple(vc), initial={first: InitialState(init.position, init.quaternion, nu0)})
    still = dataclasses.replace(
        sc, current=(0.0, 0.0, 0.0),
        initial={first: InitialState(init.position, init.quaternion, nu_still)})
    t = sample_times(10.0, 5.0)
    a = integrate(System(in_current, path=path), t).y
    b = integrate(System(still, path=path), t).y
    n = 3
    pa = a[:, : 3 * n].reshape(-1, n, 3)
    pb = b[:, : 3 * n].reshape(-1, n, 3) + t[:, None, None] * vc
    assert np.abs(pa[-1] - pa[0]).max() > 1.0  # it moves
    assert np.abs(pa - pb).max() < 1e-8
    assert np.abs(a[:, 3 * n : 7 * n] - b[:, 3 * n : 7 * n]).max() < 1e-8


def test_damped_pair_released_at_rest_drifts_to_the_current():
    """The heterogeneous pair of scenario 3 (Table III module + the small module), no
    thrust, released at rest in a 3-D current: D(nu_r) nu_r drives nu_r -> 0, so both
    modules end at the current's NED velocity without rotating. The slowest mode is surge,
    X_u/(m + X_udot) ~ 0.03 1/s: after 30 s the error is 0.033 m/s, after 300 s 5e-6 m/s."""
    sc = model.load_scenario(SCENARIOS / "hydrodynamic_small.toml")
    vc = np.array([0.2, -0.15, 0.05])
    sc = dataclasses.replace(sc, inputs={}, current=tuple(vc))
    system = System(sc)
    traj = integrate(system, np.array([0.0, 30.0, 300.0]))
    errors = []
    for y in traj.y:
        s = system.split(y)
        v_ned = np.einsum("nij,nj->ni", s.R, s.nu[:, :3])
        errors.append(np.abs(v_ned - vc).max())
    assert errors[0] == pytest.approx(0.2)
    assert errors[1] < 0.1
    assert errors[2] < 5e-5
    assert np.abs(system.split(traj.y[-1]).nu[:, 3:]).max() < 1e-4


# ---------------------------------------------------------------- hydrostatic linearisation

D_ROD = 0.298  # m, each CG from the rod's midpoint


def hand_roll_inertia_and_stiffness(p: model.ModuleParams) -> tuple[float, float]:
    """Composite roll inertia I (kg m^2) and restoring stiffness k (N m/rad), by hand.

    With W = B and identical modules there is no net force and the translational inertia of
    each module is isotropic (Table I: X_udot = Y_vdot = Z_wdot = 7.06 kg), so the pair
    rolls about x_A (= x_B) through the rod's midpoint. Each CG is d = 0.298 m from that
    axis: A moves along z_A, B along y_B (both 7.06 kg added mass), so

        I = 2 (I_xx + K_pdot + (m + Z_wdot) d^2) = 2 (0.13 + 0 + 21.06 * 0.088804)
          = 4.00042 kg m^2.

    (The Schur complement 1/(M_c^-1)_44 of the composite's 6x6 inertia gives the same.)
    Each module contributes the couple B BG sin(angle of its CB offset from the vertical);
    B's offset, rotated by Rx(+90 deg), lies along +y_A, so the two offsets add to a vector
    of length sqrt(2) BG and the moment is -sqrt(2) B BG sin(delta):

        k = sqrt(2) * 14 * 9.80665 * 0.0114 = 2.21344 N m/rad,

    omega_0 = sqrt(k/I) = 0.74384 rad/s (undamped period 8.4469 s); with the linear damping
    c = 2 (K_p + Z_w d^2) = 0.215 N m s, zeta = 0.0361 and the damped period is 8.4524 s
    (the 12x12 linearisation of the composite gives 8.45244 s)."""
    inertia = 2 * (p.inertia[0, 0] + p.added_mass[3, 3] + (p.mass + p.added_mass[2, 2]) * D_ROD**2)
    k = math.sqrt(2) * p.buoyancy * -p.r_b[2]
    return inertia, k


def test_hand_values_of_the_hydrostatic_pair():
    p = model.load_scenario(SCENARIOS / "hydrostatic.toml").modules["A"]
    inertia, k = hand_roll_inertia_and_stiffness(p)
    assert inertia == pytest.approx(4.00042448, rel=1e-8)
    assert k == pytest.approx(2.21344411, rel=1e-8)


@pytest.mark.parametrize("path", ["fast", "reference"])
@pytest.mark.parametrize("delta_deg", [2.0, -10.0, 30.0])
def test_hydrostatic_pair_roll_acceleration_off_equilibrium(path, delta_deg):
    """At rest every velocity term vanishes, so the constrained accelerations are exact:
    p_dot_A = -k sin(delta) / I, q_dot = r_dot = 0, and A's CG accelerates about the rod's
    midpoint, v_dot_A = p_dot x (-d y_A) = [0, 0, -d p_dot] (A's frame), B's CG the
    opposite way in NED. No integration: agreement to round-off."""
    sc = model.load_scenario(SCENARIOS / "hydrostatic.toml")
    p = sc.modules["A"]
    inertia, k = hand_roll_inertia_and_stiffness(p)
    delta = math.radians(delta_deg)
    phi = -math.pi / 4 + delta
    sc = dataclasses.replace(sc, initial={"A": InitialState([0, 0, 1.0], quat_from_rpy(phi, 0, 0))})
    system = System(sc, path=path)
    y = system.initial_state()
    acc = system.accelerations(0.0, y)
    expected = -k * math.sin(delta) / inertia
    assert acc[0, 3] == pytest.approx(expected, rel=1e-10)
    assert np.abs(acc[0, 4:]).max() < 1e-12
    assert np.allclose(acc[0, :3], [0.0, 0.0, -D_ROD * expected], atol=1e-12)
    s = system.split(y)
    a_ned = np.einsum("nij,nj->ni", s.R, acc[:, :3])
    assert np.allclose(a_ned[0], -a_ned[1], atol=1e-12)


@pytest.mark.parametrize("rel_deg, phi_eq_deg", [(90.0, -45.0), (-90.0, 45.0)])
def test_hydrostatic_equilibrium_sign_follows_the_relative_attitude(rel_deg, phi_eq_deg):
    """B rolled by +-90 deg about x relative to A, z_B along the rod (the joint point 0.298 m
    along z_B or -z_B from B): B's CB offset lies along +-y_A, so the summed offset
    d [0, +-1, -1] points up at A's roll -+45 deg. At rest there the accelerations vanish;
    at the mirrored angle they do not."""
    sc = model.load_scenario(SCENARIOS / "hydrostatic.toml")
    rod = sc.joints[0]
    sign = 1.0 if rel_deg > 0 else -1.0
    joint = model.Joint(rod.name, "A", "B", [0.0, D_ROD, 0.0], [0.0, 0.0, sign * D_ROD],
                        quat_from_rpy(math.radians(rel_deg), 0.0, 0.0))
    for phi_deg, still in ((phi_eq_deg, True), (-phi_eq_deg, False)):
        init = InitialState([0, 0, 1.0], quat_from_rpy(math.radians(phi_deg), 0, 0))
        system = System(dataclasses.replace(sc, joints=(joint,), initial={"A": init}))
        y = system.initial_state()
        s = system.split(y)
        assert np.allclose(s.p[1] - s.p[0], s.R[0] @ [0.0, 0.596, 0.0], atol=1e-12)
        acc = np.abs(system.accelerations(0.0, y)).max()
        assert (acc < 1e-12) if still else (acc > 1e-3), (phi_deg, acc)


def test_rigid_body_coriolis_is_fossen_eq_3_60():
    """C_RB(nu) nu by Kirchhoff's form (model.dynamics.kirchhoff with M_RB, r_g != 0) equals
    Fossen's (2011) linear-velocity-independent parametrisation, eq. 3.60:
    C_RB = [[m S(w), -m S(w) S(r_g)], [m S(r_g) S(w), -S(I_o w)]], I_o = I_g - m S(r_g)^2."""
    from model_builders import make_module

    from model.dynamics import kirchhoff
    from model.rotation import skew

    rng = np.random.default_rng(21)
    for _ in range(20):
        p = make_module(rng)
        m, S_g = p.mass, skew(p.r_g)
        nu = rng.normal(size=6)
        S_w = skew(nu[3:])
        I_o = p.inertia - m * S_g @ S_g
        C = np.block([[m * S_w, -m * S_w @ S_g], [m * S_g @ S_w, -skew(I_o @ nu[3:])]])
        got = kirchhoff(p.M_RB[None], nu[None])[0]
        assert np.allclose(got, C @ nu, rtol=1e-12, atol=1e-12)
        assert abs(nu @ got) < 1e-12 * np.abs(C @ nu).max()  # skew: no power


@pytest.mark.parametrize("path", ["fast", "reference"])
def test_rod_load_of_a_pair_with_a_heavy_module_by_hand(path):
    """Scenario 2's identical pair at rest, level, with A made 5 N heavier (W_A = B_A + 5).
    By hand (no rotation yet, so only the inertias act; m' = m + Z_wdot, I' = I_xx + K_pdot,
    the pair's inertia about its midpoint I = 2 (I' + m' d^2)): the net force D = 5 N at A's
    CG, d = 0.298 m from the midpoint, gives v_dot_mid = D / (2 m') down and
    p_dot = -d D / I. B's CG accelerates by D/(2 m') - d^2 D / I down, so the rod pushes B
    down with f = m' (D/(2 m') - d^2 D/I) = 0.166317 N and A up with the same force. About
    the joint point the moment vanishes: B's own rotation needs I' p_dot = -d f + m_x,
    and I' p_dot + d f = d D (1/2 - (I' + m' d^2)/I) = 0. Reported on A at the joint point,
    A's frame: [0, 0, -f, 0, 0, 0]. (A moment about A's CG instead would read -d f in mx.)"""
    sc = model.load_scenario(SCENARIOS / "hydrodynamic_identical.toml")
    p = sc.modules["A"]
    heavy = dataclasses.replace(p, weight=p.buoyancy + 5.0)
    system = System(dataclasses.replace(sc, modules={"A": heavy, "B": sc.modules["B"]}),
                    path=path)
    y = system.initial_state()
    m1 = p.mass + p.added_mass[2, 2]
    i1 = p.inertia[0, 0] + p.added_mass[3, 3]
    inertia = 2 * (i1 + m1 * D_ROD**2)
    f = m1 * (5.0 / (2 * m1) - D_ROD**2 * 5.0 / inertia)
    assert f == pytest.approx(0.166317, abs=1e-6)
    acc = system.accelerations(0.0, y)
    assert acc[0, 3] == pytest.approx(-D_ROD * 5.0 / inertia, rel=1e-10)
    assert acc[1, 2] == pytest.approx(f / m1, rel=1e-10)
    load = system.joint_loads(0.0, y)[0]
    assert np.allclose(load, [0.0, 0.0, -f, 0.0, 0.0, 0.0], rtol=0, atol=1e-11)
