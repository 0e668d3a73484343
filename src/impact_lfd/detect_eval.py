"""``impact-lfd detect-eval``: the kinematic impact detectors against the contact-derived events.

For every seed the job generates the demonstrations, learns the model and runs
RS in every scenario ``reproduce`` runs, all driven by the ``contact``
detector (the thesis's rules on the simulator's indentations): these give the
reference events. Each kinematic detector (:func:`impact_lfd.detectors.kinematic_names`)
then runs *offline* over the same logs -- it reads only t, q, qd and u, never
the contacts -- without and with sensor noise (``DetectorParams.eval_noise_pos``,
``eval_noise_vel``). The ``jerk`` detector's bounds and the ``observer``'s
thresholds are learned from that seed's demonstrations (with the same noise):
:func:`impact_lfd.detectors.learn_jerk_bounds`,
:func:`impact_lfd.detectors.learn_observer_thresholds`.

A detected event within ``DetectorParams.match_window`` of the reference one
matches it (its timing error counts); otherwise the reference event counts as
missed and the detected one as false; a reference event never detected is
missed, a detected event with no reference a false one.

For the default seed (0, when in the range) RS also runs *online* in every
scenario with the best kinematic detector (fewest missed + false events
without noise, then the smallest mean error) driving the controller, without
and with noise; its detected events are compared with the events the contact
rules give on the same run's contact readout.

``DIR/detect.json``::

    {"seeds": [...], "scenarios": [...], "noise": {"pos_std_m": .., "vel_std_mps": ..},
     "detectors": {NAME: {"events": n, "missed": n, "false": n, "mean_abs_error_s": .., "max_abs_error_s": ..,
                          "by_event": {EVENT: {same keys}}, "noisy": {same keys, "by_event"}}},
     "tolerance_s": .., "truth_sensitivity": {"1um": n events that move > tolerance under delta > +-1 um, ...},
     (each detector also: "beyond_tolerance": [{"seed", "run", "event", "error_s", "truth_moves_at_m"}],
      "stable_reference": {"shift_m", "events", "missed", "false", "mean_abs_error_s", "max_abs_error_s",
      "beyond_tolerance", "beyond_tolerance_unstable"}: the same scores without noise over the reference
      events that move by no more than the tolerance under +-min(truth_shifts), and how many of the events
      beyond the tolerance have a reference that does),
     "best": NAME, "jerk_bounds": {...}, "observer_thresholds": {"clean"|"noisy": {"ee_min", "ee_max",
        "corner_min", "corner_max"}}, "online": {"detector": NAME, "seed": 0, "runs": {SCENARIO:
        {"clean": {"success": .., "failure": .., "events": {..}, "contact_events": {..}, "error_s": {..}},
         "noisy": {...}}}}}

Rows go to ``DIR/detect.jsonl`` as the jobs finish; a rerun skips the seeds
(and the online run) already there.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.log import EVENTS
from impact_lfd.params import Params

DEFAULT_SEED = 0


def noisy_params(params: Params, seed: int = 0) -> Params:
    """``params`` with the evaluation's sensor noise switched on (seeded)."""
    d = params.detector
    return params.replace(detector=d.replace(sensor_noise_pos=d.eval_noise_pos, sensor_noise_vel=d.eval_noise_vel,
                                             sensor_noise_seed=int(seed)))


#: what each kinematic detector learns from demonstrations: name -> (learner, keyword of its factory)
def _learners():
    from impact_lfd.detectors import learn_jerk_bounds, learn_observer_thresholds

    return {"jerk": (learn_jerk_bounds, "bounds"), "observer": (learn_observer_thresholds, "thresholds")}


def make_detector(name: str, params: Params, demos=None, bounds=None):
    """The registered detector ``name``; ``jerk`` (bounds) and ``observer`` (thresholds) learn their
    settings from ``demos`` if given, or take ``bounds`` (the learned values) as they are."""
    from impact_lfd.registry import DETECTORS

    factory = DETECTORS.get(name)
    learner = _learners().get(name)
    if learner is not None:
        if bounds is None and demos is not None:
            bounds = learner[0](demos, params)
        return factory(params, **{learner[1]: bounds})
    return factory(params)


def _events(ev: dict) -> dict:
    return {e: (None if v is None or not math.isfinite(v) else float(v)) for e, v in ev.items()}


def contact_events(log, params: Params, shift: float = 0.0) -> dict:
    """The contact rules (4-25..4-28) on a log's contact readout (for runs a kinematic detector drove).

    ``shift`` [m]: the contact condition is delta > shift instead of delta > 0 (the sensitivity of the
    reference events, ``DetectorParams.truth_shifts``).
    """
    from impact_lfd.kinematics import corners_world, ee_alongside
    from impact_lfd.modes import ModeTracker

    tr = ModeTracker(params)
    mp = params.model
    for n in range(len(log)):
        q = log.q[n]
        c = corners_world(q, mp)
        on_shelf = np.array([False, False, c[0, 0] >= mp.x_shelf, c[1, 0] >= mp.x_shelf])
        tr.update_flags(float(log.t[n]), log.delta[n] - shift, on_shelf, ee_alongside(q, mp))
    return _events(tr.events)


def truth_moves(log, params: Params) -> dict[str, float | None]:
    """Per event: the smallest of ``DetectorParams.truth_shifts`` [m] under which the contact-derived
    event (delta > +-shift) moves by more than ``tolerance`` (or is lost); None if none does."""
    ref = _events(log.events)
    tol = params.detector.tolerance
    out: dict[str, float | None] = {e: None for e in EVENTS}
    for s in sorted(params.detector.truth_shifts):
        for sign in (1.0, -1.0):
            ev = contact_events(log, params, sign * s)
            for e in EVENTS:
                if out[e] is None and ref[e] is not None and (ev[e] is None or abs(ev[e] - ref[e]) > tol):
                    out[e] = s
    return out


#: the thresholds [N] the per-run oracle of the observer tries (``threshold_oracle``)
ORACLE_THRESHOLDS = np.geomspace(1e-4, 1e2, 121)


def threshold_oracle(log, params: Params) -> dict[str, float | None]:
    """The observer's structural limit on one log without noise: per event, the least |detected - reference|
    [s] over every threshold of :data:`ORACLE_THRESHOLDS`, each event given the threshold that suits it best
    (the corner rules started after the reference grasp_complete): up to the grid's spacing, what no
    threshold per seed, learned or fixed, can beat. None where no threshold gives the event (or the log lacks
    one)."""
    from impact_lfd.detectors import MomentumObserver, observer_estimates, observer_rule_events

    det = MomentumObserver(params, thresholds=(math.inf, math.inf))
    runs, _ = observer_estimates(det, [log], params)
    out: dict[str, float | None] = {e: None for e in EVENTS}
    if not runs:
        return out
    t, push, corner, over, lg = runs[0]
    dim = float(params.controller.delta_im)
    for thr in ORACLE_THRESHOLDS:
        got = observer_rule_events(t, push, corner, over, (thr, thr), dim, grasp=lg.events["grasp_complete"])
        for e, g in zip(EVENTS, got, strict=True):
            if g is not None:
                err = abs(g - lg.events[e])
                out[e] = err if out[e] is None else min(out[e], err)
    return out


def _offline(logs, kinds, names, params, demos, seed) -> list[dict]:
    from impact_lfd.detectors import detect_offline

    runs = []
    learners = _learners()
    # each detector's learned settings, from this seed's demonstrations without and with the sensor noise
    learned = {name: {"clean": learners[name][0](demos, params),
                      "noisy": learners[name][0](demos, noisy_params(params, seed))}
               for name in names if name in learners}
    for j, (lg, (kind, label)) in enumerate(zip(logs, kinds, strict=True)):
        run = {"kind": kind, "name": label, "truth": _events(lg.events), "first_ee": lg.first_ee,
               "first_corner": lg.first_corner, "truth_moves_m": truth_moves(lg, params), "detected": {}}
        if "observer" in names:
            run["observer_oracle_s"] = threshold_oracle(lg, params)
        for name in names:
            run["detected"][name] = {}
            for noise in ("clean", "noisy"):
                p = params if noise == "clean" else noisy_params(params, 1000 * seed + j)
                det = make_detector(name, p, bounds=learned[name][noise] if name in learned else None)
                r = detect_offline(det, lg)
                run["detected"][name][noise] = {"events": r["events"], "first_ee": r["first_ee"],
                                                "first_corner": r["first_corner"]}
        runs.append(run)
    return runs, learned


def seed_logs(seed: int, params: Params, scenarios) -> tuple[list, list, str | None]:
    """The reference runs of one seed, all on the contact detector: its demonstrations, and RS in each
    scenario on the model learned from them. Returns (demos, [(scenario, log), ...], error): a learning or
    execution error ends the RS runs (the ones done are kept) and is returned as one line."""
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.errors import ImpactLfdError
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import learn

    demos = generate_demos(params.demo.n_demos, seed, params, "mujoco", progress=False)
    rs: list = []
    try:
        model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
        for sc in scenarios:
            rs.append((sc, run_execution(model, sc, "rs", "mujoco", params)[0]))
    except ImpactLfdError as e:
        return demos, rs, f"{type(e).__name__}: {e}"
    return demos, rs, None


def seed_job(seed: int, params_dict: dict, scenarios: list[str], names: list[str]) -> dict[str, Any]:
    """Worker: demonstrations and RS of one seed (contact detector), every kinematic detector offline on them."""
    params = Params.from_dict(params_dict)
    row: dict[str, Any] = {"key": f"seed {seed}", "seed": seed}
    demos, rs, error = seed_logs(seed, params, scenarios)
    logs = list(demos) + [lg for _, lg in rs]
    kinds = [("demo", f"demo {d}") for d in range(len(demos))] + [("rs", sc) for sc, _ in rs]
    if error is not None:
        row["error"] = error
    row["runs"], learned = _offline(logs, kinds, names, params, demos, seed)
    for name, key in (("jerk", "jerk_bounds"), ("observer", "observer_thresholds")):
        if name in learned:
            row[key] = {k: list(v) for k, v in learned[name].items()}
    return row


def online_job(seed: int, params_dict: dict, scenarios: list[str], name: str) -> dict[str, Any]:
    """Worker: RS driven online by detector ``name`` in every scenario, without and with noise."""
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import learn

    params = Params.from_dict(params_dict)
    demos = generate_demos(params.demo.n_demos, seed, params, "mujoco", progress=False)
    model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
    out: dict[str, Any] = {"key": "online", "seed": seed, "detector": name, "runs": {}}
    for sc in scenarios:
        out["runs"][sc] = {}
        for noise in ("clean", "noisy"):
            p = params if noise == "clean" else noisy_params(params, seed)
            det = make_detector(name, p, demos=demos)
            log, m = run_execution(model, sc, "rs", "mujoco", p, detector=det)
            ce = contact_events(log, p)
            ev = _events(log.events)
            err = {e: (None if ev[e] is None or ce[e] is None else ev[e] - ce[e]) for e in EVENTS}
            out["runs"][sc][noise] = {"success": bool(m["success"]), "failure": m["failure"], "events": ev,
                                      "contact_events": ce, "error_s": err}
    return out


def _score(pairs: list[tuple[float | None, float | None]], window: float) -> dict[str, Any]:
    n = missed = false = 0
    errs = []
    for truth, det in pairs:
        n += truth is not None
        if truth is not None and det is not None and abs(det - truth) <= window:
            errs.append(abs(det - truth))
            continue
        missed += truth is not None
        false += det is not None
    return {"events": n, "missed": missed, "false": false,
            "mean_abs_error_s": float(np.mean(errs)) if errs else None,
            "max_abs_error_s": float(np.max(errs)) if errs else None}


def _block(rows, name: str, noise: str, window: float) -> dict[str, Any]:
    pairs = {e: [(r["truth"][e], r["detected"][name][noise]["events"][e]) for row in rows for r in row["runs"]]
             for e in EVENTS}
    tot = _score([p for e in EVENTS for p in pairs[e]], window)
    tot["by_event"] = {e: _score(pairs[e], window) for e in EVENTS}
    by_kind = {}
    for kind in ("demo", "rs"):
        kp = [(r["truth"][e], r["detected"][name][noise]["events"][e]) for row in rows for r in row["runs"]
              if r["kind"] == kind for e in EVENTS]
        by_kind[kind] = _score(kp, window)
    tot["by_kind"] = by_kind
    return tot


def _stable_block(allruns, name: str, shift: float, window: float, tol: float) -> dict[str, Any]:
    """Without noise, over the reference events that are stable: those that move by no more than ``tol``
    when delta > 0 becomes delta > +-``shift`` (``truth_moves_m`` None or above ``shift``). An extra figure
    beside the overall one (the issue's target stays the overall max): how far the detector is off where the
    reference itself does not hinge on a micrometre of indentation."""
    def stable(r, e):
        m = r["truth_moves_m"][e]
        return m is None or m > shift

    pairs = [(r["truth"][e], r["detected"][name]["clean"]["events"][e]) for _, r in allruns for e in EVENTS
             if r["truth"][e] is not None and stable(r, e)]
    out = {"shift_m": shift, **_score(pairs, window)}
    # the events more than tol off (or missed): how many of them have an unstable reference
    off = [(r, e) for _, r in allruns for e in EVENTS if r["truth"][e] is not None
           and (r["detected"][name]["clean"]["events"][e] is None
                or abs(r["detected"][name]["clean"]["events"][e] - r["truth"][e]) > tol + 1e-9)]
    out["beyond_tolerance"] = len(off)
    out["beyond_tolerance_unstable"] = sum(not stable(r, e) for r, e in off)
    return out


def _oracle_block(allruns, tol: float) -> dict[str, Any]:
    """The per-run threshold oracle's scores (:func:`threshold_oracle`): over the reference events, how many
    no threshold brings within ``tol`` (and which), and the largest least error."""
    best = [(seed, r, e, r["observer_oracle_s"][e]) for seed, r in allruns for e in EVENTS
            if r["truth"][e] is not None]
    off = [{"seed": seed, "run": r["name"], "event": e, "least_error_s": v}
           for seed, r, e, v in best if v is None or v > tol + 1e-9]
    vals = [v for *_, v in best if v is not None]
    return {"thresholds": {"n": len(ORACLE_THRESHOLDS), "min_N": float(ORACLE_THRESHOLDS[0]),
                           "max_N": float(ORACLE_THRESHOLDS[-1])},
            "events": len(best), "beyond_tolerance": len(off), "never": sum(v is None for *_, v in best),
            "max_least_error_s": max(vals) if vals else None, "beyond": off}


def best_detector(detectors: dict[str, Any]) -> str:
    """Fewest missed + false events without noise, then the smallest mean error."""
    def key(n):
        d = detectors[n]
        return d["missed"] + d["false"], d["mean_abs_error_s"] if d["mean_abs_error_s"] is not None else math.inf

    return min(detectors, key=key)


def summarize(rows: list[dict], seeds: list[int], names: list[str], scenarios: list[str],
              params: Params) -> dict[str, Any]:
    window = params.detector.match_window
    seed_rows = [r for r in rows if r.get("key", "").startswith("seed ") and r["seed"] in seeds]
    out: dict[str, Any] = {"seeds": seeds, "scenarios": scenarios,
                           "noise": {"pos_std_m": params.detector.eval_noise_pos,
                                     "vel_std_mps": params.detector.eval_noise_vel},
                           "match_window_s": window, "observer_learn": params.detector.observer_learn,
                           "runs": {"demos": sum(r["kind"] == "demo" for row in seed_rows for r in row["runs"]),
                                    "rs": sum(r["kind"] == "rs" for row in seed_rows for r in row["runs"])},
                           "errors": [f"seed {r['seed']}: {r['error']}" for r in seed_rows if "error" in r],
                           "detectors": {}}
    tol = params.detector.tolerance
    out["tolerance_s"] = tol
    allruns = [(row["seed"], r) for row in seed_rows for r in row["runs"]]
    if allruns and all("truth_moves_m" in r for _, r in allruns):
        # how many reference events move by more than the tolerance when delta > 0 becomes delta > +-s
        out["truth_sensitivity"] = {f"{s * 1e6:g}um": sum(1 for _, r in allruns for e in EVENTS
                                                          if r["truth_moves_m"][e] is not None
                                                          and r["truth_moves_m"][e] <= s)
                                    for s in sorted(params.detector.truth_shifts)}
    for name in names:
        d = _block(seed_rows, name, "clean", window)
        d["noisy"] = _block(seed_rows, name, "noisy", window)
        # every event detected more than the tolerance off (or not at all) without noise
        d["beyond_tolerance"] = [
            {"seed": seed, "run": r["name"], "event": e,
             "error_s": None if r["detected"][name]["clean"]["events"][e] is None
             else r["detected"][name]["clean"]["events"][e] - r["truth"][e],
             "truth_moves_at_m": r.get("truth_moves_m", {}).get(e)}
            for seed, r in allruns for e in EVENTS if r["truth"][e] is not None
            and (r["detected"][name]["clean"]["events"][e] is None
                 or abs(r["detected"][name]["clean"]["events"][e] - r["truth"][e]) > tol + 1e-9)]
        if allruns and all("truth_moves_m" in r for _, r in allruns):
            d["stable_reference"] = _stable_block(allruns, name, min(params.detector.truth_shifts), window, tol)
        if name == "observer" and allruns and all("observer_oracle_s" in r for _, r in allruns):
            d["threshold_oracle"] = _oracle_block(allruns, tol)
        out["detectors"][name] = d
    out["best"] = best_detector(out["detectors"]) if names else None
    for key in ("jerk_bounds", "observer_thresholds"):
        jb = [row[key] for row in seed_rows if key in row]
        if jb:
            out[key] = {k: {"ee_max": max(b[k][0] for b in jb), "corner_max": max(b[k][1] for b in jb),
                            "ee_min": min(b[k][0] for b in jb), "corner_min": min(b[k][1] for b in jb)}
                        for k in ("clean", "noisy")}
    online = [r for r in rows if r.get("key") == "online"]
    out["online"] = online[-1] if online else None
    if out["online"]:
        o = out["online"]
        o["success"] = {noise: sum(v[noise]["success"] for v in o["runs"].values()) / len(o["runs"])
                        for noise in ("clean", "noisy")}
    return out


def plot(res: dict[str, Any], path) -> Path:
    """Mean and max abs timing error per event type and detector, without and with noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from impact_lfd import figstyle  # the project's style and PNG settings, before the figure is made
    from impact_lfd.registry import DETECTORS

    names = list(res["detectors"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    x = np.arange(len(EVENTS))
    w = 0.8 / max(1, len(names))
    for ax, noise in zip(axes, ("clean", "noisy"), strict=True):
        for i, n in enumerate(names):
            d = res["detectors"][n] if noise == "clean" else res["detectors"][n]["noisy"]
            be = d["by_event"]
            mean = [(be[e]["mean_abs_error_s"] or np.nan) * 1e3 for e in EVENTS]
            mx = [(be[e]["max_abs_error_s"] or np.nan) * 1e3 for e in EVENTS]
            color = DETECTORS.entry(n).style.get("color", f"C{i}")
            ax.bar(x + (i - (len(names) - 1) / 2) * w, mx, w, color=color, alpha=0.35)
            ax.bar(x + (i - (len(names) - 1) / 2) * w, mean, w, color=color,
                   label=f"{n} (missed {d['missed']}, false {d['false']})")
        ax.axhline(3, color="k", lw=0.8, ls="--", label="mean target, 3 ms")
        ax.axhline(10, color="k", lw=0.8, ls=":", label="max target, 10 ms")
        ax.set_xticks(x, [e.replace("_", "\n") for e in EVENTS])
        ax.set_yscale("log")
        ax.set_title(f"{'no sensor noise' if noise == 'clean' else 'sensor noise'} "
                     f"(solid: mean, light: max |error|)", fontsize=9)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2)  # below: the bars stay clear
    axes[0].set_ylabel("timing error vs contact-derived event [ms]")
    fig.suptitle(f"impact detection without contact sensing, seeds {res['seeds'][0]}..{res['seeds'][-1]}")
    fig.tight_layout()
    path = Path(path)
    figstyle.save(fig, path.parent, path.name)
    plt.close(fig)
    return path


def detect_eval(out_dir, seeds: list[int], params: Params | None = None, workers: int = 2,
                scenarios: list[str] | None = None, names: list[str] | None = None, online: bool = True,
                progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the evaluation into ``out_dir``; returns ``detect.json``'s content."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    from impact_lfd.detectors import kinematic_names
    from impact_lfd.execution import SCENARIOS
    from impact_lfd.io import write_json
    from impact_lfd.pipeline import make_pool

    params = params or Params()
    names = list(names or kinematic_names())
    scenarios = list(scenarios or SCENARIOS)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _check_config(out, params)
    rows_path = out / "detect.jsonl"
    rows = [json.loads(line) for line in rows_path.read_text().splitlines() if line.strip()] \
        if rows_path.exists() else []
    done = {r["key"] for r in rows}
    todo = [s for s in seeds if f"seed {s}" not in done]
    with rows_path.open("a") as f:
        def _write(row):
            f.write(json.dumps(row) + "\n")
            f.flush()
            rows.append(row)

        if todo:
            with make_pool(workers) as pool:
                futs = [pool.submit(seed_job, s, params.to_dict(), scenarios, names) for s in todo]
                for fut in tqdm(as_completed(futs), total=len(futs), desc="detect-eval", unit="seed",
                                disable=not progress):
                    _write(fut.result())
        res = summarize(rows, seeds, names, scenarios, params)
        if online and DEFAULT_SEED in seeds and res["best"] is not None and "online" not in done:
            if progress:
                print(f"  detect-eval: RS driven online by {res['best']!r}, seed {DEFAULT_SEED}", flush=True)
            _write(online_job(DEFAULT_SEED, params.to_dict(), scenarios, res["best"]))
    res = summarize(rows, seeds, names, scenarios, params)
    write_json(out / "detect.json", res)
    plot(res, out / "detect.png")
    return res


def _check_config(out: Path, params: Params) -> None:
    """``DIR/detect_config.json`` holds the parameters of the rows in ``DIR``: a rerun (which resumes them)
    must use the same ones."""
    from impact_lfd.errors import InputError
    from impact_lfd.io import write_json

    p = out / "detect_config.json"
    cfg = {"params": params.to_dict()}
    if p.exists():
        old = json.loads(p.read_text())
        if old != json.loads(json.dumps(cfg)):
            raise InputError(f"{out} holds a detect-eval run with other parameters (detect_config.json); choose "
                             "another --out, or rerun with the same --params/--set to resume it")
    elif (out / "detect.jsonl").exists():
        raise InputError(f"{out} holds detect-eval rows without a detect_config.json (an older run); choose "
                         "another --out")
    else:
        write_json(p, cfg)


__all__ = ["best_detector", "contact_events", "detect_eval", "make_detector", "noisy_params", "plot", "summarize",
           "threshold_oracle", "truth_moves"]
