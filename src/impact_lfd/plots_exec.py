"""Figures of the demonstrations and executions (analogues of thesis figs. 4-6, 4-11 .. 4-16).

The reference figures (4-5, C-1 .. C-5) live in :mod:`impact_lfd.plots_refs`; :func:`figure_jobs`
queues them too.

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

from impact_lfd import figstyle
from impact_lfd.figstyle import EVENT_COLORS, coincide  # noqa: F401  (re-exported)
from impact_lfd.figstyle import events as _events
from impact_lfd.figstyle import new as _new
from impact_lfd.figstyle import save as _save
from impact_lfd.log import FREE, IMPACT1, IMPACT2, LIFT, RolloutLog
from impact_lfd.plots_refs import DEMO_COLORS, REFERENCE_FIGURES, fig_4_5  # noqa: F401  (re-exported)
from impact_lfd.state import BOX, Q_NAMES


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
LS_CTRL = _Styles("linestyle", lambda i, n: ("-", "--", ":", "-.")[i % 4])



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
                out_dir: Path, margin=0.03, contact_mm: float = 2.0) -> list[Path]:
    """Indentations over an impact phase, every run in the window of RS's phase (the thesis's figures show
    RS; a baseline that never closes the phase would stretch the window over the rest of its run).

    The axes show the contact scale (-0.1 * ``contact_mm`` .. ``contact_mm`` mm, or the largest
    indentation), an inset the full range (separations of tens of mm); a run that never entered the
    phase is drawn in the window and says so in the legend."""
    fig, ax = _new(len(cols), 1, size=(10.5, 6.0))
    ref = runs.get("rs") or next(iter(runs.values()))
    w = _window(ref, mode, margin)
    insets = [a.inset_axes([0.70, 0.50, 0.28, 0.45]) for a in ax[:, 0]]
    top = contact_mm
    for n, (ctl, lg) in enumerate(runs.items()):
        if w is None:
            continue
        k = (lg.t >= w[0]) & (lg.t <= w[1])
        reached = bool(lg.mode_mask(mode).any())
        lab = L_CTRL[ctl] + ("" if reached else " (never reached this impact phase)")
        for r, c in enumerate(cols):
            a = ax[r, 0]
            y = lg.delta[k, c] * 1e3
            a.plot(lg.t[k], y, color=C_CTRL[ctl], ls=LS_CTRL[ctl], lw=2.0 - 0.4 * n, alpha=0.9, label=lab)
            insets[r].plot(lg.t[k], y, color=C_CTRL[ctl], ls=LS_CTRL[ctl], lw=1.0)
            if y.size and np.isfinite(y).any():
                top = max(top, float(np.nanmax(y)) * 1.1)
            m = lg.mode_mask(mode) & k
            if m.any():
                a.axvspan(lg.t[m][0], lg.t[m][-1], color=C_CTRL[ctl], alpha=0.06, zorder=0,
                          label=f"impact phase, {L_CTRL[ctl]}")
    for r, n in enumerate(names):
        a = ax[r, 0]
        a.set_ylabel(f"{n} [mm]\n(> 0: in contact)")
        a.axhline(0, color="k", lw=0.6)
        a.set_ylim(-0.1 * contact_mm, top)
        insets[r].axhline(0, color="k", lw=0.5)
        insets[r].set_title("full range [mm]", fontsize=7)
        insets[r].tick_params(labelsize=6)
    ax[-1, 0].set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title + f"\naxis at the contact scale (0-{top:.2g} mm; below 0: a gap; inset: full "
                 f"range), window: RS's impact phase +- {margin * 1e3:.0f} ms", fontsize=9)
    return [_save(fig, out_dir, fname)]


def fig_4_12(runs, out_dir: Path, scenario="disturbed") -> list[Path]:
    return _indent_fig(runs, IMPACT1, (0, 1), (r"$\delta_1$ (EE 1)", r"$\delta_2$ (EE 2)"),
                       f"fig4-12_indentation_impact1_{scenario}.png",
                       f"Indentations at the end effectors over the first impact phase, '{scenario}'", out_dir)


def fig_4_14(runs, out_dir: Path, scenario="nominal", num="4-14") -> list[Path]:
    return _indent_fig(runs, IMPACT2, (2, 3), (r"$\delta_3$ (corner $p_3$)", r"$\delta_4$ (corner $p_4$)"),
                       f"fig{num}_indentation_impact2_{scenario}.png",
                       f"Indentations at the box corners over the second impact phase, '{scenario}'", out_dir)


def _force_panels(ax, t, lam, lam_ref, lam_min: float) -> None:
    """lambda_N1, lambda_N2 against their learned references and the bound lambda_N^min (4-22)."""
    for j, a in enumerate(ax):
        a.plot(t, lam[:, j], color="tab:red", label="actual")
        a.plot(t, lam_ref[:, j], "k--", lw=1, label=r"reference $\bar{\lambda}^{ref}(t, 1)$")
        a.axhline(lam_min, color="0.4", ls=":", lw=1.2, label=rf"$\lambda_N^{{min}}$ = {lam_min:g} N (4-22)")
        a.set_ylabel(rf"$\lambda_{{N,{j + 1}}}$ [N]")
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)


def _error_panel(a, t, q, q_ref) -> None:
    """The box tracking errors q_ref(t, 1) - q_b: x_b, y_b in mm, theta_b in mrad."""
    for j, (n, c) in enumerate(zip(("x_b", "y_b", "theta_b"), ("tab:blue", "tab:orange", "tab:green"),
                                   strict=True)):
        a.plot(t, (q_ref[:, j] - q[:, j]) * 1e3, color=c, label=_tex(n) + (" [mrad]" if j == 2 else " [mm]"))
    a.axhline(0, color="k", lw=0.6)
    a.set_ylabel("reference - actual [mm, mrad]")
    a.set_xlabel("t [s]")
    a.legend(fontsize=7)
    a.grid(alpha=0.3)


def fig_4_13(model, log: RolloutLog, params, out_dir: Path, scenario: str) -> list[Path]:
    """Fig. 4-13: RS tracking in the lifting mode (mode 1), over that mode's samples.

    Rows: the box pose x_b, y_b, theta_b and its velocity against the learned mode-1 mean q_ref(t, 1)
    and its derivative (3-12, 2-15); the normal forces against lambda_ref(t, 1) with lambda_N^min
    (4-22), and the pose errors. The thesis starts this run in the lifting mode with an offset: that is
    scenario ``lift_offset`` (:class:`impact_lfd.scenarios.LiftOffset`); the title says where ``log``
    started.
    """
    from impact_lfd.execution import make_controller

    ctl = make_controller("rs", model, params)
    t, qr, qdr = _ref_series(ctl, log, LIFT)
    if not t.size:
        return []
    m = log.mode_mask(LIFT)
    lam_ref = model.reference().lambda_ref(t, 1)
    fig, ax = _new(3, 3, size=(13, 8))
    units = ("m", "m", "rad")
    for j, n in enumerate(Q_NAMES[0:3]):
        _tracking_column(ax[:2, j], t, log.q[m, j], log.qd[m, j], qr[:, j], qdr[:, j], n, units[j],
                         "tab:red", r"reference $\bar{q}_b^{ref}(t, 1)$")
    _force_panels(ax[2, :2], t, log.lambda_N[m][:, :2], lam_ref, params.controller.lambda_N_min)
    _error_panel(ax[2, 2], t, log.q[m, 0:3], qr)
    ax[0, 0].legend(fontsize=8)
    if tuple(log.mode[0]) == LIFT:
        off = log.q[0, 0:3] - qr[0]
        start = (f"started in it at t = {log.t[0]:.3f} s with an offset ({off[0] * 1e3:.0f} mm, "
                 f"{off[1] * 1e3:.0f} mm, {off[2] * 1e3:.0f} mrad) from the reference")
    else:
        start = f"scenario '{scenario}', started in free motion"
    fig.suptitle(f"RS tracking in the lifting mode (mode 1), until the first shelf contact;\n{start}")
    return [_save(fig, out_dir, f"fig4-13_rs_box_force_tracking_mode1_{scenario}.png")]


def _tube(a, mean: np.ndarray, cov: np.ndarray, color: str, label: str | None) -> None:
    """A 2-D path's mean +- 2 sigma band: per time, 2 sigma along the path's normal n, sigma = sqrt(n^T S n)."""
    d = np.gradient(mean, axis=0)
    n = np.column_stack([-d[:, 1], d[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    sd = np.sqrt(np.einsum("ni,nij,nj->n", n, cov, n))[:, None]
    hi, lo = mean + 2 * sd * n, mean - 2 * sd * n
    a.fill(np.r_[hi[:, 0], lo[::-1, 0]], np.r_[hi[:, 1], lo[::-1, 1]], color=color, alpha=0.35, lw=0, label=label)
    a.plot(mean[:, 0], mean[:, 1], color=color, lw=0.9)


def _distributions_xy(a, model) -> None:
    """The ProMP distributions over each mode's demonstrated interval: EEs of mode 0 blue, box of mode 1 red."""
    for i, pairs, color, what in ((0, (("x_1", "y_1"), ("x_2", "y_2")), "tab:blue", "EE 1, 2"),
                                  (1, (("x_b", "y_b"),), "tab:red", "box centre")):
        p = model.promps[i]
        g = np.linspace(*model.expected_domain(i), 400)
        mu, cov = p.mean(g), p.cov(g)
        for k, (nx, ny) in enumerate(pairs):
            ix = [p.index(nx), p.index(ny)]
            _tube(a, mu[:, ix], cov[:, ix][:, :, ix], color,
                  rf"mode $i = {i}$: {what}, mean $\pm 2\sigma$ (ProMP)" if k == 0 else None)


def _scene(a, log: RolloutLog, params) -> None:
    """Floor, shelf, the executed paths and the box outline at a few instants."""
    from matplotlib.patches import Rectangle

    from impact_lfd.model import SHELF_LENGTH

    mp = params.model
    a.axhline(0.0, color="0.3", lw=1.2)
    a.add_patch(Rectangle((mp.x_shelf, 0.0), SHELF_LENGTH, mp.y_shelf, color="0.85", zorder=0, label="shelf"))
    a.plot(log.q[:, 3], log.q[:, 4], color="k", lw=0.8, label="executed (RS): EEs")
    a.plot(log.q[:, 5], log.q[:, 6], color="k", lw=0.8)
    a.plot(log.q[:, 0], log.q[:, 1], color="k", lw=0.8, ls="--", label="executed (RS): box centre")
    hw, hh = mp.w_b / 2, mp.h_b / 2
    pts = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh], [-hw, -hh]])
    for k in np.linspace(0, len(log) - 1, 7).astype(int):
        xb, yb, th = log.q[k, BOX]
        c, s = math.cos(th), math.sin(th)
        w = pts @ np.array([[c, -s], [s, c]]).T + [xb, yb]
        a.plot(w[:, 0], w[:, 1], color="0.2", lw=0.8)
        a.plot(log.q[k, [3, 5]], log.q[k, [4, 6]], "o", color="0.2", ms=3.5)


def _distributions_t(ax, model, log: RolloutLog) -> None:
    """x and y against time: each mode's mean +- 2 sigma over its ProMP domain, and the executed run."""
    for r, comp in enumerate(("x", "y")):
        a = ax[r, 0]
        for i, names, color in ((0, (f"{comp}_1", f"{comp}_2"), "tab:blue"), (1, (f"{comp}_b",), "tab:red")):
            p = model.promps[i]
            g = np.linspace(p.t_bw, p.t_fw, 600)
            mu, sd = p.mean(g), p.std(g)
            for k, n in enumerate(names):
                q = p.index(n)
                a.fill_between(g, mu[:, q] - 2 * sd[:, q], mu[:, q] + 2 * sd[:, q], color=color, alpha=0.35, lw=0,
                               label=rf"mode $i = {i}$, mean $\pm 2\sigma$" if k == 0 and r == 0 else None)
                a.plot(g, mu[:, q], color=color, lw=0.8)
                a.plot(log.t, log.q[:, Q_NAMES.index(n)], color="k", lw=0.8,
                       label="executed (RS)" if (i, k, r) == (0, 0, 0) else None)
        a.set_ylabel(f"${comp}_1, {comp}_2, {comp}_b$ [m]")
        a.grid(alpha=0.3)
    ax[1, 0].set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=7, loc="best")
    ax[0, 0].set_title("the distributions against time (extended domains)", fontsize=9)


def fig_4_16(model, log: RolloutLog, params, out_dir: Path, scenario="nominal") -> list[Path]:
    """Fig. 4-16: snapshots of an RS execution with the learned trajectory distributions.

    Left, the x-y plane: floor, shelf, box outlines and end effectors at seven instants, and the mean
    +- 2 sigma band of each mode's ProMP (2-13, 2-14) over the interval the demonstrations spent in
    that mode -- the end effectors of the free-motion mode (i = 0) blue, the box of the lifting mode
    (i = 1) red, as in the thesis. Right: the same distributions against time over their extended
    domains, with the executed run.
    """
    fig = Figure(figsize=(13, 6.5), dpi=figstyle.DPI, layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subfigures(1, 2, width_ratios=[1.25, 1])
    a = left.subplots()
    _scene(a, log, params)
    _distributions_xy(a, model)
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m] (height)")
    a.set_title(f"RS execution '{scenario}' (box at 7 instants) and the trajectory distributions", fontsize=10)
    a.legend(fontsize=7, loc="upper left")
    a.grid(alpha=0.3)
    _distributions_t(right.subplots(2, 1, sharex=True, squeeze=False), model, log)
    return [_save(fig, out_dir, f"fig4-16_snapshots_distributions_{scenario}.png")]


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

    fig, ax = _new(3, 1, size=(13, 8.5))
    curves = {ctl: (errors[ctl][0] * 1e3, errors[ctl][1], np.linalg.norm(lg.u, axis=1))
              for ctl, lg in runs.items()}
    for r in range(3):
        for n, (ctl, lg) in enumerate(runs.items()):
            same = [L_CTRL[o] for o in list(runs)[:n] if len(runs[o].t) == len(lg.t)
                    and coincide(curves[o][r], curves[ctl][r])]
            lab = L_CTRL[ctl] + (f" (coincides with {', '.join(same)})" if same else "")
            ax[r, 0].plot(lg.t, curves[ctl][r], color=C_CTRL[ctl], ls=LS_CTRL[ctl], alpha=0.85,
                          lw=2.2 - 0.5 * n, marker=(None, None, "o")[min(n, 2)],
                          markevery=max(1, len(lg.t) // 40), ms=3, label=lab)
        for n, (ctl, lg) in enumerate(runs.items()):
            _events(ax[r, 0], lg, style=LS_CTRL[ctl], who=L_CTRL[ctl], label=(r == 0), text=(r == 0 and n == 0))
    # one legend below the axes, placed by the constrained layout (long "coincides with" labels fit; on the
    # right it would reach up beside the title)
    fig.legend(*ax[0, 0].get_legend_handles_labels(), fontsize=7, loc="outside lower center", ncols=3)
    ax[0, 0].set_ylabel("position error\n" r"$\|e_{pos}\|$ [mm]")
    ax[1, 0].set_ylabel("velocity error\n" r"$\|e_{vel}\|$ [m/s]")
    ax[2, 0].set_ylabel("input\n" r"$\|u\|$ [N]")
    ax[2, 0].set_xlabel("t [s]   (vertical lines: the events of each run, in that run's line style)")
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

    if all(lg.meta.get("reference") for lg in demos):          # demonstrations that kept their references
        jobs += [(f, (demos, params, out_dir), {}) for f in REFERENCE_FIGURES]
    jobs.append((fig_4_6, (demos, out_dir), {}))
    off = "offset" if get("offset") is not None else "nominal"
    if get(off) is not None:
        jobs.append((fig_4_11, (model, get(off), params, out_dir, off), {}))
    # fig. 4-13 starts in the lifting mode with an offset (scenario lift_offset); else the free-motion start
    lift = "lift_offset" if get("lift_offset") is not None else off
    if get(lift) is not None:
        jobs.append((fig_4_13, (model, get(lift), params, out_dir, lift), {}))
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

