"""The dual-Panda task (issue 16): scene, robot model, QPs, torque-rate limit, scripted grasp-and-lift and place."""

import math
import warnings

import mujoco
import numpy as np
import pytest

from impact_lfd.control.modeqp import QPWorkspace, build_qp
from impact_lfd.control.solvers import check_solution, make_solver
from impact_lfd.dual_panda.control import IMPACT, LIFT, PLACED, SHELF, PandaModeTracker, free_motion_qp, lifting_qp
from impact_lfd.dual_panda.model import build_model, motor_names
from impact_lfd.dual_panda.params import ARMS, DualPandaParams, SceneParams
from impact_lfd.dual_panda.plant import PandaContacts
from impact_lfd.dual_panda.robot import PandaRobot
from impact_lfd.dual_panda.scripted import REST_WINDOW, initial_state, run_scripted
from impact_lfd.errors import InputError

P = DualPandaParams()
#: the lift-only task of the first slice (lift, then hold): shorter than the whole task
P_LIFT = P.replace(script=P.script.replace(place=False))


@pytest.fixture(scope="module")
def model():
    return build_model(P)


@pytest.fixture(scope="module")
def scripted():
    return run_scripted(P_LIFT)


@pytest.fixture(scope="module")
def placed():
    return run_scripted(P)


def test_scene_builds_without_warnings_with_the_pandas_torque_limits(model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = build_model(P)
    assert (m.nq, m.nv, m.nu) == (21, 20, 14)
    assert m.neq == 0 and m.ntendon == 0 and m.npair == 5
    assert all(m.geom_contype[i] == 0 and m.geom_conaffinity[i] == 0 for i in range(m.ngeom))
    for a in ARMS:
        for i, name in enumerate(motor_names(a)):
            act = m.actuator(name)
            lim = P.scene.torque_limit[i]
            assert np.allclose(act.forcerange, [-lim, lim]) and np.allclose(act.ctrlrange, [-lim, lim])
            assert act.biastype[0] == mujoco.mjtBias.mjBIAS_NONE and act.gainprm[0] == 1.0
    assert [P.scene.torque_limit[i] for i in (0, 3, 4, 6)] == [87.0, 87.0, 12.0, 12.0]
    d = mujoco.MjData(m)
    s0 = initial_state(P, m)
    d.qpos[:] = s0.q
    mujoco.mj_forward(m, d)
    for _ in range(200):                   # gravity compensation only: nothing warns or moves much
        mujoco.mj_forward(m, d)
        d.ctrl[:] = d.qfrc_bias[6:] - d.qfrc_passive[6:]
        mujoco.mj_step(m, d)
    assert not d.warning.number.any()
    sc = P.scene
    # plate: mass, size, and where the initial state puts its face centre (gap from the box faces)
    for a, s in zip(ARMS, (1.0, -1.0), strict=True):
        assert m.body(f"{a}_plate").mass[0] == pytest.approx(sc.plate_mass)
        assert np.allclose(m.geom(f"{a}_plate").size, [sc.plate_half, sc.plate_half, sc.plate_thickness / 2])
        assert np.allclose(m.body(f"{a}_link0").pos, [sc.base_x, s * sc.base_y, 0.0])
        d.qpos[:] = s0.q
        mujoco.mj_kinematics(m, d)
        p = d.site(f"{a}_plate").xpos
        assert np.allclose(p, [sc.box_x, s * (sc.box_size / 2 + P.script.gap), sc.table_top + sc.box_size / 2],
                           atol=1e-6)
        assert np.allclose(d.site(f"{a}_plate").xmat.reshape(3, 3)[:, 2], [0.0, -s, 0.0], atol=1e-6)
    assert m.body("box").mass[0] == pytest.approx(sc.box_mass)
    assert np.allclose(m.geom("box").size, [sc.box_size / 2] * 3)
    assert np.allclose(d.body("box").xpos, [sc.box_x, 0.0, sc.table_top + sc.box_size / 2])
    assert m.geom("table").pos[2] + m.geom("table").size[2] == pytest.approx(sc.table_top)
    assert m.geom("shelf").pos[2] + m.geom("shelf").size[2] == pytest.approx(sc.shelf_top)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == P.contact.impratio


def _random_state(m, rng):
    s0 = initial_state(P, m)
    q = s0.q.copy()
    q[7:] += 0.1 * rng.standard_normal(14)
    q[:3] = [0.45, 0.0, 1.2]                 # the box away from everything: no contact
    q[3:7] = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]
    qd = rng.standard_normal(m.nv)
    return q, qd


def test_context_agrees_with_finite_differences(model):
    m = model
    rng = np.random.default_rng(0)
    q, qd = _random_state(m, rng)
    robot = PandaRobot(P, m)
    ctx = robot.new_context()
    robot.update(ctx, 0.0, q, qd)
    d = mujoco.MjData(m)
    # M and the bias from inverse dynamics (no contacts: qfrc_inverse = M qacc + h)
    d.qpos[:], d.qvel[:] = q, qd
    d.qacc[:] = 0.0
    mujoco.mj_inverse(m, d)
    h = d.qfrc_inverse.copy()
    assert np.allclose(ctx.bias, h, atol=1e-9)
    for i in range(m.nv):
        d.qacc[:] = 0.0
        d.qacc[i] = 1.0
        mujoco.mj_inverse(m, d)
        assert np.allclose(ctx.M[:, i], d.qfrc_inverse - h, atol=1e-8)
    assert np.allclose(ctx.M, ctx.M.T)

    eps = 1e-6

    def frames(qq):
        d.qpos[:] = qq
        mujoco.mj_kinematics(m, d)
        return [(d.site(f"{a}_plate").xpos.copy(), d.site(f"{a}_plate").xmat.reshape(3, 3).copy()) for a in ARMS]

    def step(qq, v, h_):
        out = qq.copy()
        mujoco.mj_integratePos(m, out, v, h_)
        return out

    # site Jacobians: J qd = d/dt (position, rotation) along qd
    (p0, R0), (p1, R1) = frames(q)
    (pa, Ra), (pb, Rb) = frames(step(q, qd, eps))
    (pa_, Ra_), (pb_, Rb_) = frames(step(q, qd, -eps))
    for k, (pp, pm, Rp, Rm, R) in enumerate(((pa, pa_, Ra, Ra_, R0), (pb, pb_, Rb, Rb_, R1))):
        v_fd = (pp - pm) / (2 * eps)
        W = (Rp - Rm) / (2 * eps) @ R.T
        w_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(ctx.vel[k], np.concatenate([v_fd, w_fd]), atol=1e-6)
    # Jdot qd: the change of J qd along qd
    ctx2 = robot.new_context()
    ctx3 = robot.new_context()
    robot.update(ctx2, 0.0, step(q, qd, eps), qd)
    robot.update(ctx3, 0.0, step(q, qd, -eps), qd)
    for k in range(2):
        fd = (ctx2.J[k] @ qd - ctx3.J[k] @ qd) / (2 * eps)
        assert np.allclose(ctx.Jdqd[k], fd, atol=1e-5)
    fd = (ctx2.box_J @ qd - ctx3.box_J @ qd) / (2 * eps)
    assert np.allclose(ctx.box_Jdqd, fd, atol=1e-5)
    # contact Jacobian: J_c qd = R^T (velocity of the box-fixed point at p minus the plate's), rotated
    robot.update(ctx, 0.0, q, qd)
    ctx.grasp_terms()
    bid = m.body("box").id

    def box_point(qq, r):
        d.qpos[:] = qq
        mujoco.mj_kinematics(m, d)
        return d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ r, d.xmat[bid].reshape(3, 3).copy()

    for k in range(2):
        r = ctx.r[k]
        (bp, bR), (bm, bRm) = box_point(step(q, qd, eps), r), box_point(step(q, qd, -eps), r)
        v_box = (bp - bm) / (2 * eps)
        Wb = (bR - bRm) / (2 * eps) @ ctx.box_R.T
        w_box = np.array([Wb[2, 1], Wb[0, 2], Wb[1, 0]])
        RT = ctx.R[k].T
        expect = np.concatenate([RT @ (v_box - ctx.vel[k, :3]), RT @ (w_box - ctx.vel[k, 3:])])
        assert np.allclose(ctx.Jc[6 * k:6 * k + 6] @ qd, expect, atol=1e-6)


def test_qps_have_the_issues_sizes(model):
    robot = PandaRobot(P, model)
    free, lift = free_motion_qp(P, robot), lifting_qp(P, robot)
    assert free.n == 28 and lift.n == 46
    assert sum(c.rows for c in lift.equalities) == 32
    assert lift.ineq_rows["wrench_cone"] == slice(0, 22)


def test_scripted_grasp_and_lift_succeeds(scripted):
    r, mt = scripted, scripted.metrics
    assert (r.mode == LIFT).any()
    assert mt["lift_mm"] == pytest.approx(1e3 * P.script.lift, abs=5.0)
    assert mt["tilt_deg"] < 0.5
    assert mt["min_normal_force_after_ramp_N"] >= P.controller.lambda_min * 0.99
    assert mt["slip_mm"] <= 1.0
    assert (r.wrench[r.mode == LIFT][:, :, 2] > 0).all()       # never lets go while held
    assert mt["impact_peak_normal_force_N"] > 100.0             # it is an impact at speed


def test_torque_rate_limit_holds_on_recorded_states(scripted, model):
    r = scripted
    rate = P.controller.torque_rate * P.sim.dt
    assert np.abs(np.diff(r.u, axis=0)).max() <= rate * (1 + 1e-6)
    # the lifting QP at recorded lifting states, from a previous torque far from its answer
    robot = PandaRobot(P, model)
    ctx = robot.new_context()
    qp = lifting_qp(P, robot)
    ws = QPWorkspace(qp)
    solver = make_solver("daqp")
    qp.task("posture").set_target(r.q[0, 7:])
    for i in np.flatnonzero(r.mode == LIFT)[::200]:
        robot.update(ctx, r.t[i], r.q[i], r.qd[i])
        ctx.set_grasp(r.t_grasp)
        u_prev = r.u[i - 1] + np.tile([3.0, -3.0, 3.0, -3.0, 1.0, -1.0, 1.0], 2)
        ctx.u_prev[...] = u_prev
        qp.task("box_pose").set_target(r.q[i, :3], np.eye(3))
        qp.task("normal_force").set_target(P.controller.lambda_ref)
        x = solver.solve(build_qp(qp, ctx, ws), ctx, LIFT)
        check_solution(ws, x, True, 0)
        assert np.abs(x[qp.layout["u"]] - u_prev).max() <= rate * (1 + 1e-6)


def test_scripted_grasp_lift_and_place_succeeds_with_the_torque_rate_limit(placed):
    r, mt, c = placed, placed.metrics, P.controller
    assert P.controller.torque_rate_on
    assert r.success, r.reason
    ev = list(r.events.values())
    assert all(np.isfinite(ev)) and ev == sorted(ev)
    # every mode is visited, in order, and the placed rule needs its window after the shelf contact
    assert list(dict.fromkeys(r.mode.tolist())) == [0, 1, 2, SHELF, PLACED]
    assert r.events["placed"] - r.events["first_shelf_contact"] >= c.place_settle - 1e-9
    assert mt["lift_mm"] == pytest.approx(1e3 * P.script.lift, abs=5.0)
    assert abs(mt["place_bottom_mm"]) < 2.0 and abs(mt["place_dx_mm"]) < 5.0
    assert mt["shelf_peak_force_N"] > P.scene.box_mass * P.scene.g    # the box hits the shelf at speed
    assert mt["peak_torque_rate_Nm_per_ms"] <= 1.0 + 1e-6
    # the plates released the box: it rests on the shelf alone at the end
    last = r.t >= r.t[-1] - REST_WINDOW
    assert (r.wrench[last][:, :, 2] < c.contact_force_min).all()
    assert r.support[last][:, 1].mean() == pytest.approx(P.scene.box_mass * P.scene.g, rel=0.02)


def _contacts(support_shelf: float, edges) -> PandaContacts:
    return PandaContacts(wrench=np.zeros((2, 6)), n_plate=np.zeros(2, dtype=int),
                         support=np.array([0.0, support_shelf, 0.0]), shelf_edges=np.asarray(edges, float))


def test_the_placed_rule_fires_on_a_recorded_rest_and_not_on_one_edge(placed):
    r, c = placed, P.controller
    last = np.flatnonzero(r.t >= r.t[-1] - REST_WINDOW)
    assert (r.shelf_edges[last] > c.contact_force_min).all()          # a recorded rest on both halves

    def replay(edges_scale, force_scale=1.0):
        tr = PandaModeTracker(P)
        tr.mode = SHELF
        for i in last:
            mode = tr.update(float(r.t[i]), _contacts(force_scale * r.support[i, 1], r.shelf_edges[i] * edges_scale))
        return mode, tr.t_placed

    mode, t_placed = replay(np.ones(2))
    assert mode == PLACED
    assert t_placed == pytest.approx(r.t[last[0]] + c.place_settle, abs=1e-9)
    assert replay(np.array([1.0, 0.0]))[0] == SHELF                    # only the near half carries: tilted
    assert replay(np.array([0.0, 1.0]))[0] == SHELF
    assert replay(np.ones(2), force_scale=0.4)[0] == SHELF            # too little of the weight on the shelf


def test_the_grasp_completes_only_once_the_impact_forces_have_settled():
    c = P.controller
    dt = P.sim.dt

    def pressed(f):
        w = np.zeros((2, 6))
        w[:, 2] = f
        return PandaContacts(wrench=w, n_plate=np.ones(2, dtype=int), support=np.zeros(3),
                             shelf_edges=np.zeros(2))

    tr = PandaModeTracker(P)
    t, steps = 0.0, int(round(2 * c.grasp_settle / dt))
    for _ in range(steps):                                  # a rebound above grasp_force_max: still the impact
        tr.update(t, pressed([c.lambda_ref, 2 * c.grasp_force_max]))
        t += dt
    assert tr.mode == IMPACT
    t_settled = t
    while tr.mode == IMPACT and t < t_settled + 1.0:
        tr.update(t, pressed([c.lambda_ref, c.lambda_ref]))
        t += dt
    assert tr.mode == LIFT
    assert tr.t_grasp == pytest.approx(t_settled + c.grasp_settle, abs=1e-9)


def test_without_the_limit_the_switches_jump_more():
    r = run_scripted(P_LIFT.replace(controller=P.controller.replace(torque_rate_on=False)), duration=0.45)
    assert np.abs(np.diff(r.u, axis=0)).max() > 2 * P.controller.torque_rate * P.sim.dt


def test_a_box_out_of_reach_is_a_clear_error_before_any_rollout():
    far = DualPandaParams(scene=SceneParams(box_x=1.6, table_half=(0.16, 0.16), shelf_x=1.8),
                          script=P.script.replace(place_x=2.0))
    with pytest.raises(InputError, match="out of the arm's reach"):
        initial_state(far)


@pytest.fixture(scope="module")
def small_model():
    from impact_lfd.dual_panda.learning import demonstrate, learn

    runs = demonstrate(P, seed=0, n=3)
    return runs, learn(runs, P)


@pytest.mark.slow
def test_rs_execution_of_a_small_learned_model_places_the_box(small_model):
    from impact_lfd.dual_panda.learning import FREE_NAMES, LIFT_NAMES, run_rs

    runs, learned = small_model
    assert all(r.success for r in runs)
    assert len({round(r.t_impact, 3) for r in runs}) > 1          # the noise moves the impact
    assert len({round(r.events["first_shelf_contact"], 3) for r in runs}) > 1    # and the shelf contact
    assert learned.free.names == FREE_NAMES and learned.lift.names == LIFT_NAMES
    assert learned.free.t_fw > learned.t_impact.max() and learned.lift.t_bw < learned.t_impact.min()
    assert learned.lift.t_fw > learned.t_shelf.max()                # extended past the latest shelf contact
    r = run_rs(P, learned)
    mt = r.metrics
    assert r.success, r.reason
    assert abs(mt["lift_mm"] - 1e3 * P.script.lift) < 15.0
    assert mt["tilt_deg"] < 0.5
    assert mt["min_normal_force_after_ramp_N"] >= P.controller.lambda_min * 0.99
    assert mt["peak_torque_rate_Nm_per_ms"] <= 1.0 + 1e-6


@pytest.mark.slow
def test_the_baselines_differ_from_rs_in_the_error_provider_and_the_phases_only(small_model):
    from impact_lfd.dual_panda.control import FF_GRASP, ImpactAwarePhases, NoImpactPhases
    from impact_lfd.dual_panda.learning import CONTROLLERS, LearnedReference, TimeIndexedReference, run_controller

    (ref_rs, ph_rs), (ref_ci, ph_ci), (ref_c, ph_c) = (CONTROLLERS[k] for k in ("rs", "classical_interim",
                                                                                  "classical"))
    assert (ref_rs, ref_ci, ref_c) == (LearnedReference, TimeIndexedReference, TimeIndexedReference)
    assert type(ph_rs(P)) is type(ph_ci(P)) is ImpactAwarePhases and type(ph_c(P)) is NoImpactPhases
    _, learned = small_model
    short = 0.5                                                      # past the grasp impact
    rs, ci, c = (run_controller(P, learned, k, duration=short) for k in ("rs", "classical_interim", "classical"))
    # before the impact both references are fed back through the same QP; they differ in value only
    free = rs.t < min(rs.t_impact, ci.t_impact) - 0.01
    assert (rs.action[free] == "plates").all() and (ci.action[free] == "plates").all()
    assert np.abs(rs.u[free] - ci.u[free]).max() > 0.0
    # the impact-aware phases feed forward after the first contact; the textbook tracker does not
    assert (rs.action == FF_GRASP).any() and (ci.action == FF_GRASP).any() and not (c.action == FF_GRASP).any()


@pytest.mark.slow
def test_the_reversed_scenarios_reverse_the_contact_order_and_rs_places_the_box(small_model):
    from impact_lfd.dual_panda.learning import run_scenario

    _, learned = small_model
    plates = run_scenario(P, learned, "plates_reversed")
    tl, tr = plates.metrics["plate_contact_times"]
    assert plates.metrics["first_plate"] == "r" and tr < tl                 # r clearly first
    corners = run_scenario(P, learned, "corners_reversed")
    tn, tf = corners.metrics["edge_contact_times"]
    assert corners.metrics["first_edge"] == "far" and tf < tn               # the far half clearly first
    for r in (plates, corners):
        assert r.success, r.reason
        assert r.metrics["peak_torque_rate_Nm_per_ms"] <= 1.0 + 1e-6


def test_unknown_dual_panda_scenario_and_controller_are_input_errors():
    from impact_lfd.dual_panda.learning import run_controller
    from impact_lfd.dual_panda.scenarios import scenario

    with pytest.raises(InputError, match="unknown dual_panda scenario 'quake'; valid: nominal, offset"):
        scenario("quake")
    with pytest.raises(InputError, match="unknown dual_panda controller 'pid'; valid: rs, classical_interim"):
        run_controller(P, None, "pid")


def test_cli_task_errors_are_one_line(capsys):
    from impact_lfd.cli import main

    assert main(["bench", "--task", "nope", "--out", "x.json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["impact-lfd: error: unknown task 'nope'; valid tasks: planar, dual_panda"]
    assert main(["validate", "--task", "dual_panda"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not run the dual_panda task yet" in err[0]


@pytest.mark.slow
def test_demos_learn_execute_task_dual_panda(tmp_path, capsys):
    from impact_lfd.cli import main
    from impact_lfd.dual_panda.commands import load_model

    demos, model, run = tmp_path / "d.npz", tmp_path / "m.npz", tmp_path / "r.npz"
    assert main(["demos", "--task", "dual_panda", "--n", "2", "--seed", "1", "--out", str(demos)]) == 0
    assert "2/2 succeeded" in capsys.readouterr().out
    assert main(["learn", "--task", "dual_panda", str(demos), "--out", str(model), "--set", "learn.Z_free=22"]) == 0
    learned, params = load_model(model)
    assert params == P.replace(learn=P.learn.replace(Z_free=22))           # --set reaches the model's parameters
    assert learned.free.Z == 22 and learned.classical is not None and len(learned.t_impact) == 2
    assert main(["execute", "--task", "dual_panda", str(model), "--scenario", "nominal", "--out", str(run)]) == 0
    out = capsys.readouterr().out
    assert "nominal / rs: ok" in out and run.with_suffix(".json").exists()
    # a scenario this task does not have: one line, exit 2
    assert main(["execute", "--task", "dual_panda", str(model), "--scenario", "lift_offset", "--out",
                 str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["impact-lfd: error: argument --scenario: invalid choice: 'lift_offset' (choose from 'nominal', "
                   "'offset', 'disturbed', 'impact_timing_early', 'impact_timing_late', 'reversed', "
                   "'plates_reversed', 'corners_reversed') (see 'impact-lfd execute --help')"]


def test_bench_task_dual_panda_reports_the_lifting_step(tmp_path, capsys):
    import json

    from impact_lfd.cli import main

    out = tmp_path / "b.json"
    assert main(["bench", "--task", "dual_panda", "--quick", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["task"] == "dual_panda" and res["solver"] == "daqp"
    assert math.isfinite(res["lift_step_ms_median"]) and res["lift_step_ms_median"] > 0    # timing is not tested
    assert set(res["lift_solve_us_median"]) == {"daqp", "piqp"}
    assert "lifting step" in capsys.readouterr().out


def test_a_place_via_point_out_of_reach_is_a_clear_error_before_any_rollout():
    from impact_lfd.errors import ParameterError

    high = P.replace(script=P.script.replace(clearance=0.6))
    with pytest.raises(InputError, match=r"box via point 2 .* out of the arms' reach"):
        initial_state(high)
    with pytest.raises(ParameterError, match="partly off the shelf"):
        P.replace(script=P.script.replace(place_x=0.6))


def test_solreffriction_reaches_the_pairs_and_a_clamped_time_constant_is_refused():
    """``ContactParams.solreffriction`` is every pair's; below two MuJoCo timesteps (where MuJoCo silently
    clamps it) it is a ParameterError that says so."""
    from impact_lfd.dual_panda.model import build_model
    from impact_lfd.errors import ParameterError

    p = DualPandaParams()
    q = p.replace(contact=p.contact.replace(solreffriction=(0.004, 1.0)))
    m = build_model(q)
    assert m.npair == 5 and np.allclose(m.pair_solreffriction, [[0.004, 1.0]] * 5)
    with pytest.raises(ParameterError, match="below twice MuJoCo's timestep"):
        p.replace(contact=p.contact.replace(solreffriction=(0.0004, 1.0)))


def test_the_moment_cost_keeps_the_plates_moments_off_the_cone_limits(scripted):
    """``controller.w_moment`` (default 1e-3) adds a task pulling the plates' moments to 0: without it the
    measured centre of pressure rides the wrench cone's limit (cop_margin x half-width); with it, it stays
    near the plate centre, and the box is lifted with the normal force above its minimum either way."""
    from impact_lfd.errors import ParameterError

    def cop(run):   # per held sample and plate, the larger |m_x|, |m_y| over f_N [m]
        W = run.wrench[run.mode == LIFT]
        return np.abs(W[:, :, 3:5]).max(axis=2) / W[:, :, 2]

    assert P.controller.w_moment > 0
    robot = PandaRobot(P, build_model(P))
    P0 = P_LIFT.replace(controller=P.controller.replace(w_moment=0.0))
    assert "plate_moments" in lifting_qp(P, robot).tasks and "plate_moments" not in lifting_qp(P0, robot).tasks
    without = run_scripted(P0)
    limit = P.controller.cop_margin * P.scene.plate_half
    assert np.median(cop(without)) > 0.9 * limit
    assert np.median(cop(scripted)) < 0.1 * limit
    for run in (scripted, without):
        mt = run.metrics
        assert mt["lift_mm"] == pytest.approx(1e3 * P.script.lift, abs=5.0)
        assert mt["min_normal_force_after_ramp_N"] >= P.controller.lambda_min * 0.99
    with pytest.raises(ParameterError):
        P.controller.replace(w_moment=-1.0)
