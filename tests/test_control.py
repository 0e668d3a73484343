"""Tests of the task-based QPs of section 4-3 (impact_lfd.qp)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_lfd import control as Q
from impact_lfd.errors import InputError, QPError
from impact_lfd.kinematics import (
    R_AB,
    box_point,
    box_point_jacobian,
    ee_in_box,
    ee_in_box_velocity,
    indentations,
)
from impact_lfd.params import Params
from impact_lfd.state import BOX, EE, EE1, EE2, NQ, THETA
from qp_helpers import free_qp, lift_qp, solve

D = (np.diag([1.0, 1.0]), np.diag([-1.0, 1.0]))   # ^B lambda_z = D_z [lambda_N,z, lambda_T,z] (4-3)
EE_SL = (EE1, EE2)
Z3, Z4 = np.zeros(3), np.zeros(4)


def grasp_state(x=0.4, y=0.05, theta=0.02, params: Params | None = None) -> np.ndarray:
    """Box at (x, y, theta) with the end effectors on the middle of its sides."""
    w = (params or Params()).model.w_b
    o = np.array([x, y])
    R = R_AB(theta)
    return np.concatenate([o, [theta], o + R @ [-w / 2, 0.0], o + R @ [w / 2, 0.0]])


def random_state(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = grasp_state(0.4 + 0.1 * rng.standard_normal(), 0.2 + 0.1 * rng.standard_normal(), rng.uniform(-1, 1))
    q[EE] += 0.01 * rng.standard_normal(4)          # slightly off the nominal contact points
    return q, rng.standard_normal(NQ)


def params_with(**controller) -> Params:
    p = Params()
    return p.replace(controller=p.controller.replace(**controller))


def reference_Jc(q: np.ndarray) -> np.ndarray:
    """J_c from kinematics.py: rows D_z R^T (J_z1 - J_z2) (eq. 4-20)."""
    R = R_AB(q[THETA])
    r = ee_in_box(q)
    rows = []
    for z in range(2):
        J2 = np.zeros((2, NQ))
        J2[:, EE_SL[z]] = np.eye(2)
        rows.append(D[z] @ R.T @ (box_point_jacobian(q, r[z]) - J2))
    return np.vstack(rows)


class Built:
    """What the tests read of a built QP: the problem, its row blocks and the decision-vector slices."""

    def __init__(self, mq, ctx, ws):
        self.mode_qp, self.ctx, self.ws = mq, ctx, ws
        self.problem = ws.problem()
        self.eq_rows, self.ineq_rows, self.slices = mq.eq_rows, mq.ineq_rows, mq.layout.slices


class Sol:
    def __init__(self, x, layout):
        self.x, self.layout = x, layout
        self.u = x[layout["u"]]
        self.qdd = x[layout["qdd"]] if "qdd" in layout else x[layout["qdd_ee"]]
        self.qdd_ee = x[layout["qdd_ee"]]
        self.lam = x[layout["lam"]] if "lam" in layout else None
        self.lam_N = None if self.lam is None else self.lam[list(Q.LAM_N)]
        self.lam_T = None if self.lam is None else self.lam[list(Q.LAM_T)]


SOLVERS = ("piqp", "daqp", "qpsolvers:piqp")


def lift(q, qd, params, ref=None, t=1.0, t_grasp=0.0, lam_ref=25.0, extra=()):
    ref = q[BOX] if ref is None else ref
    return Built(*lift_qp(q, qd, ref, Z3, Z3, lam_ref, params, t=t, t_grasp=t_grasp, extra=extra))


def free(q, qd, ref_pos, ref_vel, ref_acc, params):
    return Built(*free_qp(q, qd, ref_pos, ref_vel, ref_acc, params))


def solve_built(b, solver="piqp"):
    return Sol(solve(b.ws, b.ctx, solver), b.mode_qp.layout)


# --------------------------------------------------------------------------
# smooth step (4-23)


@pytest.mark.parametrize("t, expected", [(-1.0, 0.0), (0.0, 0.0), (0.025, 0.5), (0.05, 1.0), (0.3, 1.0),
                                         (0.0125, 3 * 0.25**2 - 2 * 0.25**3)])
def test_smooth_step_values(t, expected):
    assert Q.smooth_step(t, 0.0, 0.05) == pytest.approx(expected)


def test_smooth_step_monotone_and_shifted():
    ts = np.linspace(0.9, 1.2, 301)
    f = np.array([Q.smooth_step(t, 1.0, 0.1) for t in ts])
    assert np.all(np.diff(f) >= 0) and f[0] == 0.0 and f[-1] == 1.0
    with pytest.raises(InputError):
        Q.smooth_step(0.0, 0.0, 0.0)


# --------------------------------------------------------------------------
# sign conventions and kinematics (4-2, 4-3, 4-19, 4-20)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_loop_rows_equal_Jc(seed):
    p = Params()
    q, qd = random_state(seed)
    built = lift(q, qd, p)
    A = built.problem.A
    loops, eom = built.eq_rows["loops"], built.eq_rows["eom"]
    s = built.slices
    Jc = reference_Jc(q)
    np.testing.assert_allclose(Q.contact_jacobian(q)[0], Jc, atol=1e-14)
    np.testing.assert_allclose(Q.contact_jacobian(q)[1], ee_in_box(q), atol=1e-14)
    np.testing.assert_allclose(A[loops][:, s["qdd"]], Jc, atol=1e-14)        # (4-20)
    assert not A[loops][:, s["u"]].any() and not A[loops][:, s["lam"]].any()
    np.testing.assert_allclose(A[eom][:, s["lam"]], -Jc.T, atol=1e-14)        # (4-18)
    S = np.zeros((NQ, 4))
    S[EE] = np.eye(4)
    np.testing.assert_array_equal(A[eom][:, s["u"]], -S)
    m = p.model
    M = np.diag([m.m_b, m.m_b, m.I_b, m.m_1, m.m_1, m.m_2, m.m_2])
    np.testing.assert_array_equal(A[eom][:, s["qdd"]], M)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_JcT_lambda_is_the_contact_force(seed):
    """J_c^T lambda equals the end-effector contact forces of (4-2): F_z = R ^B lambda_z
    on the box at p_z (torque ^B p_z x ^B lambda_z), -F_z on EE z."""
    q, _ = random_state(seed)
    lam = np.random.default_rng(seed).standard_normal(4) * 10
    Jc, _ = Q.contact_jacobian(q)
    R = R_AB(q[THETA])
    rb = ee_in_box(q)
    gen = np.zeros(NQ)
    for z in range(2):
        lb = D[z] @ lam[2 * z:2 * z + 2]
        F = R @ lb
        gen[0:2] += F
        gen[THETA] += rb[z, 0] * lb[1] - rb[z, 1] * lb[0]     # (4-1)
        gen[EE_SL[z]] -= F
    np.testing.assert_allclose(Jc.T @ lam, gen, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_Jc_qd_is_minus_relative_velocity(seed):
    """J_c qd = -[ddelta_1, v_t1, ddelta_2, v_t2]: lambda_N does positive work when the
    indentation decreases."""
    p = Params()
    q, qd = random_state(seed)
    Jc, _ = Q.contact_jacobian(q)
    _, ddelta, _ = indentations(q, qd, p.model)
    vrel = ee_in_box_velocity(q, qd)
    np.testing.assert_allclose(Jc @ qd, -np.array([ddelta[0], vrel[0, 1], ddelta[1], vrel[1, 1]]), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_finite_differences(seed):
    """Loop Jacobian and Jdot qd against central differences of the relative position
    c_z(q) = box_point(q, r_z) - p_z (r_z frozen), expressed in the box frame."""
    q, qd = random_state(seed)
    p = Params()
    p = p.replace(departures=p.departures.replace(loop_baumgarte_kd=0.0))
    built = lift(q, qd, p)
    A = built.problem.A[built.eq_rows["loops"]][:, built.slices["qdd"]]
    b = built.problem.b[built.eq_rows["loops"]]
    r = ee_in_box(q)
    Rt = R_AB(q[THETA]).T

    def c(z, qq):
        return box_point(qq, r[z]) - qq[EE_SL[z]]

    h = 1e-6
    for z in range(2):
        J = np.column_stack([(c(z, q + h * e) - c(z, q - h * e)) / (2 * h) for e in np.eye(NQ)])
        np.testing.assert_allclose(A[2 * z:2 * z + 2], D[z] @ Rt @ J, atol=1e-8)
        hh = 1e-4
        jdqd = (c(z, q + hh * qd) - 2 * c(z, q) + c(z, q - hh * qd)) / hh**2     # qd^T Hess(c) qd
        np.testing.assert_allclose(b[2 * z:2 * z + 2], -D[z] @ Rt @ jdqd, atol=1e-5)


def test_loop_baumgarte_term():
    q, qd = random_state(7)
    p = Params()
    p = p.replace(departures=p.departures.replace(loop_baumgarte_kd=75.0))    # selectable, 0 by default
    kd = p.departures.loop_baumgarte_kd
    b = lift(q, qd, p).problem.b[7:11]
    p0 = p.replace(departures=p.departures.replace(loop_baumgarte_kd=0.0))
    b0 = lift(q, qd, p0).problem.b[7:11]
    np.testing.assert_allclose(b - b0, -kd * reference_Jc(q) @ qd, atol=1e-12)
    w2 = qd[THETA] ** 2
    r = ee_in_box(q)
    np.testing.assert_allclose(b0, w2 * np.concatenate([D[0] @ r[0], D[1] @ r[1]]), atol=1e-12)


# --------------------------------------------------------------------------
# solutions


def check_lift_solution(sol, built, q, qd, p, f_step, tol=1e-6):
    m = p.model
    M = np.diag([m.m_b, m.m_b, m.I_b, m.m_1, m.m_1, m.m_2, m.m_2])
    g = np.array([0.0, -m.m_b * m.g, 0.0, 0.0, -m.m_1 * m.g, 0.0, -m.m_2 * m.g])
    # the damping is compensated with the velocities of the box-fixed loop points
    damp = np.zeros(NQ)
    damp[EE] = p.departures.ee_joint_damping * built.ctx.qd_loop[EE]
    S = np.zeros((NQ, 4))
    S[EE] = np.eye(4)
    Jc = reference_Jc(q)
    lam = sol.lam
    # (4-18) without floor forces, with the end-effector damping
    np.testing.assert_allclose(M @ sol.qdd, g + Jc.T @ lam + S @ sol.u - damp, atol=tol * 100)
    # (4-19) with Baumgarte term
    Kd = p.departures.loop_baumgarte_kd
    r = ee_in_box(q)
    w2 = qd[THETA] ** 2
    rhs = w2 * np.concatenate([D[0] @ r[0], D[1] @ r[1]]) - Kd * Jc @ qd
    np.testing.assert_allclose(Jc @ sol.qdd, rhs, atol=tol * 100)
    lam_N, lam_T = sol.lam_N, sol.lam_T
    mu = m.mu_w
    assert np.all(np.abs(lam_T) <= mu * lam_N + tol)                           # (4-21)
    assert np.all(lam_N >= p.controller.lambda_N_min * f_step - tol)           # (4-22)
    # the solver's own constraint violation
    pr = built.problem
    assert np.abs(pr.A @ sol.x - pr.b).max() < tol and (pr.G @ sol.x - pr.h).max() < tol


@pytest.mark.parametrize("backend", SOLVERS)
@pytest.mark.parametrize("t", [0.0, 0.025, 1.0])
def test_lift_solution_at_grasp(t, backend):
    p = Params()
    q, qd = grasp_state(0.4, 0.05, 0.02), np.zeros(NQ)
    ref = q[BOX] + np.array([0.0, 0.01, 0.0])
    built = lift(q, qd, p, ref=ref, t=t, t_grasp=0.0, lam_ref=25.0)
    sol = solve_built(built, backend)
    f = Q.smooth_step(t, 0.0, p.controller.delta_st)
    check_lift_solution(sol, built, q, qd, p, f)
    # the desired box acceleration (3-18) is reachable: it is met closely
    np.testing.assert_allclose(sol.qdd[BOX], [0.0, p.controller.kp * 0.01, 0.0], atol=1e-3)
    np.testing.assert_allclose(sol.lam_N, 25.0, atol=0.5)


def test_lift_hold_still():
    """Reference = current pose at rest: the box is held, the friction carries its weight."""
    p = Params()
    q = grasp_state(0.4, 0.05, 0.02)
    sol = solve_built(lift(q, np.zeros(NQ), p))
    np.testing.assert_allclose(sol.qdd, 0.0, atol=1e-3)
    np.testing.assert_allclose(sol.lam_T.sum(), p.model.m_b * p.model.g * math.cos(0.02), rtol=1e-4)
    # normal forces: the force tasks' 25 N, unbalanced by the slope m g sin(theta)
    slope = p.model.m_b * p.model.g * math.sin(0.02)
    np.testing.assert_allclose(sol.lam_N[0] - sol.lam_N[1], slope, rtol=1e-2)
    np.testing.assert_allclose(sol.lam_N, 25.0, atol=0.2)


@pytest.mark.parametrize("kd", [0.0, 75.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lift_random_moving_state(seed, kd):
    """Moving, rotated box with offsets: all constraints hold (with and without the Baumgarte term)."""
    p = Params()
    p = p.replace(departures=p.departures.replace(loop_baumgarte_kd=kd))
    q, qd = random_state(seed)
    qd *= 0.2
    ref = q[BOX] + np.array([0.02, 0.03, -0.05])
    built = lift(q, qd, p, ref=ref, t=0.5, lam_ref=[20.0, 30.0])
    sol = solve_built(built)
    check_lift_solution(sol, built, q, qd, p, 1.0)


@pytest.mark.parametrize("backend", SOLVERS)
@pytest.mark.parametrize("damping", [0.0, 25.0])
@pytest.mark.parametrize("moving", [False, True])
def test_free_gravity_compensation(moving, damping, backend):
    """Reference = current state: qdd = 0 and u = -g + b qd_ee (= gravity compensation at rest)."""
    p = Params()
    p = p.replace(departures=p.departures.replace(ee_joint_damping=damping))
    q = grasp_state()
    qd = np.linspace(-1, 1, NQ) if moving else np.zeros(NQ)
    sol = solve_built(free(q, qd, q[EE], qd[EE], Z4, p), backend)
    m = p.model
    np.testing.assert_allclose(sol.qdd_ee, 0.0, atol=1e-6)
    np.testing.assert_allclose(sol.u, np.array([0.0, m.m_1 * m.g, 0.0, m.m_2 * m.g]) + damping * qd[EE],
                               atol=1e-6)
    assert sol.lam is None and sol.lam_N is None


def test_free_tracks_desired_acceleration():
    p = Params()
    c = p.controller
    q, qd = random_state(3)
    ref_pos, ref_vel, ref_acc = q[EE] + [0.01, -0.02, 0.0, 0.03], qd[EE] + 0.1, np.array([1.0, 2.0, 3.0, 4.0])
    sol = solve_built(free(q, qd, ref_pos, ref_vel, ref_acc, p))
    a = ref_acc + c.kp * (ref_pos - q[EE]) + c.kd * (ref_vel - qd[EE])          # (3-18)
    np.testing.assert_allclose(sol.qdd_ee, a, rtol=1e-6, atol=1e-6)
    m = p.model
    M = np.diag([m.m_1, m.m_1, m.m_2, m.m_2])
    g = np.array([0.0, -m.m_1 * m.g, 0.0, -m.m_2 * m.g])
    np.testing.assert_allclose(M @ sol.qdd_ee, g + sol.u - p.departures.ee_joint_damping * qd[EE], atol=1e-6)




# --------------------------------------------------------------------------
# the control core: uniform terms, solvers, controllers


def test_uniform_terms_equal_the_built_buffers():
    """objective(ctx) / equality(ctx) / inequality(ctx) on fresh arrays equal what build_qp writes in place."""
    p = Params()
    q, qd = random_state(4)
    b = lift(q, qd, p, ref=q[BOX] + 0.01, t=0.02, t_grasp=0.0, lam_ref=[20.0, 30.0])
    mq, ctx, ws = b.mode_qp, b.ctx, b.ws
    c = sum(t.objective(ctx).c for t in mq.tasks.values())
    np.testing.assert_array_equal(c, ws.q)
    np.testing.assert_array_equal(sum(t.objective(ctx).H for t in mq.tasks.values()) + 2 * mq.w_reg * np.eye(15),
                                  ws.P)
    for con, rows in zip(mq.equalities, mq.eq_rows.values(), strict=True):
        A, rhs = con.equality(ctx)
        np.testing.assert_array_equal(A, ws.A[rows])
        np.testing.assert_array_equal(rhs, ws.b[rows])
    for con, rows in zip(mq.inequalities, mq.ineq_rows.values(), strict=True):
        G, h = con.inequality(ctx)
        np.testing.assert_array_equal(G, ws.G[rows])
        np.testing.assert_array_equal(h, ws.h[rows])
    with pytest.raises(InputError):
        mq.equalities[0].inequality(ctx)


def test_overlapping_tasks_and_unknown_names_are_refused():
    p = Params()
    L = Q.LIFT_LAYOUT
    t1 = Q.AccelerationTask("a", L, "qdd_box", BOX, 1.0, 1.0, 1.0)
    t2 = Q.AccelerationTask("b", L, "qdd", slice(0, 7), 1.0, 1.0, 1.0)
    with pytest.raises(InputError, match="overlapping"):
        Q.ModeQP("x", L, [t1, t2], [])
    with pytest.raises(InputError, match="no block 'nope'"):
        L["nope"]
    with pytest.raises(InputError, match="unknown QP solver 'cplexx'.*piqp"):
        Q.make_solver("cplexx")
    assert Q.lifting_qp(p, Q.PlanarModel(p)).task("box_pose").dim == 3


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_infeasible_lift_raises(solver):
    """lambda_N <= 10 N (a technological limit, 2-26) contradicts lambda_N >= lambda_N_min = 15 N."""
    p = Params()
    q, qd = grasp_state(), np.zeros(NQ)
    cap = Q.VariableBounds("lambda_max", Q.LIFT_LAYOUT, "lam", upper=[10.0, np.inf, 10.0, np.inf])
    b = lift(q, qd, p, ref=q[BOX] + [0, 0.01, 0], t=1.0, t_grasp=0.0, extra=[cap])
    with pytest.raises(QPError) as e:
        solve(b.ws, b.ctx, solver)
    assert e.value.t == 1.0 and e.value.problem is not None and e.value.problem.G.shape[0] == 8
    np.testing.assert_array_equal(e.value.q, q)


def test_nonfinite_target_raises_qperror():
    p = Params()
    q = grasp_state()
    b = free(q, np.zeros(NQ), q[EE] + np.nan, Z4, Z4, p)
    with pytest.raises(QPError):
        solve(b.ws, b.ctx)


@pytest.mark.slow
def test_qpsolvers_path_and_direct_paths_agree_on_recorded_states(seed0_model):
    """On the states of a real RS execution, piqp-direct, daqp and qpsolvers agree to 1e-8."""
    from impact_lfd.execution import make_controller, run_execution
    from impact_lfd.log import FREE, LIFT

    p = Params()
    log, _ = run_execution(seed0_model, "nominal", "rs")
    ctrl = make_controller("rs", seed0_model, p)
    for mode, key in ((FREE, "ee"), (LIFT, "box")):
        idx = np.flatnonzero(log.mode_mask(mode))[::40]
        assert idx.size >= 5
        for k in idx:
            ctx = ctrl.new_context()
            ctrl.robot.update(ctx, float(log.t[k]), log.q[k], log.qd[k])
            ctrl.set_targets(key, ctx, log.events["grasp_complete"])
            mq = ctrl.mode_qps[key]
            xs = []
            for name in ("piqp", "daqp", "qpsolvers:piqp", "qpsolvers:daqp"):
                ws = Q.QPWorkspace(mq)
                Q.build_qp(mq, ctx, ws)
                xs.append(Q.make_solver(name).solve(ws, ctx))
            scale = 1 + np.abs(xs[0]).max()
            # the same solver through qpsolvers and directly: to 1e-8
            np.testing.assert_allclose(xs[2], xs[0], rtol=0, atol=1e-8 * scale)
            np.testing.assert_allclose(xs[3], xs[1], rtol=0, atol=1e-8 * scale)
            # piqp against daqp: within the solvers' own tolerances (the lifting QP's lambda_T are fixed only
            # by w_reg = 1e-8, so they differ by up to ~1e-7 relative)
            np.testing.assert_allclose(xs[1], xs[0], rtol=0, atol=1e-5 * scale)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rs", "classical", "classical_interim"])
def test_a_reused_controller_gives_the_identical_log(seed0_model, name):
    from impact_lfd.execution import make_controller, scenario_setup
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.rollout import rollout

    p = Params()
    ctrl = make_controller(name, seed0_model, p)
    setup = scenario_setup("disturbed", seed0_model.provenance["task"], seed0_model.reference(), p)
    a = rollout(MujocoPlant(p), ctrl, p, setup.q0, disturbance=setup.disturbance)
    setup = scenario_setup("disturbed", seed0_model.provenance["task"], seed0_model.reference(), p)
    b = rollout(MujocoPlant(p), ctrl, p, setup.q0, disturbance=setup.disturbance)
    for k in a.ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert a.events == b.events or all(math.isnan(a.events[e]) and math.isnan(b.events[e]) for e in a.events)


def test_rs_and_classical_interim_differ_in_the_error_provider_only(seed0_model):
    from impact_lfd.control import ImpactAwarePhases, NoImpactPhases, SpreadReference, TimeIndexedReference
    from impact_lfd.execution import make_controller

    p = Params()
    rs, ci, cl = (make_controller(n, seed0_model, p) for n in ("rs", "classical_interim", "classical"))
    assert isinstance(rs.reference, SpreadReference) and isinstance(ci.reference, TimeIndexedReference)
    assert type(rs.phases) is type(ci.phases) is ImpactAwarePhases
    assert isinstance(cl.reference, TimeIndexedReference) and isinstance(cl.phases, NoImpactPhases)


def test_solver_state_is_set_up_afresh_after_a_failure():
    """A failed piqp solve drops the workspace's solver; the next, feasible QP solves again."""
    p = Params()
    q, qd = grasp_state(), np.zeros(NQ)
    b = lift(q, qd, p, ref=q[BOX] + [0, 0.01, 0], t=1.0, t_grasp=0.0)
    s = Q.make_solver("piqp")
    x0 = s.solve(b.ws, b.ctx)
    first = b.ws.solver_state
    b2 = lift(q, qd, p, ref=q[BOX] + [0, 0.02, 0], t=1.0, t_grasp=0.0)
    b.mode_qp.task("box_pose").set_target(*(b2.mode_qp.task("box_pose").ref_pos, Z3, Z3))
    Q.build_qp(b.mode_qp, b.ctx, b.ws)
    s.solve(b.ws, b.ctx)
    assert b.ws.solver_state is first                   # set up once, then updated
    b.mode_qp.task("box_pose").set_target(q[BOX] + np.nan, Z3, Z3)    # a NaN reference
    Q.build_qp(b.mode_qp, b.ctx, b.ws)
    with pytest.raises(QPError):
        s.solve(b.ws, b.ctx)
    assert b.ws.solver_state is None
    b.mode_qp.task("box_pose").set_target(q[BOX] + [0, 0.01, 0], Z3, Z3)
    Q.build_qp(b.mode_qp, b.ctx, b.ws)
    np.testing.assert_allclose(s.solve(b.ws, b.ctx), x0, atol=1e-9)


def test_force_target_of_the_wrong_size_is_refused():
    p = Params()
    task = Q.lifting_qp(p, Q.PlanarModel(p)).task("normal_force")
    with pytest.raises(InputError, match="give a scalar or 2 values"):
        task.set_target([1.0, 2.0, 3.0])


@pytest.mark.parametrize("point", ["grasp", "current"])
def test_loop_point_is_fixed_at_the_grasp_or_follows_the_end_effector(point):
    from impact_lfd.control import PlanarModel

    p = Params()
    p = p.replace(departures=p.departures.replace(loop_point=point))
    robot = PlanarModel(p)
    ctx = robot.new_context()
    q0, qd = random_state(0)
    robot.update(ctx, 0.0, q0, qd)
    r0 = ctx.grasp_terms().r.copy()
    np.testing.assert_allclose(r0, ee_in_box(q0), atol=1e-14)
    q1 = q0.copy()
    q1[EE1.start + 1] += 0.01                      # end effector 1 a centimetre higher
    robot.update(ctx, 0.001, q1, qd)
    ctx.grasp_terms()
    if point == "grasp":                           # (4-19): the initial location on the box
        np.testing.assert_array_equal(ctx.r, r0)
        np.testing.assert_array_equal(ctx.Jc, Q.contact_jacobian(q1, r0)[0])
    else:
        np.testing.assert_allclose(ctx.r, ee_in_box(q1), atol=1e-14)
        assert abs(ctx.r[0, 1] - r0[0, 1]) > 5e-3


def test_unknown_loop_point_is_refused():
    from impact_lfd.errors import ParameterError
    from impact_lfd.params import Departures

    with pytest.raises(ParameterError, match="loop_point"):
        Departures(loop_point="initial")


def test_step_timer_with_and_without_parts_leaves_the_log_unchanged(seed0_model):
    """Timing a rollout changes nothing in it; ``parts=False`` files each step's total and no part."""
    from impact_lfd.control.controllers import StepTimer
    from impact_lfd.execution import make_controller, scenario_setup
    from impact_lfd.log import FREE, LIFT
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.rollout import rollout

    p = Params()
    setup = scenario_setup("nominal", seed0_model.provenance["task"], seed0_model.reference(), p)
    logs, timers = [], [None, StepTimer(), StepTimer(parts=False)]
    for timer in timers:
        logs.append(rollout(MujocoPlant(p), make_controller("rs", seed0_model, p), p, setup.q0, timer=timer))
    for lg in logs[1:]:
        for k in lg.ARRAYS:
            np.testing.assert_array_equal(getattr(lg, k), getattr(logs[0], k))
    with_parts, totals = timers[1], timers[2]
    assert len(with_parts.steps) == len(totals.steps) == len(logs[0]) - 1
    assert {"readout", "reference", "qp_build", "qp_solve", "physics"} <= set(with_parts.parts)
    assert totals.parts == {} and all(not parts for _, _, parts in totals.steps)
    for mode in (FREE, LIFT):
        row = totals.by_mode(mode)
        assert row["steps"] > 100 and row["median"] > 0 and set(row) == {"median", "other", "steps"}


def test_rotation_of_a_step_is_the_same_bytes_and_read_only():
    from impact_lfd.kinematics import R_AB_step

    for th in (0.3, 0.3, -1e-3, 0.0, -0.0, 0.3):
        R = R_AB_step(th)
        assert R.tobytes() == R_AB(th).tobytes() and not R.flags.writeable
        assert math.copysign(1.0, R[1, 0]) == math.copysign(1.0, R_AB(th)[1, 0])   # the sign of a zero sine
    assert R_AB_step(0.3) is R_AB_step(0.3)


@pytest.mark.parametrize("seed", [0, 1])
def test_contact_jacobian_into_fills_what_contact_jacobian_returns(seed):
    from impact_lfd.control.context import contact_jacobian_into

    q, _ = random_state(seed)
    Jc, r = np.full((4, NQ), 0.0), np.full((2, 2), np.nan)
    contact_jacobian_into(Jc, r, q.tolist())
    J0, r0 = Q.contact_jacobian(q)
    assert Jc.tobytes() == J0.tobytes() and r.tobytes() == r0.tobytes()
    rg = r0 + 0.01
    contact_jacobian_into(Jc, r, q.tolist(), rg)
    J1, r1 = Q.contact_jacobian(q, rg)
    assert Jc.tobytes() == J1.tobytes() and r.tobytes() == r1.tobytes()


@pytest.mark.parametrize("name", ["rs", "classical"])
def test_the_plant_clock_lets_references_evaluate_ahead_at_the_same_bytes(seed0_model, name, monkeypatch):
    """The rollout hands the plant's ``sample_times`` to the controller's references: from a cleared ProMP
    memo the log is the one without a clock, bit for bit; the clock named every sample time the log holds,
    the references evaluated in batches, and the rollout took the clock back at the end."""
    from impact_lfd import promp
    from impact_lfd.control.controllers import Controller
    from impact_lfd.execution import make_controller, scenario_setup
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.rollout import rollout

    p = Params()
    setup = scenario_setup("nominal", seed0_model.provenance["task"], seed0_model.reference(), p)
    ctrl = make_controller(name, seed0_model, p)
    promp.clear_memo()
    batches = []
    monkeypatch.setattr(promp.ScalarEvaluator, "_compute_rows", lambda self, T, f=promp.ScalarEvaluator._compute_rows:
                        (batches.append(len(T)), f(self, T))[1])
    plant = MujocoPlant(p)
    a = rollout(plant, ctrl, p, setup.q0)
    assert a.success == (name == "rs")                         # the textbook tracker peaks and fails (fig. 2-1a)
    assert len(batches) > 10 and max(batches) == promp.PREFETCH
    assert plant.sample_times(0.0, len(a.t)) == a.t.tolist()
    refs = ctrl.reference.learned._ev if name == "rs" else (ctrl.reference.classical._ev,)
    assert all(m.ev.clock is None for m in refs)
    promp.clear_memo()
    monkeypatch.setattr(Controller, "set_clock", lambda self, clock: None)
    n = len(batches)
    b = rollout(MujocoPlant(p), make_controller(name, seed0_model, p), p, setup.q0)
    assert len(batches) == n                                   # no clock: no batch
    for k in a.ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert a.events == b.events


def test_the_ode_plant_clock_reads_as_its_steps():
    from impact_lfd.ode import OdePlant
    from impact_lfd.state import State

    p = Params()
    plant = OdePlant(p)
    q0 = np.array([0.0, p.model.h_b / 2, 0.0, -0.3, 0.2, 0.3, 0.2])
    plant.reset(State(q0, np.zeros(7), 0.25))
    want = plant.sample_times(0.25, 6)
    got = [plant.state.t]
    for _ in range(5):
        plant.step(np.zeros(4))
        got.append(plant.state.t)
    assert got == want
