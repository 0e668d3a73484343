"""Figures of ``impact-lfd sweep`` (matplotlib, Agg, PNG).

* ``success_vs_mismatch.png`` -- success rate per mismatch bin and controller, with Wilson 95 % bands;
* ``peak_velocity_error_vs_mismatch.png`` -- every run's peak velocity error near the impacts against
  its mismatch, with the bins' medians (the continuous version of fig. 2-1);
* ``success_vs_knobs.png`` -- success against each sampled knob (spaces with knobs other than the
  mismatch, e.g. ``default``);
* ``success_map.png`` -- task-instance spaces (``generalization``): a heat map of success over box x
  offset x shelf height offset per run label (conditioned references, unconditioned mean), drawn by
  :func:`success_maps` (which ``scripts/generalization_map.py``'s grid uses too).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd import figstyle


def _new(size, nrows: int = 1, ncols: int = 1):
    fig, axes = figstyle.new(nrows, ncols, size=size, sharex=False)
    return fig, axes


def _finish(fig, path: Path) -> Path:
    return figstyle.save(fig, path.parent, path.name)


def _style(c: str) -> dict[str, Any]:
    from impact_lfd.registry import CONTROLLERS

    st = dict(CONTROLLERS.entry(c).style) if c in CONTROLLERS else {}
    return {"color": st.get("color"), "label": st.get("label", c), "ls": st.get("linestyle", "-")}


def _rate_band(ax, edges, b: dict[str, Any], c: str) -> None:
    e = np.asarray(edges, float)
    mid = 0.5 * (e[1:] + e[:-1])
    rate = np.array([np.nan if x is None else x for x in b["success_rate"]], float)
    lo = np.array([np.nan if x is None else x[0] for x in b["ci95"]], float)
    hi = np.array([np.nan if x is None else x[1] for x in b["ci95"]], float)
    st = _style(c)
    ax.plot(mid, 100 * rate, marker="o", ms=3, color=st["color"], ls=st["ls"], label=st["label"])
    ax.fill_between(mid, 100 * lo, 100 * hi, color=st["color"], alpha=0.15, lw=0)


def plot_sweep(rows: list[dict[str, Any]], summary: dict[str, Any], analysis: dict[str, Any], space,
               out_dir) -> list[Path]:
    """Write the sweep's figures into ``out_dir``; returns their paths."""
    from impact_lfd.sweep import bin_mismatch, peak_velocity_error

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctl = list(analysis["controllers"])
    bins = summary["bins"]
    how = analysis["mismatch"]["binned_by"]
    paths = []

    fig, axs = _new((7, 4))
    ax = axs[0, 0]
    for c in ctl:
        _rate_band(ax, bins["edges"], bins[c], c)
    ax.set(xlabel=f"impact-timing mismatch [ms] ({how})", ylabel="success [%]", ylim=(-5, 105),
           title=f"success against the mismatch: space '{summary['space']}', {summary['runs']} perturbations "
                 "(Wilson 95 %)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_finish(fig, out / "success_vs_mismatch.png"))

    mis = bin_mismatch(rows)
    fig, axs = _new((7, 4))
    ax = axs[0, 0]
    e = np.asarray(bins["edges"], float)
    mid = 0.5 * (e[1:] + e[:-1])
    for c in ctl:
        st = _style(c)
        pts = [(mis[(int(r["index"]), c)], peak_velocity_error(r)) for r in rows if r["controller"] == c]
        pts = [(x, y) for x, y in pts if x is not None and y is not None]
        if pts:
            x, y = np.array(pts).T
            ax.scatter(x, y, s=5, alpha=0.35, color=st["color"], lw=0)
        med = np.array([np.nan if v is None else v for v in bins[c]["peak_vel_error_median"]], float)
        ax.plot(mid, med, color=st["color"], ls=st["ls"], label=f"{st['label']} (bin median)")
    ax.set_yscale("log")
    ax.set(xlabel=f"impact-timing mismatch [ms] ({how})", ylabel="peak velocity error near impacts [m/s]",
           title="peaking against the mismatch (runs without an impact are not shown)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    paths.append(_finish(fig, out / "peak_velocity_error_vs_mismatch.png"))

    knobs = {k: v for k, v in analysis["by_knob"].items() if k != "mismatch_ms"}
    if knobs:
        n = len(knobs)
        cols = min(3, n)
        nrows = -(-n // cols)
        fig, axes = _new((4.2 * cols, 3.0 * nrows), nrows, cols)
        for a, (k, d) in zip(axes.flat, knobs.items(), strict=False):
            for c in ctl:
                _rate_band(a, d["edges"], d[c], c)
            a.set(xlabel=f"{k} [{d['unit']}]", ylabel="success [%]", ylim=(-5, 105))
            a.grid(alpha=0.3)
        for a in list(axes.flat)[n:]:
            a.set_visible(False)
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"success against each perturbation: space '{summary['space']}', {summary['runs']} "
                     "perturbations (Wilson 95 %)")
        paths.append(_finish(fig, out / "success_vs_knobs.png"))
    tm = analysis.get("task_map")
    if tm:
        panels = []
        for c in ctl:
            g = np.array([[np.nan if v is None else v for v in row] for row in tm[c]["success_rate"]], float)
            k, n = int(np.sum(tm[c]["successes"])), int(np.sum(tm[c]["runs"]))
            panels.append((f"{_style(c)['label']} ({k}/{n} succeed)", g))
        paths.append(success_maps(tm["box_x_offset_edges_mm"], tm["shelf_height_offset_edges_mm"], panels,
                                  out / "success_map.png",
                                  f"success per task instance: '{summary['space']}', {summary['runs']} perturbations"
                                  " (grey: no run; dashed: +-5 cm)", unit="mm"))
    return paths


def success_maps(x_edges, y_edges, panels, path, title: str, unit: str = "cm") -> Path:
    """Heat maps of success side by side: ``panels`` = [(title, grid [y][x] of success rates in [0, 1], NaN
    where no run)] over the box x offset (``x_edges``) and the shelf height offset (``y_edges``), in ``unit``;
    a dashed square marks +-5 cm. Red is 0, green 1 (a map of single runs is two-coloured)."""
    from matplotlib.colors import LinearSegmentedColormap
    from matplotlib.patches import Rectangle

    cmap = LinearSegmentedColormap.from_list("success", ["#d62728", "#2ca02c"]).with_extremes(bad="0.85")
    fig, axes = figstyle.new(1, len(panels), size=(4.5 * len(panels), 4), sharex=False)
    five = 50.0 if unit == "mm" else 5.0
    xe, ye = np.asarray(x_edges, float), np.asarray(y_edges, float)
    for ax, (name, grid) in zip(axes[0], panels, strict=True):
        ax.pcolormesh(xe, ye, np.ma.masked_invalid(np.asarray(grid, float)), cmap=cmap, vmin=0, vmax=1)
        ax.set_title(name)
        ax.set_xlabel(f"box x offset [{unit}]")
        ax.add_patch(Rectangle((-five, -five), 2 * five, 2 * five, fill=False, ls="--", color="k", lw=1))
    axes[0, 0].set_ylabel(f"shelf height offset [{unit}]")
    fig.suptitle(title)
    path = Path(path)
    return figstyle.save(fig, path.parent, path.name)
