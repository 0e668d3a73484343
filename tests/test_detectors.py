"""Kinematic impact detectors (beyond the thesis: sections 3-1-1, 5-2-1): no contact sensing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from impact_lfd.detectors import (
    ImpactDetector,
    JerkBound,
    MomentumObserver,
    detect_offline,
    learn_jerk_bounds,
    learn_observer_thresholds,
    observer_estimates,
    observer_rule_events,
    pair_rule_events,
)
from impact_lfd.errors import InputError, ParameterError
from impact_lfd.log import DONE, EVENTS, RolloutLog
from impact_lfd.params import Params
from impact_lfd.registry import DETECTORS

P = Params()
DT = P.sim.dt


def synthetic(n_hit1=300, n_hit2=320, n_shelf=900, n_end=1300, v=0.4, dv_box=0.1):
    """End effectors in free flight (exactly the robot's model), then velocity jumps at known samples.

    EE 1 hits at n_hit1, EE 2 at n_hit2 (each stops: a velocity jump of v), they then move with the box;
    at n_shelf the box (and the EEs) hit the shelf: a vertical velocity jump of dv_box.
    The inputs are exactly what keeps each end effector's model free of external force, except at the jumps.
    """
    mp = P.model
    n = n_end
    t = np.arange(n) * DT
    q = np.zeros((n, 7))
    qd = np.zeros((n, 7))
    # box: at rest on the floor level, over the shelf for the shelf impact (x_b beyond x_shelf + w/2)
    q[:, 0] = mp.x_shelf + 0.15
    q[:, 1] = 0.5
    qd[n_hit2:n_shelf, 1] = -dv_box
    for k in range(1, n):
        q[k, 1] = q[k - 1, 1] + qd[k, 1] * DT
    x1 = q[0, 0] - mp.w_b / 2 - mp.ee_radius - v * DT * n_hit1
    x2 = q[0, 0] + mp.w_b / 2 + mp.ee_radius + v * DT * n_hit2
    for k in range(n):
        qd[k, 3] = v if k < n_hit1 else 0.0
        qd[k, 5] = -v if k < n_hit2 else 0.0
        qd[k, 4] = qd[k, 6] = qd[k, 1]
    q[:, 3] = x1 + np.concatenate([[0], np.cumsum(qd[1:, 3] * DT)])
    q[:, 5] = x2 + np.concatenate([[0], np.cumsum(qd[1:, 5] * DT)])
    q[:, 4] = q[:, 6] = q[:, 1]
    # the input that makes m a = u + m g - D v hold with no external force: u = m a - m g + D v
    m = np.array([mp.m_1, mp.m_1, mp.m_2, mp.m_2])
    D = P.departures.ee_joint_damping
    u = np.zeros((n, 4))
    a = np.zeros((n, 4))
    a[:-1] = (qd[1:, 3:7] - qd[:-1, 3:7]) / DT
    u[:-1] = m * a[:-1] + m * np.array([0, mp.g, 0, mp.g]) + D * qd[1:, 3:7]
    # at the jumps the input does not explain them (the external force does): hold the free-motion input
    for k in (n_hit1, n_hit2, n_shelf):
        u[k - 1] = m * np.array([0, mp.g, 0, mp.g]) + D * qd[k - 1, 3:7]
    z = np.zeros((n, 4))
    return RolloutLog(t=t, q=q, qd=qd, u=u, lambda_N=z, lambda_T=z, delta=z, mode=np.zeros((n, 2), int))


def test_registered_with_protocol_and_unknown_name_lists_valid_ones():
    for name in ("observer", "jerk"):
        assert name in DETECTORS.names("kinematic")
        assert isinstance(DETECTORS.get(name)(P), ImpactDetector)
    with pytest.raises(InputError, match="valid detectors: contact, observer, jerk"):
        DETECTORS.get("nope")


def test_observer_finds_synthetic_velocity_jumps_without_contacts():
    lg = synthetic()
    r = detect_offline(MomentumObserver(P), lg)       # contacts=None at every sample
    ev = r["events"]
    assert ev["first_ee_contact"] == pytest.approx(300 * DT, abs=DT / 2)
    assert r["first_ee"] == "left"
    # the stops are single jumps; contact after them is held by no force (no input explains nothing):
    # the rule of 4-26 then needs both pushes held, which a free stop does not give, so no grasp
    assert ev["grasp_complete"] is None or ev["grasp_complete"] > 320 * DT


def test_observer_on_a_held_push():
    """Both end effectors pressed by a constant external force from known samples: the 4-26 timing."""
    mp = P.model
    n = 600
    t = np.arange(n) * DT
    q = np.zeros((n, 7))
    q[:, 0], q[:, 1] = 0.4, 0.05
    q[:, 3] = 0.4 - mp.w_b / 2 - mp.ee_radius
    q[:, 5] = 0.4 + mp.w_b / 2 + mp.ee_radius
    q[:, 4] = q[:, 6] = 0.05
    qd = np.zeros((n, 7))
    m = np.array([mp.m_1, mp.m_1, mp.m_2, mp.m_2])
    u = np.tile(m * np.array([0, mp.g, 0, mp.g]), (n, 1))
    # the robot pushes in with 20 N from samples 100 (EE 1) and 110 (EE 2); the box holds them still
    u[99:, 0] += 20.0
    u[109:, 2] -= 20.0
    z = np.zeros((n, 4))
    lg = RolloutLog(t=t, q=q, qd=qd, u=u, lambda_N=z, lambda_T=z, delta=z, mode=np.zeros((n, 2), int))
    ev = detect_offline(MomentumObserver(P), lg)["events"]
    dim = P.controller.delta_im
    assert ev["first_ee_contact"] == pytest.approx(100 * DT, abs=DT / 2)
    assert ev["grasp_complete"] == pytest.approx(110 * DT + dim + DT, abs=DT / 2)


def _implicit_slides(n=200, substeps=4, pulse=None):
    """End effectors on damped slides integrated as MuJoCo's implicit substeps do (damping at the substep's
    end velocity), with a varying input; ``pulse`` = (first sample, last sample, force (4,)) adds a known
    external force over those control periods. Returns (t, q, qd, u) with the box still, away from them."""
    mp = P.model
    D = P.departures.ee_joint_damping
    m = np.array([mp.m_1, mp.m_1, mp.m_2, mp.m_2])
    mg = m * np.array([0.0, -mp.g, 0.0, -mp.g])
    h = DT / substeps
    t = np.arange(n) * DT
    q = np.zeros((n, 7))
    qd = np.zeros((n, 7))
    q[0, 0:2] = 0.4, 0.05
    q[0, 3:7] = 0.1, 0.3, 0.8, 0.3
    u = np.zeros((n, 4))
    for k in range(n - 1):
        u[k] = -mg + 5.0 * np.sin(40.0 * t[k] + np.arange(4))
        f = u[k] + mg
        if pulse is not None and pulse[0] <= k + 1 <= pulse[1]:
            f = f + pulse[2]
        x, v = q[k, 3:7].copy(), qd[k, 3:7].copy()
        for _ in range(substeps):
            v = (m * v + h * f) / (m + h * D)          # m (v' - v) = h (f - D v')
            x = x + h * v
        q[k + 1], qd[k + 1] = q[k], qd[k]
        q[k + 1, 3:7], qd[k + 1, 3:7] = x, v
    u[-1] = u[-2]
    return t, q, qd, u


def test_observer_damping_impulse_is_exact_from_positions():
    """The momentum balance over a period holds with D (q[n] - q[n-1]) for the damping impulse, whatever the
    substeps: the residual of a damped free motion is round-off, and a known external force is recovered; the
    trapezoidal rule on the velocities (the noisy-position choice) is off by a measurable amount."""
    t, q, qd, u = _implicit_slides()
    errs = {}
    for mode in ("position", "velocity"):
        det = MomentumObserver(P.replace(detector=P.detector.replace(observer_damping_impulse=mode)))
        r = []
        for k in range(len(t)):
            det.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
            r.append(det.r_ee.copy())
        errs[mode] = float(np.abs(np.array(r)).max())
    assert errs["position"] < 1e-8
    assert errs["velocity"] > 1e-3
    force = np.array([-3.0, 2.0, 4.0, -1.0])
    t, q, qd, u = _implicit_slides(pulse=(100, 140, force))
    det = MomentumObserver(P)
    for k in range(121):
        det.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
    np.testing.assert_allclose(det.r_ee, force, atol=1e-6)


def test_observer_one_step_residual_does_not_leak_into_the_next_period():
    """Without noise the residual is the period's mean force: one period after a known pulse ends, what is left
    of it is below 1e-6 of it (the gain's 1 - a = 1e-9). The earlier gain, 1e6 1/s, kept 1/1001 of each
    period in the next: a 78 N push read as 78 mN in the period after it opened, above thresholds learned from
    demonstrations."""
    force = np.array([-30.0, 20.0, 40.0, -10.0])
    t, q, qd, u = _implicit_slides(pulse=(100, 140, force))
    for gain, left in ((P.detector.observer_gain, 1e-6), (1e6, None)):
        det = MomentumObserver(P.replace(detector=P.detector.replace(observer_gain=gain)))
        for k in range(142):
            det.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
        if left is not None:
            assert np.all(np.abs(det.r_ee) < left * np.abs(force))
        else:
            np.testing.assert_allclose(det.r_ee, force / 1001.0, rtol=1e-3)


def test_observer_contact_points_sit_at_the_depth_of_the_overlap():
    """A level box, end effector 1's sphere 0.4 mm into the left side, end effector 2 just touching the right
    one: the force acts at depth rho of the overlap (``observer_contact_depth``; MuJoCo's contact point is the
    middle, the thesis's (4-1) the end effector's point q_j), and a corner 0.3 mm into the shelf is raised by
    (1 - rho) of its overlap."""
    mp = P.model
    o = 4e-4
    c = np.array([mp.x_shelf + 0.1, mp.y_shelf + mp.h_b / 2 - 3e-4])
    q = np.concatenate([c, [0.0], [c[0] - mp.w_b / 2 + o, c[1]], [c[0] + mp.w_b / 2, c[1]]])
    face = c[0] - mp.w_b / 2
    for rho in (0.5, 1.0, 0.0):
        det = MomentumObserver(P.replace(detector=P.detector.replace(observer_contact_depth=rho)))
        p1, p2 = det.contact_points(q)
        np.testing.assert_allclose(p1, [face + rho * o, c[1]], atol=1e-12)
        np.testing.assert_allclose(p2, q[5:7], atol=1e-12)
        np.testing.assert_allclose(det.support_points(q)[:, 1], mp.y_shelf - rho * 3e-4, atol=1e-12)
    with pytest.raises(ParameterError, match="observer_contact_depth"):
        P.detector.replace(observer_contact_depth=1.5)


def test_observer_contact_points_are_mujocos():
    """The observer's default depth (the middle of the overlap) is where MuJoCo puts the contact: the box tilted
    on the shelf with one corner 0.3 mm into it, end effector 1's sphere 0.4 mm into the left side; MuJoCo's
    contact positions (mj_forward on the project's model) lie where the observer's model applies the forces, to
    a micrometre (in the plane; MuJoCo's are the world x, z)."""
    import mujoco

    from impact_lfd.kinematics import corners_world
    from impact_lfd.model import build_model, qpos_adr

    mp = P.model
    th, o_c, o_e = 0.01, 3e-4, 4e-4
    c = np.array([mp.x_shelf + 0.1, 0.0])
    q = np.concatenate([c, [th], np.zeros(4)])
    low = corners_world(q, mp)[:, 1].min()
    q[1] = mp.y_shelf - o_c - low                                        # the lower corner o_c into the shelf
    n_ = np.array([math.cos(th), math.sin(th)])
    side = q[0:2] - mp.w_b / 2 * n_                                      # the left side's centre
    C1 = side - (mp.ee_radius - o_e) * n_                                # sphere 1 overlapping by o_e
    q[3:5] = C1 + (mp.ee_radius, 0.0)
    q[5:7] = q[0:2] + (0.3, 0.0)                                         # sphere 2 well clear of the box
    m = build_model(P)
    d = mujoco.MjData(m)
    d.qpos[qpos_adr(m)] = q
    mujoco.mj_forward(m, d)
    geom = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n): n for n in ("box", "ee1", "shelf")}
    pos = {}
    for i in range(d.ncon):
        con = d.contact[i]
        pair = {geom.get(con.geom1), geom.get(con.geom2)}
        key = "ee1" if "ee1" in pair else ("shelf" if "shelf" in pair else None)
        if key is not None and "box" in pair:
            pos.setdefault(key, []).append(con.pos[[0, 2]].copy())
    det = MomentumObserver(P)
    np.testing.assert_allclose(np.mean(pos["ee1"], axis=0), det.contact_points(q)[0], atol=1e-6)
    corner = det.support_points(q)
    j = int(np.argmin(corner[:, 1]))
    np.testing.assert_allclose(np.mean(pos["shelf"], axis=0), corner[j], atol=1e-6)
    # the thesis's point (depth 1) is half an overlap off
    deep = MomentumObserver(P.replace(detector=P.detector.replace(observer_contact_depth=1.0)))
    assert abs(np.mean(pos["ee1"], axis=0)[0] - deep.contact_points(q)[0][0]) > 0.4 * o_e


def test_observer_split_puts_a_single_corners_support_on_that_corner():
    """A box tilted by 20 mrad, at rest on its right corner only, which pushes it up by 10 N and sideways by
    6 N (friction), held by the two end effectors (statics solved for their forces). The split takes each
    corner's friction in proportion to its normal force, exact here: the corner in the air reads zero. Taking
    the friction at the corners' mean height instead (the earlier split) reads |r_y,4 - mean r_y| f_x / w_b
    (0.03 N) on it, the size of the corner thresholds learned from demonstrations."""
    mp = P.model
    th, S = 0.02, np.array([6.0, 10.0])
    n_, t_ = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    p4_body = np.array([mp.w_b / 2, -mp.h_b / 2])
    c = np.array([mp.x_shelf + 0.1, mp.y_shelf - (R @ p4_body)[1]])   # the right corner exactly on the shelf
    p4 = c + R @ p4_body
    P1, P2 = c - mp.w_b / 2 * n_ + 0.01 * t_, c + mp.w_b / 2 * n_ + 0.01 * t_
    g = np.array([0.0, -mp.m_b * mp.g])
    # on the box: F1 = N1 n + T1 t, F2 = -N2 n + T2 t; force and moment balance with S at p4, N1 = 20 N
    N1 = 20.0
    A = np.zeros((3, 3))
    A[0:2, 0], A[0:2, 1], A[0:2, 2] = -n_, t_, t_          # unknowns N2, T1, T2
    A[2] = [_cross2(P2 - c, -n_), _cross2(P1 - c, t_), _cross2(P2 - c, t_)]
    b = np.concatenate([-(S + g + N1 * n_), [-(_cross2(p4 - c, S) + _cross2(P1 - c, N1 * n_))]])
    N2, T1, T2 = np.linalg.solve(A, b)
    F1, F2 = N1 * n_ + T1 * t_, -N2 * n_ + T2 * t_
    np.testing.assert_allclose(F1 + F2 + S + g, 0.0, atol=1e-12)
    r, ex = mp.ee_radius, np.array([1.0, 0.0])
    q = np.concatenate([c, [th], P1 - r * (n_ - ex), P2 + r * (n_ - ex)])
    n = 30
    t = np.arange(n) * DT
    qs, qd = np.tile(q, (n, 1)), np.zeros((n, 7))
    u = np.tile(np.concatenate([F1 + [0.0, mp.m_1 * mp.g], F2 + [0.0, mp.m_2 * mp.g]]), (n, 1))
    det = MomentumObserver(P)
    for k in range(n):
        det.observe(t[k], qs[k], qd[k], None, None if k == 0 else u[k - 1])
    np.testing.assert_allclose(det.corner_force, [0.0, S[1]], atol=1e-9)
    # the earlier split: the friction's moment at the corners' mean height
    corners = det.support_points(q)
    rx, ry = corners[:, 0] - c[0], corners[:, 1] - c[1]
    fx, fy, tau = det.r_box
    n4 = (tau + ry.mean() * fx - rx[0] * fy) / (rx[1] - rx[0])
    assert abs((fy - n4) - (ry[1] - ry.mean()) * fx / mp.w_b) < 1e-3 and abs(fy - n4) > 0.025


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def test_observer_box_wrench_acts_at_the_end_effector_points():
    """The box resting on the shelf on both corners; end effector 1 holds it from the left with a normal push N
    and drags it down by friction T, end effector 2 pushes normally from the right, all at rest. Statics: the
    left corner carries (m_b g + 2 T) / 2, the right one m_b g / 2 (with the box level the forces act at the
    points q_j of 4-6, 4-7; taken 1 cm inside the box, the split is off by ee_radius T / w_b = 0.4 N)."""
    mp = P.model
    N, T, e = 20.0, 4.0, 0.01
    n = 60
    t = np.arange(n) * DT
    q = np.zeros((n, 7))
    q[:, 0], q[:, 1] = mp.x_shelf + 0.2, mp.y_shelf + mp.h_b / 2
    q[:, 3], q[:, 4] = q[0, 0] - mp.w_b / 2, q[0, 1] + e
    q[:, 5], q[:, 6] = q[0, 0] + mp.w_b / 2, q[0, 1] + e
    qd = np.zeros((n, 7))
    # the external forces on the end effectors (from the box): EE 1 (-N, T), EE 2 (N, 0); at rest u = -f - m g
    u = np.tile([N, -T + mp.m_1 * mp.g, -N, mp.m_2 * mp.g], (n, 1))
    det = MomentumObserver(P)
    for k in range(n):
        det.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
    g = mp.m_b * mp.g
    np.testing.assert_allclose(det.push, [N, N], atol=1e-6)
    np.testing.assert_allclose(det.corner_force, [(g + 2 * T) / 2, g / 2], atol=1e-6)


def test_observer_tilted_box_held_in_the_air_has_no_support():
    """The box held in the air by the two end effectors, tilted by theta, at rest: statics with unequal normal
    pushes (N1 - N2 = m_b g sin theta) and frictions (T1 + T2 = m_b g cos theta, moment balance). Nothing
    supports the box, and the observer's corner forces are zero: the spheres (which translate, not rotate)
    touch the tilted sides at p_j = q_j +- r (n - e_x), not at their tips q_j. Taken at q_j, the moment
    r sin(theta) (N1 + N2) would read as a corner-force couple of about r sin(theta) (N1 + N2) / w_b (the
    early first_shelf_contacts of ``reversed``, seeds 7 and 12)."""
    mp = P.model
    th, N1, y0, r = 0.035, 24.0, 0.01, mp.ee_radius
    g = mp.m_b * mp.g
    N2 = N1 - g * math.sin(th)
    # moment about the centre: (w/2)(T2 - T1) - y0 N1 + y0 N2 = 0, and T1 + T2 = g cos(theta)
    dT = 2 * y0 * (N1 - N2) / mp.w_b
    T1, T2 = (g * math.cos(th) - dT) / 2, (g * math.cos(th) + dT) / 2
    n_, t_ = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    c = np.array([mp.x_shelf + 0.05, mp.y_shelf + 0.05])
    P1 = c - mp.w_b / 2 * n_ + y0 * t_
    P2 = c + mp.w_b / 2 * n_ + y0 * t_
    F1, F2 = N1 * n_ + T1 * t_, -N2 * n_ + T2 * t_            # on the box, from the end effectors
    np.testing.assert_allclose(F1 + F2, [0.0, g], atol=1e-12)
    ex = np.array([1.0, 0.0])
    q1, q2 = P1 - r * (n_ - ex), P2 + r * (n_ - ex)            # the spheres' tips facing the box
    n = 40
    t = np.arange(n) * DT
    q = np.tile(np.concatenate([c, [th], q1, q2]), (n, 1))
    qd = np.zeros((n, 7))
    # at rest: u_j = -f_ext,j - m_j g with f_ext,j = -F_j
    u = np.tile(np.concatenate([F1 + [0.0, mp.m_1 * mp.g], F2 + [0.0, mp.m_2 * mp.g]]), (n, 1))
    det = MomentumObserver(P)
    for k in range(n):
        det.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
    np.testing.assert_allclose(det.corner_force, [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(det.push, [N1, N2], atol=1e-9)
    # the forces taken at the tips q_j: a couple of about r sin(theta) (N1 + N2) / w_b on the corners
    tips = MomentumObserver(P)
    tips.contact_points = lambda qq: (qq[3:5], qq[5:7])
    for k in range(n):
        tips.observe(t[k], q[k], qd[k], None, None if k == 0 else u[k - 1])
    couple = r * math.sin(th) * (N1 + N2) / mp.w_b
    assert abs(tips.corner_force[0] + tips.corner_force[1]) < 1e-9
    assert abs(abs(tips.corner_force[0]) - couple) < 0.05 * couple and couple > 0.15


def test_learned_observer_thresholds_on_seed0(seed0_demos):
    """Learned from seed 0's labelled demonstrations, by either objective: above the open-contact floor; with
    the thresholds of the ``events`` objective (the default) every event of those demonstrations is found within
    the tolerance. The ``samples`` objective (kept selectable) promises no such thing: since the one-step
    residual stopped leaking 1/1001 of each period into the next, its classifier puts the end-effector threshold
    at ~5e-8 N, and one seed-0 demonstration's grasp_complete comes 16 ms early with it."""
    floor = [0.0, 0.0]
    for lg in seed0_demos:
        det = MomentumObserver(P, thresholds=(math.inf, math.inf))
        for k in range(len(lg)):
            tk = float(lg.t[k])
            det.observe(tk, lg.q[k], lg.qd[k], None, None if k == 0 else lg.u[k - 1])
            if 2 <= k and tk < lg.events["first_ee_contact"] - 2 * DT:
                floor[0] = max(floor[0], float(np.abs(det.push).max()))
    learned = {}
    for objective in ("events", "samples"):
        p = P.replace(detector=P.detector.replace(observer_learn=objective))
        te, tc = learned[objective] = learn_observer_thresholds(seed0_demos, p)
        assert te >= P.detector.observer_floor_margin * floor[0] and tc > 0
    for lg in seed0_demos:
        r = detect_offline(MomentumObserver(P, thresholds=learned["events"]), lg)
        for e in EVENTS:
            assert abs(r["events"][e] - lg.events[e]) <= P.detector.tolerance, e
    assert learned["events"] != learned["samples"]
    with pytest.raises(InputError, match="no complete impact phases"):
        learn_observer_thresholds([], P)


def test_pair_rule_events_are_the_observers_state_machine(seed0_demos):
    """The vectorised rules the threshold learning scores with give the events of MomentumObserver itself, to
    the sample, on every seed-0 demonstration and over thresholds from far below to far above the learned ones."""
    dim = P.controller.delta_im
    checked = 0
    runs, _ = observer_estimates(MomentumObserver(P, thresholds=(math.inf, math.inf)), seed0_demos, P)
    assert len(runs) == len(seed0_demos)
    for t, push, corner, over, lg in runs:
        for te, tc in ((0.01, 0.01), (0.1, 0.5), (2.0, 3.0), (30.0, 30.0)):
            ev = detect_offline(MomentumObserver(P, thresholds=(te, tc)), lg)["events"]
            first, grasp = pair_rule_events(t, push > te, 1, dim)
            assert (first, grasp) == (ev["first_ee_contact"], ev["grasp_complete"]), (te, tc)
            if grasp is None:
                continue
            start = int(np.searchsorted(t, grasp, side="right"))   # the corner rules start the sample after
            assert pair_rule_events(t, (corner > tc) & over, start, dim) == \
                (ev["first_shelf_contact"], ev["placed"]), (te, tc)
            assert observer_rule_events(t, push, corner, over, (te, tc), dim) == tuple(ev[e] for e in EVENTS)
            checked += 1
    assert checked >= 3 * len(seed0_demos)


def test_pair_rule_events_on_a_flicker():
    """Both on from sample 10, one off for a sample at 30: the Delta_im wait restarts at 31."""
    t = np.arange(200) * DT
    on = np.zeros((200, 2), dtype=bool)
    on[10:, 0] = True
    on[12:, 1] = True
    on[30, 1] = False
    k = int(round(P.controller.delta_im / DT)) + 1          # the first sample more than Delta_im after the start
    first, done = pair_rule_events(t, on, 0, P.controller.delta_im)
    assert first == t[10]
    assert done == t[31 + k] if 31 + k < 200 else done is None
    assert pair_rule_events(t, on, 0, 10.0) == (t[10], None)
    assert pair_rule_events(t, np.zeros((200, 2), dtype=bool), 0, 0.01) == (None, None)


def test_truth_moves_flags_a_zero_force_flicker(seed0_demos):
    """One sample of delta_1 = -0.5 um shortly before grasp_complete (a contact that separates by half a
    micrometre) restarts the 4-26 wait: the reference event moves by more than the tolerance, and truth_moves
    says so at the smallest shift (1 um)."""
    import copy

    from impact_lfd.detect_eval import contact_events, truth_moves

    lg = copy.deepcopy(seed0_demos[0])
    k = int(np.searchsorted(lg.t, lg.events["grasp_complete"] - 0.005))
    lg.delta = lg.delta.copy()
    lg.delta[k, 0] = -0.5e-6
    ev = contact_events(lg, P)
    assert ev["grasp_complete"] - seed0_demos[0].events["grasp_complete"] > P.detector.tolerance
    lg.events = {e: (math.nan if v is None else v) for e, v in ev.items()}
    moves = truth_moves(lg, P)
    assert moves["grasp_complete"] == min(P.detector.truth_shifts)
    assert moves["first_ee_contact"] is None


def test_jerk_finds_synthetic_velocity_jumps():
    lg = synthetic()
    r = detect_offline(JerkBound(P, bounds=(100.0, 100.0)), lg)
    ev = r["events"]
    assert ev["first_ee_contact"] == pytest.approx(300 * DT, abs=DT / 2)
    # both end effectors hit, then quiet for Delta_im after the last jump (+ the jerk's 2-sample memory)
    dim = P.controller.delta_im
    assert ev["grasp_complete"] == pytest.approx(322 * DT + dim, abs=1.5 * DT)
    assert ev["first_shelf_contact"] == pytest.approx(900 * DT, abs=DT / 2)


def test_detectors_on_a_demonstration_with_contacts_none(seed0_demos):
    lg = seed0_demos[0]
    for name in ("observer", "jerk"):
        det = DETECTORS.get(name)(P) if name == "observer" else JerkBound(P, learn_jerk_bounds(seed0_demos, P))
        r = detect_offline(det, lg)
        t = r["events"]["first_ee_contact"]
        assert t is not None and abs(t - lg.events["first_ee_contact"]) <= 2 * DT, name
    r = detect_offline(MomentumObserver(P), lg)
    for e in EVENTS:        # measured on seed 0: 0-1 ms on every demonstration event
        assert abs(r["events"][e] - lg.events[e]) <= 2 * DT, e


def test_wrong_sampling_rate_refused():
    det = MomentumObserver(P)
    q = np.zeros(7)
    det.observe(0.0, q, q, None, None)
    with pytest.raises(InputError, match="tuned for samples every 1 ms.*resample"):
        det.observe(0.002, q, q, None, np.zeros(4))


def test_sensor_noise_is_seeded_and_changes_what_the_detector_sees():
    lg = synthetic()
    pn = P.replace(detector=P.detector.replace(sensor_noise_pos=1e-4, sensor_noise_vel=1e-3, sensor_noise_seed=3))
    a = detect_offline(MomentumObserver(pn), lg)
    b = detect_offline(MomentumObserver(pn), lg)
    assert a["events"] == b["events"]
    assert a["events"]["first_ee_contact"] == pytest.approx(300 * DT, abs=3 * DT)
    det = MomentumObserver(pn)
    assert det.thr_ee > MomentumObserver(P).thr_ee


def test_online_rollout_driven_by_observer(seed0_model):
    from impact_lfd.execution import run_execution

    log, m = run_execution(seed0_model, "nominal", "rs", "mujoco", P, detector="observer")
    assert log.meta["detector"] == "observer"
    assert all(math.isfinite(log.events[e]) for e in EVENTS)
    assert tuple(log.mode[-1]) == DONE


def test_tiny_detect_eval_writes_every_key(tmp_path, monkeypatch):
    from impact_lfd import detect_eval as de

    # one seed, one scenario, in process (the pool's job function is the same)
    from inline_pool import InlinePool as _Pool

    monkeypatch.setattr("impact_lfd.pipeline.make_pool", lambda workers: _Pool())
    params = P.replace(demo=P.demo.replace(n_demos=2))
    res = de.detect_eval(tmp_path, [0], params=params, workers=1, scenarios=["nominal"], progress=False)
    js = json.loads((tmp_path / "detect.json").read_text())
    assert (tmp_path / "detect.png").exists()
    assert set(js["detectors"]) == {"observer", "jerk"}
    keys = {"events", "missed", "false", "mean_abs_error_s", "max_abs_error_s", "by_event"}
    for d in js["detectors"].values():
        assert keys <= set(d) and keys <= set(d["noisy"])
        assert set(d["by_event"]) == set(EVENTS)
        assert d["events"] == 4 * 3                 # 2 demos + 1 RS run, 4 events each
    assert js["online"]["detector"] == res["best"] and set(js["online"]["runs"]) == {"nominal"}
    thr = js["observer_thresholds"]["clean"]
    assert 0 < thr["ee_min"] <= thr["ee_max"] and 0 < thr["corner_min"] <= thr["corner_max"]
    assert set(js["truth_sensitivity"]) == {f"{s * 1e6:g}um" for s in P.detector.truth_shifts}
    for d in js["detectors"].values():
        for b in d["beyond_tolerance"]:
            assert b["error_s"] is None or abs(b["error_s"]) > js["tolerance_s"]
    assert js["observer_learn"] == "events"
    orc = js["detectors"]["observer"]["threshold_oracle"]
    assert orc["events"] == 4 * 3 and orc["beyond_tolerance"] == len(orc["beyond"])
    runs = [r for row in (json.loads(x) for x in (tmp_path / "detect.jsonl").read_text().splitlines())
            if row["key"].startswith("seed") for r in row["runs"]]
    assert len(runs) == 3 and all(0 <= r["observer_oracle_s"][e] < 0.5 for r in runs for e in EVENTS)
    # resumable: a rerun does no job
    monkeypatch.setattr(de, "seed_job", lambda *a: pytest.fail("reran a finished seed"))
    de.detect_eval(tmp_path, [0], params=params, workers=1, scenarios=["nominal"], progress=False)
    # ... and only with the same parameters
    other = params.replace(detector=params.detector.replace(observer_learn="samples"))
    with pytest.raises(InputError, match="other parameters"):
        de.detect_eval(tmp_path, [0], params=other, workers=1, scenarios=["nominal"], progress=False)


def test_stable_reference_scores_only_events_whose_reference_holds():
    """summarize's extra figure: the score over the reference events that move by no more than the tolerance
    under +-min(truth_shifts); an event 20 ms off whose reference moves at 1 um is left out of it (and counted
    as an unstable one of the events beyond the tolerance), one 15 ms off whose reference holds is kept."""
    from impact_lfd.detect_eval import summarize

    truth = {"first_ee_contact": 0.30, "grasp_complete": 0.35, "first_shelf_contact": 1.0, "placed": 1.1}
    det = {"first_ee_contact": 0.301, "grasp_complete": 0.35, "first_shelf_contact": 1.015, "placed": 1.12}
    moves = {"first_ee_contact": None, "grasp_complete": 5e-6, "first_shelf_contact": None, "placed": 1e-6}
    run = {"kind": "rs", "name": "nominal", "truth": truth, "truth_moves_m": moves,
           "detected": {"observer": {"clean": {"events": det}, "noisy": {"events": det}}}}
    res = summarize([{"key": "seed 0", "seed": 0, "runs": [run]}], [0], ["observer"], ["nominal"], P)
    d = res["detectors"]["observer"]
    assert d["max_abs_error_s"] == pytest.approx(0.02)
    st = d["stable_reference"]
    assert st["shift_m"] == min(P.detector.truth_shifts)
    assert st["events"] == 3 and st["missed"] == 0
    assert st["max_abs_error_s"] == pytest.approx(0.015)
    assert st["beyond_tolerance"] == 2 and st["beyond_tolerance_unstable"] == 1


def test_cli_bad_detector_inputs(capsys):
    from impact_lfd.cli import main

    assert main(["execute", "m.npz", "--detector", "nope"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["demos", "--detector", "contact", "--sensor-noise", "1e-4,1e-3", "--out", "x.npz"]) == 2
    assert "kinematic detectors only" in capsys.readouterr().err
    assert main(["demos", "--detector", "observer", "--sensor-noise", "abc", "--out", "x.npz"]) == 2
    assert "give POS,VEL" in capsys.readouterr().err
    assert main(["detect-eval", "--seeds", "5..2", "--out", "d"]) == 2


def test_bad_damping_impulse_choice_is_a_parameter_error():
    from impact_lfd.errors import ParameterError

    with pytest.raises(ParameterError, match="observer_damping_impulse = 'bogus'; use one of auto, position, velocity"):
        P.detector.replace(observer_damping_impulse="bogus")
    with pytest.raises(ParameterError, match="observer_learn = 'bogus'; use one of events, samples"):
        P.detector.replace(observer_learn="bogus")


def test_the_noisy_observer_gain_is_the_one_chosen_on_held_out_seeds():
    """``observer_gain_noisy`` is what scripts/observer_gain.py chose, by its rule, on seeds that detect-eval
    does not score (docs/results/observer_gain.json)."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    rec = json.loads((root / "docs" / "results" / "observer_gain.json").read_text())
    spec = importlib.util.spec_from_file_location("observer_gain", root / "scripts" / "observer_gain.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert not set(rec["held_out"]["seeds"]) & set(rec["eval"]["seeds"])
    assert rec["eval"]["seeds"] == list(range(0, 20))
    assert mod.choose(rec["held_out"]["scores"]) == rec["chosen"] == rec["default"]
    assert P.detector.observer_gain_noisy == rec["chosen"]
    # the rule: the fewest demonstrations lost in the closed loop on the held-out seeds, then the fewest missed +
    # false, ties by the mean error
    scores = rec["held_out"]["scores"].values()
    assert all("demos_failed" in s and s["demos"] == P.demo.n_demos * len(rec["held_out"]["seeds"]) for s in scores)
    least = min(s["demos_failed"] for s in scores)
    eligible = [s for s in scores if s["demos_failed"] == least]
    best = min(eligible, key=lambda s: s["missed"] + s["false"])
    chosen = rec["held_out"]["scores"][f"{rec['chosen']:g}"]
    assert chosen["demos_failed"] == least and chosen["missed"] + chosen["false"] == best["missed"] + best["false"]
    # the hold level of the fixed thresholds, chosen by the same rule on the same held-out seeds
    hold = rec["hold"]
    assert mod.choose(hold["held_out"]) == hold["chosen"] == hold["default"] == P.detector.hold_sigmas
    assert hold["gain"] == P.detector.observer_gain_noisy and hold["noise_sigmas"] == P.detector.noise_sigmas


class _Scripted(MomentumObserver):
    """The observer's rules on scripted estimates: push (2,) and corner forces (2,) per sample."""

    script: list = []

    def estimates(self, q, qd, u):
        self.push, self.corner_force = (np.array(x, dtype=float) for x in self.script[self._n])
        self._n += 1
        return self.push, self.corner_force

    def _reset_state(self):
        super()._reset_state()
        self._n = 0


def _place_with_dip(hold_sigmas: float) -> float:
    """``placed`` from scripted estimates: both end effectors on, then both corners on (over the shelf) with
    one corner dipping, for one sample in the middle of the Delta_im wait, to halfway between its hold level
    and its start threshold; NaN if never."""
    p = P.replace(detector=P.detector.replace(sensor_noise_pos=1e-4, sensor_noise_vel=1e-3, hold_sigmas=hold_sigmas))
    det = _Scripted(p)
    assert det.hold_corner < det.thr_corner or hold_sigmas >= p.detector.noise_sigmas
    hi_ee, hi_c = 2 * det.thr_ee, 2 * det.thr_corner
    dip = 0.5 * (det.hold_corner + det.thr_corner)
    n_im = int(round(det.delta_im / DT))
    script = [((0, 0), (0, 0))] * 5 + [((hi_ee, hi_ee), (0, 0))] * (n_im + 5) + [((hi_ee, hi_ee), (0, 0))] * 5
    script += [((hi_ee, hi_ee), (hi_c, hi_c))] * (n_im // 2) + [((hi_ee, hi_ee), (hi_c, dip))]
    script += [((hi_ee, hi_ee), (hi_c, hi_c))] * (n_im + 5)
    det.script = script
    q = np.zeros(7)
    q[0], q[1] = P.model.x_shelf + P.model.w_b, 0.3            # the box over the shelf: both corners count
    det.reset()
    for n in range(len(script)):
        det.observe(n * DT, q, np.zeros(7), None, np.zeros(4))
    return det.events["placed"]


def test_with_noise_a_held_contact_stays_on_down_to_its_hold_level():
    """Fixed thresholds with noise: a corner already on that dips below its start threshold but not below its
    hold level (``hold_sigmas``) stays on, so the Delta_im wait for ``placed`` does not restart; with the hold
    at ``noise_sigmas`` (no hold) the same dip restarts it and ``placed`` comes later."""
    held = _place_with_dip(P.detector.hold_sigmas)
    unheld = _place_with_dip(P.detector.noise_sigmas)
    assert math.isfinite(held) and math.isfinite(unheld)
    assert unheld > held + 5 * DT


def test_the_hold_leaves_learned_and_noise_free_thresholds_alone():
    noisy = P.replace(detector=P.detector.replace(sensor_noise_pos=1e-4, sensor_noise_vel=1e-3))
    for det in (MomentumObserver(P), MomentumObserver(noisy, thresholds=(3.0, 2.0)), MomentumObserver(P, (3.0, 2.0))):
        assert (det.hold_ee, det.hold_corner) == (det.thr_ee, det.thr_corner)
    det = MomentumObserver(noisy)
    assert det.hold_ee < det.thr_ee and det.hold_corner < det.thr_corner


def test_threshold_oracle_is_each_events_best_threshold(seed0_demos):
    """Per event, the oracle's least error is the least over its thresholds of what the observer itself
    detects with that threshold (first_ee_contact and grasp_complete: the end-effector threshold alone
    decides them), and no more than the error of the learned thresholds on a grid point."""
    from impact_lfd.detect_eval import ORACLE_THRESHOLDS, threshold_oracle

    lg = seed0_demos[0]
    orc = threshold_oracle(lg, P)
    errs = []
    for thr in ORACLE_THRESHOLDS[::6]:
        ev = detect_offline(MomentumObserver(P, thresholds=(float(thr), math.inf)), lg)["events"]
        errs.append([abs(ev[e] - lg.events[e]) if ev[e] is not None else math.inf
                     for e in ("first_ee_contact", "grasp_complete")])
    least = np.min(np.array(errs), axis=0)
    assert orc["first_ee_contact"] <= least[0] + 1e-12 and orc["grasp_complete"] <= least[1] + 1e-12
    assert all(orc[e] is not None and orc[e] <= P.detector.tolerance for e in EVENTS)
