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
  classical reference holds its last value.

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
from impact_lfd.rollout import Controller, rollout
from impact_lfd.state import BOX, BOX_POS, C_EE, EE, NU, THETA

SCENARIOS = ("nominal", "offset", "disturbed", "reversed", "impact_timing_late", "impact_timing_early")
CONTROLLERS = ("rs", "classical")
#: window around each event for the "near impacts" metrics [s]
NEAR_IMPACT_WINDOW = 0.05


class RSController(Controller):
    """Reference spreading with the learned extended references (see module docstring)."""

    name = "rs"

    def __init__(self, params: Params, reference):
        super().__init__(params)
        self.ref = reference

    def tracking_reference(self, t: float, mode) -> tuple[np.ndarray, np.ndarray] | None:
        """(q_ref, qd_ref) of the task coordinates of ``mode`` at t, or None in impact phases."""
        if mode == FREE:
            return self.ref.q_ref(t, 0), self.ref.qd_ref(t, 0)
        if mode == LIFT:
            return self.ref.q_ref(t, 1), self.ref.qd_ref(t, 1)
        return None

    def __call__(self, t, s, c, tracker):
        mode = tracker.mode
        zero4, zero3 = np.zeros(4), np.zeros(3)
        if mode == FREE:
            self.last_u = self._solve_free(t, s, self.ref.q_ref(t, 0), self.ref.qd_ref(t, 0), zero4)
        elif mode == IMPACT1:
            self.last_u = self.ref.u_ff(t, 0)                      # (3-16), (4-14)
        elif mode == LIFT:
            self.last_u = self._solve_lift(t, s, self.ref.q_ref(t, 1), self.ref.qd_ref(t, 1), zero3,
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

    def _t(self, t: float) -> float:
        lo, hi = self.ref.domain
        return min(max(t, lo), hi)

    def tracking_reference(self, t: float, mode):
        tt = self._t(t)
        if mode == FREE:
            return self.ref.q_ref(tt)[EE], self.ref.qd_ref(tt)[EE]
        if mode == LIFT:
            return self.ref.q_ref(tt)[BOX], self.ref.qd_ref(tt)[BOX]
        return None

    def __call__(self, t, s, c, tracker):
        mode = tracker.mode
        tt = self._t(t)
        if mode == FREE:
            self.last_u = self._solve_free(t, s, self.ref.q_ref(tt)[EE], self.ref.qd_ref(tt)[EE], np.zeros(4))
        elif mode == LIFT:
            self.last_u = self._solve_lift(t, s, self.ref.q_ref(tt)[BOX], self.ref.qd_ref(tt)[BOX], np.zeros(3),
                                           self.ref.lambda_ref(tt), tracker.events["grasp_complete"])
        elif mode != DONE:
            self.last_u = self.ref.u_ff(tt)
        return self.last_u


# --------------------------------------------------------------------------
# scenarios


@dataclass
class ScenarioSetup:
    """Initial state and optional external input of one scenario."""

    q0: np.ndarray
    disturbance: Any = None
    description: str = ""


def _pulse(t0: float, duration: float, force: np.ndarray):
    force = np.asarray(force, float)
    zero = np.zeros(NU)

    def disturbance(t: float) -> np.ndarray:
        return force if t0 <= t < t0 + duration else zero

    return disturbance


#: scenario constants [m, s, N]
OFFSET_EE = (-0.02, 0.02, 0.015, -0.015)    # initial offsets of x_1, y_1, x_2, y_2 (figs. 4-11, 4-13)
DISTURB_LEAD = 0.10                         # disturbed: push starts this long before the mean first contact
DISTURB_DURATION = 0.05
DISTURB_FORCE = (30.0, 0.0, -30.0, 0.0)     # pushes both end effectors towards the box: both contacts earlier
TIMING_SHIFT_S = 0.03                       # impact_timing_*: 30 ms
LATE_LEAD = 0.08                            # impact_timing_late: hold-back pulse this long before the mean contact
LATE_DURATION = 0.06
LATE_FORCE = (-40.0, 0.0, 40.0, 0.0)        # pulls both end effectors away from the box: both contacts later
REVERSE_LEAD = 0.15                         # reversed: torque pulse starts this long before the shelf contact
REVERSE_DURATION = 0.10
REVERSE_FORCE = 3.0                         # +- vertical forces on the two end effectors


def scenario_setup(name: str, task: dict[str, Any], model_ref=None, params: Params | None = None) -> ScenarioSetup:
    """Initial state and disturbance of scenario ``name``.

    Args:
        task: ``demos.task_statistics`` of the demonstrations (mean initial state,
            mean event and contact times, majority corner order).
    """
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; valid scenarios: {', '.join(SCENARIOS)}")
    q0 = np.array(task["q0_mean"], dtype=float)
    t_contact = float(task["events_mean"]["first_ee_contact"])
    if name == "nominal":
        return ScenarioSetup(q0, None, "the mean demonstrated initial state")
    if name == "offset":
        q0[EE] += np.array(OFFSET_EE)
        return ScenarioSetup(q0, None, f"end effectors start offset by {OFFSET_EE} m (x_1, y_1, x_2, y_2)")
    if name == "disturbed":
        d = _pulse(t_contact - DISTURB_LEAD, DISTURB_DURATION, DISTURB_FORCE)
        return ScenarioSetup(q0, d, f"{DISTURB_FORCE[0]:.0f} N push of both end effectors towards the box for "
                                    f"{DISTURB_DURATION * 1e3:.0f} ms, {DISTURB_LEAD * 1e3:.0f} ms before "
                                    "the mean first contact: both contacts come clearly (~30 ms) earlier")
    if name == "reversed":
        t_shelf = float(task["events_mean"]["first_shelf_contact"])
        # tilt the box against the demonstrated majority: press down the side that landed last
        sign = 1.0 if task.get("first_corner_majority") == "right" else -1.0
        f = REVERSE_FORCE * np.array([0.0, -sign, 0.0, sign])
        d = _pulse(t_shelf - REVERSE_LEAD, REVERSE_DURATION, f)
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
        w = (params or Params()).model.w_b
        x_side = float(model_ref.q_ref(t_target, 0)[0]) if model_ref is not None else q0[0] - w / 2
        dx = q0[0] - (x_side + w / 2)
        q0[0] = x_side + w / 2
        return ScenarioSetup(q0, None, f"box moved by {-dx * 1e3:+.1f} mm towards end effector 1: the first "
                                       f"contact comes {TIMING_SHIFT_S * 1e3:.0f} ms before the demonstrated "
                                       "mean first contact")
    # impact_timing_late: moving the box sideways cannot delay the first contact (the other end effector
    # then hits earlier and pushes the box back), so the box stays at the mean demonstrated pose and a
    # short pulse holds both end effectors back: both contacts (the grasp impact) come ~30 ms later.
    d = _pulse(t_contact - LATE_LEAD, LATE_DURATION, LATE_FORCE)
    return ScenarioSetup(q0, d, f"{abs(LATE_FORCE[0]):.0f} N pull of both end effectors away from the box for "
                                f"{LATE_DURATION * 1e3:.0f} ms, {LATE_LEAD * 1e3:.0f} ms before the mean first "
                                f"contact: both contacts come ~{TIMING_SHIFT_S * 1e3:.0f} ms later")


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
        angle error [rad] and its rate [rad/s] in lifting instead (NaN in free
        motion). NaN in impact phases, where no error is fed back.
    """
    n = len(log)
    ep, ev = np.full(n, np.nan), np.full(n, np.nan)
    for k in range(n):
        mode = tuple(int(x) for x in log.mode[k])
        if angle and mode != LIFT:
            continue
        ref = controller.tracking_reference(float(log.t[k]), mode)
        if ref is None:
            continue
        if mode == FREE:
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
    pose = log.q[-1, BOX]
    target = np.array(task["final_box_pose_mean"])
    lift = log.mode_mask(LIFT)
    ramp_end = log.events["grasp_complete"] + params.controller.delta_st
    steady = lift & (t > ramp_end)
    on = log.delta[:, C_EE] > 0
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
        "peak_angle_error_near_impacts": {"angle_rad": _max(ea, near), "angle_rate_radps": _max(ew, near)},
        "peak_input_near_impacts_N": _max(np.abs(log.u).max(axis=1), near),
        "rms_tracking_error": rms,
    }


# --------------------------------------------------------------------------
# one execution


def make_controller(kind: str, model, params: Params):
    """``"rs"`` (mean extended references) or ``"classical"`` (model.classical)."""
    if kind == "rs":
        return RSController(params, model.reference())
    if kind == "classical":
        if model.classical is None:
            raise InputError("this model file holds no classical baseline; re-run 'impact-lfd learn'")
        return ClassicalController(params, model.classical)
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



