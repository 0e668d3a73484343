"""Execution of a learned model: reference spreading against the classical baselines (sec. 4-6).

The controllers are registered in :data:`impact_lfd.registry.CONTROLLERS`
(defined in :mod:`impact_lfd.control.controllers`):

* ``rs`` -- IA-LfD: in each non-impact mode the QPs of section 4-3 track the
  mean of that mode's extended ProMP with the reference-spreading error (3-19)
  and zero reference acceleration (4-30); in the impact phases the learned
  feedforward u_ff(t, i) (3-16, 4-14, 4-24).
* ``classical`` -- the textbook time-indexed tracker of fig. 2-1a: one ProMP
  over whole, unsegmented demonstrations gives alpha(t), and e(t) = alpha(t)
  - x(t) is fed back at every instant, through the impacts. Its task set
  switches when both end effectors touch the box at the same sample.
* ``classical_interim`` -- the same alpha(t) with RS's contact-triggered
  impact phases: it differs from RS in the error definition only, and shows
  how much of RS's gain the impact phases alone give.

Scenarios (:mod:`impact_lfd.scenarios`, registered in
:data:`impact_lfd.registry.SCENARIOS`) perturb the mean demonstrated initial
state or add an external force; :func:`metrics` defines every number
reported per run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.log import EVENTS, FREE, IMPACT1, IMPACT2, LIFT, RolloutLog
from impact_lfd.params import Params
from impact_lfd.registry import CONTROLLERS as CONTROLLER_REGISTRY
from impact_lfd.registry import SCENARIOS as SCENARIO_REGISTRY
from impact_lfd.rollout import ee_touching, rollout
from impact_lfd.scenarios import FreeMotionLoad, ScenarioSetup, late_load, scenario_setup  # noqa: F401
from impact_lfd.state import BOX, BOX_POS, C_EE, EE, THETA

#: window around each event for the "near impacts" metrics [s]
NEAR_IMPACT_WINDOW = 0.05


def __getattr__(name: str):
    # the registries' current names, read when asked for (never a copied list)
    if name == "SCENARIOS":
        return tuple(SCENARIO_REGISTRY.names("reproduce"))
    if name == "ALL_SCENARIOS":
        return tuple(SCENARIO_REGISTRY.names())
    if name == "CONTROLLERS":
        return tuple(CONTROLLER_REGISTRY.names())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def ee_grasp_mask(log: RolloutLog, params: Params) -> np.ndarray:
    """Per sample: have both end effectors touched the box at one sample yet (:func:`ee_touching`)?

    The contact-triggered switch of ``classical``'s task set, read
    back from the log.
    """
    both = ee_touching(log, params).all(axis=1)
    return np.maximum.accumulate(both) if both.size else both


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
    t, ep, ev, ea, ew = tracking_errors(log, controller)
    return (t, ea, ew) if angle else (t, ep, ev)


def tracking_errors(log: RolloutLog, controller) -> tuple[np.ndarray, ...]:
    """Both of :func:`tracking_error`'s answers from one evaluation of the references:
    (t, e_pos, e_vel, e_angle, e_angle_rate)."""
    n = len(log)
    ep, ev = np.full(n, np.nan), np.full(n, np.nan)
    ea, ew = np.full(n, np.nan), np.full(n, np.nan)
    grasped = ee_grasp_mask(log, controller.params)
    # one reference evaluation per run of samples that share (mode, grasped): arrays of times
    key = np.column_stack([log.mode, grasped]) if n else np.zeros((0, 3), dtype=np.int64)
    groups, inverse = np.unique(key, axis=0, return_inverse=True)
    for g, (mi, mk, gr) in enumerate(groups.tolist()):
        rows = np.flatnonzero(inverse.reshape(-1) == g)
        ref, rows = _tracking_rows(controller, log.t, rows, (int(mi), int(mk)), bool(gr))
        if ref is None:
            continue
        ee_task = ref[0].shape[1] == 4      # end-effector tasks: x_1, y_1, x_2, y_2; box tasks: 3
        parts = [(slice(0, 4), EE, ep, ev)] if ee_task else [(slice(0, 2), BOX_POS, ep, ev),
                                                            (slice(2, 3), slice(THETA, THETA + 1), ea, ew)]
        for idx, sl, e_p, e_v in parts:
            e_p[rows] = np.linalg.norm(ref[0][:, idx] - log.q[rows, sl], axis=1)
            e_v[rows] = np.linalg.norm(ref[1][:, idx] - log.qd[rows, sl], axis=1)
    return log.t, ep, ev, ea, ew


def _tracking_rows(controller, t: np.ndarray, rows: np.ndarray, mode, grasped: bool):
    """(reference, rows) at the samples ``rows``; the samples outside the reference's domain are dropped.

    A run that ended past the end of a learned reference (a DomainError ended it) logs that last
    sample; the controller fed back no error there, so it gets none (NaN).
    """
    from impact_lfd.errors import DomainError

    try:
        return controller.tracking_reference(t[rows], mode, grasped), rows
    except DomainError:
        keep = []
        for k in rows.tolist():
            try:
                controller.tracking_reference(float(t[k]), mode, grasped)
            except DomainError:
                continue
            keep.append(k)
        if not keep:
            return None, rows
        keep = np.array(keep)
        return controller.tracking_reference(t[keep], mode, grasped), keep


def impact_phase_contact(log: RolloutLog, params: Params) -> dict[str, Any]:
    """Does the first end effector (first corner) stay in contact through the first (second) impact phase?

    Figs. 4-12 and 4-14 of the thesis show them staying in contact. Per impact
    phase, for the contact that opened it: ``separations`` (contact -> no
    contact transitions), ``longest_gap_ms``, ``largest_separation_mm`` (the
    most negative indentation) and ``contact_fraction`` (of the phase's
    samples). End-effector contact is :func:`~impact_lfd.rollout.ee_touching`;
    a corner's is delta > 0 (4-9, 4-10). None where the phase did not happen.
    """
    on_ee = ee_touching(log, params)
    out: dict[str, Any] = {}
    for key, mode, first, base in (("first_impact", IMPACT1, log.first_ee, 0),
                                   ("second_impact", IMPACT2, log.first_corner, 2)):
        mask = log.mode_mask(mode)
        if first is None or not mask.any():
            out[key] = None
            continue
        j = base + (0 if first == "left" else 1)
        on = on_ee[mask, j] if base == 0 else log.delta[mask, j] > 0.0
        gaps, run, longest = 0, 0, 0
        for k in range(on.size):
            if on[k]:
                run = 0
            else:
                if run == 0 and k > 0 and on[k - 1]:
                    gaps += 1
                run += 1
                longest = max(longest, run)
        dt = log.dt if len(log) > 1 else params.sim.dt
        out[key] = {"contact": ("end effector " if base == 0 else "corner ") + first,
                    "duration_ms": float(on.size * dt * 1e3), "separations": gaps,
                    "longest_gap_ms": float(longest * dt * 1e3),
                    "largest_separation_mm": float(max(0.0, -log.delta[mask, j].min()) * 1e3),
                    "contact_fraction": float(on.mean())}
    return out


def metrics(log: RolloutLog, controller, task: dict[str, Any], params: Params) -> dict[str, Any]:
    """Every number reported per execution (documented in the README)."""
    t, ep, ev, ea, ew = tracking_errors(log, controller)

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
        "impact_phase_contact": impact_phase_contact(log, params),
    }


# --------------------------------------------------------------------------
# one execution


def make_controller(kind: str, model, params: Params, solver: str | None = None):
    """The registered controller ``kind`` for ``model`` (see :data:`impact_lfd.registry.CONTROLLERS`)."""
    return CONTROLLER_REGISTRY.get(kind)(model, params, solver=solver)


def run_execution(model, scenario, controller: str = "rs", plant: str = "mujoco", params: Params | None = None,
                  *, solver: str | None = None, detector="contact", timer=None
                  ) -> tuple[RolloutLog, dict[str, Any]]:
    """One execution of ``model`` in ``scenario`` (a registered name or a Scenario); returns (log, metrics).

    ``detector``: a registered detector name (:data:`impact_lfd.registry.DETECTORS`) or a detector object.
    """
    from impact_lfd.registry import DETECTORS, PLANTS
    from impact_lfd.scenarios import Scenario

    params = params or (Params.from_dict(model.params) if model.params else Params())
    task = model.provenance.get("task")
    if task is None:
        raise InputError("this model file holds no task statistics; re-run 'impact-lfd learn'")
    sc = scenario if isinstance(scenario, Scenario) else SCENARIO_REGISTRY.get(scenario)
    ctrl = make_controller(controller, model, params, solver)
    make_plant = PLANTS.get(plant)
    setup = scenario_setup(sc, task, model.reference(), params)
    if not isinstance(detector, str):
        det = detector
    elif setup.initial_mode == FREE:
        det = DETECTORS.get(detector)(params)
    else:
        try:
            det = DETECTORS.get(detector)(params, initial_mode=setup.initial_mode)
        except TypeError:
            raise InputError(f"scenario {sc.name!r} starts in mode {setup.initial_mode}; the {detector!r} "
                             "detector starts in free motion only (use --detector contact)") from None
    log = rollout(make_plant(params), ctrl, params, setup.q0, setup.qd0, t0=setup.t0,
                  disturbance=setup.disturbance, meta={"scenario": sc.name, "description": setup.description},
                  detector=det, timer=timer)
    m = metrics(log, ctrl, task, params)
    m["scenario"], m["controller"], m["plant"] = sc.name, controller, plant
    m["description"] = setup.description
    log.meta["metrics"] = m
    return log, m


def run_conditioned(model, dx: float, dh: float, condition: bool = True, controller: str = "rs",
                    plant: str = "mujoco", params: Params | None = None, *, solver: str | None = None,
                    detector="contact") -> tuple[RolloutLog, dict[str, Any]]:
    """One execution on a new task instance: the box ``dx`` [m] to the side, the shelf top ``dh`` [m] up.

    With ``condition`` the ProMPs are conditioned on the instance (Gaussian conditioning of the weights,
    :mod:`impact_lfd.generalization`); without, the unconditioned mean runs on it. Raises
    :class:`~impact_lfd.errors.ConditioningError` (with the supported range) before any rollout when
    (dx, dh) is out of reach.
    """
    from impact_lfd.generalization import run_conditioned as _run

    return _run(model, dx, dh, condition, controller, plant, params, solver=solver, detector=detector)
