"""Tests of the task-based QPs of section 4-3 (impact_lfd.qp)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_lfd import qp as Q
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


def lift(q, qd, params, ref=None, t=1.0, t_grasp=0.0, lam_ref=25.0, **kw):
    ref = q[BOX] if ref is None else ref
    return Q.build_lift_qp(q, qd, ref, Z3, Z3, lam_ref, params, t=t, t_grasp=t_grasp, **kw)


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
# structure


@pytest.mark.parametrize("use_ws", [False, True])
@pytest.mark.parametrize("kind", ["free", "lift"])
def test_shapes(kind, use_ws):
    p = Params()
    ws = Q.QPWorkspace(p) if use_ws else None
    q, qd = grasp_state(), np.zeros(NQ)
    if kind == "free":
        built = Q.build_free_qp(q, qd, q[EE], Z4, Z4, p, workspace=ws)
        n, m_eq, m_in = 8, 4, 0
    else:
        built = lift(q, qd, p, workspace=ws)
        n, m_eq, m_in = 15, 11, 6
    pr = built.problem
    assert pr.P.shape == (n, n) and pr.q.shape == (n,)
    assert pr.A.shape == (m_eq, n) and pr.b.shape == (m_eq,)
    if m_in:
        assert pr.G.shape == (m_in, n) and pr.h.shape == (m_in,)
        assert built.ineq_rows == {"friction": slice(0, 4), "normal": slice(4, 6)}
        assert built.eq_rows == {"eom": slice(0, 7), "loops": slice(7, 11)}
    else:
        assert pr.G is None and pr.h is None      # free motion has no inequality
        assert built.ineq_rows == {}
    assert built.kind == kind and built.solver == p.controller.qp_solver
    assert max(s.stop for s in built.slices.values()) == n
    np.testing.assert_allclose(pr.P, pr.P.T)
    assert np.linalg.eigvalsh(pr.P).min() > 0      # w_reg makes P positive definite


def test_free_G_empty():
    p = Params()
    q = grasp_state()
    for ws in (None, Q.QPWorkspace(p)):
        pr = Q.build_free_qp(q, np.ones(NQ), q[EE] + 0.1, Z4, Z4, p, workspace=ws).problem
        assert pr.G is None and pr.h is None and pr.lb is None and pr.ub is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_workspace_matches_fresh_build(seed):
    p = Params()
    ws = Q.QPWorkspace(p)
    for k in range(3):   # several builds: the in-place buffers must not keep stale values
        q, qd = random_state(seed * 10 + k)
        ref = q[BOX] + 0.01 * k
        a = lift(q, qd, p, ref=ref, t=0.01 * k, lam_ref=[20.0 + k, 30.0], workspace=ws).problem
        b = lift(q, qd, p, ref=ref, t=0.01 * k, lam_ref=[20.0 + k, 30.0]).problem
        for name in ("P", "q", "A", "b", "G", "h"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        fa = Q.build_free_qp(q, qd, q[EE] + k, qd[EE], Z4 + k, p, workspace=ws).problem
        fb = Q.build_free_qp(q, qd, q[EE] + k, qd[EE], Z4 + k, p).problem
        for name in ("P", "q", "A", "b"):
            np.testing.assert_array_equal(getattr(fa, name), getattr(fb, name), err_msg=name)


def test_stack_problem_matches_builder():
    """The generic stacking of the task/constraint objects gives the builder's problem."""
    p = Params()
    ws = Q.QPWorkspace(p)
    q, qd = random_state(5)
    ref = q[BOX] + 0.02
    Jc, r = Q.contact_jacobian(q)
    f = Q.smooth_step(0.02, 0.0, p.controller.delta_st)
    prob = Q.stack_problem(
        15,
        [ws.lift_task.objective(q[BOX], qd[BOX], ref, Z3, Z3), ws.force_task.objective([25.0, 25.0])],
        [ws.lift_eom.equality(Q.loop_point_velocities(q, qd, r), Jc), ws.loops.equality(qd, Jc, r)],
        [ws.cone.inequality(), ws.normal.inequality(f)],
        w_reg=p.controller.w_reg)
    built = lift(q, qd, p, ref=ref, t=0.02, workspace=ws).problem
    for name in ("P", "q", "A", "b", "G", "h"):
        np.testing.assert_allclose(getattr(prob, name), getattr(built, name), rtol=1e-15, atol=1e-15)


def test_task_objects():
    task = Q.AccelerationTask("box", slice(0, 3), 15, weight=2.0, kp=900.0, kd=60.0)
    J = task.jacobian()
    assert J.shape == (3, 15) and np.array_equal(J[:, :3], np.eye(3)) and not J.flags.writeable
    pos, vel = np.array([0.1, 0.2, 0.3]), np.array([1.0, 0.0, -1.0])
    ref_pos, ref_vel, ref_acc = pos + 0.01, np.zeros(3), np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(task.compute_error(pos, ref_pos), 0.01)
    a = ref_acc + 900 * 0.01 - 60 * vel
    H, c = task.objective(pos, vel, ref_pos, ref_vel, ref_acc)
    np.testing.assert_allclose(H, 2 * 2.0 * J.T @ J)
    np.testing.assert_allclose(c, -2 * 2.0 * J.T @ a)
    ft = Q.ForceTask("f", (11, 13), 15, weight=1e-3)
    H, c = ft.objective([10.0, 20.0])
    assert H[11, 11] == H[13, 13] == 2e-3 and np.count_nonzero(H) == 2
    assert c[11] == -2e-2 and c[13] == -4e-2 and np.count_nonzero(c) == 2
    np.testing.assert_allclose(ft.compute_error(np.array([10.0, 20.0]), np.array([9.0, 21.0])), [1.0, -1.0])


def test_input_errors():
    p = Params()
    q = grasp_state()
    with pytest.raises(InputError):
        Q.build_free_qp(q, np.zeros(NQ), q[EE][:3], Z4, Z4, p)
    with pytest.raises(InputError):
        lift(q, np.zeros(NQ), p, lam_ref=[1.0, 2.0, 3.0])
    with pytest.raises(InputError):
        Q.build_free_qp(q, np.zeros(NQ), q[EE], Z4, Z4, params_with(kp=1.0), workspace=Q.QPWorkspace(p))
    with pytest.raises(InputError):
        Q.solve_qp(Q.build_free_qp(q, np.zeros(NQ), q[EE], Z4, Z4, p), backend="nope")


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
    kd = p.departures.loop_baumgarte_kd
    assert kd > 0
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
    _, r = Q.contact_jacobian(q)
    damp = np.zeros(NQ)
    damp[EE] = p.departures.ee_joint_damping * Q.loop_point_velocities(q, qd, r)[EE]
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


@pytest.mark.parametrize("backend", Q.BACKENDS)
@pytest.mark.parametrize("t", [0.0, 0.025, 1.0])
def test_lift_solution_at_grasp(t, backend):
    p = Params()
    q, qd = grasp_state(0.4, 0.05, 0.02), np.zeros(NQ)
    ref = q[BOX] + np.array([0.0, 0.01, 0.0])
    ws = Q.QPWorkspace(p)
    built = lift(q, qd, p, ref=ref, t=t, t_grasp=0.0, lam_ref=25.0, workspace=ws)
    sol = Q.solve_qp(built, t=t, mode=(1, 0), q=q, qd=qd, backend=backend)
    f = Q.smooth_step(t, 0.0, p.controller.delta_st)
    check_lift_solution(sol, built, q, qd, p, f)
    # the desired box acceleration (3-18) is reachable: it is met closely
    np.testing.assert_allclose(sol.qdd[BOX], [0.0, p.controller.kp * 0.01, 0.0], atol=1e-3)
    np.testing.assert_allclose(sol.lam_N, 25.0, atol=0.5)
    assert sol.backend == backend and sol.solution.found


def test_lift_hold_still():
    """Reference = current pose at rest: the box is held, the friction carries its weight."""
    p = Params()
    q = grasp_state(0.4, 0.05, 0.02)
    sol = Q.solve_qp(lift(q, np.zeros(NQ), p))
    np.testing.assert_allclose(sol.qdd, 0.0, atol=1e-3)
    np.testing.assert_allclose(sol.lam_T.sum(), p.model.m_b * p.model.g * math.cos(0.02), rtol=1e-4)
    # normal forces: the force tasks' 25 N, unbalanced by the slope m g sin(theta)
    slope = p.model.m_b * p.model.g * math.sin(0.02)
    np.testing.assert_allclose(sol.lam_N[0] - sol.lam_N[1], slope, rtol=1e-2)
    np.testing.assert_allclose(sol.lam_N, 25.0, atol=0.2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lift_random_moving_state(seed):
    """Moving, rotated box with offsets: all constraints hold."""
    p = Params()
    q, qd = random_state(seed)
    qd *= 0.2
    ref = q[BOX] + np.array([0.02, 0.03, -0.05])
    built = lift(q, qd, p, ref=ref, t=0.5, lam_ref=[20.0, 30.0])
    sol = Q.solve_qp(built, t=0.5, mode=(1, 0), q=q, qd=qd)
    check_lift_solution(sol, built, q, qd, p, 1.0)


@pytest.mark.parametrize("backend", Q.BACKENDS)
@pytest.mark.parametrize("damping", [0.0, 25.0])
@pytest.mark.parametrize("moving", [False, True])
def test_free_gravity_compensation(moving, damping, backend):
    """Reference = current state: qdd = 0 and u = -g + b qd_ee (= gravity compensation at rest)."""
    p = Params()
    p = p.replace(departures=p.departures.replace(ee_joint_damping=damping))
    q = grasp_state()
    qd = np.linspace(-1, 1, NQ) if moving else np.zeros(NQ)
    built = Q.build_free_qp(q, qd, q[EE], qd[EE], Z4, p, workspace=Q.QPWorkspace(p))
    sol = Q.solve_qp(built, t=0.0, mode=(0, 0), q=q, qd=qd, backend=backend)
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
    sol = Q.solve_qp(Q.build_free_qp(q, qd, ref_pos, ref_vel, ref_acc, p))
    a = ref_acc + c.kp * (ref_pos - q[EE]) + c.kd * (ref_vel - qd[EE])          # (3-18)
    np.testing.assert_allclose(sol.qdd_ee, a, rtol=1e-6, atol=1e-6)
    m = p.model
    M = np.diag([m.m_1, m.m_1, m.m_2, m.m_2])
    g = np.array([0.0, -m.m_1 * m.g, 0.0, -m.m_2 * m.g])
    np.testing.assert_allclose(M @ sol.qdd_ee, g + sol.u - p.departures.ee_joint_damping * qd[EE], atol=1e-6)


def test_direct_backend_matches_qpsolvers_over_steps():
    """The reused, updated piqp workspace gives the same answers as fresh qpsolvers solves."""
    p = Params()
    ws = Q.QPWorkspace(p)
    for k in range(20):
        q, qd = random_state(100 + k)
        qd *= 0.1
        built = lift(q, qd, p, ref=q[BOX] + 0.01, t=0.002 * k, lam_ref=25.0, workspace=ws)
        a = Q.solve_qp(built, backend="qpsolvers")
        b = Q.solve_qp(built, backend="piqp-direct")
        np.testing.assert_allclose(a.x, b.x, rtol=1e-6, atol=1e-6)
        fb = Q.build_free_qp(q, qd, q[EE] + 0.01 * k, Z4, Z4, p, workspace=ws)
        np.testing.assert_allclose(Q.solve_qp(fb).x, Q.solve_qp(fb, backend="piqp-direct").x, atol=1e-6)
    assert ws.lift.solver is not None and ws.free.solver is not None


# --------------------------------------------------------------------------
# failures


@pytest.mark.parametrize("backend", Q.BACKENDS)
def test_infeasible_lift_raises(backend):
    """lambda_N <= 10 N (a technological limit, 2-26) contradicts lambda_N >= lambda_N_min = 15 N."""
    p = Params()
    q, qd = grasp_state(), np.zeros(NQ)
    cap = Q.VariableBounds("lambda_max", slice(11, 15), 15, upper=[10.0, np.inf, 10.0, np.inf])
    ws = Q.QPWorkspace(p)
    built = lift(q, qd, p, ref=q[BOX] + [0, 0.01, 0], t=1.0, t_grasp=0.0, workspace=ws, extra=[cap])
    assert built.problem.G.shape == (8, 15) and built.ineq_rows["lambda_max"] == slice(6, 8)
    with pytest.raises(QPError) as info:
        Q.solve_qp(built, t=1.0, mode=(1, 0), q=q, qd=qd, backend=backend)
    err = info.value
    assert err.problem is not None and err.problem.G.shape == (8, 15)
    assert err.solution is not None and not err.solution.found
    assert err.t == 1.0 and err.mode == (1, 0)
    np.testing.assert_array_equal(err.q, q)
    np.testing.assert_array_equal(err.qd, qd)
    assert "t = 1.0000 s" in str(err)
    # before the smooth step has risen the same limits are feasible
    ok = lift(q, qd, p, t=0.0, t_grasp=0.0, extra=[cap])
    sol = Q.solve_qp(ok, backend=backend)
    assert np.all(sol.lam_N <= 10.0 + 1e-6)


def test_nonfinite_state_raises_qperror():
    p = Params()
    q = grasp_state()
    q[THETA] = np.nan
    with pytest.raises(QPError) as info:
        Q.solve_qp(lift(q, np.zeros(NQ), p), t=0.1, mode=(1, 0), q=q, qd=np.zeros(NQ))
    assert info.value.problem is not None


def test_error_problem_is_a_copy():
    """The problem attached to a QPError survives later builds with the same workspace."""
    p = Params()
    ws = Q.QPWorkspace(p)
    q = grasp_state()
    built = Q.build_free_qp(q, np.zeros(NQ), q[EE], Z4, Z4, p, workspace=ws)
    bad = Q.BuiltQP(built.problem, built.slices, built.eq_rows, built.ineq_rows, "free", "no-such-solver")
    with pytest.raises(QPError) as info:
        Q.solve_qp(bad)
    b_before = info.value.problem.b.copy()
    Q.build_free_qp(q, np.ones(NQ), q[EE], Z4, Z4, p, workspace=ws)
    np.testing.assert_array_equal(info.value.problem.b, b_before)
    assert info.value.problem.b is not ws.free.buffers.b


def test_benchmark_smoke():
    res = Q.benchmark_qp(n_steps=5)
    assert set(res) >= {"build_lift", "solve_qpsolvers", "solve_direct", "build_free"}
    assert all(v > 0 for v in res.values())


def test_direct_workspace_recovers_after_failure():
    p = Params()
    ws = Q.QPWorkspace(p)
    q = grasp_state()
    Q.solve_qp(lift(q, np.zeros(NQ), p, workspace=ws), backend="piqp-direct")
    solver = ws.lift.solver
    Q.solve_qp(lift(q, np.zeros(NQ), p, ref=q[BOX] + 0.01, workspace=ws), backend="piqp-direct")
    assert ws.lift.solver is solver                       # set up once, then updated
    bad = q.copy()
    bad[THETA] = np.nan
    with pytest.raises(QPError):
        Q.solve_qp(lift(bad, np.zeros(NQ), p, workspace=ws), backend="piqp-direct")
    assert ws.lift.solver is None
    sol = Q.solve_qp(lift(q, np.zeros(NQ), p, workspace=ws), backend="piqp-direct")
    np.testing.assert_allclose(sol.x, Q.solve_qp(lift(q, np.zeros(NQ), p)).x, atol=1e-6)


def test_lift_damping_compensation_uses_the_loop_point_velocity():
    """A relative end-effector/box velocity is not compensated (it stays damped); the shared one is."""
    q = np.array([0.4, 0.3, 0.0, 0.35, 0.3, 0.45, 0.3])
    _, r = Q.contact_jacobian(q)
    qd = np.zeros(NQ)
    qd[3] = 0.1  # end effector 1 moves relative to a box at rest
    v = Q.loop_point_velocities(q, qd, r)
    np.testing.assert_allclose(v[EE], 0.0, atol=1e-15)
    qd = np.zeros(NQ)
    qd[1] = 0.2  # everything moves up together
    qd[4] = qd[6] = 0.2
    np.testing.assert_allclose(Q.loop_point_velocities(q, qd, r)[EE], qd[EE], atol=1e-15)
