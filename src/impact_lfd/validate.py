"""Cross-validation of MuJoCo against the thesis's ODE model (eq. 4-2).

Each canonical case runs open loop (constant inputs) on both plants from the
same initial state; :func:`run_validation` returns the metrics per case and
plant in the shape of ``validate.json``::

    {"drop": {"ode": {...}, "mujoco": {...}, "relative_error": {...}},
     "corner_drop": {...}, "squeeze": {...}, "push": {...}}

Cases (all with the end effectors held against gravity unless they take part):

* ``drop``: the flat box touching the floor, moving down at 0.5 m/s.
  ``fitted_stiffness_Npm`` is the least-squares slope of the total floor
  force against the mean corner indentation during the first compression
  (2 k for the thesis model), fit jointly with a damping term and an offset;
  ``static_penetration_m`` comes from a second
  run released at rest (its mean indentation over the last 0.2 s).
* ``corner_drop``: the box tilted by 3 degrees, landing on one corner first.
* ``squeeze``: the box held in the air by both end effectors at 20 N each.
* ``push``: end effector 1 pushes the box along the floor with 15 N.
* ``task``: the closed loop, one demonstration with the same reference and
  seed on both plants (event times, orders, final pose, min lifting force).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from impact_lfd.params import Params
from impact_lfd.state import C_CORNER, C_EE, EE1, EE2, Plant, State

CASES = ("drop", "corner_drop", "squeeze", "push", "task")
DROP_SPEED = 0.5          # [m/s]
CORNER_TILT_DEG = 3.0     # [deg]
SQUEEZE_FORCE = 20.0      # [N]
PUSH_FORCE = 15.0         # [N]
PUSH_HEIGHT = 0.015       # [m] contact height of the push, low so the box does not rock


@dataclass
class Trace:
    """Time series of one open-loop run, sampled every control period."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    delta: np.ndarray
    lambda_N: np.ndarray
    lambda_T: np.ndarray


def run_open_loop(plant: Plant, state: State, u: np.ndarray, duration: float) -> Trace:
    """Run ``plant`` from ``state`` with constant input ``u`` for ``duration`` [s]."""
    plant.reset(state)
    n = int(round(duration / plant.params.sim.dt)) + 1
    t = np.empty(n)
    q = np.empty((n, 7))
    qd = np.empty((n, 7))
    de = np.empty((n, 4))
    lN = np.empty((n, 4))
    lT = np.empty((n, 4))
    for i in range(n):
        s = plant.state
        c = plant.contacts()
        t[i], q[i], qd[i] = s.t, s.q, s.qd
        de[i], lN[i], lT[i] = c.delta, c.lambda_N, c.lambda_T
        if i < n - 1:
            plant.step(u)
    return Trace(t, q, qd, de, lN, lT)


def _hold(params: Params) -> np.ndarray:
    """Input that holds both end effectors against gravity."""
    m = params.model
    return np.array([0.0, m.m_1 * m.g, 0.0, m.m_2 * m.g])


def _far_ees(q: np.ndarray) -> np.ndarray:
    q = q.copy()
    q[EE1] = [-1.0, 0.5]
    q[EE2] = [2.0, 0.5]
    return q


def _first_interval(mask: np.ndarray) -> tuple[int, int] | None:
    """(first index where mask is True, first index after that where it is False)."""
    on = np.flatnonzero(mask)
    if on.size == 0:
        return None
    i0 = int(on[0])
    off = np.flatnonzero(~mask[i0:])
    return (i0, i0 + int(off[0])) if off.size else (i0, len(mask))


def _crossing(t: np.ndarray, x: np.ndarray, i: int) -> float:
    """Time where x crosses 0 between samples i-1 and i (linear interpolation)."""
    if i == 0:
        return float(t[0])
    x0, x1 = x[i - 1], x[i]
    return float(t[i - 1] + (t[i] - t[i - 1]) * x0 / (x0 - x1)) if x0 != x1 else float(t[i])


def case_drop(make_plant: Callable[[], Plant], params: Params) -> tuple[dict[str, float], dict[str, Trace]]:
    mp = params.model
    q0 = _far_ees(np.array([0.4, mp.h_b / 2, 0.0, 0, 0, 0, 0]))
    qd0 = np.zeros(7)
    qd0[1] = -DROP_SPEED
    plant = make_plant()
    tr = run_open_loop(plant, State(q0, qd0), _hold(params), 0.15)
    F = tr.lambda_N[:, C_CORNER].sum(axis=1)
    dmean = tr.delta[:, C_CORNER].mean(axis=1)
    iv = _first_interval(F > 0)
    out: dict[str, float] = {}
    if iv is None:
        raise RuntimeError("drop: the box never touched the floor")
    i0, i1 = iv
    out["peak_force_N"] = float(F[i0:i1].max())
    if i1 < len(F):
        # touch-down and lift-off instants interpolated where the mean indentation crosses 0;
        # the rebound velocity is extrapolated back to lift-off under gravity (free flight)
        t_on = _crossing(tr.t, dmean, i0)
        t_off = _crossing(tr.t, dmean, i1)
        out["contact_duration_s"] = float(t_off - t_on)
        out["rebound_velocity_mps"] = float(tr.qd[i1, 1] + mp.g * (tr.t[i1] - t_off))
    else:
        out["contact_duration_s"] = out["rebound_velocity_mps"] = math.nan
    ipk = i0 + int(np.argmax(F[i0:i1]))
    sel = slice(i0, ipk + 1)  # compression phase
    ddot = tr.qd[sel, 1] * -1.0
    A = np.stack([dmean[sel], ddot, np.ones(ipk + 1 - i0)], axis=1)
    out["fitted_stiffness_Npm"] = float(np.linalg.lstsq(A, F[sel], rcond=None)[0][0])
    # static penetration: released at rest, touching
    plant2 = make_plant()
    tr2 = run_open_loop(plant2, State(q0, np.zeros(7)), _hold(params), 0.6)
    last = tr2.t >= tr2.t[-1] - 0.2
    out["static_penetration_m"] = float(tr2.delta[last][:, C_CORNER].mean())
    return out, {"drop": tr, "rest": tr2}


def case_corner_drop(make_plant, params):
    mp = params.model
    th = math.radians(CORNER_TILT_DEG)
    # lowest (left) corner just touching: y_b = w/2 sin + h/2 cos
    yb = mp.w_b / 2 * math.sin(th) + mp.h_b / 2 * math.cos(th)
    q0 = _far_ees(np.array([0.4, yb, th, 0, 0, 0, 0]))
    qd0 = np.zeros(7)
    qd0[1] = -DROP_SPEED
    tr = run_open_loop(make_plant(), State(q0, qd0), _hold(params), 0.15)
    on = tr.delta[:, C_CORNER] > 0
    first = [int(np.argmax(on[:, j])) if on[:, j].any() else None for j in range(2)]
    if first[0] is None and first[1] is None:
        raise RuntimeError("corner_drop: no corner touched the floor")
    order = sorted((f, j) for j, f in enumerate(first) if f is not None)
    out = {"first_contact_corner": "left" if order[0][1] == 0 else "right",
           "time_between_corner_contacts_s":
               float(tr.t[order[1][0]] - tr.t[order[0][0]]) if len(order) == 2 else math.nan}
    return out, {"corner_drop": tr}


def case_squeeze(make_plant, params):
    mp = params.model
    pen = SQUEEZE_FORCE / mp.k_ccm  # start at the static indentation
    xb, yb = 0.4, 0.5
    q0 = np.array([xb, yb, 0.0, xb - mp.w_b / 2 + pen, yb, xb + mp.w_b / 2 - pen, yb])
    lift = (mp.m_b + mp.m_1 + mp.m_2) * mp.g / 2
    u = np.array([SQUEEZE_FORCE, lift, -SQUEEZE_FORCE, lift])
    tr = run_open_loop(make_plant(), State(q0, np.zeros(7)), u, 1.0)
    last = tr.t >= 0.5
    slip = tr.qd[last][:, 1] - 0.5 * (tr.qd[last][:, EE1][:, 1] + tr.qd[last][:, EE2][:, 1])
    out = {"penetration_m": float(tr.delta[last][:, C_EE].mean()),
           "normal_force_N": float(tr.lambda_N[last][:, C_EE].mean()),
           "normal_force_asymmetry_N": float(np.abs(tr.lambda_N[last][:, 0] - tr.lambda_N[last][:, 1]).max()),
           "slip_velocity_mps": float(slip.mean())}
    return out, {"squeeze": tr}


def case_push(make_plant, params):
    mp = params.model
    pen = PUSH_FORCE / 2 / mp.k_ccm
    xb = 0.0  # far from the shelf: the box slides ~0.2 m
    q0 = np.array([xb, mp.h_b / 2 - mp.m_b * mp.g / (2 * mp.k_ccm), 0.0,
                   xb - mp.w_b / 2 + pen, PUSH_HEIGHT, 2.0, 0.5])
    u = _hold(params)
    u[0] = PUSH_FORCE
    tr = run_open_loop(make_plant(), State(q0, np.zeros(7)), u, 0.3)
    sl = tr.t >= 0.05
    fr = tr.lambda_T[sl][:, C_CORNER].sum(axis=1)
    fn = tr.lambda_N[sl][:, C_CORNER].sum(axis=1)
    ts, vs = tr.t[sl], tr.qd[sl][:, 0]
    out = {"friction_force_N": float(fr.mean()),
           "effective_mu": float(fr.mean() / fn.mean()),
           "acceleration_mps2": float((vs[-1] - vs[0]) / (ts[-1] - ts[0])),
           "coulomb_force_N": float(mp.mu_w * mp.m_b * mp.g)}
    return out, {"push": tr}


TASK_SEED = 0


def case_task(make_plant, params):
    """The closed loop: demonstration 0 of seed :data:`TASK_SEED` (same reference on both plants)."""
    from impact_lfd.demos import demo_rngs, run_demo
    from impact_lfd.log import LIFT

    log = run_demo(params, demo_rngs(TASK_SEED, 1)[0], plant=make_plant())
    lift = log.mode_mask(LIFT)
    out = {"success": bool(log.success), "failure": log.failure,
           "events": {k: (v if math.isfinite(v) else None) for k, v in log.events.items()},
           "first_ee": log.first_ee, "first_corner": log.first_corner,
           "final_box_pose": log.q[-1, :3].tolist(),
           "min_normal_force_N_mode1": float(log.lambda_N[lift][:, C_EE].min()) if lift.any() else None,
           "timing_median_s": log.meta.get("timing_median_s")}
    return out, {"task": Trace(log.t, log.q, log.qd, log.delta, log.lambda_N, log.lambda_T)}


def task_agreement(res: dict[str, Any]) -> dict[str, Any]:
    """ODE vs MuJoCo on the task case: event-time and final-pose differences."""
    o, m = res["ode"], res["mujoco"]
    dev = {k: (abs(m["events"][k] - o["events"][k]) if m["events"][k] is not None and o["events"][k] is not None
               else None) for k in o["events"]}
    po, pm = np.array(o["final_box_pose"]), np.array(m["final_box_pose"])
    return {"event_time_difference_s": dev,
            "max_event_time_difference_s": max((v for v in dev.values() if v is not None), default=None),
            "final_position_difference_m": float(np.linalg.norm(po[:2] - pm[:2])),
            "final_angle_difference_deg": float(abs(math.degrees(po[2] - pm[2]))),
            "same_orders": o["first_ee"] == m["first_ee"] and o["first_corner"] == m["first_corner"]}


CASE_FUNCS = {"drop": case_drop, "corner_drop": case_corner_drop, "squeeze": case_squeeze,
              "push": case_push, "task": case_task}


def relative_errors(mj: dict[str, Any], ode: dict[str, Any]) -> dict[str, float]:
    """|mujoco - ode| / |ode| for each numeric key."""
    out = {}
    for k, v in ode.items():
        w = mj.get(k)
        if isinstance(v, (int, float)) and isinstance(w, (int, float)) and math.isfinite(v) and v != 0:
            out[k] = abs(w - v) / abs(v)
    return out


def run_case(case: str, params: Params, plants=("ode", "mujoco"),
             progress: Callable[[str], None] | None = None
             ) -> tuple[dict[str, Any], dict[str, dict[str, Trace]]]:
    """Run one case on each plant; returns (results[plant] plus the comparison, traces[plant][name])."""
    from impact_lfd.ode import OdePlant
    from impact_lfd.plant import MujocoPlant

    makers = {"ode": lambda: OdePlant(params), "mujoco": lambda: MujocoPlant(params)}
    results: dict[str, Any] = {}
    traces: dict[str, Any] = {}
    for pl in plants:
        if progress:
            progress(f"{case} on {pl}")
        results[pl], traces[pl] = CASE_FUNCS[case](makers[pl], params)
    if "ode" in results and "mujoco" in results:
        if case == "task":
            results["agreement"] = task_agreement(results)
        else:
            results["relative_error"] = relative_errors(results["mujoco"], results["ode"])
    return results, traces


def run_validation(params: Params | None = None, cases=CASES, plants=("ode", "mujoco"),
                   progress: Callable[[str], None] | None = None
                   ) -> tuple[dict[str, Any], dict[str, dict[str, dict[str, Trace]]]]:
    """Run each case on each plant; returns (results, traces[case][plant][name])."""
    params = params or Params()
    results: dict[str, Any] = {}
    traces: dict[str, Any] = {}
    for case in cases:
        results[case], traces[case] = run_case(case, params, plants, progress)
    return results, traces


#: acceptance thresholds of the cross-validation (issue "Numbers to reach")
TOLERANCES = {
    "drop": {"fitted_stiffness_Npm": 0.02, "peak_force_N": 0.03, "rebound_velocity_mps": 0.03,
             "static_penetration_m": 0.05},
    "squeeze": {"normal_force_N": 0.05, "penetration_m": 0.05},
    "push": {"friction_force_N": 0.05},
}


def check_tolerances(results: dict[str, Any]) -> dict[str, dict[str, bool]]:
    """Which of :data:`TOLERANCES` hold (True) in ``results``."""
    out: dict[str, dict[str, bool]] = {}
    for case, tols in TOLERANCES.items():
        if case not in results or "relative_error" not in results[case]:
            continue
        rel = results[case]["relative_error"]
        out[case] = {k: bool(k in rel and rel[k] <= tol) for k, tol in tols.items()}
    return out


def _summary(results: dict[str, Any], params: Params) -> dict[str, Any]:
    """The per-case results plus the variant, the tolerances and which of them hold."""
    results["variant"] = params.departures.name
    results["tolerances"] = TOLERANCES
    results["within_tolerance"] = check_tolerances(results)
    return results


def write_validation(out_dir, params: Params | None = None, cases=CASES,
                     progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run :func:`run_validation`, write ``validate.json`` and comparison PNGs to ``out_dir``."""
    from pathlib import Path

    from impact_lfd.io import write_json
    from impact_lfd.plots import plot_validation

    params = params or Params()
    out_dir = Path(out_dir)
    results, traces = run_validation(params, cases=cases, progress=progress)
    _summary(results, params)
    write_json(out_dir / "validate.json", results)
    results["figures"] = [str(p) for p in plot_validation(traces, out_dir)]
    write_json(out_dir / "validate.json", results)
    return results


def validate_case(out_dir, params: Params, case: str) -> tuple[dict[str, Any], list[str]]:
    """One case of :func:`write_validation` on its own (results, comparison PNGs), for one
    process per case; :func:`assemble_validation` joins the cases."""
    from pathlib import Path

    from impact_lfd.plots import plot_validation

    results, traces = run_case(case, params)
    return results, [str(p) for p in plot_validation({case: traces}, Path(out_dir))]


def assemble_validation(out_dir, params: Params, per_case: Sequence[tuple[str, dict[str, Any], list[str]]]
                        ) -> dict[str, Any]:
    """``validate.json`` from the ``(case, results, figures)`` of :func:`validate_case`, in the
    order given: the same file as :func:`write_validation` over those cases."""
    from pathlib import Path

    from impact_lfd.io import write_json

    results: dict[str, Any] = {case: r for case, r, _ in per_case}
    _summary(results, params)
    results["figures"] = [f for _, _, figs in per_case for f in figs]
    write_json(Path(out_dir) / "validate.json", results)
    return results
