"""``impact-lfd bench --task dual_panda``: the cost of the lifting control step of the dual-Panda task.

Runs the scripted grasp-and-lift once (its controller steps are timed live),
then replays recorded lifting states and times the parts of a step
separately: the context (state, ``mj_fullM``, bias, Jacobians and their
derivatives, the contact Jacobians), the QP build, the QP solve (DAQP and
piqp), and the plant's period (``mj_step`` substeps and the contact readout).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from impact_lfd.control.modeqp import QPWorkspace, build_qp
from impact_lfd.control.solvers import make_solver
from impact_lfd.dual_panda.control import LIFT, lifting_qp
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.plant import DualPandaPlant
from impact_lfd.dual_panda.robot import PandaRobot
from impact_lfd.dual_panda.scripted import run_scripted
from impact_lfd.state import State

__all__ = ["bench_dual_panda"]


def _median_us(f, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def bench_dual_panda(params: DualPandaParams | None = None, solver: str | None = None, quick: bool = False,
                     progress=None) -> dict[str, Any]:
    p = params or DualPandaParams()
    solver = solver or p.controller.qp_solver
    say = progress or (lambda s: None)
    say(f"scripted grasp-and-lift ({solver})")
    t0 = time.perf_counter()
    run = run_scripted(p, solver=solver)
    wall = time.perf_counter() - t0
    lift = np.flatnonzero(run.mode == LIFT)
    plant = DualPandaPlant(p)
    robot = PandaRobot(p, plant.model)
    ctx = robot.new_context()
    qp = lifting_qp(p, robot)
    qp.task("posture").set_target(run.q[0, 7:])
    samples = lift[:: max(1, len(lift) // (20 if quick else 100))]
    reps = 5 if quick else 20
    parts: dict[str, list[float]] = {"context": [], "qp_build": [], "physics": [], "readout": []}
    solve: dict[str, list[float]] = {s: [] for s in dict.fromkeys([solver, "daqp", "piqp"])}
    wss = {s: QPWorkspace(qp) for s in solve}
    solvers = {s: make_solver(s) for s in solve}
    say(f"replaying {len(samples)} lifting states x {reps}")
    for i in samples:
        q, qd, t = run.q[i], run.qd[i], float(run.t[i])

        def context(q=q, qd=qd, t=t):
            robot.update(ctx, t, q, qd)
            ctx.grasp_terms()

        parts["context"].append(_median_us(context, reps))
        ctx.set_grasp(run.t_grasp)
        ctx.u_prev[...] = run.u[i - 1]
        qp.task("box_pose").set_target(run.q[i, :3], np.eye(3))
        qp.task("normal_force").set_target(p.controller.lambda_ref)
        ws0 = wss[solver]
        parts["qp_build"].append(_median_us(lambda ws0=ws0: build_qp(qp, ctx, ws0), reps))
        for s in solve:
            build_qp(qp, ctx, wss[s])
            solve[s].append(_median_us(lambda s=s: solvers[s].solve(wss[s], ctx, LIFT), reps))

        def physics(q=q, qd=qd, t=t, u=run.u[i]):
            plant.reset(State(q, qd, t))
            t1 = time.perf_counter()
            plant.step(u)
            return time.perf_counter() - t1

        parts["physics"].append(1e6 * float(np.median([physics() for _ in range(reps)])))
        parts["readout"].append(_median_us(plant.contacts, reps))
    res: dict[str, Any] = {
        "task": "dual_panda", "solver": solver, "n_lift_states": int(len(samples)),
        "lift_step_ms_median": run.metrics["lift_step_ms_median"],
        "step_ms_median": run.metrics["step_ms_median"],
        "parts_us_median": {k: float(np.median(v)) for k, v in parts.items()},
        "lift_solve_us_median": {k: float(np.median(v)) for k, v in solve.items()},
        "rollout_s": wall, "rollout_simulated_s": float(run.t[-1] + p.sim.dt),
        "metrics": run.metrics,
    }
    return res
