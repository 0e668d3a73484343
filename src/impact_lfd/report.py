"""The Markdown report of a :func:`impact_lfd.pipeline.reproduce` run (``DIR/report.md``).

:func:`write_report` renders a ``summary.json`` dict section by section; each
``*_section`` function returns the lines of one part (empty where the summary
lacks it). :func:`peak_velocity_ratios` and :func:`baseline_failed` are the
RS / baseline comparisons the report and the command line print.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: what a table shows for a value a run does not have (a failed run, a missing event)
DASH = "–"
#: no table in the report is wider than this (tests/test_report.py checks it)
MAX_COLUMNS = 9


def _placement(m) -> str:
    """The placement error [mm] of a run that placed the box; "–" for one that failed (its distance means nothing)."""
    return _f(m.get("placement_error_m"), ".2f", 1e3) if m.get("success") else "–"


def _f(x, fmt: str = ".3g", scale: float = 1.0) -> str:
    if x is None:
        return DASH
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    try:
        return format(float(x) * scale, fmt)
    except (TypeError, ValueError):
        return str(x)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _baselines() -> list[str]:
    """Every registered controller but RS."""
    from impact_lfd.registry import CONTROLLERS

    return [c for c in CONTROLLERS.names() if c != "rs"]


def peak_velocity_ratios(summary: dict[str, Any], baseline: str = "classical",
                         metric: str = "peak_error_near_impacts") -> dict[str, float | None]:
    """RS / ``baseline`` ratio of a peak velocity error, per scenario.

    ``metric`` is ``"peak_error_near_impacts"`` (near the events each run
    reached; where the baseline failed the ratio compares different things,
    see :func:`baseline_failed`) or ``"peak_error_near_demonstrated_impacts"``
    (near the mean demonstrated event times, the same windows for every run).
    """
    out: dict[str, float | None] = {}
    for sc, d in summary.get("executions", {}).items():
        try:
            rs = d["rs"][metric]["velocity"]
            cl = d[baseline][metric]["velocity"]
            out[sc] = rs / cl if rs is not None and cl else None
        except (KeyError, TypeError):
            out[sc] = None
    return out


def baseline_failed(summary: dict[str, Any], baseline: str = "classical") -> dict[str, str | None]:
    """Per scenario, the baseline's failure reason (None where it succeeded or did not run)."""
    return {sc: (None if d.get(baseline, {}).get("success", True) else d[baseline].get("failure"))
            for sc, d in summary.get("executions", {}).items()}


INTRO = """\
## The task and the method

A planar robot with two point end effectors (EE 1 on the left, EE 2 on the right)
must grab a box standing on the floor by hitting its two sides simultaneously,
lift it and place it on a shelf. The two end effectors reach the box at nearly,
but never exactly, the same time, and the box's two bottom corners land on the
shelf at slightly different times: every execution passes through two *impact
phases* (free motion -> grasp, lifting -> placed), whose duration and order of
contacts vary from run to run.

*Learning from demonstration* (LfD) fits a probabilistic movement primitive
(ProMP, a Gaussian distribution over weights of radial basis functions) to a
few demonstrations and tracks its mean. The classical approach fits one ProMP to
the whole, time-indexed demonstrations; near an impact it compares the state of
one side of the impact with a reference of the other side (the reference jumps
at the *demonstrated* impact time, the robot at its own), which produces large
spikes of the tracking error and of the control input: the *peaking
phenomenon*. Two classical baselines are run: `classical` is the textbook
time-indexed tracker of fig. 2-1a, which feeds the error back through the
impacts (end-effector tasks until both end effectors touch the box, box and
force tasks from that instant); `classical_interim` has the same impact phases
as RS (feedforward only, switched by the detected contacts) and differs from it
in the error definition only.

*Impact-aware LfD* with *reference spreading* (RS, the method reproduced here)
segments every demonstration at the detected impact events into one segment per
contact mode (mode 0: free motion, mode 1: lifting the grasped box), *extends*
each segment beyond its own end and before its own start (first-order hold for
positions, zero-order hold for inputs and forces) and fits one ProMP per mode.
During an execution the controller (a QP) tracks the reference of the mode it
currently *detects*, evaluated at the current time; during an impact phase it
applies the learned feedforward input of the mode before the impact, without
feedback. The error therefore never compares states across an impact, and the
peaks disappear. The demonstrations are generated by a scripted noisy
demonstrator on a MuJoCo plant; an independent ODE implementation of the same
contact model cross-validates MuJoCo.
"""


# --------------------------------------------------------------------------
# sections: each returns the report's lines (joined by "\n") for one part of the summary


def header_section(summary: dict[str, Any]) -> list[str]:
    """Title, seed, version, physics variant, completeness, failed stages, and :data:`INTRO`."""
    L = ["# Impact-aware learning from demonstration: reproduction report\n",
         f"seed {summary.get('seed')}, impact-lfd {summary.get('package_version')}, variant "
         f"`{summary.get('params', {}).get('departures', {}).get('name', '?')}`; "
         f"{'complete' if summary.get('complete') else 'INCOMPLETE'} run.\n"]
    m = summary.get("machine")
    if m:   # the piqp build and OpenBLAS kernels set a run's last bits (the events stay), and its times
        L.append(f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, Python {m.get('python', '?')}, "
                 f"piqp build {m.get('piqp_build', '?')}, OpenBLAS kernels {m.get('blas_core') or '?'}.\n")
    det = summary.get("detector", "contact")
    if det != "contact":
        dp = summary.get("params", {}).get("detector", {})
        noise = (dp.get("sensor_noise_pos", 0.0), dp.get("sensor_noise_vel", 0.0))
        L.append(f"**Impact detector: `{det}`** (kinematic: no contact sensing) drives the demonstrations' mode "
                 "switches, hence their segmentation and the learning, and every execution's; sensor noise "
                 + (f"{noise[0]:g} m / {noise[1]:g} m/s" if any(noise) else "none") + "."
                 + "".join(f" `{k}` keeps {v}." for k, v in (summary.get("detector_fallback") or {}).items())
                 + "\n")
    if summary.get("stages_failed"):
        L.append("**Failed stages:** " + "; ".join(f"{k}: {v}" for k, v in summary["stages_failed"].items())
                 + "\n")
    L += headline_section(summary) + departures_section(summary) + [HOW_TO_READ, INTRO]
    return L


HOW_TO_READ = """\
## How to read this

Two robot "hands" (points) must catch a box by hitting its sides at speed, lift it
and put it on a shelf. Each hit is an *impact*: the velocity jumps within a few
milliseconds, and never at exactly the time the demonstrations had it. A controller
that compares the robot with a *time-indexed* reference (the classical baselines)
sees a huge velocity error whenever robot and reference are on opposite sides of an
impact, and pushes hard against it (the *peaking phenomenon*). Reference spreading
(RS) keeps one reference per contact mode, each extended beyond its impact, and
switches between them when the contact is detected, so its error stays small. So:
in the tables, **lower peak errors and input near the impacts are better, and a ratio
RS / baseline below 1 means RS peaks less**; "success" means the box ended on the
shelf. In the figures, the vertical lines are the impact events; in the videos the
badge says whether the run placed the box, and the strip chart under the scene shows
the velocity-error and input norms over time. A "–" means the run has no such value
(it failed, or never reached that event); the reason is given beside it.
"""


def _success_count(ex: dict[str, Any], ctl: str) -> tuple[int, int]:
    runs = [d[ctl] for d in ex.values() if ctl in d]
    return sum(bool(m.get("success")) for m in runs), len(runs)


def headline_section(summary: dict[str, Any]) -> list[str]:
    """RS against each baseline: success counts and peak-velocity-error ratios, and the seeds they hold over."""
    ex = summary.get("executions") or {}
    if not ex:
        return ["## Headline\n", f"{DASH} (no executions in this run)\n"]
    seed = summary.get("seed")
    seeds = summary.get("seeds")
    seed_text = (f"seeds {', '.join(map(str, seeds))}" if seeds else
                 f"seed {seed} only: this run holds no multi-seed data (`impact-lfd ablate` and "
                 "`scripts/seed_sweep.py` run more seeds)")
    n_rs, n = _success_count(ex, "rs")
    L = ["## Headline\n",
         f"Over the {n} execution scenarios of this run ({seed_text}), RS placed the box in "
         f"**{n_rs} of {n}**. Against each baseline (ratio < 1: RS's velocity error peaks less near the "
         "impacts; median and range over the scenarios both controllers completed):\n"]
    rows = []
    for b in _baselines():
        nb, nn = _success_count(ex, b)
        if not nn:
            continue
        failed = {sc: r for sc, r in baseline_failed(summary, b).items() if r}
        both = [sc for sc, d in ex.items() if d.get("rs", {}).get("success") and d.get(b, {}).get("success")]
        ratios = peak_velocity_ratios(summary, b)
        r = sorted(ratios[sc] for sc in both if ratios.get(sc) is not None)
        med = _f(_median(r), ".3f") if r else DASH
        rng = f"{r[0]:.3f}–{r[-1]:.3f}" if r else DASH
        rows.append([f"`{b}`", f"{n_rs}/{n}", f"{nb}/{nn}", med, rng, str(len(r)),
                     "; ".join(f"{sc} ({why})" for sc, why in failed.items()) or "none"])
    L.append(_table(["baseline", "RS placed [runs]", "baseline placed [runs]",
                     "RS / baseline peak vel. error, median [-]", "range [-]", "scenarios compared [-]",
                     "baseline failed in (reason)"], rows) + "\n")
    return L


def _median(v: list[float]) -> float:
    v = sorted(v)
    k = len(v) // 2
    return v[k] if len(v) % 2 else 0.5 * (v[k - 1] + v[k])


#: per departure key: (unit, what it changes); the sizes come from the run's parameters
DEPARTURE_TEXT = {
    "ee_joint_damping": ("N s/m", "viscous damping on the end-effector slides (the QPs compensate for it)"),
    "ground_damping": ("N s/m", "extra linear damping of each box-corner contact with the floor or shelf"),
    "loop_baumgarte_kd": ("1/s", "Baumgarte velocity gain on the kinematic loops (4-19)"),
    "loop_point": ("-", "the box-fixed point each kinematic loop and contact Jacobian uses"),
}


def departures_section(summary: dict[str, Any]) -> list[str]:
    """The departures from the thesis model, their sizes read from the run's parameters."""
    from impact_lfd.params import Departures

    dep = (summary.get("params") or {}).get("departures")
    if not dep:
        return ["## Departures from the thesis model\n", f"{DASH} (the run's parameters are not in its summary)\n"]
    thesis = Departures.as_written()
    rows = []
    for k, v in dep.items():
        if k == "name":
            continue
        unit, what = DEPARTURE_TEXT.get(k, ("", k.replace("_", " ")))
        tv = getattr(thesis, k, None)
        mark = "" if v == tv else " (departs)"
        rows.append([f"`{k}`", f"{_f(v, 'g')}{mark}", _f(tv, "g"), unit, what])
    name = dep.get("name", "?")
    return ["## Departures from the thesis model\n",
            f"This run uses the `{name}` variant. The thesis's contact law is nearly elastic and has no joint "
            "damping; as written its closed loop does not settle, so these terms are added (the thesis value "
            "is the `as_written` variant; `impact-lfd ablate` measures each one's effect):\n",
            _table(["departure", "this run", "thesis", "unit", "what it changes"], rows) + "\n"]


def demos_section(summary: dict[str, Any]) -> list[str]:
    """The event times, first end effector and first corner of every demonstration."""
    demos = summary.get("demos") or []
    if not demos:
        return []
    L = ["## Demonstrations\n",
         f"{len(demos)} demonstrations on MuJoCo (noisy via points, seed {summary.get('seed')}). "
         "Event times [s]; 'first EE' is the end effector that touches the box first, 'first "
         "corner' the box corner that touches the shelf first.\n"]
    rows = []
    for d, s in enumerate(demos):
        ev = s.get("events", {})
        rows.append([d, _f(s.get("success")), *(_f(ev.get(k), ".3f") for k in
                     ("first_ee_contact", "grasp_complete", "first_shelf_contact", "placed")),
                     s.get("first_ee"), s.get("first_corner")])
    L.append(_table(["demo", "success", "first EE contact [s]", "grasp complete [s]", "first shelf contact [s]",
                     "placed [s]", "first EE [side]", "first corner [side]"], rows) + "\n")
    return L


def learning_section(summary: dict[str, Any]) -> list[str]:
    """RMS residual per mode and signal, and the boundary-issue ratio (section 3-2-1)."""
    lrn = summary.get("learning")
    if not lrn:
        return []
    L = ["## Learning\n",
         "One ProMP per mode on the extended segments. RMS residual of each signal's own-demo fit "
         "over the original (not extended) samples, and the signal's range:\n"]
    rows = []
    for i, md in lrn.get("modes", {}).items():
        for name, sg in md["signals"].items():
            rows.append([i, f"`{name}`", _f(sg["rms_residual"], ".3e"), _f(sg["range"], ".3g"),
                         sg["unit"], _f(sg.get("velocity_error_rel"), ".2e")])
    L.append(_table(["mode", "signal", "RMS residual [unit]", "range [unit]", "unit",
                     "rel. velocity error [-]"], rows))
    L.append(f"\n**Boundary-issue ratio** (velocity error of the mode-0 fit at the end of the original "
             f"data, without / with extension): {_f(lrn.get('boundary_issue_ratio'))} "
             "(> 1: the extension removes the ProMP boundary issue).\n")
    return L


def _executions_intro(ex: dict[str, Any]) -> list[str]:
    """The controllers, one bullet per scenario run, and the columns of the metrics table."""
    from impact_lfd.execution import SCENARIOS

    L = ["## Executions\n",
         "Every scenario is run on MuJoCo with the RS controller and the two classical baselines "
         "(`classical`: the textbook tracker, time-indexed error fed back through the impacts, no impact "
         "phases; its task set switches from the end effectors to the box and forces when both end "
         "effectors touch; `classical_interim`: time-indexed error, same impact phases as RS). Scenarios:\n"]
    for sc in SCENARIOS:
        desc = next((m.get("description") for m in ex.get(sc, {}).values() if m.get("description")), "")
        if sc in ex:
            L.append(f"* **{sc}**: {desc or '(failed to start)'}")
    L.append("\nColumns: placement error = distance of the final box position from the mean demonstrated "
             "one; min lambda_N = smallest end-effector normal force during lifting (grip kept if > 0); "
             "peak errors and input = maxima within +-50 ms of every event; RMS = tracking-error norm over "
             "each mode (positions in mm, velocities in m/s).\n")
    return L


def _outcome_row(sc: str, ctl: str, m: dict[str, Any]) -> list[str]:
    """One row of the outcome table: success (or the failure's reason), events reached, placement, grip."""
    ev = m.get("events") or {}
    nev = sum(v is not None for v in ev.values()) if ev else 0
    ok = "yes" if m.get("success") else f"**no**: {m.get('failure') or 'unknown reason'}"
    return [sc, f"`{ctl}`", ok, f"{nev}/4", m.get("first_ee") or DASH, m.get("first_corner") or DASH,
            _placement(m), _f(m.get("min_normal_force_N_mode1"), ".2f")]


def _errors_row(sc: str, ctl: str, m: dict[str, Any]) -> list[str]:
    """One row of the error table: peaks near the impacts and RMS tracking errors per mode."""
    pk = m.get("peak_error_near_impacts") or {}
    rms = m.get("rms_tracking_error") or {}
    r0, r1 = rms.get("mode0") or {}, rms.get("mode1") or {}
    return [sc, f"`{ctl}`", _f(pk.get("position"), ".2f", 1e3),
            _f(pk.get("velocity"), ".3f"), _f(m.get("peak_input_near_impacts_N"), ".1f"),
            _f(r0.get("position"), ".2f", 1e3), _f(r0.get("velocity"), ".3f"),
            _f(r1.get("position"), ".2f", 1e3), _f(r1.get("velocity"), ".3f")]


def _runs(ex: dict[str, Any]):
    from impact_lfd.execution import CONTROLLERS

    for sc, d in ex.items():
        for ctl in CONTROLLERS:
            if d.get(ctl) is not None:
                yield sc, ctl, d[ctl]


def _metrics_table(ex: dict[str, Any]) -> list[str]:
    """Every (scenario, controller) run's metrics, in two tables (outcome; errors), controllers in
    :data:`execution.CONTROLLERS` order."""
    return ["**Outcome** of each run:\n",
            _table(["scenario", "controller", "box placed", "events reached [of 4]", "first EE [side]",
                    "first corner [side]", "placement error [mm]", "min lambda_N while lifting [N]"],
                   [_outcome_row(sc, ctl, m) for sc, ctl, m in _runs(ex)]) + "\n",
            "**Tracking errors** of each run (peaks within +-50 ms of the events it reached; RMS over each "
            "mode):\n",
            _table(["scenario", "controller", "peak pos. error [mm]", "peak vel. error [m/s]",
                    "peak input [N]", "RMS pos. mode 0 [mm]", "RMS vel. mode 0 [m/s]", "RMS pos. mode 1 [mm]",
                    "RMS vel. mode 1 [m/s]"],
                   [_errors_row(sc, ctl, m) for sc, ctl, m in _runs(ex)]) + "\n"]


def _event_times_table(ex: dict[str, Any]) -> list[str]:
    """The four event times of every run."""
    rows = []
    for sc, d in ex.items():
        for ctl, m in d.items():
            ev = m.get("events") or {}
            rows.append([sc, ctl, *(_f(ev.get(k), ".3f") for k in
                                    ("first_ee_contact", "grasp_complete", "first_shelf_contact", "placed"))])
    return ["Event times per run (– where the run never reached the event):\n",
            _table(["scenario", "controller", "first EE contact [s]", "grasp complete [s]",
                    "first shelf contact [s]", "placed [s]"], rows) + "\n"]


def _ratio_section(summary: dict[str, Any], ex: dict[str, Any]) -> list[str]:
    """RS / baseline ratios of the peak velocity error near impacts, both windows, failures marked."""
    L = ["### RS / baseline ratio of the peak velocity error near impacts\n",
         "(< 1: RS's error peaks less. Where a baseline failed, its peaks are taken near the "
         "events it reached, so the ratio is not a like-for-like comparison and is marked; – where it "
         "reached no event at all.)\n",
         "Two windows: +-50 ms around the events each run reached (`peak_error_near_impacts`), and "
         "+-50 ms around the mean *demonstrated* event times (`peak_error_near_demonstrated_impacts`), "
         "where a time-indexed reference changes velocity whether or not the run gets there.\n"]
    rows = []
    for sc in ex:
        row = [sc]
        for b in _baselines():
            f = baseline_failed(summary, b).get(sc)
            for metric in ("peak_error_near_impacts", "peak_error_near_demonstrated_impacts"):
                r = peak_velocity_ratios(summary, b, metric).get(sc)
                row.append(_f(r, ".3f") + (" (baseline failed)" if f and metric == "peak_error_near_impacts"
                                           else ""))
        rows.append(row)
    L.append(_table(["scenario"] + [h for b in _baselines() for h in (f"RS / {b} [-]",
                                                                     f"RS / {b}, demonstrated windows [-]")],
                    rows) + "\n")
    return L


def _per_event_section(ex: dict[str, Any]) -> list[str]:
    """Peak velocity error near each event, the three controllers side by side."""
    from impact_lfd.execution import CONTROLLERS
    from impact_lfd.log import EVENTS

    L = [f"### Peak velocity error per event, {' / '.join(CONTROLLERS)} [m/s]\n",
         "(within +-50 ms of each event; where a time-indexed reference, averaged over "
         "demonstrations with different event times, changes velocity before the actual event, or "
         "is tracked through an impact, its error peaks; – where the run never reached the event.)\n"]
    rows = []
    for sc, d in ex.items():
        row = [sc]
        for e in EVENTS:
            vals = []
            for ctl in CONTROLLERS:
                try:
                    vals.append(_f(d[ctl]["peak_error_near_impacts"]["per_event"][e]["velocity"], ".3f"))
                except (KeyError, TypeError):
                    vals.append(DASH)
            row.append(" / ".join(vals))
        rows.append(row)
    L.append(_table(["scenario", *(f"{e.replace('_', ' ')} [m/s]" for e in EVENTS)], rows) + "\n")
    return L


def executions_section(summary: dict[str, Any]) -> list[str]:
    """The MuJoCo executions (section 4-6): metrics, event times, RS / baseline ratios, per-event peaks."""
    ex = summary.get("executions") or {}
    if not ex:
        return []
    return (_executions_intro(ex) + _metrics_table(ex) + _event_times_table(ex) + _ratio_section(summary, ex)
            + _per_event_section(ex) + _impact_phase_section(ex))


def _impact_phase_section(ex: dict[str, Any]) -> list[str]:
    """RS: the contact that opened each impact phase, through the phase (figs. 4-12, 4-14: it stays)."""
    from impact_lfd.results import impact_phase

    if not any((d.get("rs") or {}).get("impact_phase_contact") for d in ex.values()):
        return []
    return ["### Impact phases: does the first contact stay closed? (RS)\n",
            "The thesis's figs. 4-12 and 4-14 show the first end effector and the first corner staying in "
            "contact through their impact phases; here, per phase, how often and how far it separates.\n",
            impact_phase({"reproduce": {"executions": ex}})]


def ode_executions_section(summary: dict[str, Any]) -> list[str]:
    """The nominal executions on the ODE plant."""
    exo = summary.get("executions_ode") or {}
    if not exo:
        return []
    rows = []
    for sc, d in exo.items():
        for ctl, m in d.items():
            pk = m.get("peak_error_near_impacts") or {}
            ok = "yes" if m.get("success") else f"**no**: {m.get('failure') or 'unknown reason'}"
            rows.append([sc, f"`{ctl}`", ok, _placement(m),
                         _f(pk.get("velocity"), ".3f"), _f(m.get("peak_input_near_impacts_N"), ".1f")])
    return ["### Nominal executions on the ODE plant\n",
            _table(["scenario", "controller", "box placed", "placement error [mm]", "peak vel. error [m/s]",
                    "peak input [N]"], rows) + "\n"]


def _cross_validation_rows(cv: dict[str, Any]) -> list[list[str]]:
    """Per case and ODE quantity: both values, the relative error and its tolerance check."""
    rows = []
    tol = cv.get("tolerances", {})
    for case, r in cv.items():
        if not isinstance(r, dict) or "ode" not in r:
            continue
        for k, v in r["ode"].items():
            if not isinstance(v, (int, float)):
                continue
            rel = r.get("relative_error", {}).get(k)
            t = tol.get(case, {}).get(k)
            ok = "" if t is None else ("ok" if rel is not None and rel <= t else "**out**")
            rows.append([case, f"`{k}`", _f(v, ".4g"), _f(r["mujoco"].get(k), ".4g"), _f(rel, ".2e"),
                         _f(t), ok])
    return rows


def cross_validation_section(summary: dict[str, Any], out: Path) -> list[str]:
    """MuJoCo vs the ODE model (eq. 4-2): the comparison table and the figures under ``out``."""
    cv = summary.get("cross_validation")
    if not cv:
        return []
    L = ["## Cross-validation: MuJoCo vs the ODE model\n",
         "Open-loop test cases simulated on both plants; relative error |MuJoCo - ODE| / |ODE| per "
         "quantity, and whether it is within the tolerance.\n",
         _table(["case", "quantity", "ODE [unit of the quantity]", "MuJoCo [same unit]", "rel. error [-]",
                 "tolerance [-]", "within tolerance"],
                _cross_validation_rows(cv)) + "\n"]
    for f in (Path(f) for f in cv.get("figures", [])):
        rel = _relative(f, out)
        if rel is not None:
            L.append(_figure(rel, summary))
    L.append("")
    return L


def _relative(f: Path, out: Path) -> str | None:
    """``f`` relative to the report's directory ``out`` (``f`` absolute, relative to the working directory,
    or already relative to ``out``); None if it lies elsewhere."""
    for base in (Path.cwd(), None):
        g = f if f.is_absolute() or base is None else base / f
        try:
            return g.resolve().relative_to(out.resolve()).as_posix()
        except ValueError:
            continue
    return f.as_posix() if not f.is_absolute() and (out / f).exists() else None


def wall_times_section(summary: dict[str, Any]) -> list[str]:
    """Seconds per pipeline stage."""
    wt = summary.get("wall_time_s") or {}
    if not wt:
        return []
    rows = [[k.replace("_", " "), _f(v, ".1f")] for k, v in wt.items() if k in STAGES]
    return ["## Wall times\n", _table(["stage", "wall time [s]"], rows) + "\n"]


#: the pipeline stages the wall-time table shows (the summary's other timing keys are internal)
STAGES = ("demos", "learning", "executions", "learning_figures", "cross_validation", "figures", "ablation",
          "videos", "report", "total")


def figures_section(summary: dict[str, Any]) -> list[str]:
    """The execution and reference figures, then the learning ones, each with its caption
    (:func:`impact_lfd.captions.caption`: what the thesis's figure shows and whether this one agrees)."""
    figs = (summary.get("figures_learning") or []) + (summary.get("figures_execution") or [])
    if not figs:
        return []
    L = ["## Figures\n"]
    for f in summary.get("figures_execution") or []:
        L.append(_figure(f, summary))
    L.append("### Learning figures\n")
    for f in summary.get("figures_learning") or []:
        L.append(_figure(f, summary))
    return L


def _figure(f: str, summary: dict[str, Any]) -> str:
    """One figure's Markdown: the image, then its caption paragraph ``*Figure `stem`.* ...``."""
    from impact_lfd.captions import caption

    stem = Path(f).stem
    c = caption(stem, summary) or f"{stem.replace('_', ' ')}."
    return f"![{stem}]({Path(f).as_posix()})\n\n*Figure `{stem}`.* {c}\n"


#: what each video shows (by name prefix)
VIDEO_TEXT = {
    "demo_": "a demonstration (the scripted noisy demonstrator the ProMPs learn from)",
    "side_by_side": "RS (left) and the textbook `classical` baseline (right) on a common clock",
    "rs_": "RS alone", "classical_": "the textbook `classical` baseline alone",
}


def _video_text(name: str) -> str:
    for k, v in VIDEO_TEXT.items():
        if name.startswith(k):
            sc = name[len(k):].lstrip("_")
            return v + (f", scenario `{sc}`" if sc and not k == "demo_" else "")
    return name


def videos_section(summary: dict[str, Any]) -> list[str]:
    """Links to the rendered videos (the HTML report plays them), or why none were rendered."""
    v = summary.get("videos") or {}
    L = ["## Videos\n"]
    if "error" in v:
        L.append(f"Not rendered: {v['error']}\n")
    elif "skipped" in v:
        L.append(f"Not rendered ({v['skipped']}).\n")
    else:
        L.append("Each video plays in real time and 10x slower within 40 ms of every impact event; the strip "
                 "chart under the scene shows the velocity-error and input norms with the events marked, the "
                 "badge whether the run placed the box.\n")
        for name, info in (v.get("files") or {}).items():
            if "path" in info:
                size = f"{info['width']}x{info['height']}, " if info.get("width") else ""
                L.append(f"* [{name}]({Path(info['path']).as_posix()}): {_video_text(name)} "
                         f"({size}{info.get('frames')} frames)")
            else:
                L.append(f"* {name}: {DASH} failed ({info.get('error')})")
        L.append("")
    return L


def ablation_section(summary: dict[str, Any]) -> list[str]:
    """The ablation brought in with ``reproduce --ablation``: its table and figure, and any default it
    was run with that differs from this run's."""
    a = summary.get("ablation")
    if not a:
        return []
    from impact_lfd.results import ablation

    L = ["## Ablation of the departures\n",
         f"From `impact-lfd ablate` over seeds {a['seeds'][0]}–{a['seeds'][-1]} and the scenarios "
         f"{', '.join(f'`{sc}`' for sc in a['scenarios'])} (brought in with `--ablation`, not run by this "
         "`reproduce`). Each row changes one departure, all others at their defaults; ★ marks the default.\n",
         ablation({"ablation": a})]
    differs = a.get("chosen_differs") or {}
    if differs:
        L.append("**The ablation's defaults differ from this run's:** "
                 + "; ".join(f"`{k}` {v[0]} there, {v[1]} here" for k, v in differs.items()) + ".\n")
    for f in summary.get("figures_ablation") or []:
        L.append(_figure(f, summary))
    return L


def report_markdown(summary: dict[str, Any], out: Path) -> str:
    """The report's Markdown text; paths relative to the report's directory ``out``."""
    L = (header_section(summary) + demos_section(summary) + learning_section(summary)
         + executions_section(summary) + ode_executions_section(summary) + ablation_section(summary)
         + cross_validation_section(summary, Path(out)) + wall_times_section(summary)
         + figures_section(summary) + videos_section(summary))
    return "\n".join(L) + "\n"


def write_report(path, summary: dict[str, Any]) -> Path:
    """The Markdown report of one :func:`impact_lfd.pipeline.reproduce` run, and beside it the same as a
    self-contained ``report.html`` (figures embedded, videos playable; :func:`impact_lfd.report_html.to_html`).

    Figure paths of the cross-validation are written relative to the report's directory.
    Returns the Markdown file's path.
    """
    from impact_lfd.report_html import to_html

    path = Path(path)
    text = report_markdown(summary, path.parent)
    path.write_text(text)
    path.with_suffix(".html").write_text(to_html(text, path.parent))
    return path
