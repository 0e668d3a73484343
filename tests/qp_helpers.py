"""Build and solve one mode QP of the control core at a given state (for tests)."""

from __future__ import annotations

import numpy as np

from impact_lfd.control import PlanarModel, QPWorkspace, build_qp, free_motion_qp, lifting_qp, make_solver


def free_qp(q, qd, ref_pos, ref_vel, ref_acc, params, t: float = 0.0):
    """(mode_qp, ctx, workspace) of the free-motion QP (4-12, 4-13) at (q, qd), built."""
    robot = PlanarModel(params)
    ctx = robot.new_context()
    robot.update(ctx, t, np.asarray(q, float), np.asarray(qd, float))
    mq = free_motion_qp(params, robot)
    mq.task("ee_position").set_target(np.asarray(ref_pos, float), np.asarray(ref_vel, float),
                                      np.asarray(ref_acc, float))
    ws = QPWorkspace(mq)
    build_qp(mq, ctx, ws)
    return mq, ctx, ws


def lift_qp(q, qd, ref_pos, ref_vel, ref_acc, lam_ref, params, *, t: float, t_grasp: float, extra=(),
            r_grasp=None):
    """(mode_qp, ctx, workspace) of the lifting QP (4-17..4-22) at (q, qd), built.

    ``r_grasp``: the loop points fixed at the grasp (``departures.loop_point = "grasp"``); default the
    points at q, as at a run's first lifting step.
    """
    robot = PlanarModel(params)
    ctx = robot.new_context()
    if r_grasp is not None:
        ctx.r_grasp = np.asarray(r_grasp, dtype=float)
    robot.update(ctx, t, np.asarray(q, float), np.asarray(qd, float))
    ctx.set_grasp(t_grasp)
    mq = lifting_qp(params, robot)
    if extra:
        from impact_lfd.control import ModeQP

        mq = ModeQP(mq.name, mq.layout, list(mq.tasks.values()), mq.equalities + mq.inequalities + list(extra),
                    mq.w_reg)
    mq.task("box_pose").set_target(np.asarray(ref_pos, float), np.asarray(ref_vel, float),
                                   np.asarray(ref_acc, float))
    mq.task("normal_force").set_target(lam_ref)
    ws = QPWorkspace(mq)
    build_qp(mq, ctx, ws)
    return mq, ctx, ws


def solve(ws, ctx=None, solver: str = "piqp", **kw) -> np.ndarray:
    return make_solver(solver, **kw).solve(ws, ctx)
