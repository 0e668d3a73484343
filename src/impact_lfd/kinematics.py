"""Planar kinematics of the box and the end effectors (section 4-2).

Frames: world A (x right, y up; MuJoCo's x, z) and box frame B at the box's
CG, rotated by theta_b counter-clockwise. ``R_AB(theta)`` maps B to A; the
thesis's eq. (4-11) gives its transpose ``B_R_A``.

A point fixed on the box at body coordinates r moves as
``v = v_b + theta_dot * R_AB [-r_y, r_x]``.
"""

from __future__ import annotations

import math

import numpy as np

from impact_lfd.params import ModelParams
from impact_lfd.state import BOX_POS, EE1, EE2, NQ, THETA


def R_AB(theta: float) -> np.ndarray:
    """Rotation B -> A, shape (2, 2). Its transpose is eq. (4-11)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


#: (theta, R_AB(theta)) of the last :func:`R_AB_step` call (one tuple: replaced atomically)
_R_LAST: tuple[float, np.ndarray | None] = (math.nan, None)


def R_AB_step(theta: float) -> np.ndarray:
    """:func:`R_AB` of a scalar angle, read-only and reused while the angle stays the same.

    The control loop asks for the rotation at one angle several times a step (the contact readout, the
    loop terms of the lifting QP); the same bytes as ``R_AB(theta)``. A zero angle is never reused (the
    sign of a zero sine follows the sign of the zero).
    """
    global _R_LAST
    last = _R_LAST
    if theta == last[0] and theta != 0.0:
        return last[1]
    R = R_AB(theta)
    R.setflags(write=False)
    _R_LAST = (theta, R)
    return R


def corner_body_coords(model: ModelParams) -> np.ndarray:
    """Box-frame coordinates of the bottom corners p_3 (left), p_4 (right), shape (2, 2)."""
    w, h = model.w_b, model.h_b
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2]])


def box_point(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """World position of the box-fixed point r (B coords), shape (2,) [m]."""
    return q[BOX_POS] + R_AB(q[THETA]) @ r


def box_point_velocity(q: np.ndarray, qd: np.ndarray, r: np.ndarray) -> np.ndarray:
    """World velocity of the box-fixed point r, shape (2,) [m/s]."""
    return qd[BOX_POS] + qd[THETA] * (R_AB(q[THETA]) @ np.array([-r[1], r[0]]))


def box_point_jacobian(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Jacobian of the box-fixed point r (world coords) w.r.t. q, shape (2, 7)."""
    J = np.zeros((2, NQ))
    J[:, BOX_POS] = np.eye(2)
    J[:, THETA] = R_AB(q[THETA]) @ np.array([-r[1], r[0]])
    return J


def ee_in_box(q: np.ndarray) -> np.ndarray:
    """End-effector positions in frame B, rows ^B p_1, ^B p_2, shape (2, 2) [m]."""
    Rt = R_AB(q[THETA]).T
    o = q[BOX_POS]
    return np.stack([Rt @ (q[EE1] - o), Rt @ (q[EE2] - o)])


def ee_alongside(q: np.ndarray, model: ModelParams) -> np.ndarray:
    """Per end effector: is it level with its side of the box, shape (2,) bool?

    The indentations (4-6, 4-7) measure the distance to the side's *line*, so
    an end effector past that line above or below the box reads delta > 0
    with no contact. It is level with the side while its box-frame height
    |^B y_j| <= h_b / 2 + ee_radius (the sphere can still touch a corner).
    ``q`` may also be a stack of states, shape (N, 7): the result is then (N, 2).
    """
    q = np.asarray(q, dtype=float)
    th = q[..., THETA]
    s, c = np.sin(th)[..., None], np.cos(th)[..., None]
    dx = q[..., [EE1.start, EE2.start]] - q[..., BOX_POS.start, None]
    dy = q[..., [EE1.start + 1, EE2.start + 1]] - q[..., BOX_POS.start + 1, None]
    y_b = -s * dx + c * dy                 # second row of R_AB(theta)^T (p_j - o)
    return np.abs(y_b) <= model.h_b / 2 + model.ee_radius


def ee_in_box_velocity(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Velocities of the end effectors relative to the box, in frame B, shape (2, 2).

    ``d/dt (R^T (p - o)) = R^T (pd - od) - theta_dot * S R^T (p - o)`` with
    S = [[0, -1], [1, 0]].
    """
    Rt = R_AB(q[THETA]).T
    o, od, w = q[BOX_POS], qd[BOX_POS], qd[THETA]
    out = np.empty((2, 2))
    for k, (P, sl) in enumerate(((EE1, EE1), (EE2, EE2))):
        rb = Rt @ (q[P] - o)
        out[k] = Rt @ (qd[sl] - od) - w * np.array([-rb[1], rb[0]])
    return out


def corners_world(q: np.ndarray, model: ModelParams) -> np.ndarray:
    """World positions of the bottom corners p_3, p_4, shape (2, 2) [m]."""
    R = R_AB(q[THETA])
    return q[BOX_POS] + corner_body_coords(model) @ R.T


def corners_world_velocity(q: np.ndarray, qd: np.ndarray, model: ModelParams) -> np.ndarray:
    """World velocities of the bottom corners, shape (2, 2) [m/s]."""
    return np.stack([box_point_velocity(q, qd, r) for r in corner_body_coords(model)])


def indentations(q: np.ndarray, qd: np.ndarray, model: ModelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indentations delta_1..delta_4 (4-6, 4-7, 4-9, 4-10), their rates, and the shelf switch.

    Returns:
        delta: shape (4,) [m]; positive means contact.
        delta_dot: shape (4,) [m/s].
        on_shelf: shape (4,) bool; for the corners, True where ^A p_x >= x_shelf.
    """
    w = model.w_b
    pb = ee_in_box(q)
    vb = ee_in_box_velocity(q, qd)
    pc = corners_world(q, model)
    vc = corners_world_velocity(q, qd, model)
    on_shelf = np.array([False, False, pc[0, 0] >= model.x_shelf, pc[1, 0] >= model.x_shelf])
    delta = np.array([
        pb[0, 0] + w / 2,                                  # (4-6)
        w / 2 - pb[1, 0],                                  # (4-7)
        -pc[0, 1] + (model.y_shelf if on_shelf[2] else 0.0),  # (4-9)
        -pc[1, 1] + (model.y_shelf if on_shelf[3] else 0.0),  # (4-10)
    ])
    delta_dot = np.array([vb[0, 0], -vb[1, 0], -vc[0, 1], -vc[1, 1]])
    return delta, delta_dot, on_shelf


def contact_geometry(q, qd, model: ModelParams):
    """Scalar form of :func:`indentations` and :func:`ee_alongside` for the control loop.

    Args:
        q, qd: sequences of 7 floats (``q.tolist()``).

    Returns:
        (delta, delta_dot, on_shelf_3, on_shelf_4, alongside_1, alongside_2):
        lists of the 4 indentations (4-6, 4-7, 4-9, 4-10) [m] and their rates
        [m/s], the corners' shelf switches and the end effectors' "level with
        the side" flags. Equal to the array versions up to the rounding of a
        2 x 2 product (a few 1e-17 m).
    """
    xb, yb, th, x1, y1, x2, y2 = q
    vxb, vyb, w, vx1, vy1, vx2, vy2 = qd
    c, s = math.cos(th), math.sin(th)
    d1x, d1y, d2x, d2y = x1 - xb, y1 - yb, x2 - xb, y2 - yb
    # ^B p_z = R^T (p_z - o) and its rate R^T (pd_z - od) - theta_dot S R^T (p_z - o)
    p1x, p1y = c * d1x + s * d1y, -s * d1x + c * d1y
    p2x, p2y = c * d2x + s * d2y, -s * d2x + c * d2y
    v1x = c * (vx1 - vxb) + s * (vy1 - vyb) + w * p1y
    v2x = c * (vx2 - vxb) + s * (vy2 - vyb) + w * p2y
    hw, hh = model.w_b / 2, model.h_b / 2
    # bottom corners o + R r with r = (-+w/2, -h/2), and their world velocities
    cl_x, cl_y = xb + (-hw * c + hh * s), yb + (-hw * s - hh * c)
    cr_x, cr_y = xb + (hw * c + hh * s), yb + (hw * s - hh * c)
    vl_y = vyb + w * (-hw * c + hh * s)
    vr_y = vyb + w * (hw * c + hh * s)
    on3, on4 = cl_x >= model.x_shelf, cr_x >= model.x_shelf
    delta = [p1x + hw, hw - p2x, -cl_y + (model.y_shelf if on3 else 0.0), -cr_y + (model.y_shelf if on4 else 0.0)]
    delta_dot = [v1x, -v2x, -vl_y, -vr_y]
    lim = hh + model.ee_radius
    return delta, delta_dot, on3, on4, abs(p1y) <= lim, abs(p2y) <= lim
