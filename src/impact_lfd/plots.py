"""Figures (matplotlib, Agg backend, PNG).

Validation comparisons here; the learning figures live in
:mod:`impact_lfd.plots_learning`, the execution figures in
:mod:`impact_lfd.plots_exec`.
"""

from __future__ import annotations

from pathlib import Path

from impact_lfd import figstyle
from impact_lfd.state import C_CORNER, C_EE

PLANT_STYLE = {"ode": dict(color="k", lw=1.6, label="ODE (eq. 4-2)"),
               "mujoco": dict(color="tab:orange", lw=1.2, ls="--", label="MuJoCo")}


def plot_validation(traces, out_dir) -> list[Path]:
    """One PNG per validation case, ODE and MuJoCo overlaid."""
    out_dir = Path(out_dir)
    paths = []
    for case, per_plant in traces.items():
        fig, ax = figstyle.new(1, 3, size=(13, 3.6), sharex=False)
        axes = ax[0]
        for plant, runs in per_plant.items():
            tr = next(iter(runs.values()))
            st = PLANT_STYLE[plant]
            if case in ("drop", "corner_drop"):
                axes[0].plot(tr.t * 1e3, tr.delta[:, C_CORNER] * 1e3, **{**st, "label": None})
                axes[0].set(xlabel="t [ms]", ylabel="corner indentation δ3, δ4 [mm]")
                axes[1].plot(tr.t * 1e3, tr.lambda_N[:, C_CORNER].sum(1), **st)
                axes[1].set(xlabel="t [ms]", ylabel="floor normal force λN3 + λN4 [N]")
                axes[2].plot(tr.t * 1e3, tr.qd[:, 1], **st)
                axes[2].set(xlabel="t [ms]", ylabel="box vertical velocity [m/s]")
                for a in axes:
                    a.set_xlim(0, 60 if case == "drop" else 80)
            elif case == "squeeze":
                axes[0].plot(tr.t, tr.delta[:, C_EE] * 1e3, **{**st, "label": None})
                axes[0].set(xlabel="t [s]", ylabel="EE indentation δ1, δ2 [mm]")
                axes[1].plot(tr.t, tr.lambda_N[:, C_EE], **{**st, "label": None})
                axes[1].set(xlabel="t [s]", ylabel="normal forces λN1, λN2 [N]")
                axes[2].plot(tr.t, (tr.q[:, 1] - tr.q[0, 1]) * 1e3, **st)
                axes[2].set(xlabel="t [s]", ylabel="box slip y_b - y_b(0) [mm]")
            elif case == "task":
                axes[0].plot(tr.t, tr.q[:, 0], **{**st, "label": None})
                axes[0].plot(tr.t, tr.q[:, 1], **{**st, "label": None})
                axes[0].set(xlabel="t [s]", ylabel="box x_b, y_b [m]")
                axes[1].plot(tr.t, tr.lambda_N[:, C_EE], **{**st, "label": None})
                axes[1].set(xlabel="t [s]", ylabel="normal forces λN1, λN2 [N]", ylim=(-5, 80))
                axes[2].plot(tr.t, tr.delta[:, C_CORNER] * 1e3, **st)
                axes[2].set(xlabel="t [s]", ylabel="corner indentation δ3, δ4 [mm]", ylim=(-3, 1))
            elif case == "push":
                axes[0].plot(tr.t, tr.q[:, 0] - tr.q[0, 0], **st)
                axes[0].set(xlabel="t [s]", ylabel="box displacement x_b [m]")
                axes[1].plot(tr.t, tr.lambda_T[:, C_CORNER].sum(1), **st)
                axes[1].set(xlabel="t [s]", ylabel="floor friction λT3 + λT4 [N]")
                axes[2].plot(tr.t, tr.qd[:, 0], **st)
                axes[2].set(xlabel="t [s]", ylabel="box velocity [m/s]")
        # one entry per plant (a panel of two curves per plant labels both)
        entries = dict(zip(*reversed(axes[-1].get_legend_handles_labels()), strict=True))
        axes[-1].legend(entries.values(), entries.keys(), loc="best", fontsize=8)
        fig.suptitle(f"validation case '{case}': MuJoCo vs the ODE model")
        paths.append(figstyle.save(fig, out_dir, f"validate_{case}.png"))
    return paths
