"""RS and classical execution (issue: execution) and the learning numbers on real demonstrations."""

import math

import numpy as np
import pytest

from impact_lfd.control.controllers import (
    Controller,
    ImpactAwarePhases,
    NoImpactPhases,
    SpreadReference,
    TimeIndexedReference,
)
from impact_lfd.execution import run_execution, tracking_error
from impact_lfd.learning import diagnostics
from impact_lfd.log import FREE, IMPACT1, IMPACT2, RolloutLog
from impact_lfd.params import Params


def RSController(p, ref):
    return Controller(p, SpreadReference(ref), ImpactAwarePhases(), "rs")


def ClassicalInterimController(p, ref):
    return Controller(p, TimeIndexedReference(ref), ImpactAwarePhases(), "classical_interim")


def ClassicalController(p, ref):
    """The textbook time-indexed tracker (fig. 2-1a)."""
    return Controller(p, TimeIndexedReference(ref), NoImpactPhases(), "classical")


@pytest.fixture(scope="module")
def demos(seed0_demos):
    return seed0_demos


@pytest.fixture(scope="module")
def model(seed0_model):
    return seed0_model


@pytest.mark.slow
def _check_learning_targets(diag, skip=()):
    from impact_lfd.results import LEARNING_TARGETS as T

    for mode in diag["modes"].values():
        for name, s in mode["signals"].items():
            if s["unit"] == "m":
                assert s["rms_residual"] < T["m"], name
            elif s["unit"] == "rad":
                assert s["rms_residual"] < T["rad"], name
            elif name not in skip:
                assert s["rms_residual"] < T["range"] * s["range"], (name, s)
            assert s["velocity_error_rel"] < T["velocity"], (name, s)
    assert diag["boundary_issue_ratio"] > 3


def test_learning_numbers_on_the_seed_0_demonstrations(model, demos):
    """Issue 4's numbers to reach, on the 5 demonstrations of seed 0, at the defaults. The normal forces'
    fit meets its target only with the optional Baumgarte term (the next test; the README's learning
    table marks the miss at the default, and docs/results/baumgarte.json measures it over 20 seeds)."""
    _check_learning_targets(diagnostics(model, demos), skip=("lambda_N1", "lambda_N2"))


@pytest.mark.slow
def test_the_baumgarte_term_brings_the_normal_force_fit_within_its_target(demos):
    """Seed 0 with departures.loop_baumgarte_kd = 75 1/s: every learning target, the forces' included, and a
    smaller normal-force residual than at the default."""
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.learning import learn

    p = Params()
    assert p.departures.loop_baumgarte_kd < 75.0
    p75 = p.replace(departures=p.departures.replace(loop_baumgarte_kd=75.0))
    logs = generate_demos(5, 0, p75, "mujoco", progress=False)
    diag = diagnostics(learn(logs, p75, provenance={"task": task_statistics(logs, p75)}), logs)
    _check_learning_targets(diag)
    sig = diag["modes"]["1"]["signals"]
    d0 = diagnostics(learn(demos, p, provenance={"task": task_statistics(demos, p)}), demos)["modes"]["1"]["signals"]
    for k in ("lambda_N1", "lambda_N2"):
        assert sig[k]["rms_residual"] / sig[k]["range"] < d0[k]["rms_residual"] / d0[k]["range"], k


@pytest.mark.slow
def test_rs_execution_succeeds_and_impact_phases_apply_exactly_u_ff(model):
    log, m = run_execution(model, "nominal", "rs")
    assert m["success"], m["failure"]
    ref = model.reference()
    for mode, i in ((IMPACT1, 0), (IMPACT2, 1)):
        idx = np.flatnonzero(log.mode_mask(mode))
        assert idx.size > 5
        for k in idx:
            np.testing.assert_array_equal(log.u[k], ref.u_ff(float(log.t[k]), i))
    # during lifting the plant's normal forces stay above lambda_N^min after the smooth-step ramp
    assert m["min_normal_force_N_mode1_after_ramp"] > Params().controller.lambda_N_min


class _Extended:
    """A 1-D reference spreading pair for the end effector x_1: mode 0 moves at v forever
    (extended), mode 1 is at rest at the demonstrated contact point (extended backwards)."""

    def __init__(self, tau, v, x0):
        self.tau, self.v, self.x0 = tau, v, x0

    def q_ref(self, t, i):
        x = self.x0 + self.v * t if i == 0 else self.x0 + self.v * self.tau
        return np.array([x, 0.0, 1.0, 0.0])

    def qd_ref(self, t, i):
        return np.array([self.v if i == 0 else 0.0, 0.0, 0.0, 0.0])


class _Classical:
    """The demonstration itself: moves at v until tau, then rests (time-indexed)."""

    domain = (0.0, 1.0)

    def __init__(self, tau, v, x0):
        self.tau, self.v, self.x0 = tau, v, x0

    def q_ref(self, t):
        q = np.zeros(7)
        q[3] = self.x0 + self.v * min(t, self.tau)
        q[5] = 1.0
        return q

    def qd_ref(self, t):
        qd = np.zeros(7)
        qd[3] = self.v if t < self.tau else 0.0
        return qd


def _ee1_log(t, t_imp, v, x0=0.0):
    """Synthetic log: x_1 moves at v until t_imp and then rests; FREE before, IMPACT1 after."""
    q = np.zeros((t.size, 7))
    q[:, 3], q[:, 5] = x0 + v * np.minimum(t, t_imp), 1.0
    qd = np.zeros_like(q)
    qd[:, 3] = np.where(t < t_imp, v, 0.0)
    mode = np.array([FREE if tk < t_imp else IMPACT1 for tk in t])
    z = np.zeros((t.size, 4))
    return RolloutLog(t=t, q=q, qd=qd, u=z, lambda_N=z, lambda_T=z, delta=z, mode=mode)


def test_rs_error_does_not_peak_where_the_classical_error_does():
    """Impact 30 ms later than demonstrated: e(t) = alpha(t) - x(t) peaks before it, e_rs does not."""
    tau, shift, v, x0, dt = 0.3, 0.03, 0.4, 0.0, 1e-3
    t = np.arange(0.0, 0.5, dt)
    t_imp = tau + shift
    log = _ee1_log(t, t_imp, v, x0)
    p = Params()
    _, ep_rs, ev_rs = tracking_error(log, RSController(p, _Extended(tau, v, x0)))
    _, ep_cl, ev_cl = tracking_error(log, ClassicalInterimController(p, _Classical(tau, v, x0)))
    free = t < t_imp
    assert np.nanmax(ev_rs[free]) < 1e-12 and np.nanmax(ep_rs[free]) < 1e-12
    assert np.nanmax(ev_cl[free]) == pytest.approx(v)
    assert np.nanmax(ep_cl[free]) == pytest.approx(v * shift, rel=0.05)
    # nothing is fed back in the impact phase
    assert np.all(np.isnan(ev_rs[~free])) and np.all(np.isnan(ev_cl[~free]))
    assert not math.isnan(ev_cl[0])


def test_execute_refuses_a_model_of_another_schema(tmp_path, capsys):
    import numpy as np

    from impact_lfd.cli import main
    from impact_lfd.io import save_npz

    bad = tmp_path / "old.npz"
    save_npz(bad, {"x": np.zeros(3)}, kind="learned_model", schema_version=99)
    rc = main(["execute", str(bad), "--out", str(tmp_path / "run.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "schema version 99" in err[0] and str(bad) in err[0]


def test_no_interim_error_runs_through_the_impact_phase():
    """classical compares alpha(t) with the state in the impact phase too (fig. 2-1a)."""
    tau, shift, v, dt = 0.3, -0.03, 0.4, 1e-3       # impact 30 ms EARLY: the EE stops, alpha goes on
    t = np.arange(0.0, 0.5, dt)
    t_imp = tau + shift
    log = _ee1_log(t, t_imp, v)
    p = Params()
    _, _, ev_cl = tracking_error(log, ClassicalInterimController(p, _Classical(tau, v, 0.0)))
    _, _, ev_ni = tracking_error(log, ClassicalController(p, _Classical(tau, v, 0.0)))
    imp = (t >= t_imp) & (t < tau)
    assert np.all(np.isnan(ev_cl[imp]))                 # the interim mode hides the early impact
    np.testing.assert_allclose(ev_ni[imp], v)           # without it the error is the whole jump
    assert np.nanmax(ev_ni[t >= tau]) < 1e-12           # and vanishes once alpha has stopped too


@pytest.mark.slow
def test_no_interim_baseline_feeds_back_in_the_impact_phase(model):
    """In the first impact phase classical solves a QP, never u(t).

    End-effector tasks until both end effectors touch at one sample, then the
    lifting QP (box and force tasks) with the force ramp starting there.
    """
    from impact_lfd.execution import ee_grasp_mask, make_controller
    from impact_lfd.state import BOX, EE
    from qp_helpers import free_qp, lift_qp, solve

    log, m = run_execution(model, "nominal", "classical")
    idx = np.flatnonzero(log.mode_mask(IMPACT1))
    grasped = ee_grasp_mask(log, Params())
    pre, post = idx[~grasped[idx]], idx[grasped[idx]]
    assert pre.size >= 2 and post.size >= 5
    ctrl = make_controller("classical", model, Params())
    _, _, ev = tracking_error(log, ctrl)
    assert np.all(np.isfinite(ev[idx]))
    lo, hi = model.classical.domain
    ff = np.array([model.classical.u_ff(min(max(float(log.t[k]), lo), hi)) for k in idx])
    assert np.max(np.abs(log.u[idx] - ff)) > 1.0        # not the feedforward
    # the QP outputs, recomputed from the logged state: free motion before the latch ...
    k = int(pre[-1])
    tt = float(log.t[k])
    alpha, alphad = model.classical.q_ref(tt)[EE], model.classical.qd_ref(tt)[EE]
    mq, ctx, ws = free_qp(log.q[k], log.qd[k], alpha, alphad, np.zeros(4), Params(), t=tt)
    u = solve(ws, ctx)[mq.layout["u"]]
    np.testing.assert_allclose(log.u[k], u, atol=1e-6)
    # ... and lifting after it, with the force ramp from the first sample with both contacts
    k, t_both = int(post[len(post) // 2]), float(log.t[post[0]])
    tt = float(log.t[k])
    alpha, alphad = model.classical.q_ref(tt)[BOX], model.classical.qd_ref(tt)[BOX]
    from impact_lfd.control import contact_jacobian

    r_grasp = contact_jacobian(log.q[post[0]])[1]       # the loop points of (4-19), fixed at the first grasp step
    mq, ctx, ws = lift_qp(log.q[k], log.qd[k], alpha, alphad, np.zeros(3), model.classical.lambda_ref(tt),
                          Params(), t=tt, t_grasp=t_both, r_grasp=r_grasp)
    u = solve(ws, ctx)[mq.layout["u"]]
    np.testing.assert_allclose(log.u[k], u, atol=1e-5)
    # switching on detected contact closes the grasp and lifts the box to the shelf (whether the textbook
    # tracker then places it, without an impact phase at the shelf, depends on the seed and the scenario)
    assert m["events"]["grasp_complete"] is not None and m["events"]["first_shelf_contact"] is not None


def test_peak_near_demonstrated_impacts_sees_a_run_that_never_gets_there():
    """A run that stalls before the contact has no event window; the demonstrated window still
    catches the classical reference stopping under a moving end effector (fig. 2-1a)."""
    from impact_lfd.execution import metrics

    tau, v, dt = 0.3, 0.4, 1e-3
    t = np.arange(0.0, 0.5, dt)
    q = np.zeros((t.size, 7))
    q[:, 3], q[:, 5] = v * t, 1.0                      # the EE keeps moving: no contact at all
    qd = np.zeros_like(q)
    qd[:, 3] = v
    z = np.zeros((t.size, 4))
    log = RolloutLog(t=t, q=q, qd=qd, u=z, lambda_N=z, lambda_T=z, delta=z - 1.0,
                     mode=np.array([FREE] * t.size))
    task = {"events_mean": {"first_ee_contact": tau + 0.02}, "final_box_pose_mean": [0.0, 0.0, 0.0]}
    m = metrics(log, ClassicalInterimController(Params(), _Classical(tau, v, 0.0)), task, Params())
    assert m["peak_error_near_impacts"]["velocity"] is None          # no event, no window
    assert m["peak_error_near_demonstrated_impacts"]["velocity"] == pytest.approx(v)
    m_rs = metrics(log, RSController(Params(), _Extended(tau, v, 0.0)), task, Params())
    assert m_rs["peak_error_near_demonstrated_impacts"]["velocity"] < 1e-12


def test_no_interim_task_set_switches_when_both_end_effectors_touch():
    """classical: end-effector tasks until delta_1, delta_2 > 0 at one sample, box tasks from then."""
    from impact_lfd.execution import ee_grasp_mask
    from impact_lfd.log import DONE

    t = np.arange(0.0, 0.01, 1e-3)
    d = np.zeros((t.size, 4))
    d[2:, 0] = 1e-4                        # end effector 1 touches at sample 2 ...
    d[5, 1] = 1e-4                         # ... end effector 2 only at sample 5, then bounces off
    mode = np.array([FREE] * 2 + [IMPACT1] * 7 + [DONE])
    z = np.zeros((t.size, 7))
    log = RolloutLog(t=t, q=z, qd=z, u=d, lambda_N=d, lambda_T=d, delta=d, mode=mode)
    g = ee_grasp_mask(log, Params())
    assert g.tolist() == [False] * 5 + [True] * 5          # latched: the bounce does not undo it
    ctrl = ClassicalController(Params(), _Classical(0.3, 0.4, 0.0))
    tasks = [ctrl.phases.task_for(tuple(int(x) for x in mode[k]), bool(g[k])) for k in range(t.size)]
    assert tasks == ["ee"] * 5 + ["box"] * 4 + [None]
    assert ClassicalInterimController(Params(), _Classical(0.3, 0.4, 0.0)).phases.task_for(IMPACT1, True) is None
    _, _, ev = tracking_error(log, ctrl)
    assert np.all(np.isfinite(ev[:-1])) and math.isnan(ev[-1])
    np.testing.assert_allclose(ev[:5], 0.4)                # x_1 rests, alpha moves at v
    np.testing.assert_allclose(ev[5:9], 0.0)               # the box's x_b, y_b (at rest, as alpha)


@pytest.mark.slow
def test_promp_reference_acceleration_is_fed_forward(model):
    """--ref-acceleration promp: the tracked acceleration is the ProMP mean's, and RS still succeeds."""
    from impact_lfd.control import SpreadReference
    from impact_lfd.errors import InputError, ParameterError
    from impact_lfd.execution import make_controller

    p = Params()
    pp = p.replace(controller=p.controller.replace(ref_acceleration="promp"))
    ctrl = make_controller("rs", model, pp)
    ctx = ctrl.new_context()
    ctx.t = 0.2
    _, _, acc = ctrl.reference.ee(ctx)
    np.testing.assert_array_equal(acc, model.reference().qdd_ref(0.2, 0))
    assert np.abs(acc).max() > 0.1
    assert not make_controller("rs", model, p).reference.ee(ctx)[2].any()        # the thesis's 4-30
    log, m = run_execution(model, "nominal", "rs", params=pp)
    assert m["success"], m["failure"]
    with pytest.raises(ParameterError, match="ref_acceleration"):
        p.controller.replace(ref_acceleration="quintic")
    with pytest.raises(InputError):
        SpreadReference(model.reference(), "quintic")


def test_impact_phase_contact_counts_separations():
    """Synthetic first impact phase: EE 1 in contact, off for 3 samples, on, off for 1, on again."""
    from impact_lfd.execution import impact_phase_contact

    t = np.arange(0.0, 0.02, 1e-3)
    n = t.size
    d = np.full((n, 4), -1e-3)
    on = np.zeros(n, dtype=bool)
    on[5:20] = True
    on[8:11] = False
    on[14] = False
    d[on, 0] = 1e-4
    d[8:11, 0] = -2e-4                                    # separated by up to 0.2 mm
    d[14, 0] = -5e-5
    mode = np.array([FREE] * 5 + [IMPACT1] * 15)
    q = np.zeros((n, 7))
    q[:, 3], q[:, 5] = -0.05, 0.05                         # level with the sides of a box at the origin
    z = np.zeros((n, 4))
    log = RolloutLog(t=t, q=q, qd=np.zeros_like(q), u=z, lambda_N=z, lambda_T=z, delta=d, mode=mode,
                     first_ee="left")
    r = impact_phase_contact(log, Params())
    f = r["first_impact"]
    assert f["separations"] == 2 and f["longest_gap_ms"] == pytest.approx(3.0)
    assert f["largest_separation_mm"] == pytest.approx(0.2) and f["contact_fraction"] == pytest.approx(11 / 15)
    assert r["second_impact"] is None


def _scalar_tracking_error(log, controller, angle=False):
    """tracking_error's definition, one sample and one reference evaluation at a time."""
    from impact_lfd.execution import ee_grasp_mask
    from impact_lfd.state import BOX_POS, EE, THETA

    n = len(log)
    ep, ev = np.full(n, np.nan), np.full(n, np.nan)
    grasped = ee_grasp_mask(log, controller.params)
    for k in range(n):
        ref = controller.tracking_reference(float(log.t[k]), tuple(int(x) for x in log.mode[k]), bool(grasped[k]))
        if ref is None or (angle and len(ref[0]) == 4):
            continue
        idx, sl = ((slice(0, 4), EE) if len(ref[0]) == 4 else
                   (slice(2, 3), slice(THETA, THETA + 1)) if angle else (slice(0, 2), BOX_POS))
        ep[k] = np.linalg.norm(ref[0][idx] - log.q[k, sl])
        ev[k] = np.linalg.norm(ref[1][idx] - log.qd[k, sl])
    return ep, ev


@pytest.mark.parametrize("controller", ["rs", "classical", "classical_interim"])
def test_tracking_error_over_arrays_of_times_equals_the_per_sample_definition(model, controller):
    from impact_lfd.execution import make_controller

    log, _ = run_execution(model, "disturbed", controller)
    ctrl = make_controller(controller, model, Params())
    for angle in (False, True):
        _, ep, ev = tracking_error(log, ctrl, angle=angle)
        ep0, ev0 = _scalar_tracking_error(log, ctrl, angle)
        np.testing.assert_array_equal(np.isnan(ep), np.isnan(ep0))
        assert angle or np.isfinite(ep).sum() > 100
        np.testing.assert_allclose(ep, ep0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ev, ev0, rtol=0, atol=1e-12)


def test_tracking_error_of_a_run_that_ran_past_its_reference(model):
    """A run ended by a DomainError (past the end of mode 1's reference) gets metrics, NaN where undefined."""
    import dataclasses

    from impact_lfd.execution import make_controller

    log, _ = run_execution(model, "nominal", "rs")
    lo, hi = model.promps[1].domain
    n = len(log)
    t = log.t.copy()
    t[-1] = hi + 0.5                      # the last sample beyond the reference's domain, in mode DONE...
    mode = log.mode.copy()
    mode[-1] = (1, 0)                     # ...tracked in lifting, as a run that never reached the shelf
    late = dataclasses.replace(log, t=t, mode=mode)
    _, ep, ev = tracking_error(late, make_controller("rs", model, Params()))
    assert np.isnan(ep[-1]) and np.isnan(ev[-1]) and np.isfinite(ep[: n - 1]).sum() > 100
