"""Generalization by conditioning (issue 13 item 4, beyond the thesis).

A new task instance moves the box ``dx`` to the side and the shelf top ``dh`` up
(both [m], relative to the nominal task). The learned per-mode ProMPs
(2-10 .. 2-15) are conditioned on via points of the new instance with
:meth:`impact_lfd.promp.ProMP.condition` (Paraschos et al.'s Gaussian
conditioning of the weight distribution)::

    mu_w'    = mu_w + Sigma Psi (Sigma_y* + Psi^T Sigma Psi)^-1 (y* - Psi^T mu_w)
    Sigma_w' = Sigma - Sigma Psi (Sigma_y* + Psi^T Sigma Psi)^-1 Psi^T Sigma

with ``Sigma = Sigma_w (2-11) + Sigma_0``: the demonstrations' covariance has
rank <= D - 1 = 4 and spreads only ~5 mm, so a smooth prior Sigma_0
(:meth:`ProMP.smooth_prior`, std ``ConditioningParams.prior_std``, time scale
``ConditioningParams.prior_length``) on the conditioned position signals lets a via point
10 cm away be reached with a smooth deformation. The via points:

* mode 0 (the end effectors approach the box), x_1 and x_2: unchanged, at rest,
  at t = 0 (the executions start from the mean demonstrated state); shifted by
  ``dx`` with the demonstrated velocity at each mean end-effector contact time,
  at the mean grasp time and at t_fw -- the contact points move with the box
  and the impact speeds stay the demonstrated ones;
* mode 1 (the box is lifted to the shelf): x_b shifted by ``dx`` at t_bw and at
  the mean grasp time (mode 1's start follows the box); x_b unchanged and y_b
  raised by ``dh`` with the demonstrated velocities at the instant the mean
  reference's right bottom corner crosses the shelf edge x_shelf, at the mean
  first shelf contact and at t_fw (the final box pose); y_b unchanged at the
  grasp.

The plant's shelf moves with ``dh`` (``ModelParams.y_shelf``), the box starts
at ``x_b(0) + dx``. :func:`supported_range` gives the offsets the conditioned
references can reach; outside it :func:`condition_model` raises
:class:`~impact_lfd.errors.ConditioningError` before any rollout.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from impact_lfd.errors import ConditioningError, InputError
from impact_lfd.params import Params
from impact_lfd.scenarios import Scenario, ScenarioSetup


def _check_offset(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
        raise InputError(f"{name} = {v!r} must be a finite number [m]")
    return float(v)


def _params_of(model, params: Params | None) -> Params:
    return params or (Params.from_dict(model.params) if model.params else Params())


def _task(model) -> dict[str, Any]:
    task = model.provenance.get("task")
    if task is None:
        raise InputError("this model file holds no task statistics; re-run 'impact-lfd learn'")
    return task


def crossing_time(model, params: Params | None = None) -> float:
    """When the mean mode-1 reference's right bottom corner crosses the shelf edge (x_b + w/2 = x_shelf) [s]."""
    params = _params_of(model, params)
    p1 = model.promps[1]
    t = np.linspace(*p1.domain, 2001)
    xr = p1.mean(t)[:, p1.index("x_b")] + params.model.w_b / 2
    over = np.flatnonzero(xr >= params.model.x_shelf)
    if over.size == 0:
        raise InputError("the learned lift never crosses the shelf edge: cannot condition mode 1")
    return float(t[over[0]])


def supported_range(model, params: Params | None = None) -> dict[str, tuple[float, float]]:
    """The offsets [m] the conditioned references are built for.

    * ``box_x_offset``: each end effector keeps room, between its mean start and
      the box side it grasps, to reach its demonstrated impact speed v_c from rest
      at its demonstrated peak acceleration a (``v_c^2 / (2 a)``, ~2-3 cm; the end
      effectors never start at or across the box), and the box's right side starts
      at least ``ConditioningParams.shelf_clearance`` left of the shelf edge (the lift climbs
      before it moves right).
    * ``shelf_height_offset``: the shelf top stays above the top of the box at
      the start (the lift goes up), and the mode-1 reference's peak vertical
      acceleration, affine in dh, stays below what the grasp can hold at the
      normal-force bound, ``2 mu lambda_N^min / m_b - g`` (friction cone (2-36)
      with both contacts at lambda_N^min).
    """
    params = _params_of(model, params)
    task = _task(model)
    mp = params.model
    q0 = np.asarray(task["q0_mean"], dtype=float)
    r = mp.ee_radius
    d1, d2 = _run_up(model)
    lo_dx = -(q0[0] - mp.w_b / 2 - (q0[3] + r) - d1)
    hi_dx = min((q0[5] - r) - (q0[0] + mp.w_b / 2) - d2,
                mp.x_shelf - params.conditioning.shelf_clearance - (q0[0] + mp.w_b / 2))
    # dh: the shelf top above the box top at the start, and a grasp that holds the climb
    lo_dh = (mp.h_b - mp.y_shelf) + 0.02
    a_hold = 2.0 * mp.mu_w * params.controller.lambda_N_min / mp.m_b - mp.g
    base, unit = _lift_accel(model, params)
    # peak |base + dh unit| <= a_hold over the samples: a max of affine functions of dh
    hi_dh, lo_acc = math.inf, -math.inf
    for b, u in zip(base, unit, strict=True):
        for s in (1.0, -1.0):      # s (b + dh u) <= a_hold
            su, sb = s * u, s * b
            if abs(su) < 1e-12:
                continue
            bound = (a_hold - sb) / su
            if su > 0:
                hi_dh = min(hi_dh, bound)
            else:
                lo_acc = max(lo_acc, bound)
    return {"box_x_offset": (float(lo_dx), float(hi_dx)),
            "shelf_height_offset": (float(max(lo_dh, lo_acc)), float(hi_dh))}


def _run_up(model) -> tuple[float, float]:
    """Per end effector, ``v_c^2 / (2 a)``: the travel its demonstrated impact speed needs from rest [m]."""
    task = _task(model)
    p0 = model.promps[0]
    out = []
    for j, name in enumerate(("x_1", "x_2")):
        tc = float(task["ee_contact_time_mean"][j])
        t = np.linspace(0.0, tc, 200)
        q = p0.index(name)
        a = float(np.abs(p0.acceleration(t)[:, q]).max())
        v = float(abs(p0.velocity(tc)[q]))
        out.append(v * v / (2.0 * a))
    return out[0], out[1]


def _lift_accel(model, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """y_b's reference acceleration over the lift (grasp to first shelf contact) at dh = 0 and per metre of dh."""
    ev = _task(model)["events_mean"]
    p1 = model.promps[1]
    t = np.linspace(float(ev["grasp_complete"]), float(ev["first_shelf_contact"]), 400)
    j = p1.index("y_b")
    a0 = _conditioned(model, 0.0, 0.0, params)[1].acceleration(t)[:, j]
    a1 = _conditioned(model, 0.0, 1.0, params)[1].acceleration(t)[:, j]
    return a0, a1 - a0


def _conditioned(model, dx: float, dh: float, params: Params):
    """The two conditioned ProMPs (no range check)."""
    cp = params.conditioning
    task = _task(model)
    ev = task["events_mean"]
    p0, p1 = model.promps
    # ---- mode 0: x_1, x_2
    names0 = ("x_1", "x_2")
    tc = [float(v) for v in task["ee_contact_time_mean"]]
    tg = float(ev["grasp_complete"])
    ts0 = np.array([0.0, *tc, tg, p0.t_fw])
    m0, v0 = p0.mean(ts0), p0.velocity(ts0)
    ix = [p0.index(n) for n in names0]
    y0 = m0[:, ix] + dx
    y0[0] = m0[0, ix]
    yd0 = v0[:, ix].copy()
    yd0[0] = 0.0
    yd0[-1] = np.nan
    c0 = p0.condition(ts0, y0, names0, cp.sigma_y, yd=yd0, sigma_yd=cp.sigma_yd,
                      prior_cov=p0.smooth_prior(cp.prior_std, cp.prior_length[0], names0))
    # ---- mode 1: x_b, y_b
    names1 = ("x_b", "y_b")
    tx = crossing_time(model, params)
    ts1 = np.array([p1.t_bw, tg, tx, float(ev["first_shelf_contact"]), p1.t_fw])
    m1, v1 = p1.mean(ts1), p1.velocity(ts1)
    ix = [p1.index(n) for n in names1]
    y1 = m1[:, ix].copy()
    y1[:2, 0] += dx
    y1[2:, 1] += dh
    yd1 = v1[:, ix].copy()
    yd1[0] = np.nan
    yd1[-1] = np.nan
    c1 = p1.condition(ts1, y1, names1, cp.sigma_y, yd=yd1, sigma_yd=cp.sigma_yd,
                      prior_cov=p1.smooth_prior(cp.prior_std, cp.prior_length[1], names1))
    return c0, c1


def check_range(model, dx: float, dh: float, params: Params | None = None) -> None:
    """ConditioningError (with the supported range) if (dx, dh) is outside :func:`supported_range`."""
    dx, dh = _check_offset("box x offset", dx), _check_offset("shelf height offset", dh)
    rng = supported_range(model, params)
    bad = []
    for name, v in (("box_x_offset", dx), ("shelf_height_offset", dh)):
        lo, hi = rng[name]
        if not lo <= v <= hi:
            bad.append(f"{name.replace('_', ' ')} {v * 100:+.1f} cm is outside the supported range "
                       f"[{lo * 100:+.1f}, {hi * 100:+.1f}] cm")
    if bad:
        raise ConditioningError("; ".join(bad) + " (relative to the nominal task)", rng)


def task_params(params: Params, dh: float) -> Params:
    """``params`` with the shelf top moved by ``dh`` [m] (the plant's model changes)."""
    return dataclasses.replace(params, model=dataclasses.replace(params.model, y_shelf=params.model.y_shelf + dh))


def condition_model(model, dx: float, dh: float, params: Params | None = None, *, check: bool = True):
    """A copy of ``model`` whose ProMPs are conditioned on the task instance (dx, dh) (see the module doc).

    Its task statistics follow the instance: the box starts at x_b(0) + dx and the
    final box pose's y_b is raised by dh (the placement error is measured there).

    Raises:
        ConditioningError: (dx, dh) outside :func:`supported_range` (when ``check``).
    """
    params = _params_of(model, params)
    if check:
        check_range(model, dx, dh, params)
    c0, c1 = _conditioned(model, float(dx), float(dh), params)
    out = copy.copy(model)
    out.promps = (c0, c1)
    out.provenance = offset_task_provenance(model.provenance, dx, dh)
    out.classical = None
    return out


def offset_task_provenance(provenance: dict, dx: float, dh: float) -> dict:
    prov = copy.deepcopy(provenance)
    task = prov["task"]
    task["q0_mean"][0] += dx
    task["final_box_pose_mean"][1] += dh
    prov["conditioned"] = {"box_x_offset": float(dx), "shelf_height_offset": float(dh)}
    return prov


@dataclass(frozen=True)
class TaskOffset(Scenario):
    """The mean demonstrated initial state with the box ``box_x_offset`` [m] to the side.

    The shelf offset is not a scenario's: it changes the plant
    (:func:`task_params`); this scenario only names it in its description.
    """

    name: ClassVar[str] = "task_offset"
    box_x_offset: float = 0.0
    shelf_height_offset: float = 0.0
    conditioned: bool = True

    def setup(self, task, model_ref=None, params=None):
        q0 = np.array(task["q0_mean"], dtype=float)
        how = "conditioned references" if self.conditioned else "unconditioned mean"
        return ScenarioSetup(q0, None, f"box moved {self.box_x_offset * 100:+.1f} cm along x, shelf top moved "
                                       f"{self.shelf_height_offset * 100:+.1f} cm, {how}")


def run_conditioned(model, dx: float, dh: float, condition: bool = True, controller: str = "rs",
                    plant: str = "mujoco", params: Params | None = None, *, solver: str | None = None,
                    detector="contact"):
    """One execution on the task instance (dx, dh): the box x_b(0) + dx, the shelf top y_shelf + dh.

    With ``condition`` the ProMPs are conditioned (:func:`condition_model`);
    without, the unconditioned mean runs on the same instance (for comparison),
    its placement error measured against the moved target. The range is
    checked, before any rollout, in both cases. Returns (log, metrics) as
    :func:`impact_lfd.execution.run_execution`.
    """
    from impact_lfd.execution import run_execution

    params = _params_of(model, params)
    check_range(model, dx, dh, params)
    if condition:
        m = condition_model(model, dx, dh, params, check=False)
    else:
        m = copy.copy(model)
        m.provenance = offset_task_provenance(model.provenance, dx, dh)
    sc = TaskOffset(float(dx), float(dh), bool(condition))
    log, met = run_execution(m, sc, controller, plant, task_params(params, float(dh)), solver=solver,
                             detector=detector)
    met["box_x_offset"], met["shelf_height_offset"], met["conditioned"] = float(dx), float(dh), bool(condition)
    log.meta["metrics"] = met
    return log, met


# --------------------------------------------------------------------------
# a map over task instances (scripts/generalization_map.py)


def grid_cell(model_path: str, dx: float, dh: float, condition: bool) -> dict[str, Any]:
    """Worker: one execution of the model file on (dx, dh); a JSON-able summary (never raises)."""
    from impact_lfd.errors import ImpactLfdError
    from impact_lfd.learning import load_model

    model = load_model(model_path)
    try:
        _, m = run_conditioned(model, dx, dh, condition=condition)
    except ConditioningError as e:
        return {"success": False, "failure": f"ConditioningError: {e}", "out_of_range": True,
                "placement_error_m": None}
    except (ImpactLfdError, ValueError, FloatingPointError) as e:   # a run whose metrics cannot be read
        return {"success": False, "failure": f"{type(e).__name__}: {e}", "out_of_range": False,
                "placement_error_m": None}
    return {"success": bool(m["success"]), "failure": m["failure"], "out_of_range": False,
            "placement_error_m": m["placement_error_m"] if m["success"] else None}


def generalization_map(model_path, n: int = 5, extent: float = 0.10, workers: int = 2) -> dict[str, Any]:
    """Success of RS over an n x n grid of box offsets x shelf offsets in [-extent, extent] [m],
    with the conditioned references and with the unconditioned mean.

    Returns the JSON-able result: ``box_x_offsets``, ``shelf_height_offsets``, per variant
    (``conditioned``, ``unconditioned``) ``success`` / ``failure`` / ``placement_error_m`` as
    lists indexed [shelf][box], ``supported_range`` and a ``summary``.
    """
    from impact_lfd.learning import load_model
    from impact_lfd.pipeline import make_pool

    model = load_model(model_path)
    dxs = np.linspace(-extent, extent, n).round(6).tolist()
    dhs = np.linspace(-extent, extent, n).round(6).tolist()
    jobs = [(str(model_path), dx, dh, c) for c in (True, False) for dh in dhs for dx in dxs]
    with make_pool(workers) as pool:
        res = list(pool.map(grid_cell, *zip(*jobs, strict=True)))
    out: dict[str, Any] = {"model": str(model_path), "n": n, "extent_m": extent, "controller": "rs",
                           "box_x_offsets": dxs, "shelf_height_offsets": dhs,
                           "supported_range": supported_range(model)}
    k = 0
    for name in ("conditioned", "unconditioned"):
        grid: dict[str, list] = {"success": [], "failure": [], "placement_error_m": [], "out_of_range": []}
        for _ in dhs:
            for key in grid:
                grid[key].append([res[k + j][key] for j in range(n)])
            k += n
        out[name] = grid
    c, u = np.array(out["conditioned"]["success"]), np.array(out["unconditioned"]["success"])
    DX, DH = np.meshgrid(dxs, dhs)
    inner = (np.abs(DX) <= 0.05 + 1e-9) & (np.abs(DH) <= 0.05 + 1e-9)
    out["summary"] = {
        "cells": int(c.size),
        "conditioned_success": int(c.sum()), "unconditioned_success": int(u.sum()),
        "conditioned_success_within_5cm": f"{int(c[inner].sum())}/{int(inner.sum())}",
        "unconditioned_success_within_5cm": f"{int(u[inner].sum())}/{int(inner.sum())}",
        "conditioned_only": [[float(DX[i]), float(DH[i])] for i in zip(*np.nonzero(c & ~u), strict=True)],
        "unconditioned_only": [[float(DX[i]), float(DH[i])] for i in zip(*np.nonzero(u & ~c), strict=True)],
    }
    return out


def plot_generalization_map(res: dict[str, Any], path) -> None:
    """Heat maps of success (conditioned | unconditioned) over box offset x shelf offset
    (:func:`impact_lfd.plots_sweep.success_maps`, as the ``generalization`` sweep space's figure)."""
    from impact_lfd.plots_sweep import success_maps

    def edges(c):
        c = np.asarray(c, float) * 100
        step = (c[1] - c[0]) if c.size > 1 else 1.0
        return np.append(c - step / 2, c[-1] + step / 2)

    panels = []
    for name in ("conditioned", "unconditioned"):
        s = np.array(res[name]["success"], dtype=float)
        panels.append((f"RS, {name} ({int(s.sum())}/{s.size} succeed)", s))
    success_maps(edges(res["box_x_offsets"]), edges(res["shelf_height_offsets"]), panels, path,
                 "Generalization by conditioning: success (green) per task instance; dashed: +-5 cm")
