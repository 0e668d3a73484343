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
import statistics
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
    "validate_as_written": "validate_as_written.json",  # impact-lfd validate --variant as_written (slim)
    "seeds_a": "seed_sweep_0-9.json",        # scripts/seed_sweep.py --first 0 --seeds 10
    "seeds_b": "seed_sweep_10-19.json",      # scripts/seed_sweep.py --first 10 --seeds 10
    "seeds_alt": "seed_sweep_alt.json",      # scripts/seed_sweep.py --seeds 20 --set ... (params_changed)
    "ablation": "ablation.json",             # impact-lfd ablate --seeds 0..19
    "bench": "bench.json",                   # impact-lfd bench --out docs/results/bench.json (full, quiet machine)
    "bench_ab": "bench_ab.json",             # python scripts/bench_ab.py --base COMMIT (interleaved A/B)
    "detect": "detect.json",                 # slim detect.json of impact-lfd detect-eval --seeds 0..19
    # the same with --set detector.observer_learn=samples (the observer's thresholds by the objective before)
    "detect_samples": "detect_samples.json",
    "main_job": "main_job.json",             # the wall times of a fresh `impact-lfd reproduce` (with videos)
    "promp_acceleration": "reproduce_seed0_promp.json",  # slim summary of reproduce --ref-acceleration promp
    "loop_point": "loop_point.json",         # python scripts/loop_point_contact.py --seeds 10
    "departure_agreement": "departure_agreement.json",  # python scripts/departure_agreement.py
    "baumgarte": "baumgarte.json",           # python scripts/baumgarte_residual.py --seeds 20
    "dual_panda": "dual_panda.json",         # PYTHONPATH=src python scripts/dual_panda_results.py
    "dual_panda_impratio1": "dual_panda_impratio1.json",  # dual_panda_results.py --set contact.impratio=1
    # dual_panda_results.py --set "contact.solref=[0.005,1.0]", and "contact.solreffriction=[0.005,1.0]" / 0.003
    "dual_panda_solref5": "dual_panda_solref5.json",
    "dual_panda_solreffriction5": "dual_panda_solreffriction5.json",
    # dual_panda_results.py --set "contact.solref=[0.02,1.0]" --set "contact.solreffriction=[0.003,1.0]", before
    # the moment cost existed: today's default without it; and the record of the prototype's settings
    "dual_panda_no_moment_cost": "dual_panda_no_moment_cost.json",
    "dual_panda_previous": "dual_panda_previous.json",
    "dual_panda_solreffriction3": "dual_panda_solreffriction3.json",
    "dual_panda_slip": "dual_panda_slip.json",  # PYTHONPATH=src python scripts/dual_panda_slip.py
    "bad_inputs": "bad_inputs.json",         # python scripts/bad_inputs.py (checked by tests/test_bad_inputs.py)
    "sweep_default": "sweep_default.json",   # impact-lfd sweep --space default (slim sweep.json + analysis.json)
    "sweep_timing": "sweep_timing.json",     # impact-lfd sweep --space timing
    "sweep_scaling": "sweep_scaling.json",   # scripts/bench_sweep.py
    # impact-lfd sweep SEED0_MODEL --runs 500 --controllers rs,classical --workers 2 (slim_sweep_timed)
    "sweep_1000": "sweep_1000.json",
    "observer_gain": "observer_gain.json",   # scripts/observer_gain.py --out
    "observer_estimator": "observer_estimator.json",  # python scripts/observer_estimator.py --out
    # impact-lfd reproduce --detector observer [--sensor-noise 1e-4,1e-3] --no-video (slim_detector_run, each)
    "detector_pipeline": "detector_pipeline.json",
    "generalization": "generalization.json",  # scripts/generalization_map.py --model SEED0_MODEL --n 11
    # impact-lfd sweep --task dual_panda SEED0_MODEL --runs 50 --workers 1 (slim_dual_panda_sweep)
    "dual_panda_sweep": "dual_panda_sweep.json",
    "dual_panda_ablation": "dual_panda_ablation.json",  # impact-lfd ablate --task dual_panda --seeds 0..1 (slim)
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
            "impact_phase_contact", "min_normal_force_N_mode1_after_ramp", "ee_contact_times", "description")
    ex = {sc: {c: {k: m.get(k) for k in keep} for c, m in d.items()} for sc, d in summary["executions"].items()}
    return {"seed": summary["seed"], "package_version": summary.get("package_version"), "executions": ex,
            "learning": summary.get("learning")}


def slim_validation(validate: dict[str, Any]) -> dict[str, Any]:
    return {k: validate[k] for k in ("drop", "squeeze", "push", "corner_drop", "task", "tolerances") if k in validate}


def slim_ablation(a: dict[str, Any]) -> dict[str, Any]:
    return {"seeds": a["seeds"], "scenarios": a["scenarios"], **({"task": a["task"]} if "task" in a else {}),
            "departures": {n: {k: v for k, v in e.items() if k != "runs"} for n, e in a["departures"].items()}}


def slim_sweep(sweep: dict[str, Any]) -> dict[str, Any]:
    return {k: sweep[k] for k in ("seeds", "table", "ratios", "demos_success", "demos_total",
                                  "min_normal_force_after_ramp", "params_changed") if k in sweep}


#: what the robustness tables read from a sweep's analysis.json
_ANALYSIS_KEYS = ("seed", "model_sha256", "space", "controllers", "runs", "rows", "errors", "mismatch", "all_success",
                  "peak_vel_error_ratio", "calibration", "invocations", "by_knob")


def slim_robustness(sweep: dict[str, Any], analysis: dict[str, Any]) -> dict[str, Any]:
    """A sweep's ``sweep.json`` and the parts of its ``analysis.json`` the README uses."""
    a = {k: analysis[k] for k in _ANALYSIS_KEYS if k in analysis}
    if "calibration" in a:   # the table is in DIR/calibration.json; keep its error
        a["calibration"] = {"error": a["calibration"]["error"], "controller": a["calibration"]["controller"],
                            "monotone": a["calibration"]["monotone"]}
    return {"sweep": sweep, "analysis": a}


def _failure_of(row: dict[str, Any]) -> str:
    """A failed sweep run's reason, shortened to its kind (the text before a number or a parenthesis)."""
    f = str(row.get("error") or row.get("failure") or "unknown")
    f = re.split(r" \(| at t ?=|: t =|\d", f, maxsplit=1)[0].strip(" :;,")
    return f or "unknown"


def slim_dual_panda_sweep(sweep: dict[str, Any], analysis: dict[str, Any], rows: list[dict[str, Any]]) -> dict:
    """A dual-Panda sweep's ``sweep.json``, the parts of its ``analysis.json`` the README uses, the measured
    mismatch's range and the failed runs' reasons by kind per controller (from ``runs.jsonl``)."""
    out = slim_robustness(sweep, analysis)
    mine = [r for r in rows if r["index"] < sweep["runs"] and r["controller"] in sweep["controllers"]]
    fails: dict[str, dict[str, int]] = {c: {} for c in sweep["controllers"]}
    for r in mine:
        if not r["success"]:
            k = _failure_of(r)
            fails[r["controller"]][k] = fails[r["controller"]].get(k, 0) + 1
    mis = [r["mismatch_ms"] for r in mine if r["controller"] == "rs" and r.get("mismatch_ms") is not None]
    pv = {c: sorted(x for r in mine if r["controller"] == c
                    for x in [((r.get("metrics") or {}).get("peak_error_near_impacts") or {}).get("velocity")]
                    if x is not None) for c in sweep["controllers"]}
    out["failures"] = fails
    out["rs_mismatch_ms"] = [min(mis), max(mis)] if mis else None
    out["peak_vel_error_median"] = {c: (statistics.median(v) if v else None) for c, v in pv.items()}
    return out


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


def normal_force(d: dict[str, Any]) -> str:
    """RS's smallest lifting normal force after the smooth-step ramp, per scenario, over both seed sweeps."""
    from impact_lfd.params import Params

    a, b = d["seeds_a"], d["seeds_b"]
    bound = Params().controller.lambda_N_min

    def cell(sw, sc):
        mf = sw.get("min_normal_force_after_ramp")
        if mf is None:
            return "not recorded (older sweep)"
        x = mf.get(sc, {}).get("rs")
        return "–" if x is None else f"{x['min_N']:.1f} (seed {x['seed']})"

    alt = d.get("seeds_alt")
    changed = ", ".join(f"{k} = {v}" for k, v in (alt or {}).get("params_changed", {}).items())

    def ok(sw, sc):
        n = sw["table"].get(sc, {}).get("rs")
        return "–" if n is None else f"{n}/{len(sw['seeds'])}"

    rows = [[sc, cell(a, sc), cell(b, sc)] + ([cell(alt, sc), ok(alt, sc)] if alt else []) for sc in a["table"]]

    def below(sweeps):
        out = [f"`{sc}`, seed {x['seed']} ({x['min_N']:.1f} N)" for sw in sweeps
               for sc, e in (sw.get("min_normal_force_after_ramp") or {}).items()
               if (x := e.get("rs")) is not None and x["min_N"] < bound]
        return "; ".join(out) if out else "no run"

    header = ["scenario", f"RS min f_N after the ramp [N], seeds {_seeds(a)}", f"seeds {_seeds(b)}"]
    if alt:
        header += [f"with {changed}, seeds {_seeds(alt)}", "RS success there"]
    text = (_table(header, rows)
            + f"\nThe bound lambda_N^min (ControllerParams.lambda_N_min) is {bound:g} N; at the defaults RS's force "
            f"goes below it in {below((a, b))}.")
    if alt:
        text += f" With {changed}: {below((alt,))}."
    return text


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


def validation_as_written(d: dict[str, Any]) -> str:
    """The same cases with the thesis model as written, and what its closed loop does."""
    v = d["validate_as_written"]
    text = validation({"validate": v})
    task = v.get("task") or {}
    parts = []
    for plant in ("ode", "mujoco"):
        t = task.get(plant) or {}
        ev = t.get("events") or {}
        first = ev.get("first_ee_contact")
        missing = [e for e, x in ev.items() if x is None]
        parts.append(f"{plant.upper() if plant == 'ode' else 'MuJoCo'}: first contact at "
                     f"{_f(first, '.3f')} s, then no {', '.join(missing) or '–'} "
                     f"({(t.get('failure') or 'ok').split(' (t =')[0]})")
    return text + "\nThe closed-loop `task` as written: " + "; ".join(parts) + ".\n"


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


def _grid_rows(a: dict[str, Any], cells: Callable[[dict[str, Any], str], list[str]], rs_fmt: str) -> list[list[str]]:
    """One row per departure and grid value of an ``ablation.json``: the departure [unit], the value (★ the
    default), demonstration and RS success, then ``cells(departure's record, value's key)``."""
    from impact_lfd.ablation import value_label

    rows = []
    for name, e in a["departures"].items():
        unit = f" [{e['unit']}]" if e["unit"] else ""
        for v in e["values"]:
            k = str(v)
            demo, rs = e["demo_success"].get(k), e["rs_success"].get(k)
            rows.append([f"{name}{unit}", f"{value_label(name, v)}{' ★' if v == e['chosen'] else ''}",
                         "–" if demo is None else f"{100 * demo:.0f} %",
                         "–" if rs is None else f"{format(100 * rs, rs_fmt)} %", *cells(e, k)])
    return rows


def _median_max(x, scale: float = 1.0, fmt: str = ".2f") -> str:
    """``[median, max]`` (or ``[median, min]``) as "median [max]"; "–" for none."""
    return "–" if x is None else f"{format(scale * x[0], fmt)} [{format(scale * x[1], fmt)}]"


def ablation(d: dict[str, Any]) -> str:
    """Each departure's grid: success over the seeds, and the cost in first impact phase and peak input."""
    a = d["ablation"]

    def cells(e: dict[str, Any], k: str) -> list[str]:
        fn = e.get("min_normal_force_after_ramp_N")
        return [_median_max(e["first_impact_phase_s"].get(k), 1e3, ".0f"), _median_max(e["peak_input_N"].get(k),
                fmt=".0f"), "not recorded" if fn is None else _median_max(fn.get(k), fmt=".1f")]

    rows = _grid_rows(a, cells, ".1f")
    out = _table(["departure", "value", f"demonstrations ok, seeds {_seeds(a)}", "RS runs ok",
                  "first impact phase, median [max] ms", "peak input, median [max] N",
                  "RS min f_N after the ramp, median [min] N"], rows)
    below = [_below_default(name, e) for name, e in a["departures"].items()]
    below = [b for b in below if b]
    return out + ("\nOne grid step below each default: " + "; ".join(below) + ".\n" if below else "")


def _failure_kind(f: str) -> tuple[str, str]:
    """("seed S scenario: Kind: ..." or "seed S: Kind: ...") -> (scenario or "demonstrations", kind)."""
    head, _, rest = f.partition(": ")
    scen = head.split(" ", 2)[2] if head.count(" ") >= 2 else "demonstrations"
    kind = rest.split(":", 1)[0] if ":" in rest else rest
    if kind.startswith("grasp lost"):
        kind = "grasp lost"
    return scen, kind


def _below_default(name: str, e: dict[str, Any]) -> str:
    """The failures of the grid value just below the default, by kind and scenario."""
    vals = e["values"]
    if e["chosen"] not in vals or vals.index(e["chosen"]) == 0 or not isinstance(e["chosen"], (int, float)):
        return ""
    v = vals[vals.index(e["chosen"]) - 1]
    fails = e["failures"].get(str(v)) or []
    if not fails:
        return f"`{name}` = {v:g}: no failure"
    kinds: dict[str, set[str]] = {}
    for f in fails:
        sc, k = _failure_kind(f)
        kinds.setdefault(k, set()).add(sc)
    what = ", ".join(f"{k} in {', '.join(sorted(scs))}" for k, scs in kinds.items())
    return f"`{name}` = {v:g}: {len(fails)} failure(s), {what}"


#: the project's learning acceptance targets: RMS fit residual of positions [m] and angles [rad], of inputs
#: and forces as a fraction of their range, and the mean's velocity error as a fraction of its range
LEARNING_TARGETS = {"m": 1e-3, "rad": 0.01, "range": 0.02, "velocity": 0.01}


def _learning_ok(sg: dict[str, Any]) -> bool:
    t = LEARNING_TARGETS
    if sg["unit"] in ("m", "rad"):
        fit = sg["rms_residual"] < t[sg["unit"]]
    else:
        fit = bool(sg["range"]) and sg["rms_residual"] / sg["range"] < t["range"]
    v = sg["velocity_error_rel"]
    return fit and (v is None or not math.isfinite(v) or v < t["velocity"])


def learning(d: dict[str, Any]) -> str:
    """Seed 0: each signal's per-demonstration fit residual and the mean's velocity error (chapter 3), each
    against :data:`LEARNING_TARGETS`."""
    L = d["reproduce"]["learning"]
    rows = []
    missed = []
    for mode, m in L["modes"].items():
        for name, sg in m["signals"].items():
            unit = sg["unit"]
            res = sg["rms_residual"]
            shown = (f"{1e3 * res:.3g} mm" if unit == "m" else f"{res:.2g} rad" if unit == "rad"
                     else f"{res:.3g} {unit}")
            ok = _learning_ok(sg)
            if not ok:
                missed.append(f"{name} (mode {mode})")
            rows.append([mode, name, shown, f"{100 * res / sg['range']:.2f} %" if sg["range"] else "–",
                         f"{sg['velocity_error_rel']:.1e}", "yes" if ok else "**no**"])
    t = LEARNING_TARGETS
    return _table(["mode", "signal", "RMS fit residual", "of its range", "mean's velocity error / range",
                   "within target"], rows) \
        + (f"\nTargets: positions < {1e3 * t['m']:g} mm, the angle < {t['rad']:g} rad, inputs and forces "
           f"< {100 * t['range']:g} % of their range, the mean's velocity error < {100 * t['velocity']:g} % of its "
           f"range. {'Missed by: ' + ', '.join(missed) + '.' if missed else 'Every signal meets them.'} "
           f"Without the extra extension the velocity error at the end of mode 0 is "
           f"{L['boundary_issue_ratio']:.0f}x larger (`learning.boundary_issue`).\n")


def lifting_force(d: dict[str, Any]) -> str:
    """One line: RS's smallest normal force while lifting, after the ramp (4-23), over the scenarios."""
    vals = {sc: (runs.get("rs") or {}).get("min_normal_force_N_mode1_after_ramp")
            for sc, runs in d["reproduce"]["executions"].items()}
    vals = {k: v for k, v in vals.items() if v is not None}
    lo = min(vals, key=vals.get)
    from impact_lfd.params import Params

    bound = Params().controller.lambda_N_min          # the run is of the defaults (ControllerParams)
    return (f"RS's smallest normal force while lifting, after the smooth-step ramp, is {vals[lo]:.1f} N "
            f"(`{lo}`; the bound lambda_N^min is {bound:g} N), seed 0.\n")


def demos(d: dict[str, Any]) -> str:
    """One line: how many demonstrations of the two sweeps succeed (MuJoCo)."""
    a, b = d["seeds_a"], d["seeds_b"]
    ok, n = a["demos_success"] + b["demos_success"], a["demos_total"] + b["demos_total"]
    return f"Seeds {a['seeds'][0]}–{b['seeds'][-1]} ({n} demonstrations, MuJoCo): **{ok}/{n} succeed**.\n"


def task(d: dict[str, Any]) -> str:
    """The closed-loop ``task`` case on both plants: events, orders, final pose, lifting force."""
    t = d["validate"]["task"]
    rows = [[e, _f(t["ode"]["events"][e]), _f(t["mujoco"]["events"][e]),
             f"{1e3 * t['agreement']['event_time_difference_s'][e]:.1f}"] for e in EVENTS]
    rows.append(["first end effector / corner", f"{t['ode']['first_ee']} / {t['ode']['first_corner']}",
                 f"{t['mujoco']['first_ee']} / {t['mujoco']['first_corner']}", "–"])
    rows.append(["min. lifting normal force [N]", f"{t['ode']['min_normal_force_N_mode1']:.1f}",
                 f"{t['mujoco']['min_normal_force_N_mode1']:.1f}", "–"])
    a = t["agreement"]
    return _table(["", "ODE [s]", "MuJoCo [s]", "difference [ms]"], rows) + (
        f"\nFinal box pose within {1e3 * a['final_position_difference_m']:.2f} mm and "
        f"{a['final_angle_difference_deg']:.3f}°.\n")


def slim_detect(d: dict[str, Any]) -> dict[str, Any]:
    """detect.json without the online runs' per-event detail (kept: success, failure, errors), and the list of
    events beyond the tolerance for the best detector only (the others keep its length)."""
    out = {k: v for k, v in d.items() if k not in ("online", "detectors")}
    out["detectors"] = {}
    for name, det in d["detectors"].items():
        det = dict(det)
        if name != d.get("best") and "beyond_tolerance" in det:
            det["beyond_tolerance"] = len(det["beyond_tolerance"])
        out["detectors"][name] = det
    o = d.get("online")
    if o:
        out["online"] = {"detector": o["detector"], "seed": o["seed"], "success": o["success"],
                         "runs": {sc: {n: {"success": r[n]["success"], "failure": r[n]["failure"],
                                           "error_s": r[n]["error_s"]} for n in r} for sc, r in o["runs"].items()}}
    return out


def detect(d: dict[str, Any]) -> str:
    """Kinematic detectors against the contact-derived events: per detector, noise and event type."""
    r = d["detect"]

    def ms(x):
        return _f(None if x is None else 1e3 * x, ".1f")

    rows = []
    for name, det in r["detectors"].items():
        for noise, b in (("none", det), ("noisy", det["noisy"])):
            rows.append([f"`{name}`", noise, "all", str(b["events"]), str(b["missed"]), str(b["false"]),
                         ms(b["mean_abs_error_s"]), ms(b["max_abs_error_s"])])
            for e in EVENTS:
                be = b["by_event"][e]
                rows.append(["", "", f"`{e}`", str(be["events"]), str(be["missed"]), str(be["false"]),
                             ms(be["mean_abs_error_s"]), ms(be["max_abs_error_s"])])
    n = r["noise"]
    text = _table(["detector", "noise", "event", "events", "missed", "false", "mean abs error [ms]",
                   "max abs error [ms]"], rows)
    text += (f"\nSeeds {r['seeds'][0]}–{r['seeds'][-1]}: {r['runs']['demos']} demonstrations and {r['runs']['rs']} "
             f"RS runs; noise std {n['pos_std_m'] * 1e3:g} mm on positions, {n['vel_std_mps'] * 1e3:g} mm/s on "
             f"velocities; a detection more than {r['match_window_s'] * 1e3:g} ms off counts as missed and false.\n")
    tol = r.get("tolerance_s")
    sens = r.get("truth_sensitivity")
    if sens:
        n_ev = sum(b["events"] for b in next(iter(r["detectors"].values()))["by_event"].values())
        text += (f"\nThe reference events themselves: of the {n_ev}, "
                 + ", ".join(f"{v} (s = {k.replace('um', ' µm')})" for k, v in sens.items())
                 + f" move by more than {tol * 1e3:g} ms when the contact condition delta > 0 becomes delta > ±s "
                   "(`DetectorParams.truth_shifts`).\n")
    th = r.get("observer_thresholds")
    if th:
        parts = []
        for k in ("clean", "noisy"):
            b = th[k]
            parts.append(f"end effector {b['ee_min']:.3g}–{b['ee_max']:.3g} N, corner {b['corner_min']:.3g}–"
                         f"{b['corner_max']:.3g} N {'without' if k == 'clean' else 'with'} noise")
        text += "\nThe observer's thresholds learned per seed from its demonstrations: " + "; ".join(parts) + ".\n"
    best = r.get("best")
    bt = r["detectors"].get(best, {}).get("beyond_tolerance") if best else None
    if isinstance(bt, list):
        rows = [[str(b["seed"]), f"`{b['run']}`", f"`{b['event']}`",
                 "missed" if b["error_s"] is None else f"{b['error_s'] * 1e3:+.0f}",
                 "–" if b["truth_moves_at_m"] is None else f"±{b['truth_moves_at_m'] * 1e6:g} µm"]
                for b in sorted(bt, key=lambda b: b["seed"])]
        text += (f"\n`{best}` without noise: {len(bt)} events more than {tol * 1e3:g} ms off"
                 + (":\n\n" + _table(["seed", "run", "event", "error [ms]",
                                         f"reference moves > {tol * 1e3:g} ms under"], rows) if bt else ".\n"))
    st = r["detectors"].get(best, {}).get("stable_reference") if best else None
    if st:
        sh = f"±{st['shift_m'] * 1e6:g} µm"
        verb = "has" if st["beyond_tolerance_unstable"] == 1 else "have"
        text += (f"\nOf those {st['beyond_tolerance']}, {st['beyond_tolerance_unstable']} {verb} a reference that "
                 f"itself moves by more than {tol * 1e3:g} ms under {sh}. Over the {st['events']} reference events "
                 f"that do not (an extra figure, not the target, which is the overall max above): `{best}` "
                 f"without noise misses {st['missed']}, mean abs error {ms(st['mean_abs_error_s'])} ms, max "
                 f"{ms(st['max_abs_error_s'])} ms.\n")
    orc = r["detectors"].get("observer", {}).get("threshold_oracle")
    if orc:
        th_ = orc["thresholds"]
        text += (f"\nThe limit of a threshold on the observer's estimates: choosing it per run and per event with "
                 f"the reference known (an oracle over {th_['n']} thresholds, {th_['min_N']:g}–{th_['max_N']:g} N), "
                 f"{orc['beyond_tolerance']} of the {orc['events']} events "
                 f"{'stays' if orc['beyond_tolerance'] == 1 else 'stay'} more than {tol * 1e3:g} ms off "
                 f"(the largest least error {ms(orc['max_least_error_s'])} ms"
                 + (f"; {orc['never']} never detected" if orc["never"] else "") + ").\n")
    old = d.get("detect_samples")
    if old and best in old.get("detectors", {}):
        a, b = r["detectors"][best], old["detectors"][best]

        def nb(x):
            return len(x) if isinstance(x, list) else x

        text += (f"\nThe thresholds by the objective before (`--set detector.observer_learn=samples`, "
                 f"`detect_samples.json`) against now (`{r.get('observer_learn', 'events')}`), `{best}` without "
                 f"noise: missed {b['missed']} → {a['missed']}, false {b['false']} → {a['false']}, mean abs error "
                 f"{ms(b['mean_abs_error_s'])} → {ms(a['mean_abs_error_s'])} ms, max {ms(b['max_abs_error_s'])} → "
                 f"{ms(a['max_abs_error_s'])} ms, events more than {tol * 1e3:g} ms off {nb(b['beyond_tolerance'])} "
                 f"→ {nb(a['beyond_tolerance'])}; with noise: missed {b['noisy']['missed']} → {a['noisy']['missed']}, "
                 f"false {b['noisy']['false']} → {a['noisy']['false']}, mean {ms(b['noisy']['mean_abs_error_s'])} → "
                 f"{ms(a['noisy']['mean_abs_error_s'])} ms, max {ms(b['noisy']['max_abs_error_s'])} → "
                 f"{ms(a['noisy']['max_abs_error_s'])} ms.\n")
    o = r.get("online")
    if o:
        fails = [f"`{sc}` ({v['noisy']['failure']})" for sc, v in o["runs"].items() if not v["noisy"]["success"]]
        text += (f"\nRS driven online by `{o['detector']}` (seed {o['seed']}, every scenario): success "
                 f"{o['success']['clean']:.0%} without noise, {o['success']['noisy']:.0%} with noise"
                 + (f"; failed with noise: {', '.join(fails)}" if fails else "") + ".\n")
    return text
def _ms(x) -> str:
    return "–" if x is None else f"{x:+.1f}"


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _ci(ci) -> str:
    return "–" if ci is None else f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"


def robustness(d: dict[str, Any]) -> str:
    """Per sweep and controller: success with its Wilson interval, the all-success mismatch interval, the
    nearest failures, runs that raised."""
    rows = []
    for key in ("sweep_default", "sweep_timing"):
        sw, an = d[key]["sweep"], d[key]["analysis"]
        for c in [c for c in ORDER if c in sw["controllers"]]:
            s, a = sw["controllers"][c], an["all_success"][c]
            iv = a["interval_ms"]
            rows.append([f"`{sw['space']}`", str(sw["runs"]), f"`{c}`", _pct(s["success_rate"]), _ci(s["ci95"]),
                         "–" if iv is None else f"{iv[0]:+.1f} … {iv[1]:+.1f} ({a['runs_inside']} runs)",
                         f"{_ms(a['nearest_failure_below_ms'])} / {_ms(a['nearest_failure_above_ms'])}",
                         str(an["errors"][c])])
    return _table(["space", "perturbations", "controller", "success", "Wilson 95 %",
                   "all succeed over mismatch [ms]", "nearest failure below / above [ms]", "runs that raised"], rows)


def robustness_timing(d: dict[str, Any]) -> str:
    """The ``timing`` sweep per mismatch bin: success and median peak velocity error near the impacts."""
    sw = d["sweep_timing"]["sweep"]
    b = sw["bins"]
    ctl = [c for c in ORDER if c in b]
    e = b["edges"]
    rows = []
    for i in range(len(e) - 1):
        row = [f"{e[i]:+.0f} … {e[i + 1]:+.0f}"]
        row += [_f(b[c]["success_rate"][i] * 100 if b[c]["success_rate"][i] is not None else None, ".0f")
                for c in ctl]
        row += [_f(b[c]["peak_vel_error_median"][i]) for c in ctl]
        rows.append(row)
    return _table(["mismatch [ms]", *[f"`{c}` success [%]" for c in ctl],
                   *[f"`{c}` median peak vel. error [m/s]" for c in ctl]], rows)


def robustness_summary(d: dict[str, Any]) -> str:
    """The robustness findings in sentences, from the two sweeps."""
    dfl, tim = d["sweep_default"], d["sweep_timing"]
    rs = dfl["sweep"]["controllers"]["rs"]
    base = [c for c in ORDER[1:] if c in dfl["sweep"]["controllers"]]
    lines = [f"- `default`, {dfl['sweep']['runs']} perturbations: RS succeeds in {_pct(rs['success_rate'])} "
             f"(Wilson 95 % {_ci(rs['ci95'])}); " + ", ".join(
                 f"`{c}` {_pct(dfl['sweep']['controllers'][c]['success_rate'])}" for c in base) + "."]
    a = tim["analysis"]
    iv = a["all_success"]["rs"]["interval_ms"]
    lines.append(f"- `timing`, {tim['sweep']['runs']} perturbations: RS succeeds in every run over "
                 + ("no interval" if iv is None else f"{iv[0]:+.1f} … {iv[1]:+.1f} ms") + " of requested mismatch ("
                 f"nearest failures {_ms(a['all_success']['rs']['nearest_failure_below_ms'])} / "
                 f"{_ms(a['all_success']['rs']['nearest_failure_above_ms'])} ms; – is none).")
    for c in [c for c in ORDER[1:] if c in a["all_success"]]:
        x = a["all_success"][c]
        iv = x["interval_ms"]
        lines.append(f"  `{c}`: the failures nearest to zero mismatch are at {_ms(x['nearest_failure_below_ms'])} "
                     f"ms and {_ms(x['nearest_failure_above_ms'])} ms, so all its runs succeed over "
                     + ("no interval around 0" if iv is None else f"{iv[0]:+.1f} … {iv[1]:+.1f} ms") + ".")
    r = a.get("peak_vel_error_ratio", {})
    for c in [c for c in ORDER[1:] if c in r]:
        x = r[c]
        lines.append(f"- Over |mismatch| ≥ {r['min_abs_mismatch_ms']:.0f} ms (`timing`), `{c}`'s median peak "
                     f"velocity error near the impacts is {_f(x['ratio_of_medians'], '.2f')}× RS's "
                     f"({_f(x['baseline_median'])} vs {_f(x['rs_median'])} m/s; median of the per-perturbation "
                     f"ratios {_f(x['median_of_ratios'], '.2f')}, {x['pairs']} pairs; {x['without_impact']} "
                     "perturbations where either run has no impact are left out).")
    cal = a.get("calibration")
    if cal:
        e = cal["error"][cal["controller"]]
        lines.append(f"- Timing calibration (`{cal['controller']}`, measured − requested mismatch over its "
                     f"{e['runs']} runs): median |error| {e['median_abs_ms']:.2f} ms, 95th percentile "
                     f"{e['p95_abs_ms']:.2f} ms, max {e['max_abs_ms']:.2f} ms.")
    return "\n".join(lines) + "\n"


def scaling(d: dict[str, Any]) -> str:
    """Runs/min of the same sweep on 1 and 2 local processes and a 2-worker dask LocalCluster."""
    s = d["sweep_scaling"]
    r = s["runs_per_min"]
    one = r["processes_1"]["median"]
    compute = "dask_localcluster_2_compute" in r
    labels = {"processes_1": ("local processes", 1), "processes_2": ("local processes", 2),
              "dask_localcluster_2": ("dask.distributed LocalCluster" + (", dask's defaults" if compute else ""), 2)}
    if compute:
        labels["dask_localcluster_2_compute"] = ("dask.distributed LocalCluster, `DASK_COMPUTE_CONFIG`", 2)
    rows = [[name, str(w), f"{r[k]['median']:.0f}", ", ".join(f"{x:.0f}" for x in r[k]["all"]),
             f"{r[k]['median'] / one:.2f}×", f"{r[k]['median'] / r['processes_2']['median']:.2f}×"]
            for k, (name, w) in labels.items()]
    dask_txt = f"the LocalCluster {s['dask_over_local_2']:.2f}× 2 local workers"
    if compute:
        dask_txt = (f"a LocalCluster with dask's default worker settings {s['dask_over_local_2']:.2f}× 2 local "
                    f"workers, and with `DASK_COMPUTE_CONFIG` {s['dask_compute_over_local_2']:.2f}×")
    return _table(["executor", "workers", "runs/min (median)", f"each of {s['repeats']} repeats",
                   "vs 1 local worker", "vs 2 local workers"], rows) + (
        f"\n{s['perturbations']} perturbations of `{s['space']}` × {', '.join(s['controllers'])} "
        f"({s['runs_per_sweep']} runs) per sweep, on {s['cores']} cores; 2 local workers give "
        f"{s['speedup_2_over_1']:.2f}× one, {dask_txt}. "
        f"The 1-minute load average during the benchmark was {min(s['load_average_1min']):.1f}–"
        f"{max(s['load_average_1min']):.1f} (the benchmark's own 1 or 2 busy processes count towards it; "
        f"above 2, other work shared the {s['cores']} cores).{_scaling_profile(s)}{_scaling_earlier(s)}\n")


def scaling_headline(s: dict[str, Any], commit: str | None = None) -> dict[str, Any]:
    """The headline numbers of one ``bench_sweep`` record, kept in the next record's ``earlier`` list."""
    r = s["runs_per_min"]
    out = {"commit": commit, "runs_per_min_1": r["processes_1"]["median"], "runs_per_min_2": r["processes_2"]["median"],
           "speedup_2_over_1": s["speedup_2_over_1"], "dask_over_local_2": s.get("dask_over_local_2"),
           "dask_compute_over_local_2": s.get("dask_compute_over_local_2")}
    load = s.get("load_average_1min") or []
    out["load_average_1min"] = [min(load), max(load)] if load else None
    return out


def with_earlier(new: dict[str, Any], old: dict[str, Any] | None, commit: str | None = None,
                 headline=None) -> dict[str, Any]:
    """``new`` with the record it replaces (and that one's earlier records) in ``earlier``, oldest first.

    ``headline(old, commit)`` picks what is kept of the replaced record (default :func:`scaling_headline`).
    """
    out = dict(new)
    if old is not None:
        out["earlier"] = list(old.get("earlier") or []) + [(headline or scaling_headline)(old, commit)]
    return out


def _scaling_earlier(s: dict[str, Any]) -> str:
    """One sentence on the earlier records of the same benchmark (their 2-worker speed-ups), where kept."""
    e = s.get("earlier") or []
    if not e:
        return ""
    sp = [x["speedup_2_over_1"] for x in e]
    med = statistics.median(sp)
    where = "above" if s["speedup_2_over_1"] > med else "at or below"
    return (f" The {len(e)} earlier records of this benchmark, on earlier code and at other loads of the shared "
            f"machine, gave 2 local workers {', '.join(f'{x:.2f}×' for x in sp)} one (oldest first; `earlier` in "
            f"`sweep_scaling.json`): this record is {where} their median, {med:.2f}×.")


def _scaling_profile(s: dict[str, Any]) -> str:
    """How the benchmark ran the LocalCluster, and where the 2-worker speed-up went (newer records only)."""
    if "cluster_beside_local" not in s:
        return (" The LocalCluster was up, idle, beside the local sweeps (records before the benchmark "
                "started it for its own sweeps only).")
    txt = (" The LocalCluster ran only during its own sweeps." if not s["cluster_beside_local"] else "")
    split = s.get("speedup_split") or []
    if split:
        med = {k: statistics.median([x[k] for x in split]) for k in split[0]}
        txt += (f" Per repeat, speed-up = 2 × (one run's mean time on 1 worker / on 2) × (busy share of 2 workers "
                f"/ of 1): medians {med['speedup']:.2f} = 2 × {med['run_time_ratio_1_over_2']:.3f} × "
                f"{med['busy_share_ratio_2_over_1']:.3f} (the busy share is the workers' time in runs; the rest is "
                "start-up, the tail and dispatch).")
    if "idle_cluster_over_local_2" in s:
        txt += (f" With an idle 2-worker LocalCluster beside them, 2 local workers gave "
                f"{s['idle_cluster_over_local_2']:.2f}× their runs/min without it.")
    return txt


def scaling_full(d: dict[str, Any]) -> str:
    """The invocations of the ``default`` sweep: rows, wall time and runs/min of each."""
    inv = d["sweep_default"]["analysis"].get("invocations", [])
    rows = [[", ".join(i["controllers"]), str(i["runs"]), str(i["new_rows"]), f"{i['wall_s']:.0f}",
             f"{i['runs_per_min']:.0f}", f"{i['workers']} ({i['executor']})"] for i in inv]
    return _table(["controllers", "perturbations", "new runs", "wall [s]", "runs/min", "workers"], rows)


def slim_sweep_timed(sweep: dict[str, Any], analysis: dict[str, Any]) -> dict[str, Any]:
    """A fresh sweep's timing record: its one invocation (rows, wall time from the start of the executor to
    the last row, runs/min, workers) and the success rates beside it."""
    inv = analysis.get("invocations") or []
    if len(inv) != 1:
        raise ValueError(f"a timed sweep is one invocation into a fresh directory; this one has {len(inv)}")
    return {"invocation": inv[0], "seed": analysis["seed"], "model_sha256": analysis["model_sha256"],
            "space": sweep["space"],
            "success_rate": {c: v["success_rate"] for c, v in sweep["controllers"].items()}}


def speed_ab(d: dict[str, Any]) -> str:
    """``scripts/bench_ab.py``: the loop of one commit against an earlier one's, taking turns in one run."""
    a = d["bench_ab"]
    rr, sw = a["rollout_rounds"], a.get("sweep_rounds") or []

    def med(rows, side, key):
        return statistics.median(r[side][key] for r in rows)

    head = a["head"] + (" with changes" if a.get("head_dirty") else "")
    out = [f"| measured (medians over the rounds) | {a['base']} (base) | {head} | head / base (median of the "
           "rounds' ratios) |", "| --- | --- | --- | --- |"]
    cold = "cold_rollout_s" in rr[0]["head"]          # records since the cold rows have both
    warm = ", warm" if cold else ""
    rows = (("cold_rollout_s", "RS rollout, nominal, cold (a model's first execution)", 1.0, "s"),
            ("cold_free_motion_us", "free-motion step, cold", 1.0, "µs"),
            ("cold_lifting_us", "lifting step, cold", 1.0, "µs"),
            ("rollout_s", "RS rollout, nominal" + (", warm (run again)" if cold else ""), 1.0, "s"),
            ("free_motion_us", "free-motion step" + warm, 1.0, "µs"),
            ("lifting_us", "lifting step" + warm, 1.0, "µs"))
    for key, label, scale, unit in rows:
        if key not in a["median_ratio"]:
            continue
        fmt = ".3f" if unit == "s" else ".0f"
        out.append(f"| {label} [{unit}] | {format(scale * med(rr, 'base', key), fmt)} | "
                   f"{format(scale * med(rr, 'head', key), fmt)} | {a['median_ratio'][key]:.3f} |")
    if sw:
        out.append(f"| a sweep's runs, summed ({a['sweep_runs']} runs, 1 worker) [s] | "
                   f"{med(sw, 'base', 'run_wall_sum_s'):.1f} | {med(sw, 'head', 'run_wall_sum_s'):.1f} | "
                   f"{a['median_ratio']['sweep_run_wall']:.3f} |")
    pl = a["machine"].get("python_loop_ms") or [None, None]
    out.append("")
    each = ", cold and then warm (the ProMP memo cleared before each cold one)" if cold else ""
    out.append(f"{len(rr)} rollout rounds ({a['repeats']} timed rollouts per process{each}, "
               "the minimum of each) and "
               f"{len(sw)} sweep rounds, base then head in each; {a['machine']['cpu']}, piqp build "
               f"{a['machine'].get('piqp_build')}; the fixed Python loop took {_f(pl[0], '.1f')} ms at the start and "
               f"{_f(pl[-1], '.1f')} ms at the end (`scripts/bench_ab.py`, `bench_ab.json`).")
    return "\n".join(out) + "\n"


def sweep_timed_headline(s: dict[str, Any], commit: str | None = None) -> dict[str, Any]:
    """The headline numbers of one timed-sweep record, kept in the next record's ``earlier`` list."""
    i = s["invocation"]
    out = {"commit": commit, "new_rows": i["new_rows"], "wall_s": i["wall_s"], "runs_per_min": i["runs_per_min"],
           "workers": i["workers"], "executor": i["executor"]}
    for k in ("python_loop_ms", "machine"):
        if i.get(k):
            out[k] = i[k]
    return out


def _bench_loop(d: dict[str, Any]) -> str:
    """The fixed Python loop's time at the start of the committed bench run, for comparison."""
    pl = (d.get("bench") or {}).get("machine", {}).get("python_loop_ms")
    return f"{pl[0]:.1f} ms" if pl else "not measured"


def _loop_phase(x: dict[str, Any]) -> str:
    """``; Python loop A -> B ms`` (and ``; piqp build B``) of a timed record that measured them, else ``""``."""
    ms = x.get("python_loop_ms")
    out = f"; Python loop {ms[0]:.1f} -> {ms[-1]:.1f} ms" if ms else ""
    build = (x.get("machine") or {}).get("piqp_build")
    return out + (f"; piqp build {build}" if build else "")


def sweep_1000(d: dict[str, Any]) -> str:
    """The issue's 1000-run sweep, timed on its own: rows, wall time, runs/min (and the earlier records')."""
    s = d["sweep_1000"]
    i = s["invocation"]
    rates = ", ".join(f"{c} {v:.1%}" for c, v in s["success_rate"].items())
    out = (f"A sweep of {i['new_rows']} runs ({i['runs']} perturbations of `{s['space']}` × "
           f"{', '.join(i['controllers'])}, seed {s['seed']}) into a fresh directory took {i['wall_s'] / 60:.1f} min "
           f"on {i['workers']} workers ({i['executor']}), {i['runs_per_min']:.0f} runs/min; success {rates}.")
    if i.get("python_loop_ms"):
        a, b = i["python_loop_ms"][0], i["python_loop_ms"][-1]
        out += (f" The machine's phase: a fixed pure-Python loop (`bench.python_loop_ms`) took {a:.1f} ms before the "
                f"sweep and {b:.1f} ms after it (the committed bench run: {_bench_loop(d)}).")
    m = i.get("machine") or {}
    if m.get("piqp_build"):
        out += (f" The machine: {m.get('cpu', 'CPU unknown')}, {m.get('cores', '?')} cores, piqp build "
                f"{m['piqp_build']} (the builds for AVX-512 and AVX2 CPUs time apart).")
    e = s.get("earlier") or []
    if e:
        which = "The earlier record" if len(e) == 1 else f"The {len(e)} earlier records"
        out += (f" {which} of the same sweep, on this code or earlier code, at other loads or on other machines of "
                f"this 2-core kind (`earlier` in `sweep_1000.json`, oldest first): "
                + ", ".join(f"{x['wall_s'] / 60:.1f} min ({x['runs_per_min']:.0f} runs/min, "
                            f"{x['commit'] or 'uncommitted'}{_loop_phase(x)})" for x in e) + ".")
    return out + "\n"


def observer_gain(d: dict[str, Any]) -> str:
    """``scripts/observer_gain.py``: the noisy observer's gain, chosen on held-out seeds, scored on both sets."""
    g = d["observer_gain"]
    rows = [_held_eval_row(f"{x:g}" + (" (chosen)" if x == g["chosen"] else ""), g["held_out"]["scores"][f"{x:g}"],
                           g["eval"]["scores"][f"{x:g}"]) for x in g["gains"]]
    ho, ev = g["held_out"]["seeds"], g["eval"]["seeds"]
    n = g["noise"]
    events = g["eval"]["scores"][f"{g['chosen']:g}"]["events"]
    return _table(_held_eval_head("gain K [1/s]", g["held_out"]["scores"]), rows) + (
        f"\nHeld-out seeds {ho[0]}–{ho[-1]}, evaluation seeds {ev[0]}–{ev[-1]} (`detect-eval`'s), "
        f"{events} reference events each; noise std "
        f"{n['pos_std_m'] * 1e3:g} mm on positions, {n['vel_std_mps'] * 1e3:g} mm/s on velocities; chosen "
        f"{g['rule']}: K = {g['chosen']:g} 1/s (`observer_gain_noisy`, the default).{_gain_detail(g)}\n")


def observer_estimator(d: dict[str, Any]) -> str:
    """``scripts/observer_estimator.py``: the observer's estimates and events without noise, one correction
    added per row."""
    e = d["observer_estimator"]
    rows = []
    for name, v in e["variants"].items():
        z = v["zero_force_N"]
        rows.append([f"`{name}`", v["change"], _f(z["ee"]["max"], ".2g"),
                     f"{_f(z['corner']['p99'], '.2g')} / {_f(z['corner']['max'], '.2g')}",
                     _f(z["corner_in_air"]["max"], ".2g"), str(v["beyond_tolerance"]),
                     _f(v["max_abs_error_s"] * 1e3, ".0f"), _f(v["mean_abs_error_s"] * 1e3, ".2f")])
    last = list(e["variants"].values())[-1]
    s = e["seeds"]
    return _table(["formulation", "adds", "end effector at zero force, max [N]", "corner at zero force, p99 / max [N]",
                   "corner, box in the air, max [N]", f"events > {e['tolerance_s'] * 1e3:g} ms off",
                   "max abs error [ms]", "mean abs error [ms]"], rows) + (
        f"\nSeeds {s[0]}–{s[-1]}, {last['events']} reference events, no noise; thresholds learned per seed as "
        f"`detect-eval` learns them. Zero force: {last['zero_force_N']['ee']['samples']} end-effector and "
        f"{last['zero_force_N']['corner']['samples']} corner samples of the impact phases whose period holds no "
        f"contact force, {last['zero_force_N']['corner_in_air']['samples']} corner samples with the box in the air "
        "over the shelf.\n")


def observer_hold(d: dict[str, Any]) -> str:
    """``scripts/observer_gain.py``'s hold study: the fixed thresholds with noise, a contact already on held
    down to the fixed threshold raised by ``hold_sigmas`` standard deviations (``noise_sigmas``: no hold)."""
    g = d["observer_gain"]["hold"]
    rows = [_held_eval_row(f"{x:g}" + (" (chosen)" if x == g["chosen"] else (" (no hold)" if x >= g["noise_sigmas"]
                                                                              else "")),
                           g["held_out"][f"{x:g}"], g["eval"][f"{x:g}"]) for x in g["levels"]]
    return _table(_held_eval_head("hold_sigmas", g["held_out"]), rows) + (
        f"\nThe fixed thresholds at the default gain ({g['gain']:g} 1/s), raised by `noise_sigmas` = "
        f"{g['noise_sigmas']:g} standard deviations to start a contact; the same seeds, noise and rule as the gain: "
        f"`hold_sigmas` = {g['chosen']:g} (the default).\n")


def _gain_detail(g: dict[str, Any]) -> str:
    """How the first and the last gain's detections were off (early, late, never), and RS driven online by the
    noisy observer at the first gain and the chosen one."""
    first, chosen, last = f"{g['gains'][0]:g}", f"{g['chosen']:g}", f"{g['gains'][-1]:g}"
    txt = ""
    w = g["match_window_s"] * 1e3
    for k in dict.fromkeys((first, last)):
        be = g["eval"]["scores"][k]["by_event"]
        if "early_beyond_window" not in be["placed"]:
            continue
        parts = []
        for e in ("grasp_complete", "placed"):
            b = be[e]
            never = b["missed"] - b["early_beyond_window"] - b["late_beyond_window"]
            parts.append(f"`{e}` {b['early_beyond_window']} early, {b['late_beyond_window']} late, {never} never")
        txt += (f" At {k} 1/s on the evaluation seeds, detections more than {w:.0f} ms off or missing, of "
                f"{be['placed']['events']} each: {'; '.join(parts)}.")
    on = g.get("online_noisy") or {}
    for k in dict.fromkeys((first, chosen)):
        if k in on:
            runs = on[k]
            ok = sum(r["success"] for r in runs.values())
            bad = "; ".join(f"`{sc}` ({r['failure']})" for sc, r in runs.items() if not r["success"])
            txt += (f" RS driven online by the noisy observer (seed {g['online_seed']}) at {k} 1/s: "
                    f"{ok} of {len(runs)} scenarios succeed" + (f"; failed: {bad}." if bad else "."))
    return txt


def slim_detector_run(summary: dict[str, Any]) -> dict[str, Any]:
    """A ``reproduce --detector ...`` run: its detector, sensor noise and observer gain, and each execution's
    success, failure and events."""
    dp = summary["params"]["detector"]
    noise = [dp["sensor_noise_pos"], dp["sensor_noise_vel"]]
    ex = {sc: {c: {"success": m.get("success"), "failure": m.get("failure"), "events": m.get("events")}
               for c, m in d.items()} for sc, d in summary["executions"].items()}
    return {"seed": summary["seed"], "detector": summary.get("detector"), "sensor_noise": noise,
            "observer_gain_noisy": dp.get("observer_gain_noisy"), "hold_sigmas": dp.get("hold_sigmas"),
            "complete": summary.get("complete"), "executions": ex}


def detector_pipeline(d: dict[str, Any]) -> str:
    """``reproduce --detector observer`` without and with sensor noise: RS in every scenario (and the earlier
    noisy runs kept beside them, with the settings they ran with)."""
    out = []
    dpl = d["detector_pipeline"]
    runs = [(dpl["clean"], ""), (dpl["noisy"], "")]
    runs += [(r, "earlier: ") for r in dpl.get("earlier", [])]
    for r, tag in runs:
        rs = {sc: v["rs"] for sc, v in r["executions"].items() if "rs" in v}
        ok = sum(bool(m["success"]) for m in rs.values())
        hold = "no hold" if r.get("hold_sigmas") is None else f"`hold_sigmas` {r['hold_sigmas']:g}"
        noise = ("no sensor noise" if not any(r["sensor_noise"]) else
                 f"sensor noise {r['sensor_noise'][0] * 1e3:g} mm, {r['sensor_noise'][1] * 1e3:g} mm/s "
                 f"(`--sensor-noise {r['sensor_noise'][0]:g},{r['sensor_noise'][1]:g}`, gain "
                 f"{r['observer_gain_noisy']:g} 1/s, {hold})")
        bad = []
        for sc, m in rs.items():
            if m["success"]:
                continue
            missing = [e for e, t in (m.get("events") or {}).items() if t is None]
            why = re.sub(r"(\d+\.\d{3})\d+", r"\1", (m["failure"] or "").split(" (")[0])
            bad.append(f"`{sc}` ({why}" + (f"; never detected: {', '.join(f'`{e}`' for e in missing)})" if missing
                                          else ")"))
        out.append(f"{tag}`reproduce --detector {r['detector']}`, seed {r['seed']}, {noise}: RS succeeds in {ok} of "
                   f"{len(rs)} scenarios" + (f"; failed: {'; '.join(bad)}." if bad else "."))
    return "\n\n".join(out) + "\n"


def _held_eval_row(label: str, h: dict[str, Any], e: dict[str, Any]) -> list[str]:
    """One row of a held-out / evaluation table: (on the held-out seeds, the demonstrations lost in the closed
    loop, where measured) missed, false, mean and max [ms] on each seed set."""
    def cells(s, top=True):
        return [str(s["missed"]), str(s["false"]), _f(_s_to_ms(s["mean_abs_error_s"]), ".2f")] + \
            ([_f(_s_to_ms(s["max_abs_error_s"]), ".0f")] if top else [])

    if "demos_failed" in h:       # nine columns at most: the held-out max makes room (it stays in the JSON)
        return [label, f"{h['demos_failed']} of {h['demos']}"] + cells(h, False) + cells(e)
    return [label] + cells(h) + cells(e)


def _held_eval_head(first: str, scores: dict[str, Any]) -> list[str]:
    if all("demos_failed" in s for s in scores.values()):
        return [first, "held out: demos lost", "missed", "false", "mean [ms]", "evaluation: missed", "false",
                "mean [ms]", "max [ms]"]
    return [first, "held out: missed", "false", "mean [ms]", "max [ms]", "evaluation: missed", "false",
            "mean [ms]", "max [ms]"]


def _s_to_ms(x):
    return None if x is None else 1e3 * x


def floor_realtime_factor(b: dict[str, Any]) -> float | None:
    """The real-time factor of ``bench``'s RS run if each of its steps cost its floor: the lifting and
    free-motion steps their ``floor_us``, the impact-phase steps (feedforward, no QP) the bare physics."""
    from impact_lfd.params import Params

    try:
        st, fl, phys = b["step_us"], b["floor_us"], b["floor_parts_us"]["lifting"]["physics"]
        n_free, n_lift = st["free_motion"]["steps"], st["lifting"]["steps"]
    except (KeyError, TypeError):
        return None
    n_all = round(b["simulated_s"] / Params().sim.dt)
    n_ff = max(n_all - n_free - n_lift, 0)
    cost_s = 1e-6 * (n_free * fl["free_motion"] + n_lift * fl["lifting"] + n_ff * phys)
    return b["simulated_s"] / cost_s


def bench_headline(b: dict[str, Any], commit: str | None = None) -> dict[str, Any]:
    """The headline numbers of one ``bench.json`` record, kept in the next record's ``earlier`` list."""
    m = b.get("machine") or {}
    out = {"commit": commit, "step_over_floor": b.get("step_over_floor"),
           "realtime_factor_mujoco": b.get("realtime_factor_mujoco"),
           "realtime_factor_mujoco_warm": b.get("realtime_factor_mujoco_warm"),
           "reproduce_no_video_s": b.get("reproduce_no_video_s"),
           "reproduce_no_video_cpu_s": (statistics.median(b["reproduce_no_video_cpu_s"])
                                        if b.get("reproduce_no_video_cpu_s") else None),
           "cores": m.get("cores"), "python_loop_ms": m.get("python_loop_ms"), "piqp_build": m.get("piqp_build")}
    return {k: v for k, v in out.items() if v is not None}


def _bench_earlier(b: dict[str, Any]) -> str:
    """One sentence on the earlier ``bench.json`` records (their headline numbers), where kept."""
    e = b.get("earlier") or []
    if not e:
        return ""

    def one(x):
        r = x.get("step_over_floor") or {}
        bits = [f"lifting {r['lifting']:.2f}× its floor" if "lifting" in r else None,
                f"RS {x['realtime_factor_mujoco']:.1f}× real time" if "realtime_factor_mujoco" in x else None,
                f"{x['realtime_factor_mujoco_warm']:.1f}× warm" if "realtime_factor_mujoco_warm" in x else None,
                f"`reproduce --no-video` {x['reproduce_no_video_s']:.1f} s" if "reproduce_no_video_s" in x else None,
                (f"{x['reproduce_no_video_cpu_s']:.1f} s of CPU" if "reproduce_no_video_cpu_s" in x else None)]
        where = [x.get("commit") or "uncommitted"]
        if x.get("python_loop_ms"):
            where.append(f"Python loop {x['python_loop_ms'][0]:.1f} ms")
        if x.get("piqp_build"):
            where.append(f"piqp build {x['piqp_build']}")
        return ", ".join(x for x in bits if x) + f" ({'; '.join(where)})"

    which = "The record it replaced" if len(e) == 1 else f"The {len(e)} records it replaced, oldest first"
    return f" {which} (`earlier` in `bench.json`): " + "; ".join(one(x) for x in e) + "."


def speed(d: dict[str, Any]) -> str:
    """``impact-lfd bench``: a control step against its floor measured in the same run, and whole runs."""
    b = d["bench"]
    rows = []
    for mode in ("free_motion", "lifting"):
        st, fl = b["step_us"][mode], b["floor_us"][mode]
        parts = ", ".join(f"{k} {_f(st.get(k), '.0f')}" for k in ("physics", "readout", "reference", "qp_build",
                                                                  "qp_solve", "other"))
        if "median_parts_timed" in st:          # newer records: the parts come from a run that times them
            parts = f"{parts} (that run's step {_f(st['median_parts_timed'], '.0f')})"
        ratio = (b.get("step_over_floor") or {}).get(mode, st["median"] / fl)
        rows.append([mode.replace("_", " "), _f(st["median"], ".0f"), _f(fl, ".0f"), _f(ratio, ".2f") + "×", parts])
    out = _table(["control step", "median [µs]", "floor [µs]", "step / floor", "parts [µs]"], rows)
    r, w = b["rollout_s"], b["workers"]
    rep = b.get("reproduce_no_video_s")
    n_rep = len(b.get("reproduce_no_video_runs_s") or [])
    rep_s = "not timed" if not rep else f"{_f(rep, '.1f')} s (median of {n_rep})"
    cpu = b.get("reproduce_no_video_cpu_s")
    if rep and cpu:
        c = statistics.median(cpu)
        rep_s += (f", each run {c:.1f} s of CPU time (median; user + system, its worker processes included), "
                  f"so at least {c / b['machine']['cores']:.1f} s on {b['machine']['cores']} cores")
    out += (f"\nOne RS execution (nominal, {_f(b['simulated_s'], '.2f')} s simulated): "
            f"{_f(r['mujoco'], '.3f')} s on MuJoCo ({_f(b['realtime_factor_mujoco'], '.1f')}× real time)"
            + ("" if "rollout_warm_s" not in b else
               f", {_f(b['rollout_warm_s'], '.3f')} s ({_f(b['realtime_factor_mujoco_warm'], '.1f')}×) run again "
               "with the ProMP memo warm")
            + f", {_f(r['ode'], '.2f')} s on the ODE plant; `learn` {_f(b['learn_s'], '.2f')} s; 2 worker "
            f"processes {_f(w['speedup_2_over_1'], '.2f')}× the executions per second of one"
            + ("" if not w.get("speedup_repeats") else
               f" (median of {len(w['speedup_repeats'])} alternating repeats: "
               + ", ".join(f"{x:.2f}" for x in w["speedup_repeats"]) + ")")
            + "; "
            f"`reproduce --no-video` {rep_s}. Solver {b['solver']}; {b['machine']['cpu']}, "
            f"{b['machine']['cores']} cores, BLAS threads {b['machine']['threads']}"
            + (f", piqp build {b['machine']['piqp_build']}" if b["machine"].get("piqp_build") else ""))
    la = b["machine"].get("loadavg_1min")
    if la and None not in la:
        out += f"; 1-minute load average {la[0]:.1f} at the start, {la[1]:.1f} after the step timing"
    pl = b["machine"].get("python_loop_ms")
    if pl:
        out += (f"; a fixed pure-Python loop (`bench.python_loop_ms`) took {pl[0]:.1f} ms at the start and "
                f"{pl[1]:.1f} ms after the step timing")
    fl_rt = floor_realtime_factor(b)
    if fl_rt is not None:
        out += (f". With every step at its floor (the lifting and free-motion floors above, the bare physics "
                f"{_f(b['floor_parts_us']['lifting']['physics'], '.0f')} µs for the steps of the impact phases, "
                f"which apply the feedforward), the same run would be {_f(fl_rt, '.1f')}× real time: 10× real "
                f"time needs the whole run within {_f(fl_rt / 10, '.2f')}× its floor")
    return out + "." + _bench_earlier(b) + "\n"


def scenarios(d: dict[str, Any]) -> str:
    """Seed 0: each scenario as the run describes it, and when RS's end effectors touch against nominal."""
    ex = d["reproduce"]["executions"]
    nom = (ex.get("nominal", {}).get("rs") or {}).get("ee_contact_times")

    def shift(sc: str) -> str:
        t = (ex[sc].get("rs") or {}).get("ee_contact_times")
        if not t or not nom or None in t or None in nom:
            return "–"
        return ", ".join(f"{1e3 * (a - b):+.0f}" for a, b in zip(t, nom, strict=True))

    rows = [[f"`{sc}`", (v.get("rs") or {}).get("description") or "–", shift(sc)] for sc, v in ex.items()]
    return _table(["scenario", "what it does (as the run records it)",
                   "RS's first contacts of EE 1, EE 2 vs nominal [ms]"], rows)


def _earlier_reproduce(b: dict[str, Any]) -> str:
    """``; N s, M s in the earlier records`` of ``bench.json`` (this shared machine's speed moves), or ``""``."""
    xs = [x["reproduce_no_video_s"] for x in b.get("earlier") or [] if x.get("reproduce_no_video_s")]
    return "; " + ", ".join(f"{x:.0f} s" for x in xs) + " in the earlier records, oldest first" if xs else ""


def what_you_get(d: dict[str, Any]) -> str:
    """The README's opening list: what the main job writes, and how long it takes (``bench.json``)."""
    b, job = d["bench"], d["main_job"]
    rep = b.get("reproduce_no_video_s")
    took = (f"\n\nThe main job took {job['total_s']:.0f} s in a fresh clone and virtual environment "
            f"({job['videos']} videos, {job['cores']} cores, software OpenGL; the videos "
            f"{job['videos_s']:.0f} s of it)" + ("" if not rep else
            f"; without the videos, `reproduce --no-video` takes {rep:.0f} s (the median of "
            f"{len(b.get('reproduce_no_video_runs_s') or [])} runs of `impact-lfd bench`"
            + _earlier_reproduce(b) + ")") + ".")
    return ("- `summary.json`, `report.md` and a self-contained `report.html`: RS against both baselines in "
            "six scenarios, the departures from the thesis, every figure of chapters 3, 4 and Appendix C "
            "with its caption\n"
            "- `demos.npz`, `model.npz`, every run's log (`runs/`), the cross-validation against the ODE "
            "model (`validation/`)\n"
            "- MP4 videos at 1280×720 with a strip chart of the tracking error and the input" + took + "\n")


def departure_agreement(d: dict[str, Any]) -> str:
    """Each departure value: the closed-loop ``task`` case on the ODE model and on MuJoCo, and how they agree."""
    rows = []
    for r in d["departure_agreement"]["rows"]:
        unit = f" [{r['unit']}]" if r["unit"] else ""
        ok = " / ".join("ok" if r["success"][pl] else "FAIL" for pl in ("ode", "mujoco"))
        ev = r["max_event_time_difference_s"]
        rows.append([f"{r['departure']}{unit}", f"{r['value']}" + (" ★" if r["chosen"] else ""), ok,
                     _f(None if ev is None else 1e3 * ev, ".0f"),
                     _f(1e3 * r["final_position_difference_m"], ".2f"), _f(r["final_angle_difference_deg"], ".3f"),
                     "yes" if r["same_orders"] else "no"])
    return _table(["departure", "value", "ODE / MuJoCo", "largest event-time difference [ms]",
                   "final box position difference [mm]", "final angle difference [°]", "same contact orders"],
                  rows)


def ref_acceleration(d: dict[str, Any]) -> str:
    """Seed 0: RS's peak velocity error near the impacts and its ratio to each baseline, zero vs ProMP
    reference acceleration (``--ref-acceleration``)."""
    runs = {"zero": d["reproduce"]["executions"], "promp": d["promp_acceleration"]["executions"]}

    def peak(m):
        return ((m or {}).get("peak_error_near_impacts") or {}).get("velocity")

    def cell(ex, sc):
        rs = ex[sc].get("rs") or {}
        out = [("ok" if rs.get("success") else "FAIL") + f", {_f(peak(rs), '.3f')}"]
        for b in ("classical", "classical_interim"):
            m = ex[sc].get(b) or {}
            r = None if peak(rs) is None or not peak(m) else peak(rs) / peak(m)
            out.append(f"{_f(r, '.3f')}{'' if m.get('success') else ' (failed)'}")
        return out

    rows = []
    lower, higher = [], []
    for sc in runs["zero"]:
        if sc in runs["promp"]:
            rows.append([f"`{sc}`", *cell(runs["zero"], sc), *cell(runs["promp"], sc)])
            z, p = peak(runs["zero"][sc].get("rs")), peak(runs["promp"][sc].get("rs"))
            if z is not None and p is not None:
                (lower if p < z else higher).append(f"`{sc}`")
    failed = [f"`{sc}`" for sc in runs["promp"] if not (runs["promp"][sc].get("classical") or {}).get("success")]
    return (_table(["scenario", "zero: RS, peak [m/s]", "zero: RS / classical", "zero: RS / interim",
                    "promp: RS, peak [m/s]", "promp: RS / classical", "promp: RS / interim"], rows)
            + f"\nWith the ProMP's acceleration RS's own peak is lower in {', '.join(lower) or 'no scenario'}"
            + (f" and not lower in {', '.join(higher)}" if higher else "")
            + f"; the textbook `classical` fails in {len(failed)} of {len(runs['promp'])} scenarios.\n")


def ripple(d: dict[str, Any]) -> str:
    """Seed 0: the ripple of each mode's mean velocity at the RBF spacing (``MODEL.json``'s ``ripple``)."""
    r = (d["reproduce"].get("learning") or {}).get("ripple") or {}
    rows = []
    for i, m in r.items():
        for name, v in m["signals"].items():
            scale, unit = (1e3, "mm/s") if v["unit"] == "m/s" else (1e3, "mrad/s")
            rows.append([i, _f(m["spacing_ms"], ".1f"), name, f"{_f(v['max_abs'] * scale, '.2f')} {unit}",
                         _f(v["percent_of_range"], ".2f") + " %"])
    return _table(["mode", "RBF spacing [ms]", "signal", "ripple, max", "of the velocity's range"], rows)


def loop_point(d: dict[str, Any]) -> str:
    """RS's second impact phase with each loop point of (4-19), over seeds and scenarios."""
    r = d["loop_point"]
    rows = []
    for lp, v in r["summary"].items():
        rows.append([f"`{lp}`" + (" ★" if lp == "grasp" else ""), str(v["runs"]), f"{100 * v['success']:.0f} %",
                     f"{v['separations_median']:g} [{v['separations_max']}]",
                     f"{100 * v['contact_fraction_median']:.0f} %", _f(v["duration_ms_median"], ".1f"),
                     _f(v["longest_gap_ms_max"], ".0f"), _f(v["largest_separation_mm_max"], ".2f")])
    head = ["loop point", "RS runs", "success", "separations, median [max]", "in contact, median",
            "phase duration, median [ms]", "longest gap, max [ms]", "largest separation, max [mm]"]
    return _table(head, rows) + (f"\nSeeds {r['seeds'][0]}–{r['seeds'][-1]}, scenarios "
                                 f"{', '.join(r['scenarios'])}; the first corner through the second impact "
                                 "phase (`scripts/loop_point_contact.py`).\n")


def baumgarte(d: dict[str, Any]) -> str:
    """What the Baumgarte term of the loops (4-19) changes in the demonstrations: the normal-force fit residual
    and the end effectors' slip along the box side while lifting (``scripts/baumgarte_residual.py``)."""
    b = d["baumgarte"]
    rows = []
    for v in b["values"]:
        e = b["summary"][str(v)]
        rows.append([f"{v:g}" + (" ★" if v == b["chosen"] else ""), f"{100 * e['demo_success']:.0f} %",
                     f"{e['force_fit_residual_pct_median']:.2f} [{e['force_fit_residual_pct_max']:.2f}] %",
                     f"{e['seeds_over_target']} of {e['seeds']}",
                     f"{e['grip_drift_mm_median']:.2f} [{e['grip_drift_mm_max']:.2f}]"])
    return _table(["Baumgarte kd [1/s]", "demonstrations ok", "normal-force fit residual / range, median [max]",
                   f"seeds over {b['target_pct']:g} %", "slip along the box side while lifting, median [max] mm"],
                  rows) + (
        f"\nSeeds {_seeds(b)}, 5 demonstrations each, the other settings at their defaults; the residual is the "
        "larger of lambda_N1's and lambda_N2's in mode 1, the slip the largest over a seed's demonstrations "
        "(`scripts/baumgarte_residual.py`).\n")


def bad_inputs(d: dict[str, Any]) -> str:
    """Every bad input tried (``scripts/bad_inputs.py``): the command, and the one line it answers (exit code 2)."""
    rows = []
    for c in d["bad_inputs"]["cases"]:
        cmd = " ".join(["impact-lfd", *c["argv"]]).replace("|", "\\|")
        msg = c["message"].removeprefix("impact-lfd: error: ").replace("|", "\\|")
        rows.append([c["what"], f"`{cmd}`", f"{c['exit_code']}", msg])
    return _table(["bad input", "command", "exit", "message"], rows)


def _reason(f: str | None) -> str:
    """A failure reason in a few words: the error's type, or the success check that failed."""
    if not f:
        return ""
    head = f.split(":", 1)[0]
    if head.endswith("Error") or head.endswith("Diverged"):
        return head
    return f.split(" at ", 1)[0].split(" (", 1)[0]


def generalization(d: dict[str, Any]) -> str:
    """RS success per shelf-height offset over the box offsets (``scripts/generalization_map.py``),
    conditioned references against the unconditioned mean."""
    g = d["generalization"]
    dxs = g["box_x_offsets"]
    rows = []
    for k, dh in enumerate(g["shelf_height_offsets"]):
        c, u = g["conditioned"]["success"][k], g["unconditioned"]["success"][k]
        why = sorted({_reason(f) for f, ok in zip(g["unconditioned"]["failure"][k], u, strict=True) if not ok})
        whyc = sorted({_reason(f) for f, ok in zip(g["conditioned"]["failure"][k], c, strict=True) if not ok})
        rows.append([f"{dh * 100:+.0f}", f"{sum(c)}/{len(c)}", ", ".join(whyc) or "–", f"{sum(u)}/{len(u)}",
                     ", ".join(why) or "–"])
    s = g["summary"]
    r = g["supported_range"]
    out = _table(["shelf offset [cm]", "conditioned: success", "conditioned: failures",
                  "unconditioned mean: success", "unconditioned: failures"], rows)
    return out + (f"\nBox x offsets {dxs[0] * 100:+.0f} … {dxs[-1] * 100:+.0f} cm in {len(dxs)} steps per row; "
                  f"{s['cells']} task instances. Conditioned {s['conditioned_success']}/{s['cells']}, "
                  f"unconditioned {s['unconditioned_success']}/{s['cells']}; within ±5 cm of both: conditioned "
                  f"{s['conditioned_success_within_5cm']}, unconditioned {s['unconditioned_success_within_5cm']}; "
                  f"{len(s['conditioned_only'])} instances succeed conditioned only, "
                  f"{len(s['unconditioned_only'])} unconditioned only. Supported range: box "
                  f"{r['box_x_offset'][0] * 100:+.1f} … {r['box_x_offset'][1] * 100:+.1f} cm, shelf "
                  f"{r['shelf_height_offset'][0] * 100:+.1f} … {r['shelf_height_offset'][1] * 100:+.1f} cm.\n")


def _fv(v, fmt: str, none: str = "–") -> str:
    return none if v is None else format(v, fmt)


def dual_panda(d: dict[str, Any]) -> str:
    """The dual-Panda task: scripted runs (limit on and off, lift only), RS of seed 0, seeds, the bench."""
    g = d["dual_panda"]
    rows = []
    for name, r in g["runs"].items():
        placed = {True: "yes", False: "no", None: "–"}[r.get("success")]
        rows.append([name, placed, f"{r['lift_mm']:.1f}", f"{r['impact_peak_normal_force_N']:.0f}",
                     _fv(r.get("shelf_peak_force_N"), ".0f"), f"{r['min_normal_force_after_ramp_N']:.1f}",
                     f"{r['slip_mm']:.2f}", f"{r['peak_torque_rate_Nm_per_ms']:.2f}",
                     f"{r['lift_step_ms_median']:.3f}"])
    out = _table(["run", "placed", "lift [mm]", "impact peak f_N [N]", "shelf peak force [N]",
                  "min f_N after ramp [N]", "slip while held [mm]", "peak torque rate [N m/ms]",
                  "lifting step [ms]"], rows)
    b = g["bench"]
    parts = ", ".join(f"{k} {v:.0f}" for k, v in b["parts_us_median"].items())
    solves = ", ".join(f"{k} {v:.0f}" for k, v in b["lift_solve_us_median"].items())
    sd = g["seeds"]
    seeds = f"{sd['seeds'][0]}–{sd['seeds'][-1]}" if len(sd["seeds"]) > 1 else str(sd["seeds"][0])
    n = len(sd["seeds"])
    rs_all = sum(sd["rs_success"].values())
    return out + (f"\nSeeds {seeds}: {sd['demos_succeeded']}/{sd['demos']} demonstrations succeeded (grasp, lift, "
                  f"place); RS succeeded in {rs_all}/{n * len(sd['rs_success'])} runs ({len(sd['rs_success'])} "
                  f"scenarios x {n} seeds), peak torque rate at most "
                  f"{sd['rs_peak_torque_rate_max_Nm_per_ms']:.3f} N m/ms. "
                  f"`bench --task dual_panda`: lifting control step {b['lift_step_ms_median']:.3f} ms median "
                  f"({b['solver']}); replayed lifting states, medians [µs]: {parts}; lifting QP solve [µs]: "
                  f"{solves} (MuJoCo {g['mujoco']})"
                  + (f", at a load average of {b['load_average_1min'][0]:.1f}–{b['load_average_1min'][1]:.1f} "
                     "(re-measured on its own: `scripts/dual_panda_results.py --bench-only`)"
                     if b.get("load_average_1min") else "")
                  + f".{_dual_panda_notes(g)}\n")


def _dual_panda_notes(g: dict[str, Any]) -> str:
    out = ""
    dep = g.get("departures", {}).get("grasp_settle")
    if dep:
        n = len(g["seeds"]["seeds"]) * len(dep["rs_success_default"])
        fails = "; ".join(f"seed {s} {sc}: {why}" for s, sc, why in dep["rs_failures_as_written"]) or "none"
        out += (f" Grasp settle (both plates at f_N >= lambda_min for this long): "
                f"{dep['default_s'] * 1e3:.0f} ms, RS {sum(dep['rs_success_default'].values())}/{n}; the "
                f"prototype's {dep['as_written_s'] * 1e3:.0f} ms, RS {sum(dep['rs_success_as_written'].values())}/{n} "
                f"(failures: {fails}).")
    la = g.get("load_average")
    if la:
        out += (f" The runs' own timings (the table's lifting step) are on {la['cores']} shared cores under load "
                f"(load average {la['start'][0]:.1f} at the start, {la['end'][0]:.1f} at the end).")
    return out


def dual_panda_baselines(d: dict[str, Any]) -> str:
    """RS against classical_interim and the textbook classical on the nominal dual-Panda task, limit on / off."""
    g = d["dual_panda"]
    rows = []
    for c, lims in g["baselines"].items():
        for lim, r in lims.items():
            rows.append([f"`{c}`", lim, f"{r['success']}/{r['runs']}",
                         _fv(r["peak_torque_rate_Nm_per_ms_median"], ".2f"),
                         _fv(r["peak_torque_at_switches_Nm_median"], ".1f"),
                         _fv(r["peak_velocity_error_near_impacts_mps_median"], ".3f"),
                         _fv(r["min_normal_force_after_ramp_N_median"], ".1f"),
                         _fv(r["placement_error_mm_median"], ".1f"),
                         "; ".join(r["failures"]) or "–"])
    return _table(["controller", "torque-rate limit", "success", "peak torque rate [N m/ms]",
                   "peak torque at the switches [N m]", "peak velocity error near events [m/s]",
                   "min f_N after ramp [N]", "placement error [mm]", "failures"], rows)


def dual_panda_scenarios(d: dict[str, Any]) -> str:
    """RS over the seeds and the three controllers of seed 0 in every dual-Panda scenario."""
    g = d["dual_panda"]
    sd, sc0 = g["seeds"], g["scenarios_seed0"]
    n = len(sd["seeds"])
    rows = []

    def order(r, key, times, names):
        if r.get(key) is None or r.get(times) is None or None in r[times]:
            return "–"
        a, b = r[times]
        return f"{r[key]} ({abs(b - a) * 1e3:.0f} ms)"

    def ok(r):
        return "yes" if r["success"] else "no: " + str(r["reason"]).split(" (")[0].split(" at t =")[0]

    for name, row in sc0.items():
        rs = row["rs"]
        rows.append([name, f"{sd['rs_success'][name]}/{n}", ok(rs),
                     order(rs, "first_plate", "plate_contact_times", ("l", "r")),
                     order(rs, "first_edge", "edge_contact_times", ("near", "far")),
                     _fv(rs["peak_velocity_error_near_impacts_mps"], ".3f"),
                     ok(row["classical_interim"]), ok(row["classical"])])
    desc = "; ".join(f"**{k}**: {v['description']}" for k, v in sc0.items())
    return _table(["scenario", "RS success (seeds)", "RS seed 0", "first plate (gap)", "first bottom half (gap)",
                   "RS peak velocity error near events [m/s]", "`classical_interim` seed 0", "`classical` seed 0"],
                  rows) + f"\n{desc}.\n"


def dual_panda_robustness(d: dict[str, Any]) -> str:
    """The dual-Panda sweep per controller: success with its Wilson interval, the failures by kind, the median
    peak velocity error near the events; then what was run."""
    g = d["dual_panda_sweep"]
    sw, an = g["sweep"], g["analysis"]
    rows = []
    for c in [c for c in ORDER if c in sw["controllers"]]:
        s = sw["controllers"][c]
        k = round(s["success_rate"] * s["runs"]) if s["success_rate"] is not None else 0
        fails = "; ".join(f"{kind} ({n})" for kind, n in sorted(g["failures"][c].items(), key=lambda x: -x[1]))
        rows.append([f"`{c}`", f"{k}/{s['runs']}", _pct(s["success_rate"]), _ci(s["ci95"]),
                     _f(g["peak_vel_error_median"][c]), str(an["errors"][c]), fails or "–"])
    out = _table(["controller", "placed", "success", "Wilson 95 %", "median peak velocity error near events [m/s]",
                  "runs that raised", "failures (runs)"], rows)
    inv = an.get("invocations") or []
    wall = sum(i["wall_s"] for i in inv if i.get("wall_s") is not None)
    m = g["rs_mismatch_ms"]
    knobs = ", ".join(f"{k} {lo:+g}…{hi:+g} {an['by_knob'][k]['unit']}" for k, (lo, hi) in
                      an["space"]["variables"].items())
    return out + (f"\n{sw['runs']} perturbations of the space `{sw['space']}` (seed {an['seed']}, all knobs at once: "
                  f"{knobs}), each run with every controller, on the seed-0 model (sha256 "
                  f"`{an['model_sha256'][:12]}`); RS's first plate contact "
                  + ("–" if m is None else f"{m[0]:+.0f} to {m[1]:+.0f} ms")
                  + f" from the demonstrations' mean. {sum(i['new_rows'] for i in inv)} runs in {wall / 60:.1f} "
                  f"min on {sw['workers']} worker(s) ({sw['executor']}; {_f(sw['runs_per_min'], '.1f')} runs/min).\n")


def dual_panda_ablation(d: dict[str, Any]) -> str:
    """Each dual-Panda departure's grid: success over the seeds and the cost in impact phase, torque rate and
    slip while held; the failures by kind."""
    a = d["dual_panda_ablation"]

    def cells(e: dict[str, Any], k: str) -> list[str]:
        kinds: dict[str, int] = {}
        for f in e["failures"].get(k) or []:
            sc, kind = _failure_kind(f)
            kinds[f"{kind} in {sc}"] = kinds.get(f"{kind} in {sc}", 0) + 1
        return [_median_max(e["first_impact_phase_s"].get(k), 1e3, ".0f"),
                _median_max(e["peak_torque_rate_Nm_per_ms"].get(k)), _median_max(e["slip_mm"].get(k)),
                "; ".join(f"{kd} ({n})" for kd, n in kinds.items()) or "–"]

    rows = _grid_rows(a, cells, ".0f")
    return _table(["departure", "value", f"demonstrations ok, seeds {_seeds(a)}",
                   f"RS runs ok ({len(a['scenarios'])} scenarios)", "impact phase, median [max] ms",
                   "peak torque rate, median [max] N m/ms", "slip while held, median [max] mm", "failures"], rows)


#: the records of ``scripts/dual_panda_results.py [--set ...]`` that the contact table sets beside the default:
#: the default without the moment cost, the prototype's settings (the previous default) and four changes of it
DUAL_PANDA_CONTACT_VARIANTS = ("dual_panda_no_moment_cost", "dual_panda_previous", "dual_panda_impratio1",
                               "dual_panda_solref5", "dual_panda_solreffriction5", "dual_panda_solreffriction3")
#: the settings the contact table tells its rows apart by
_CONTACT_KEYS = (("contact", "impratio"), ("contact", "solref"), ("contact", "solreffriction"),
                 ("controller", "w_moment"))


def dual_panda_record_settings(rec: dict[str, Any]) -> dict[tuple[str, str], Any]:
    """The settings of :data:`_CONTACT_KEYS` a ``dual_panda_results.py`` record was measured with: its ``params``,
    or for a record made before they were stored, the prototype's settings
    (:data:`impact_lfd.dual_panda.params.PROTOTYPE_SETTINGS`, then the defaults) changed by its ``--set``s."""
    import ast

    from impact_lfd.dual_panda.params import PROTOTYPE_SETTINGS, DualPandaParams

    if "params" in rec:
        return {(g, k): _norm(rec["params"][g][k]) for g, k in _CONTACT_KEYS}
    p = DualPandaParams()
    out = {(g, k): _norm(PROTOTYPE_SETTINGS.get(g, {}).get(k, getattr(getattr(p, g), k))) for g, k in _CONTACT_KEYS}
    for key, v in rec.get("params_changed", {}).items():
        g, k = key.split(".", 1)
        out[(g, k)] = _norm(ast.literal_eval(v))
    return out


def _norm(v):
    return [float(x) for x in v] if isinstance(v, list | tuple) else float(v)


def _fmt_setting(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, list) else f"{v:g}"


def _settings_label(st: dict[tuple[str, str], Any], ref: dict[tuple[str, str], Any]) -> str:
    """The settings of ``st`` that differ from ``ref``, as ``name value, ...`` ('' when none do)."""
    return ", ".join(f"{k} {_fmt_setting(v)}" for (g, k), v in st.items() if v != ref[(g, k)])


def dual_panda_impratio(d: dict[str, Any]) -> str:
    """The dual-Panda record at the default contact settings beside those made with changed parameters
    (``scripts/dual_panda_results.py --set ...``): success, slip while held and what it costs."""
    from impact_lfd.dual_panda.params import DualPandaParams

    rows = []
    p = DualPandaParams()
    ref = {(g, k): _norm(getattr(getattr(p, g), k)) for g, k in _CONTACT_KEYS}
    default = "default (" + ", ".join(f"{k} {_fmt_setting(v)}" for (_, k), v in ref.items()) + ")"
    for key in ("dual_panda", *DUAL_PANDA_CONTACT_VARIANTS):
        g = d[key]
        label = _settings_label(dual_panda_record_settings(g), ref) or default
        if key == "dual_panda_previous":
            label += " (the prototype's, the previous default)"
        sd = g["seeds"]
        rs = [r["rs"][sc] for r in g["per_seed"] for sc in r["rs"]]
        slip = [x["slip_mm"] for x in rs if x.get("slip_mm") is not None]
        pv = [x["peak_velocity_error_near_impacts_mps"] for x in rs
              if x.get("peak_velocity_error_near_impacts_mps") is not None]
        fn = [x["min_normal_force_after_ramp_N"] for x in rs if x.get("min_normal_force_after_ramp_N") is not None]
        n = len(sd["seeds"]) * len(sd["rs_success"])
        sc = g["runs"]["scripted"]
        rows.append([label, f"{sd['demos_succeeded']}/{sd['demos']}", f"{sum(sd['rs_success'].values())}/{n}",
                     f"{statistics.median(slip):.2f} [{max(slip):.2f}]", str(sum(x > 1.0 for x in slip)),
                     f"{_f(sc['slip_mm'], '.2f')} / {_f(g['runs']['scripted lift only']['slip_mm'], '.2f')}",
                     f"{_f(sc.get('impact_phase_ms'), '.0f')}, {_f(sc.get('impact_peak_normal_force_N'), '.0f')}; "
                     f"{_f(sc.get('shelf_peak_force_N'), '.0f')}", f"{statistics.median(pv):.3f}", f"{min(fn):.1f}"])
    sd = d["dual_panda"]["seeds"]["seeds"]
    return _table(["contact and moment cost", f"demonstrations, seeds {sd[0]}–{sd[-1]}", "RS runs ok",
                   "RS slip while held, median [max] mm", "RS runs over 1 mm",
                   "scripted slip: task / lift only [mm]",
                   "scripted grasp impact phase [ms], its peak f_N [N]; shelf peak force [N]",
                   "RS peak velocity error near events, median [m/s]", "RS min f_N after ramp [N]"], rows)


def _friction_use(fr: dict[str, Any]) -> str:
    """Per plate, max f_t / min f_N of the held samples, or the smallest f_N where it nearly let go (< 0.5 N)."""
    return " / ".join(f"{r:.2f}" if fn >= 0.5 else f"f_N down to {fn:.2f} N"
                      for r, fn in zip(fr["ft_over_fN_max"], fr["fN_min_N"], strict=True))


def dual_panda_slip(d: dict[str, Any]) -> str:
    """The dual-Panda slip while held, split by phase and direction, and against the transport duration and
    the contacts' time constant (``scripts/dual_panda_slip.py``)."""
    g = d["dual_panda_slip"]

    def pair(v, fmt=".2f"):
        return " / ".join(format(x, fmt) for x in v)

    rows = []
    named = [("default", g["default"]), ("0.7 s transport", g["transport_0.7s"])]
    if "previous_default" in g:
        named.append(("previous default", g["previous_default"]))
    for name, r in named:
        ph = r["phases"]
        rows.append([name, f"{r['slip_mm']:.2f}"]
                    + [f"{pair(ph[k]['drift_x_mm'])}; {pair(ph[k]['drift_y_mm'])}"
                       for k in ("lift", "transport", "lowering")]
                    + [pair(ph["transport"]["turn_about_normal_deg"]), _friction_use(r["friction"]),
                       pair(r["friction"]["transport_fN_second_difference_std_N"], ".3f")])
    out = _table(["scripted run", "slip [mm]", "lift drift x; y [mm] (l / r)", "transport drift x; y [mm]",
                  "lowering drift x; y [mm]", "transport: turn about the normal [deg]",
                  f"max f_t / min f_N (mu {g['default']['friction']['mu']:g})",
                  "transport: f_N second-difference std [N]"], rows)
    tr = ", ".join(f"{r['t_transport_s']:g} s {r['slip_mm']:.2f}" for r in g["transport"])
    tc = ", ".join(f"{1e3 * r['solref_timeconst_s']:g} ms {r['slip_mm']:.2f}"
                   + ("" if r["success"] else f" ({str(r['reason']).split(' at t =')[0]})")
                   for r in g["contact_timeconst"])
    def grid(rows, key):
        return ", ".join(f"{1e3 * r[key]:g} ms {r['slip_mm']:.2f}"
                         + ("" if r["success"] else f" ({str(r['reason']).split(' at t =')[0]})") for r in rows)

    srf = g.get("solreffriction_default") or [0.0, 0.0]
    dflt = srf[0] if any(srf) else g["solref_default"][0]
    if "normal_timeconst" in g:          # newer records: the grids around today's defaults
        text = (f"\nSlip [mm] against the transport duration: {tr}; against one solref time constant of every "
                f"dimension of every pair (the prototype's form, solreffriction MuJoCo's (0, 0)): {tc}; against "
                f"the time constant of the frictional dimensions alone (solreffriction, default {1e3 * dflt:g} "
                f"ms; the normal dimension's {1e3 * g['solref_default'][0]:g} ms): "
                f"{grid(g['friction_timeconst'], 'solreffriction_timeconst_s')}; against the normal dimension's "
                f"(solref, the frictional dimensions' {1e3 * dflt:g} ms): "
                f"{grid(g['normal_timeconst'], 'solref_timeconst_s')}")
    else:
        text = (f"\nSlip [mm] against the transport duration: {tr}; against the solref time constant of every "
                f"contact pair (default {1e3 * g['solref_default'][0]:g} ms; a simulator setting, measured, not "
                f"used): {tc}")
        if "friction_timeconst" in g:
            text += (f"; against the time constant of the frictional dimensions alone (solreffriction, default "
                     f"{1e3 * dflt:g} ms; the normal dimension's solref unchanged): "
                     f"{grid(g['friction_timeconst'], 'solreffriction_timeconst_s')}")
    if "other_contact" in g:
        text += "; with one other contact setting changed: " + ", ".join(
            ", ".join(f"{k} {v}" for k, v in r["change"].items()) + f" {r['slip_mm']:.2f}"
            + ("" if r["success"] else f" ({str(r['reason']).split(' at t =')[0]})") for r in g["other_contact"])
    return out + text + ".\n"


#: table name -> renderer
TABLES: dict[str, Callable[[dict[str, Any]], str]] = {
    "validation": validation, "per-event": per_event, "ratios": ratios, "success": success,
    "normal-force": normal_force,
    "ratios-10-19": lambda d: ratios(d, "seeds_b", seed0=False),
    "impact-phase": impact_phase,
    "ablation": ablation,
    "learning": learning,
    "lifting-force": lifting_force,
    "demos": demos,
    "task": task,
    "speed": speed,
    "bad-inputs": bad_inputs,
    "loop-point": loop_point,
    "baumgarte": baumgarte,
    "ripple": ripple,
    "ref-acceleration": ref_acceleration,
    "departure-agreement": departure_agreement,
    "validation-as-written": validation_as_written,
    "dual-panda": dual_panda,
    "dual-panda-baselines": dual_panda_baselines,
    "dual-panda-scenarios": dual_panda_scenarios,
    "dual-panda-slip": dual_panda_slip,
    "dual-panda-impratio": dual_panda_impratio,
    "what-you-get": what_you_get,
    "scenarios": scenarios,
    "detect": detect,
    "robustness": robustness,
    "robustness-timing": robustness_timing,
    "robustness-summary": robustness_summary,
    "scaling": scaling,
    "scaling-full": scaling_full,
    "sweep-1000": sweep_1000,
    "speed-ab": speed_ab,
    "observer-gain": observer_gain,
    "detector-pipeline": detector_pipeline,
    "observer-hold": observer_hold,
    "observer-estimator": observer_estimator,
    "generalization": generalization,
    "dual-panda-robustness": dual_panda_robustness,
    "dual-panda-ablation": dual_panda_ablation,
}


def load(results_dir) -> dict[str, Any]:
    out = {}
    for key, name in FILES.items():
        p = Path(results_dir) / name
        out[key] = json.loads(p.read_text())
    return out


#: an inline setting: ``<!-- value: KEY [xSCALE] [FORMAT] -->TEXT<!-- /value -->``, TEXT rendered from KEY
_VALUE = re.compile(r"(?P<open><!-- value: (?P<key>[\w.]+(?:\[\d+\])?)(?: x(?P<scale>[-+.\de]+))?"
                    r"(?: (?P<fmt>[^ >]+))? -->)(?P<body>.*?)(?P<close><!-- /value -->)")


def setting(key: str) -> Any:
    """The value a README ``value`` marker quotes: ``params.SECTION.FIELD[i]`` (the defaults of
    :class:`~impact_lfd.params.Params`, the one place the settings live), ``dparams.GROUP.FIELD[i]`` (the
    defaults of :class:`~impact_lfd.dual_panda.params.DualPandaParams`) or ``space.NAME.KNOB.low|high|value``
    (a registered perturbation space), ``scenario.NAME.FIELD`` (a registered scenario's magnitude),
    ``constant.MODULE[.SUBMODULE].NAME`` (a module constant of the package, such as a metric's window) or
    ``derived.NAME``
    (:func:`impact_lfd.model.derived_contact_numbers`)."""
    m = re.fullmatch(r"(?P<path>[\w.]+?)(?:\[(?P<i>\d+)\])?", key)
    parts = m.group("path").split(".") if m else []
    if parts[:1] == ["params"] and len(parts) == 3:
        from impact_lfd.params import Params

        v: Any = Params().to_dict()[parts[1]][parts[2]]
    elif parts[:1] == ["dparams"] and len(parts) == 3:
        import dataclasses

        from impact_lfd.dual_panda.params import DualPandaParams

        group = getattr(DualPandaParams(), parts[1], None)
        if group is None or parts[2] not in {f.name for f in dataclasses.fields(group)}:
            raise KeyError(f"README value {key!r}: DualPandaParams has no {parts[1]}.{parts[2]}")
        v = getattr(group, parts[2])
    elif parts[:1] == ["space"] and len(parts) == 4:
        from impact_lfd.registry import SPACES

        sp = SPACES.get(parts[1])
        var = {k: (lo, hi) for k, lo, hi in sp.variables}
        fixed = dict(sp.fixed)
        if parts[3] in ("low", "high") and parts[2] in var:
            v = var[parts[2]][0 if parts[3] == "low" else 1]
        elif parts[3] == "value" and parts[2] in fixed:
            v = fixed[parts[2]]
        else:
            raise KeyError(f"README value {key!r}: space {parts[1]!r} has no {parts[2]}.{parts[3]}")
    elif parts[:1] == ["scenario"] and len(parts) == 3:
        import dataclasses

        from impact_lfd.registry import SCENARIOS

        sc = SCENARIOS.get(parts[1])
        if parts[2] not in {f.name for f in dataclasses.fields(sc)}:
            raise KeyError(f"README value {key!r}: scenario {parts[1]!r} holds no {parts[2]!r}")
        v = getattr(sc, parts[2])
    elif parts[:1] == ["constant"] and len(parts) >= 3:
        import importlib

        v = getattr(importlib.import_module("impact_lfd." + ".".join(parts[1:-1])), parts[-1])
    elif parts[:1] == ["derived"] and len(parts) == 2:
        from impact_lfd.model import derived_contact_numbers
        from impact_lfd.params import Params

        derived = derived_contact_numbers(Params())
        if parts[1] not in derived:
            raise KeyError(f"README value {key!r}: derived numbers are {', '.join(derived)}")
        v = derived[parts[1]]
    else:
        raise KeyError(f"README value {key!r}: use params.SECTION.FIELD[i], dparams.GROUP.FIELD[i], "
                       "space.NAME.KNOB.low|high|value, scenario.NAME.FIELD, constant.MODULE.NAME or derived.NAME")
    if m.group("i") is not None:
        v = v[int(m.group("i"))]
    return v


def render_values(readme: str) -> str:
    """``readme`` with every inline ``value`` marker's text replaced by the setting it names."""
    def sub(m: re.Match) -> str:
        v = setting(m.group("key"))
        if m.group("scale"):
            v = v * float(m.group("scale"))
        return m.group("open") + format(v, m.group("fmt") or "g") + m.group("close")

    return _VALUE.sub(sub, readme)


def values_marked(readme: str) -> list[str]:
    """The setting keys the README quotes inline."""
    return [m.group("key") for m in _VALUE.finditer(readme)]


def render(readme: str, data: dict[str, Any]) -> str:
    """``readme`` with every marked table replaced by its rendering of ``data``, and every inline setting
    (``value`` marker) by the setting it names."""
    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in TABLES:
            raise KeyError(f"README marks an unknown table {name!r}; known: {', '.join(TABLES)}")
        return m.group(1) + TABLES[name](data) + m.group(4)

    return render_values(_MARK.sub(sub, readme))


def marked(readme: str) -> list[str]:
    """The table names the README marks."""
    return [m.group("name") for m in _MARK.finditer(readme)]
