"""Tasks and constraints of the mode QPs (section 4-3), one uniform interface.

Every task has ``objective(ctx) -> Objective(H, c)`` and a target set with
``set_target(...)`` (as mink's ``set_target``); every constraint has
``equality(ctx) -> Equality(A, b)`` or ``inequality(ctx) -> Inequality(G, h)``.
``ctx`` is the step's :class:`~impact_lfd.control.context.ControlContext`.

A term acts on the decision vector described by a :class:`Layout` (named
blocks, e.g. ``[qdd (7), u (4), lambda (4)]`` in lifting). Inside the loop,
:func:`impact_lfd.control.modeqp.build_qp` lets each term write into its rows
of preallocated buffers: ``write_constant(out)`` once when the workspace is
made, ``write(ctx, out)`` every step. ``objective`` / ``equality`` /
``inequality`` are the same writers on fresh arrays.

A task ``w ||gdd_des - J x||^2`` contributes ``H = 2 w J^T J`` and
``c = -2 w J^T gdd_des`` (``1/2 x^T P x + q^T x`` is the thesis's cost 4-12 /
4-17 up to a constant).

Sign conventions of the lifting QP (eqs. 4-2, 4-3, 4-20):

* ``^B lambda_1 = D_1 [lambda_N1, lambda_T1]``, ``^B lambda_2 = D_2 [lambda_N2,
  lambda_T2]`` with ``D_1 = diag(1, 1)``, ``D_2 = diag(-1, 1)``: the forces of
  the end effectors ON THE BOX in the box frame.
* ``J_c`` (4, 7) has the rows ``D_z R_AB^T (J_z1 - J_z2)``; ``J_c^T lambda`` is
  the generalized contact force on box and end effectors, and ``J_c qd =
  -[ddelta_1, v_t1, ddelta_2, v_t2]``.
* The kinematic-loop rows are ``[J_c, 0, 0] x = D_z theta_dot^2 r_z - Kd J_c,z
  qd``: each loop (4-19), with the Baumgarte term of
  ``departures.loop_baumgarte_kd``, premultiplied by the invertible ``D_z R^T``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from impact_lfd.errors import InputError

__all__ = [
    "Layout", "Objective", "Equality", "Inequality", "AccelerationTask", "ForceTask",
    "FreeMotionDynamics", "LiftDynamics", "KinematicLoops", "FrictionCone", "NormalForceBound",
    "VariableBounds", "desired_acceleration", "SiteTask", "PostureTask", "WrenchCone", "TorqueRate",
]


class Objective(NamedTuple):
    """Quadratic cost term ``1/2 x^T H x + c^T x`` of one task."""

    H: np.ndarray
    c: np.ndarray


class Equality(NamedTuple):
    """Linear equality constraints ``A x = b``."""

    A: np.ndarray
    b: np.ndarray


class Inequality(NamedTuple):
    """Linear inequality constraints ``G x <= h``."""

    G: np.ndarray
    h: np.ndarray


class Layout:
    """Named blocks of a decision vector, e.g. ``Layout(("qdd", 7), ("u", 4), ("lam", 4))``.

    ``aliases`` name sub-slices (``{"qdd_box": slice(0, 3)}``).
    """

    def __init__(self, *blocks: tuple[str, int], aliases: Mapping[str, slice] | None = None):
        sl: dict[str, slice] = {}
        i = 0
        for name, k in blocks:
            sl[name] = slice(i, i + int(k))
            i += int(k)
        sl.update(aliases or {})
        self.n = i
        self.slices: Mapping[str, slice] = sl

    def __getitem__(self, name: str) -> slice:
        try:
            return self.slices[name]
        except KeyError:
            raise InputError(f"the decision vector has no block {name!r}; blocks: {', '.join(self.slices)}") \
                from None

    def __contains__(self, name: str) -> bool:
        return name in self.slices

    def __repr__(self) -> str:
        return f"Layout(n={self.n}, {dict(self.slices)})"


def desired_acceleration(pos, vel, ref_pos, ref_vel, ref_acc, kp: float, kd: float) -> np.ndarray:
    """Desired task acceleration of eq. (3-18): ``gdd_ref + kp (g_ref - g) + kd (gd_ref - gd)``.

    With the reference-spreading error (3-19) the references are those of the
    current mode at the current time; ``ref_acc`` is the quintic's
    acceleration for demonstrations and 0 for learned execution (4-30).
    """
    return ref_acc + kp * (ref_pos - pos) + kd * (ref_vel - vel)


def _selection(layout: Layout, index: Sequence[int] | slice) -> np.ndarray:
    idx = np.arange(layout.n)[index]
    J = np.zeros((idx.size, layout.n))
    J[np.arange(idx.size), idx] = 1.0
    return J


def _floats(a) -> list[float]:
    """A vector as a list of floats (an array's ``tolist()``)."""
    return a.tolist() if type(a) is np.ndarray and a.dtype == np.float64 else np.asarray(a, dtype=float).tolist()


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------
# tasks


class AccelerationTask:
    """``w ||gdd_des - gdd||^2`` on k coordinates whose accelerations are decision variables (4-12, 4-17).

    Args:
        layout: the decision vector.
        variable: block of x holding the task accelerations (e.g. ``"qdd_box"``).
        coords: positions of the task coordinates in q (a slice).
        weight: w_m; kp, kd: gains of (3-18).
    """

    def __init__(self, name: str, layout: Layout, variable: str, coords: slice, weight: float, kp: float,
                 kd: float):
        self.name = name
        self.index = layout[variable]
        self.coords = coords
        self.weight, self.kp, self.kd = float(weight), float(kp), float(kd)
        self.n = layout.n
        self.dim = len(range(*self.index.indices(self.n)))
        J = _selection(layout, self.index)
        self.H = _frozen(2.0 * self.weight * (J.T @ J))
        z = np.zeros(self.dim)
        self.ref_pos, self.ref_vel, self.ref_acc = z, z, z

    def set_target(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
        """The reference g_ref, gd_ref, gdd_ref of (3-18), shape (k,) each."""
        self.ref_pos, self.ref_vel, self.ref_acc = pos, vel, acc

    def error(self, ctx) -> tuple[np.ndarray, np.ndarray]:
        """The fed-back error (g_ref - g, gd_ref - gd) at ctx (3-19)."""
        return self.ref_pos - ctx.q[self.coords], self.ref_vel - ctx.qd[self.coords]

    def write(self, ctx, c: np.ndarray) -> None:
        """Write ``c[index] = -2 w gdd_des``; the other entries of c are left alone.

        :func:`desired_acceleration` per coordinate on floats: each operation rounds as numpy's
        element-wise one does (the same bytes), without the small arrays' overhead.
        """
        kp, kd, k = self.kp, self.kd, -2.0 * self.weight
        c[self.index] = [(ra + kp * (rp - p) + kd * (rv - v)) * k for p, v, rp, rv, ra in zip(
            ctx.q[self.coords].tolist(), ctx.qd[self.coords].tolist(), _floats(self.ref_pos),
            _floats(self.ref_vel), _floats(self.ref_acc), strict=True)]

    def objective(self, ctx) -> Objective:
        c = np.zeros(self.n)
        self.write(ctx, c)
        return Objective(self.H, c)


class ForceTask:
    """Normal-force tasks ``w_force (lambda_ref_N,z - lambda_N,z)^2`` of (4-17).

    Args:
        index: positions of lambda_N,1, lambda_N,2 in x.
    """

    def __init__(self, name: str, layout: Layout, index: Sequence[int], weight: float):
        self.name = name
        self.index = tuple(int(i) for i in index)
        self.n = layout.n
        self.weight = float(weight)
        J = _selection(layout, list(self.index))
        self.H = _frozen(2.0 * self.weight * (J.T @ J))
        self._ref = [0.0] * len(self.index)

    def set_target(self, lam_ref: Any) -> None:
        """The normal-force reference [N]: a scalar or one value per contact."""
        if type(lam_ref) is np.ndarray and lam_ref.shape == (len(self.index),):   # the loop's case
            self._ref = lam_ref.astype(float, copy=False).tolist()
            return
        if np.ndim(lam_ref) == 0:
            self._ref = [float(lam_ref)] * len(self.index)
            return
        vals = np.asarray(lam_ref, dtype=float).tolist()
        if np.ndim(vals) != 1 or len(vals) != len(self.index):
            raise InputError(f"{self.name}: lambda_ref = {lam_ref!r}; give a scalar or {len(self.index)} values [N]")
        self._ref = vals

    def write(self, ctx, c: np.ndarray) -> None:
        k = -2.0 * self.weight
        for i, v in zip(self.index, self._ref, strict=True):
            c[i] = k * v

    def objective(self, ctx) -> Objective:
        c = np.zeros(self.n)
        self.write(ctx, c)
        return Objective(self.H, c)


# --------------------------------------------------------------------------
# constraints


class _Term:
    """Common part of the constraints: ``rows``, ``constant`` and the fresh-array wrappers."""

    rows: int = 0
    #: True when ``write`` changes nothing (the block is written once by ``write_constant``)
    constant: bool = False
    kind: str = "equality"
    name: str = "constraint"

    def __init__(self, layout: Layout):
        self.n = layout.n

    def write_constant(self, out) -> None:
        pass

    def write(self, ctx, out) -> None:
        pass

    def _fresh(self, ctx):
        M, v = np.zeros((self.rows, self.n)), np.zeros(self.rows)
        out = (Equality if self.kind == "equality" else Inequality)(M, v)
        self.write_constant(out)
        self.write(ctx, out)
        return out

    def equality(self, ctx) -> Equality:
        if self.kind != "equality":
            raise InputError(f"{self.name} is an inequality constraint")
        return self._fresh(ctx)

    def inequality(self, ctx) -> Inequality:
        if self.kind != "inequality":
            raise InputError(f"{self.name} is an equality constraint")
        return self._fresh(ctx)


class FreeMotionDynamics(_Term):
    """Equations of motion of the free end effectors (4-13), with the slides' damping.

    ``M_ee qdd_ee - u = -h_ee - b qd_ee`` (h = -g, the bias of the context;
    b = ``departures.ee_joint_damping``).
    """

    name = "eom"

    def __init__(self, layout: Layout, robot, damping: float, coords: slice):
        super().__init__(layout)
        self.rows = len(range(*coords.indices(robot.nq)))
        self.coords = coords
        self.damping = float(damping)
        self._constant_mass = bool(robot.constant_mass)
        self._qdd, self._u = layout["qdd_ee"], layout["u"]
        self._M = robot.M[coords, coords]

    def write_constant(self, out: Equality) -> None:
        out.A[:, self._qdd] = self._M
        out.A[:, self._u] = -np.eye(self.rows)

    def write(self, ctx, out: Equality) -> None:
        b = out.b
        if not self._constant_mass:
            out.A[:, self._qdd] = ctx.M[self.coords, self.coords]
        if self.damping:
            np.multiply(ctx.qd[self.coords], -self.damping, out=b)
            np.subtract(b, ctx.bias[self.coords], out=b)
        else:
            np.negative(ctx.bias[self.coords], out=b)


class LiftDynamics(_Term):
    """Equations of motion of box and end effectors without the floor forces (4-18).

    ``M qdd - S u - J_c^T lambda = -h - [0, b qd_loop,ee]``, S = [0; I_4]. The
    end-effector damping (a departure) is compensated with the velocities of
    the box-fixed loop points (``ctx.qd_loop``): the motion shared with the
    box is compensated, the relative motion (grip ringing) stays damped.
    """

    name = "eom"

    def __init__(self, layout: Layout, robot, damping: float, actuated: slice):
        super().__init__(layout)
        # the velocity dimension (a robot model with a free joint has nv < nq)
        self.rows = getattr(robot, "nv", robot.nq)
        self.damping = float(damping)
        self.actuated = actuated
        self._qdd, self._u, self._lam = layout["qdd"], layout["u"], layout["lam"]
        self._robot = robot

    def write_constant(self, out: Equality) -> None:
        out.A[:, self._qdd] = self._robot.M
        out.A[self.actuated, self._u] = -np.eye(self._robot.nu)
        np.negative(-self._robot.gravity, out=out.b)

    def write(self, ctx, out: Equality) -> None:
        A, b = out
        if not self._robot.constant_mass:
            A[:, self._qdd] = ctx.M
            np.negative(ctx.bias, out=b)
        ctx.grasp_terms()
        np.negative(ctx.Jc.T, out=A[:, self._lam])
        b_act = b[self.actuated]
        np.multiply(ctx.qd_loop[self.actuated], -self.damping, out=b_act)
        np.subtract(b_act, ctx.bias[self.actuated], out=b_act)


class KinematicLoops(_Term):
    """Kinematic loops (4-19) between each end effector and its box-fixed contact point.

    Rows ``[J_c, 0, 0] x = ctx.loop_rhs - Kd J_c qd`` (module docstring); ``kd``
    is ``departures.loop_baumgarte_kd``. ``rows``: 4 in the planar task (2-D
    loops), 12 for two 6-D loops (:mod:`impact_lfd.dual_panda`).
    """

    name = "loops"
    rows = 4

    def __init__(self, layout: Layout, kd: float, rows: int = 4):
        super().__init__(layout)
        self.kd = float(kd)
        self.rows = int(rows)
        self._qdd = layout["qdd"]

    def write(self, ctx, out: Equality) -> None:
        ctx.grasp_terms()
        out.A[:, self._qdd] = ctx.Jc
        if self.kd:
            # J_c qd stays BLAS's product (np.dot: matmul's result, without its dispatch); the scaling and
            # the difference on floats round as numpy's element-wise operations do
            kd, jq = self.kd, np.dot(ctx.Jc, ctx.qd).tolist()
            out.b[...] = [r - kd * v for r, v in zip(ctx.loop_rhs.tolist(), jq, strict=True)]
        else:
            out.b[...] = ctx.loop_rhs


class FrictionCone(_Term):
    """``|lambda_T,z| <= mu lambda_N,z`` as the four rows of (4-21)."""

    name = "friction"
    rows = 4
    kind = "inequality"
    constant = True

    def __init__(self, layout: Layout, mu: float, normal: Sequence[int], tangential: Sequence[int]):
        super().__init__(layout)
        self.mu = float(mu)
        self._pairs = list(zip(normal, tangential, strict=True))

    def write_constant(self, out: Inequality) -> None:
        G = out.G
        for k, (iN, iT) in enumerate(self._pairs):
            G[2 * k, iT], G[2 * k, iN] = 1.0, -self.mu
            G[2 * k + 1, iT], G[2 * k + 1, iN] = -1.0, -self.mu
        out.h[...] = 0.0


class NormalForceBound(_Term):
    """``lambda_N,z >= lambda_N_min f_step`` (4-22), as ``-lambda_N,z <= -lambda_N_min f``."""

    name = "normal"
    rows = 2
    kind = "inequality"

    def __init__(self, layout: Layout, lambda_min: float, normal: Sequence[int]):
        super().__init__(layout)
        self.lambda_min = float(lambda_min)
        self._normal = tuple(normal)

    def write_constant(self, out: Inequality) -> None:
        for k, i in enumerate(self._normal):
            out.G[k, i] = -1.0

    def write(self, ctx, out: Inequality) -> None:
        v = -self.lambda_min * ctx.f_step
        h = out.h
        h[0] = h[1] = v


class VariableBounds(_Term):
    """Technological limits ``lower <= x[variable] <= upper`` (2-24..2-26) as G rows.

    Not used by the thesis's QPs; add them to a mode QP's constraints. None or
    +-inf drops a side.
    """

    kind = "inequality"
    constant = True

    def __init__(self, name: str, layout: Layout, variable: str, lower: Any = None, upper: Any = None):
        super().__init__(layout)
        self.name, self.variable, self.lower, self.upper = name, variable, lower, upper
        idx = np.arange(self.n)[layout[variable]]
        self._rows: list[tuple[int, float, float]] = []
        for bound, sign in ((upper, 1.0), (lower, -1.0)):
            if bound is None:
                continue
            v = np.broadcast_to(np.asarray(bound, dtype=float), (idx.size,))
            for i, x in zip(idx, v, strict=True):
                if np.isfinite(x):
                    self._rows.append((int(i), sign, sign * float(x)))
        self.rows = len(self._rows)

    def write_constant(self, out: Inequality) -> None:
        for k, (i, sign, rhs) in enumerate(self._rows):
            out.G[k, i] = sign
            out.h[k] = rhs


# --------------------------------------------------------------------------
# task-space terms of an arm robot model (the dual-Panda task, :mod:`impact_lfd.dual_panda`)


def _rot_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (the log map), shape (3,)."""
    c = max(-1.0, min(1.0, 0.5 * (float(R[0, 0] + R[1, 1] + R[2, 2]) - 1.0)))
    a = float(np.arccos(c))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.sin(a)
    if s < 1e-9:
        if a < 1e-6:
            return 0.5 * v
        # a ~ pi: the axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
        return a * axis
    return (0.5 * a / s) * v


class SiteTask:
    """6-D pose task of a frame: ``w ||xdd_des - (J qdd + Jdot qd)||^2`` with (3-18) on position and rotation.

    ``xdd_des = a_ref + kp [p_ref - p; log(R_ref R^T)] + kd (v_ref - [v; omega])``
    in the world frame. The frame's kinematics come from ``source(ctx) -> (p, R,
    J (6, nv), Jdot qd (6,), twist (6,))``; ``dofs`` selects the columns of J that
    the ``variable`` block of x holds. Its Hessian depends on the state:
    ``varying_hessian`` and ``additive`` (see :class:`~impact_lfd.control.modeqp.ModeQP`).
    """

    additive = True
    varying_hessian = True

    def __init__(self, name: str, layout: Layout, variable: str, dofs: slice, source, weight: float, kp: float,
                 kd: float):
        self.name = name
        self.index = layout[variable]
        self.dofs = dofs
        self.source = source
        self.weight, self.kp, self.kd = float(weight), float(kp), float(kd)
        self.n = layout.n
        self.H = _frozen(np.zeros((self.n, self.n)))
        self.ref_pos = np.zeros(3)
        self.ref_R = np.eye(3)
        self.ref_vel = np.zeros(6)
        self.ref_acc = np.zeros(6)
        self._step = None

    def set_target(self, pos, R, vel=None, acc=None) -> None:
        """Reference position (3,), rotation (3, 3), twist (6,) and acceleration (6,) [world frame]."""
        self.ref_pos = np.asarray(pos, dtype=float)
        self.ref_R = np.asarray(R, dtype=float)
        self.ref_vel = np.zeros(6) if vel is None else np.asarray(vel, dtype=float)
        self.ref_acc = np.zeros(6) if acc is None else np.asarray(acc, dtype=float)

    def error(self, ctx) -> tuple[np.ndarray, np.ndarray]:
        """The fed-back pose error [dp; log(R_ref R^T)] (6,) and twist error (6,)."""
        p, R, _, _, v = self.source(ctx)
        return np.concatenate([self.ref_pos - p, _rot_log(self.ref_R @ R.T)]), self.ref_vel - v

    def desired(self, ctx) -> np.ndarray:
        e, ed = self.error(ctx)
        return self.ref_acc + self.kp * e + self.kd * ed

    def _jacobian(self, ctx):
        _, _, J, Jdqd, _ = self.source(ctx)
        return J[:, self.dofs], Jdqd

    def write_hessian(self, ctx, P: np.ndarray) -> None:
        J, _ = self._jacobian(ctx)
        i = self.index
        P[i, i] += (2.0 * self.weight) * (J.T @ J)

    def write(self, ctx, c: np.ndarray) -> None:
        """Add ``2 w J^T (Jdot qd - xdd_des)`` into c[index]."""
        J, Jdqd = self._jacobian(ctx)
        c[self.index] += (2.0 * self.weight) * (J.T @ (Jdqd - self.desired(ctx)))

    def objective(self, ctx) -> Objective:
        H = np.zeros((self.n, self.n))
        self.write_hessian(ctx, H)
        c = np.zeros(self.n)
        self.write(ctx, c)
        return Objective(H, c)


class PostureTask:
    """Light joint posture term ``w ||qdd - (kp (q0 - q) - kd qd)||^2`` on the joints in ``qpos`` / ``dofs``.

    Additive (it shares variables with the site tasks); its Hessian is constant.
    """

    additive = True
    varying_hessian = False

    def __init__(self, name: str, layout: Layout, variable: str, qpos: Sequence[int], dofs: Sequence[int],
                 weight: float, kp: float, kd: float):
        self.name = name
        self.index = layout[variable]
        self.qpos, self.dofs = np.asarray(qpos), np.asarray(dofs)
        self.weight, self.kp, self.kd = float(weight), float(kp), float(kd)
        self.n = layout.n
        J = _selection(layout, self.index)
        self.H = _frozen(2.0 * self.weight * (J.T @ J))
        self.ref_pos = np.zeros(len(self.qpos))

    def set_target(self, q0) -> None:
        self.ref_pos = np.asarray(q0, dtype=float)

    def write(self, ctx, c: np.ndarray) -> None:
        a = self.kp * (self.ref_pos - ctx.q[self.qpos]) - self.kd * ctx.qd[self.dofs]
        c[self.index] += -2.0 * self.weight * a

    def objective(self, ctx) -> Objective:
        c = np.zeros(self.n)
        self.write(ctx, c)
        return Objective(self.H, c)


class WrenchCone(_Term):
    """Contact-wrench cone of flat square contacts, 11 rows per contact (wrench ``[f; m]`` in the contact frame).

    Per contact: ``f_z >= lambda_min f_step`` (the ramp of ``ctx.f_step``);
    the friction pyramid ``|f_x|, |f_y| <= mu f_z``; the centre of pressure
    ``|m_x|, |m_y| <= cop half f_z``; torsion ``|m_z| <= torsion f_z``.
    """

    name = "wrench_cone"
    kind = "inequality"
    per_contact = 11

    def __init__(self, layout: Layout, variable: str, n_contacts: int, mu: float, half: float, cop: float,
                 torsion: float, lambda_min: float):
        super().__init__(layout)
        self.start = layout[variable].start
        self.n_contacts = int(n_contacts)
        self.rows = self.per_contact * self.n_contacts
        self.mu, self.half, self.cop, self.torsion = float(mu), float(half), float(cop), float(torsion)
        self.lambda_min = float(lambda_min)

    def write_constant(self, out: Inequality) -> None:
        G = out.G
        G[...] = 0.0
        out.h[...] = 0.0
        for k in range(self.n_contacts):
            r, x = self.per_contact * k, self.start + 6 * k
            fz = x + 2
            G[r, fz] = -1.0
            row = r + 1
            for comp, lim in ((0, self.mu), (1, self.mu), (3, self.cop * self.half), (4, self.cop * self.half),
                              (5, self.torsion)):
                for sign in (1.0, -1.0):
                    G[row, x + comp] = sign
                    G[row, fz] = -lim
                    row += 1

    def write(self, ctx, out: Inequality) -> None:
        v = -self.lambda_min * ctx.f_step
        for k in range(self.n_contacts):
            out.h[self.per_contact * k] = v


class TorqueRate(_Term):
    """``|u - u_prev| <= rate dt``: the torque-rate limit [N m / s] over one control period.

    ``u_prev`` is ``ctx.u_prev`` (the torque applied in the previous period),
    ``dt`` is ``ctx.dt``.
    """

    name = "torque_rate"
    kind = "inequality"

    def __init__(self, layout: Layout, variable: str, rate: float):
        super().__init__(layout)
        self.index = layout[variable]
        self.k = len(range(*self.index.indices(self.n)))
        self.rows = 2 * self.k
        self.rate = float(rate)

    def write_constant(self, out: Inequality) -> None:
        out.G[...] = 0.0
        out.G[:self.k, self.index] = np.eye(self.k)
        out.G[self.k:, self.index] = -np.eye(self.k)

    def write(self, ctx, out: Inequality) -> None:
        du = self.rate * ctx.dt
        np.add(ctx.u_prev, du, out=out.h[:self.k])
        np.subtract(du, ctx.u_prev, out=out.h[self.k:])
