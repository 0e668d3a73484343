"""The per-step control context and the robot models that fill it.

One :class:`ControlContext` is filled once per control step (as mink's
``Configuration``): every task and constraint of every mode QP reads the
state, the dynamics and the contact kinematics from it, and nothing is
computed twice.

The planar task's robot model, :class:`PlanarModel`, fills it in closed form:
the mass matrix of the thesis's coordinates is constant and diagonal (box CG
and angle, point-mass end effectors, eq. 4-2), there is no Coriolis term, and
the contact kinematics of the lifting mode (eqs. 4-19, 4-20) are a few scalar
products. A robot model of another task (for example an arm whose ``M(q)``
comes from ``mj_fullM`` and whose Jacobians come from ``mj_jacSite``) is
another class with the same ``update`` and the same context fields.
"""

from __future__ import annotations

import math

import numpy as np

from impact_lfd.kinematics import R_AB_step
from impact_lfd.params import Params
from impact_lfd.state import BOX, EE, NQ, NU, THETA

__all__ = ["ControlContext", "PlanarModel", "contact_jacobian", "contact_jacobian_into", "smooth_step"]


def smooth_step(t: float, t0: float, delta: float) -> float:
    """The smooth step f_N^step of eq. (4-23): 0 for t <= t0, 1 for t > t0 + delta.

    ``3 s^2 - 2 s^3`` with ``s = (t - t0) / delta`` in between. In the lifting
    QP, t0 is the grasp time t_1^0 and delta ``params.controller.delta_st``.
    """
    if delta <= 0:
        from impact_lfd.errors import InputError

        raise InputError(f"smooth_step: delta = {delta!r} must be > 0")
    s = (t - t0) / delta
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def contact_jacobian(q: np.ndarray, r: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J_c of eq. (4-20) in the box frame with the signs of (4-3), and its loop points.

    ``r`` (2, 2): the box-frame loop points ^B p_1, ^B p_2 (rows), or the tuple
    ``(r1x, r1y, r2x, r2y)`` of floats; default the box-fixed points that
    coincide with the end effectors at q.

    Returns:
        Jc: shape (4, 7), rows ``D_z R_AB^T (J_z1 - J_z2)`` for lambda_N1,
            lambda_T1, lambda_N2, lambda_T2, with D_1 = diag(1, 1),
            D_2 = diag(-1, 1) (see :mod:`impact_lfd.control.terms`).
        r: shape (2, 2), rows ``^B p_1``, ``^B p_2`` (the box-fixed points that
            coincide with the end effectors now) [m].
    """
    Jc, r_out = np.zeros((4, NQ)), np.zeros((2, 2))
    contact_jacobian_into(Jc, r_out, q.tolist(), r)
    return Jc, r_out


#: flat indices in the (4, 7) J_c of its 20 entries that are not always zero, in the order
#: :func:`contact_jacobian_into` writes them
_JC_NONZERO = np.array([row * NQ + col for row, cols in enumerate(((0, 1, 2, 3, 4), (0, 1, 2, 3, 4), (0, 1, 2, 5, 6),
                                                                   (0, 1, 2, 5, 6))) for col in cols])


def contact_jacobian_into(Jc: np.ndarray, r_out: np.ndarray, q, r=None) -> None:
    """:func:`contact_jacobian` written into ``Jc`` (4, 7) and ``r_out`` (2, 2); ``q`` a sequence of 7 floats.

    The entries of ``Jc`` that are always zero are not written (``Jc`` starts as zeros).
    """
    xb, yb, th, x1, y1, x2, y2 = q
    c, s = math.cos(th), math.sin(th)
    if r is None:
        d1x, d1y, d2x, d2y = x1 - xb, y1 - yb, x2 - xb, y2 - yb
        r1x, r1y = c * d1x + s * d1y, -s * d1x + c * d1y
        r2x, r2y = c * d2x + s * d2y, -s * d2x + c * d2y
    elif type(r) is tuple:                  # the loop's case: (r1x, r1y, r2x, r2y) as floats
        r1x, r1y, r2x, r2y = r
    else:
        (r1x, r1y), (r2x, r2y) = np.asarray(r, dtype=float).tolist()
    # columns x_b, y_b, theta_b, x_1, y_1, x_2, y_2: R^T (J_z1 - J_z2) = [R^T, S r_z, -R^T at EE z]
    # with S r = [-r_y, r_x]; the lambda_N2 row times -1 (D_2)
    Jc.put(_JC_NONZERO, (c, s, -r1y, -c, -s,
                            -s, c, r1x, s, -c,
                            -c, -s, r2y, c, s,
                            -s, c, r2x, s, -c))
    r_out.flat[:] = (r1x, r1y, r2x, r2y)


class ControlContext:
    """Everything the mode QPs read at one control step, filled once by a robot model.

    Attributes:
        t: time [s].
        q, qd: generalized positions and velocities, shape (nq,) (the context's own
            arrays, overwritten every step).
        M: mass matrix, shape (nq, nq).
        bias: generalized bias force h of ``M qdd + h = S u + J_c^T lambda``
            (gravity and Coriolis), shape (nq,).
        Jc: contact Jacobian of the grasp (4-20), shape (4, nq); this and the next three
            are current after :meth:`grasp_terms`.
        r: box-frame loop points ^B p_z of the kinematic loops (4-19), shape (2, 2)
            (``departures.loop_point``: fixed at the grasp, or the current point).
        qd_loop: qd with the end-effector entries replaced by the world
            velocities of the loop points (the damping compensation of the
            lifting QP), shape (nq,).
        loop_rhs: the velocity-product term of the loops ``-D_z R^T (Jdot_z1 -
            Jdot_z2) qd = D_z theta_dot^2 r_z``, shape (4,) (no Baumgarte term).
        t_grasp: start of the normal-force ramp (4-23) [s]; NaN before the grasp.
        f_step: the ramp's value f_N^step(t) (4-23).
        contacts: the contact readout of this step (:class:`~impact_lfd.state.Contacts`).
    """

    __slots__ = ("t", "q", "qd", "M", "bias", "Jc", "r", "qd_loop", "loop_rhs", "t_grasp", "f_step",
                 "contacts", "_r_grasp", "_r_grasp_floats", "_delta_st", "_robot", "_grasp_stale")

    def __init__(self, nq: int, delta_st: float, robot=None):
        self.t = 0.0
        self.q = np.zeros(nq)
        self.qd = np.zeros(nq)
        self.M = np.zeros((nq, nq))
        self.bias = np.zeros(nq)
        self.Jc = np.zeros((4, nq))
        self.r = np.zeros((2, 2))
        self.qd_loop = np.zeros(nq)
        self.loop_rhs = np.zeros(4)
        self.t_grasp = math.nan
        self.f_step = 0.0
        self.contacts = None
        self.r_grasp = None
        self._delta_st = float(delta_st)
        self._robot = robot
        self._grasp_stale = True

    @property
    def r_grasp(self) -> np.ndarray | None:
        """The loop points fixed at the first grasp step (``loop_point = "grasp"``), shape (2, 2); None before."""
        return self._r_grasp

    @r_grasp.setter
    def r_grasp(self, r) -> None:
        self._r_grasp = None if r is None else np.array(r, dtype=float).reshape(2, 2)
        #: the same as the tuple (r1x, r1y, r2x, r2y) of floats that :func:`contact_jacobian_into` takes
        self._r_grasp_floats = None if r is None else tuple(self._r_grasp.ravel().tolist())

    def grasp_terms(self) -> ControlContext:
        """Make ``Jc``, ``r``, ``qd_loop`` and ``loop_rhs`` current (computed at most once per step,
        and only in steps that build a grasp QP); returns the context."""
        if self._grasp_stale:
            self._robot.update_grasp(self)
            self._grasp_stale = False
        return self

    def set_grasp(self, t_grasp: float) -> None:
        """Set t_grasp and the force ramp f_N^step(t) of (4-23)."""
        self.t_grasp = t_grasp
        self.f_step = 0.0 if math.isnan(t_grasp) else smooth_step(self.t, t_grasp, self._delta_st)


class PlanarModel:
    """The planar task of chapter 4: box (x_b, y_b, theta_b) and two point-mass end effectors.

    ``M = diag(m_b, m_b, I_b, m_1, m_1, m_2, m_2)``, ``h = -g`` with
    ``g = (0, -m_b g, 0, 0, -m_1 g, 0, -m_2 g)`` (4-2); both are constant.
    """

    name = "planar"
    nq = NQ
    nu = NU
    constant_mass = True

    def __init__(self, params: Params):
        m = params.model
        self.params = params
        self.loop_at_grasp = params.departures.loop_point == "grasp"
        self.M = np.diag([m.m_b, m.m_b, m.I_b, m.m_1, m.m_1, m.m_2, m.m_2])
        g = np.zeros(NQ)
        g[BOX.start + 1] = -m.m_b * m.g
        g[EE.start + 1] = -m.m_1 * m.g
        g[EE.start + 3] = -m.m_2 * m.g
        #: the generalized gravity force on the right of (4-2)
        self.gravity = g
        self.M.setflags(write=False)
        self.gravity.setflags(write=False)
        self._W = np.zeros((2, 2, 1))

    def new_context(self) -> ControlContext:
        ctx = ControlContext(NQ, self.params.controller.delta_st, self)
        ctx.M[...] = self.M
        np.negative(self.gravity, out=ctx.bias)
        return ctx

    def update(self, ctx: ControlContext, t: float, q: np.ndarray, qd: np.ndarray, contacts=None) -> None:
        """Fill ``ctx`` at (t, q, qd); M and the bias are constant and already set."""
        ctx.t = t
        # copies in the context's own arrays (the caller's may be views of a log)
        ctx.q[...] = q
        ctx.qd[...] = qd
        ctx.contacts = contacts
        ctx._grasp_stale = True

    def update_grasp(self, ctx: ControlContext) -> None:
        """The grasp's contact kinematics at ctx.q, ctx.qd: J_c and r (4-20), the loop terms (4-19)."""
        q = ctx.q
        ql_ = q.tolist()
        qd = ctx.qd.tolist()
        if self.loop_at_grasp:
            # (4-19): "the location of the end effectors and their initial location on the box"
            if ctx.r_grasp is None:
                ctx.r_grasp = contact_jacobian(q)[1]
            contact_jacobian_into(ctx.Jc, ctx.r, ql_, ctx._r_grasp_floats)
        else:
            contact_jacobian_into(ctx.Jc, ctx.r, ql_)
        (r1x, r1y), (r2x, r2y) = ctx.r.tolist()
        w2 = qd[THETA] ** 2                    # pow, not w * w: they differ in the last bit at times
        lr = ctx.loop_rhs
        lr[0], lr[1], lr[2], lr[3] = w2 * r1x, w2 * r1y, -w2 * r2x, w2 * r2y
        # world velocities of the box-fixed loop points, v_b + theta_dot R_AB [-r_y, r_x]: both products at
        # once with the batched matmul, which rounds as kinematics.box_point_velocity's does, bit for bit;
        # the scaling and the sum on floats round as numpy's element-wise operations do
        W = self._W
        W[0, 0, 0], W[0, 1, 0], W[1, 0, 0], W[1, 1, 0] = -r1y, r1x, -r2y, r2x
        (a1x, a1y), (a2x, a2y) = np.matmul(R_AB_step(ql_[THETA]), W)[:, :, 0].tolist()
        vbx, vby, w = qd[0], qd[1], qd[THETA]
        ql = ctx.qd_loop
        ql[BOX] = qd[BOX]
        ql[EE] = (vbx + w * a1x, vby + w * a1y, vbx + w * a2x, vby + w * a2y)
