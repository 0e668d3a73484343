"""Execution of a learned model: reference spreading vs the classical baseline (sec. 4-6).

Controllers
-----------
* :class:`RSController` -- IA-LfD. In each non-impact mode i the QPs of section
  4-3 track the mean of that mode's extended ProMP, q_ref(t, i) and its
  analytic derivative, with zero reference acceleration (4-30): the
  reference-spreading error e_rs(t, i) = q_ref(t, i) - q(t) (3-19) compares the
  state with the reference *of the detected mode*, evaluated at the current
  time. Lifting also tracks lambda_ref(t, 1). In an impact phase the input is
  the learned feedforward of the mode before it, u_ff(t, i) (3-16, 4-14, 4-24).
* :class:`ClassicalController` -- the baseline. One ProMP fit on the whole,
  unsegmented and unextended demonstrations gives alpha(t); the error is the
  classical time-indexed e(t) = alpha(t) - x(t). The QP's task set still
  switches on detected contact (end-effector tasks in free motion, box and
  force tasks in lifting), and during impact phases the input is the plain
  ProMP's u(t). Past the end of its domain (the shortest demonstration) the
  classical reference holds its last value. It differs from RS in the error
  definition only.
* :class:`ClassicalNoInterimController` -- the textbook time-indexed tracker of
  fig. 2-1a (control law (2-3) without the jump counter): the same alpha(t) is
  tracked with feedback at every instant; there is no impact phase (interim
  mode), so u(t) is never applied. Its task set switches on detected contact
  itself, not on the tracker's Delta_im-delayed ``grasp_complete`` (an RS
  construct, 4-26): end-effector tasks until both end effectors touch the box
  at the same sample (:func:`ee_grasp_mask`), box and force tasks from that
  sample (where the force ramp (4-23) starts) until ``placed``; after
  ``placed`` it holds its last input.

Scenarios (:data:`SCENARIOS`) perturb the mean demonstrated initial state or
add an external force (:func:`scenario_setup`); :func:`metrics` defines every
number reported per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.log import DONE, EVENTS, FREE, IMPACT1, IMPACT2, LIFT, RolloutLog
from impact_lfd.params import Params
from impact_lfd.rollout import Controller, ee_touching, rollout
from impact_lfd.state import BOX, BOX_POS, C_EE, EE, NQ, THETA

SCENARIOS = ("nominal", "offset", "disturbed", "reversed", "impact_timing_late", "impact_timing_early")
#: earlier variants of two scenarios, selectable by name but not run by ``reproduce``
EXTRA_SCENARIOS = ("disturbed_ee_push", "impact_timing_late_pulse")
ALL_SCENARIOS = SCENARIOS + EXTRA_SCENARIOS
CONTROLLERS = ("rs", "classical", "classical_no_interim")
#: window around each event for the "near impacts" metrics [s]
NEAR_IMPACT_WINDOW = 0.05


class RSController(Controller):
    """Reference spreading with the learned extended references (see module docstring)."""

    name = "rs"

    def __init__(self, params: Params, reference):
        super().__init__(params)
        self.ref = reference

    def tracking_reference(self, t: float, mode, grasped: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """(q_ref, qd_ref) of the task coordinates of ``mode`` at t, or None in impact phases.

        ``grasped`` (see :func:`ee_grasp_mask`) is ignored: RS's task set follows the mode.
        """
        if mode == FREE:
            return self.ref.q_ref(t, 0), self.ref.qd_ref(t, 0)
        if mode == LIFT:
            return self.ref.q_ref(t, 1), self.ref.qd_ref(t, 1)
        return None

    def __call__(self, t, s, c, tracker):
        mode = tracker.mode
        if mode == FREE:
            self.last_u = self._solve_free(t, s, *self.tracking_reference(t, mode), np.zeros(4))
        elif mode == IMPACT1:
            self.last_u = self.ref.u_ff(t, 0)                      # (3-16), (4-14)
        elif mode == LIFT:
            self.last_u = self._solve_lift(t, s, *self.tracking_reference(t, mode), np.zeros(3),
                                           self.ref.lambda_ref(t, 1), tracker.events["grasp_complete"])
        elif mode == IMPACT2:
            self.last_u = self.ref.u_ff(t, 1)                      # (3-16), (4-24)
        # DONE (after ``placed``, where the thesis ends the simulation): hold the last input
        return self.last_u


class ClassicalController(Controller):
    """Classical time-indexed baseline (see module docstring)."""

    name = "classical"

    def __init__(self, params: Params, reference):
        super().__init__(params)
        self.ref = reference

    #: modes in which the end effectors / the box (with the forces) are tracked; elsewhere the
    #: impact phases apply u(t) and DONE holds the last input
    EE_MODES: tuple = (FREE,)
    BOX_MODES: tuple = (LIFT,)

    def _t(self, t: float) -> float:
        lo, hi = self.ref.domain
        return min(max(t, lo), hi)

    def task_set(self, mode, grasped: bool = False) -> str | None:
        """``"ee"`` (end-effector tasks), ``"box"`` (box and force tasks) or None (no feedback)."""
        if mode in self.EE_MODES:
            return "ee"
        if mode in self.BOX_MODES:
            return "box"
        return None

    def tracking_reference(self, t: float, mode, grasped: bool = False):
        """(alpha, alpha_dot) of the tracked task coordinates at t, or None where nothing is fed back."""
        tt = self._t(t)
        task = self.task_set(mode, grasped)
        if task == "ee":
            return self.ref.q_ref(tt)[EE], self.ref.qd_ref(tt)[EE]
        if task == "box":
            return self.ref.q_ref(tt)[BOX], self.ref.qd_ref(tt)[BOX]
        return None

    def _t_grasp(self, t: float, tracker) -> float:
        """Start of the force ramp (4-23)."""
        return tracker.events["grasp_complete"]

    def _grasped(self, t: float, c) -> bool:
        """The contact state ``task_set`` reads (:func:`ee_grasp_mask`); this class does not use it."""
        return False

    def __call__(self, t, s, c, tracker):
        mode = tracker.mode
        tt = self._t(t)
        grasped = self._grasped(t, c)
        ref = self.tracking_reference(t, mode, grasped)
        task = self.task_set(mode, grasped)
        if task == "ee":
            self.last_u = self._solve_free(t, s, *ref, np.zeros(4))
        elif task == "box":
            self.last_u = self._solve_lift(t, s, *ref, np.zeros(3), self.ref.lambda_ref(tt),
                                           self._t_grasp(t, tracker))
        elif mode != DONE:
            self.last_u = self.ref.u_ff(tt)
        return self.last_u


class ClassicalNoInterimController(ClassicalController):
    """Time-indexed tracking without impact phases (see module docstring)."""

    name = "classical_no_interim"

    def __init__(self, params: Params, reference):
        super().__init__(params, reference)
        #: first sample with both end effectors touching the box (the latch of ee_grasp_mask) [s]
        self.t_ee_grasp = math.nan

    def task_set(self, mode, grasped: bool = False) -> str | None:
        if mode == DONE:
            return None
        if mode in (FREE, IMPACT1) and not grasped:
            return "ee"
        return "box"

    def _grasped(self, t: float, c) -> bool:
        if math.isnan(self.t_ee_grasp) and bool(np.all(c.ee_touching())):
            self.t_ee_grasp = float(t)
        return not math.isnan(self.t_ee_grasp)

    def _t_grasp(self, t: float, tracker) -> float:
        return self.t_ee_grasp


def ee_grasp_mask(log: RolloutLog, params: Params) -> np.ndarray:
    """Per sample: have both end effectors touched the box at one sample yet (:func:`ee_touching`)?

    The contact-triggered switch of ``classical_no_interim``'s task set, read
    back from the log.
    """
    both = ee_touching(log, params).all(axis=1)
    return np.maximum.accumulate(both) if both.size else both


# --------------------------------------------------------------------------
# scenarios


@dataclass
class ScenarioSetup:
    """Initial state and optional external input of one scenario."""

    q0: np.ndarray
    disturbance: Any = None
    description: str = ""


def _generalized(box=(0.0, 0.0, 0.0), ee=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    f = np.zeros(NQ)
    f[BOX], f[EE] = box, ee
    return f


def _pulse(t0: float, duration: float, force: np.ndarray):
    """A rectangular pulse of the (7,) generalized force ``force`` on [t0, t0 + duration)."""
    force = np.asarray(force, float)
    zero = np.zeros(NQ)

    def disturbance(t: float, c=None) -> np.ndarray:
        return force if t0 <= t < t0 + duration else zero

    return disturbance


class FreeMotionLoad:
    """A steady load on each end effector that lets go when that end effector touches the box.

    ``force`` (4,) [N] is ramped in with a smooth step over ``t_ramp`` from t = 0
    and dropped, for good, on end effector j at the first sample with
    delta_j > 0. Stateful: build one per rollout.
    """

    def __init__(self, force, t_ramp: float):
        self.force = np.asarray(force, float)
        self.t_ramp = float(t_ramp)
        self.released = [False, False]

    def __call__(self, t: float, c) -> np.ndarray:
        touching = c.ee_touching()
        for j in range(2):
            self.released[j] = self.released[j] or bool(touching[j])
        s = min(max(t / self.t_ramp, 0.0), 1.0)
        f = self.force * (s * s * (3.0 - 2.0 * s))
        for j in range(2):
            if self.released[j]:
                f[2 * j:2 * j + 2] = 0.0
        return _generalized(ee=f)


#: scenario constants [m, s, N]
OFFSET_EE = (-0.02, 0.02, 0.015, -0.015)    # initial offsets of x_1, y_1, x_2, y_2 (figs. 4-11, 4-13)
DISTURB_LEAD = 0.06                         # disturbed: the box is pushed from this long before the mean first contact
DISTURB_DURATION = 0.04
DISTURB_BOX_FORCE = 30.0                    # push of the box towards end effector 2 (+x) [N]; friction is 6.9 N
TIMING_SHIFT_S = 0.03                       # impact_timing_*: 30 ms
LATE_LOAD_RAMP = 0.10                       # impact_timing_late: the load is ramped in over this time
REVERSE_LEAD = 0.15                         # reversed: torque pulse starts this long before the shelf contact
REVERSE_DURATION = 0.10
REVERSE_FORCE = 3.0                         # +- vertical forces on the two end effectors
# the earlier variants of `disturbed` and `impact_timing_late`, kept selectable (EXTRA_SCENARIOS)
DISTURB_EE_LEAD = 0.10                      # disturbed_ee_push: push starts this long before the mean first contact
DISTURB_EE_DURATION = 0.05
DISTURB_EE_FORCE = (30.0, 0.0, -30.0, 0.0)  # pushes both end effectors towards the box: both contacts earlier
LATE_PULSE_LEAD = 0.08                      # impact_timing_late_pulse: pulse this long before the mean contact
LATE_PULSE_DURATION = 0.06
LATE_PULSE_FORCE = (-40.0, 0.0, 40.0, 0.0)  # pulls both end effectors away from the box: both contacts later


def late_load(model_ref, t_contact: float, params: Params) -> np.ndarray:
    """The outward load (4,) [N] of ``impact_timing_late``.

    A steady force F on an end effector that the QP does not model settles,
    under the task-space PD law (4-30), to a steady lag e = F / (m k_p) behind
    the reference with no velocity error. A lag of v_j * TIMING_SHIFT_S, with
    v_j the learned reference's inward speed of end effector j at the mean
    first contact, delays its contact by TIMING_SHIFT_S:
    F_j = m_j k_p v_j TIMING_SHIFT_S, pulling outwards.
    """
    mp, kp = params.model, params.controller.kp
    qd = model_ref.qd_ref(t_contact, 0)
    v1, v2 = abs(float(qd[0])), abs(float(qd[2]))
    f1 = mp.m_1 * kp * v1 * TIMING_SHIFT_S
    f2 = mp.m_2 * kp * v2 * TIMING_SHIFT_S
    return np.array([-f1, 0.0, f2, 0.0])


def scenario_setup(name: str, task: dict[str, Any], model_ref=None, params: Params | None = None) -> ScenarioSetup:
    """Initial state and disturbance of scenario ``name``.

    Args:
        task: ``demos.task_statistics`` of the demonstrations (mean initial state,
            mean event and contact times, majority corner order).
        model_ref: the learned :class:`~impact_lfd.learning.LearnedReference`
            (needed by ``impact_timing_early`` and ``impact_timing_late``).
    """
    if name not in ALL_SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; valid scenarios: {', '.join(ALL_SCENARIOS)}")
    params = params or Params()
    q0 = np.array(task["q0_mean"], dtype=float)
    t_contact = float(task["events_mean"]["first_ee_contact"])
    if name in ("impact_timing_early", "impact_timing_late") and model_ref is None:
        raise ValueError(f"scenario {name!r} is placed from the learned reference: pass model_ref")
    if name == "nominal":
        return ScenarioSetup(q0, None, "the mean demonstrated initial state")
    if name == "offset":
        q0[EE] += np.array(OFFSET_EE)
        return ScenarioSetup(q0, None, f"end effectors start offset by {OFFSET_EE} m (x_1, y_1, x_2, y_2)")
    if name == "disturbed":
        # the box is not a tracked coordinate in free motion: pushing it moves the contact times
        # without adding to either controller's tracking error (disturbed_ee_push does both)
        d = _pulse(t_contact - DISTURB_LEAD, DISTURB_DURATION, _generalized(box=(DISTURB_BOX_FORCE, 0.0, 0.0)))
        return ScenarioSetup(q0, d, f"{DISTURB_BOX_FORCE:.0f} N push of the box towards end effector 2 for "
                                    f"{DISTURB_DURATION * 1e3:.0f} ms, from {DISTURB_LEAD * 1e3:.0f} ms before "
                                    "the mean first contact: end effector 2 touches clearly earlier, end "
                                    "effector 1 later")
    if name == "disturbed_ee_push":
        d = _pulse(t_contact - DISTURB_EE_LEAD, DISTURB_EE_DURATION, _generalized(ee=DISTURB_EE_FORCE))
        return ScenarioSetup(q0, d, f"{DISTURB_EE_FORCE[0]:.0f} N push of both end effectors towards the box for "
                                    f"{DISTURB_EE_DURATION * 1e3:.0f} ms, {DISTURB_EE_LEAD * 1e3:.0f} ms before "
                                    "the mean first contact: both contacts come clearly (~30 ms) earlier")
    if name == "reversed":
        t_shelf = float(task["events_mean"]["first_shelf_contact"])
        # tilt the box against the demonstrated majority: press down the side that landed last
        sign = 1.0 if task.get("first_corner_majority") == "right" else -1.0
        f = REVERSE_FORCE * np.array([0.0, -sign, 0.0, sign])
        d = _pulse(t_shelf - REVERSE_LEAD, REVERSE_DURATION, _generalized(ee=f))
        return ScenarioSetup(q0, d, f"vertical forces {f.tolist()} N on the end effectors for "
                                    f"{REVERSE_DURATION * 1e3:.0f} ms, {REVERSE_LEAD * 1e3:.0f} ms before the "
                                    "mean shelf contact: tilts the box so that the corners land in the opposite "
                                    "order from the demonstrated majority")
    if name == "impact_timing_early":
        # "grasp impact" = the first end-effector contact t_0^1. The box is moved towards end effector 1
        # so that its left side lies where end effector 1's learned (extended, impact-free) reference is
        # 30 ms before the demonstrated mean first contact: end effector 1 then touches first, at about
        # that time, and nothing touches the box before.
        t_target = t_contact - TIMING_SHIFT_S
        w = params.model.w_b
        x_side = float(model_ref.q_ref(t_target, 0)[0])
        dx = q0[0] - (x_side + w / 2)
        q0[0] = x_side + w / 2
        return ScenarioSetup(q0, None, f"box moved by {-dx * 1e3:+.1f} mm towards end effector 1: the first "
                                       f"contact comes {TIMING_SHIFT_S * 1e3:.0f} ms before the demonstrated "
                                       "mean first contact")
    if name == "impact_timing_late":
        # Moving the box sideways cannot delay the first contact (the other end effector then hits
        # earlier). The box stays at the mean demonstrated pose and a steady load that the controller
        # does not model holds each end effector ~TIMING_SHIFT_S behind its reference, with no
        # velocity error (late_load); it lets go at the end effector's contact, so the grasp is the
        # controller's alone.
        f = late_load(model_ref, t_contact, params)
        return ScenarioSetup(q0, FreeMotionLoad(f, LATE_LOAD_RAMP),
                             f"outward loads of {abs(f[0]):.1f} N and {abs(f[2]):.1f} N on the end effectors "
                             f"(ramped in over {LATE_LOAD_RAMP * 1e3:.0f} ms, each released at its end "
                             f"effector's contact) hold them {TIMING_SHIFT_S * 1e3:.0f} ms behind their "
                             "references: both contacts come ~30 ms later")
    # impact_timing_late_pulse: the earlier variant
    d = _pulse(t_contact - LATE_PULSE_LEAD, LATE_PULSE_DURATION, _generalized(ee=LATE_PULSE_FORCE))
    return ScenarioSetup(q0, d, f"{abs(LATE_PULSE_FORCE[0]):.0f} N pull of both end effectors away from the box "
                                f"for {LATE_PULSE_DURATION * 1e3:.0f} ms, {LATE_PULSE_LEAD * 1e3:.0f} ms before "
                                f"the mean first contact: both contacts come ~{TIMING_SHIFT_S * 1e3:.0f} ms later")


# --------------------------------------------------------------------------
# metrics


def tracking_error(log: RolloutLog, controller, *, angle: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller's own tracking error per sample.

    Returns:
        t (N,), e_pos (N,), e_vel (N,): norms of the position [m] and velocity
        [m/s] error of the current mode's *translational* task coordinates (the
        end effectors' x, y in free motion; the box's x_b, y_b in lifting)
        against the reference the controller tracks (RS: the current mode's
        extended reference; classical: alpha(t)). With ``angle=True``: the box
        angle error [rad] and its rate [rad/s] where the box is tracked
        instead (NaN elsewhere). NaN wherever the controller feeds back no
        error (the impact phases of RS and ``classical``, after ``placed``).
    """
    n = len(log)
    ep, ev = np.full(n, np.nan), np.full(n, np.nan)
    grasped = ee_grasp_mask(log, controller.params)
    for k in range(n):
        mode = tuple(int(x) for x in log.mode[k])
        ref = controller.tracking_reference(float(log.t[k]), mode, bool(grasped[k]))
        if ref is None:
            continue
        ee_task = len(ref[0]) == 4          # end-effector tasks: x_1, y_1, x_2, y_2; box tasks: 3
        if angle and ee_task:
            continue
        if ee_task:
            idx, sl = slice(0, 4), EE
        elif angle:
            idx, sl = slice(2, 3), slice(THETA, THETA + 1)
        else:
            idx, sl = slice(0, 2), BOX_POS
        ep[k] = np.linalg.norm(ref[0][idx] - log.q[k, sl])
        ev[k] = np.linalg.norm(ref[1][idx] - log.qd[k, sl])
    return log.t, ep, ev


def metrics(log: RolloutLog, controller, task: dict[str, Any], params: Params) -> dict[str, Any]:
    """Every number reported per execution (documented in the README)."""
    t, ep, ev = tracking_error(log, controller)
    _, ea, ew = tracking_error(log, controller, angle=True)

    def _max(x, mask):
        x = x[mask & np.isfinite(x)]
        return float(x.max()) if x.size else None

    min_lam = log.lambda_N[:, C_EE].min(axis=1)
    near = np.zeros(len(log), dtype=bool)
    for e in EVENTS:
        te = log.events[e]
        if math.isfinite(te):
            near |= np.abs(t - te) <= NEAR_IMPACT_WINDOW
    per_event = {}
    for e in EVENTS:
        te = log.events[e]
        w = np.abs(t - te) <= NEAR_IMPACT_WINDOW if math.isfinite(te) else np.zeros(len(log), dtype=bool)
        per_event[e] = {"position": _max(ep, w), "velocity": _max(ev, w),
                        "angle_rad": _max(ea, w), "angle_rate_radps": _max(ew, w)}
    # the same error near the *demonstrated* mean event times tau (fig. 2-1a: a time-indexed error
    # peaks between tau and the actual event, and a run that never reaches an event has no window)
    near_demo = np.zeros(len(log), dtype=bool)
    for e in EVENTS:
        te = task.get("events_mean", {}).get(e)
        if te is not None and math.isfinite(te):
            near_demo |= np.abs(t - te) <= NEAR_IMPACT_WINDOW
    pose = log.q[-1, BOX]
    target = np.array(task["final_box_pose_mean"])
    lift = log.mode_mask(LIFT)
    ramp_end = log.events["grasp_complete"] + params.controller.delta_st
    steady = lift & (t > ramp_end)
    on = ee_touching(log, params)
    contact = [float(t[np.argmax(on[:, j])]) if on[:, j].any() else None for j in range(2)]
    rms = {}
    for name, mode in (("mode0", FREE), ("mode1", LIFT)):
        m = log.mode_mask(mode) & np.isfinite(ep)
        rms[name] = {"position": float(np.sqrt(np.mean(ep[m] ** 2))) if m.any() else None,
                     "velocity": float(np.sqrt(np.mean(ev[m] ** 2))) if m.any() else None}

    return {
        "success": bool(log.success), "failure": log.failure,
        "events": {k: (v if math.isfinite(v) else None) for k, v in log.events.items()},
        "first_ee": log.first_ee, "first_corner": log.first_corner,
        "ee_contact_times": contact,
        "final_box_pose": pose.tolist(),
        "placement_error_m": float(np.linalg.norm(pose[:2] - target[:2])),
        "min_normal_force_N_mode1": (float(min_lam[lift].min()) if lift.any() else None),
        "min_normal_force_N_mode1_after_ramp": (float(min_lam[steady].min()) if steady.any() else None),
        "peak_error_near_impacts": {"position": _max(ep, near), "velocity": _max(ev, near),
                                    "per_event": per_event},
        "peak_error_near_demonstrated_impacts": {"position": _max(ep, near_demo), "velocity": _max(ev, near_demo)},
        "peak_angle_error_near_impacts": {"angle_rad": _max(ea, near), "angle_rate_radps": _max(ew, near)},
        "peak_input_near_impacts_N": _max(np.abs(log.u).max(axis=1), near),
        "rms_tracking_error": rms,
    }


# --------------------------------------------------------------------------
# one execution


def make_controller(kind: str, model, params: Params):
    """``"rs"`` (mean extended references), ``"classical"`` or ``"classical_no_interim"`` (model.classical)."""
    if kind == "rs":
        return RSController(params, model.reference())
    if kind in ("classical", "classical_no_interim"):
        if model.classical is None:
            raise InputError("this model file holds no classical baseline; re-run 'impact-lfd learn'")
        cls = ClassicalController if kind == "classical" else ClassicalNoInterimController
        return cls(params, model.classical)
    raise InputError(f"unknown controller {kind!r}; use one of {', '.join(CONTROLLERS)}")


def run_execution(model, scenario: str, controller: str = "rs", plant: str = "mujoco",
                  params: Params | None = None) -> tuple[RolloutLog, dict[str, Any]]:
    """One execution of ``model`` in ``scenario``; returns (log, metrics)."""
    from impact_lfd.demos import make_plant

    params = params or (Params.from_dict(model.params) if model.params else Params())
    task = model.provenance.get("task")
    if task is None:
        raise InputError("this model file holds no task statistics; re-run 'impact-lfd learn'")
    ctrl = make_controller(controller, model, params)
    setup = scenario_setup(scenario, task, model.reference(), params)
    log = rollout(make_plant(plant, params), ctrl, params, setup.q0, disturbance=setup.disturbance,
                  meta={"scenario": scenario, "description": setup.description})
    m = metrics(log, ctrl, task, params)
    m["scenario"], m["controller"], m["plant"] = scenario, controller, plant
    m["description"] = setup.description
    log.meta["metrics"] = m
    return log, m



