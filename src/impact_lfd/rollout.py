"""One closed loop: plant + mode tracker + controller -> :class:`RolloutLog`.

The same loop runs demonstrations (quintic references, section 4-4) and
executions (learned references, section 4-6) on either plant; the controller
never knows which plant it drives.

Per control period ``dt`` (1 ms): read the state and the contact readout,
update the impact detector (the contact-based one applies eqs. 4-25..4-28),
fill the control context, ask the controller for u, step the plant with u
held. After ``placed`` the loop runs ``SimParams.settle_time`` longer, the
controller holding its last input, so that the success check sees the box at
rest.

A rollout is a pure function of its arguments and returns a picklable log:
failures (an infeasible QP, a diverging simulation) end the rollout, are
recorded in ``log.failure`` with the exception's message and keep every
sample produced so far.
"""

from __future__ import annotations

import math
import time

import numpy as np

from impact_lfd.errors import ImpactLfdError, InputError, SimulationDiverged
from impact_lfd.log import DONE, EVENTS, RolloutLog
from impact_lfd.params import Params
from impact_lfd.scenarios import Disturbance
from impact_lfd.state import BOX, C_CORNER, C_EE, EE, NQ, NU, Q_NAMES, Plant, State


def demo_controller(params: Params, reference, solver: str | None = None):
    """Demonstration controller (section 4-4, Appendix C): the quintic references, the same QPs.

    Free motion and lifting track the quintic references with the QPs of
    section 4-3 (the quintic's acceleration as feedforward acceleration, 3-18);
    the impact phases hold the last input of the previous mode (C-2, C-4). The
    lifting reference starts from the measured box pose and velocity at
    ``grasp_complete`` (:class:`~impact_lfd.control.controllers.DemoReferences`).
    """
    from impact_lfd.control.controllers import Controller, DemoPhases, DemoReferences

    return Controller(params, DemoReferences(reference), DemoPhases(), "demo", solver)


class _Buffers:
    """The log's arrays, preallocated for ``n_max`` samples."""

    def __init__(self, n_max: int):
        self.T = np.full(n_max, np.nan)
        self.Q = np.full((n_max, NQ), np.nan)
        self.QD = np.full((n_max, NQ), np.nan)
        self.U = np.full((n_max, NU), np.nan)
        self.LN = np.full((n_max, 4), np.nan)
        self.LT = np.full((n_max, 4), np.nan)
        self.DE = np.full((n_max, 4), np.nan)
        self.MO = np.zeros((n_max, 2), dtype=np.int64)

    def log(self, n: int, detector) -> RolloutLog:
        k = slice(0, n)
        return RolloutLog(t=self.T[k], q=self.Q[k], qd=self.QD[k], u=self.U[k], lambda_N=self.LN[k],
                          lambda_T=self.LT[k], delta=self.DE[k], mode=self.MO[k], events=dict(detector.events),
                          first_ee=detector.first_ee, first_corner=detector.first_corner)


#: the most constant pieces of a disturbance that ``log.meta["disturbance"]`` keeps
MAX_DISTURBANCE_PIECES = 200


def rollout(plant: Plant, controller, params: Params, q0: np.ndarray, qd0: np.ndarray | None = None,
            *, t0: float = 0.0, t_end: float | None = None, disturbance: Disturbance | None = None,
            meta: dict | None = None, detector=None, timer=None) -> RolloutLog:
    """Run one closed loop and return its log (see the module docstring).

    Args:
        plant: a fresh or reusable plant; it is reset to (q0, qd0) at t = 0.
        controller: a :class:`~impact_lfd.control.controllers.Controller`, or any object with
            ``name``, ``last_u``, ``reset()`` and ``__call__(ctx, detector, mode) -> u`` (4,) [N]
            (and optionally a ``robot`` model that fills the context; default the planar task's);
            it is reset first.
        params: run parameters (``sim.dt``, ``sim.settle_time``, ``demo.duration``).
        q0, qd0: initial state, shape (7,) each (qd0 defaults to zero).
        t0: time of the initial state [s] (default 0). A run that starts
            later, e.g. in the lifting mode at the demonstrated grasp time
            (fig. 4-13), evaluates its time-indexed references from there.
        t_end: the time the rollout ends at the latest [s] (default ``params.demo.duration``),
            > t0.
        disturbance: optional external generalized force, see :data:`Disturbance`
            (its end-effector part is logged in ``u`` as applied; the box part in
            ``meta["box_disturbance_impulse_Ns"]``; its constant pieces, as
            ``[t_start, t_end, f_1, ..., f_7]``, in ``meta["disturbance"]``, at most
            :data:`MAX_DISTURBANCE_PIECES`, for the videos).
        meta: extra information stored in ``log.meta``.
        detector: the impact detector (:class:`~impact_lfd.detectors.ImpactDetector`;
            default the ``contact`` detector); it is reset first.
        timer: a :class:`~impact_lfd.control.controllers.StepTimer` to time the
            parts of each step (physics, readout, reference, qp_build, qp_solve),
            or with ``parts=False`` each step's total only (two clock reads a step);
            None (default) times nothing.
    """
    from impact_lfd.registry import DETECTORS

    dt = params.sim.dt
    t_end = params.demo.duration if t_end is None else t_end
    if not (math.isfinite(t0) and math.isfinite(t_end) and t_end > t0):
        raise InputError(f"rollout from t0 = {t0!r} s to t_end = {t_end!r} s: need finite t0 < t_end")
    n_max = int(round((t_end - t0) / dt)) + 1
    qd0 = np.zeros(NQ) if qd0 is None else qd0
    plant.reset(State(np.asarray(q0, float), np.asarray(qd0, float), float(t0)))
    detector = DETECTORS.get("contact")(params) if detector is None else detector
    detector.reset()
    controller.reset()
    # the plant's clock lets time-indexed references evaluate the coming samples in batches (same bytes)
    set_clock = getattr(controller, "set_clock", None) if hasattr(plant, "sample_times") else None
    parts = timer is not None and getattr(timer, "time_parts", True)
    controller.timer = timer if parts else None
    robot = getattr(controller, "robot", None)
    if robot is None:
        from impact_lfd.control.context import PlanarModel

        robot = PlanarModel(params)
    ctx = robot.new_context()
    B = _Buffers(n_max)
    failure = None
    box_impulse = np.zeros(3)
    pushes: list[list[float]] = []  # [t_start, t_end, f_1..f_7] of each constant piece of the disturbance
    settle, lim = params.sim.settle_time, params.sim.workspace_limit
    pc = time.perf_counter
    u = None
    n = 0
    if set_clock is not None:
        set_clock(plant.sample_times)
    try:
        for n in range(n_max):
            q, qd = B.Q[n], B.QD[n]
            t0 = pc() if timer is not None else 0.0
            t_step = t0
            t = plant.read_state(q, qd)
            c = plant.contacts()
            if parts:
                timer.add("readout", pc() - t0)
            B.T[n] = t
            B.LN[n], B.LT[n], B.DE[n] = c.lambda_N, c.lambda_T, c.delta
            mode = detector.observe(t, q, qd, c, u)
            B.MO[n] = mode
            if not _inside(q, lim):
                _diverged(t, q, qd, lim)
            if mode == DONE and t >= detector.events["placed"] + settle:
                n += 1
                break
            robot.update(ctx, t, q, qd, c)
            u = controller(ctx, detector, mode)
            f_box = None
            if disturbance is not None:
                f = np.asarray(disturbance(t, c), dtype=float)
                if f.shape != (NQ,):
                    raise ValueError(f"a disturbance must return a (7,) generalized force, got shape {f.shape}")
                u = u + f[EE]
                if np.any(f):
                    if pushes and abs(pushes[-1][1] - t) < 0.5 * dt and np.array_equal(pushes[-1][2:], f):
                        pushes[-1][1] = t + dt
                    elif len(pushes) < MAX_DISTURBANCE_PIECES:
                        pushes.append([t, t + dt, *f.tolist()])
                if np.any(f[BOX]):
                    f_box = f[BOX]
                    box_impulse += f_box * dt
            B.U[n] = u
            if n == n_max - 1:
                n += 1
                break
            if timer is not None:
                t0 = pc()
                plant.step(u, f_box)
                t1 = pc()
                if parts:
                    timer.add("physics", t1 - t0)
                timer.end_step(mode, t1 - t_step)
            else:
                plant.step(u, f_box)
    except ImpactLfdError as e:
        failure = f"{type(e).__name__}: {e}"
        n += 1  # keep the sample whose step failed
    finally:
        if set_clock is not None:
            set_clock(None)
    B.U[n - 1] = np.where(np.isnan(B.U[n - 1]), controller.last_u, B.U[n - 1])
    log = B.log(n, detector)
    log.meta = dict(meta or {})
    log.meta.update({"plant": plant.name, "controller": controller.name, "detector": detector.name})
    if timer is not None:
        log.meta["timing_median_s"] = timer.medians()
    if np.any(box_impulse):
        log.meta["box_disturbance_impulse_Ns"] = box_impulse.tolist()
    if pushes:
        log.meta["disturbance"] = pushes
    log.success, log.failure = evaluate_success(log, params, failure)
    return log


#: the translational coordinates x_b, y_b, x_1, y_1, x_2, y_2
_XY = np.array([i for i, n in enumerate(Q_NAMES) if n != "theta_b"])


def _inside(q: np.ndarray, lim: float) -> bool:
    """Are x, y of the box and both end effectors inside [-lim, lim]?"""
    xb, yb, _, x1, y1, x2, y2 = q.tolist()
    return max(abs(xb), abs(yb), abs(x1), abs(y1), abs(x2), abs(y2)) <= lim


def _diverged(t: float, q: np.ndarray, qd: np.ndarray, lim: float) -> None:
    """Raise :class:`SimulationDiverged`: a body has left the workspace (``sim.workspace_limit``)."""
    xy = q[_XY]
    j = int(np.argmax(np.abs(xy)))
    raise SimulationDiverged(f"{Q_NAMES[_XY[j]]} = {xy[j]:.2f} m left the workspace [-{lim:g}, {lim:g}] m "
                             "(sim.workspace_limit): the closed loop ran away", t=t, q=q.copy(), qd=qd.copy())


def ee_touching(log: RolloutLog, params: Params) -> np.ndarray:
    """Per sample and end effector, shape (N, 2) bool: delta_j > 0 while level with its side.

    The readout ``Contacts.ee_touching`` the controllers and the mode tracker
    saw at each step, recomputed from the logged indentations and positions.
    """
    from impact_lfd.kinematics import ee_alongside

    along = ee_alongside(log.q, params.model).reshape(len(log), 2)
    return (log.delta[:, C_EE] > 0.0) & along


def evaluate_success(log: RolloutLog, params: Params, failure: str | None = None) -> tuple[bool, str | None]:
    """The success definition (issue "Definitions the later issues rely on").

    A rollout succeeds when no event is missing, both end effectors stayed in
    contact from ``grasp_complete`` to ``first_shelf_contact``, and at the end
    both box corners rest on the shelf (over the last :data:`REST_WINDOW`, each
    corner's mean indentation and mean normal force are positive), the box
    bottom is at y_shelf within 2 mm and the box lies wholly right of x_shelf.

    Returns:
        (success, reason): reason is None on success, else the first failed check.
    """
    if failure is not None:
        return False, failure
    missing = [e for e in EVENTS if not math.isfinite(log.events[e])]
    if missing:
        return False, f"missing event(s): {', '.join(missing)}"
    mp = params.model
    g, s1 = log.events["grasp_complete"], log.events["first_shelf_contact"]
    held = (log.t >= g) & (log.t < s1)
    lost = held & ~ee_touching(log, params).all(axis=1)
    if np.any(lost):
        t_lost = float(log.t[lost][0])
        return False, f"grasp lost at t = {t_lost:.3f} s"
    q = log.q[-1]
    from impact_lfd.kinematics import corners_world

    corners = corners_world(q, mp)
    # "rest": over the last REST_WINDOW each corner is on the shelf and carries load on
    # average (the held input makes the grip ring at ~70 Hz, so single samples may separate)
    last = log.t >= log.t[-1] - REST_WINDOW
    mean_delta = log.delta[last][:, C_CORNER].mean(axis=0)
    mean_force = log.lambda_N[last][:, C_CORNER].mean(axis=0)
    if not (np.all(mean_delta > 0.0) and np.all(mean_force > 0.0)) or not np.all(corners[:, 0] >= mp.x_shelf):
        return False, (f"box corners do not both rest on the shelf at the end (mean indentation "
                       f"{mean_delta[0] * 1e3:.3f}, {mean_delta[1] * 1e3:.3f} mm over the last "
                       f"{REST_WINDOW * 1e3:.0f} ms)")
    bottom = float(corners[:, 1].min())
    if abs(bottom - mp.y_shelf) > SUCCESS_HEIGHT_TOL:
        return False, f"box bottom at y = {bottom:.4f} m, not within 2 mm of the shelf top"
    left = float(q[0] - mp.w_b / 2 * abs(math.cos(q[2])) - mp.h_b / 2 * abs(math.sin(q[2])))
    if left <= mp.x_shelf:
        return False, f"box's left edge at x = {left:.4f} m is not right of x_shelf"
    return True, None


#: tolerance of the box bottom against the shelf top in the success check [m]
SUCCESS_HEIGHT_TOL = 2e-3
#: window at the end of a rollout over which both corners must rest on the shelf [s]
REST_WINDOW = 0.05
