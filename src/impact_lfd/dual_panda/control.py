"""Mode QPs, the impact-phase feedforward, the mode tracker and the controller of the ``dual_panda`` task.

Built from the control core's classes (:mod:`impact_lfd.control.terms`,
:mod:`impact_lfd.control.modeqp`, :mod:`impact_lfd.control.solvers`):

* :func:`free_motion_qp` -- x = [qdd_arms (14), tau (14)] (28 variables): two
  6-D plate-pose :class:`SiteTask` s (kp, kd), a light :class:`PostureTask`,
  s.t. the arms' equations of motion (:class:`FreeMotionDynamics` on the arm
  dofs), the torque bounds (:class:`VariableBounds`) and, when on, the torque
  rate (:class:`TorqueRate`).
* :func:`lifting_qp` -- x = [qdd (20), tau (14), lambda (12)] (46 variables):
  the 6-D box-pose task, the normal-force task (:class:`ForceTask`), the
  posture term, s.t. the arms-and-box equations of motion
  (:class:`LiftDynamics`, 20 rows), a 6-D kinematic loop per plate with
  velocity correction (:class:`KinematicLoops`, 12 rows), the wrench cone
  (:class:`WrenchCone`, 22 rows), the torque bounds and rate.
* :func:`impact_feedforward` -- the impact phase: gravity (and Coriolis and
  damping) compensation plus, per plate, a squeeze along the plate normal and
  half the box weight, mapped with ``J^T``. No QP; with the torque-rate limit
  on, the change per period is clipped to ``rate dt``.

Modes (the planar task's five, :mod:`impact_lfd.modes`):

=====  ===========  ==========================================================  ======================
mode   name         enters when                                                 event
=====  ===========  ==========================================================  ======================
0      free         start                                                       --
1      impact       a plate touches the box (``f_N > contact_force_min``)       ``first_plate_contact``
2      lift         both plates with ``f_N >= lambda_min`` for ``grasp_settle``  ``grasp_complete``
                    (and ``f_N <= grasp_force_max``: the impact transient is
                    over)
3      shelf        the shelf's normal force on the box > ``contact_force_min``  ``first_shelf_contact``
4      placed       both bottom edges loaded (each > ``contact_force_min``) and  ``placed``
                    the shelf force >= ``place_force_frac`` m_b g, for
                    ``place_settle``
=====  ===========  ==========================================================  ======================

The "placed" rule is the planar task's (4-28: both corners in contact for
Delta_im) with a load condition: the near and far bottom halves of the box
(box-frame x < 0 and x > 0, the transport direction) must each carry shelf
force, and the shelf must carry at least ``place_force_frac`` of the box's
weight, over an unbroken window of ``place_settle``. The first slice's
prototype rule (shelf contacts and a small vertical speed) never fired: the
held box's vertical speed rings at the soft contacts' frequency.

Phases: free motion QP; impact feedforward (squeeze plus half the box weight);
lifting QP; shelf-impact feedforward (squeeze, no box weight: the shelf takes
it, as the planar IMPACT2 applies u_ff(t, 1) without feedback); placed: the
free-motion QP backs the plates off along their normals (``release_gap`` over
``t_release``, a quintic from the poses at ``placed``).
"""

from __future__ import annotations

import math

import numpy as np

from impact_lfd.control.modeqp import ModeQP, QPWorkspace, build_qp
from impact_lfd.control.solvers import make_solver
from impact_lfd.control.terms import (
    ForceTask,
    FreeMotionDynamics,
    KinematicLoops,
    Layout,
    LiftDynamics,
    PostureTask,
    SiteTask,
    TorqueRate,
    VariableBounds,
    WrenchCone,
)
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.robot import PandaRobot

__all__ = ["FREE", "IMPACT", "LIFT", "SHELF", "PLACED", "MODE_NAMES", "EVENTS", "free_motion_qp", "lifting_qp",
           "impact_feedforward", "PandaModeTracker", "PandaController", "ReleaseReference", "ImpactAwarePhases",
           "NoImpactPhases", "PLATES", "FF_GRASP", "BOX", "FF_SHELF", "RELEASE"]

FREE, IMPACT, LIFT, SHELF, PLACED = 0, 1, 2, 3, 4
MODE_NAMES = ("free", "impact", "lift", "shelf", "placed")
#: the events, in order: the entering sample of modes 1..4
EVENTS = ("first_plate_contact", "grasp_complete", "first_shelf_contact", "placed")


def _layouts(robot: PandaRobot):
    arms = robot.arms
    free = Layout(("qdd", 14), ("u", 14), aliases={"qdd_ee": slice(0, 14)})
    lift = Layout(("qdd", robot.nv), ("u", 14), ("lam", 12), aliases={"qdd_arms": arms})
    return free, lift


def _plate_source(k: int):
    def source(ctx):
        return ctx.pos[k], ctx.R[k], ctx.J[k], ctx.Jdqd[k], ctx.vel[k]
    return source


def _box_source(ctx):
    return ctx.box_pos, ctx.box_R, ctx.box_J, ctx.box_Jdqd, ctx.box_vel


def _limits(params: DualPandaParams) -> np.ndarray:
    return np.tile(np.asarray(params.scene.torque_limit, dtype=float), 2)


def _common(params, robot, L, variable_qdd):
    c = params.controller
    lim = _limits(params)
    qpos = np.concatenate(robot.arm_qadr)
    dofs = np.concatenate(robot.arm_vadr)
    posture = PostureTask("posture", L, variable_qdd, qpos, dofs, c.w_posture, c.kp_posture, c.kd_posture)
    cons = [VariableBounds("torque_bounds", L, "u", -lim, lim)]
    if c.torque_rate_on:
        cons.append(TorqueRate(L, "u", c.torque_rate))
    return posture, cons


def free_motion_qp(params: DualPandaParams, robot: PandaRobot) -> ModeQP:
    """Both plates in free motion: x = [qdd_arms (14), tau (14)]."""
    c = params.controller
    L = _layouts(robot)[0]
    plates = [SiteTask(f"plate_{a}", L, "qdd", robot.arms, _plate_source(k), c.w_pose, c.kp, c.kd)
              for k, a in enumerate(("l", "r"))]
    posture, cons = _common(params, robot, L, "qdd")
    eom = FreeMotionDynamics(L, robot, 0.0, robot.arms)
    return ModeQP("free_motion", L, [*plates, posture], [eom, *cons], c.w_reg)


def lifting_qp(params: DualPandaParams, robot: PandaRobot) -> ModeQP:
    """Both plates hold the box: x = [qdd (20), tau (14), lambda (12)], lambda = plate wrenches on the box."""
    c, sc = params.controller, params.scene
    L = _layouts(robot)[1]
    lam0 = L["lam"].start
    box = SiteTask("box_pose", L, "qdd", slice(0, robot.nv), _box_source, c.w_pose, c.kp, c.kd)
    force = ForceTask("normal_force", L, [lam0 + 2, lam0 + 8], c.w_force)
    posture, cons = _common(params, robot, L, "qdd_arms")
    eqs = [LiftDynamics(L, robot, 0.0, robot.arms), KinematicLoops(L, c.loop_kd, rows=12)]
    cone = WrenchCone(L, "lam", 2, c.mu_assumed, sc.plate_half, c.cop_margin, c.torsion, c.lambda_min)
    tasks = [box, force, posture]
    if c.w_moment > 0:
        # the plates' moments (lambda entries 3..5 of each 6-D wrench) towards 0 (PandaControllerParams.w_moment):
        # internal to the grasp, they do no work on the box
        moments = ForceTask("plate_moments", L, [lam0 + 6 * k + j for k in range(2) for j in (3, 4, 5)], c.w_moment)
        moments.set_target(0.0)
        tasks.append(moments)
    return ModeQP("lifting", L, tasks, [*eqs, cone, *cons], c.w_reg)


def impact_feedforward(ctx, robot: PandaRobot, params: DualPandaParams, shelf: bool = False) -> np.ndarray:
    """Impact-phase torques (14,): ``h_arms + sum_z J_z^T [squeeze n_z + w e_z; 0]``.

    Grasp impact: ``squeeze``, w = m_b g / 2 (the plates start carrying the box). Shelf impact
    (``shelf=True``): ``squeeze_place``, w = 0 (the shelf takes the box's weight).
    """
    sc, c = params.scene, params.controller
    arms = robot.arms
    u = np.array(ctx.bias[arms])
    squeeze = c.squeeze_place if shelf else c.squeeze
    for k in range(2):
        f = squeeze * ctx.R[k][:, 2]
        if not shelf:
            f[2] += 0.5 * sc.box_mass * sc.g
        u += ctx.J[k, :3, arms].T @ f
    return u


class ReleaseReference:
    """The placed mode's plate references: from the poses at ``placed``, back off along the normals.

    ``p_z(t) = p_z0 - s(t) release_gap n_z`` with a rest-to-rest quintic s over ``t_release``; the
    rotations are held.
    """

    def __init__(self, params: DualPandaParams, t0: float, pos: np.ndarray, R: np.ndarray):
        from impact_lfd.references import QuinticSpline

        c = params.controller
        self.R = [np.array(R[k]) for k in range(2)]
        self._s = QuinticSpline([t0, t0 + c.t_release], np.array([0.0, c.release_gap]), np.zeros(2), np.zeros(2))
        self._p0 = [np.array(pos[k]) for k in range(2)]
        self._n = [np.array(R[k][:, 2]) for k in range(2)]
        self._z = np.zeros(3)

    def plates(self, t: float):
        s, sd, sdd = (float(x[0]) for x in self._s(t))
        if t > self._s.t[-1]:
            s, sd, sdd = float(self._s.p[-1, 0]), 0.0, 0.0
        return [(self._p0[k] - s * self._n[k], self.R[k], np.concatenate([-sd * self._n[k], self._z]),
                 np.concatenate([-sdd * self._n[k], self._z])) for k in range(2)]


class PandaModeTracker:
    """Contact events -> mode (the detector protocol: ``update(t, contacts) -> mode``)."""

    def __init__(self, params: DualPandaParams):
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.mode = FREE
        self.t_impact = math.nan
        self.t_grasp = math.nan
        self.t_shelf = math.nan
        self.t_placed = math.nan
        self._since = math.nan

    @property
    def events(self) -> dict[str, float]:
        return dict(zip(EVENTS, (self.t_impact, self.t_grasp, self.t_shelf, self.t_placed), strict=True))

    def _window(self, t: float, ok: bool, settle: float) -> bool:
        """True once ``ok`` has held over an unbroken window of ``settle`` ending at t."""
        if not ok:
            self._since = math.nan
            return False
        if math.isnan(self._since):
            self._since = t
        return t - self._since >= settle - 1e-9

    def update(self, t: float, contacts) -> int:
        c, sc = self.params.controller, self.params.scene
        if self.mode == FREE and contacts.touching(c.contact_force_min).any():
            self.mode, self.t_impact = IMPACT, t
        if self.mode == IMPACT and self._window(t, bool(contacts.touching(c.lambda_min).all()
                                                        and (contacts.lambda_N <= c.grasp_force_max).all()),
                                                c.grasp_settle):
            self.mode, self.t_grasp, self._since = LIFT, t, math.nan
        if self.mode == LIFT and contacts.support[1] > c.contact_force_min:
            self.mode, self.t_shelf = SHELF, t
        if self.mode == SHELF:
            loaded = bool((contacts.shelf_edges > c.contact_force_min).all()
                          and contacts.support[1] >= c.place_force_frac * sc.box_mass * sc.g)
            if self._window(t, loaded, c.place_settle):
                self.mode, self.t_placed = PLACED, t
        return self.mode


#: actions of a phase map
PLATES, FF_GRASP, BOX, FF_SHELF, RELEASE = "plates", "ff_grasp", "box", "ff_shelf", "release"


class ImpactAwarePhases:
    """The thesis's phase map: a QP per mode, feedforward only in the impact phases (section 3-3)."""

    name = "impact phases"
    ACTIONS = {FREE: PLATES, IMPACT: FF_GRASP, LIFT: BOX, SHELF: FF_SHELF, PLACED: RELEASE}

    def reset(self) -> None:
        pass

    def action(self, mode: int, t: float, contacts, tracker) -> str:
        return self.ACTIONS[mode]

    def t_grasp(self, tracker) -> float:
        return tracker.t_grasp


class NoImpactPhases:
    """The textbook time-indexed tracker of fig. 2-1a: feedback at every instant, no impact phase.

    Plate-pose tasks until both plates touch the box at the same sample (latched; ``f_N >
    contact_force_min``), the box and force tasks from that sample (where the force ramp starts) through
    the shelf impact until ``placed``; then the release (as every controller). The planar
    :class:`impact_lfd.control.controllers.NoImpactPhases` on this task.
    """

    name = "no impact phase"

    def __init__(self, params: DualPandaParams):
        self.f_min = params.controller.contact_force_min
        self.t_latch = math.nan

    def reset(self) -> None:
        self.t_latch = math.nan

    def action(self, mode: int, t: float, contacts, tracker) -> str:
        if mode == PLACED:
            return RELEASE
        if math.isnan(self.t_latch) and contacts is not None and bool(contacts.touching(self.f_min).all()):
            self.t_latch = float(t)
        return PLATES if math.isnan(self.t_latch) else BOX

    def t_grasp(self, tracker) -> float:
        return self.t_latch


class PandaController:
    """A reference provider (the error) and a phase map over the ``dual_panda`` mode QPs.

    As the planar :class:`impact_lfd.control.controllers.Controller`: the reference provider is the error
    definition, the phase map says what runs in each detected mode (:class:`ImpactAwarePhases`, the
    default, or :class:`NoImpactPhases`).

    Args:
        params: the task's parameters.
        robot: the robot model (fills the context).
        reference: an object with ``plates(t) -> [(p, R, v6, a6)] * 2``, ``box(t, t_grasp) -> (p, R, v6, a6)``,
            ``force(t) -> lambda_ref`` and ``posture`` (14,) joint positions.
        solver: a QP solver name (default ``params.controller.qp_solver``, DAQP).
        phases: the phase map (default :class:`ImpactAwarePhases`).

    After each :meth:`step`, ``last_action`` is what ran and ``last_error`` the fed-back task's
    (position [m], velocity [m/s]) error: the larger over the plates in plate steps, the box's in box
    steps, NaN in feedforward steps.
    """

    def __init__(self, params: DualPandaParams, robot: PandaRobot, reference, solver: str | None = None,
                 phases=None):
        self.params, self.robot, self.reference = params, robot, reference
        self.phases = phases if phases is not None else ImpactAwarePhases()
        self.ctx = robot.new_context()
        self.solver = make_solver(solver or params.controller.qp_solver)
        self.qps = {FREE: free_motion_qp(params, robot), LIFT: lifting_qp(params, robot)}
        self.ws = {k: QPWorkspace(v) for k, v in self.qps.items()}
        for qp in self.qps.values():
            qp.task("posture").set_target(reference.posture)
        self.tracker = PandaModeTracker(params)
        self.lim = _limits(params)
        self.last_lambda = np.zeros(12)
        self.release: ReleaseReference | None = None
        self.last_action = PLATES
        self.last_error = (math.nan, math.nan)

    def reset(self, u0: np.ndarray) -> None:
        self.tracker.reset()
        self.phases.reset()
        self.ctx.u_prev[...] = u0
        self.ctx.set_grasp(math.nan)
        self.release = None

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, contacts) -> np.ndarray:
        """The torques for the next control period."""
        mode = self.tracker.update(t, contacts)
        action = self.phases.action(mode, t, contacts, self.tracker)
        ctx, c = self.ctx, self.params.controller
        self.robot.update(ctx, t, q, qd, contacts)
        ref = self.reference
        err = (math.nan, math.nan)
        if action in (PLATES, RELEASE):
            if action == RELEASE and self.release is None:
                self.release = ReleaseReference(self.params, t, ctx.pos, ctx.R)
            qp, ws = self.qps[FREE], self.ws[FREE]
            targets = (ref if action == PLATES else self.release).plates(t)
            for k, (p, R, v, a) in enumerate(targets):
                qp.tasks[f"plate_{'lr'[k]}"].set_target(p, R, v, a)
            x = self.solver.solve(build_qp(qp, ctx, ws), ctx, mode)
            u = x[ws.mode_qp.layout["u"]]
            err = (max(float(np.linalg.norm(ctx.pos[k] - targets[k][0])) for k in range(2)),
                   max(float(np.linalg.norm(ctx.vel[k, :3] - targets[k][2][:3])) for k in range(2)))
        elif action in (FF_GRASP, FF_SHELF):
            u = impact_feedforward(ctx, self.robot, self.params, shelf=action == FF_SHELF)
            if c.torque_rate_on:
                du = c.torque_rate * ctx.dt
                u = np.clip(u, ctx.u_prev - du, ctx.u_prev + du)
            u = np.clip(u, -self.lim, self.lim)
        else:
            qp, ws = self.qps[LIFT], self.ws[LIFT]
            t_grasp = self.phases.t_grasp(self.tracker)
            ctx.set_grasp(t_grasp)
            p, R, v, a = ref.box(t, t_grasp)
            qp.tasks["box_pose"].set_target(p, R, v, a)
            qp.tasks["normal_force"].set_target(ref.force(t))
            x = self.solver.solve(build_qp(qp, ctx, ws), ctx, mode)
            L = ws.mode_qp.layout
            u = x[L["u"]]
            self.last_lambda = x[L["lam"]].copy()
            err = (float(np.linalg.norm(ctx.box_pos - p)), float(np.linalg.norm(ctx.box_vel[:3] - v[:3])))
        self.last_action, self.last_error = action, err
        u = np.array(u)
        ctx.u_prev[...] = u
        return u
