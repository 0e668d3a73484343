"""Quintic via-point references and the noisy demonstration references.

Thesis section 4-4 (eq. 4-29) and Appendix C: each demonstration tracks
manually defined references made of sequential quintic polynomials through via
points (t_k, p_k, v_k, a_k); Gaussian noise on some via points makes every
demonstration differ (event times and the order of the near-simultaneous
impacts).

* :func:`quintic_coefficients` -- eq. (4-29) from (p, v, a) at both ends.
* :class:`QuinticSpline` -- sequential quintics, C^2 at the via points, fast
  scalar evaluation (one 3 x 6 by 6 x n product per call), first-order hold
  outside its time span.
* :class:`DemoReference` -- one noisy draw (:func:`sample_demo_reference`): the
  initial state, the mode-0 end-effector reference and the mode-1 via points;
  :meth:`DemoReference.lift_reference` builds the mode-1 box and force
  references at run time from the measured box state at ``grasp_complete``.

The numbers themselves live in :class:`impact_lfd.params.DemoParams`.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from impact_lfd.errors import MissingEventError, ParameterError
from impact_lfd.params import DemoParams, ModelParams, Params
from impact_lfd.state import BOX, EE, NQ

# coordinate order of the references
EE_REF_NAMES: tuple[str, ...] = ("x_1", "y_1", "x_2", "y_2")      # q_ee (state.EE)
BOX_REF_NAMES: tuple[str, ...] = ("x_b", "y_b", "theta_b")        # q_b (state.BOX)
FORCE_REF_NAMES: tuple[str, ...] = ("lambda_N1", "lambda_N2")


# --------------------------------------------------------------------------
# eq. (4-29)


def quintic_coefficients(T: float, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Coefficients c_0..c_5 of the quintic (4-29) on [0, T], in local time.

    ``q(s) = c_0 + c_1 s + ... + c_5 s^5`` with s = t - t_start, so that
    q(0) = p0, q'(0) = v0, q''(0) = a0, q(T) = p1, q'(T) = v1, q''(T) = a1.
    (Local time instead of the thesis's absolute t keeps the problem well
    conditioned; the polynomial is the same.)

    Args:
        T: segment duration [s], > 0.
        p0, v0, a0, p1, v1, a1: boundary values, scalars or arrays of one
            shape (n,) (vectorized over dimensions).

    Returns:
        array, shape (6,) + shape of the boundary values.
    """
    T = float(T)
    if not (T > 0 and math.isfinite(T)):
        raise ParameterError(f"quintic segment duration T = {T!r} must be finite and > 0")
    p0, v0, a0, p1, v1, a1 = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                                   for x in (p0, v0, a0, p1, v1, a1)))
    h = p1 - p0
    T2, T3 = T * T, T * T * T
    c3 = (20.0 * h - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T2) / (2.0 * T3)
    c4 = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T2) / (2.0 * T3 * T)
    c5 = (12.0 * h - 6.0 * (v1 + v0) * T + (a1 - a0) * T2) / (2.0 * T3 * T2)
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5])


class QuinticSpline:
    """Sequential quintic polynomials through via points (thesis section 4-4).

    Segment j joins via point j to j + 1; p, v and a are prescribed at every
    via point, so the spline is C^2 (the thesis's "C^3" counts the position
    plus its three derivatives used; the jerk is not continuous).

    Outside ``[t_start, t_end]`` the spline holds the end state with constant
    velocity (first-order extrapolation, acceleration 0): for ``t > t_end``,
    ``p = p_K + v_K (t - t_end)``, ``v = v_K``, ``a = 0``, and likewise before
    ``t_start``. A reference that ends with an inward (mode 0) or downward
    (mode 1) velocity therefore keeps pushing towards contact if the contact
    comes late, as the thesis's "slightly inside the box" via points intend.

    Args:
        t: via-point times, shape (K,), K >= 2, strictly increasing [s].
        p, v, a: positions, velocities, accelerations at the via points,
            shape (K, n) or (K,) (then n = 1).

    Calling ``spline(t)`` with a scalar t returns ``(p, v, a)``, each shape (n,).
    """

    def __init__(self, t, p, v, a):
        t = np.asarray(t, dtype=float).reshape(-1)
        p, v, a = (np.asarray(x, dtype=float) for x in (p, v, a))
        if p.ndim == 1:
            p, v, a = p[:, None], v[:, None], a[:, None]
        K = t.shape[0]
        if K < 2:
            raise ParameterError(f"QuinticSpline needs >= 2 via points, got {K}")
        for name, x in (("p", p), ("v", v), ("a", a)):
            if x.ndim != 2 or x.shape[0] != K:
                raise ParameterError(f"QuinticSpline: {name} has shape {x.shape}; expected ({K}, n) "
                                     f"to match t of shape ({K},)")
        if not (p.shape == v.shape == a.shape):
            raise ParameterError(f"QuinticSpline: p, v, a shapes differ: {p.shape}, {v.shape}, {a.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(v))
                and np.all(np.isfinite(a))):
            raise ParameterError("QuinticSpline: via points contain NaN or Inf")
        dts = np.diff(t)
        if not np.all(dts > 0):
            raise ParameterError(f"QuinticSpline: via-point times {t.tolist()} must be strictly increasing")
        self.t = t
        self.p, self.v, self.a = p, v, a
        # coefficients, shape (K - 1, 6, n), local time within each segment
        self.coef = np.stack([quintic_coefficients(dts[j], p[j], v[j], a[j], p[j + 1], v[j + 1], a[j + 1])
                              for j in range(K - 1)])
        # plain-Python copies for the fast scalar path
        self._tl = t.tolist()
        self._t0 = self._tl[0]
        self._t1 = self._tl[-1]
        self._nseg = K - 1
        self._zero = np.zeros(p.shape[1])

    # -- properties ---------------------------------------------------------
    @property
    def ndim(self) -> int:
        return int(self.p.shape[1])

    @property
    def n_segments(self) -> int:
        return self._nseg

    @property
    def t_start(self) -> float:
        return self._t0

    @property
    def t_end(self) -> float:
        return self._t1

    # -- evaluation ---------------------------------------------------------
    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at scalar time t [s], each shape (n,)."""
        t = float(t)
        if t < self._t0:
            return self.p[0] + self.v[0] * (t - self._t0), self.v[0].copy(), self._zero.copy()
        if t > self._t1:
            return self.p[-1] + self.v[-1] * (t - self._t1), self.v[-1].copy(), self._zero.copy()
        k = bisect_right(self._tl, t) - 1
        if k >= self._nseg:
            k = self._nseg - 1
        s = t - self._tl[k]
        s2 = s * s
        s3 = s2 * s
        s4 = s3 * s
        B = np.array(((1.0, s, s2, s3, s4, s4 * s),
                      (0.0, 1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s4),
                      (0.0, 0.0, 2.0, 6.0 * s, 12.0 * s2, 20.0 * s3)))
        out = B @ self.coef[k]
        return out[0], out[1], out[2]

    evaluate = __call__

    def sample(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized evaluation at many times ts, shape (N,); returns three (N, n) arrays."""
        ts = np.asarray(ts, dtype=float).reshape(-1)
        k = np.clip(np.searchsorted(self.t, ts, side="right") - 1, 0, self._nseg - 1)
        s = ts - self.t[k]
        c = self.coef[k]                                    # (N, 6, n)
        pw = s[:, None] ** np.arange(6)[None, :]            # (N, 6)
        P = np.einsum("ij,ijn->in", pw, c)
        V = np.einsum("ij,ijn->in", pw[:, :5] * np.arange(1, 6), c[:, 1:])
        A = np.einsum("ij,ijn->in", pw[:, :4] * np.array([2.0, 6.0, 12.0, 20.0]), c[:, 2:])
        lo, hi = ts < self._t0, ts > self._t1
        if lo.any():
            P[lo] = self.p[0] + np.outer(ts[lo] - self._t0, self.v[0])
            V[lo], A[lo] = self.v[0], 0.0
        if hi.any():
            P[hi] = self.p[-1] + np.outer(ts[hi] - self._t1, self.v[-1])
            V[hi], A[hi] = self.v[-1], 0.0
        return P, V, A

    # -- records ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able via points: ``t`` (K,), ``p``, ``v``, ``a`` (K, n) as lists."""
        return {"t": self.t.tolist(), "p": self.p.tolist(), "v": self.v.tolist(), "a": self.a.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> QuinticSpline:
        return cls(d["t"], d["p"], d["v"], d["a"])

    def __repr__(self) -> str:
        return (f"QuinticSpline(n={self.ndim}, segments={self._nseg}, "
                f"t=[{self._t0:.4g}, {self._t1:.4g}])")


# --------------------------------------------------------------------------
# mode 1: lifting the box


@dataclass
class LiftReference:
    """The mode-1 references, built at ``grasp_complete`` (Appendix C, fig. C-3).

    Attributes:
        t_start: time of the first via point, the measured grasp time [s].
        box: spline of q_b = [x_b, y_b, theta_b] (5 via points, 4 quintics).
        force: spline of [lambda_N1, lambda_N2] [N] (one quintic ramp, then
            held constant by the first-order hold with zero end velocity).
    """

    t_start: float
    box: QuinticSpline
    force: QuinticSpline

    @property
    def t_end(self) -> float:
        return self.box.t_end

    def box_ref(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, v, a) of [x_b, y_b, theta_b] at t, each shape (3,) [m, rad]."""
        return self.box(t)

    def force_ref(self, t: float) -> np.ndarray:
        """[lambda_N1, lambda_N2] reference at t, shape (2,) [N]."""
        return self.force(t)[0]

    def to_dict(self) -> dict[str, Any]:
        return {"t_start": float(self.t_start), "box": self.box.to_dict(), "force": self.force.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LiftReference:
        return cls(float(d["t_start"]), QuinticSpline.from_dict(d["box"]),
                   QuinticSpline.from_dict(d["force"]))


# --------------------------------------------------------------------------
# one demonstration's references


@dataclass
class DemoReference:
    """The references of one demonstration (one noisy draw of Appendix C).

    Attributes:
        q0: initial generalized positions, shape (7,) (box on the floor at rest,
            end effectors at their noisy initial positions); the initial
            velocity is zero.
        ee: mode-0 spline of q_ee = [x_1, y_1, x_2, y_2] (one quintic each).
        lift_tau: mode-1 via-point times relative to ``t_start``, shape (5,) [s].
        lift_p, lift_v, lift_a: mode-1 via points 2..5 of [x_b, y_b, theta_b]
            with the noise and the theta sign already applied, shape (4, 3)
            each; via point 1 is the measured state at run time.
        theta_sign: the Bernoulli sign applied to the signed theta via points
            (-1 or +1).
        force_level: constant normal-force reference after the ramp [N].
        force_ramp_time: duration of the force ramp [s].
        noise: the drawn noise, name -> list (for the record).
        lift: the mode-1 references once :meth:`lift_reference` was called.
    """

    q0: np.ndarray
    ee: QuinticSpline
    lift_tau: np.ndarray
    lift_p: np.ndarray
    lift_v: np.ndarray
    lift_a: np.ndarray
    theta_sign: float
    force_level: float
    force_ramp_time: float
    noise: dict[str, Any] = field(default_factory=dict)
    lift: LiftReference | None = None

    @property
    def qd0(self) -> np.ndarray:
        """Initial generalized velocities, shape (7,): zero."""
        return np.zeros(NQ)

    # -- mode 0 -------------------------------------------------------------
    def ee_ref(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mode-0 reference (p, v, a) of [x_1, y_1, x_2, y_2] at t, each shape (4,).

        Past the end of the quintic it continues at the final (inward)
        velocity, so a late contact still happens.
        """
        return self.ee(t)

    # -- mode 1 -------------------------------------------------------------
    def lift_reference(self, t_start: float, qb, qbd, qbdd, lambda0=0.0) -> LiftReference:
        """Build (and keep in ``self.lift``) the mode-1 references; see :meth:`make_lift_reference`."""
        self.lift = self.make_lift_reference(t_start, qb, qbd, qbdd, lambda0)
        return self.lift

    def make_lift_reference(self, t_start: float, qb, qbd, qbdd, lambda0=0.0) -> LiftReference:
        """The mode-1 references from the measured box state at ``grasp_complete`` (this object is unchanged).

        Args:
            t_start: the ``grasp_complete`` event time t_1^0 [s].
            qb, qbd, qbdd: measured box state [x_b, y_b, theta_b] and its
                first two derivatives at t_start, shape (3,) each; this is
                the first via point (Appendix C: the initial state of the
                mode varies with the previous modes). Pass zeros for qbdd if
                no acceleration estimate is available.
            lambda0: start value of the normal-force ramp [N], scalar or (2,);
                default 0.

        Returns:
            the :class:`LiftReference`; ``box_ref`` and ``force_ref`` use it.
        """
        qb, qbd, qbdd = (np.asarray(x, dtype=float).reshape(3) for x in (qb, qbd, qbdd))
        t_start = float(t_start)
        t = t_start + self.lift_tau
        p = np.vstack([qb, self.lift_p])
        v = np.vstack([qbd, self.lift_v])
        a = np.vstack([qbdd, self.lift_a])
        box = QuinticSpline(t, p, v, a)
        lam0 = np.broadcast_to(np.asarray(lambda0, dtype=float), (2,))
        lam1 = np.full(2, self.force_level)
        zero = np.zeros(2)
        force = QuinticSpline([t_start, t_start + self.force_ramp_time], np.vstack([lam0, lam1]),
                              np.vstack([zero, zero]), np.vstack([zero, zero]))
        return LiftReference(t_start, box, force)

    def _need_lift(self) -> LiftReference:
        if self.lift is None:
            raise MissingEventError("the mode-1 reference is not built yet: call "
                                    "DemoReference.lift_reference(t_start, qb, qbd, qbdd) at grasp_complete")
        return self.lift

    def box_ref(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mode-1 reference (p, v, a) of [x_b, y_b, theta_b] at t, each shape (3,)."""
        return self._need_lift().box(t)

    def force_ref(self, t: float) -> np.ndarray:
        """Mode-1 normal-force reference [lambda_N1, lambda_N2] at t, shape (2,) [N]."""
        return self._need_lift().force(t)[0]

    # -- records ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able record of the drawn references (and the lift reference if built)."""
        return {"q0": self.q0.tolist(), "ee": self.ee.to_dict(), "lift_tau": self.lift_tau.tolist(),
                "lift_p": self.lift_p.tolist(), "lift_v": self.lift_v.tolist(),
                "lift_a": self.lift_a.tolist(), "theta_sign": float(self.theta_sign),
                "force_level": float(self.force_level), "force_ramp_time": float(self.force_ramp_time),
                "noise": {k: list(v) if isinstance(v, (list, tuple)) else v for k, v in self.noise.items()},
                "lift": None if self.lift is None else self.lift.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DemoReference:
        return cls(q0=np.asarray(d["q0"], dtype=float), ee=QuinticSpline.from_dict(d["ee"]),
                   lift_tau=np.asarray(d["lift_tau"], dtype=float),
                   lift_p=np.asarray(d["lift_p"], dtype=float), lift_v=np.asarray(d["lift_v"], dtype=float),
                   lift_a=np.asarray(d["lift_a"], dtype=float), theta_sign=float(d["theta_sign"]),
                   force_level=float(d["force_level"]), force_ramp_time=float(d["force_ramp_time"]),
                   noise=dict(d.get("noise", {})),
                   lift=None if d.get("lift") is None else LiftReference.from_dict(d["lift"]))


def sample_demo_reference(params: Params, rng: np.random.Generator) -> DemoReference:
    """Draw the references of one demonstration (Appendix C).

    Noise (all through ``rng``; the draws happen in a fixed order and also for
    zero standard deviations, so a seed always maps to the same numbers):

    1. box x_b(0)                              ~ N(box_x0, box_x0_std^2)
    2. end-effector initial q_ee(0), (4,)       ~ N(ee_q0, ee_q0_std^2)
    3. end-effector final velocities, (4,)      ~ N(ee_vf, ee_vf_std^2)
    4. x_b via points 2..5, (4,)                ~ N(lift_x, lift_x_std^2)
    5. y_b via points 2..5, (4,)                ~ N(lift_y, lift_y_std^2)
    6. theta_b via points 2..5, (4,)            ~ N(lift_theta, lift_theta_std^2)
    7. one Bernoulli sign: -1 with probability p_theta_negative, applied to
       the theta via points flagged in ``lift_theta_signed`` (4th and 5th).

    The final end-effector via point is fixed relative to the NOMINAL box
    position (``box_x0``), ``ee_inset`` inside its sides, so the box noise
    shifts and reorders the two contacts (thesis fig. C-2).

    Args:
        params: all parameters; uses ``params.demo`` and ``params.model``.
        rng: the random generator (never the global one).

    Returns:
        a :class:`DemoReference` (its mode-1 reference still to be built with
        :meth:`DemoReference.lift_reference`).
    """
    dp, mp = params.demo, params.model
    e_box, e_q0, e_vf, e_x, e_y, e_th, sign = _draw_demo_noise(dp, rng)
    q0 = _demo_initial_state(dp, mp, e_box, e_q0)
    ee = _demo_ee_spline(dp, mp, q0, e_vf)
    lift_p, lift_v, lift_a = _demo_lift_via_points(dp, e_x, e_y, e_th, sign)
    noise = {"box_x0": [e_box], "ee_q0": e_q0.tolist(), "ee_vf": e_vf.tolist(), "lift_x": e_x.tolist(),
             "lift_y": e_y.tolist(), "lift_theta": e_th.tolist(), "theta_sign": [sign]}
    return DemoReference(q0=q0, ee=ee, lift_tau=np.asarray(dp.lift_tau, dtype=float), lift_p=lift_p,
                         lift_v=lift_v, lift_a=lift_a, theta_sign=sign, force_level=float(dp.force_ref),
                         force_ramp_time=float(dp.force_ramp_time), noise=noise)


def _draw_demo_noise(dp: DemoParams, rng: np.random.Generator):
    """Draws 1-7 of :func:`sample_demo_reference`, in this order."""
    e_box = float(rng.standard_normal()) * dp.box_x0_std
    e_q0 = rng.standard_normal(4) * np.asarray(dp.ee_q0_std)
    e_vf = rng.standard_normal(4) * np.asarray(dp.ee_vf_std)
    e_x = rng.standard_normal(4) * np.asarray(dp.lift_x_std)
    e_y = rng.standard_normal(4) * np.asarray(dp.lift_y_std)
    e_th = rng.standard_normal(4) * np.asarray(dp.lift_theta_std)
    sign = -1.0 if float(rng.random()) < dp.p_theta_negative else 1.0
    return e_box, e_q0, e_vf, e_x, e_y, e_th, sign


def _demo_initial_state(dp: DemoParams, mp: ModelParams, e_box: float, e_q0: np.ndarray) -> np.ndarray:
    """Initial state: box on the floor at rest, y_b = h_b / 2, theta_b = 0; noisy end effectors."""
    q0 = np.zeros(NQ)
    q0[BOX] = (dp.box_x0 + e_box, 0.5 * mp.h_b, 0.0)
    q0[EE] = np.asarray(dp.ee_q0) + e_q0
    return q0


def _demo_ee_spline(dp: DemoParams, mp: ModelParams, q0: np.ndarray, e_vf: np.ndarray) -> QuinticSpline:
    """Mode 0: one quintic (4-29) per coordinate, rest -> slightly inside the nominal box."""
    y_f = 0.5 * mp.h_b + dp.ee_y_final
    p_f = np.array([dp.box_x0 - 0.5 * mp.w_b + dp.ee_inset, y_f,
                    dp.box_x0 + 0.5 * mp.w_b - dp.ee_inset, y_f])
    v_f = np.asarray(dp.ee_vf) + e_vf
    zero = np.zeros(4)
    return QuinticSpline([0.0, dp.ee_t_end], np.vstack([q0[EE], p_f]), np.vstack([zero, v_f]),
                         np.vstack([zero, zero]))


def _demo_lift_via_points(dp: DemoParams, e_x: np.ndarray, e_y: np.ndarray, e_th: np.ndarray, sign: float):
    """Mode 1: via points 2..5 of [x_b, y_b, theta_b], positions, velocities, accelerations (4, 3) each."""
    signed = np.asarray(dp.lift_theta_signed, dtype=bool)
    th = np.asarray(dp.lift_theta) + e_th
    th = np.where(signed, sign * th, th)
    th_v = np.where(signed, sign * np.asarray(dp.lift_vtheta), np.asarray(dp.lift_vtheta))
    th_a = np.where(signed, sign * np.asarray(dp.lift_atheta), np.asarray(dp.lift_atheta))
    lift_p = np.column_stack([np.asarray(dp.lift_x) + e_x, np.asarray(dp.lift_y) + e_y, th])
    lift_v = np.column_stack([dp.lift_vx, dp.lift_vy, th_v])
    lift_a = np.column_stack([dp.lift_ax, dp.lift_ay, th_a])
    return lift_p, lift_v, lift_a
