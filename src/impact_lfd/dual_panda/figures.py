"""The figures of ``reproduce --task dual_panda``, drawn from the execution logs in ``DIR/runs`` (package style
:mod:`impact_lfd.figstyle`).

:func:`make_figures` returns, per figure, its path (relative to DIR) and a caption saying what it shows and
what to look for; the captions' numbers come from the summary, never typed in.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd import figstyle
from impact_lfd.dual_panda.control import EVENTS
from impact_lfd.dual_panda.params import DualPandaParams

__all__ = ["make_figures", "FIGURES"]

#: the figures, in the report's order
FIGURES = ("normal_forces", "torque_rate_nominal", "velocity_error_near_impacts", "box_height_nominal")
CONTROLLER_STYLE = {"rs": ("tab:blue", "-"), "classical_interim": ("tab:orange", "--"),
                    "classical": ("tab:red", "-."), "classical (no torque-rate limit)": ("tab:cyan", ":")}
_EVENT_COLORS = {"first_plate_contact": "tab:green", "grasp_complete": "tab:purple",
                 "first_shelf_contact": "tab:olive", "placed": "tab:brown"}


def _events(ax, run, label: bool) -> None:
    for e in EVENTS:
        te = run.events.get(e, math.nan)
        if te is not None and math.isfinite(te):
            ax.axvline(te, color=_EVENT_COLORS[e], ls=":", lw=1.0, label=e.replace("_", " ") if label else None)


def _load(out: Path, name: str):
    from impact_lfd.dual_panda.reproduce import load_run

    p = out / "runs" / f"{name}.npz"
    return load_run(p) if p.exists() else None


def _rate(run, dt: float) -> np.ndarray:
    """Per sample the largest joint torque rate [N m/ms] (0 at the first sample)."""
    r = np.zeros(len(run.t))
    r[1:] = np.abs(np.diff(run.u, axis=0)).max(axis=1) * 1e-3 / dt
    return r


def _fmt(x, f=".3g") -> str:
    return "--" if x is None else format(x, f)


def normal_forces(out: Path, summary: dict, params: DualPandaParams) -> dict[str, str] | None:
    scen = list(summary.get("executions") or {})
    runs = [(sc, _load(out, f"{sc}_rs")) for sc in scen]
    runs = [(sc, r) for sc, r in runs if r is not None]
    if not runs:
        return None
    fig, ax = figstyle.new(len(runs), 1, size=(8.0, 1.7 * len(runs) + 0.8))
    for k, (sc, r) in enumerate(runs):
        a = ax[k, 0]
        a.plot(r.t, r.wrench[:, 0, 2], color="tab:blue", lw=1.0, label="plate l")
        same = figstyle.coincide(r.wrench[:, 0, 2], r.wrench[:, 1, 2])
        a.plot(r.t, r.wrench[:, 1, 2], color="tab:red", lw=1.0, label="plate r" + (" (on top of l)" if same else ""))
        a.axhline(params.controller.lambda_min, color="0.5", ls="--", lw=0.8, label="lambda_min")
        _events(a, r, label=k == 0)
        a.set_ylabel("f_N [N]")
        a.set_title(f"RS, {sc} ({'placed' if r.success else 'FAIL'})", fontsize=9)
    ax[-1, 0].set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
    p = figstyle.save(fig, out / "figures", "normal_forces.png")
    mins = ", ".join(f"{sc} {_fmt(summary['executions'][sc]['rs'].get('min_normal_force_after_ramp_N'))} N"
                     for sc, _ in runs)
    return {"path": str(p.relative_to(out)), "caption": (
        "The normal force of each plate on the box over time in RS's execution of every scenario, with the "
        "contact events marked (dotted) and the lifting QP's lower bound lambda_min (dashed). Look for the "
        "impact peak at the first plate contact, the squeeze settling to the learned force, both forces "
        "staying above lambda_min while the box is carried (no lost grasp), the shelf contact, and the "
        "release after `placed` when both forces fall to zero. The disturbed and reversed scenarios move the "
        "first contact and the order of the plates. Minimum normal force after the ramp: " + mins + ".")}


def torque_rate_nominal(out: Path, summary: dict, params: DualPandaParams) -> dict[str, str] | None:
    dt, lim = params.sim.dt, params.controller.torque_rate * 1e-3
    cases = [("rs", _load(out, "nominal_rs")), ("classical", _load(out, "nominal_classical")),
             ("classical (no torque-rate limit)", _load(out, "nominal_classical_no_limit"))]
    cases = [(c, r) for c, r in cases if r is not None]
    if not cases:
        return None
    fig, ax = figstyle.new(1, 1, size=(8.0, 3.8))
    a = ax[0, 0]
    floor = 1e-3
    for c, r in cases:
        col, ls = CONTROLLER_STYLE[c]
        a.plot(r.t, np.maximum(_rate(r, dt), floor), color=col, ls=ls, lw=1.0, label=c)
        if not r.success and r.t[-1] < cases[0][1].t[-1] - 0.1:
            a.plot(r.t[-1], max(_rate(r, dt)[-1], floor), "x", color=col, ms=9, label=f"{c}: run ends (failed)")
    a.axhline(lim, color="k", ls="--", lw=1.0, label=f"limit {lim:g} N m/ms")
    _events(a, cases[0][1], label=True)
    a.set_yscale("log")
    a.set_xlabel("t [s]")
    a.set_ylabel("max_j |d tau_j / dt| [N m/ms]")
    a.legend(fontsize=7, ncol=2, loc="upper right")
    p = figstyle.save(fig, out / "figures", "torque_rate_nominal.png")
    ex = summary.get("executions", {}).get("nominal", {})
    extra = (summary.get("executions_extra") or {}).get("nominal_classical_no_limit", {})
    cl = ex.get("classical", {})
    return {"path": str(p.relative_to(out)), "caption": (
        "The largest joint torque rate over time in the nominal scenario (log scale; the RS events dotted): RS "
        "and the textbook `classical` with the task's torque-rate limit, and `classical` without it. Look for "
        "RS staying on or under the limit line through both impacts (its peak: "
        f"{_fmt(ex.get('rs', {}).get('peak_torque_rate_Nm_per_ms'))} N m/ms), and for what the textbook "
        "tracker asks of the motors at the switches when nothing bounds it (without the limit: "
        f"{_fmt(extra.get('peak_torque_rate_Nm_per_ms'))} N m/ms). With the limit on, `classical` "
        + ("placed the box." if cl.get("success") else f"fails ({cl.get('reason')}); its curve ends there (x)."))}


def velocity_error_near_impacts(out: Path, summary: dict, params: DualPandaParams) -> dict[str, str] | None:
    ex = summary.get("executions") or {}
    if not ex:
        return None
    ctls = [c for c in ("rs", "classical_interim", "classical") if any(c in d for d in ex.values())]
    scen = list(ex)
    fig, ax = figstyle.new(1, 1, size=(9.0, 3.8))
    a = ax[0, 0]
    w = 0.8 / len(ctls)
    for j, c in enumerate(ctls):
        col, _ = CONTROLLER_STYLE[c]
        for i, sc in enumerate(scen):
            m = ex[sc].get(c)
            v = None if m is None else m.get("peak_velocity_error_near_impacts_mps")
            x = i - 0.4 + w * (j + 0.5)
            if v is None:
                a.text(x, 0.0, " no event", rotation=90, ha="center", va="bottom", fontsize=7, color=col)
                continue
            ok = bool(m.get("success"))
            a.bar(x, v, w, color=col if ok else "white", edgecolor=col, hatch=None if ok else "///",
                  label=(c if i == 0 else None))
    from matplotlib.patches import Patch

    handles, _ = a.get_legend_handles_labels()
    handles.append(Patch(facecolor="white", edgecolor="0.3", hatch="///", label="run failed (up to its end)"))
    a.set_xticks(range(len(scen)), [s.replace("_", "\n") for s in scen], fontsize=7)
    a.set_ylabel("peak ||e_vel|| near events [m/s]")
    a.legend(handles=handles, fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.01), ncol=4, frameon=False)
    p = figstyle.save(fig, out / "figures", "velocity_error_near_impacts.png")
    h = summary.get("headline") or {}
    med = ", ".join(f"`{c}` {_fmt(h.get(c, {}).get('peak_velocity_error_near_impacts_median_mps'))} m/s" for c in ctls)
    return {"path": str(p.relative_to(out)), "caption": (
        "The largest fed-back velocity error within the near-impact window of any contact event, per scenario "
        "and controller (hatched: the run failed; its error is taken over the samples it ran). RS feeds back "
        "the extended reference of the detected mode, so the velocity jump of an impact is meant to stay out "
        "of its error; the "
        "time-indexed baselines track a reference that is in the wrong mode around the impact and see the "
        f"velocity jump as error. Compare RS's bar with the baselines' in each scenario ('no event': the run "
        f"never touched the box, so there is no window). Medians over the scenarios: {med}.")}


def box_height_nominal(out: Path, summary: dict, params: DualPandaParams) -> dict[str, str] | None:
    import mujoco

    from impact_lfd.dual_panda.model import build_model
    from impact_lfd.dual_panda.robot import PandaRobot

    cases = [("rs", _load(out, "nominal_rs")), ("classical_interim", _load(out, "nominal_classical_interim")),
             ("classical (no torque-rate limit)", _load(out, "nominal_classical_no_limit"))]
    cases = [(c, r) for c, r in cases if r is not None]
    if not cases:
        return None
    bq = PandaRobot(params, build_model(params)).box_qadr
    half = params.scene.box_size / 2
    signs = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)])
    fig, ax = figstyle.new(1, 1, size=(8.0, 3.6))
    a = ax[0, 0]
    R = np.zeros(9)
    first = None
    for c, r in cases:
        low = np.empty(len(r.t))
        for i in range(len(r.t)):
            mujoco.mju_quat2Mat(R, np.asarray(r.q[i, bq + 3:bq + 7], dtype=float))
            low[i] = float((r.q[i, bq:bq + 3] + half * signs @ R.reshape(3, 3).T)[:, 2].min())
        col, ls = CONTROLLER_STYLE[c]
        hidden = first is not None and len(low) == len(first) and figstyle.coincide(low, first)
        a.plot(r.t, low, color=col, ls=ls, lw=1.2, label=c + (" (on top of rs)" if hidden else ""))
        first = low if first is None else first
    a.axhline(params.scene.shelf_top, color="k", ls="--", lw=1.0, label="shelf top")
    a.axhline(params.scene.table_top, color="0.5", ls="--", lw=1.0, label="table top")
    _events(a, cases[0][1], label=True)
    a.set_xlabel("t [s]")
    a.set_ylabel("box bottom (lowest corner) z [m]")
    a.legend(fontsize=7, ncol=2)
    p = figstyle.save(fig, out / "figures", "box_height_nominal.png")
    cl = summary.get("executions", {}).get("nominal", {}).get("classical", {})
    why = ("with it, it fails: " + str(cl.get("reason")) + "." if cl and not cl.get("success")
           else "with it, see the executions table.")
    return {"path": str(p.relative_to(out)), "caption": (
        "The height of the box's lowest bottom corner over time in the nominal scenario, with the table and "
        "shelf tops (dashed) and RS's events (dotted). Look for the lift off the table after the grasp, the "
        "transport above the shelf, the lowering onto the shelf top at the first shelf contact, and the box "
        "staying at the shelf top after the release (success needs it within "
        "the success tolerance over the last rest window). The textbook `classical` appears without the "
        "torque-rate limit; " + why)}


def make_figures(out: Path, summary: dict[str, Any], params: DualPandaParams) -> list[dict[str, str]]:
    """Draw :data:`FIGURES` into ``out/figures``; returns [{"path", "caption"}] of those drawn (a figure whose
    runs are all missing is left out)."""
    fns = {"normal_forces": normal_forces, "torque_rate_nominal": torque_rate_nominal,
           "velocity_error_near_impacts": velocity_error_near_impacts, "box_height_nominal": box_height_nominal}
    figs = []
    for name in FIGURES:
        f = fns[name](Path(out), summary, params)
        if f is not None:
            figs.append({"name": name, **f})
    return figs
