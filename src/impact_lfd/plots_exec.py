"""Figures of the demonstrations and executions (analogues of thesis figs. 4-5, 4-6, 4-11 .. 4-16).

:func:`plot_executions` writes every figure as PNG (matplotlib Figure with the
Agg canvas, no pyplot state) and returns the paths. ``logs`` maps
``(scenario, controller, plant)`` to an execution :class:`RolloutLog`; a
figure whose run is missing (failed to run) is skipped.

Colours: RS blue, classical orange, references dashed black; mode 0 blue, mode 1 red.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from impact_lfd.log import EVENTS, FREE, IMPACT1, IMPACT2, LIFT, RolloutLog
from impact_lfd.state import BOX, Q_NAMES

DPI = 120


class _Styles(dict):
    """Colour or label per controller, read from the registry (``impact_lfd.registry.CONTROLLERS``)."""

    def __init__(self, key: str, fallback):
        super().__init__()
        self.key, self.fallback = key, fallback

    def _current(self) -> dict:
        from impact_lfd.registry import CONTROLLERS

        return {n: CONTROLLERS.entry(n).style.get(self.key, self.fallback(i, n))
                for i, n in enumerate(CONTROLLERS.names())}

    def __getitem__(self, name):
        return self._current()[name]

    def __iter__(self):
        return iter(self._current())

    def __contains__(self, name):
        return name in self._current()


C_CTRL = _Styles("color", lambda i, n: f"C{i}")
L_CTRL = _Styles("label", lambda i, n: n)
EVENT_COLORS = {"first_ee_contact": "tab:green", "grasp_complete": "tab:purple",
                "first_shelf_contact": "tab:olive", "placed": "tab:brown"}
DEMO_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")


def _new(nrows=1, ncols=1, size=(8.0, 4.2), sharex=True):
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)


def _save(fig: Figure, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    p = out_dir / name
    fig.savefig(p, dpi=DPI)
    return p


def _events(ax, log: RolloutLog, *, style="--", label=True, color=None, names=EVENTS) -> None:
    for e in names:
        te = log.events.get(e, math.nan)
        if math.isfinite(te):
            ax.axvline(te, color=color or EVENT_COLORS[e], ls=style, lw=0.9, alpha=0.8,
                       label=e.replace("_", " ") if label else None)


def _ref_series(controller, log: RolloutLog, mode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q_ref, qd_ref) the controller tracks over the samples of ``mode``."""
    m = log.mode_mask(mode)
    t = log.t[m]
    ref = controller.tracking_reference(t, mode) if t.size else None
    if ref is None:
        return t, np.zeros((0, 0)), np.zeros((0, 0))
    return t, ref[0], ref[1]


def _window(log: RolloutLog, mode, margin: float) -> tuple[float, float] | None:
    m = log.mode_mask(mode)
    if not m.any():
        return None
    return float(log.t[m][0] - margin), float(log.t[m][-1] + margin)


def _tex(name: str) -> str:
    if name.startswith("theta"):
        return r"$\theta_b$"
    a, b = name.split("_", 1)
    return rf"${a}_{{{b}}}$"


# --------------------------------------------------------------------------
# demonstrations


def fig_4_5(demos: Sequence[RolloutLog], out_dir: Path) -> list[Path]:
    """y_b of each demonstration over its lifting mode (mode 1)."""
    fig, ax = _new(size=(8, 4.2))
    a = ax[0, 0]
    for d, lg in enumerate(demos):
        m = lg.mode_mask(LIFT)
        if m.any():
            a.plot(lg.t[m], lg.q[m, 1], color=DEMO_COLORS[d % len(DEMO_COLORS)], label=f"demo {d}")
            a.axvline(lg.t[m][0], color=DEMO_COLORS[d % len(DEMO_COLORS)], ls=":", lw=0.8)
    a.set_xlabel("t [s]")
    a.set_ylabel(r"box height $y_b$ [m]")
    a.set_title("Demonstrations: box height $y_b$ during lifting (mode 1); dotted: grasp complete")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    return [_save(fig, out_dir, "fig4-5_demos_yb_mode1.png")]


def fig_4_6(demos: Sequence[RolloutLog], out_dir: Path) -> list[Path]:
    """Demonstration data in the x-y plane: EE positions in free motion (blue), box in lifting (red)."""
    fig, ax = _new(size=(7.5, 6))
    a = ax[0, 0]
    for d, lg in enumerate(demos):
        f, l = lg.mode_mask(FREE), lg.mode_mask(LIFT)
        lab = d == 0
        a.plot(lg.q[f, 3], lg.q[f, 4], color="tab:blue", lw=1, label="EE 1, 2 (free motion)" if lab else None)
        a.plot(lg.q[f, 5], lg.q[f, 6], color="tab:blue", lw=1)
        a.plot(lg.q[l, 0], lg.q[l, 1], color="tab:red", lw=1, label="box centre (lifting)" if lab else None)
        a.plot(lg.q[0, 0], lg.q[0, 1], "ks", ms=4, label="box start" if lab else None)
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m] (height)")
    a.set_aspect("equal", adjustable="datalim")
    a.set_title(f"{len(demos)} demonstrations in the x-y plane")
    a.legend(fontsize=8, loc="best")
    a.grid(alpha=0.3)
    return [_save(fig, out_dir, "fig4-6_demos_xy.png")]


# --------------------------------------------------------------------------
# executions


def _tracking_column(axes, t, q, qd, q_ref, qd_ref, name: str, unit: str, color: str, ref_label: str) -> None:
    """Two panels: a coordinate and its velocity, actual against reference."""
    for a, act, ref, sym, u in ((axes[0], q, q_ref, _tex(name), unit),
                                (axes[1], qd, qd_ref, r"$\dot{" + _tex(name)[1:-1] + "}$", unit + "/s")):
        a.plot(t, act, color=color, label="actual")
        a.plot(t, ref, "k--", lw=1, label=ref_label)
        a.set_ylabel(f"{sym} [{u}]")
        a.grid(alpha=0.3)


def fig_4_11(model, log: RolloutLog, params, out_dir: Path, scenario: str) -> list[Path]:
    """RS tracking of the EE positions and velocities in mode 0: reference vs actual."""
    from impact_lfd.execution import make_controller

    ctl = make_controller("rs", model, params)
    t, qr, qdr = _ref_series(ctl, log, FREE)
    m = log.mode_mask(FREE)
    names = Q_NAMES[3:7]
    fig, ax = _new(2, 4, size=(13, 5.5))
    for j, n in enumerate(names):
        _tracking_column(ax[:, j], t, log.q[m, 3 + j], log.qd[m, 3 + j], qr[:, j], qdr[:, j], n, "m",
                         "tab:blue", "reference (mode 0)")
        ax[1, j].set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"RS tracking in free motion (mode 0), scenario '{scenario}'")
    return [_save(fig, out_dir, f"fig4-11_rs_ee_tracking_mode0_{scenario}.png")]


def _indent_fig(runs: dict[str, RolloutLog], mode, cols, names, fname: str, title: str,
                out_dir: Path, margin=0.03) -> list[Path]:
    fig, ax = _new(len(cols), 1, size=(8, 5.5))
    for ctl, lg in runs.items():
        w = _window(lg, mode, margin)
        if w is None:
            continue
        k = (lg.t >= w[0]) & (lg.t <= w[1])
        for r, c in enumerate(cols):
            a = ax[r, 0]
            a.plot(lg.t[k], lg.delta[k, c] * 1e3, color=C_CTRL[ctl], label=L_CTRL[ctl])
            m = lg.mode_mask(mode) & k
            a.axvspan(lg.t[m][0], lg.t[m][-1], color=C_CTRL[ctl], alpha=0.1,
                      label=f"impact phase ({L_CTRL[ctl]})")
    for r, n in enumerate(names):
        ax[r, 0].set_ylabel(f"{n} [mm]")
        ax[r, 0].axhline(0, color="k", lw=0.6)
        ax[r, 0].grid(alpha=0.3)
    ax[-1, 0].set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title + "  (> 0: in contact)")
    return [_save(fig, out_dir, fname)]


def fig_4_12(runs, out_dir: Path, scenario="disturbed") -> list[Path]:
    return _indent_fig(runs, IMPACT1, (0, 1), (r"$\delta_1$ (EE 1)", r"$\delta_2$ (EE 2)"),
                       f"fig4-12_indentation_impact1_{scenario}.png",
                       f"Indentations at the end effectors over the first impact phase, '{scenario}'", out_dir)


def fig_4_14(runs, out_dir: Path, scenario="nominal", num="4-14") -> list[Path]:
    return _indent_fig(runs, IMPACT2, (2, 3), (r"$\delta_3$ (corner $p_3$)", r"$\delta_4$ (corner $p_4$)"),
                       f"fig{num}_indentation_impact2_{scenario}.png",
                       f"Indentations at the box corners over the second impact phase, '{scenario}'", out_dir)


def fig_4_13(model, log: RolloutLog, params, out_dir: Path, scenario: str) -> list[Path]:
    """RS tracking of the box pose, velocity and normal forces in mode 1."""
    from impact_lfd.execution import make_controller

    ctl = make_controller("rs", model, params)
    t, qr, qdr = _ref_series(ctl, log, LIFT)
    m = log.mode_mask(LIFT)
    ref = model.reference()
    lam = np.array([ref.lambda_ref(float(tt), 1) for tt in t]) if t.size else np.zeros((0, 2))
    fig, ax = _new(3, 3, size=(13, 8))
    units = ("m", "m", "rad")
    for j, n in enumerate(Q_NAMES[0:3]):
        _tracking_column(ax[:2, j], t, log.q[m, j], log.qd[m, j], qr[:, j], qdr[:, j], n, units[j],
                         "tab:red", "reference (mode 1)")
    for j in range(2):
        a = ax[2, j]
        a.plot(t, log.lambda_N[m, j], color="tab:red", label="actual")
        a.plot(t, lam[:, j] if lam.ndim == 2 and lam.shape[0] else [], "k--", lw=1, label="reference")
        a.set_ylabel(rf"$\lambda_{{N,{j + 1}}}$ [N]")
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    a = ax[2, 2]
    a.plot(log.t, np.abs(log.u).max(axis=1), color="0.3")
    a.set_ylabel(r"$\max_j |u_j|$ [N]")
    a.set_xlabel("t [s]")
    a.grid(alpha=0.3)
    a.set_xlim(t[0] if t.size else None, t[-1] if t.size else None)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"RS tracking in lifting (mode 1), scenario '{scenario}'")
    return [_save(fig, out_dir, f"fig4-13_rs_box_force_tracking_mode1_{scenario}.png")]


def fig_4_16(model, log: RolloutLog, params, out_dir: Path, scenario="nominal") -> list[Path]:
    """x-y paths of the box and end effectors with the two modes' mean references."""
    ref = model.reference()
    fig, ax = _new(size=(7.5, 6.5))
    a = ax[0, 0]
    a.plot(log.q[:, 3], log.q[:, 4], color="tab:blue", lw=1.5, label="EE 1 (executed)")
    a.plot(log.q[:, 5], log.q[:, 6], color="tab:cyan", lw=1.5, label="EE 2 (executed)")
    a.plot(log.q[:, 0], log.q[:, 1], color="tab:red", lw=1.5, label="box centre (executed)")
    lo, hi = ref.domain(0)
    t0 = np.linspace(lo, hi, 300)
    r0 = np.array([ref.q_ref(tt, 0) for tt in t0])
    a.plot(r0[:, 0], r0[:, 1], "k--", lw=1, label="mode 0 mean reference (EEs, extended)")
    a.plot(r0[:, 2], r0[:, 3], "k--", lw=1)
    lo, hi = ref.domain(1)
    t1 = np.linspace(lo, hi, 300)
    r1 = np.array([ref.q_ref(tt, 1) for tt in t1])
    a.plot(r1[:, 0], r1[:, 1], ":", color="k", lw=1.5, label="mode 1 mean reference (box, extended)")
    # snapshots of the box outline at a few instants
    hw, hh = params.model.w_b / 2, params.model.h_b / 2
    if hw:
        for k in np.linspace(0, len(log) - 1, 6).astype(int):
            xb, yb, th = log.q[k, BOX]
            c, s = math.cos(th), math.sin(th)
            pts = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh], [-hw, -hh]])
            R = np.array([[c, -s], [s, c]])
            w = pts @ R.T + [xb, yb]
            a.plot(w[:, 0], w[:, 1], color="tab:red", lw=0.7, alpha=0.5)
            a.plot(log.q[k, 3], log.q[k, 4], "o", color="tab:blue", ms=4)
            a.plot(log.q[k, 5], log.q[k, 6], "o", color="tab:cyan", ms=4)
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m] (height)")
    a.set_title(f"Snapshots, RS execution '{scenario}' (box outline at 6 instants)")
    a.legend(fontsize=7, loc="best")
    a.grid(alpha=0.3)
    return [_save(fig, out_dir, f"fig4-16_snapshots_xy_{scenario}.png")]


def run_tracking_error(model, log: RolloutLog, controller: str, params) -> tuple[np.ndarray, np.ndarray]:
    """(e_pos, e_vel) of :func:`impact_lfd.execution.tracking_error` for a run of ``controller``
    (a fresh controller, as the figures use); the pipeline computes it once per run, in the
    run's worker, and passes it to :func:`fig_peaking`."""
    from impact_lfd.execution import make_controller, tracking_error

    _, ep, ev = tracking_error(log, make_controller(controller, model, params))
    return ep, ev


def fig_peaking(model, runs: dict[str, RolloutLog], params, out_dir: Path, scenario: str,
                errors: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> list[Path]:
    """RS vs the classical baselines: tracking-error norms and |u| over time, events as vertical lines.

    ``errors``: ``{controller: (e_pos, e_vel)}`` of :func:`run_tracking_error` where already
    computed; the others are computed here (once per run).
    """
    errors = dict(errors or {})
    for ctl, lg in runs.items():
        if errors.get(ctl) is None:
            errors[ctl] = run_tracking_error(model, lg, ctl, params)

    fig, ax = _new(3, 1, size=(10, 8))
    for ctl, lg in runs.items():
        t, (ep, ev) = lg.t, errors[ctl]
        col = C_CTRL[ctl]
        ax[0, 0].plot(t, ep * 1e3, color=col, label=L_CTRL[ctl])
        ax[1, 0].plot(t, ev, color=col, label=L_CTRL[ctl])
        ax[2, 0].plot(t, np.linalg.norm(lg.u, axis=1), color=col, label=L_CTRL[ctl])
        for r in range(3):
            _events(ax[r, 0], lg, style="--" if ctl == "rs" else ":", label=False, color=col)
    ax[0, 0].set_ylabel(r"$\|e_{pos}\|$ [mm]")
    ax[1, 0].set_ylabel(r"$\|e_{vel}\|$ [m/s]")
    ax[2, 0].set_ylabel(r"$\|u\|$ [N]")
    ax[2, 0].set_xlabel("t [s]   (vertical lines: events; dashed RS, dotted baselines)")
    for r in range(3):
        ax[r, 0].grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"Error peaking: RS vs classical, scenario '{scenario}' "
                 "(errors blank where none is fed back)")
    paths = [_save(fig, out_dir, f"peaking_rs_vs_classical_{scenario}.png")]
    # zoom around the first impact
    lg = runs.get("rs") or next(iter(runs.values()))
    te = lg.events.get("first_ee_contact", math.nan)
    tg = lg.events.get("grasp_complete", math.nan)
    t_hi = tg + 0.1 if math.isfinite(tg) else te + 0.25
    if math.isfinite(te):
        for r in range(3):
            ax[r, 0].set_xlim(te - 0.1, t_hi)
            ax[r, 0].relim()
        # rescale y to the zoom window
        for r, f in enumerate((lambda g, e, v: e * 1e3, lambda g, e, v: v,
                               lambda g, e, v: np.linalg.norm(g.u, axis=1))):
            ymax = 0.0
            for ctl, g in runs.items():
                t, (ep, ev) = g.t, errors[ctl]
                y = f(g, ep, ev)
                k = (t >= te - 0.1) & (t <= t_hi) & np.isfinite(y)
                if k.any():
                    ymax = max(ymax, float(np.max(y[k])))
            if ymax > 0:
                ax[r, 0].set_ylim(0, ymax * 1.1)
        ax[0, 0].text(te, 1.0, " first EE contact", transform=ax[0, 0].get_xaxis_transform(), va="top",
                      fontsize=8)
        if math.isfinite(tg):
            ax[0, 0].text(tg, 1.0, " grasp complete", transform=ax[0, 0].get_xaxis_transform(), va="top",
                          fontsize=8)
        fig.suptitle(f"Error peaking around the first impact: RS vs classical, '{scenario}'")
        paths.append(_save(fig, out_dir, f"peaking_rs_vs_classical_{scenario}_zoom.png"))
    return paths


# --------------------------------------------------------------------------


#: the scenarios of the peaking figures (RS vs every baseline)
PEAKING_SCENARIOS = ("disturbed", "impact_timing_late", "impact_timing_early")


def figure_jobs(model, demos: Sequence[RolloutLog], logs: dict[tuple[str, str, str], RolloutLog],
                params, out_dir, errors: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]] | None = None
                ) -> list[tuple]:
    """Every figure of :func:`plot_executions` as ``(function, args, kwargs)``, in its order; each
    writes its PNGs and returns their paths. The functions are top-level and the arguments
    picklable: the pipeline draws them in a process pool.

    ``errors`` maps a run's key to its :func:`run_tracking_error`, where already computed.
    """
    out_dir = Path(out_dir)
    errors = errors or {}
    jobs: list[tuple] = []

    def get(sc, ctl="rs", pl="mujoco"):
        return logs.get((sc, ctl, pl))

    def pair(sc):
        return {c: get(sc, c) for c in ("rs", "classical") if get(sc, c) is not None}

    def every(sc):
        return {c: get(sc, c) for c in C_CTRL if get(sc, c) is not None}

    jobs.append((fig_4_5, (demos, out_dir), {}))
    jobs.append((fig_4_6, (demos, out_dir), {}))
    off = "offset" if get("offset") is not None else "nominal"
    if get(off) is not None:
        jobs.append((fig_4_11, (model, get(off), params, out_dir, off), {}))
        jobs.append((fig_4_13, (model, get(off), params, out_dir, off), {}))
    if pair("disturbed"):
        jobs.append((fig_4_12, (pair("disturbed"), out_dir, "disturbed"), {}))
    if pair("nominal"):
        jobs.append((fig_4_14, (pair("nominal"), out_dir, "nominal", "4-14"), {}))
    if pair("reversed"):
        jobs.append((fig_4_14, (pair("reversed"), out_dir, "reversed", "4-15"), {}))
    if get("nominal") is not None:
        jobs.append((fig_4_16, (model, get("nominal"), params, out_dir, "nominal"), {}))
    for sc in PEAKING_SCENARIOS:
        if every(sc):
            err = {c: errors.get((sc, c, "mujoco")) for c in every(sc)}
            jobs.append((fig_peaking, (model, every(sc), params, out_dir, sc), {"errors": err}))
    return jobs


def plot_executions(model, demos: Sequence[RolloutLog], logs: dict[tuple[str, str, str], RolloutLog],
                    params, out_dir, errors=None) -> list[Path]:
    """Every demonstration/execution figure that the available runs allow; returns the paths.

    ``errors``: as in :func:`figure_jobs` (optional).
    """
    paths: list[Path] = []
    for f, args, kw in figure_jobs(model, demos, logs, params, out_dir, errors):
        paths += f(*args, **kw)
    return paths


__all__ = ["plot_executions", "figure_jobs", "run_tracking_error", "PEAKING_SCENARIOS", "fig_4_5", "fig_4_6",
           "fig_4_11", "fig_4_12", "fig_4_13", "fig_4_14", "fig_4_16", "fig_peaking"]

