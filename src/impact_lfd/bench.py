"""``impact-lfd bench``: where a control step's time goes, against the floor MuJoCo and the solver allow.

Every figure is a median over repeated runs, measured in one process so
that ratios are side by side:

* ``step_us``: per mode (free motion, lifting), the median step of an RS
  execution of ``nominal`` (``median``: only each step's total timed) and the
  medians of its parts in a run that times them (physics = ``mj_step`` x
  substeps, readout = state and contacts, reference, qp_build, qp_solve, other;
  ``median_parts_timed`` that run's step, the timing's own cost included);
* ``floor_us``: the floor, measured right after each repeat's untimed run: the
  bare ``mj_step`` x substeps on the states the rollout visited, plus the bare
  solver ``update`` + ``solve`` on the QP matrices the loop built at those
  steps (medians over the repeats); ``step_over_floor`` is the median over the
  repeats of each repeat's step / floor, so that a drift of the machine's speed
  between repeats cancels;
* ``rollout_s``: one RS execution's rollout on MuJoCo and on the ODE plant;
* ``realtime_factor_mujoco``: simulated time / wall time of the MuJoCo rollout, cold (the ProMP memo of
  :mod:`impact_lfd.promp` cleared, as for a model's first execution); ``rollout_warm_s`` and
  ``realtime_factor_mujoco_warm`` the same execution run again with the memo warm, as every later
  execution of a model in a process (a sweep worker's) runs;
* ``learn_s``: learning from the 5 demonstrations;
* ``workers``: executions per second with 1 and 2 spawned worker processes, taking turns 3 times
  (once with ``--quick``), each worker warmed up by one execution first (its imports and first calls,
  as a sweep's worker after its first run); ``speedup_2_over_1`` is the median of the repeats' own
  ratios;
* ``reproduce_no_video_s``: ``impact-lfd reproduce --no-video --no-cache`` as a
  subprocess, every stage run afresh (skipped with ``--quick``); ``reproduce_no_video_cpu_s`` the
  CPU time (user + system) of each run, its worker processes included: over the cores, the least
  wall time the run could take.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from impact_lfd.log import FREE, LIFT

MODES = {"free_motion": FREE, "lifting": LIFT}


def _median(xs) -> float:
    return float(statistics.median(xs))


def python_loop_ms(repeats: int = 5) -> float:
    """Median wall time [ms] of a fixed pure-Python loop (float arithmetic, 200 000 iterations).

    This machine's speed drifts with other tenants' load, and Python-heavy code (the loop around the
    solver) drifts more than MuJoCo's and the solver's C: the loop's time, recorded beside the step
    timing, says which phase a record was measured in.
    """
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        x = 0.0
        for i in range(200_000):
            x = x * 0.5 + i * 1e-6
        ts.append(time.perf_counter() - t0)
    return 1e3 * _median(ts)


def machine_info() -> dict[str, Any]:
    """The machine a run was made on: CPU, cores, Python, BLAS (its threads and OpenBLAS's kernels) and piqp's
    build (AVX-512 or AVX2); the last two set the last bits of a run and its speed."""
    info: dict[str, Any] = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                            "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        from threadpoolctl import threadpool_info

        pools = threadpool_info()
        info["blas"] = ", ".join(sorted({f"{p.get('internal_api')} {p.get('version')}" for p in pools}))
        info["threads"] = max((p.get("num_threads", 1) for p in pools), default=1)
        # OpenBLAS picks its kernels by the CPU ('Haswell', 'SkylakeX', ...): they round the products apart
        info["blas_core"] = ", ".join(sorted({str(p.get("architecture")) for p in pools
                                              if p.get("internal_api") == "openblas"})) or None
    except ImportError:
        info["blas"], info["threads"] = "unknown (threadpoolctl missing)", None
    from impact_lfd.control.solvers import piqp_build

    info["piqp_build"] = piqp_build()        # the AVX-512 and AVX2 builds time (and round) apart
    return info


def _model(seed: int = 0):
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.learning import fit_classical, learn
    from impact_lfd.params import Params
    from impact_lfd.pipeline import N_DEMOS

    params = Params()
    logs = generate_demos(N_DEMOS, seed, params, "mujoco", progress=False)
    t0 = time.perf_counter()
    model = learn(logs, params, provenance={"task": task_statistics(logs, params)})
    model.classical = fit_classical(logs, params)
    return params, logs, model, time.perf_counter() - t0


def _floor(log, params, controller, n_states: int = 200) -> dict[str, float]:
    """Bare ``mj_step`` x substeps and the bare solver update + solve on the QPs of consecutive logged steps.

    The QPs are rebuilt from the logged states in the loop's order, so that each solve starts from the
    previous step's solution, as in the loop; each is solved once (re-solving an unchanged problem is
    not what the loop does, and piqp may then stop at its iteration limit).
    """
    import mujoco

    from impact_lfd.control.context import PlanarModel
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.state import State

    plant = MujocoPlant(params)
    m, d = plant.model, plant.data
    robot = PlanarModel(params)
    ctx = robot.new_context()
    out = {}
    t_grasp = float(log.events["grasp_complete"])
    for key, mode in MODES.items():
        idx = np.flatnonzero(log.mode_mask(mode))[:-1][:n_states + 1]
        if idx.size < 2:
            continue
        phys, solve = [], []
        ctrl = controller
        ctrl.reset()
        task = "ee" if mode == FREE else "box"
        for j, k in enumerate(idx):
            plant.reset(State(log.q[k], log.qd[k], float(log.t[k])))
            d.ctrl[plant._act] = log.u[k]
            t0 = time.perf_counter()
            for _ in range(params.sim.mj_substeps):
                mujoco.mj_step(m, d)
            phys.append(time.perf_counter() - t0)
            robot.update(ctx, float(log.t[k]), log.q[k], log.qd[k], None)
            ws = ctrl.build(task, ctx, t_grasp)
            if j == 0:
                ctrl.solver.solve(ws)              # sets the solver up, as the loop's first step does
            else:
                solve.append(_bare_solve(ctrl.solver, ws))
        out[key] = {"physics": _median(phys) * 1e6, "solver": _median(solve) * 1e6, "states": len(solve)}
        out[key]["total"] = out[key]["physics"] + out[key]["solver"]
    return out


def _bare_solve(solver, ws) -> float:
    """Wall time of the solver's own update + solve on the built workspace (no checks, no copies)."""
    if solver.name == "piqp":
        s = ws.solver_state
        t0 = time.perf_counter()
        if ws.G is None:
            s.update(c=ws.q, A=ws.A, b=ws.b)
        else:
            s.update(c=ws.q, A=ws.A, b=ws.b, h_u=ws.h)
        s.solve()
        return time.perf_counter() - t0
    if solver.name == "daqp":
        import daqp

        C, up, lo, sense, m_in, P = solver._state(ws)
        t0 = time.perf_counter()
        if m_in:
            C[:m_in] = ws.G
            up[:m_in] = ws.h
        C[m_in:] = ws.A
        up[m_in:] = ws.b
        daqp.solve(P, ws.q, C, up, lo, sense)
        return time.perf_counter() - t0
    import qpsolvers

    prob = ws.problem()
    t0 = time.perf_counter()
    qpsolvers.solve_problem(prob, solver=solver.backend)
    return time.perf_counter() - t0


def _throughput(model_path: str, solver: str, n_jobs: int, repeats: int = 1) -> dict[str, Any]:
    """Executions per second on 1 and 2 spawned workers, the two taking turns ``repeats`` times: the
    medians, and the speed-up as the median of each repeat's own ratio (a drift of the machine's load
    between repeats cancels in it)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from impact_lfd._blas import worker_init

    rates: dict[int, list[float]] = {1: [], 2: []}
    warmed = []
    for _ in range(repeats):
        for workers in (1, 2):
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                     initializer=worker_init) as pool:
                warmed.append(_warm_up(pool, workers, (model_path, solver)) == workers)
                t0 = time.perf_counter()
                list(pool.map(_run_one, [(model_path, solver)] * n_jobs))
                rates[workers].append(n_jobs / (time.perf_counter() - t0))
    ratios = [b / a for a, b in zip(rates[1], rates[2], strict=True)]
    return {"runs_per_s_1": _median(rates[1]), "runs_per_s_2": _median(rates[2]),
            "speedup_2_over_1": _median(ratios), "speedup_repeats": ratios, "jobs": n_jobs,
            "every_worker_warmed": all(warmed)}


def _children_cpu_s() -> float | None:
    """User + system CPU time of the finished child processes (and theirs, once waited for) [s]; None where
    the platform does not say (Windows)."""
    try:
        import resource
    except ImportError:
        return None
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _warm_up(pool, workers: int, job, tries: int = 3) -> int:
    """Run one execution on every worker of ``pool`` before the timing: a worker's first execution also
    pays its imports and first calls (about half a run more on this machine), once per worker, which the
    1-worker run pays once and the 2-worker run twice in parallel; a sweep's workers pay it once in
    hundreds of runs. Each warm-up job is one execution, so that the two are taken by the two workers.
    Returns how many workers ran one."""
    pids: set[int] = set()
    for _ in range(tries):
        pids |= set(pool.map(_warm, [job] * workers))
        if len(pids) >= workers:
            break
    return len(pids)


def _warm(job) -> int:
    _run_one(job)
    return os.getpid()


def _run_one(args) -> float:
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import load_model

    path, solver = args
    t0 = time.perf_counter()
    run_execution(load_model(path), "nominal", "rs", solver=solver)
    return time.perf_counter() - t0


def bench(solver: str = "piqp", quick: bool = False, progress=None) -> dict[str, Any]:
    """Run the benchmark (see module docstring); returns the JSON-able result."""
    from impact_lfd.control.controllers import StepTimer
    from impact_lfd.execution import make_controller
    from impact_lfd.learning import learn
    from impact_lfd.rollout import rollout
    from impact_lfd.scenarios import scenario_setup

    say = progress or (lambda s: None)
    reps = 3 if quick else 7
    say("demonstrations and learning ...")
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    loop_start = python_loop_ms()
    params, logs, model, _ = _model()
    learn_s = []
    for _ in range(reps):
        t0 = time.perf_counter()
        learn(logs, params)
        learn_s.append(time.perf_counter() - t0)
    task = model.provenance["task"]
    say("step timing ...")
    setup = scenario_setup("nominal", task, model.reference(), params)
    per_mode: dict[str, list[dict[str, float]]] = {k: [] for k in MODES}
    wall = {"mujoco": [], "ode": []}
    log = None
    from impact_lfd.promp import clear_memo
    from impact_lfd.registry import PLANTS

    wall["mujoco_warm"] = []
    totals: dict[str, list[float]] = {k: [] for k in MODES}
    floors: list[dict[str, dict[str, float]]] = []
    for _ in range(reps):
        # cold: a first execution of the model, every reference evaluated (promp's memo cleared)
        clear_memo()
        timer = StepTimer()
        ctrl = make_controller("rs", model, params, solver)
        log = rollout(PLANTS.get("mujoco")(params), ctrl, params, setup.q0, timer=timer)
        for k, mode in MODES.items():
            per_mode[k].append(timer.by_mode(mode))
        # the same execution with only each step's total timed (timing the parts costs a few us a step),
        # and the floor on its states right after it: one step / floor ratio per repeat
        clear_memo()
        timer = StepTimer(parts=False)
        log = rollout(PLANTS.get("mujoco")(params), make_controller("rs", model, params, solver), params, setup.q0,
                      timer=timer)
        for k, mode in MODES.items():
            row = timer.by_mode(mode)
            if row:
                totals[k].append(row["median"])
        floors.append(_floor(log, params, make_controller("rs", model, params, solver),
                             n_states=60 if quick else 200))
        clear_memo()
        ctrl = make_controller("rs", model, params, solver)
        plant = PLANTS.get("mujoco")(params)
        t0 = time.perf_counter()
        log = rollout(plant, ctrl, params, setup.q0)
        wall["mujoco"].append(time.perf_counter() - t0)
        # warm: the same execution again, the references' times memoized (a sweep worker's case)
        ctrl = make_controller("rs", model, params, solver)
        plant = PLANTS.get("mujoco")(params)
        t0 = time.perf_counter()
        rollout(plant, ctrl, params, setup.q0)
        wall["mujoco_warm"].append(time.perf_counter() - t0)
    step_us = {k: {p: _median([r[p] for r in rows if p in r]) * (1 if p == "steps" else 1e6)
                   for p in rows[0]} for k, rows in per_mode.items() if rows and rows[0]}
    for k, st in step_us.items():
        # "median": the step untimed inside (totals only); the parts and "other" come from the timed run
        st["median_parts_timed"] = st["median"]
        st["median"] = _median(totals[k]) * 1e6
    floor = {k: {p: _median([f[k][p] for f in floors]) for p in floors[0][k]} for k in floors[0]}
    ratio = {k: _median([tot * 1e6 / f[k]["total"] for tot, f in zip(totals[k], floors, strict=True)])
             for k in floor if k in step_us}
    say("ODE rollout ...")
    for _ in range(1 if quick else 3):
        clear_memo()
        ctrl = make_controller("rs", model, params, solver)
        t0 = time.perf_counter()
        rollout(PLANTS.get("ode")(params), ctrl, params, setup.q0)
        wall["ode"].append(time.perf_counter() - t0)
    sim_t = float(log.t[-1] - log.t[0])
    res: dict[str, Any] = {
        "step_us": step_us,
        "floor_us": {k: v["total"] for k, v in floor.items()},
        "floor_parts_us": floor,
        # the median over the repeats of each repeat's step / floor (both measured back to back)
        "step_over_floor": ratio,
        "rollout_s": {"mujoco": _median(wall["mujoco"]), "ode": _median(wall["ode"]),
                      "ode_over_mujoco": _median(wall["ode"]) / _median(wall["mujoco"])},
        "realtime_factor_mujoco": sim_t / _median(wall["mujoco"]),
        # the same execution with the ProMP memo warm (every later execution of a model in a process)
        "rollout_warm_s": _median(wall["mujoco_warm"]),
        "realtime_factor_mujoco_warm": sim_t / _median(wall["mujoco_warm"]),
        "simulated_s": sim_t,
        "learn_s": _median(learn_s),
        "solver": solver,
        "repeats": reps,
        "machine": machine_info(),
    }
    # the 1-minute load average at the start and after the step timing: medians taken on a loaded
    # machine are upper bounds (ratios measured in this run stay side by side)
    res["machine"]["loadavg_1min"] = [load_start, os.getloadavg()[0] if hasattr(os, "getloadavg") else None]
    res["machine"]["python_loop_ms"] = [loop_start, python_loop_ms()]
    say("worker throughput ...")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model.npz")
        model.save(path)
        res["workers"] = _throughput(path, solver, 4 if quick else 12, 1 if quick else 3)
    res["reproduce_no_video_s"] = None
    if not quick:
        say("reproduce --no-video ...")
        ts, cpu = [], []
        for _ in range(3):
            with tempfile.TemporaryDirectory() as tmp:
                c0 = _children_cpu_s()
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "impact_lfd", "reproduce", "--no-video", "--no-cache",
                                "--out", os.path.join(tmp, "r")], check=True, capture_output=True)
                ts.append(time.perf_counter() - t0)
                cpu.append(None if c0 is None else _children_cpu_s() - c0)
        res["reproduce_no_video_s"] = _median(ts)
        res["reproduce_no_video_runs_s"] = ts
        if None not in cpu:
            res["reproduce_no_video_cpu_s"] = cpu
    return res
