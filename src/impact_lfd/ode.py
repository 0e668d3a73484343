"""The thesis's own planar model as an ODE plant (section 4-2).

Seven degrees of freedom ``q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2]``
(Table 4-2), state ``x = [q, qd]`` of shape (14,), input
``u = [u_1x, u_1y, u_2x, u_2y]`` [N] held constant over each control period.

Equations of motion, thesis eq. (4-2)::

    M_b qdd_b = [sum_z R_AB ^B lambda_z + sum_c ^A lambda_c + m_b g ;
                 sum_z ^B p_z x ^B lambda_z + sum_c (^B p_c x ^B R_A ^A lambda_c)]
    m_z pdd_z = u_z - R_AB ^B lambda_z + m_z g - b pd_z          (z = 1, 2)

with ``M_b = diag(m_b, m_b, I_b)``, ``g = [0, -g]``, the 2-D cross product
``a x b = a_1 b_2 - a_2 b_1`` (4-1) and ``b = departures.ee_joint_damping``.

Contacts (indices as :data:`impact_lfd.state.CONTACT_NAMES`):

* end effectors on the box's sides, eq. (4-3):
  ``^B lambda_1 = [lambda_N1, lambda_T1]`` (left side), ``^B lambda_2 =
  [-lambda_N2, lambda_T2]`` (right side), indentations (4-6), (4-7). The
  thesis lets the end effectors touch the box only on its sides, so the
  force is zero unless ``|^B p_z,y| <= h_b / 2``.
* bottom corners p_3, p_4 on the floor or shelf, eqs. (4-8)-(4-10):
  ``^A lambda_c = [-lambda_T,c, lambda_N,c]``.

Normal forces follow the exponential contact model (2-35),
``lambda_N = k exp((c/k) delta_dot) delta^n`` for ``delta >= 0``; the
corners add the departure ``D = departures.ground_damping``:
``lambda_N = max(0, f_ccm + D delta_dot)``. The exponent is clipped at
:data:`EXP_CLIP` so that an absurd indentation rate cannot overflow.
Friction is (2-36), ``lambda_T = lambda_N mu_w min(k_w |v_T|, 1) sign(v_T)``
= ``lambda_N mu_w clip(k_w v_T, -1, 1)``, with ``v_T = ^B pd_z,y`` the
end effector's velocity relative to the box along the box's y axis (4-5)
and, for the corners, ``v_T`` = the corner's world x velocity.

Integration and tolerances
--------------------------
The thesis integrates with MATLAB's ``ode15s``; here scipy's implicit
``Radau`` (default, ``params.sim.ode_method``; ``BDF`` and ``LSODA`` work
too) with the analytic Jacobian :func:`jacobian`. The contact is stiff:
``k = 1e5 N/m`` on 1 kg gives ``omega = sqrt(k/m) ~ 316 rad/s`` (period
~20 ms; ~14 ms for the box on both corners), and the indentations are small:
``m_b g / (2k) ~ 5e-5 m`` at rest, ``~2e-4 m`` for a 20 N squeeze, ~1 mm for
a 0.5 m/s drop. Hence

* ``atol = 1e-9`` (``SimParams.ode_atol``) on the positions: 1e-5 of the
  smallest indentation, i.e. ~1e-4 N of contact force at k = 1e5 N/m;
* velocities get ``atol * omega_c`` with ``omega_c = sqrt(k_ccm / m_min)``
  (~3e-7 m/s), which weighs the position and velocity errors of the contact
  oscillator equally (its energy norm) instead of demanding a 300 times
  tighter velocity error than position error;
* ``rtol = 1e-6`` (``ode_rtol``): well below the 1e-3 -- 1e-2 level at which
  the controller and the comparisons with MuJoCo look;
* ``max_step = 2.5e-4 s`` (``ode_max_step``): 1/50 -- 1/80 of a contact
  period and, at the ~0.5 m/s approach speeds of the task, ~0.1 mm of
  travel, i.e. of the order of an indentation, so no contact onset is
  stepped over.

With these settings Radau is within ~5e-8 (m, rad) of a 1e-10-tolerance
reference through a tilted impact; BDF and LSODA (lower order) within ~6e-5.

By default each control period is integrated as one ``solve_ivp`` call
would integrate it (the input jumps at the period boundaries, so each period
is a fresh smooth problem; the previous period's largest step is passed as
``first_step``): one Radau object is restarted at every period in exactly
the state a new one starts from (``_PeriodRadau.restart``), which saves
``solve_ivp``'s per-call set-up and gives the same bits; its step is scipy's
Radau step with the same operations and shorter calls (:func:`_radau_step`).
The right-hand side is :func:`_qdd`, the accelerations of :func:`_eval`
written out alone. With
``persistent=True`` one scipy ``Radau`` object lives across periods
instead: its Jacobian (independent of ``u``) is reused, and at each period
boundary the new ``u`` is set and the solver's cached ``f`` recomputed, so
the input is still exactly piecewise constant. It relies on scipy's solver
internals and measured only ~5-10 % faster (about 1.1 ms vs 1.0 ms per 1 ms
control period on a 2-core machine), hence not the default.

Failures -- NaN/Inf anywhere in the state, input or right-hand side, or a
solver failure -- raise :class:`impact_lfd.errors.SimulationDiverged` with
the time and last finite state; the plant never returns NaN.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import Radau, solve_ivp
from scipy.linalg import lapack

try:    # scipy's Radau IIA constants and step-size rule, for _radau_step (a private module: without it, or
    # with other names in it, the plant takes scipy's own step)
    from scipy.integrate._ivp import radau as _sr

    _PORTED = all(hasattr(_sr, n) for n in ("C", "E", "T", "TI", "TI_REAL", "TI_COMPLEX", "P", "MU_REAL",
                                            "MU_COMPLEX", "NEWTON_MAXITER", "MIN_FACTOR", "MAX_FACTOR",
                                            "predict_factor"))
except ImportError:
    _sr, _PORTED = None, False

from impact_lfd import kinematics
from impact_lfd.errors import SimulationDiverged
from impact_lfd.params import Params
from impact_lfd.state import NQ, NU, Contacts, Plant, State, check_box_force, check_input, clock_times

__all__ = ["EXP_CLIP", "OdePlant", "rhs", "jacobian", "ode_forces", "energy"]

#: Upper clip of the exponent (c/k) delta_dot of (2-35) (e^50 ~ 5e21).
EXP_CLIP = 50.0

NX = 2 * NQ


class _NonFinite(Exception):
    """Internal: the right-hand side saw or produced NaN/Inf."""


class _Consts:
    """Floats of :class:`Params` that the right-hand side needs (pre-extracted for speed)."""

    __slots__ = ("m_b", "I_b", "m_1", "m_2", "hw", "hh", "k", "a", "n", "mu", "kw",
                 "x_shelf", "y_shelf", "g", "D", "b")

    def __init__(self, params: Params):
        m, d = params.model, params.departures
        self.m_b, self.I_b, self.m_1, self.m_2 = float(m.m_b), float(m.I_b), float(m.m_1), float(m.m_2)
        self.hw, self.hh = 0.5 * float(m.w_b), 0.5 * float(m.h_b)
        self.k = float(m.k_ccm)
        self.a = float(m.c_ccm) / float(m.k_ccm)      # c/k of (2-35) [s/m]
        self.n = float(m.n_ccm)
        self.mu, self.kw = float(m.mu_w), float(m.k_w)
        self.x_shelf, self.y_shelf, self.g = float(m.x_shelf), float(m.y_shelf), float(m.g)
        self.D = float(d.ground_damping)              # corner contacts only [N s/m]
        self.b = float(d.ee_joint_damping)            # end-effector slides [N s/m]


# --------------------------------------------------------------------------
# the model


def _eval(x: np.ndarray, u: np.ndarray | None, C: _Consts, want_jac: bool):
    """Core of the model: accelerations, contact forces and (optionally) the Jacobian.

    Args:
        x: state [q, qd], shape (14,).
        u: input, shape (4,) [N], or None for zero input.
        C: pre-extracted parameters.
        want_jac: also return d(qdd)/dx, shape (7, 14).

    Returns:
        (qdd (7,) as a list, lam_N (4,) list, lam_T (4,) list, aux, dqdd or None)
        where aux = (delta (4,), delta_dot (4,), on_shelf (4,)).
    """
    xb, yb, th, x1, y1, x2, y2, vxb, vyb, w, vx1, vy1, vx2, vy2 = x.tolist()
    c, s = math.cos(th), math.sin(th)
    k, a, n, mu, kw, hw, hh = C.k, C.a, C.n, C.mu, C.kw, C.hw, C.hh

    Fx = Fy = tau = 0.0                       # resultant on the box (world force, torque)
    F_ee = [0.0, 0.0, 0.0, 0.0]               # -R_AB ^B lambda_z on each end effector
    lam_N = [0.0] * 4
    lam_T = [0.0] * 4
    delta = [0.0] * 4
    ddelta = [0.0] * 4
    on_shelf = [False, False, False, False]
    if want_jac:
        dF = np.zeros((3, NX))                # d[Fx, Fy, tau]/dx of the box
        dFee = np.zeros((4, NX))

    # ---- end effectors on the box's sides: (4-3), (4-5), (4-6), (4-7)
    for z, (sig, px, py, pvx, pvy, iz) in enumerate(((1.0, x1, y1, vx1, vy1, 3),
                                                      (-1.0, x2, y2, vx2, vy2, 5))):
        dx, dy = px - xb, py - yb
        rbx, rby = c * dx + s * dy, -s * dx + c * dy            # ^B p_z = ^B R_A (p_z - o_B), (4-11)
        ddx, ddy = pvx - vxb, pvy - vyb
        ex, ey = c * ddx + s * ddy, -s * ddx + c * ddy
        vbx, vby = ex + w * rby, ey - w * rbx                   # ^B pd_z (relative to the box)
        dl = sig * rbx + hw                                     # (4-6): rbx + w/2; (4-7): w/2 - rbx
        dld = sig * vbx
        delta[z], ddelta[z] = dl, dld
        if not (dl > 0.0 and -hh <= rby <= hh):                 # side contact only (section 4-2)
            continue
        arg = a * dld
        clipped = arg > EXP_CLIP
        E = math.exp(EXP_CLIP if clipped else arg)
        dn = dl ** n
        lN = k * E * dn                                         # (2-35), (4-4)
        phi_raw = kw * vby
        phi = 1.0 if phi_raw > 1.0 else (-1.0 if phi_raw < -1.0 else phi_raw)
        lT = lN * mu * phi                                      # (2-36), (4-5)
        lam_N[z], lam_T[z] = lN, lT
        Blx, Bly = sig * lN, lT                                 # (4-3)
        fx, fy = c * Blx - s * Bly, s * Blx + c * Bly           # R_AB ^B lambda_z
        Fx += fx
        Fy += fy
        tau += rbx * Bly - rby * Blx                            # ^B p_z x ^B lambda_z, (4-1)
        F_ee[2 * z] -= fx                                       # (4-2), end effector rows
        F_ee[2 * z + 1] -= fy
        if want_jac:
            ix, iy = iz, iz + 1
            g_rbx = np.zeros(NX)
            g_rby = np.zeros(NX)
            g_rbx[[ix, iy, 0, 1, 2]] = (c, s, -c, -s, rby)
            g_rby[[ix, iy, 0, 1, 2]] = (-s, c, s, -c, -rbx)
            g_ex = np.zeros(NX)
            g_ey = np.zeros(NX)
            g_ex[[ix + 7, iy + 7, 7, 8, 2]] = (c, s, -c, -s, ey)
            g_ey[[ix + 7, iy + 7, 7, 8, 2]] = (-s, c, s, -c, -ex)
            g_vbx = g_ex + w * g_rby
            g_vbx[9] += rby
            g_vby = g_ey - w * g_rbx
            g_vby[9] -= rbx
            g_dl = sig * g_rbx
            g_dld = sig * g_vbx
            g_lN = (k * E * n * dl ** (n - 1.0)) * g_dl
            if not clipped:
                g_lN += (lN * a) * g_dld
            g_lT = (mu * phi) * g_lN
            if -1.0 < phi_raw < 1.0:
                g_lT += (lN * mu * kw) * g_vby
            g_Blx = sig * g_lN
            g_fx = c * g_Blx - s * g_lT
            g_fx[2] -= fy
            g_fy = s * g_Blx + c * g_lT
            g_fy[2] += fx
            dF[0] += g_fx
            dF[1] += g_fy
            dF[2] += Bly * g_rbx + rbx * g_lT - Blx * g_rby - rby * g_Blx
            dFee[2 * z] -= g_fx
            dFee[2 * z + 1] -= g_fy

    # ---- bottom corners p_3, p_4 on the floor or shelf: (4-8), (4-9), (4-10)
    for j, rx in ((2, -hw), (3, hw)):
        ry = -hh
        Rrx, Rry = c * rx - s * ry, s * rx + c * ry               # R_AB ^B p_c
        pcx, pcy = xb + Rrx, yb + Rry
        vcx, vcy = vxb - w * Rry, vyb + w * Rrx
        shelf = pcx >= C.x_shelf
        on_shelf[j] = shelf
        dl = -pcy + (C.y_shelf if shelf else 0.0)               # (4-9), (4-10)
        dld = -vcy
        delta[j], ddelta[j] = dl, dld
        if not dl > 0.0:
            continue
        arg = a * dld
        clipped = arg > EXP_CLIP
        E = math.exp(EXP_CLIP if clipped else arg)
        fccm = k * E * dl ** n                                  # (2-35)
        lN = fccm + C.D * dld                                   # departure: ground damping D
        if lN <= 0.0:
            continue
        phi_raw = kw * vcx
        phi = 1.0 if phi_raw > 1.0 else (-1.0 if phi_raw < -1.0 else phi_raw)
        lT = lN * mu * phi                                      # (2-36)
        lam_N[j], lam_T[j] = lN, lT
        Fx -= lT                                                # ^A lambda_c = [-lambda_T, lambda_N], (4-8)
        Fy += lN
        tau += Rrx * lN + Rry * lT                              # (R p_c) x ^A lambda_c
        if want_jac:
            g_dl = np.zeros(NX)
            g_dl[[1, 2]] = (-1.0, -Rrx)
            g_dld = np.zeros(NX)
            g_dld[[8, 9, 2]] = (-1.0, -Rrx, w * Rry)
            g_vcx = np.zeros(NX)
            g_vcx[[7, 9, 2]] = (1.0, -Rry, -w * Rrx)
            g_lN = (k * E * n * dl ** (n - 1.0)) * g_dl + C.D * g_dld
            if not clipped:
                g_lN += (fccm * a) * g_dld
            g_lT = (mu * phi) * g_lN
            if -1.0 < phi_raw < 1.0:
                g_lT += (lN * mu * kw) * g_vcx
            dF[0] -= g_lT
            dF[1] += g_lN
            dF[2] += Rrx * g_lN + Rry * g_lT
            dF[2, 2] += -Rry * lN + Rrx * lT

    # ---- accelerations, (4-2)
    if u is None:
        u1x = u1y = u2x = u2y = 0.0
    else:
        u1x, u1y, u2x, u2y = u
    b, g = C.b, C.g
    qdd = [
        Fx / C.m_b,
        Fy / C.m_b - g,
        tau / C.I_b,
        (u1x + F_ee[0] - b * vx1) / C.m_1,
        (u1y + F_ee[1] - b * vy1) / C.m_1 - g,
        (u2x + F_ee[2] - b * vx2) / C.m_2,
        (u2y + F_ee[3] - b * vy2) / C.m_2 - g,
    ]
    dqdd = None
    if want_jac:
        dqdd = np.zeros((NQ, NX))
        dqdd[0] = dF[0] / C.m_b
        dqdd[1] = dF[1] / C.m_b
        dqdd[2] = dF[2] / C.I_b
        for r, m, iv in ((0, C.m_1, 10), (1, C.m_1, 11), (2, C.m_2, 12), (3, C.m_2, 13)):
            row = dFee[r].copy()
            row[iv] -= b
            dqdd[3 + r] = row / m
    return qdd, lam_N, lam_T, (delta, ddelta, on_shelf), dqdd


def _side_push(sig: float, dx, dy, dvx, dvy, c, s, w, C: _Consts):
    """:func:`_eval`'s contact of one end effector with its box side, the same operations: (R_AB ^B lambda_z
    (2), its torque about the box centre), or None when it does not touch. ``dx, dy``, ``dvx, dvy``: the
    effector's position and velocity relative to the box centre (world frame); ``sig`` +1 for EE 1
    (4-6), -1 for EE 2 (4-7)."""
    rbx, rby = c * dx + s * dy, -s * dx + c * dy                    # ^B p_z, (4-11)
    dl = sig * rbx + C.hw
    if not (dl > 0.0 and -C.hh <= rby <= C.hh):
        return None
    ex, ey = c * dvx + s * dvy, -s * dvx + c * dvy
    vbx, vby = ex + w * rby, ey - w * rbx                           # ^B pd_z
    arg = C.a * (sig * vbx)
    lN = C.k * math.exp(EXP_CLIP if arg > EXP_CLIP else arg) * dl ** C.n    # (2-35), (4-4)
    phi = C.kw * vby                                                # (2-36), (4-5)
    phi = 1.0 if phi > 1.0 else (-1.0 if phi < -1.0 else phi)
    lT = lN * C.mu * phi
    Blx = sig * lN                                                  # (4-3)
    return c * Blx - s * lT, s * Blx + c * lT, rbx * lT - rby * Blx


def _qdd(xs: list, u, C: _Consts) -> list:
    """The accelerations of (4-2) alone, the integrator's right-hand side: :func:`_eval`'s ``qdd`` with the
    same operations in the same order (the same bits; ``tests/test_ode.py`` checks it), written out for the
    two end effectors and the two corners without the forces, indentations and Jacobian that ``_eval`` also
    returns. ``xs``: the state as a list of 14 floats; ``u``: 4 floats or None."""
    xb, yb, th, x1, y1, x2, y2, vxb, vyb, w, vx1, vy1, vx2, vy2 = xs
    c, s = math.cos(th), math.sin(th)
    k, a, n, mu, kw, hw, hh = C.k, C.a, C.n, C.mu, C.kw, C.hw, C.hh
    Fx = Fy = tau = 0.0
    F0 = F1 = F2 = F3 = 0.0
    # the end effectors on the box's sides: (4-3), (4-5), (4-6) for EE 1 (sig +1), (4-7) for EE 2 (sig -1)
    side = _side_push(1.0, x1 - xb, y1 - yb, vx1 - vxb, vy1 - vyb, c, s, w, C)
    if side is not None:
        fx, fy, dtau = side
        Fx += fx
        Fy += fy
        tau += dtau
        F0 -= fx
        F1 -= fy
    side = _side_push(-1.0, x2 - xb, y2 - yb, vx2 - vxb, vy2 - vyb, c, s, w, C)
    if side is not None:
        fx, fy, dtau = side
        Fx += fx
        Fy += fy
        tau += dtau
        F2 -= fx
        F3 -= fy
    # bottom corners p_3, p_4 on the floor or the shelf: (4-8), (4-9), (4-10)
    ry = -hh
    for rx in (-hw, hw):
        Rrx, Rry = c * rx - s * ry, s * rx + c * ry
        pcx = xb + Rrx
        dl = -(yb + Rry) + (C.y_shelf if pcx >= C.x_shelf else 0.0)
        if not dl > 0.0:
            continue
        dld = -(vyb + w * Rrx)
        arg = a * dld
        lN = k * math.exp(EXP_CLIP if arg > EXP_CLIP else arg) * dl ** n + C.D * dld   # (2-35) + ground damping
        if lN <= 0.0:
            continue
        phi = kw * (vxb - w * Rry)
        phi = 1.0 if phi > 1.0 else (-1.0 if phi < -1.0 else phi)
        lT = lN * mu * phi
        Fx -= lT
        Fy += lN
        tau += Rrx * lN + Rry * lT
    u1x, u1y, u2x, u2y = (0.0, 0.0, 0.0, 0.0) if u is None else u
    b, g = C.b, C.g
    return [Fx / C.m_b, Fy / C.m_b - g, tau / C.I_b,
            (u1x + F0 - b * vx1) / C.m_1, (u1y + F1 - b * vy1) / C.m_1 - g,
            (u2x + F2 - b * vx2) / C.m_2, (u2y + F3 - b * vy2) / C.m_2 - g]


def _rhs_fast(x: np.ndarray, u, C: _Consts) -> np.ndarray:
    """xdot = [qd, qdd], shape (14,). Raises _NonFinite on NaN/Inf."""
    xs = x.tolist()
    try:
        qdd = _qdd(xs, u, C)
    except (ValueError, OverflowError) as e:    # math.cos(inf), float overflow
        raise _NonFinite(str(e)) from e
    if not math.isfinite(math.fsum(qdd)) or not math.isfinite(math.fsum(xs)):
        raise _NonFinite("non-finite state or acceleration")
    return np.array(xs[NQ:] + qdd)


def _jac_fast(x: np.ndarray, C: _Consts) -> np.ndarray:
    """d xdot / d x, shape (14, 14); independent of t and u."""
    try:
        dqdd = _eval(x, None, C, True)[4]
    except (ValueError, OverflowError) as e:
        raise _NonFinite(str(e)) from e
    J = np.zeros((NX, NX))
    J[:NQ, NQ:] = np.eye(NQ)
    J[NQ:] = dqdd
    if not np.isfinite(J).all():
        raise _NonFinite("non-finite Jacobian")
    return J


def _as_x(x) -> np.ndarray:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (NX,):
        raise ValueError(f"state x must have shape ({NX},), got {x.shape}")
    return x


def rhs(t: float, x: np.ndarray, u: np.ndarray, params: Params) -> np.ndarray:
    """Right-hand side of (4-2): ``xdot = [qd, qdd]``.

    Args:
        t: time [s] (unused; the model is autonomous).
        x: state ``[q, qd]``, shape (14,) [m, rad, m/s, rad/s].
        u: input ``[u_1x, u_1y, u_2x, u_2y]``, shape (4,) [N].
        params: model and departure parameters.

    Returns:
        xdot, shape (14,). This pure function raises nothing on NaN/Inf: a
        non-finite x or u gives a non-finite xdot.
    """
    x = _as_x(x)
    u = [float(v) for v in np.asarray(u, dtype=float).reshape(NU)]
    try:
        qdd = _eval(x, u, _Consts(params), False)[0]
    except (ValueError, OverflowError):      # math.cos(inf)
        qdd = [math.nan] * NQ
    return np.concatenate([x[NQ:], np.asarray(qdd, dtype=float)])


def jacobian(t: float, x: np.ndarray, params: Params) -> np.ndarray:
    """Analytic Jacobian ``d xdot / d x`` of :func:`rhs`, shape (14, 14).

    Exact away from the model's switching surfaces (contact onset, the edge of
    the friction law's linear zone, the shelf edge). Independent of t and u.
    """
    return _jac_fast(_as_x(x), _Consts(params))


def ode_forces(q: np.ndarray, qd: np.ndarray, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Contact forces of the model at (q, qd).

    Args:
        q, qd: shape (7,) each.
        params: parameters.

    Returns:
        lambda_N, lambda_T: shape (4,) each [N], indexed as
        :data:`impact_lfd.state.CONTACT_NAMES`, conventions of
        :class:`impact_lfd.state.Contacts` ((4-3), (4-8)).
    """
    x = np.concatenate([np.asarray(q, dtype=float).reshape(NQ), np.asarray(qd, dtype=float).reshape(NQ)])
    _, lN, lT, _, _ = _eval(x, None, _Consts(params), False)
    return np.array(lN), np.array(lT)


def energy(q: np.ndarray, qd: np.ndarray, params: Params) -> float:
    """Mechanical energy [J]: kinetic + gravitational + contact-spring energy.

    The spring energy of (2-35) with c_ccm = 0 is ``k delta^(n+1) / (n+1)`` per
    active contact (``k delta^2 / 2`` for n = 1). The work of u is not included.
    """
    m = params.model
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    kin = 0.5 * (m.m_b * (qd[0] ** 2 + qd[1] ** 2) + m.I_b * qd[2] ** 2
                 + m.m_1 * (qd[3] ** 2 + qd[4] ** 2) + m.m_2 * (qd[5] ** 2 + qd[6] ** 2))
    pot = m.g * (m.m_b * q[1] + m.m_1 * q[4] + m.m_2 * q[6])
    x = np.concatenate([q, qd])
    delta = np.array(_eval(x, None, _Consts(params), False)[3][0])
    pb = kinematics.ee_in_box(q)
    active = delta > 0
    active[:2] &= np.abs(pb[:, 1]) <= m.h_b / 2
    spring = float(np.sum(m.k_ccm * delta[active] ** (m.n_ccm + 1) / (m.n_ccm + 1)))
    return float(kin + pot + spring)


# --------------------------------------------------------------------------
# the plant


class _Radau(Radau):
    """scipy's ``Radau`` with its dense LU factorisations done by LAPACK's ``getrf`` / ``getrs`` directly.

    ``scipy.linalg.lu_factor`` / ``lu_solve`` call the same two routines, after
    a finiteness check and, since scipy 1.15, an array-API and batching wrapper
    that costs ~40 us a call: here, ~54 000 solves per execution. The results
    are the same bits (the golden logs hold the ODE executions); a singular
    iteration matrix raises, where ``lu_factor`` warns (the step would fail).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        from scipy.sparse import issparse

        if issparse(self.J):                        # the plant's Jacobian is dense; keep scipy's splu path
            return
        getrf = {"f": lapack.dgetrf, "c": lapack.zgetrf}
        getrs = {"f": lapack.dgetrs, "c": lapack.zgetrs}

        def lu(A):
            self.nlu += 1
            lu_, piv, info = getrf[A.dtype.kind](A, overwrite_a=True)
            if info != 0:
                raise np.linalg.LinAlgError(f"Radau: getrf info {info} (singular iteration matrix)")
            return lu_, piv

        def solve_lu(LU, b):
            x, info = getrs[LU[0].dtype.kind](LU[0], LU[1], b, overwrite_b=True)
            if info != 0:
                raise np.linalg.LinAlgError(f"Radau: getrs info {info}")
            return x

        self.lu, self.solve_lu = lu, solve_lu


def _rms(x: np.ndarray):
    """scipy's ``norm`` (the RMS norm, np.linalg.norm(x) / sqrt(size)) as np.linalg.norm computes it for a
    real array: sqrt(x . x) over the flattened array."""
    v = x.ravel()
    return np.sqrt(v.dot(v)) / x.size ** 0.5


def _radau_step(S) -> tuple[bool, str | None]:
    """One step of scipy's ``Radau._step_impl`` (scipy 1.17, BSD-3-Clause, (c) the SciPy developers) on
    the solver ``S``, with the same operations in the same order: only the calls around them are shorter
    (the plant's right-hand side and Jacobian without scipy's wrappers, the RMS norm and the dense output
    inline). ``tests/test_ode.py`` integrates through impacts with it and with scipy's own step side by
    side (restart vs solve_ivp) and checks every bit, and the golden logs hold the ODE executions."""
    t, y, f = S.t, S.y, S.f
    max_step, atol, rtol = S.max_step, S.atol, S.rtol
    direction = S.direction
    min_step = 10 * np.abs(np.nextafter(t, direction * np.inf) - t)
    if S.h_abs > max_step:
        h_abs, h_abs_old, error_norm_old = max_step, None, None
    elif S.h_abs < min_step:
        h_abs, h_abs_old, error_norm_old = min_step, None, None
    else:
        h_abs, h_abs_old, error_norm_old = S.h_abs, S.h_abs_old, S.error_norm_old
    J, LU_real, LU_complex = S.J, S.LU_real, S.LU_complex
    current_jac = S.current_jac
    rhs, lu, solve_lu, I = S._rhs, S.lu, S.solve_lu, S.I
    rejected = False
    step_accepted = False
    message = None
    while not step_accepted:
        if h_abs < min_step:
            return False, S.TOO_SMALL_STEP
        h = h_abs * direction
        t_new = t + h
        if direction * (t_new - S.t_bound) > 0:
            t_new = S.t_bound
        h = t_new - t
        h_abs = np.abs(h)
        if S.sol is None:
            Z0 = np.zeros((3, y.shape[0]))
        else:                                   # RadauDenseOutput(t + h C).T - y
            t_old, h_d, y_old, Q = S.sol
            x = (t + h * _sr.C - t_old) / h_d
            p = np.empty((3, 3))
            p[0] = x
            p[1] = p[0] * x
            p[2] = p[1] * x
            yd = np.dot(Q, p)
            yd += y_old[:, None]
            Z0 = yd.T - y
        scale = atol + np.abs(y) * rtol
        converged = False
        while not converged:
            if LU_real is None or LU_complex is None:
                LU_real = lu(_sr.MU_REAL / h * I - J)
                LU_complex = lu(_sr.MU_COMPLEX / h * I - J)
            converged, n_iter, Z, rate = _collocation(rhs, t, y, h, Z0, scale, S.newton_tol, LU_real, LU_complex,
                                                      solve_lu)
            if not converged:
                if current_jac:
                    break
                J = S._jac_direct(t, y)
                current_jac = True
                LU_real = None
                LU_complex = None
        if not converged:
            h_abs *= 0.5
            LU_real = None
            LU_complex = None
            continue
        y_new = y + Z[-1]
        ZE = Z.T.dot(_sr.E) / h
        error = solve_lu(LU_real, f + ZE)
        scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
        error_norm = _rms(error / scale)
        safety = 0.9 * (2 * _sr.NEWTON_MAXITER + 1) / (2 * _sr.NEWTON_MAXITER + n_iter)
        if rejected and error_norm > 1:
            error = solve_lu(LU_real, rhs(t, y + error) + ZE)
            error_norm = _rms(error / scale)
        if error_norm > 1:
            factor = _sr.predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
            h_abs *= max(_sr.MIN_FACTOR, safety * factor)
            LU_real = None
            LU_complex = None
            rejected = True
        else:
            step_accepted = True
    recompute_jac = n_iter > 2 and rate > 1e-3
    factor = _sr.predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
    factor = min(_sr.MAX_FACTOR, safety * factor)
    if not recompute_jac and factor < 1.2:
        factor = 1
    else:
        LU_real = None
        LU_complex = None
    f_new = rhs(t_new, y_new)
    if recompute_jac:
        J = S._jac_direct(t_new, y_new)
        current_jac = True
    else:
        current_jac = False
    S.h_abs_old = S.h_abs
    S.error_norm_old = error_norm
    S.h_abs = h_abs * factor
    S.y_old = y
    S.t = t_new
    S.y = y_new
    S.f = f_new
    S.Z = Z
    S.LU_real = LU_real
    S.LU_complex = LU_complex
    S.current_jac = current_jac
    S.J = J
    S.t_old = t
    S.sol = (t, t_new - t, y, np.dot(Z.T, _sr.P))          # RadauDenseOutput(t_old, t, y_old, Q)
    return step_accepted, message


def _collocation(rhs, t, y, h, Z0, scale, tol, LU_real, LU_complex, solve_lu):
    """scipy's ``radau.solve_collocation_system`` (scipy 1.17), the same operations in the same order."""
    n = y.shape[0]
    M_real = _sr.MU_REAL / h
    M_complex = _sr.MU_COMPLEX / h
    W = _sr.TI.dot(Z0)
    Z = Z0
    F = np.empty((3, n))
    ch = h * _sr.C
    dW_norm_old = None
    dW = np.empty_like(W)
    converged = False
    rate = None
    for k in range(_sr.NEWTON_MAXITER):
        for i in range(3):
            F[i] = rhs(t + ch[i], y + Z[i])
        if not np.all(np.isfinite(F)):
            break
        f_real = F.T.dot(_sr.TI_REAL) - M_real * W[0]
        f_complex = F.T.dot(_sr.TI_COMPLEX) - M_complex * (W[1] + 1j * W[2])
        dW_real = solve_lu(LU_real, f_real)
        dW_complex = solve_lu(LU_complex, f_complex)
        dW[0] = dW_real
        dW[1] = dW_complex.real
        dW[2] = dW_complex.imag
        dW_norm = _rms(dW / scale)
        if dW_norm_old is not None:
            rate = dW_norm / dW_norm_old
        if (rate is not None and (rate >= 1 or rate ** (_sr.NEWTON_MAXITER - k) / (1 - rate) * dW_norm > tol)):
            break
        W += dW
        Z = _sr.T.dot(W)
        if dW_norm == 0 or rate is not None and rate / (1 - rate) * dW_norm < tol:
            converged = True
            break
        dW_norm_old = dW_norm
    return converged, k + 1, Z, rate


class _PeriodRadau(_Radau):
    """:class:`_Radau` restarted at each control period instead of built anew (``solve_ivp`` builds one).

    :meth:`restart` puts the solver in exactly the state that ``solve_ivp(fun, (t0, t_bound), y0,
    method=_Radau, first_step=first_step, ...)`` starts its integration from: f and the Jacobian at
    (t0, y0), no step-size history, no dense output, no LU factors (the same bits: the golden logs hold
    the ODE executions, and ``tests/test_ode.py`` runs both paths side by side). What it saves is the
    per-period set-up: the argument and tolerance checks, the wrappers and the identity matrix. Its step
    is :func:`_radau_step`, scipy's with the same operations and shorter calls (scipy's own where
    scipy's private Radau module is not as expected).
    """

    def __init__(self, fun, *args, jac=None, **kwargs):
        super().__init__(fun, *args, jac=jac, **kwargs)
        # the plant's own functions, without scipy's counting and conversion wrappers (they return
        # float arrays, which the wrappers pass through unchanged)
        self._rhs, self._jac_direct = fun, jac

    def _step_impl(self):
        return _radau_step(self) if _PORTED else super()._step_impl()

    def restart(self, t0: float, y0: np.ndarray, t_bound: float, first_step: float) -> None:
        if not np.isfinite(y0).all():
            raise ValueError("All components of the initial state `y0` must be finite.")
        if first_step <= 0 or first_step > np.abs(t_bound - t0):     # scipy's validate_first_step
            raise ValueError(f"`first_step` {first_step} must be positive and within the interval")
        # OdeSolver.__init__
        self.t_old = None
        self.t = t0
        self.y = y0
        self.t_bound = t_bound
        self.direction = np.sign(t_bound - t0) if t_bound != t0 else 1
        self.status = "running"
        # Radau.__init__
        self.y_old = None
        self.f = self.fun(t0, y0)
        self.h_abs = first_step
        self.h_abs_old = None
        self.error_norm_old = None
        self.sol = None
        self.J = self.jac(t0, y0)
        self.current_jac = True
        self.LU_real = None
        self.LU_complex = None
        self.Z = None


class OdePlant(Plant):
    """The thesis's ODE model (4-2) as a :class:`impact_lfd.state.Plant`.

    Args:
        params: parameters (default ``Params()``, i.e. stabilized departures).
        persistent: keep one Radau solver across control periods (~5-10 %
            faster, relies on scipy internals); False (default): one
            ``solve_ivp`` call per period. Only Radau supports
            persistence; BDF/LSODA always use ``solve_ivp``.

    Attributes:
        params: the parameters; name: ``"ode"``; stats: counters of rhs and
        Jacobian evaluations and solver steps.
    """

    name = "ode"

    def __init__(self, params: Params | None = None, *, persistent: bool = False):
        self.params = params if params is not None else Params()
        self._C = _Consts(self.params)
        sim = self.params.sim
        self.persistent = bool(persistent) and sim.ode_method == "Radau"
        # tolerances, see module docstring
        omega_c = math.sqrt(self.params.model.k_ccm / min(self.params.model.m_b, self.params.model.m_1,
                                                           self.params.model.m_2))
        self._atol = np.concatenate([np.full(NQ, sim.ode_atol), np.full(NQ, sim.ode_atol * omega_c)])
        self._x: np.ndarray | None = None
        self._t = 0.0
        self._u = [0.0, 0.0, 0.0, 0.0]
        self._box_acc: np.ndarray | None = None     # f_box / diag(m_b, m_b, I_b) of the current step
        mp = self.params.model
        self._box_inv_mass = 1.0 / np.array([mp.m_b, mp.m_b, mp.I_b])
        self._solver: Radau | None = None
        self._h_last: float | None = None
        #: one solver restarted per control period (False: a solve_ivp call per period, the same bits)
        self._restart = True
        self._period: _PeriodRadau | None = None
        self.stats = {"nfev": 0, "njev": 0, "nsteps": 0}

    # ---- Plant interface
    def reset(self, state: State) -> None:
        """Set the state (q, qd shape (7,), t [s]); drops the integrator's history."""
        q = np.asarray(state.q, dtype=float).reshape(NQ)
        qd = np.asarray(state.qd, dtype=float).reshape(NQ)
        x = np.concatenate([q, qd])
        t = float(state.t)
        if not (np.isfinite(x).all() and math.isfinite(t)):
            raise SimulationDiverged("OdePlant.reset: state has NaN/Inf; give a finite q, qd, t",
                                     t=t, q=q, qd=qd)
        self._x = x
        self._t = t
        self._solver = None
        self._period = None
        self._h_last = None

    def sample_times(self, t: float, n: int) -> list[float]:
        """:meth:`Plant.sample_times`: :meth:`step` advances its clock by ``sim.dt``."""
        return clock_times(t, n, self.params.sim.dt)

    @property
    def state(self) -> State:
        x = self._require()
        return State(x[:NQ].copy(), x[NQ:].copy(), self._t)

    def step(self, u: np.ndarray, f_box: np.ndarray | None = None) -> None:
        """Advance ``params.sim.dt`` with ``u = [u_1x, u_1y, u_2x, u_2y]`` [N] held constant.

        ``f_box`` [N, N, N m], if given, is an external generalized force on
        [x_b, y_b, theta_b], added to (4-2) as M_b^-1 f_box (the box's mass
        matrix is diagonal in these coordinates); it leaves the Jacobian unchanged.
        """
        x = self._require()
        u_arr = check_input(u, self._t, x[:NQ].copy(), x[NQ:].copy())
        self._u = u_arr.tolist()
        self._box_acc = None if f_box is None else check_box_force(f_box, self._t) * self._box_inv_mass
        t1 = self._t + self.params.sim.dt
        try:
            with np.errstate(all="ignore"):   # overflow is reported as SimulationDiverged below
                if self.persistent:
                    y = self._step_persistent(t1)
                else:
                    y = self._step_ivp(t1)
        except _NonFinite as e:
            self._solver = self._period = None
            raise SimulationDiverged(f"OdePlant: NaN/Inf in the model ({e})",
                                     t=self._t, q=x[:NQ].copy(), qd=x[NQ:].copy()) from None
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            # e.g. scipy's lu_factor refusing an overflowed iteration matrix
            self._solver = self._period = None
            raise SimulationDiverged(f"OdePlant: the integrator broke down ({type(e).__name__}: {e})",
                                     t=self._t, q=x[:NQ].copy(), qd=x[NQ:].copy()) from e
        if not np.isfinite(y).all():
            self._solver = self._period = None
            raise SimulationDiverged("OdePlant: the state became NaN/Inf",
                                     t=self._t, q=x[:NQ].copy(), qd=x[NQ:].copy())
        self._x = y
        self._t = t1

    def contacts(self) -> Contacts:
        """Contact readout at the current state (thesis frames and signs, see Contacts)."""
        x = self._require()
        q, qd = x[:NQ], x[NQ:]
        delta, delta_dot, on_shelf = kinematics.indentations(q, qd, self.params.model)
        lN, lT = self.forces(q, qd)
        return Contacts(delta=delta, delta_dot=delta_dot, lambda_N=lN, lambda_T=lT, on_shelf=on_shelf,
                        ee_alongside=kinematics.ee_alongside(q, self.params.model))

    def forces(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contact forces lambda_N (4,), lambda_T (4,) [N] at (q, qd); see :func:`ode_forces`."""
        x = np.concatenate([np.asarray(q, dtype=float).reshape(NQ), np.asarray(qd, dtype=float).reshape(NQ)])
        _, lN, lT, _, _ = _eval(x, None, self._C, False)
        return np.array(lN), np.array(lT)

    # ---- internals
    def _require(self) -> np.ndarray:
        if self._x is None:
            raise RuntimeError("OdePlant: call reset(state) before using the plant")
        return self._x

    def _fun(self, t: float, y: np.ndarray) -> np.ndarray:
        self.stats["nfev"] += 1
        out = _rhs_fast(y, self._u, self._C)
        if self._box_acc is not None:
            out[NQ:NQ + 3] += self._box_acc
        return out

    def _jac(self, t: float, y: np.ndarray) -> np.ndarray:
        self.stats["njev"] += 1
        return _jac_fast(y, self._C)

    def _step_ivp(self, t1: float) -> np.ndarray:
        sim = self.params.sim
        first = None if self._h_last is None else min(self._h_last, sim.dt, sim.ode_max_step)
        if sim.ode_method == "Radau" and self._restart:
            return self._step_period(t1, first)
        method = _Radau if sim.ode_method == "Radau" else sim.ode_method
        sol = solve_ivp(self._fun, (self._t, t1), self._x, method=method, rtol=sim.ode_rtol,
                        atol=self._atol, max_step=sim.ode_max_step, first_step=first, jac=self._jac)
        if sol.status != 0:
            raise SimulationDiverged(f"OdePlant: {sim.ode_method} failed: {sol.message}", t=self._t,
                                     q=self._x[:NQ].copy(), qd=self._x[NQ:].copy())
        self.stats["nsteps"] += sol.t.size - 1
        if sol.t.size >= 2:
            self._h_last = float(np.max(np.diff(sol.t)))
        return np.array(sol.y[:, -1])

    def _step_period(self, t1: float, first: float | None) -> np.ndarray:
        """One control period as ``solve_ivp`` integrates it (a fresh Radau from (t, x) with ``first``),
        on one :class:`_PeriodRadau` restarted at each period; the first period builds it (and lets
        Radau choose its initial step, as ``solve_ivp`` does without ``first_step``)."""
        sim = self.params.sim
        S = self._period
        if S is None or first is None:
            S = self._period = _PeriodRadau(self._fun, self._t, self._x, t1, max_step=sim.ode_max_step,
                                            rtol=sim.ode_rtol, atol=self._atol, jac=self._jac, first_step=first)
        else:
            S.restart(self._t, self._x, t1, first)
        t_prev, h_max, n = S.t, 0.0, 0
        while S.status == "running":
            msg = S.step()
            if S.status == "failed":
                self._period = None
                raise SimulationDiverged(f"OdePlant: {sim.ode_method} failed: {msg}", t=self._t,
                                         q=self._x[:NQ].copy(), qd=self._x[NQ:].copy())
            h = S.t - t_prev
            t_prev = S.t
            if n == 0 or h > h_max:
                h_max = h
            n += 1
        self.stats["nsteps"] += n
        if n:
            self._h_last = float(h_max)
        return np.array(S.y)

    def _step_persistent(self, t1: float) -> np.ndarray:
        sim = self.params.sim
        S = self._solver
        if S is None:
            S = _Radau(self._fun, self._t, self._x, t1, max_step=sim.ode_max_step, rtol=sim.ode_rtol,
                      atol=self._atol, jac=self._jac)
            self._solver = S
        else:
            # New control period: u changed, so refresh the cached f(t, y) that Radau's error
            # estimate uses; Jacobian and LU factors stay valid (J does not depend on u).
            S.t_bound = t1
            S.status = "running"
            S.f = S.fun(S.t, S.y)
            S.sol = None                      # no extrapolation across the input jump
        while S.status == "running":
            h_try = S.h_abs
            msg = S.step()
            self.stats["nsteps"] += 1
            if S.status == "finished" and S.h_abs < h_try:
                # the last step was cut short to land on t1; do not let that shrink the next one
                S.h_abs = h_try
            if S.status == "failed":
                self._solver = None
                raise SimulationDiverged(f"OdePlant: Radau failed: {msg}", t=float(S.t),
                                         q=self._x[:NQ].copy(), qd=self._x[NQ:].copy())
        return np.array(S.y)
