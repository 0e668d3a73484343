"""Mode QPs: a layout, tasks and constraints, built in place every control step.

A :class:`ModeQP` is ``ModeQP(layout, tasks, constraints)``. :func:`build_qp`
writes its blocks into the preallocated buffers of a :class:`QPWorkspace`::

    minimize 1/2 x^T P x + q^T x   s.t.  A x = b,  G x <= h

``P = sum_tasks H + 2 w_reg I`` is constant and written once (every task's
Hessian is); each step the tasks write their entries of q and the constraints
their rows of A, b, G, h. Constant blocks (the friction cone, the free-motion
equations of motion of a constant mass matrix) are written once.

``params.controller.w_reg * ||x||^2`` makes P positive definite: the thesis's
costs leave u, qdd_ee and lambda_T without a quadratic term (the equalities
fix them). With ``w_reg = 1e-8`` the accelerations move by ~1e-7 relative and
u and lambda by ~2e-5 relative in the lifting QP.

The two QPs of the planar task (section 4-3):

* :func:`free_motion_qp` -- x = [qdd_ee (4), u (4)]; the end-effector task
  (4-12) s.t. the free end effectors' equations of motion (4-13).
* :func:`lifting_qp` -- x = [qdd (7), u (4), lambda (4)] with lambda =
  [lambda_N1, lambda_T1, lambda_N2, lambda_T2]; the box-pose and normal-force
  tasks (4-17) s.t. (4-18), (4-19), (4-21), (4-22).

The impact phases (4-14), (4-24) use feedforward only and have no QP.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from impact_lfd.control.terms import (
    AccelerationTask,
    Equality,
    ForceTask,
    FreeMotionDynamics,
    FrictionCone,
    Inequality,
    KinematicLoops,
    Layout,
    LiftDynamics,
    NormalForceBound,
)
from impact_lfd.errors import InputError
from impact_lfd.params import Params
from impact_lfd.state import BOX, EE

__all__ = ["ModeQP", "QPWorkspace", "build_qp", "free_motion_qp", "lifting_qp", "FREE_LAYOUT", "LIFT_LAYOUT",
           "LAM_N", "LAM_T"]

#: x = [qdd_ee, u] of the free-motion QP
FREE_LAYOUT = Layout(("qdd_ee", 4), ("u", 4))
#: x = [qdd, u, lambda] of the lifting QP
LIFT_LAYOUT = Layout(("qdd", 7), ("u", 4), ("lam", 4), aliases={"qdd_box": slice(0, 3), "qdd_ee": slice(3, 7)})
#: positions of lambda_N1, lambda_N2 and of lambda_T1, lambda_T2 inside lambda (4,)
LAM_N = (0, 2)
LAM_T = (1, 3)


class ModeQP:
    """One mode's QP: a decision-vector layout, tasks and constraints.

    Tasks must act on disjoint entries of x (each writes its own entries of q),
    except *additive* tasks (``additive = True``: a Jacobian task such as
    :class:`~impact_lfd.control.terms.SiteTask`), which add into q after the
    others. A task with ``varying_hessian = True`` adds its Hessian into P at
    every build (``write_hessian(ctx, P)``); its ``H`` is the constant part (zeros).
    """

    def __init__(self, name: str, layout: Layout, tasks: Sequence, constraints: Sequence, w_reg: float = 0.0):
        self.name = name
        self.layout = layout
        self.tasks = {t.name: t for t in tasks}
        if len(self.tasks) != len(tasks):
            raise InputError(f"mode QP {name!r}: two tasks share a name")
        self.equalities = [c for c in constraints if c.kind == "equality"]
        self.inequalities = [c for c in constraints if c.kind == "inequality"]
        self.w_reg = float(w_reg)
        used = np.zeros(layout.n, dtype=int)
        for t in tasks:
            if getattr(t, "additive", False):     # adds into q (and P) and may share variables
                continue
            used += np.diag(t.H) != 0.0
        if np.any(used > 1):
            raise InputError(f"mode QP {name!r}: tasks act on overlapping variables")
        self.eq_rows = _rows(self.equalities)
        self.ineq_rows = _rows(self.inequalities)

    @property
    def n(self) -> int:
        return self.layout.n

    def task(self, name: str):
        try:
            return self.tasks[name]
        except KeyError:
            raise InputError(f"mode QP {self.name!r} has no task {name!r}; tasks: {', '.join(self.tasks)}") from None

    def hessian(self) -> np.ndarray:
        P = None
        for t in self.tasks.values():
            P = t.H if P is None else P + t.H
        return P + 2.0 * self.w_reg * np.eye(self.n)

    def __repr__(self) -> str:
        return (f"ModeQP({self.name!r}, n={self.n}, tasks={list(self.tasks)}, "
                f"equalities={[c.name for c in self.equalities]}, inequalities={[c.name for c in self.inequalities]})")


def _rows(terms) -> dict[str, slice]:
    out, i = {}, 0
    for c in terms:
        key = c.name if c.name not in out else f"{c.name}_{i}"
        out[key] = slice(i, i + c.rows)
        i += c.rows
    return out


class QPWorkspace:
    """Preallocated, Fortran-ordered P, q, A, b, G, h of one mode QP, and each term's views.

    P and the constant constraint blocks are written here, once. A solver
    (:mod:`impact_lfd.control.solvers`) keeps its own state in ``solver_state``.
    """

    def __init__(self, mode_qp: ModeQP):
        self.mode_qp = mp = mode_qp
        n = mp.n
        m_eq = sum(c.rows for c in mp.equalities)
        m_in = sum(c.rows for c in mp.inequalities)
        self.P = np.asfortranarray(mp.hessian())
        self.P.setflags(write=False)
        self.q = np.zeros(n)
        self.A = np.zeros((m_eq, n), order="F") if m_eq else None
        self.b = np.zeros(m_eq) if m_eq else None
        self.G = np.zeros((m_in, n), order="F") if m_in else None
        self.h = np.zeros(m_in) if m_in else None
        self._eq = [(c, Equality(self.A[s], self.b[s])) for c, s in zip(mp.equalities, mp.eq_rows.values(),
                                                                       strict=True)]
        self._in = [(c, Inequality(self.G[s], self.h[s])) for c, s in zip(mp.inequalities, mp.ineq_rows.values(),
                                                                         strict=True)]
        for c, out in self._eq + self._in:
            c.write_constant(out)
        #: the terms to write every step (constant ones are done)
        self.varying = [(c, out) for c, out in self._eq + self._in if not c.constant]
        tasks = list(mp.tasks.values())
        additive = [t for t in tasks if getattr(t, "additive", False)]
        self.tasks = [t for t in tasks if not getattr(t, "additive", False)] + additive
        #: True when some task adds into q: q is zeroed before the tasks write
        self.additive = bool(additive)
        self.varying_tasks = [t for t in tasks if getattr(t, "varying_hessian", False)]
        #: True when P is rebuilt at every step (solvers must not cache it)
        self.varying_hessian = bool(self.varying_tasks)
        if self.varying_hessian:
            self._P0 = np.array(self.P)
            self.P = np.array(self.P, order="F")
        self.solver_state = None

    @property
    def n(self) -> int:
        return self.mode_qp.n

    def problem(self):
        """A ``qpsolvers.Problem`` that shares the buffers (valid until the next build; P is a writable copy,
        which some backends require)."""
        import qpsolvers

        return qpsolvers.Problem(np.array(self.P), self.q, self.G, self.h, self.A, self.b)

    def copy_problem(self):
        """A ``qpsolvers.Problem`` with copies of the buffers."""
        import qpsolvers

        def cp(a):
            return None if a is None else np.array(a)

        return qpsolvers.Problem(cp(self.P), cp(self.q), cp(self.G), cp(self.h), cp(self.A), cp(self.b))


def build_qp(mode_qp: ModeQP, ctx, workspace: QPWorkspace) -> QPWorkspace:
    """Write the QP of ``mode_qp`` at ``ctx`` into ``workspace`` (in place); returns it."""
    ws = workspace
    q = ws.q
    if ws.varying_hessian:
        P = ws.P
        P[...] = ws._P0
        for t in ws.varying_tasks:
            t.write_hessian(ctx, P)
    if ws.additive:
        q[...] = 0.0
    for t in ws.tasks:
        t.write(ctx, q)
    for c, out in ws.varying:
        c.write(ctx, out)
    return ws


# --------------------------------------------------------------------------
# the planar task's two QPs


def free_motion_qp(params: Params, robot) -> ModeQP:
    """End effectors in free motion (4-12), (4-13): x = [qdd_ee (4), u (4)]."""
    c, L = params.controller, FREE_LAYOUT
    task = AccelerationTask("ee_position", L, "qdd_ee", EE, c.w_pos, c.kp, c.kd)
    eom = FreeMotionDynamics(L, robot, params.departures.ee_joint_damping, EE)
    return ModeQP("free_motion", L, [task], [eom], c.w_reg)


def lifting_qp(params: Params, robot) -> ModeQP:
    """Both end effectors hold the box (4-17) s.t. (4-18), (4-19), (4-21), (4-22): x = [qdd, u, lambda]."""
    c, L, d = params.controller, LIFT_LAYOUT, params.departures
    lam0 = L["lam"].start
    xn = [lam0 + i for i in LAM_N]
    xt = [lam0 + i for i in LAM_T]
    tasks = [AccelerationTask("box_pose", L, "qdd_box", BOX, c.w_pos, c.kp, c.kd),
             ForceTask("normal_force", L, xn, c.w_force)]
    constraints = [LiftDynamics(L, robot, d.ee_joint_damping, EE), KinematicLoops(L, d.loop_baumgarte_kd),
                   FrictionCone(L, params.model.mu_w, xn, xt), NormalForceBound(L, c.lambda_N_min, xn)]
    return ModeQP("lifting", L, tasks, constraints, c.w_reg)
