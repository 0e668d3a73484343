"""The figure helpers every plot module shares, and the one style file they all load.

:data:`STYLE` (``impact_lfd.mplstyle`` beside this module) is applied once, when this module is imported
(``matplotlib.style.use``); :func:`new` makes an Agg figure, :func:`save` writes it at :data:`DPI`,
:func:`events` draws the impact events as labelled vertical lines (one colour per event, one line style per
run) and notes in the legend a run that never reached an event, and :func:`coincide` says whether two
curves lie on top of each other (the legend says so, since only one of them can be seen).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.style  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

STYLE = Path(__file__).with_name("impact_lfd.mplstyle")
matplotlib.style.use(STYLE)

#: the resolution of every saved figure (tests lower it)
DPI = 120
#: zlib level of the PNGs: 1 gives the same pixels as matplotlib's default 6, in files about 8 % larger, and
#: saves about 6 % of a figure's time (the 31 figures of a reproduction: 10.30 s against 10.94 s, one process)
PNG_COMPRESS_LEVEL = 1
#: the impact events in order, their colours and their labels
EVENTS = ("first_ee_contact", "grasp_complete", "first_shelf_contact", "placed")
EVENT_COLORS = {"first_ee_contact": "tab:green", "grasp_complete": "tab:purple",
                "first_shelf_contact": "tab:olive", "placed": "tab:brown"}
EVENT_LABELS = {"first_ee_contact": "first EE contact", "grasp_complete": "grasp complete",
                "first_shelf_contact": "first shelf contact", "placed": "placed"}


def new(nrows: int = 1, ncols: int = 1, size=(8.0, 4.2), sharex: bool = True):
    """A constrained-layout Agg figure and its (nrows, ncols) array of axes."""
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)


def save(fig: Figure, out_dir, name: str) -> Path:
    """Write ``fig`` to ``out_dir/name`` (the folder is created) at :data:`DPI`; returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    p = out_dir / name
    png = p.suffix.lower() == ".png"
    fig.savefig(p, dpi=DPI, **({"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if png else {}))
    return p


def _times(src) -> Mapping[str, float]:
    return src.events if hasattr(src, "events") else src


def events(ax, runs, names: Sequence[str] = EVENTS, *, who: str | None = None, style: str = ":",
           color: str | None = None, label: bool = True, text: bool = False) -> list[str]:
    """Vertical lines at the events of ``runs`` (a log, an events dict, or a sequence of them).

    One colour per event (or ``color``), line style ``style``; ``label`` puts each event once into the
    legend (``who`` appended: "first EE contact (RS)"); ``text`` writes the event's name at the top of the
    axes. Returns the events that no run reached; where ``who`` is given and ``label`` is set, they get
    one legend entry "who: never reached ...".
    """
    if hasattr(runs, "events") or isinstance(runs, Mapping):
        runs = [runs]
    missing = []
    trans = ax.get_xaxis_transform()
    for e in names:
        first = True
        for r in runs:
            te = _times(r).get(e)
            te = math.nan if te is None else float(te)
            if not math.isfinite(te):
                continue
            lab = None
            if label and first:
                lab = EVENT_LABELS.get(e, e) + (f" ({who})" if who else "")
            ax.axvline(te, color=color or EVENT_COLORS.get(e, "0.4"), ls=style, lw=1.0, alpha=0.85, label=lab)
            if text and first:
                # a label inside the axes: clipped to them (a zoomed figure hides the events outside its
                # window) and left out of the constrained layout, which otherwise makes room for a label
                # outside the window until the axes collapse and the layout is dropped
                ax.text(te, 0.99, " " + EVENT_LABELS.get(e, e), transform=trans, rotation=90, va="top",
                        ha="right", fontsize=7, color=color or EVENT_COLORS.get(e, "0.4"), clip_on=True,
                        in_layout=False)
            first = False
        if first:
            missing.append(e)
    if missing and who and label:
        what = ("any event" if len(missing) == len(names) and len(names) > 1
                else ", ".join(EVENT_LABELS.get(e, e) for e in missing))
        ax.plot([], [], ls="none", marker="x", color="k", label=f"{who}: never reached {what}")
    return missing


def coincide(a: np.ndarray, b: np.ndarray, rtol: float = 0.01) -> bool:
    """True where the curves ``a`` and ``b`` (same samples) differ by less than ``rtol`` of their range
    everywhere both are finite (so that one hides the other in a plot)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return False
    k = np.isfinite(a) & np.isfinite(b)
    if not k.any() or (np.isfinite(a) != np.isfinite(b)).any():
        return False
    scale = max(float(np.ptp(a[k])), float(np.ptp(b[k])), 1e-12)
    return float(np.max(np.abs(a[k] - b[k]))) <= rtol * scale
