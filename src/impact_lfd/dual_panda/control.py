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

Modes: 0 free motion, 1 impact phase (from the first plate contact), 2 lifting
(both plates in contact with ``f_N >= lambda_min`` for ``grasp_settle``).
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

__all__ = ["FREE", "IMPACT", "LIFT", "MODE_NAMES", "free_motion_qp", "lifting_qp", "impact_feedforward",
           "PandaModeTracker", "PandaController"]

FREE, IMPACT, LIFT = 0, 1, 2
MODE_NAMES = ("free", "impact", "lift")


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
    return ModeQP("lifting", L, [box, force, posture], [*eqs, cone, *cons], c.w_reg)


def impact_feedforward(ctx, robot: PandaRobot, params: DualPandaParams) -> np.ndarray:
    """Impact-phase torques: ``h_arms + sum_z J_z^T [squeeze n_z + m_b g / 2 e_z; 0]`` (14,)."""
    sc, c = params.scene, params.controller
    arms = robot.arms
    u = np.array(ctx.bias[arms])
    for k in range(2):
        f = c.squeeze * ctx.R[k][:, 2]
        f[2] += 0.5 * sc.box_mass * sc.g
        u += ctx.J[k, :3, arms].T @ f
    return u


class PandaModeTracker:
    """Contact events -> mode (the detector protocol: ``update(t, contacts) -> mode``)."""

    def __init__(self, params: DualPandaParams):
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.mode = FREE
        self.t_impact = math.nan
        self.t_grasp = math.nan
        self._since = math.nan

    def update(self, t: float, contacts) -> int:
        c = self.params.controller
        on = contacts.touching(c.contact_force_min)
        if self.mode == FREE and on.any():
            self.mode, self.t_impact = IMPACT, t
        if self.mode == IMPACT:
            held = contacts.touching(c.lambda_min).all()
            if not held:
                self._since = math.nan
            elif math.isnan(self._since):
                self._since = t
            if held and t - self._since >= c.grasp_settle - 1e-9:
                self.mode, self.t_grasp = LIFT, t
        return self.mode


class PandaController:
    """Phase map of the ``dual_panda`` task: free-motion QP, impact feedforward, lifting QP.

    Args:
        params: the task's parameters.
        robot: the robot model (fills the context).
        reference: an object with ``plates(t) -> [(p, R, v6, a6)] * 2``, ``box(t, t_grasp) -> (p, R, v6, a6)``,
            ``force(t) -> lambda_ref`` and ``posture`` (14,) joint positions.
        solver: a QP solver name (default ``params.controller.qp_solver``, DAQP).
    """

    def __init__(self, params: DualPandaParams, robot: PandaRobot, reference, solver: str | None = None):
        self.params, self.robot, self.reference = params, robot, reference
        self.ctx = robot.new_context()
        self.solver = make_solver(solver or params.controller.qp_solver)
        self.qps = {FREE: free_motion_qp(params, robot), LIFT: lifting_qp(params, robot)}
        self.ws = {k: QPWorkspace(v) for k, v in self.qps.items()}
        for qp in self.qps.values():
            qp.task("posture").set_target(reference.posture)
        self.tracker = PandaModeTracker(params)
        self.lim = _limits(params)
        self.last_lambda = np.zeros(12)

    def reset(self, u0: np.ndarray) -> None:
        self.tracker.reset()
        self.ctx.u_prev[...] = u0
        self.ctx.set_grasp(math.nan)

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, contacts) -> np.ndarray:
        """The torques for the next control period."""
        mode = self.tracker.update(t, contacts)
        ctx, c = self.ctx, self.params.controller
        self.robot.update(ctx, t, q, qd, contacts)
        ref = self.reference
        if mode == FREE:
            qp, ws = self.qps[FREE], self.ws[FREE]
            for k, (p, R, v, a) in enumerate(ref.plates(t)):
                qp.tasks[f"plate_{'lr'[k]}"].set_target(p, R, v, a)
            x = self.solver.solve(build_qp(qp, ctx, ws), ctx, mode)
            u = x[ws.mode_qp.layout["u"]]
        elif mode == IMPACT:
            u = impact_feedforward(ctx, self.robot, self.params)
            if c.torque_rate_on:
                du = c.torque_rate * ctx.dt
                u = np.clip(u, ctx.u_prev - du, ctx.u_prev + du)
            u = np.clip(u, -self.lim, self.lim)
        else:
            qp, ws = self.qps[LIFT], self.ws[LIFT]
            ctx.set_grasp(self.tracker.t_grasp)
            p, R, v, a = ref.box(t, self.tracker.t_grasp)
            qp.tasks["box_pose"].set_target(p, R, v, a)
            qp.tasks["normal_force"].set_target(ref.force(t))
            x = self.solver.solve(build_qp(qp, ctx, ws), ctx, mode)
            L = ws.mode_qp.layout
            u = x[L["u"]]
            self.last_lambda = x[L["lam"]].copy()
        u = np.array(u)
        ctx.u_prev[...] = u
        return u
