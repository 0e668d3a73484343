"""Figures of the demonstration references and data (thesis fig. 4-5 and Appendix C, figs. C-1 .. C-5).

The demonstrations track noisy quintic via-point references (eq. 4-29,
:mod:`impact_lfd.references`); each demonstration's log keeps its drawn
references in ``log.meta["reference"]`` (:meth:`DemoReference.to_dict`, the
mode-1 part as built at ``grasp_complete``). Every function here takes
``(demos, params, out_dir)``, draws those references with their via points
(stars) -- figs. C-2 and C-5 also the data, as the thesis's do -- writes one
PNG and returns its path in a list. Matplotlib through
:class:`matplotlib.figure.Figure` with the Agg canvas only.

Style: fig. C-1 and C-3 as the thesis's caption of C-3 says, "reference
trajectories indicated by a black line, via points by red stars" (every
demonstration); figs. 4-5, C-4 and C-5 one colour per demonstration.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from impact_lfd import figstyle
from impact_lfd.errors import InputError
from impact_lfd.log import FREE, LIFT, RolloutLog
from impact_lfd.references import BOX_REF_NAMES, EE_REF_NAMES, DemoReference, QuinticSpline
from impact_lfd.state import Q_NAMES

DEMO_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
VIA = dict(ls="none", marker="*", ms=10, mec="k", mew=0.6, zorder=5)
UNITS = {"x": "m", "y": "m", "theta": "rad"}
TEX = {"x_1": r"$\bar{x}_1^{ref}(t, 0)$", "y_1": r"$\bar{y}_1^{ref}(t, 0)$", "x_2": r"$\bar{x}_2^{ref}(t, 0)$",
       "y_2": r"$\bar{y}_2^{ref}(t, 0)$", "x_b": r"$\bar{x}_b^{ref}(t, 1)$", "y_b": r"$\bar{y}_b^{ref}(t, 1)$",
       "theta_b": r"$\bar{\theta}_b^{ref}(t, 1)$"}


def _new(nrows=1, ncols=1, size=(8.0, 4.2), sharex=False):
    return figstyle.new(nrows, ncols, size, sharex)


def _save(fig: Figure, out_dir, name: str) -> list[Path]:
    return [figstyle.save(fig, out_dir, name)]


def demo_references(demos: Sequence[RolloutLog]) -> list[DemoReference]:
    """The drawn references of each demonstration, with the mode-1 part built at its grasp.

    Raises:
        InputError: a log holds no reference record, or no mode-1 reference (it never grasped).
    """
    out = []
    for d, lg in enumerate(demos):
        rec = lg.meta.get("reference")
        if not rec or rec.get("lift") is None:
            raise InputError(f"demonstration {d} holds no (mode-1) reference record; re-run 'impact-lfd demos'")
        out.append(DemoReference.from_dict(rec))
    return out


def _color(d: int) -> str:
    return DEMO_COLORS[d % len(DEMO_COLORS)]


def _draw(ax, spline: QuinticSpline, j: int, color: str, label: str | None, t_hi: float | None = None,
          via_color: str | None = None) -> None:
    """Spline coordinate j from its first via point to its last (or t_hi), and its via points."""
    hi = spline.t_end if t_hi is None else t_hi
    t = np.linspace(spline.t_start, hi, 400)
    ax.plot(t, spline.sample(t)[0][:, j], color=color, lw=1.3, label=label)
    k = spline.t <= hi + 1e-12
    ax.plot(spline.t[k], spline.p[k, j], mfc=via_color or color, **VIA)


def _noisy_via_points(std: Sequence[float]) -> str:
    """'3 and 5' for the mode-1 via points (2..5) whose value has noise (DemoParams.lift_*_std)."""
    k = [str(n + 2) for n, s in enumerate(std) if s > 0]
    return " and ".join(k) if k else "none"


def _label_axes(ax, name: str, xlabel: bool = True) -> None:
    unit = UNITS[name.split("_")[0]]
    ax.set_ylabel(f"{TEX[name]} [{unit}]")
    if xlabel:
        ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)


def _via_legend(ax, line_color: str = "k", via_color: str = "tab:red") -> None:
    ax.plot([], [], color=line_color, lw=1.3, label="reference (quintics, 4-29)")
    ax.plot([], [], mfc=via_color, label="via points", **VIA)
    ax.legend(fontsize=8, loc="best")


# --------------------------------------------------------------------------
# mode 0: end effectors in free motion


def fig_C_1(demos: Sequence[RolloutLog], params, out_dir) -> list[Path]:
    """Fig. C-1: the end-effector references of mode 0, one quintic (two via points) each."""
    refs = demo_references(demos)
    fig, ax = _new(2, 2, size=(10, 6.2), sharex=True)
    for j, name in enumerate(EE_REF_NAMES):
        a = ax[j // 2, j % 2]
        for r in refs:
            _draw(a, r.ee, j, "k", None, via_color="tab:red")
        _label_axes(a, name, xlabel=j >= 2)
    _via_legend(ax[0, 0])
    fig.suptitle(f"Demonstration references of the end effectors in free motion, {len(refs)} demonstrations: one "
                 "quintic per coordinate,\nnoise on the initial positions and the final velocities (App. C); "
                 "each tracked until its first end-effector contact", fontsize=10)
    return _save(fig, out_dir, "figC-1_refs_ee_mode0.png")


def _two_demos(demos: Sequence[RolloutLog]) -> list[int]:
    """The demonstrations with the earliest and the latest first contact t_0^{1|d}."""
    t = np.array([lg.events["first_ee_contact"] for lg in demos], dtype=float)
    ok = np.flatnonzero(np.isfinite(t))
    if ok.size < 2:
        raise InputError("fig. C-2 needs two demonstrations with a first end-effector contact")
    return [int(ok[np.argmin(t[ok])]), int(ok[np.argmax(t[ok])])]


def fig_C_2(demos: Sequence[RolloutLog], params, out_dir, *, every: int = 10) -> list[Path]:
    """Fig. C-2: demonstration data of two demonstrations up to their event times t_0^{1|d}."""
    pick = _two_demos(demos)
    fig, ax = _new(2, 2, size=(10, 6.2), sharex=True)
    for j, name in enumerate(EE_REF_NAMES):
        a = ax[j // 2, j % 2]
        col = Q_NAMES.index(name)
        for d in pick:
            lg = demos[d]
            m = lg.mode_mask(FREE)
            t1 = lg.events["first_ee_contact"]
            a.plot(lg.t[m][::every], lg.q[m, col][::every], "o", ms=3, color=_color(d),
                   label=f"demo {d} data" if j == 0 else None)
            a.axvline(t1, color=_color(d), ls="--", lw=1,
                      label=rf"$t_0^{{1|{d}}}$ = {t1:.3f} s" if j == 0 else None)
        a.set_ylabel(f"${name.split('_')[0]}_{{{name.split('_')[1]}}}$ [m]")
        a.grid(alpha=0.3)
        if j >= 2:
            a.set_xlabel("t [s]")
    ax[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(f"Demonstration data of demonstrations {pick[0]} and {pick[1]} (the earliest and the latest first "
                 "contact),\nplotted until their first end-effector contact "
                 rf"$t_0^{{1|d}}$ (dashed); 1 in {every} samples", fontsize=10)
    return _save(fig, out_dir, "figC-2_data_ee_mode0.png")


# --------------------------------------------------------------------------
# mode 1: lifting the box


def _mode1_end(lg: RolloutLog, lift) -> float:
    """The end of a demonstration's mode 1 (its first shelf contact), else the reference's end."""
    t = lg.events["first_shelf_contact"]
    return float(t) if np.isfinite(t) else float(lift.t_end)


def fig_C_3(demos: Sequence[RolloutLog], params, out_dir) -> list[Path]:
    """Fig. C-3: the box pose and normal-force references of mode 1 (black) and their via points (red stars)."""
    refs = demo_references(demos)
    dp = params.demo
    fig, ax = _new(2, 2, size=(10, 6.2), sharex=True)
    for j, name in enumerate(BOX_REF_NAMES):
        a = ax[j // 2, j % 2]
        for r in refs:
            _draw(a, r.lift.box, j, "k", None, via_color="tab:red")
        _label_axes(a, name, xlabel=False)
    a = ax[1, 1]
    for r, lg in zip(refs, demos, strict=True):
        _draw(a, r.lift.force, 0, "k", None, t_hi=None, via_color="tab:red")
        t = np.linspace(r.lift.force.t_end, _mode1_end(lg, r.lift), 50)
        a.plot(t, r.lift.force.sample(t)[0][:, 0], color="k", lw=1.3)
    a.set_ylabel(r"$\bar{\lambda}_{N,1}^{ref} = \bar{\lambda}_{N,2}^{ref}$ [N]")
    a.grid(alpha=0.3)
    for a in ax[1]:
        a.set_xlabel("t [s]")
    _via_legend(ax[0, 0])
    fig.suptitle(f"Demonstration references of the lifting mode, {len(refs)} demonstrations: four quintics "
                 "through five via points for the box pose\n(via point 1: the measured box state at the grasp; "
                 f"noise on via points {_noisy_via_points(dp.lift_x_std)} of $x_b$, "
                 f"{_noisy_via_points(dp.lift_y_std)} of $y_b$, {_noisy_via_points(dp.lift_theta_std)} of "
                 r"$\theta_b$)" "\nand one quintic ramp (two via points) for the normal forces, then constant",
                 fontsize=10)
    return _save(fig, out_dir, "figC-3_refs_box_forces_mode1.png")


def fig_4_5(demos: Sequence[RolloutLog], params, out_dir) -> list[Path]:
    """Fig. 4-5: the references y_b^ref(t, 1) of every demonstration, four quintics through five via points."""
    refs = demo_references(demos)
    fig, ax = _new(size=(8.5, 4.5))
    a = ax[0, 0]
    for d, r in enumerate(refs):
        _draw(a, r.lift.box, BOX_REF_NAMES.index("y_b"), _color(d), f"demo {d}")
    a.plot([], [], mfc="w", label="via points", **VIA)
    _label_axes(a, "y_b")
    a.set_title(f"Demonstration references of the box height in the lifting mode, {len(refs)} demonstrations\n"
                f"four quintics (4-29); noise on via points {_noisy_via_points(params.demo.lift_y_std)}; "
                "via point 1: the measured box state at the grasp", fontsize=10)
    a.legend(fontsize=8, loc="lower right")
    return _save(fig, out_dir, "fig4-5_refs_yb_mode1.png")


def fig_C_4(demos: Sequence[RolloutLog], params, out_dir) -> list[Path]:
    """Fig. C-4: the references theta_b^ref(t, 1) of every demonstration; signed 4th and 5th via points."""
    refs = demo_references(demos)
    dp = params.demo
    fig, ax = _new(size=(8.5, 4.5))
    a = ax[0, 0]
    for d, r in enumerate(refs):
        sign = "-" if r.theta_sign < 0 else "+"
        _draw(a, r.lift.box, BOX_REF_NAMES.index("theta_b"), _color(d), f"demo {d} (sign {sign})")
    a.axhline(0, color="k", lw=0.6)
    _label_axes(a, "theta_b")
    signed = " and ".join(str(n + 2) for n, s in enumerate(dp.lift_theta_signed) if s)
    n_neg = sum(r.theta_sign < 0 for r in refs)
    a.set_title(f"Demonstration references of the box angle, lifting mode:\nvia points {signed} have noise and a "
                f"Bernoulli sign (negative with probability {dp.p_theta_negative:g});\nnegative in {n_neg} of "
                f"{len(refs)} demonstrations", fontsize=10)
    a.legend(fontsize=8, loc="best")
    return _save(fig, out_dir, "figC-4_refs_theta_b_mode1.png")


def fig_C_5(demos: Sequence[RolloutLog], params, out_dir, *, every: int = 40) -> list[Path]:
    """Fig. C-5: the references lambda_N1^ref(t, 1) of every demonstration and the data of tracking them."""
    refs = demo_references(demos)
    fig, ax = _new(size=(8.5, 4.5))
    a = ax[0, 0]
    for d, (r, lg) in enumerate(zip(refs, demos, strict=True)):
        c = _color(d)
        _draw(a, r.lift.force, 0, c, f"demo {d} reference")
        t = np.linspace(r.lift.force.t_end, _mode1_end(lg, r.lift), 50)
        a.plot(t, r.lift.force.sample(t)[0][:, 0], color=c, lw=1.3)
        m = lg.mode_mask(LIFT)
        a.plot(lg.t[m][::every], lg.lambda_N[m, 0][::every], "o", ms=3, mfc="none", mec=c)
    a.plot([], [], "o", ms=3, mfc="none", mec="0.3", label=f"data (1 in {every} samples)")
    a.plot([], [], mfc="w", label="via points", **VIA)
    a.axhline(params.controller.lambda_N_min, color="0.4", ls=":", lw=1,
              label=rf"$\lambda_N^{{min}}$ = {params.controller.lambda_N_min:g} N (4-22)")
    a.set_xlabel("t [s]")
    a.set_ylabel(r"$\bar{\lambda}_{N,1}^{ref}(t, 1)$, $\lambda_{N,1}$ [N]")
    a.grid(alpha=0.3)
    a.set_title("Normal-force references of end effector 1 in the lifting mode: a quintic ramp from the "
                f"measured force\nat the grasp to {params.demo.force_ref:g} N, then constant; and the "
                "demonstration data", fontsize=10)
    a.legend(fontsize=7, loc="upper right", ncol=2)
    return _save(fig, out_dir, "figC-5_refs_data_lambda_N1_mode1.png")


#: the reference figures in the order the report shows them
REFERENCE_FIGURES = (fig_4_5, fig_C_1, fig_C_2, fig_C_3, fig_C_4, fig_C_5)

__all__ = ["demo_references", "fig_4_5", "fig_C_1", "fig_C_2", "fig_C_3", "fig_C_4", "fig_C_5",
           "REFERENCE_FIGURES", "DEMO_COLORS"]
