"""Controllers: a reference provider plus a map from the detected mode to an action.

A controller is two parts, both visible in its definition:

* a **reference provider** -- the error definition. :class:`SpreadReference`
  gives reference spreading's extended references of the *detected* mode,
  q_ref(t, i) (3-19), with zero reference acceleration (4-30);
  :class:`TimeIndexedReference` gives the classical time-indexed alpha(t) of
  one ProMP over whole demonstrations (2-3); :class:`DemoReferences` the
  quintic via-point references of a demonstration (section 4-4, App. C).
* a **phase map** -- what runs in each detected mode: a mode QP
  (:mod:`impact_lfd.control.modeqp`), the learned feedforward u_ff of an
  impact phase (3-16, 4-14, 4-24), or holding the last input.
  :class:`ImpactAwarePhases` has the thesis's impact phases;
  :class:`DemoPhases` holds the last input in them (C-2, C-4);
  :class:`NoImpactPhases` is the textbook tracker of fig. 2-1a, which feeds
  back through the impacts and switches its task set when both end
  effectors touch the box at the same sample.

The registered controllers (:data:`impact_lfd.registry.CONTROLLERS`):

==================  ========================  =====================
name                reference provider        phase map
==================  ========================  =====================
rs                  SpreadReference           ImpactAwarePhases
classical_interim   TimeIndexedReference      ImpactAwarePhases
classical           TimeIndexedReference      NoImpactPhases
==================  ========================  =====================

``rs`` and ``classical_interim`` differ in the error provider only;
``classical`` (the textbook baseline that the thesis's fig. 2-1a shows
peaking) also has no impact phase.

Per step the rollout fills a :class:`~impact_lfd.control.context.ControlContext`
and calls ``controller(ctx, detector)``. ``reset()`` returns a controller to
its initial state, so that a reused controller gives an identical log.
"""

from __future__ import annotations

import math
import time

import numpy as np

from impact_lfd.control.context import PlanarModel
from impact_lfd.control.modeqp import QPWorkspace, build_qp, free_motion_qp, lifting_qp
from impact_lfd.control.solvers import make_solver
from impact_lfd.log import DONE, FREE, IMPACT1, IMPACT2, LIFT
from impact_lfd.params import Params
from impact_lfd.state import BOX, C_EE, EE, NU

__all__ = ["Controller", "SpreadReference", "TimeIndexedReference", "DemoReferences", "ImpactAwarePhases",
           "DemoPhases", "NoImpactPhases", "QP_EE", "QP_BOX", "FEEDFORWARD", "HOLD"]

#: actions of a phase map
QP_EE, QP_BOX, FEEDFORWARD, HOLD = "ee", "box", "feedforward", "hold"

_Z3, _Z4 = np.zeros(3), np.zeros(4)
_Z3.setflags(write=False)
_Z4.setflags(write=False)


# --------------------------------------------------------------------------
# reference providers: the error definition


def _per_time(fn, t, task):
    """``fn(t_k, task)`` at each time of the array ``t``, stacked: (values (n, k), derivatives (n, k)) or None."""
    rows = [fn(float(tt), task) for tt in t]
    if not rows or any(r is None for r in rows):
        return None
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


def _set_clock(reference, clock) -> None:
    """Hand the plant's clock (``Plant.sample_times``, or None) to a learned reference that evaluates ahead."""
    set_clock = getattr(reference, "set_clock", None)
    if set_clock is not None:
        set_clock(clock)


def _check_acceleration(kind: str) -> bool:
    """True for ``"promp"`` (the ProMP mean's second derivative), False for ``"zero"`` (4-30)."""
    from impact_lfd.params import REF_ACCELERATIONS

    if kind not in REF_ACCELERATIONS:
        from impact_lfd.errors import InputError

        raise InputError(f"reference acceleration {kind!r}; use one of {', '.join(REF_ACCELERATIONS)}")
    return kind == "promp"


class SpreadReference:
    """Reference spreading (3-19): each task tracks the extended reference of its own mode.

    The end-effector task tracks mode 0's q_ref(t, 0), the box task mode 1's
    q_ref(t, 1), with the analytic derivative of the ProMP mean and zero
    reference acceleration (4-30); the impact phases apply u_ff(t, i).
    """

    name = "reference spreading"

    def __init__(self, learned, acceleration: str = "zero"):
        self.learned = learned
        self.promp_acceleration = _check_acceleration(acceleration)
        # (q_ref, qd_ref) in one call where the references offer it (read-only views, no copies)
        self._pair = getattr(learned, "ref_pair", None)

    def reset(self) -> None:
        pass

    def set_clock(self, clock) -> None:
        _set_clock(self.learned, clock)

    def _refs(self, t: float, i: int):
        r = self.learned
        return self._pair(t, i) if self._pair is not None else (r.q_ref(t, i), r.qd_ref(t, i))

    def ee(self, ctx):
        acc = self.learned.qdd_ref(ctx.t, 0) if self.promp_acceleration else _Z4
        return (*self._refs(ctx.t, 0), acc)

    def box(self, ctx):
        acc = self.learned.qdd_ref(ctx.t, 1) if self.promp_acceleration else _Z3
        return (*self._refs(ctx.t, 1), acc)

    def force(self, ctx):
        return self.learned.lambda_ref(ctx.t, 1)

    def feedforward(self, t: float, i: int) -> np.ndarray:
        return self.learned.u_ff(t, i)                  # (3-16), (4-14), (4-24)

    def tracking(self, t, task: str):
        if np.ndim(t) and not getattr(self.learned, "vectorized", False):
            return _per_time(self.tracking, t, task)
        i = 0 if task == QP_EE else 1
        return self.learned.q_ref(t, i), self.learned.qd_ref(t, i)


class TimeIndexedReference:
    """The classical time-indexed reference alpha(t) (2-3): one ProMP over whole demonstrations.

    Past the end of its domain (the shortest demonstration) alpha holds its
    last value; the impact phases of a phase map that has them apply u(t).
    """

    name = "time-indexed"

    def __init__(self, classical, acceleration: str = "zero"):
        self.classical = classical
        # (q_ref, qd_ref) in one call where the reference offers it (no copies)
        self._pair = getattr(classical, "ref_pair", None)
        self._lo, self._hi = classical.domain
        self.promp_acceleration = _check_acceleration(acceleration)

    def reset(self) -> None:
        pass

    def set_clock(self, clock) -> None:
        _set_clock(self.classical, clock)

    def _t(self, t):
        if type(t) is float:
            return min(max(t, self._lo), self._hi)
        return np.clip(t, self._lo, self._hi)

    def _acc(self, t: float, sl: slice, zero: np.ndarray) -> np.ndarray:
        # alpha holds its last value outside its domain: no acceleration there
        if not self.promp_acceleration or not (self._lo <= t <= self._hi):
            return zero
        return self.classical.qdd_ref(t)[sl]

    def _refs(self, t: float):
        c = self.classical
        return self._pair(t) if self._pair is not None else (c.q_ref(t), c.qd_ref(t))

    def ee(self, ctx):
        q, qd = self._refs(self._t(ctx.t))
        return q[EE], qd[EE], self._acc(ctx.t, EE, _Z4)

    def box(self, ctx):
        q, qd = self._refs(self._t(ctx.t))
        return q[BOX], qd[BOX], self._acc(ctx.t, BOX, _Z3)

    def force(self, ctx):
        return self.classical.lambda_ref(self._t(ctx.t))

    def feedforward(self, t: float, i: int) -> np.ndarray:
        return self.classical.u_ff(self._t(t))

    def tracking(self, t, task: str):
        if np.ndim(t) and not getattr(self.classical, "vectorized", False):
            return _per_time(self.tracking, t, task)
        tt = self._t(t)
        sl = EE if task == QP_EE else BOX
        return self.classical.q_ref(tt)[..., sl], self.classical.qd_ref(tt)[..., sl]


class DemoReferences:
    """A demonstration's quintic references (section 4-4, Appendix C).

    Free motion tracks the end-effector quintics with their acceleration as
    feedforward (3-18). The lifting reference starts from the measured box
    pose and velocity at its first lifting step (``grasp_complete``), with
    zero acceleration (the measured one is impulsive right after the impacts)
    and a normal-force ramp from the measured mean normal force. It is built
    here, not stored in the :class:`~impact_lfd.references.DemoReference`.
    """

    name = "demonstration"

    def __init__(self, reference):
        self.ref = reference
        self.lift = None

    def reset(self) -> None:
        self.lift = None

    def ee(self, ctx):
        return self.ref.ee_ref(ctx.t)

    def _lift(self, ctx):
        if self.lift is None:
            lam0 = float(np.mean(ctx.contacts.lambda_N[C_EE])) if ctx.contacts is not None else 0.0
            self.lift = self.ref.make_lift_reference(ctx.t_grasp, ctx.q[BOX], ctx.qd[BOX], np.zeros(3),
                                                     lambda0=lam0)
        return self.lift

    def box(self, ctx):
        return self._lift(ctx).box(ctx.t)

    def force(self, ctx):
        return self._lift(ctx).force(ctx.t)[0]

    def feedforward(self, t: float, i: int) -> np.ndarray:   # pragma: no cover - DemoPhases never asks
        raise NotImplementedError("demonstrations hold the last input in the impact phases")

    def tracking(self, t, task: str):
        if np.ndim(t):                      # the quintics take one time at a call
            return _per_time(self.tracking, t, task)
        if task == QP_EE:
            p, v, _ = self.ref.ee_ref(t)
            return p, v
        if self.lift is None:
            return None
        p, v, _ = self.lift.box(t)
        return p, v


# --------------------------------------------------------------------------
# phase maps: what runs in each detected mode


class ImpactAwarePhases:
    """The thesis's hybrid controller: a QP per mode, the learned feedforward in the impact phases.

    FREE: end-effector QP (4-12); IMPACT1: u_ff(t, 0) (4-14); LIFT: box and
    force QP (4-17) with the force ramp from ``grasp_complete``; IMPACT2:
    u_ff(t, 1) (4-24); DONE (after ``placed``, where the thesis ends the
    simulation): hold the last input.
    """

    name = "impact phases"
    ACTIONS = {FREE: (QP_EE, 0), IMPACT1: (FEEDFORWARD, 0), LIFT: (QP_BOX, 1), IMPACT2: (FEEDFORWARD, 1),
               DONE: (HOLD, None)}

    def reset(self) -> None:
        pass

    def action(self, mode, ctx, detector):
        return self.ACTIONS[mode]

    def t_grasp(self, detector) -> float:
        return detector.events["grasp_complete"]

    def task_for(self, mode, grasped: bool = False) -> str | None:
        """The task set fed back in ``mode`` (``"ee"``, ``"box"`` or None), for reading a log back."""
        a = self.ACTIONS[mode][0]
        return a if a in (QP_EE, QP_BOX) else None


class DemoPhases(ImpactAwarePhases):
    """Demonstrations: the same QPs; the impact phases hold the last input (C-2, C-4)."""

    name = "demonstration phases"
    ACTIONS = {FREE: (QP_EE, 0), IMPACT1: (HOLD, None), LIFT: (QP_BOX, 1), IMPACT2: (HOLD, None),
               DONE: (HOLD, None)}


class NoImpactPhases:
    """The textbook time-indexed tracker of fig. 2-1a: feedback at every instant, no impact phase.

    End-effector tasks until both end effectors touch the box at the same
    sample (latched; ``Contacts.ee_touching``), box and force tasks from that
    sample, where the force ramp (4-23) starts, until ``placed``; then hold.
    """

    name = "no impact phase"

    def __init__(self):
        self.t_latch = math.nan

    def reset(self) -> None:
        self.t_latch = math.nan

    def action(self, mode, ctx, detector):
        if mode == DONE:
            return HOLD, None
        if math.isnan(self.t_latch) and ctx.contacts is not None and ctx.contacts.both_ee_touching():
            self.t_latch = float(ctx.t)
        if mode in (FREE, IMPACT1) and math.isnan(self.t_latch):
            return QP_EE, 0
        return QP_BOX, 1

    def t_grasp(self, detector) -> float:
        return self.t_latch

    def task_for(self, mode, grasped: bool = False) -> str | None:
        if mode == DONE:
            return None
        if mode in (FREE, IMPACT1) and not grasped:
            return QP_EE
        return QP_BOX


# --------------------------------------------------------------------------
# the controller


class StepTimer:
    """Wall time per control step [s], split by part (medians in :meth:`medians`).

    The rollout adds the parts of each step (``readout``, ``reference``,
    ``qp_build``, ``qp_solve``, ``physics``) and closes it with
    :meth:`end_step`, which files the step's parts and its total under the
    step's mode; :meth:`by_mode` gives per-mode medians.

    Timing the parts costs time itself (about ten clock reads and list appends a
    step): with ``parts=False`` the rollout reads the clock only at a step's start
    and end, and files the totals alone, which is what a step costs untimed.
    """

    def __init__(self, parts: bool = True):
        #: whether the rollout and the controller time each part (else only each step's total)
        self.time_parts = bool(parts)
        self.parts: dict[str, list[float]] = {}
        self._step: dict[str, float] = {}
        self.steps: list[tuple[tuple[int, int], float, dict[str, float]]] = []

    def add(self, part: str, dt: float) -> None:
        self.parts.setdefault(part, []).append(dt)
        self._step[part] = self._step.get(part, 0.0) + dt

    def end_step(self, mode, total: float) -> None:
        self.steps.append((tuple(mode), total, self._step))
        self._step = {}

    def medians(self) -> dict[str, float]:
        return {k: float(np.median(v)) for k, v in self.parts.items() if v}

    def by_mode(self, mode) -> dict[str, float]:
        """Medians [s] over the steps in ``mode`` of the total and each part (0 where a step lacks it);
        ``other`` is the total minus the parts."""
        rows = [(tot, p) for m, tot, p in self.steps if m == tuple(mode)]
        if not rows:
            return {}
        names = sorted({k for _, p in rows for k in p})
        out = {"median": float(np.median([tot for tot, _ in rows]))}
        for k in names:
            out[k] = float(np.median([p.get(k, 0.0) for _, p in rows]))
        out["other"] = float(np.median([tot - sum(p.values()) for tot, p in rows]))
        out["steps"] = len(rows)
        return out


class Controller:
    """A reference provider and a phase map over the mode QPs of a robot model.

    Args:
        params: run parameters (gains, weights, departures).
        reference: the reference provider (the error definition).
        phases: the phase map.
        name: the registry name.
        solver: QP solver name (default ``params.controller.qp_solver``; see
            :func:`impact_lfd.control.solvers.solver_names`).
        robot: the robot model that fills the context (default the planar task's).
    """

    def __init__(self, params: Params, reference, phases, name: str = "controller", solver: str | None = None,
                 robot=None):
        self.params = params
        self.reference = reference
        self.phases = phases
        self.name = name
        self.robot = robot or PlanarModel(params)
        self.solver = make_solver(solver or params.controller.qp_solver)
        self.mode_qps = {QP_EE: free_motion_qp(params, self.robot), QP_BOX: lifting_qp(params, self.robot)}
        self._tasks = {QP_EE: (self.mode_qps[QP_EE].task("ee_position"), None),
                       QP_BOX: (self.mode_qps[QP_BOX].task("box_pose"), self.mode_qps[QP_BOX].task("normal_force"))}
        self._u_slice = {k: qp.layout["u"] for k, qp in self.mode_qps.items()}
        self.timer: StepTimer | None = None
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: fresh QP workspaces and solver state, no latch, no input."""
        self.workspaces = {k: QPWorkspace(qp) for k, qp in self.mode_qps.items()}
        self.reference.reset()
        self.phases.reset()
        self.last_u = np.zeros(NU)

    def new_context(self):
        return self.robot.new_context()

    def set_clock(self, clock) -> None:
        """The plant's clock (``Plant.sample_times``) for the step times to come, or None (the rollout sets and
        clears it): a reference provider that evaluates ahead in batches uses it; nothing else changes."""
        _set_clock(self.reference, clock)

    def __call__(self, ctx, detector, mode=None) -> np.ndarray:
        """The input u (4,) [N] at ``ctx`` in the detector's mode."""
        mode = detector.mode if mode is None else mode
        action, i = self.phases.action(mode, ctx, detector)
        if action == HOLD:
            return self.last_u
        if action == FEEDFORWARD:
            self.last_u = self.reference.feedforward(ctx.t, i)
            return self.last_u
        t_grasp = self.phases.t_grasp(detector)
        ws = self.workspaces[action]
        timer = self.timer
        if timer is None:
            self.set_targets(action, ctx, t_grasp)
            build_qp(ws.mode_qp, ctx, ws)
            x = self.solver.solve(ws, ctx, mode)
        else:
            t0 = time.perf_counter()
            self.set_targets(action, ctx, t_grasp)
            t1 = time.perf_counter()
            build_qp(ws.mode_qp, ctx, ws)
            t2 = time.perf_counter()
            x = self.solver.solve(ws, ctx, mode)
            t3 = time.perf_counter()
            timer.add("reference", t1 - t0)
            timer.add("qp_build", t2 - t1)
            timer.add("qp_solve", t3 - t2)
        self.last_u = x[self._u_slice[action]]
        return self.last_u

    def set_targets(self, action: str, ctx, t_grasp: float = math.nan) -> None:
        """Set the tasks of the ``action`` QP (``"ee"`` or ``"box"``) from the reference provider at ctx;
        ``t_grasp`` starts the box QP's force ramp (4-23)."""
        task, force = self._tasks[action]
        if action == QP_EE:
            task.set_target(*self.reference.ee(ctx))
        else:
            ctx.set_grasp(t_grasp)
            task.set_target(*self.reference.box(ctx))
            force.set_target(self.reference.force(ctx))

    def build(self, action: str, ctx, t_grasp: float = math.nan) -> QPWorkspace:
        """The ``action`` QP at ctx, built in its workspace (what a step solves)."""
        self.set_targets(action, ctx, t_grasp)
        ws = self.workspaces[action]
        return build_qp(ws.mode_qp, ctx, ws)

    # -- reading a log back ---------------------------------------------------
    def tracking_reference(self, t, mode, grasped: bool = False):
        """(reference, its derivative) of the task coordinates fed back in ``mode`` at t, or None.

        ``t`` is a time [s] (arrays of shape (k,) come back) or an array of
        times (arrays of shape (n, k)), all in ``mode``.

        ``grasped``: whether both end effectors have touched the box at one
        sample yet (the latch of :class:`NoImpactPhases`; others ignore it).
        """
        task = self.phases.task_for(mode, grasped)
        if task is None:
            return None
        return self.reference.tracking(t, task)

    def __repr__(self) -> str:
        return f"Controller({self.name!r}, reference={self.reference.name!r}, phases={self.phases.name!r})"
