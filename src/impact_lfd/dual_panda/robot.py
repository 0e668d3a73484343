"""The dual-Panda robot model: fills a :class:`~impact_lfd.control.context.ControlContext` from MuJoCo.

:class:`PandaRobot` plays the part :class:`~impact_lfd.control.context.PlanarModel`
plays for the planar task, with the same ``new_context`` / ``update`` /
``update_grasp`` methods:

* ``M`` from ``mj_fullM(m, d, M)`` (MuJoCo 4: no ``d.qM``; armature included);
* the bias ``h = qfrc_bias - qfrc_passive`` (Coriolis, gravity and the joint
  damping), so that ``M qdd + h = S tau + J_c^T lambda``;
* per plate, the 6-D site Jacobian ``J`` (``mj_jacSite``, rows [v; omega], world
  frame) and the bias acceleration ``Jdot qd`` (``mj_jacDot``);
* the box centre's Jacobian and ``Jdot qd`` (its site);
* in grasp steps, the contact Jacobian ``J_c`` (12 x nv) of the two plate wrenches:
  ``J_c,z = blockdiag(R_z^T, R_z^T) (J_box(p_z) - J_plate,z)`` with R_z the plate
  frame and ``J_box(p_z)`` the Jacobian of the box-fixed point at the plate's
  contact-face centre. ``lambda_z`` is then the wrench [f; m] of plate z ON THE
  BOX, in the plate frame at p_z (f_z > 0 pushes into the box), and
  ``J_c^T lambda`` the generalized force on box and arms. ``loop_rhs`` is
  ``-blockdiag(R^T) (Jdot_box - Jdot_plate) qd``.

Generalized coordinates are MuJoCo's: q (nq = 21: the box's free joint first,
then 7 joints per arm), qd (nv = 20). The context's ``q`` has nq entries and
every other vector nv.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from impact_lfd.control.context import ControlContext
from impact_lfd.dual_panda.model import arm_joint_names, plate_site
from impact_lfd.dual_panda.params import ARMS, DualPandaParams
from impact_lfd.errors import InputError

__all__ = ["PandaContext", "PandaRobot", "rot_log", "rot_exp", "solve_ik"]


def rot_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector of R (log map), shape (3,)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def rot_exp(w: np.ndarray) -> np.ndarray:
    """The rotation matrix of the rotation vector w (exp map), shape (3, 3)."""
    w = np.asarray(w, dtype=float)
    a = float(np.linalg.norm(w))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    if a > 0:
        mujoco.mju_axisAngle2Quat(q, w / a, a)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


class PandaContext(ControlContext):
    """A :class:`ControlContext` with the arms' task-space terms.

    Extra attributes (all overwritten every step):
        pos (2, 3), R (2, 3, 3): plate contact-site positions and frames (rows: arms l, r).
        J (2, 6, nv): plate site Jacobians [v; omega]; Jdqd (2, 6): their ``Jdot qd``.
        vel (2, 6): plate twists ``J qd``.
        box_pos (3,), box_R (3, 3), box_J (6, nv), box_Jdqd (6,), box_vel (6,): the same for the box centre.
        u_prev (nu,): the torque applied in the previous control period (torque-rate constraint).
    """

    __slots__ = ("pos", "R", "J", "Jdqd", "vel", "box_pos", "box_R", "box_J", "box_Jdqd", "box_vel", "u_prev",
                 "dt")

    def __init__(self, nq: int, nv: int, nu: int, delta_st: float, robot, dt: float):
        super().__init__(nv, delta_st, robot)
        self.q = np.zeros(nq)
        self.Jc = np.zeros((12, nv))
        self.r = np.zeros((2, 3))
        self.loop_rhs = np.zeros(12)
        self.pos = np.zeros((2, 3))
        self.R = np.zeros((2, 3, 3))
        self.J = np.zeros((2, 6, nv))
        self.Jdqd = np.zeros((2, 6))
        self.vel = np.zeros((2, 6))
        self.box_pos = np.zeros(3)
        self.box_R = np.zeros((3, 3))
        self.box_J = np.zeros((6, nv))
        self.box_Jdqd = np.zeros(6)
        self.box_vel = np.zeros(6)
        self.u_prev = np.zeros(nu)
        self.dt = float(dt)


class PandaRobot:
    """Robot model of the dual-Panda scene on an MjModel (its own MjData, set from each state).

    Args:
        params: the task's parameters.
        model: the compiled scene (:func:`impact_lfd.dual_panda.model.build_model`).
    """

    name = "dual_panda"
    constant_mass = False

    def __init__(self, params: DualPandaParams, model: mujoco.MjModel):
        self.params = params
        self.model = m = model
        self.data = mujoco.MjData(m)
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self.arm_qadr = [np.array([m.jnt_qposadr[m.joint(n).id] for n in arm_joint_names(a)]) for a in ARMS]
        self.arm_vadr = [np.array([m.jnt_dofadr[m.joint(n).id] for n in arm_joint_names(a)]) for a in ARMS]
        dofs = np.concatenate(self.arm_vadr)
        if not np.array_equal(dofs, np.arange(dofs[0], dofs[0] + 14)):
            raise InputError("the arms' dofs must be contiguous in the model")
        #: the arms' 14 dofs (actuated, in motor order) and the box's 6
        self.arms = slice(int(dofs[0]), int(dofs[0]) + 14)
        bj = m.joint("box")
        self.box_qadr, self.box_vadr = int(bj.qposadr[0]), int(bj.dofadr[0])
        self.box_dofs = slice(self.box_vadr, self.box_vadr + 6)
        self.sites = [m.site(plate_site(a)).id for a in ARMS]
        self.box_site = m.site("box").id
        self.box_body = m.body("box").id
        # planar-model compatible attributes read by the shared constraint classes
        self.M = np.zeros((self.nv, self.nv))
        self.gravity = np.zeros(self.nv)
        self._jp = np.zeros((3, self.nv))
        self._jr = np.zeros((3, self.nv))

    # -- ControlContext ---------------------------------------------------
    def new_context(self) -> PandaContext:
        return PandaContext(self.nq, self.nv, self.nu, self.params.controller.delta_st, self, self.params.sim.dt)

    def update(self, ctx: PandaContext, t: float, q: np.ndarray, qd: np.ndarray, contacts=None) -> None:
        """Fill ``ctx`` at (t, q, qd): M, bias, plate and box kinematics."""
        m, d = self.model, self.data
        ctx.t = t
        ctx.q[...] = q
        ctx.qd[...] = qd
        ctx.contacts = contacts
        ctx._grasp_stale = True
        d.qpos[:] = q
        d.qvel[:] = qd
        # positions, inertia and velocity-dependent terms (no acceleration stage)
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        _full_m(m, d, ctx.M)
        np.subtract(d.qfrc_bias, d.qfrc_passive, out=ctx.bias)
        jp, jr = self._jp, self._jr
        for k, sid in enumerate(self.sites):
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            ctx.J[k, :3], ctx.J[k, 3:] = jp, jr
            mujoco.mj_jacDot(m, d, jp, jr, d.site_xpos[sid], m.site_bodyid[sid])
            ctx.Jdqd[k, :3], ctx.Jdqd[k, 3:] = jp @ qd, jr @ qd
            ctx.pos[k] = d.site_xpos[sid]
            ctx.R[k] = d.site_xmat[sid].reshape(3, 3)
            ctx.vel[k] = ctx.J[k] @ qd
        mujoco.mj_jacSite(m, d, jp, jr, self.box_site)
        ctx.box_J[:3], ctx.box_J[3:] = jp, jr
        mujoco.mj_jacDot(m, d, jp, jr, d.site_xpos[self.box_site], self.box_body)
        ctx.box_Jdqd[:3], ctx.box_Jdqd[3:] = jp @ qd, jr @ qd
        ctx.box_pos[...] = d.site_xpos[self.box_site]
        ctx.box_R[...] = d.site_xmat[self.box_site].reshape(3, 3)
        ctx.box_vel[...] = ctx.box_J @ qd

    def update_grasp(self, ctx: PandaContext) -> None:
        """J_c and the loops' velocity-product term at the state of the last :meth:`update`."""
        m, d = self.model, self.data
        jp, jr = self._jp, self._jr
        qd = ctx.qd
        for k in range(2):
            p = ctx.pos[k]
            RT = ctx.R[k].T
            rows = slice(6 * k, 6 * k + 6)
            mujoco.mj_jac(m, d, jp, jr, p, self.box_body)
            Jc = ctx.Jc[rows]
            Jc[:3] = RT @ (jp - ctx.J[k, :3])
            Jc[3:] = RT @ (jr - ctx.J[k, 3:])
            mujoco.mj_jacDot(m, d, jp, jr, p, self.box_body)
            ctx.loop_rhs[6 * k:6 * k + 3] = -(RT @ (jp @ qd - ctx.Jdqd[k, :3]))
            ctx.loop_rhs[6 * k + 3:6 * k + 6] = -(RT @ (jr @ qd - ctx.Jdqd[k, 3:]))
            ctx.r[k] = ctx.box_R.T @ (p - ctx.box_pos)
        ctx.qd_loop[...] = 0.0


def _full_m(m, d, out) -> None:
    """``mj_fullM(m, d, M)``: MuJoCo 4's signature (the inertia from d, no ``d.qM``)."""
    mujoco.mj_fullM(m, d, out)


def solve_ik(model: mujoco.MjModel, q0: np.ndarray, targets, iters: int = 300, tol: float = 1e-7) -> np.ndarray:
    """Joint positions that put each plate site at its target pose (damped least squares, per arm).

    Args:
        q0: initial full qpos (nq,) (the box part is kept).
        targets: per arm (``ARMS`` order), ``(pos (3,), R (3, 3))``.
    Raises:
        InputError: a target is out of the arm's reach (residual above 1 mm / 0.01 rad, or a joint limit).
    """
    d = mujoco.MjData(model)
    q = np.array(q0, dtype=float)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for k, arm in enumerate(ARMS):
        jids = [model.joint(n).id for n in arm_joint_names(arm)]
        qa = model.jnt_qposadr[jids]
        va = model.jnt_dofadr[jids]
        lo, hi = model.jnt_range[jids, 0], model.jnt_range[jids, 1]
        sid = model.site(plate_site(arm)).id
        pt, Rt = targets[k]
        err = np.inf
        for _ in range(iters):
            d.qpos[:] = q
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            e = np.concatenate([pt - d.site_xpos[sid], rot_log(Rt @ d.site_xmat[sid].reshape(3, 3).T)])
            err = float(np.abs(e).max())
            if err < tol:
                break
            mujoco.mj_jacSite(model, d, jp, jr, sid)
            J = np.vstack([jp, jr])[:, va]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
            q[qa] = np.clip(q[qa] + dq, lo + 1e-3, hi - 1e-3)
        if not err < 1e-3 or not math.isfinite(err):
            raise InputError(f"plate pose of arm {arm!r} at {np.round(pt, 3).tolist()} is out of the arm's reach "
                             f"(IK residual {err:.3g})")
    return q
