"""One closed loop: plant + mode tracker + controller -> :class:`RolloutLog`.

The same loop runs demonstrations (quintic references, section 4-4) and
executions (learned references, section 4-6) on either plant; the controller
never knows which plant it drives.

Per control period ``dt`` (1 ms): read the state and the contact readout,
update the mode tracker (eqs. 4-25..4-28), ask the controller for u, step the
plant with u held. After ``placed`` the loop runs ``SimParams.settle_time``
longer with the impact-phase feedforward, so that the success check sees the
box at rest.

A rollout is a pure function of its arguments and returns a picklable log:
failures (an infeasible QP, a diverging simulation) end the rollout, are
recorded in ``log.failure`` with the exception's message and keep every
sample produced so far.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from impact_lfd.errors import ImpactLfdError, SimulationDiverged
from impact_lfd.log import DONE, EVENTS, FREE, LIFT, RolloutLog
from impact_lfd.params import Params
from impact_lfd.qp import QPWorkspace, build_free_qp, build_lift_qp, solve_qp
from impact_lfd.state import BOX, C_CORNER, C_EE, EE, NQ, NU, Q_NAMES, Contacts, Plant, State

#: External generalized force of a scenario: (t, contacts) -> (7,) [N, N, N m, N, N, N, N] on
#: q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2]. The end-effector part is added to u on the plant
#: (and logged in ``u``), the box part is applied to the box (``Plant.step(u, f_box)``).
Disturbance = Callable[[float, Contacts], np.ndarray]


@dataclass
class StepTimer:
    """Wall time per control step [s], split by part (medians in :meth:`medians`)."""

    parts: dict[str, list[float]] = field(default_factory=dict)

    def add(self, part: str, dt: float) -> None:
        self.parts.setdefault(part, []).append(dt)

    def medians(self) -> dict[str, float]:
        return {k: float(np.median(v)) for k, v in self.parts.items() if v}


class Controller:
    """Maps (t, state, contacts, tracker) to the input u, shape (4,) [N]."""

    name = "controller"

    def __init__(self, params: Params):
        self.params = params
        self.workspace = QPWorkspace(params)
        self.timer = StepTimer()
        self.last_u = np.zeros(NU)

    def __call__(self, t: float, s: State, c: Contacts, tracker) -> np.ndarray:
        raise NotImplementedError

    def _solve_free(self, t, s, ref_pos, ref_vel, ref_acc) -> np.ndarray:
        t0 = time.perf_counter()
        built = build_free_qp(s.q, s.qd, ref_pos, ref_vel, ref_acc, self.params, workspace=self.workspace)
        t1 = time.perf_counter()
        sol = solve_qp(built, t=t, mode=FREE, q=s.q, qd=s.qd, backend="piqp-direct")
        self.timer.add("qp_build", t1 - t0)
        self.timer.add("qp_solve", time.perf_counter() - t1)
        return np.array(sol.u)

    def _solve_lift(self, t, s, ref_pos, ref_vel, ref_acc, lam_ref, t_grasp) -> np.ndarray:
        t0 = time.perf_counter()
        built = build_lift_qp(s.q, s.qd, ref_pos, ref_vel, ref_acc, lam_ref, self.params,
                              t=t, t_grasp=t_grasp, workspace=self.workspace)
        t1 = time.perf_counter()
        sol = solve_qp(built, t=t, mode=LIFT, q=s.q, qd=s.qd, backend="piqp-direct")
        self.timer.add("qp_build", t1 - t0)
        self.timer.add("qp_solve", time.perf_counter() - t1)
        return np.array(sol.u)


class DemoController(Controller):
    """Demonstration controller (section 4-4, Appendix C).

    Free motion and lifting track the quintic references with the QPs of
    section 4-3, using the quintic's acceleration as feedforward acceleration
    (3-18); the impact phases hold the last input of the previous mode
    (C-2, C-4). The lifting reference starts from the measured box pose and
    velocity at ``grasp_complete`` (zero acceleration: right after the
    impacts the measured acceleration is impulsive).
    """

    name = "demo"

    def __init__(self, params: Params, reference):
        super().__init__(params)
        self.ref = reference

    def __call__(self, t, s, c, tracker):
        mode = tracker.mode
        if mode == FREE:
            p, v, a = self.ref.ee_ref(t)
            self.last_u = self._solve_free(t, s, p, v, a)
        elif mode == LIFT:
            t_grasp = tracker.events["grasp_complete"]
            if self.ref.lift is None:
                self.ref.lift_reference(t_grasp, s.q[BOX], s.qd[BOX], np.zeros(3),
                                        lambda0=float(np.mean(c.lambda_N[C_EE])))
            p, v, a = self.ref.box_ref(t)
            self.last_u = self._solve_lift(t, s, p, v, a, self.ref.force_ref(t), t_grasp)
        # IMPACT1, IMPACT2, DONE: hold the last input (C-2, C-4)
        return self.last_u


def rollout(plant: Plant, controller: Controller, params: Params, q0: np.ndarray, qd0: np.ndarray | None = None,
            *, t_end: float | None = None, disturbance: Disturbance | None = None,
            meta: dict | None = None) -> RolloutLog:
    """Run one closed loop and return its log (see the module docstring).

    Args:
        plant: a fresh or reusable plant; it is reset to (q0, qd0) at t = 0.
        controller: maps the state to u.
        params: run parameters (``sim.dt``, ``sim.settle_time``, ``demo.duration``).
        q0, qd0: initial state, shape (7,) each (qd0 defaults to zero).
        t_end: longest rollout [s] (default ``params.demo.duration``).
        disturbance: optional external generalized force, see :data:`Disturbance`
            (its end-effector part is logged in ``u`` as applied; the box part in
            ``meta["box_disturbance_impulse_Ns"]``).
        meta: extra information stored in ``log.meta``.
    """
    from impact_lfd.modes import ModeTracker

    dt = params.sim.dt
    t_end = params.demo.duration if t_end is None else t_end
    n_max = int(round(t_end / dt)) + 1
    qd0 = np.zeros(NQ) if qd0 is None else qd0
    plant.reset(State(np.asarray(q0, float), np.asarray(qd0, float), 0.0))
    tracker = ModeTracker(params)
    T = np.full(n_max, np.nan)
    Q = np.full((n_max, NQ), np.nan)
    QD = np.full((n_max, NQ), np.nan)
    U = np.full((n_max, NU), np.nan)
    LN = np.full((n_max, 4), np.nan)
    LT = np.full((n_max, 4), np.nan)
    DE = np.full((n_max, 4), np.nan)
    MO = np.zeros((n_max, 2), dtype=np.int64)
    timer = controller.timer
    failure = None
    box_impulse = np.zeros(3)
    n = 0
    try:
        for n in range(n_max):
            s = plant.state
            t0 = time.perf_counter()
            c = plant.contacts()
            timer.add("contacts", time.perf_counter() - t0)
            mode = tracker.update(s.t, c)
            T[n], Q[n], QD[n] = s.t, s.q, s.qd
            LN[n], LT[n], DE[n] = c.lambda_N, c.lambda_T, c.delta
            MO[n] = mode
            _check_workspace(s, params)
            if mode == DONE and s.t >= tracker.events["placed"] + params.sim.settle_time:
                n += 1
                break
            u = controller(s.t, s, c, tracker)
            f_box = None
            if disturbance is not None:
                f = np.asarray(disturbance(s.t, c), dtype=float)
                if f.shape != (NQ,):
                    raise ValueError(f"a disturbance must return a (7,) generalized force, got shape {f.shape}")
                u = u + f[EE]
                if np.any(f[BOX]):
                    f_box = f[BOX]
                    box_impulse += f_box * dt
            U[n] = u
            if n == n_max - 1:
                n += 1
                break
            t0 = time.perf_counter()
            plant.step(u, f_box)
            timer.add("physics", time.perf_counter() - t0)
    except ImpactLfdError as e:
        failure = f"{type(e).__name__}: {e}"
        n += 1  # keep the sample whose step failed
    keep = slice(0, n)
    U[n - 1] = np.where(np.isnan(U[n - 1]), controller.last_u, U[n - 1])
    log = RolloutLog(t=T[keep], q=Q[keep], qd=QD[keep], u=U[keep], lambda_N=LN[keep], lambda_T=LT[keep],
                     delta=DE[keep], mode=MO[keep], events=dict(tracker.events), first_ee=tracker.first_ee,
                     first_corner=tracker.first_corner)
    log.meta = dict(meta or {})
    log.meta.update({"plant": plant.name, "controller": controller.name,
                     "timing_median_s": timer.medians()})
    if np.any(box_impulse):
        log.meta["box_disturbance_impulse_Ns"] = box_impulse.tolist()
    log.success, log.failure = evaluate_success(log, params, failure)
    return log


#: the translational coordinates x_b, y_b, x_1, y_1, x_2, y_2
_XY = np.array([i for i, n in enumerate(Q_NAMES) if n != "theta_b"])


def _check_workspace(s: State, params: Params) -> None:
    """Raise :class:`SimulationDiverged` once a body has left the workspace (``sim.workspace_limit``)."""
    lim = params.sim.workspace_limit
    xy = s.q[_XY]
    if np.all(np.abs(xy) <= lim):
        return
    j = int(np.argmax(np.abs(xy)))
    raise SimulationDiverged(f"{Q_NAMES[_XY[j]]} = {xy[j]:.2f} m left the workspace [-{lim:g}, {lim:g}] m "
                             "(sim.workspace_limit): the closed loop ran away", t=s.t, q=s.q.copy(),
                             qd=s.qd.copy())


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
