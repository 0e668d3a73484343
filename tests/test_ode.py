"""Tests of the thesis's ODE plant (impact_lfd.ode, section 4-2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_lfd import kinematics
from impact_lfd.errors import SimulationDiverged
from impact_lfd.ode import OdePlant, energy, jacobian, ode_forces, rhs
from impact_lfd.params import Departures, ModelParams, Params, SimParams
from impact_lfd.state import BOX, EE1, EE2, NQ, THETA, Contacts, State

AS_WRITTEN = Params(departures=Departures.as_written())
STABILIZED = Params(departures=Departures.stabilized())
#: the two settling tests below were written for 25 N s/m of corner damping (their restitution and times)
DAMPED = Params(departures=Departures.stabilized().replace(ground_damping=25.0))
VARIANTS = pytest.mark.parametrize("params", [AS_WRITTEN, STABILIZED], ids=["as_written", "stabilized"])


def far_q(x_b=0.0, y_b=0.5, theta=0.0) -> np.ndarray:
    """Box at (x_b, y_b, theta), end effectors far away at (-1, 0.5) and (2, 0.5)."""
    return np.array([x_b, y_b, theta, -1.0, 0.5, 2.0, 0.5])


def hold_u(m: ModelParams) -> np.ndarray:
    """Inputs that hold free end effectors against gravity."""
    return np.array([0.0, m.m_1 * m.g, 0.0, m.m_2 * m.g])


def make(params: Params, q, qd=None, **kw) -> OdePlant:
    p = OdePlant(params, **kw)
    p.reset(State(np.asarray(q, float), np.zeros(NQ) if qd is None else np.asarray(qd, float)))
    return p


def random_state(rng, model: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Tilted box near the floor, end effectors near/inside its sides, random velocities."""
    th = 0.1 * rng.standard_normal()
    q = np.zeros(NQ)
    q[BOX] = [0.1 * rng.standard_normal(), model.h_b / 2 - 2e-3 * rng.random(), th]
    R = kinematics.R_AB(th)
    for sl, side in ((EE1, -1.0), (EE2, 1.0)):
        r = [side * model.w_b / 2 + 2e-3 * rng.standard_normal(), 0.03 * rng.standard_normal()]
        q[sl] = q[:2] + R @ np.array(r)
    qd = 0.01 * rng.standard_normal(NQ)
    return q, qd


# --------------------------------------------------------------------------
# interface


def test_interface_and_state_copy():
    p = make(STABILIZED, far_q())
    assert p.name == "ode" and p.params is STABILIZED
    s = p.state
    assert isinstance(s, State) and s.q.shape == (NQ,) and s.qd.shape == (NQ,) and s.t == 0.0
    s.q[:] = 99.0                                   # a copy: the plant is untouched
    assert p.state.q[1] == 0.5
    p.step(hold_u(STABILIZED.model))
    assert p.state.t == pytest.approx(STABILIZED.sim.dt)
    c = p.contacts()
    assert isinstance(c, Contacts)
    for a in (c.delta, c.delta_dot, c.lambda_N, c.lambda_T, c.on_shelf):
        assert a.shape == (4,)
    assert OdePlant().params == Params()


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        OdePlant().step(np.zeros(4))


def test_free_flight_is_gravity():
    """No contact: (4-2) is u + m g on the end effectors and m_b g on the box."""
    m = AS_WRITTEN.model
    x = np.concatenate([far_q(), np.arange(NQ) * 0.1])
    u = np.array([1.0, 2.0, 3.0, 4.0])
    xd = rhs(0.0, x, u, AS_WRITTEN)
    np.testing.assert_array_equal(xd[:NQ], x[NQ:])
    np.testing.assert_allclose(xd[NQ:], [0, -m.g, 0, 1 / m.m_1, 2 / m.m_1 - m.g, 3 / m.m_2, 4 / m.m_2 - m.g])
    # joint damping departure: -b qd_ee
    b = STABILIZED.departures.ee_joint_damping
    xd = rhs(0.0, x, u, STABILIZED)
    np.testing.assert_allclose(xd[NQ + 3:], [1 - b * 0.3, 2 - m.g - b * 0.4, 3 - b * 0.5, 4 - m.g - b * 0.6])


# --------------------------------------------------------------------------
# model consistency


def test_indentations_match_kinematics():
    """The fast scalar model uses the same delta, delta_dot, shelf switch as kinematics.indentations."""
    from impact_lfd.ode import _Consts, _eval

    rng = np.random.default_rng(1)
    m = STABILIZED.model
    for _ in range(20):
        q, qd = random_state(rng, m)
        q[0] += rng.choice([0.0, m.x_shelf])         # some over the shelf
        d, dd, sh = kinematics.indentations(q, qd, m)
        _, _, _, (d2, dd2, sh2), _ = _eval(np.concatenate([q, qd]), None, _Consts(STABILIZED), False)
        np.testing.assert_allclose(d2, d, rtol=0, atol=1e-15)
        np.testing.assert_allclose(dd2, dd, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(sh2, sh)


@VARIANTS
@pytest.mark.parametrize("ported", [True, False], ids=["ported_step", "scipy_step"])
def test_restarted_radau_integrates_each_period_as_solve_ivp_does(params, ported, monkeypatch):
    """The plant's one Radau restarted per control period, with the ported step (``ode._radau_step``) or
    scipy's own, gives the bits of a solve_ivp call per period (scipy's Radau): a tilted box dropped on
    the floor while an end effector is driven into its side, through the impacts."""
    import impact_lfd.ode as ode

    assert ode._PORTED                                   # the installed scipy has what the port reads
    monkeypatch.setattr(ode, "_PORTED", ported)
    m = params.model
    q0 = far_q(0.0, m.h_b / 2 + 0.01, 0.05)
    q0[3:5] = [-m.w_b / 2 - 0.02, m.h_b / 2 + 0.01]
    plants = [make(params, q0), make(params, q0)]
    plants[1]._restart = False
    u = hold_u(m) + np.array([40.0, 0.0, 0.0, 0.0])
    peak = np.zeros(4)
    for _ in range(150):
        for p in plants:
            p.step(u)
        peak = np.maximum(peak, plants[0].contacts().lambda_N)
    a, b = (p.state for p in plants)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd) and a.t == b.t
    assert plants[0].stats == plants[1].stats
    assert peak[0] > 0 and peak[2:].max() > 0                     # the end effector hit the box, the box the floor


@VARIANTS
def test_integrator_rhs_is_the_models_accelerations_bit_for_bit(params):
    """``_qdd`` (what Radau integrates) gives ``_eval``'s accelerations to the last bit: contacts open and
    closed, over the floor and the shelf, the exponential clipped, a corner's damped force below zero,
    with and without an input, at n = 1 and n = 1.3."""
    from impact_lfd.ode import EXP_CLIP, _Consts, _eval, _qdd

    rng = np.random.default_rng(7)
    m = params.model
    seen = set()
    for n_ccm in (m.n_ccm, 1.3):
        p = params.replace(model=m.replace(n_ccm=n_ccm))
        C = _Consts(p)
        for i in range(400):
            q, qd = random_state(rng, p.model)
            q[0] += rng.choice([0.0, m.x_shelf - 0.5 * m.w_b, m.x_shelf])    # floor, straddling, shelf
            q[1] += rng.choice([0.0, m.y_shelf])
            # the last: an indentation rate of about 10 EXP_CLIP / a, the exponential clipped
            qd *= rng.choice([1.0, 30.0, -1e3 * EXP_CLIP / C.a])
            x = np.concatenate([q, qd])
            u = None if i % 3 == 0 else rng.standard_normal(4).tolist()
            qdd, lN, _, (d, dd, _), _ = _eval(x, u, C, False)
            assert _qdd(x.tolist(), u, C) == qdd                            # == on floats: every bit
            seen.update(f"open{j}" if d[j] <= 0 else ("pulls" if lN[j] == 0 else f"on{j}") for j in range(4))
            seen.update("clipped" for j in range(4) if d[j] > 0 and C.a * dd[j] > EXP_CLIP)
    assert {"on0", "on1", "on2", "on3", "open0", "open1", "open2", "open3", "pulls", "clipped"} <= seen


@VARIANTS
def test_analytic_jacobian_matches_finite_differences(params):
    rng = np.random.default_rng(2)
    params = params.replace(model=params.model.replace(n_ccm=1.3))     # exercise delta^n too
    u = np.zeros(4)
    for _ in range(6):
        q, qd = random_state(rng, params.model)
        x = np.concatenate([q, qd])
        J = jacobian(0.0, x, params)
        Jn = np.empty((14, 14))
        for i in range(14):
            e = np.zeros(14)
            e[i] = 1e-7
            Jn[:, i] = (rhs(0, x + e, u, params) - rhs(0, x - e, u, params)) / 2e-7
        assert np.abs(J - Jn).max() <= 1e-6 * np.abs(Jn).max()


def test_forces_newton_third_law_and_torque():
    """Box + end effectors: contact forces between them cancel; torque sign of (4-1)."""
    m = AS_WRITTEN.model
    q = far_q(y_b=0.5)
    q[EE1] = [-m.w_b / 2 + 1e-3, 0.5 - 0.03]     # pushes the box's left side below its CG
    qd = np.zeros(NQ)
    qd[4] = 0.5                                 # sliding up relative to the box
    x = np.concatenate([q, qd])
    qdd = rhs(0, x, np.zeros(4), AS_WRITTEN)[NQ:]
    lN, lT = ode_forces(q, qd, AS_WRITTEN)
    assert lN[0] == pytest.approx(m.k_ccm * 1e-3) and lT[0] == pytest.approx(m.mu_w * lN[0])
    # momentum: sum of m a + gravity is zero
    Fb = m.m_b * (qdd[:2] + [0, m.g])
    Fe = m.m_1 * (qdd[3:5] + [0, m.g])
    np.testing.assert_allclose(Fb + Fe, 0.0, atol=1e-9)
    np.testing.assert_allclose(Fb, [lN[0], lT[0]])         # +x push, friction drags the box up
    # torque = ^B p_1 x ^B lambda_1 = r_x lambda_T - r_y lambda_N, (4-1), (4-2)
    r = kinematics.ee_in_box(q)[0]
    assert qdd[THETA] * m.I_b == pytest.approx(r[0] * lT[0] - r[1] * lN[0])
    # without sliding: a +x push below the CG turns the box counter-clockwise
    qdd = rhs(0, np.concatenate([q, np.zeros(NQ)]), np.zeros(4), AS_WRITTEN)[NQ:]
    assert qdd[THETA] * m.I_b == pytest.approx(0.03 * lN[0])


def test_corner_friction_opposes_sliding():
    m = STABILIZED.model
    q = far_q(y_b=m.h_b / 2 - 1e-4)
    qd = np.zeros(NQ)
    qd[0] = 0.2                                  # sliding right
    lN, lT = ode_forces(q, qd, STABILIZED)
    assert np.all(lN[2:] > 0)
    np.testing.assert_allclose(lT[2:], m.mu_w * lN[2:])    # min(k_w |v|, 1) = 1
    qdd = rhs(0, np.concatenate([q, qd]), hold_u(m), STABILIZED)[NQ:]
    assert qdd[0] == pytest.approx(-lT[2:].sum() / m.m_b)  # ^A lambda = [-lambda_T, lambda_N], (4-8)
    qd[0] = 1e-3                                 # linear zone of (2-36)
    lN, lT = ode_forces(q, qd, STABILIZED)
    np.testing.assert_allclose(lT[2:], m.mu_w * m.k_w * 1e-3 * lN[2:])


def test_ground_damping_departure_on_corners_only():
    m = AS_WRITTEN.model
    q = far_q(y_b=m.h_b / 2 - 1e-4)
    qd = np.zeros(NQ)
    qd[1] = -0.01                                # compressing: delta_dot = +0.01
    lN_a, _ = ode_forces(q, qd, AS_WRITTEN)
    lN_s, _ = ode_forces(q, qd, STABILIZED)
    f_ccm = m.k_ccm * math.exp(m.c_ccm / m.k_ccm * 0.01) * 1e-4         # (2-35)
    np.testing.assert_allclose(lN_a[2:], f_ccm)
    np.testing.assert_allclose(lN_s[2:], f_ccm + STABILIZED.departures.ground_damping * 0.01)
    qd[1] = 1.0                                  # fast separation: clipped at 0, never negative
    lN_s, _ = ode_forces(q, qd, STABILIZED)
    np.testing.assert_array_equal(lN_s[2:], 0.0)
    # the end effectors get no ground damping
    q2 = far_q()
    q2[EE1] = [-m.w_b / 2 + 1e-4, 0.5]
    qd2 = np.zeros(NQ)
    qd2[3] = 0.01
    np.testing.assert_allclose(ode_forces(q2, qd2, STABILIZED)[0][0], f_ccm)


def test_exponent_is_clipped_no_overflow():
    m = AS_WRITTEN.model
    q = far_q(y_b=m.h_b / 2 - 1e-4)
    qd = np.zeros(NQ)
    qd[1] = -1e9                                 # absurd indentation rate
    lN, _ = ode_forces(q, qd, AS_WRITTEN)
    assert np.all(np.isfinite(lN)) and np.all(lN[2:] > 0)
    assert lN[2] == pytest.approx(m.k_ccm * math.exp(50.0) * 1e-4)


# --------------------------------------------------------------------------
# readout sign conventions


def test_readout_ee_inside_outside_and_band():
    m = STABILIZED.model
    y = 0.5
    q = far_q(y_b=y)
    q[EE1] = [-m.w_b / 2 + 1e-3, y]              # 1 mm inside the left side
    q[EE2] = [m.w_b / 2 + 1e-3, y]               # 1 mm outside the right side
    c = make(STABILIZED, q).contacts()
    assert c.delta[0] == pytest.approx(1e-3, abs=1e-12) and c.lambda_N[0] > 0
    assert c.lambda_N[0] == pytest.approx(m.k_ccm * 1e-3)
    assert c.delta[1] == pytest.approx(-1e-3, abs=1e-12) and c.lambda_N[1] == 0.0
    assert not c.on_shelf[:2].any()
    # mirrored
    q[EE1] = [-m.w_b / 2 - 1e-3, y]
    q[EE2] = [m.w_b / 2 - 1e-3, y]
    c = make(STABILIZED, q).contacts()
    assert c.delta[0] == pytest.approx(-1e-3, abs=1e-12) and c.lambda_N[0] == 0.0
    assert c.delta[1] == pytest.approx(1e-3, abs=1e-12) and c.lambda_N[1] == pytest.approx(m.k_ccm * 1e-3)
    # inside in x but above the box: sides only, no force
    q[EE1] = [-m.w_b / 2 + 1e-3, y + m.h_b / 2 + 1e-3]
    q[EE2] = [m.w_b / 2 - 1e-3, y - m.h_b / 2 - 1e-3]
    c = make(STABILIZED, q).contacts()
    assert np.all(c.delta[:2] > 0) and np.all(c.lambda_N[:2] == 0) and np.all(c.lambda_T[:2] == 0)


def test_readout_shelf_switch():
    m = STABILIZED.model
    # both corners over the shelf, 0.1 mm into its top
    c = make(STABILIZED, far_q(x_b=m.x_shelf + 0.1, y_b=m.y_shelf + m.h_b / 2 - 1e-4)).contacts()
    np.testing.assert_array_equal(c.on_shelf, [False, False, True, True])
    np.testing.assert_allclose(c.delta[2:], 1e-4, atol=1e-12)
    np.testing.assert_allclose(c.lambda_N[2:], m.k_ccm * 1e-4)
    # straddling the edge: the left corner is over the floor (far below it), right over the shelf
    c = make(STABILIZED, far_q(x_b=m.x_shelf, y_b=m.y_shelf + m.h_b / 2 - 1e-4)).contacts()
    np.testing.assert_array_equal(c.on_shelf, [False, False, False, True])
    assert c.delta[2] == pytest.approx(-(m.y_shelf - 1e-4)) and c.lambda_N[2] == 0
    assert c.delta[3] == pytest.approx(1e-4) and c.lambda_N[3] > 0
    # x exactly at x_shelf counts as shelf (>=, 4-9)
    q = far_q(x_b=m.x_shelf + m.w_b / 2, y_b=m.y_shelf + m.h_b / 2 - 1e-4)
    assert make(STABILIZED, q).contacts().on_shelf[2]
    # on the floor
    c = make(STABILIZED, far_q(x_b=0.0, y_b=m.h_b / 2 - 1e-4)).contacts()
    assert not c.on_shelf.any() and np.allclose(c.delta[2:], 1e-4)


# --------------------------------------------------------------------------
# physics


def test_static_penetration_stabilized_settles():
    """Box dropped onto the floor from touching settles to m_b g / (2 k) per corner (1 %)."""
    P = DAMPED
    m = P.model
    d_static = m.m_b * m.g / (2 * m.k_ccm)
    p = make(P, far_q(y_b=m.h_b / 2))
    u = hold_u(m)
    for _ in range(300):
        p.step(u)
    c = p.contacts()
    np.testing.assert_allclose(c.delta[2:], d_static, rtol=1e-2)
    np.testing.assert_allclose(c.lambda_N[2:], m.m_b * m.g / 2, rtol=1e-2)
    np.testing.assert_allclose(c.lambda_N[:2], 0.0)
    np.testing.assert_allclose(p.state.q[EE1], [-1.0, 0.5], atol=1e-12)    # held end effectors
    np.testing.assert_allclose(p.state.q[EE2], [2.0, 0.5], atol=1e-12)


def test_static_penetration_as_written_mean():
    """As written the contact is nearly undamped; the indentation oscillates about m_b g/(2k).

    Started 20 % deeper than static, its time average over ~14 contact periods
    matches the analytic value within 1 %.
    """
    P = AS_WRITTEN
    m = P.model
    d_static = m.m_b * m.g / (2 * m.k_ccm)
    p = make(P, far_q(y_b=m.h_b / 2 - 1.2 * d_static))
    u = hold_u(m)
    D = []
    for _ in range(200):
        p.step(u)
        D.append(p.contacts().delta[2:])
    D = np.array(D)
    assert D.min() > 0                                      # stays in contact
    np.testing.assert_allclose(D.mean(axis=0), d_static, rtol=1e-2)
    np.testing.assert_allclose(D[:, 0], D[:, 1], rtol=1e-9)  # flat box: both corners alike


def test_energy_conserved_through_bounce():
    """c_ccm = 0, negligible friction: kinetic + potential + k delta^2 / 2 is conserved.

    Tolerance: 2e-5 of the impact kinetic energy (measured ~2.4e-6 with the
    default rtol 1e-6 / atol 1e-9).
    """
    P = Params(departures=Departures.as_written(), model=ModelParams(c_ccm=0.0, mu_w=1e-9))
    m = P.model
    q0, qd0 = far_q(y_b=m.h_b / 2 + 3e-3), np.zeros(NQ)
    qd0[1] = -0.5
    p = make(P, q0, qd0)
    E0 = energy(q0, qd0, P)
    ke0 = 0.5 * m.m_b * 0.5**2
    u = hold_u(m)
    dmax, err = 0.0, 0.0
    for _ in range(30):
        p.step(u)
        s = p.state
        err = max(err, abs(energy(s.q, s.qd, P) - E0))
        dmax = max(dmax, p.contacts().delta[2])
    assert dmax > 5e-4                       # it did hit the floor (~1.3 mm)
    assert p.state.qd[1] > 0                 # and bounced
    assert p.contacts().delta[2] < 0         # and left it again
    assert err <= 2e-5 * ke0


@VARIANTS
def test_symmetric_squeeze(params):
    """Box in the air squeezed with +-20 N: equal normal forces, ~20 N; friction carries the box."""
    m = params.model
    d0 = 20.0 / m.k_ccm                          # start at the normal equilibrium (n = 1)
    q = far_q(y_b=0.5)
    q[EE1] = [-m.w_b / 2 + d0, 0.5]
    q[EE2] = [m.w_b / 2 - d0, 0.5]
    p = make(params, q)
    u = np.array([20.0, (m.m_b / 2 + m.m_1) * m.g, -20.0, (m.m_b / 2 + m.m_2) * m.g])
    for _ in range(100):
        p.step(u)
        c = p.contacts()
        np.testing.assert_allclose(c.lambda_N[0], c.lambda_N[1], rtol=1e-6)
    np.testing.assert_allclose(c.lambda_N[:2], 20.0, rtol=1e-3)
    np.testing.assert_allclose(c.lambda_T[:2], m.m_b * m.g / 2, rtol=1e-2)   # friction holds the box
    np.testing.assert_allclose(c.lambda_N[2:], 0.0)
    s = p.state
    assert abs(s.q[THETA]) < 1e-9
    assert abs(s.q[0]) < 1e-12


def test_persistent_integrator_and_methods_agree():
    """solve_ivp per period, the persistent Radau object and BDF/LSODA agree through a tilted impact.

    Against a tight Radau reference (rtol 1e-10): Radau at the defaults is within
    ~5e-8 (bound 1e-6); the lower-order BDF and LSODA within ~6e-5 (bound 3e-4).
    """
    m = STABILIZED.model
    q0, qd0 = far_q(y_b=m.h_b / 2 + 2e-3, theta=0.05), np.zeros(NQ)
    qd0[:3] = [0.1, -0.4, 1.0]
    u = hold_u(m)

    def final(sim, **kw):
        p = make(STABILIZED.replace(sim=sim), q0, qd0, **kw)
        hit = False
        for _ in range(25):
            p.step(u)
            hit |= bool(p.contacts().lambda_N[2:].max() > 0)
        assert hit
        return p.state.q

    ref = final(SimParams(ode_rtol=1e-10, ode_atol=1e-13, ode_max_step=5e-5))
    np.testing.assert_allclose(final(SimParams()), ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(final(SimParams(), persistent=True), ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(final(SimParams(ode_method="BDF")), ref, rtol=0, atol=3e-4)
    np.testing.assert_allclose(final(SimParams(ode_method="LSODA")), ref, rtol=0, atol=3e-4)


def test_free_fall_then_rest_one_second():
    """The benchmark run of the module: 1 cm drop, bounces, rest on the floor; 1 s (stabilized).

    (With ground_damping = 25 N s/m the flat box's restitution is ~0.84, so it
    still bounces ~0.5 s; from 5 cm it would not be at rest by t = 1 s.)
    """
    P = DAMPED
    m = P.model
    p = make(P, far_q(y_b=m.h_b / 2 + 0.01))
    u = hold_u(m)
    airborne = []
    for _ in range(1000):
        p.step(u)
        airborne.append(p.contacts().lambda_N[2] == 0)
    assert p.state.t == pytest.approx(1.0)
    assert any(airborne[:100]) and not any(airborne[-300:])
    np.testing.assert_allclose(p.contacts().lambda_N[2:], m.m_b * m.g / 2, rtol=1e-2)


# --------------------------------------------------------------------------
# failures


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_raises(bad):
    p = make(STABILIZED, far_q())
    with pytest.raises(SimulationDiverged) as ei:
        p.step(np.array([0.0, bad, 0.0, 0.0]))
    assert ei.value.t == 0.0 and np.all(np.isfinite(ei.value.q))


def test_pure_rhs_propagates_non_finite():
    x = np.concatenate([far_q(), np.zeros(NQ)])
    assert not np.isfinite(rhs(0.0, x, [np.nan, 0, 0, 0], STABILIZED)).all()
    x[THETA] = np.inf
    assert not np.isfinite(rhs(0.0, x, np.zeros(4), STABILIZED)).all()


def test_non_finite_reset_raises():
    q = far_q()
    q[1] = np.nan
    with pytest.raises(SimulationDiverged):
        OdePlant().reset(State(q, np.zeros(NQ)))


def test_blow_up_raises():
    """An absurd stiffness makes the integration overflow: SimulationDiverged, not NaN."""
    P = Params(model=ModelParams(k_ccm=1e300))
    q = far_q()
    q[EE1] = [-P.model.w_b / 2 + 1e-2, 0.5]
    p = make(P, q)
    with pytest.raises(SimulationDiverged) as ei:
        for _ in range(10):
            p.step(np.zeros(4))
    assert np.all(np.isfinite(ei.value.q)) and np.all(np.isfinite(ei.value.qd))


@pytest.mark.parametrize("persistent", [False, True])
def test_nan_in_model_raises(persistent):
    """NaN produced inside the right-hand side mid-run is caught, never returned."""
    m = STABILIZED.model
    p = make(STABILIZED, far_q(y_b=m.h_b / 2 - 1e-4), persistent=persistent)
    for _ in range(3):
        p.step(hold_u(m))
    p._C.k = float("nan")
    with pytest.raises(SimulationDiverged) as ei:
        p.step(hold_u(m))
    assert ei.value.t == pytest.approx(3 * STABILIZED.sim.dt)
    assert np.all(np.isfinite(p.state.q))
