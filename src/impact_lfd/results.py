"""The README's result tables, rendered from the JSON files committed under ``docs/results/``.

``scripts/render_readme.py`` slims a run's outputs into ``docs/results/`` and
rewrites every table of the README between its markers::

    <!-- table: NAME -->
    ...generated...
    <!-- end table: NAME -->

``tests/test_readme.py`` fails when a table in the README differs from what
:func:`render` makes of the committed JSON, so no result number in these tables
is typed by hand.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from impact_lfd.log import EVENTS

#: controllers in the tables' order: RS, then the baselines
ORDER = ("rs", "classical_interim", "classical")
#: the files under docs/results/ and what writes them
FILES = {
    "reproduce": "reproduce_seed0.json",     # slim summary.json of `impact-lfd reproduce` (seed 0)
    "validate": "validate.json",             # slim validate.json of the same run
    "seeds_a": "seed_sweep_0-9.json",        # scripts/seed_sweep.py --first 0 --seeds 10
    "seeds_b": "seed_sweep_10-19.json",      # scripts/seed_sweep.py --first 10 --seeds 10
}
_MARK = re.compile(r"(<!-- table: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end table: (?P=name) -->)", re.S)


def _f(x, fmt: str = ".3f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _seeds(sweep: dict[str, Any]) -> str:
    s = sweep["seeds"]
    return f"{s[0]}–{s[-1]}"


# --------------------------------------------------------------------------
# slimming the raw outputs


def slim_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The per-run numbers the tables use, from a ``summary.json``."""
    keep = ("success", "failure", "first_corner", "peak_error_near_impacts", "peak_error_near_demonstrated_impacts",
            "impact_phase_contact")
    ex = {sc: {c: {k: m.get(k) for k in keep} for c, m in d.items()} for sc, d in summary["executions"].items()}
    return {"seed": summary["seed"], "package_version": summary.get("package_version"), "executions": ex}


def slim_validation(validate: dict[str, Any]) -> dict[str, Any]:
    return {k: validate[k] for k in ("drop", "squeeze", "push", "corner_drop", "tolerances") if k in validate}


def slim_sweep(sweep: dict[str, Any]) -> dict[str, Any]:
    return {k: sweep[k] for k in ("seeds", "table", "ratios", "demos_success", "demos_total")}


# --------------------------------------------------------------------------
# tables


def per_event(d: dict[str, Any]) -> str:
    """Seed 0: success and peak velocity error near each event, RS / classical_interim / classical [m/s]."""
    ex = d["reproduce"]["executions"]
    rows = []
    for sc, runs in ex.items():
        ctl = [c for c in ORDER if c in runs]
        label = sc
        if sc == "reversed" and runs.get("rs", {}).get("first_corner"):
            label = f"reversed (lands {runs['rs']['first_corner']} first)"
        row = [label, " / ".join("ok" if runs[c]["success"] else "FAIL" for c in ctl),
               " / ".join(_f(runs[c]["peak_error_near_impacts"]["velocity"]) for c in ctl)]
        for e in EVENTS:
            row.append(" / ".join(_f(runs[c]["peak_error_near_impacts"]["per_event"][e]["velocity"]) for c in ctl))
        row.append(" / ".join(_f(runs[c]["peak_error_near_demonstrated_impacts"]["velocity"]) for c in ctl))
        rows.append(row)
    return _table(["scenario", "success", "all events", "first contact", "grasp complete", "first shelf contact",
                   "placed", "demonstrated windows"], rows)


def _ratio_seed0(runs: dict[str, Any], b: str) -> str:
    rs, bl = runs.get("rs"), runs.get(b)
    if rs is None or bl is None:
        return "–"
    r, v = rs["peak_error_near_impacts"]["velocity"], bl["peak_error_near_impacts"]["velocity"]
    if r is None or not v:
        return "– (no event reached)"
    return f"{r / v:.3g}" + ("" if bl["success"] else " (baseline failed)")


def _median_range(sweep: dict[str, Any], sc: str, b: str, key: str) -> str:
    r = sweep["ratios"].get(sc, {}).get(b, {}).get(key)
    if not r:
        return "–"
    return f"{r['median']:.3g} [{r['min']:.3g}, {r['max']:.3g}]" + ("" if r["n"] == len(sweep["seeds"]) else
                                                                       f" (n = {r['n']})")


def ratios(d: dict[str, Any], sweep: str = "seeds_a", seed0: bool = True) -> str:
    """RS / baseline peak velocity error near impacts: seed 0, and median [min, max] over a sweep."""
    ex, sw = d["reproduce"]["executions"], d[sweep]
    seeds = _seeds(sw)
    header = ["scenario"]
    for b in ORDER[1:]:
        header += ([f"RS / {b}, seed 0"] if seed0 else []) + [f"RS / {b}, seeds {seeds}",
                                                               f"demonstrated windows, seeds {seeds}"]
    rows = []
    for sc, runs in ex.items():
        row = [sc]
        for b in ORDER[1:]:
            row += ([_ratio_seed0(runs, b)] if seed0 else []) + [
                _median_range(sw, sc, b, "peak_velocity_error"),
                _median_range(sw, sc, b, "peak_velocity_error_demonstrated")]
        rows.append(row)
    return _table(header, rows)


def success(d: dict[str, Any]) -> str:
    """Successes per scenario and controller over the two seed sweeps; scenarios with equal counts share a row."""
    a, b = d["seeds_a"], d["seeds_b"]
    na, nb = len(a["seeds"]), len(b["seeds"])
    groups: dict[tuple, list[str]] = {}
    for sc in a["table"]:
        key = tuple((a["table"][sc].get(c, 0), b["table"].get(sc, {}).get(c, 0)) for c in ORDER)
        groups.setdefault(key, []).append(sc)
    rows = []
    for key, scs in groups.items():
        each = " each" if len(scs) > 1 else ""
        rows.append([", ".join(scs)] + [f"{x}/{na} · {y}/{nb}{each}" for x, y in key])
    return _table(["scenarios", *[f"`{c}`, seeds {_seeds(a)} · {_seeds(b)}" for c in ORDER]], rows)


_VALIDATION_ROWS = (
    ("drop", "fitted stiffness [N/m] (2k = 2e5)", "fitted_stiffness_Npm", ".0f"),
    ("drop", "peak force [N]", "peak_force_N", ".1f"),
    ("drop", "rebound velocity [m/s]", "rebound_velocity_mps", ".4f"),
    ("drop", "static penetration [m]", "static_penetration_m", ".4g"),
    ("drop", "contact duration [s]", "contact_duration_s", ".5f"),
    ("squeeze", "normal force [N]", "normal_force_N", ".3f"),
    ("squeeze", "penetration [m]", "penetration_m", ".4g"),
    ("squeeze", "slip velocity [m/s]", "slip_velocity_mps", ".5f"),
    ("push", "friction force [N]", "friction_force_N", ".3f"),
)


def validation(d: dict[str, Any]) -> str:
    """MuJoCo against the ODE model (eq. 4-2): the open-loop cases of ``impact-lfd validate``."""
    v = d["validate"]
    tol = v.get("tolerances", {})
    rows = []
    for case, label, key, fmt in _VALIDATION_ROWS:
        c = v[case]
        rel = c["relative_error"].get(key)
        t = tol.get(case, {}).get(key)
        rows.append([case, label, format(c["ode"][key], fmt), format(c["mujoco"][key], fmt),
                     "–" if rel is None else f"{100 * rel:.2g} %", "report" if t is None else f"{100 * t:.0f} %"])
    cd = v["corner_drop"]
    rows.append(["corner_drop", "first corner / time between corners",
                 f"{cd['ode']['first_contact_corner']} / {1e3 * cd['ode']['time_between_corner_contacts_s']:.0f} ms",
                 f"{cd['mujoco']['first_contact_corner']} / "
                 f"{1e3 * cd['mujoco']['time_between_corner_contacts_s']:.0f} ms", "–", "–"])
    return _table(["case", "quantity", "ODE", "MuJoCo", "rel. error", "target"], rows)


def impact_phase(d: dict[str, Any]) -> str:
    """RS, seed 0: the contact that opened each impact phase, through the phase (the thesis: it stays)."""
    rows = []
    for sc, runs in d["reproduce"]["executions"].items():
        ipc = (runs.get("rs") or {}).get("impact_phase_contact") or {}
        for key, label in (("first_impact", "first"), ("second_impact", "second")):
            c = ipc.get(key)
            if c is None:
                rows.append([sc, label] + ["–"] * 6)
                continue
            rows.append([sc, label, c["contact"], f"{c['duration_ms']:.0f}", str(c["separations"]),
                         f"{c['longest_gap_ms']:.0f}", f"{c['largest_separation_mm']:.2f}",
                         f"{100 * c['contact_fraction']:.0f}"])
    return _table(["scenario", "impact phase", "contact", "phase [ms]", "separations", "longest gap [ms]",
                   "largest separation [mm]", "in contact [%]"], rows)


#: table name -> renderer
TABLES: dict[str, Callable[[dict[str, Any]], str]] = {
    "validation": validation, "per-event": per_event, "ratios": ratios, "success": success,
    "ratios-10-19": lambda d: ratios(d, "seeds_b", seed0=False),
    "impact-phase": impact_phase,
}


def load(results_dir) -> dict[str, Any]:
    out = {}
    for key, name in FILES.items():
        p = Path(results_dir) / name
        out[key] = json.loads(p.read_text())
    return out


def render(readme: str, data: dict[str, Any]) -> str:
    """``readme`` with every marked table replaced by its rendering of ``data``."""
    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in TABLES:
            raise KeyError(f"README marks an unknown table {name!r}; known: {', '.join(TABLES)}")
        return m.group(1) + TABLES[name](data) + m.group(4)

    return _MARK.sub(sub, readme)


def marked(readme: str) -> list[str]:
    """The table names the README marks."""
    return [m.group("name") for m in _MARK.finditer(readme)]
