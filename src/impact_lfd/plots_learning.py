"""Figures of the learning stage (thesis figs. 3-2, 3-3, 3-6, 3-7, 4-7 .. 4-10, D-1 .. D-4).

Every function takes ``(model, logs, out_dir)`` (a
:class:`~impact_lfd.learning.LearnedModel`, the demonstrations it was learned
from, an existing or new directory), writes PNG files and returns their paths.
Matplotlib is used through :class:`matplotlib.figure.Figure` with the Agg
canvas only (no pyplot state, no display needed).

Colour code as in the thesis: original samples are filled disks, extended
samples open circles; mode 0 blue, mode 1 red (figs. 3-2, 3-3, 3-7, 4-7, 4-8);
in the distribution plots (4-9, 4-10, D-x) demonstration data blue, extended
data red, the mean black and mean +- 2 sigma grey.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from impact_lfd import figstyle
from impact_lfd import learning as L
from impact_lfd.figstyle import new as _new
from impact_lfd.figstyle import save as _save
from impact_lfd.log import IMPACT1, RolloutLog

C_MODE = {0: "tab:blue", 1: "tab:red"}
#: what each mode of the learned reference is, for titles
MODE_WORDS = {0: "approach, up to the grasp", 1: "lift and place, from the grasp to the shelf"}
C_DATA, C_EXT, C_MEAN, C_BAND = "tab:blue", "tab:red", "black", "0.6"


def label(name: str) -> str:
    """TeX label of a signal name: ``u_1x`` -> ``$u_{1,x}$``."""
    if name.startswith("lambda_N"):
        return rf"$\lambda_{{N,{name[-1]}}}$"
    if name.startswith("theta_"):
        return rf"$\theta_{{{name[6:]}}}$"
    if name.startswith("u_"):
        return rf"$u_{{{name[2]},{name[3]}}}$"
    base, sub = name.split("_", 1)
    return rf"${base}_{{{sub}}}$"


_WORDS = {"x_b": "box x", "y_b": "box height", "theta_b": "box angle", "x_1": "end effector 1 x",
          "y_1": "end effector 1 height", "x_2": "end effector 2 x", "y_2": "end effector 2 height"}
_WHERE = {"1": "end effector 1", "2": "end effector 2", "3": "box corner 3 (bottom left)",
          "4": "box corner 4 (bottom right)"}


def axis_label(name: str, derivative: bool = False) -> str:
    """An axis label that explains itself: ``u_1y`` -> ``input on end effector 1 along y, $u_{1,y}$ [N]``."""
    if name.startswith("lambda_N"):
        words = f"normal force at {_WHERE.get(name[-1], 'contact ' + name[-1])}"
    elif name.startswith("u_"):
        words = f"input on end effector {name[2]} along {name[3]}"
    else:
        words = _WORDS.get(name, name)
    unit = _unit(name)
    if derivative:
        return f"rate of {words}, d{label(name)}/dt [{unit}/s]"
    return f"{words}, {label(name)} [{unit}]"


def _unit(name: str) -> str:
    for i in L.MODES:
        for s in L.MODE_SIGNALS[i]:
            if s.name == name:
                return s.unit
    return "rad" if name.startswith("theta") else "m"


def _events(ax, logs: Sequence[RolloutLog], names: Sequence[str], legend: bool = True) -> None:
    figstyle.events(ax, logs, names, who="per demo", label=legend)


def _domain_lines(ax, t_bw: float, t_fw: float, i: int, legend: bool = True) -> None:
    ax.axvline(t_bw, color="0.3", ls="--", lw=0.9,
               label=f"extension back to t = {t_bw:g} s" if legend else None)
    ax.axvline(t_fw, color="0.3", ls="-.", lw=0.9,
               label=f"extension forward to t = {t_fw:g} s" if legend else None)


def _column(log: RolloutLog, name: str) -> np.ndarray:
    return L.signal_matrix(log, [L.Signal(name, "position", "")])[:, 0]


def _mode_ext(log: RolloutLog, i: int, name: str, hold: str, t_bw: float, t_fw: float):
    """Extend any column of ``log`` over mode i's samples with the given hold."""
    mask = log.mode_mask(L.MODE_OF[i])
    t = np.asarray(log.t)[mask]
    x = _column(log, name)[mask]
    t_e, x_e, orig, _, _ = L.extend(t, x, [hold], log.dt, t_bw, t_fw)
    return t_e, x_e[:, 0], orig


def _scatter_ext(ax, t, x, orig, color, every: int, lab_data: str, lab_ext: str, ms: float = 4.0) -> None:
    sel = np.zeros(t.size, dtype=bool)
    sel[::every] = True
    o, e = sel & orig, sel & ~orig
    ax.plot(t[o], x[o], "o", color=color, ms=ms, label=lab_data)
    ax.plot(t[e], x[e], "o", mfc="none", mec=color, ms=ms, mew=1.0, label=lab_ext)


# --------------------------------------------------------------------------
# method illustrations (figs. 3-2, 3-3, 3-7)


def _impact_window(log: RolloutLog) -> tuple[float, float]:
    t01, tg = log.events["first_ee_contact"], log.events["grasp_complete"]
    pad = max(0.06, 2.0 * (tg - t01))
    return t01 - pad, tg + pad


def _around_impact(model, logs, out_dir, *, name: str, hold: str, fname: str, title: str,
                   demo: int = 0) -> list[Path]:
    lg = logs[demo]
    pp = model.promp_params
    lo, hi = _impact_window(lg)
    fig, axes = _new(size=(8.0, 4.2))
    ax = axes[0, 0]
    every = max(1, int(round((hi - lo) / lg.dt / 60)))
    for i in L.MODES:
        t, x, orig = _mode_ext(lg, i, name, hold, pp.t_bw[i], pp.t_fw[i])
        win = (t >= lo) & (t <= hi)
        _scatter_ext(ax, t[win], x[win], orig[win], C_MODE[i], every, f"mode {i}: data",
                     f"mode {i}: extended ({'first' if hold == 'foh' else 'zero'}-order hold)")
    imp = lg.mode_mask(IMPACT1) & (lg.t >= lo) & (lg.t <= hi)
    ax.plot(lg.t[imp][::every], _column(lg, name)[imp][::every], "x", color="0.15", ms=5, zorder=5,
            label="impact-phase data (not used)")
    ax.axvspan(lg.events["first_ee_contact"], lg.events["grasp_complete"], color="0.9", zorder=0)
    _events(ax, [lg], ("first_ee_contact", "grasp_complete"))
    ax.set_xlim(lo, hi)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(axis_label(name))
    ax.set_title(f"{title}, demonstration {demo}\n(1 in {every} samples; shaded: impact phase)", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return [_save(fig, Path(out_dir), fname)]


def fig_3_2(model, logs, out_dir, *, demo: int = 0, signal: str = "x_1") -> list[Path]:
    """Fig. 3-2 analogue: first-order-hold extension of a position around the first impact."""
    return _around_impact(model, logs, out_dir, name=signal, hold="foh", fname="fig3-2_foh_extension.png",
                          title=f"First-order-hold extension of {label(signal)} (3-1, 3-2)", demo=demo)


def fig_3_3(model, logs, out_dir, *, demo: int = 0, signal: str = "lambda_N1") -> list[Path]:
    """Fig. 3-3 analogue: zero-order-hold extension of a normal force around the grasp."""
    return _around_impact(model, logs, out_dir, name=signal, hold="zoh", fname="fig3-3_zoh_extension.png",
                          title=f"Zero-order-hold extension of {label(signal)} (3-3, 3-4)", demo=demo)


def fig_3_7(model, logs, out_dir) -> list[Path]:
    """Fig. 3-7 analogue: the data of all demonstrations extended to the same instants."""
    ext = L.extended_data(logs, model.promp_params)
    fig, axes = _new(2, 1, size=(12.5, 7.0), sharex=False)
    cmap = [f"C{k % 10}" for k in range(len(logs))]
    for row, (i, name, evs) in enumerate(((0, "x_1", ("first_ee_contact",)),
                                          (1, "y_b", ("grasp_complete", "first_shelf_contact")))):
        ax = axes[row, 0]
        q = [s.name for s in L.MODE_SIGNALS[i]].index(name)
        handles = [Line2D([], [], ls="none", marker="o", color="0.2", ms=4, label="original data"),
                   Line2D([], [], ls="none", marker="o", mfc="none", mec="0.2", ms=4, label="extended data")]
        for d, e in enumerate(ext[i]):
            every = max(1, int(round(0.02 / e.dt)))
            _scatter_ext(ax, e.t, e.xi[:, q], e.original, cmap[d], every, None, None, ms=3)
            handles.append(Line2D([], [], color=cmap[d], lw=3,
                                  label=f"demo {d}: {e.E_bw} samples added back ({e.E_bw * e.dt:.3g} s), "
                                        f"{e.E_fw} forward ({e.E_fw * e.dt:.3g} s)"))
        t_bw, t_fw = model.domain(i)
        _domain_lines(ax, t_bw, t_fw, i)
        _events(ax, logs, evs)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(axis_label(name))
        ax.set_title(f"Mode {i} ({MODE_WORDS[i]}):\nevery demonstration extended to the same instants "
                     f"[{t_bw:g}, {t_fw:g}] s (3-5, 3-6); 1 in {every} samples", fontsize=10)
        h2, _ = ax.get_legend_handles_labels()
        # beside the axes: inside, its ten entries would cover the data
        ax.legend(handles=handles + h2, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.grid(alpha=0.3)
    return [_save(fig, Path(out_dir), "fig3-7_common_instants.png")]


def fig_3_6(model, logs, out_dir, *, demo: int = 0, signal: str = "x_1", window: float = 0.05) -> list[Path]:
    """Fig. 3-6 on the demonstration data: the boundary issue of the RBF fit (section 3-2-1).

    One demonstration's ``signal`` in mode 0 up to its first contact: the fit on the data truncated at the
    event (no extension) against the demonstration's own weights of the learned fit on the data extended by
    the first-order hold (3-1, 3-2) to ``t_0^fw`` (:func:`impact_lfd.learning.boundary_fit`); position and
    velocity over the last ``window`` seconds, the velocity against the logged one. The thesis's fig. 3-6
    is a toy (40 RBFs on 40 points); here the RBF spacing and width are the learned mode 0's.
    """
    b = L.boundary_fit(model, logs, mode=0, demo=demo, signal=signal)
    sL, width = b["boundary"], float(np.sqrt(model.promps[0].h))
    lo = sL - window
    fig, axes = _new(2, 1, size=(8.0, 6.0))
    k, g = b["t"] >= lo, b["grid"] >= lo
    near = b["t"] >= sL - width
    for r, (data, lab, unit) in enumerate(((b["x"], label(signal), _unit(signal)),
                                           (b["xd"], f"d{label(signal)}/dt", _unit(signal) + "/s"))):
        ax = axes[r, 0]
        ax.plot(b["t"][k], data[k], "o", color="k", ms=3.5, label="demonstration data" if r == 0 else
                "demonstration data (logged velocity)")
        for key, color, what in (("without", "tab:orange", "fit on the data truncated at the event"),
                                 ("with", "tab:blue", "fit on the extended data (first-order hold)")):
            y = b[key][r]
            err = np.abs(np.interp(b["t"][near], b["grid"], y) - data[near]).max()
            ax.plot(b["grid"][g], y[g], color=color, lw=1.6,
                    label=f"{what}; max error over the last {width * 1e3:.0f} ms: {err:.2g} {unit}")
        ax.axvline(logs[demo].events["first_ee_contact"], color="tab:green", ls=":", lw=1.2,
                   label=f"first end-effector contact of demo {demo}")
        ax.axvspan(sL - width, sL, color="0.92", zorder=0)
        ax.set_ylabel(f"{lab} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"Boundary issue of the RBF fit (sec. 3-2-1): {label(signal)} of demonstration {demo} "
                         f"in mode 0,\nlast {window * 1e3:.0f} ms before the impact; RBF spacing "
                         f"{(model.promps[0].centres[1] - model.promps[0].centres[0]) * 1e3:.1f} ms, width "
                         rf"$\sqrt{{h}}$ = {width * 1e3:.0f} ms (shaded)", fontsize=10)
    return [_save(fig, Path(out_dir), "fig3-6_boundary_issue.png")]


def _one_demo(model, logs, out_dir, *, i: int, name: str, every: int, fname: str,
              demo: int = 0) -> list[Path]:
    lg = logs[demo]
    e = L.extended_data(logs, model.promp_params)[i][demo]
    q = [s.name for s in L.MODE_SIGNALS[i]].index(name)
    fig, axes = _new(size=(8.0, 4.2))
    ax = axes[0, 0]
    hold = L.MODE_SIGNALS[i][q].hold
    _scatter_ext(ax, e.t, e.xi[:, q], e.original, C_MODE[i], every, "demonstration data",
                 f"extended data ({'first' if hold == 'foh' else 'zero'}-order hold)")
    t_bw, t_fw = model.domain(i)
    _domain_lines(ax, t_bw, t_fw, i)
    _events(ax, [lg], ("first_ee_contact",) if i == 0 else ("grasp_complete", "first_shelf_contact"))
    ax.set_xlabel("t [s]")
    ax.set_ylabel(axis_label(name))
    ax.set_title(f"{label(name)} in mode {i}, demonstration {demo}: data and extension "
                 f"(one in every {every} samples)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return [_save(fig, Path(out_dir), fname)]


def fig_4_7(model, logs, out_dir, *, demo: int = 0) -> list[Path]:
    """Fig. 4-7 analogue: x_1 of one demonstration in mode 0 with its extension."""
    return _one_demo(model, logs, out_dir, i=0, name="x_1", every=10, fname="fig4-7_x1_mode0.png", demo=demo)


def fig_4_8(model, logs, out_dir, *, demo: int = 0) -> list[Path]:
    """Fig. 4-8 analogue: u_1y of one demonstration in mode 1 with its extension."""
    return _one_demo(model, logs, out_dir, i=1, name="u_1y", every=40, fname="fig4-8_u1y_mode1.png",
                     demo=demo)


# --------------------------------------------------------------------------
# trajectory distributions (figs. 4-9, 4-10, D-1 .. D-4)


def _dist_panel(ax, model, logs, ext, i: int, name: str, every: int, *, derivative: bool = False,
                legend: bool = True) -> None:
    p = model.promps[i]
    q = p.index(name)
    for d, e in enumerate(ext[i]):
        y = np.gradient(e.xi[:, q], e.t) if derivative else e.xi[:, q]
        sel = np.zeros(e.t.size, dtype=bool)
        sel[::every] = True
        first = legend and d == 0
        ax.plot(e.t[sel & e.original], y[sel & e.original], "o", color=C_DATA, ms=2.5, alpha=0.8,
                label="demonstration data" if first else None)
        ax.plot(e.t[sel & ~e.original], y[sel & ~e.original], "o", mfc="none", mec=C_EXT, ms=2.5,
                alpha=0.8, label="extended data" if first else None)
    grid = np.linspace(p.t_bw, p.t_fw, 1201)
    if derivative:
        mu, sd = p.velocity(grid)[:, q], p.velocity_std(grid)[:, q]
    else:
        mu, sd = p.mean(grid)[:, q], p.std(grid)[:, q]
    ax.fill_between(grid, mu - 2 * sd, mu + 2 * sd, color=C_BAND, alpha=0.45, lw=0,
                    label=r"mean $\pm 2\sigma$" if legend else None)
    ax.plot(grid, mu, color=C_MEAN, lw=1.3, label="mean (ProMP)" if legend else None)
    lo, hi = model.expected_domain(i)
    ax.axvspan(p.t_bw, lo, color="0.93", zorder=0)
    ax.axvspan(hi, p.t_fw, color="0.93", zorder=0)
    _events(ax, logs, ("first_ee_contact",) if i == 0 else ("grasp_complete", "first_shelf_contact"),
            legend=legend)
    ax.set_ylabel(axis_label(name, derivative))
    ax.set_xlim(p.t_bw, p.t_fw)
    ax.grid(alpha=0.3)


def _hyper(model, i: int) -> str:
    pp = model.promp_params
    return (f"{pp.Z[i]} Gaussian basis functions of width {np.sqrt(pp.h) * 1e3:.0f} ms, "
            f"ridge regularisation {pp.lambda_reg:g}")


def fig_4_9(model, logs, out_dir) -> list[Path]:
    """Fig. 4-9 analogue: theta_b data, extension and trajectory distribution (mode 1)."""
    ext = L.extended_data(logs, model.promp_params)
    fig, axes = _new(size=(8.5, 4.5))
    ax = axes[0, 0]
    _dist_panel(ax, model, logs, ext, 1, "theta_b", 40)
    ax.set_xlabel("t [s]")
    ax.set_title(rf"$\theta_b$ in mode 1: {len(logs)} demonstrations and ProMP"
                 f"\n({_hyper(model, 1)}); 1 in 40 samples", fontsize=9)
    ax.legend(fontsize=8, loc="best")
    return [_save(fig, Path(out_dir), "fig4-9_theta_b.png")]


def fig_4_10(model, logs, out_dir) -> list[Path]:
    """Fig. 4-10 analogue: numerical derivative of theta_b data vs. the analytic ProMP velocity."""
    ext = L.extended_data(logs, model.promp_params)
    fig, axes = _new(size=(8.5, 4.5))
    ax = axes[0, 0]
    _dist_panel(ax, model, logs, ext, 1, "theta_b", 40, derivative=True)
    ax.set_xlabel("t [s]")
    ax.set_title(r"d$\theta_b$/dt in mode 1: numerical derivative of the data, analytic ProMP velocity "
                 f"(2-15)\n{_hyper(model, 1)}", fontsize=9)
    ax.legend(fontsize=8, loc="best")
    return [_save(fig, Path(out_dir), "fig4-10_theta_b_velocity.png")]


def _grid_fig(model, logs, ext, i: int, names: Sequence[str], every: int, fname: str, what: str,
              out_dir) -> Path:
    n = len(names)
    ncols = 2
    nrows = (n + 1) // 2
    fig, axes = _new(nrows, ncols, size=(11.0, 2.6 * nrows + 0.6))
    for k in range(nrows * ncols):
        ax = axes[k // ncols, k % ncols]
        if k >= n:
            ax.set_visible(False)
            continue
        _dist_panel(ax, model, logs, ext, i, names[k], every, legend=(k == 0))
        if len(ax.get_ylabel()) > 32:       # a long label on two lines, within its panel's height
            ax.set_ylabel(ax.get_ylabel().replace(", ", ",\n", 1))
        if k + ncols >= n:                  # lowest visible panel of its column
            ax.set_xlabel("t [s]")
            ax.tick_params(labelbottom=True)
    fig.suptitle(f"{what}, mode {i} ({MODE_WORDS[i]}):\n{len(logs)} demonstrations, extended data and ProMP "
                 f"({_hyper(model, i)})\n1 in {every} samples plotted; light grey: outside the "
                 "demonstrated mode interval", fontsize=10)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 6), fontsize=8)
    return _save(fig, Path(out_dir), fname)


#: figs. D-1 .. D-4: (mode, signal kind: "input" or "state", samples per marker, file, title)
FIG_D_PARTS = ((0, "input", 10, "figD-1_inputs_mode0.png", "Inputs u"),
               (0, "state", 10, "figD-2_positions_mode0.png", "End-effector positions"),
               (1, "input", 40, "figD-3_inputs_mode1.png", "Inputs u"),
               (1, "state", 40, "figD-4_box_forces_mode1.png", "Box position, orientation and normal forces"))


def fig_D(model, logs, out_dir, *, parts: Sequence[int] | None = None) -> list[Path]:
    """Figs. D-1 .. D-4: every learned signal of both modes with its distribution.

    ``parts``: indices into :data:`FIG_D_PARTS` (default all), so that the four figures
    can be drawn by separate processes.
    """
    ext = L.extended_data(logs, model.promp_params)
    out = []
    for k in range(len(FIG_D_PARTS)) if parts is None else parts:
        i, kind, every, fname, what = FIG_D_PARTS[k]
        names = [s.name for s in L.MODE_SIGNALS[i] if (s.kind == "input") == (kind == "input")]
        out.append(_grid_fig(model, logs, ext, i, names, every, fname, what, out_dir))
    return out


def figure_jobs(model, logs, out_dir) -> list[tuple]:
    """Every learning figure as ``(function, args, kwargs)``, in the order of :func:`plot_all`;
    each writes its PNGs and returns their paths. The functions are top-level and the
    arguments picklable: the pipeline draws them in a process pool."""
    jobs: list[tuple] = [(f, (model, logs, out_dir), {})
                         for f in (fig_3_2, fig_3_3, fig_3_6, fig_3_7, fig_4_7, fig_4_8, fig_4_9, fig_4_10)]
    jobs += [(fig_D, (model, logs, out_dir), {"parts": (k,)}) for k in range(len(FIG_D_PARTS))]
    return jobs


def plot_all(model, logs, out_dir) -> list[Path]:
    """Every learning figure; returns the written paths."""
    out: list[Path] = []
    for f, args, kw in figure_jobs(model, logs, out_dir):
        out += f(*args, **kw)
    return out


__all__ = ["fig_3_2", "fig_3_3", "fig_3_6", "fig_3_7", "fig_4_7", "fig_4_8", "fig_4_9", "fig_4_10", "fig_D",
           "FIG_D_PARTS", "figure_jobs", "plot_all", "label"]
