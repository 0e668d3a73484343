"""Task-based QP controllers of section 4-3 ("build, then solve").

Two QPs are built every control step, one per mode with a QP:

* :func:`build_free_qp` -- end effectors in free motion, eqs. (4-12), (4-13).
  Decision vector ``x = [qdd_ee (4), u (4)]``; equality constraints only.
* :func:`build_lift_qp` -- both end effectors hold the box, eqs. (4-15)..(4-23).
  Decision vector ``x = [qdd (7), u (4), lambda (4)]`` with
  ``lambda = [lambda_N1, lambda_T1, lambda_N2, lambda_T2]``.

The impact phases (4-14), (4-24) use feedforward only and have no QP.

Design (as mink / pink): tasks (:class:`AccelerationTask`, :class:`ForceTask`)
and constraints (:class:`FreeMotionDynamics`, :class:`LiftDynamics`,
:class:`KinematicLoops`, :class:`FrictionCone`, :class:`NormalForceBound`,
:class:`VariableBounds`) are small objects whose ``objective`` /
``equality`` / ``inequality`` methods return the NamedTuples
:class:`Objective` ``(H, c)``, :class:`Equality` ``(A, b)`` and
:class:`Inequality` ``(G, h)``. :func:`stack_problem` sums and stacks them
into one ``qpsolvers.Problem``

    minimize 1/2 x^T P x + q^T x   s.t.  G x <= h,  A x = b.

:func:`solve_qp` solves it and raises :class:`~impact_lfd.errors.QPError`
(carrying the problem, the solver's answer and the state) when the QP is
infeasible, the solver fails or the answer is not finite or violates the
constraints -- never a silent zero input.

Cost scaling. A task ``w ||a_des - J x||^2`` contributes ``H = 2 w J^T J`` and
``c = -2 w J^T a_des``, so ``1/2 x^T P x + q^T x`` equals the thesis's cost
(4-12) / (4-17) up to a constant. ``params.controller.w_reg * ||x||^2`` is added
to every QP (``P += 2 w_reg I``) so that P is positive definite: the thesis's
costs leave u, qdd_ee and lambda_T without a quadratic term (they are fixed by
the equalities, but P itself is singular). For the default ``w_reg = 1e-8``
the accelerations move by ~1e-7 relative, u and lambda by ~2e-5 relative in
the lifting QP (the regularization competes with ``w_force = 1e-3``).

The mass matrices are constant and diagonal in these coordinates (box CG
and angle, point-mass end effectors), so there is no Coriolis term N.

Sign conventions of the lifting QP (eqs. 4-2, 4-3, 4-20).

* ``^B lambda_1 = D_1 [lambda_N1, lambda_T1]``, ``^B lambda_2 = D_2 [lambda_N2,
  lambda_T2]`` with ``D_1 = diag(1, 1)``, ``D_2 = diag(-1, 1)``: the forces of
  the end effectors ON THE BOX in the box frame. EE 1 (left) pushes towards
  +x_B, EE 2 (right) towards -x_B; both tangential forces act along +y_B.
  The force on the box is ``F_z = R_AB ^B lambda_z`` at ``p_z`` (torque
  ``^B p_z x ^B lambda_z``) and ``-F_z`` acts on EE z.
* ``J_c`` (4, 7) has the rows ``D_z R_AB^T (J_z1 - J_z2)`` for z = 1, 2, where
  J_z1 is the Jacobian of the box-fixed point that coincides with EE z now
  (``r_z = ee_in_box(q)[z]``) and J_z2 that of EE z. Then ``J_c^T lambda`` is
  the generalized force of the end-effector contacts on box and end effectors,
  and ``J_c qd = -[ddelta_1, v_t1, ddelta_2, v_t2]`` with ddelta_z the
  indentation rates (4-6), (4-7) and v_tz = ``^B pdot_z,y`` the tangential
  slip velocity of EE z relative to the box, as
  :func:`impact_lfd.kinematics.ee_in_box_velocity`.
* The kinematic-loop rows of A are exactly ``[J_c, 0, 0]``: each loop (4-19),
  with the Baumgarte term ``-Kd (J_z1 - J_z2) qd`` of
  ``params.departures.loop_baumgarte_kd``, is premultiplied by the invertible
  ``D_z R_AB^T`` (this does not change the constraint), so the loop rows equal
  J_c of (4-20) exactly, including the sign of the lambda_N2 row. Its right
  side is ``D_z theta_dot^2 r_z - Kd J_c,z qd`` (``R^T Jdot_z1 qd =
  -theta_dot^2 r_z``, ``Jdot_z2 = 0``).

The end-effector slides carry a viscous force ``-b qd_ee`` in the plant
(``params.departures.ee_joint_damping``); both QPs' equations of motion contain
it, so u compensates it.

Performance. The QPs are built and solved every 1 ms. Reuse one
:class:`QPWorkspace` per rollout (``workspace=`` of the builders): it holds the
task and constraint objects, preallocated Fortran-ordered P, q, A, b, G, h
(the P and G of these QPs never change), and, for
``solve_qp(..., backend="piqp-direct")``, a ``piqp.DenseSolver`` that is set up
once and afterwards only updated with the changed vectors and matrices. A
problem built with a workspace shares its arrays with it: it is valid until the
next build with that workspace (``BuiltQP.copy()`` keeps one).
:func:`benchmark_qp` measures build and solve times.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import qpsolvers

from impact_lfd.errors import InputError, QPError
from impact_lfd.params import ControllerParams, ModelParams, Params
from impact_lfd.state import BOX, BOX_POS, EE, EE1, EE2, NQ, NU, THETA

__all__ = [
    "AccelerationTask",
    "BuiltQP",
    "Equality",
    "ForceTask",
    "FreeMotionDynamics",
    "FrictionCone",
    "Inequality",
    "KinematicLoops",
    "LiftDynamics",
    "NormalForceBound",
    "Objective",
    "QPSolution",
    "QPWorkspace",
    "VariableBounds",
    "benchmark_qp",
    "build_free_qp",
    "build_lift_qp",
    "contact_jacobian",
    "desired_acceleration",
    "loop_bias",
    "smooth_step",
    "solve_qp",
    "stack_problem",
    "FREE_SLICES",
    "LIFT_SLICES",
    "LAM_N",
    "LAM_T",
    "BACKENDS",
]

# The literal rows of contact_jacobian assume the coordinate order of Table 4-2.
assert (BOX_POS, THETA, EE1, EE2) == (slice(0, 2), 2, slice(3, 5), slice(5, 7)) and NQ == 7 and NU == 4

# --------------------------------------------------------------------------
# decision vectors

N_FREE = 8
N_LIFT = 15
#: Named slices of the free-motion decision vector x = [qdd_ee, u].
FREE_SLICES: Mapping[str, slice] = {"qdd_ee": slice(0, 4), "u": slice(4, 8)}
#: Named slices of the lifting decision vector x = [qdd, u, lambda].
LIFT_SLICES: Mapping[str, slice] = {
    "qdd": slice(0, 7), "qdd_box": slice(0, 3), "qdd_ee": slice(3, 7),
    "u": slice(7, 11), "lam": slice(11, 15),
}
#: Positions of lambda_N1, lambda_N2 and lambda_T1, lambda_T2 inside lambda (4,).
LAM_N = (0, 2)
LAM_T = (1, 3)
_LAM0 = LIFT_SLICES["lam"].start
_XN = (_LAM0 + LAM_N[0], _LAM0 + LAM_N[1])   # lambda_N,z in x
_XT = (_LAM0 + LAM_T[0], _LAM0 + LAM_T[1])   # lambda_T,z in x
_LAM = LIFT_SLICES["lam"]
_QDD = LIFT_SLICES["qdd"]

BACKENDS = ("qpsolvers", "piqp-direct")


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


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------
# the smooth step (4-23) and the desired acceleration (3-18)


def smooth_step(t: float, t0: float, delta: float) -> float:
    """The smooth step f_N^step of eq. (4-23): 0 for t <= t0, 1 for t > t0 + delta.

    ``3 s^2 - 2 s^3`` with ``s = (t - t0) / delta`` in between. In the lifting
    QP, t0 is the grasp time t_1^0 (both end effectors in contact) and delta
    ``params.controller.delta_st``.
    """
    if delta <= 0:
        raise InputError(f"smooth_step: delta = {delta!r} must be > 0")
    s = (t - t0) / delta
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def desired_acceleration(pos: np.ndarray, vel: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray,
                         ref_acc: np.ndarray, kp: float, kd: float) -> np.ndarray:
    """Desired task acceleration of eq. (3-18) with the reference-spreading error (3-19).

    ``gdd_des = gdd_ref + kp (g_ref - g) + kd (gd_ref - gd)``. The references
    are those of the CURRENT mode evaluated at the current time; ``ref_acc`` is
    the quintic's acceleration for demonstrations and 0 for learned execution
    (4-30).
    """
    return ref_acc + kp * (ref_pos - pos) + kd * (ref_vel - vel)


# --------------------------------------------------------------------------
# tasks


@dataclass(frozen=True)
class AccelerationTask:
    """Tasks ``w ||gdd_des - gdd||^2`` on k coordinates whose accelerations are
    the decision variables ``x[index]`` (eqs. 4-12, 4-15, 4-17).

    Attributes:
        name: label.
        index: slice of x holding the task accelerations gdd.
        n: size of x.
        weight: w_m, equal for the k coordinates (w_pos in the thesis).
        kp, kd: gains of (3-18).
    """

    name: str
    index: slice
    n: int
    weight: float
    kp: float
    kd: float
    _J: np.ndarray = field(init=False, repr=False, compare=False)
    _H: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        k = len(range(*self.index.indices(self.n)))
        J = np.zeros((k, self.n))
        J[:, self.index] = np.eye(k)
        object.__setattr__(self, "_J", _frozen(J))
        object.__setattr__(self, "_H", _frozen(2.0 * self.weight * (J.T @ J)))

    @property
    def dim(self) -> int:
        return self._J.shape[0]

    def compute_error(self, pos: np.ndarray, ref_pos: np.ndarray) -> np.ndarray:
        """Reference-spreading error e_rs = g_ref - g (3-19)."""
        return ref_pos - pos

    def jacobian(self) -> np.ndarray:
        """d gdd / dx, shape (k, n) (a selection matrix; read-only)."""
        return self._J

    def desired_acceleration(self, pos, vel, ref_pos, ref_vel, ref_acc) -> np.ndarray:
        return desired_acceleration(pos, vel, ref_pos, ref_vel, ref_acc, self.kp, self.kd)

    def objective(self, pos, vel, ref_pos, ref_vel, ref_acc, out: np.ndarray | None = None) -> Objective:
        """``H = 2 w J^T J`` (read-only, constant), ``c = -2 w J^T gdd_des``.

        ``out``: an (n,) vector to write ``c[index]`` into; its other entries
        are left as they are (tasks on disjoint variables can share one).
        """
        c = np.zeros(self.n) if out is None else out
        a = desired_acceleration(pos, vel, ref_pos, ref_vel, ref_acc, self.kp, self.kd)
        np.multiply(a, -2.0 * self.weight, out=c[self.index])
        return Objective(self._H, c)


@dataclass(frozen=True)
class ForceTask:
    """Normal-force tasks ``w_force (lambda_ref_N,z - lambda_N,z)^2`` of (4-17).

    Attributes:
        name: label.
        index: positions of lambda_N,1, lambda_N,2 in x.
        n: size of x.
        weight: w_force.
    """

    name: str
    index: tuple[int, ...]
    n: int
    weight: float
    _J: np.ndarray = field(init=False, repr=False, compare=False)
    _H: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        J = np.zeros((len(self.index), self.n))
        J[np.arange(len(self.index)), list(self.index)] = 1.0
        object.__setattr__(self, "_J", _frozen(J))
        object.__setattr__(self, "_H", _frozen(2.0 * self.weight * (J.T @ J)))

    def compute_error(self, lam_ref: np.ndarray, lam_N: np.ndarray) -> np.ndarray:
        return lam_ref - lam_N

    def jacobian(self) -> np.ndarray:
        return self._J

    def objective(self, lam_ref: Any, out: np.ndarray | None = None) -> Objective:
        """``H = 2 w J^T J``, ``c = -2 w J^T lambda_ref``; ``out`` as in
        :meth:`AccelerationTask.objective`. ``lam_ref``: shape (2,) or scalar."""
        c = np.zeros(self.n) if out is None else out
        k = -2.0 * self.weight
        if np.ndim(lam_ref) == 0:
            v = k * float(lam_ref)
            for i in self.index:
                c[i] = v
        else:
            vals = np.asarray(lam_ref, dtype=float).tolist()
            if np.ndim(vals) != 1 or len(vals) != len(self.index):
                raise InputError(f"{self.name}: lambda_ref = {lam_ref!r}; give a scalar or "
                                 f"{len(self.index)} values [N]")
            for i, v in zip(self.index, vals, strict=True):
                c[i] = k * v
        return Objective(self._H, c)


# --------------------------------------------------------------------------
# contact kinematics of the lifting mode


def contact_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J_c of eq. (4-20) in the box frame with the signs of (4-3), and ^B p_z.

    Returns:
        Jc: shape (4, 7), rows ``D_z R_AB^T (J_z1 - J_z2)`` for lambda_N1,
            lambda_T1, lambda_N2, lambda_T2 (see the module docstring).
        r: shape (2, 2), rows ``^B p_1``, ``^B p_2`` (= ``ee_in_box(q)``) [m].
    """
    xb, yb, th = q[BOX].tolist()
    x1, y1 = q[EE1].tolist()
    x2, y2 = q[EE2].tolist()
    c, s = math.cos(th), math.sin(th)
    d1x, d1y, d2x, d2y = x1 - xb, y1 - yb, x2 - xb, y2 - yb
    r1x, r1y = c * d1x + s * d1y, -s * d1x + c * d1y
    r2x, r2y = c * d2x + s * d2y, -s * d2x + c * d2y
    # columns: x_b, y_b, theta_b, x_1, y_1, x_2, y_2. R^T (J_z1 - J_z2) =
    # [R^T, S r_z, -R^T at EE z] with S r = [-r_y, r_x]; row N2 times -1 (D_2).
    Jc = np.array([
        [c, s, -r1y, -c, -s, 0.0, 0.0],
        [-s, c, r1x, s, -c, 0.0, 0.0],
        [-c, -s, r2y, 0.0, 0.0, c, s],
        [-s, c, r2x, 0.0, 0.0, s, -c],
    ])
    return Jc, np.array([[r1x, r1y], [r2x, r2y]])


def loop_bias(qd: np.ndarray, Jc: np.ndarray, r: np.ndarray, kd: float,
              out: np.ndarray | None = None) -> np.ndarray:
    """Right side of the kinematic loops ``J_c qdd = b`` (4-19) in the box frame.

    ``b_z = -D_z R^T (Jdot_z1 - Jdot_z2) qd - Kd J_c,z qd = D_z theta_dot^2 r_z
    - Kd J_c,z qd``, shape (4,).
    """
    w2 = float(qd[THETA]) ** 2
    (r1x, r1y), (r2x, r2y) = r.tolist()
    v = [w2 * r1x, w2 * r1y, -w2 * r2x, w2 * r2y]
    if out is None:
        b = np.array(v)
    else:
        b = out
        b[:] = v
    if kd:
        b -= kd * (Jc @ qd)
    return b


# --------------------------------------------------------------------------
# constraints


@dataclass(frozen=True)
class FreeMotionDynamics:
    """Equations of motion of the free end effectors (4-13) with joint damping.

    ``M qdd_ee - u = g - b qd_ee`` with M = diag(m_1, m_1, m_2, m_2), g =
    (0, -m_1 g, 0, -m_2 g) and b = ``departures.ee_joint_damping``.
    """

    model: ModelParams
    damping: float
    name: str = "eom"
    _A: np.ndarray = field(init=False, repr=False, compare=False)
    _g: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = self.model
        A = np.zeros((4, N_FREE))
        A[:, FREE_SLICES["qdd_ee"]] = np.diag([m.m_1, m.m_1, m.m_2, m.m_2])
        A[:, FREE_SLICES["u"]] = -np.eye(4)
        object.__setattr__(self, "_A", _frozen(A))
        object.__setattr__(self, "_g", _frozen([0.0, -m.m_1 * m.g, 0.0, -m.m_2 * m.g]))

    rows = 4

    def equality(self, qd: np.ndarray, out: Equality | None = None) -> Equality:
        """``out``: (A, b) blocks of shapes (4, 8), (4,) to write into."""
        if out is None:
            b = self._g - self.damping * qd[EE] if self.damping else self._g.copy()
            return Equality(self._A, b)
        A, b = out
        A[...] = self._A
        if self.damping:
            np.multiply(qd[EE], -self.damping, out=b)
            np.add(b, self._g, out=b)
        else:
            b[...] = self._g
        return out


@dataclass(frozen=True)
class LiftDynamics:
    """Equations of motion of box and end effectors without the floor forces (4-18).

    ``M qdd - S u - J_c^T lambda = g - [0, 0, 0, b qd_ee]`` with M = diag(m_b,
    m_b, I_b, m_1, m_1, m_2, m_2), S = [0; I_4].
    """

    model: ModelParams
    damping: float
    name: str = "eom"
    _A: np.ndarray = field(init=False, repr=False, compare=False)
    _g: np.ndarray = field(init=False, repr=False, compare=False)

    rows = 7

    def __post_init__(self) -> None:
        m = self.model
        A = np.zeros((7, N_LIFT))
        A[:, LIFT_SLICES["qdd"]] = np.diag([m.m_b, m.m_b, m.I_b, m.m_1, m.m_1, m.m_2, m.m_2])
        A[EE, LIFT_SLICES["u"]] = -np.eye(4)
        g = np.zeros(7)
        g[BOX_POS.start + 1] = -m.m_b * m.g
        g[EE1.start + 1] = -m.m_1 * m.g
        g[EE2.start + 1] = -m.m_2 * m.g
        object.__setattr__(self, "_A", _frozen(A))
        object.__setattr__(self, "_g", _frozen(g))

    def equality(self, qd: np.ndarray, Jc: np.ndarray, out: Equality | None = None) -> Equality:
        """``out``: (A, b) blocks of shapes (7, 15), (7,) to write into; only
        the lambda columns of A and the end-effector rows of b change with the
        state, the rest must already hold the constant M, -S and g (as the
        workspace's buffers do)."""
        if out is None:
            A, b = self._A.copy(), self._g.copy()
            np.negative(Jc.T, out=A[:, _LAM])
            if self.damping:
                b[EE] -= self.damping * qd[EE]
            return Equality(A, b)
        np.negative(Jc.T, out=out.A[:, _LAM])
        b_ee = out.b[EE]
        np.multiply(qd[EE], -self.damping, out=b_ee)
        b_ee += self._g[EE]
        return out


@dataclass(frozen=True)
class KinematicLoops:
    """Kinematic loops (4-19) between each EE and its box-fixed contact point.

    Rows ``[J_c, 0, 0] x = loop_bias(...)`` (see the module docstring); ``kd``
    is ``departures.loop_baumgarte_kd``.
    """

    kd: float
    name: str = "loops"
    rows = 4

    def equality(self, qd: np.ndarray, Jc: np.ndarray, r: np.ndarray,
                 out: Equality | None = None) -> Equality:
        """``out``: (A, b) blocks of shapes (4, 15), (4,) to write into; only
        its qdd columns are written (the others stay 0)."""
        if out is None:
            A = np.zeros((4, N_LIFT))
            A[:, _QDD] = Jc
            return Equality(A, loop_bias(qd, Jc, r, self.kd))
        out.A[:, _QDD] = Jc
        loop_bias(qd, Jc, r, self.kd, out=out.b)
        return out


@dataclass(frozen=True)
class FrictionCone:
    """``|lambda_T,z| <= mu lambda_N,z`` as the four rows of (4-21)."""

    mu: float
    name: str = "friction"
    rows = 4
    _G: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        G = np.zeros((4, N_LIFT))
        for k, (iN, iT) in enumerate(zip(_XN, _XT, strict=True)):
            G[2 * k, iT], G[2 * k, iN] = 1.0, -self.mu
            G[2 * k + 1, iT], G[2 * k + 1, iN] = -1.0, -self.mu
        object.__setattr__(self, "_G", _frozen(G))

    def inequality(self) -> Inequality:
        return Inequality(self._G, np.zeros(4))


@dataclass(frozen=True)
class NormalForceBound:
    """``lambda_N,z >= lambda_N_min f_step`` (4-22), as ``-lambda_N,z <= -lambda_N_min f``."""

    lambda_min: float
    name: str = "normal"
    rows = 2
    _G: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        G = np.zeros((2, N_LIFT))
        G[0, _XN[0]] = G[1, _XN[1]] = -1.0
        object.__setattr__(self, "_G", _frozen(G))

    def inequality(self, f_step: float, out: np.ndarray | None = None) -> Inequality:
        """``out``: the (2,) h block to write into (G is constant)."""
        v = -self.lambda_min * f_step
        if out is None:
            return Inequality(self._G, np.array([v, v]))
        out[0] = out[1] = v
        return Inequality(self._G, out)


@dataclass(frozen=True)
class VariableBounds:
    """Technological limits ``lower <= x[index] <= upper`` (2-24..2-26) as G rows.

    Not used by the thesis's QPs; pass through ``extra=`` of the builders.
    None or +-inf drops a side.
    """

    name: str
    index: slice
    n: int
    lower: Any = None
    upper: Any = None

    def inequality(self) -> Inequality:
        idx = np.arange(self.n)[self.index]
        k = idx.size
        rows, rhs = [], []
        for bound, sign in ((self.upper, 1.0), (self.lower, -1.0)):
            if bound is None:
                continue
            v = np.broadcast_to(np.asarray(bound, dtype=float), (k,))
            keep = np.isfinite(v)
            G = np.zeros((int(keep.sum()), self.n))
            G[np.arange(G.shape[0]), idx[keep]] = sign
            rows.append(G)
            rhs.append(sign * v[keep])
        if not rows:
            return Inequality(np.zeros((0, self.n)), np.zeros(0))
        return Inequality(np.vstack(rows), np.concatenate(rhs))


# --------------------------------------------------------------------------
# stacking


@dataclass
class _Buffers:
    """Preallocated, Fortran-ordered arrays of one QP (what piqp wants)."""

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray | None
    h: np.ndarray | None

    @classmethod
    def allocate(cls, n: int, m_eq: int, m_in: int) -> _Buffers:
        return cls(np.zeros((n, n), order="F"), np.zeros(n), np.zeros((m_eq, n), order="F"), np.zeros(m_eq),
                   np.zeros((m_in, n), order="F") if m_in else None, np.zeros(m_in) if m_in else None)


def stack_problem(n: int, objectives: Sequence[Objective], equalities: Sequence[Equality] = (),
                  inequalities: Sequence[Inequality] = (), w_reg: float = 0.0,
                  P_fixed: np.ndarray | None = None) -> qpsolvers.Problem:
    """Sum the objectives and stack the constraints into one ``qpsolvers.Problem``.

    ``P = sum H + 2 w_reg I``, ``q = sum c``; A, b and G, h are the constraints
    stacked in the given order. A, b (G, h) are None without equalities
    (inequalities). New arrays are allocated; the workspace path of the
    builders writes the same blocks in place instead.

    Args:
        P_fixed: a P known to equal ``sum H + 2 w_reg I`` (the workspace's);
            it is copied instead of summing the Hessians.
    """
    if P_fixed is not None:
        P = np.array(P_fixed)
    else:
        P = 2.0 * w_reg * np.eye(n)
        for o in objectives:
            P = P + o.H
    q = np.zeros(n)
    for o in objectives:
        q = q + o.c
    A = np.vstack([e.A for e in equalities]) if equalities else None
    b = np.concatenate([e.b for e in equalities]) if equalities else None
    G = np.vstack([e.G for e in inequalities]) if inequalities else None
    h = np.concatenate([e.h for e in inequalities]) if inequalities else None
    if G is not None and G.shape[0] == 0:
        G = h = None
    return qpsolvers.Problem(P, q, G, h, A, b)


# --------------------------------------------------------------------------
# built problems, workspace


@dataclass(frozen=True)
class BuiltQP:
    """A built QP of one mode.

    Attributes:
        problem: the ``qpsolvers.Problem`` (P, q, G, h, A, b).
        slices: named slices of the decision vector x (:data:`FREE_SLICES` or
            :data:`LIFT_SLICES`).
        eq_rows, ineq_rows: named row blocks of A and of G.
        kind: ``"free"`` or ``"lift"``.
        solver: qpsolvers backend name (``params.controller.qp_solver``).
        stack: the workspace's per-mode buffers the problem lives in (None:
            the problem owns its arrays); used by the piqp-direct backend.
    """

    problem: qpsolvers.Problem
    slices: Mapping[str, slice]
    eq_rows: Mapping[str, slice]
    ineq_rows: Mapping[str, slice]
    kind: str
    solver: str
    stack: _ModeStack | None = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(self.problem.q.shape[0])

    def copy(self) -> BuiltQP:
        """A copy that owns its arrays (and is detached from the workspace)."""
        return BuiltQP(_copy_problem(self.problem), self.slices, self.eq_rows, self.ineq_rows, self.kind,
                       self.solver, None)


def _copy_problem(p: qpsolvers.Problem) -> qpsolvers.Problem:
    def cp(a: Any) -> Any:
        return None if a is None else np.array(a)

    return qpsolvers.Problem(cp(p.P), cp(p.q), cp(p.G), cp(p.h), cp(p.A), cp(p.b), cp(p.lb), cp(p.ub))


def _rows(blocks: Sequence[tuple[str, int]]) -> dict[str, slice]:
    out, i = {}, 0
    for name, k in blocks:
        out[name] = slice(i, i + k)
        i += k
    return out


class _ModeStack:
    """Buffers, row layout and the piqp solver of one mode of a workspace.

    P (and, in the lifting mode, G) are written once here and never change.
    """

    def __init__(self, kind: str, n: int, P: np.ndarray, eq_rows: dict[str, slice],
                 ineq_rows: dict[str, slice]):
        self.kind = kind
        self.n = n
        m_eq = max((s.stop for s in eq_rows.values()), default=0)
        m_in = max((s.stop for s in ineq_rows.values()), default=0)
        self.buffers = buf = _Buffers.allocate(n, m_eq, m_in)
        buf.P[...] = P
        buf.P.setflags(write=False)
        self.eq_rows = eq_rows
        self.ineq_rows = ineq_rows
        # views of the buffers, one (A, b) block per equality constraint
        self.eq_out = {k: Equality(buf.A[s], buf.b[s]) for k, s in eq_rows.items()}
        self.h_out = {k: buf.h[s] for k, s in ineq_rows.items()}  # type: ignore[index]
        self.problem = qpsolvers.Problem(buf.P, buf.q, buf.G, buf.h, buf.A, buf.b)
        # piqp-direct state: a DenseSolver set up on these buffers
        self.solver: Any = None


class QPWorkspace:
    """Everything reused between control steps: tasks, constraints, buffers, piqp solvers.

    Create one per rollout (per parameter set) and pass it as ``workspace=``
    to :func:`build_free_qp` / :func:`build_lift_qp`; ``solve_qp(...,
    backend="piqp-direct")`` then reuses the workspace's ``piqp.DenseSolver``
    of that mode. A problem built with a workspace shares the workspace's
    arrays (valid until the next build of that mode; ``BuiltQP.copy()``).
    """

    def __init__(self, params: Params):
        self.params = params
        c: ControllerParams = params.controller
        m = params.model
        b = params.departures.ee_joint_damping
        # free motion (4-12, 4-13)
        self.free_task = AccelerationTask("ee_position", FREE_SLICES["qdd_ee"], N_FREE, c.w_pos, c.kp, c.kd)
        self.free_eom = FreeMotionDynamics(m, b)
        P = self.free_task.jacobian().T @ self.free_task.jacobian() * (2.0 * c.w_pos) \
            + 2.0 * c.w_reg * np.eye(N_FREE)
        self.free = _ModeStack("free", N_FREE, P, _rows([("eom", 4)]), {})
        # lifting (4-17..4-22)
        self.lift_task = AccelerationTask("box_pose", LIFT_SLICES["qdd_box"], N_LIFT, c.w_pos, c.kp, c.kd)
        self.force_task = ForceTask("normal_force", _XN, N_LIFT, c.w_force)
        self.lift_eom = LiftDynamics(m, b)
        self.loops = KinematicLoops(params.departures.loop_baumgarte_kd)
        self.cone = FrictionCone(m.mu_w)
        self.normal = NormalForceBound(c.lambda_N_min)
        P = self.lift_task.objective(*([np.zeros(3)] * 5)).H + self.force_task.objective(0.0).H \
            + 2.0 * c.w_reg * np.eye(N_LIFT)
        self.lift = st = _ModeStack("lift", N_LIFT, P, _rows([("eom", 7), ("loops", 4)]),
                                    _rows([("friction", 4), ("normal", 2)]))
        # constant parts of the lifting QP, written once: G, the cone's h = 0
        G, h = self.cone.inequality()
        st.buffers.G[st.ineq_rows["friction"]] = G  # type: ignore[index]
        st.h_out["friction"][...] = h
        st.buffers.G[st.ineq_rows["normal"]] = self.normal.inequality(0.0).G  # type: ignore[index]
        st.buffers.G.setflags(write=False)  # type: ignore[union-attr]
        st.eq_out["eom"].A[...] = self.lift_eom._A
        st.eq_out["eom"].b[...] = self.lift_eom._g


def _check_params(workspace: QPWorkspace | None, params: Params) -> QPWorkspace:
    if workspace is None:
        return QPWorkspace(params)
    if workspace.params is not params and workspace.params != params:
        raise InputError("the QPWorkspace was made for other parameters; create one per parameter set")
    return workspace


def _vec(x: Any, k: int, name: str) -> np.ndarray:
    if type(x) is np.ndarray and x.shape == (k,):
        return x
    a = np.asarray(x, dtype=float)
    if a.shape != (k,):
        if a.ndim == 0:
            return np.full(k, float(a))
        raise InputError(f"{name} has shape {a.shape}; expected ({k},)")
    return a


def _extra_rows(names: Sequence[str], ineqs: Sequence[Inequality]) -> dict[str, slice]:
    return _rows([(nm, e.h.shape[0]) for nm, e in zip(names, ineqs, strict=True)])


def build_free_qp(q: np.ndarray, qd: np.ndarray, ref_pos: Any, ref_vel: Any, ref_acc: Any,
                  params: Params, *, workspace: QPWorkspace | None = None,
                  extra: Sequence[Any] = ()) -> BuiltQP:
    """The free-motion QP (4-12), (4-13): x = [qdd_ee (4), u (4)].

    Args:
        q, qd: plant state, shape (7,) each.
        ref_pos, ref_vel, ref_acc: end-effector references [x_1, y_1, x_2, y_2]
            of the current mode at the current time, shape (4,) each (ref_acc
            is 0 for learned execution, 4-30).
        params: all parameters.
        workspace: reuse its objects and buffers (see :class:`QPWorkspace`);
            None builds a temporary one (slow; for tests and one-off calls).
        extra: additional constraints with a no-argument ``inequality()``
            (e.g. :class:`VariableBounds`); they make G non-empty.

    Returns:
        :class:`BuiltQP`; G = h = None (no inequalities) unless ``extra``.
    """
    ws = _check_params(workspace, params)
    st = ws.free
    args = (q[EE], qd[EE], _vec(ref_pos, 4, "ref_pos"), _vec(ref_vel, 4, "ref_vel"),
            _vec(ref_acc, 4, "ref_acc"))
    solver = params.controller.qp_solver
    if extra:
        ineqs = [c.inequality() for c in extra]
        prob = stack_problem(N_FREE, [ws.free_task.objective(*args)], [ws.free_eom.equality(qd)], ineqs,
                             P_fixed=st.buffers.P)
        return BuiltQP(prob, FREE_SLICES, st.eq_rows, _extra_rows([c.name for c in extra], ineqs), "free",
                       solver, None)
    ws.free_task.objective(*args, out=st.buffers.q)
    ws.free_eom.equality(qd, out=st.eq_out["eom"])
    return BuiltQP(st.problem, FREE_SLICES, st.eq_rows, st.ineq_rows, "free", solver, st)


def loop_point_velocities(q: np.ndarray, qd: np.ndarray, r: np.ndarray) -> np.ndarray:
    """qd with the end-effector entries replaced by the world velocities of the box-fixed
    loop points r_z (box coordinates, shape (2, 2)), shape (7,).

    The lifting QP compensates the end-effector joint damping (a departure, see
    ``Departures``) with these velocities rather than the end effectors' own: the
    motion shared with the box is compensated, the relative end-effector/box motion
    (the grip ringing against the stiff contact) stays damped.
    """
    from impact_lfd.kinematics import box_point_velocity

    out = np.array(qd, dtype=float)
    out[EE1] = box_point_velocity(q, qd, r[0])
    out[EE2] = box_point_velocity(q, qd, r[1])
    return out


def build_lift_qp(q: np.ndarray, qd: np.ndarray, ref_pos: Any, ref_vel: Any, ref_acc: Any,
                  lambda_ref: Any, params: Params, *, t: float, t_grasp: float,
                  workspace: QPWorkspace | None = None, extra: Sequence[Any] = ()) -> BuiltQP:
    """The lifting QP (4-17) s.t. (4-18), (4-19), (4-21), (4-22): x = [qdd, u, lambda].

    Args:
        q, qd: plant state, shape (7,) each.
        ref_pos, ref_vel, ref_acc: box references [x_b, y_b, theta_b] of the
            current mode at time t, shape (3,) each.
        lambda_ref: normal-force references [lambda_N1, lambda_N2] [N], shape
            (2,) or a scalar.
        params: all parameters (mu = ``model.mu_w``; Kd, b from departures).
        t: current time [s]; t_grasp: the instant t_1^0 at which both end
            effectors were in contact (start of the smooth step 4-23) [s].
        workspace: reuse its objects and buffers (see :class:`QPWorkspace`).
        extra: additional constraints with a no-argument ``inequality()``,
            appended to G after the friction and normal-force rows.

    Returns:
        :class:`BuiltQP`; A rows "eom" (7) then "loops" (4), G rows
        "friction" (4) then "normal" (2).
    """
    ws = _check_params(workspace, params)
    st = ws.lift
    Jc, r = contact_jacobian(q)
    qd_comp = loop_point_velocities(q, qd, r)
    args = (q[BOX], qd[BOX], _vec(ref_pos, 3, "ref_pos"), _vec(ref_vel, 3, "ref_vel"),
            _vec(ref_acc, 3, "ref_acc"))
    f = smooth_step(t, t_grasp, params.controller.delta_st)
    solver = params.controller.qp_solver
    if extra:
        ineqs = [ws.cone.inequality(), ws.normal.inequality(f)] + [c.inequality() for c in extra]
        prob = stack_problem(N_LIFT, [ws.lift_task.objective(*args), ws.force_task.objective(lambda_ref)],
                             [ws.lift_eom.equality(qd_comp, Jc), ws.loops.equality(qd, Jc, r)], ineqs,
                             P_fixed=st.buffers.P)
        names = ["friction", "normal"] + [c.name for c in extra]
        return BuiltQP(prob, LIFT_SLICES, st.eq_rows, _extra_rows(names, ineqs), "lift", solver, None)
    # in place: the two tasks write disjoint entries of q (the others stay 0)
    ws.lift_task.objective(*args, out=st.buffers.q)
    ws.force_task.objective(lambda_ref, out=st.buffers.q)
    ws.lift_eom.equality(qd_comp, Jc, out=st.eq_out["eom"])
    ws.loops.equality(qd, Jc, r, out=st.eq_out["loops"])
    ws.normal.inequality(f, out=st.h_out["normal"])
    return BuiltQP(st.problem, LIFT_SLICES, st.eq_rows, st.ineq_rows, "lift", solver, st)


# --------------------------------------------------------------------------
# solving


@dataclass(frozen=True)
class QPSolution:
    """A checked QP solution.

    Attributes:
        x: the decision vector (own copy).
        slices: named slices of x.
        solution: the solver's ``qpsolvers.Solution``.
        backend: ``"qpsolvers"`` or ``"piqp-direct"``.
    """

    x: np.ndarray
    slices: Mapping[str, slice]
    solution: qpsolvers.Solution
    backend: str

    @property
    def u(self) -> np.ndarray:
        """Input [u_1x, u_1y, u_2x, u_2y] [N]."""
        return self.x[self.slices["u"]]

    @property
    def qdd(self) -> np.ndarray:
        """qdd (7,) in the lifting QP, qdd_ee (4,) in free motion."""
        return self.x[self.slices.get("qdd", self.slices["qdd_ee"])]

    @property
    def qdd_ee(self) -> np.ndarray:
        return self.x[self.slices["qdd_ee"]]

    @property
    def lam(self) -> np.ndarray | None:
        """[lambda_N1, lambda_T1, lambda_N2, lambda_T2] [N]; None in free motion."""
        s = self.slices.get("lam")
        return None if s is None else self.x[s]

    @property
    def lam_N(self) -> np.ndarray | None:
        lam = self.lam
        return None if lam is None else lam[list(LAM_N)]

    @property
    def lam_T(self) -> np.ndarray | None:
        lam = self.lam
        return None if lam is None else lam[list(LAM_T)]


def _solve_direct(built: BuiltQP, settings: Mapping[str, Any]) -> qpsolvers.Solution:
    """Solve with ``piqp.DenseSolver`` directly.

    With a workspace-built problem (and no ``settings``), the workspace's
    solver is set up on the first call and afterwards only updated with q, A,
    b and h (P and G of a workspace never change), with
    ``preconditioner_reuse_on_update``. Otherwise a fresh solver is set up.
    """
    import piqp

    p = built.problem
    st = built.stack
    reuse = st is not None and not settings and p is st.problem
    t0 = time.perf_counter()
    if reuse and st.solver is not None:  # type: ignore[union-attr]
        solver = st.solver  # type: ignore[union-attr]
        if p.G is None:
            solver.update(c=p.q, A=p.A, b=p.b)
        else:
            solver.update(c=p.q, A=p.A, b=p.b, h_u=p.h)
    else:
        n = p.q.shape[0]
        A = p.A if p.A is not None else np.zeros((0, n), order="F")
        b = p.b if p.b is not None else np.zeros(0)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        solver.settings.preconditioner_reuse_on_update = True
        for k, v in settings.items():
            setattr(solver.settings, k, v)
        solver.setup(p.P, p.q, A, b, p.G, None, p.h)
        if reuse:
            st.solver = solver  # type: ignore[union-attr]
    t1 = time.perf_counter()
    status = solver.solve()
    t2 = time.perf_counter()
    res = solver.result
    sol = qpsolvers.Solution(p)
    sol.found = status == piqp.PIQP_SOLVED
    sol.x = np.array(res.x)
    sol.y = np.array(res.y) if p.A is not None else np.empty(0)
    sol.z = np.array(res.z_u) if p.G is not None else np.empty(0)
    sol.z_box = np.empty(0)
    sol.extras = {"info": res.info, "status": status}
    sol.build_time, sol.solve_time = t1 - t0, t2 - t1
    return sol


def _fail(message: str, built: BuiltQP, sol: Any, t, mode, q, qd) -> QPError:
    return QPError(message, problem=_copy_problem(built.problem), solution=sol, t=t, mode=mode,
                   q=None if q is None else np.array(q), qd=None if qd is None else np.array(qd))


def solve_qp(built: BuiltQP, *, t: float | None = None, mode: Any = None, q: np.ndarray | None = None,
             qd: np.ndarray | None = None, backend: str = "qpsolvers", solver: str | None = None,
             tol: float = 1e-6, check: bool = True, **settings: Any) -> QPSolution:
    """Solve a built QP and check the answer.

    Args:
        built: from :func:`build_free_qp` / :func:`build_lift_qp`.
        t, mode, q, qd: context for the error message / :class:`QPError`.
        backend: ``"qpsolvers"`` (``qpsolvers.solve_problem`` with ``solver``,
            default ``built.solver`` = ``params.controller.qp_solver``) or
            ``"piqp-direct"`` (a ``piqp.DenseSolver`` kept in the workspace,
            set up once and then only updated).
        tol: accepted constraint violation, relative to ``1 + max |rhs|``.
        check: verify ``A x = b`` and ``G x <= h`` within ``tol`` (about 3 us).
        settings: solver settings forwarded to the solver.

    Raises:
        QPError: the solver reports failure (e.g. infeasible), or x is not
            finite, or ``|A x - b|`` or ``G x - h`` exceeds the tolerance. The
            error carries a copy of the problem, the solver's Solution and the
            state.
    """
    p = built.problem
    if backend == "qpsolvers":
        try:
            sol = qpsolvers.solve_problem(p, solver=solver or built.solver, **settings)
        except Exception as exc:  # solver crashed (bad settings, factorization failure, ...)
            raise _fail(f"{built.kind} QP: solver {solver or built.solver!r} raised "
                        f"{type(exc).__name__}: {exc}", built, None, t, mode, q, qd) from exc
    elif backend == "piqp-direct":
        try:
            sol = _solve_direct(built, settings)
        except Exception as exc:
            if built.stack is not None:
                built.stack.solver = None
            raise _fail(f"{built.kind} QP: piqp raised {type(exc).__name__}: {exc}", built, None,
                        t, mode, q, qd) from exc
    else:
        raise InputError(f"solve_qp: backend = {backend!r}; use one of {BACKENDS}")
    try:
        return _check_solution(built, sol, t, mode, q, qd, backend, tol, check)
    except QPError:
        if backend == "piqp-direct" and built.stack is not None:
            built.stack.solver = None      # set up afresh next time
        raise


def _check_solution(built: BuiltQP, sol: qpsolvers.Solution, t, mode, q, qd, backend: str, tol: float,
                    check: bool) -> QPSolution:
    p = built.problem
    x = sol.x
    if not sol.found or x is None:
        status = sol.extras.get("status", getattr(sol.extras.get("info"), "status", None))
        raise _fail(f"{built.kind} QP not solved (infeasible or solver failure; status {status})",
                    built, sol, t, mode, q, qd)
    if not np.isfinite(x).all():
        raise _fail(f"{built.kind} QP returned a non-finite solution", built, sol, t, mode, q, qd)
    if check:
        if p.A is not None:
            res = p.A @ x
            res -= p.b
            err = np.abs(res).max()
            if err > tol * (1.0 + np.abs(p.b).max()):
                raise _fail(f"{built.kind} QP solution violates A x = b by {err:.3g}",
                            built, sol, t, mode, q, qd)
        if p.G is not None and p.G.shape[0]:
            res = p.G @ x
            res -= p.h
            err = res.max()
            if err > tol * (1.0 + np.abs(p.h).max()):
                raise _fail(f"{built.kind} QP solution violates G x <= h by {err:.3g}",
                            built, sol, t, mode, q, qd)
    return QPSolution(np.array(x), built.slices, sol, backend)


# --------------------------------------------------------------------------
# benchmark


def benchmark_qp(n_steps: int = 2000, params: Params | None = None, seed: int = 0) -> dict[str, float]:
    """Median build and solve times per step [s] at a realistic lifting state.

    The box is held at (0.4, 0.05 + small motion, 0.02 rad) by both end
    effectors; the state and references vary a little per step so that no
    work is cached. Returns medians for: ``build_lift`` (with a workspace),
    ``build_lift_noworkspace``, ``solve_qpsolvers``, ``solve_direct``,
    ``build_free``, ``solve_free_qpsolvers``, ``solve_free_direct``.
    """
    params = params or Params()
    ws = QPWorkspace(params)
    rng = np.random.default_rng(seed)
    w = params.model.w_b
    states = []
    for _ in range(n_steps):
        th = 0.02 + 0.01 * rng.standard_normal()
        o = np.array([0.4, 0.05]) + 0.005 * rng.standard_normal(2)
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        q = np.concatenate([o, [th], o + R @ [-w / 2, 0.0], o + R @ [w / 2, 0.0]])
        qd = 0.05 * rng.standard_normal(7)
        states.append((q, qd))
    keys = ("build_lift", "build_lift_noworkspace", "solve_qpsolvers", "solve_direct", "build_free",
            "solve_free_qpsolvers", "solve_free_direct")
    times: dict[str, list[float]] = {k: [] for k in keys}
    pc = time.perf_counter
    for k, (q, qd) in enumerate(states):
        ref = q[BOX] + np.array([0.0, 0.01, 0.0])
        z3 = np.zeros(3)
        t0 = pc()
        built = build_lift_qp(q, qd, ref, z3, z3, 25.0, params, t=0.1 + 1e-3 * k, t_grasp=0.0, workspace=ws)
        t1 = pc()
        solve_qp(built, backend="qpsolvers")
        t2 = pc()
        solve_qp(built, backend="piqp-direct")
        t3 = pc()
        build_lift_qp(q, qd, ref, z3, z3, 25.0, params, t=0.1 + 1e-3 * k, t_grasp=0.0)
        t4 = pc()
        fb = build_free_qp(q, qd, q[EE] + 0.01, np.zeros(4), np.zeros(4), params, workspace=ws)
        t5 = pc()
        solve_qp(fb, backend="qpsolvers")
        t6 = pc()
        solve_qp(fb, backend="piqp-direct")
        t7 = pc()
        dts = (t1 - t0, t4 - t3, t2 - t1, t3 - t2, t5 - t4, t6 - t5, t7 - t6)
        for key, dt in zip(keys, dts, strict=True):
            times[key].append(dt)
    return {k: float(np.median(v)) for k, v in times.items()}


if __name__ == "__main__":  # pragma: no cover
    for key, val in benchmark_qp().items():
        print(f"{key:26s} {val * 1e6:8.1f} us")
