"""``impact-lfd ablate``: what each departure from the thesis costs and whether it is needed.

For every departure (a registered :class:`Departure`), every value of its grid
and every seed, with all other settings at their defaults, the job generates
that seed's demonstrations, learns the model and runs RS in every scenario that
``reproduce`` runs. ``DIR/ablation.json``::

    {"seeds": [...], "scenarios": [...], "departures": {NAME: {
        "unit": ..., "values": [...], "chosen": <the Params default>,
        "demo_success": {VALUE: rate}, "rs_success": {VALUE: rate},
        "first_impact_phase_s": {VALUE: [median, max]},     # first contact -> grasp_complete, RS runs
        "peak_input_N": {VALUE: [median, max]},             # max |u| per RS run
        "failures": {VALUE: ["seed S scenario: reason", ...]}}}}

``ablate(..., task="dual_panda")`` (``impact-lfd ablate --task dual_panda``) runs the same machinery on
that task's departures (:mod:`impact_lfd.dual_panda.ablation`; an :class:`AblationTask` says what a task
brings: departures, job, parameters, scenarios and the per-run numbers, which replace
``first_impact_phase_s`` / ``peak_input_N`` above); its ``ablation.json`` adds ``"task"``.

Rows are written to ``DIR/ablation.jsonl`` as the jobs finish (flushed and fsynced,
:mod:`impact_lfd.rows`), and a rerun of the same command skips the (departure,
value, seed) jobs already there, so nothing is lost when a run stops halfway.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import ImpactLfdError, InputError
from impact_lfd.params import Params


@dataclass(frozen=True)
class Departure:
    """One departure from the thesis model and the grid it is ablated over.

    Attributes:
        name: its key in ``ablation.json``.
        unit: the unit of its values.
        values: the grid (JSON-able; labels for composite values).
        apply: (params, value) -> params with that value set.
        current: params -> the value the defaults use (``chosen``).
        doc: what it is.
    """

    name: str
    unit: str
    values: tuple
    apply: Callable[[Params, Any], Params]
    current: Callable[[Params], Any]
    doc: str = ""


def _departure(field: str) -> tuple[Callable, Callable]:
    def apply(p: Params, v) -> Params:
        return p.replace(departures=p.departures.replace(**{field: float(v)}))

    def current(p: Params):
        return getattr(p.departures, field)

    return apply, current


def _loop_point(p: Params, v: str) -> Params:
    return p.replace(departures=p.departures.replace(loop_point=str(v)))


def _extension(p: Params, label: str) -> Params:
    """``"t_fw0,t_fw1"`` or ``"t_fw0,t_fw1;Z0,Z1"`` -> ProMP extension instants (and basis counts)."""
    part = label.split(";")
    t_fw = tuple(float(x) for x in part[0].split(","))
    kw: dict[str, Any] = {"t_fw": t_fw}
    if len(part) > 1:
        kw["Z"] = tuple(int(x) for x in part[1].split(","))
    return p.replace(promp=p.promp.replace(**kw))


def _extension_label(p: Params) -> str:
    return ",".join(f"{x:g}" for x in p.promp.t_fw) + ";" + ",".join(str(z) for z in p.promp.Z)


DEPARTURES: dict[str, Departure] = {}


def register(d: Departure) -> Departure:
    DEPARTURES[d.name] = d
    return d


register(Departure("ee_damping", "N s/m", (0.0, 25.0, 50.0, 75.0, 100.0), *_departure("ee_joint_damping"),
                   doc="viscous damping on the end-effector slides, compensated in the QPs"))
register(Departure("corner_damping", "N s/m", (0.0, 10.0, 25.0), *_departure("ground_damping"),
                   doc="extra linear damping of each box-corner contact with floor or shelf"))
register(Departure("baumgarte_kd", "1/s", (0.0, 25.0, 75.0), *_departure("loop_baumgarte_kd"),
                   doc="Baumgarte velocity term on the kinematic loops (4-19)"))
register(Departure("loop_point", "", ("grasp", "current"), _loop_point, lambda p: p.departures.loop_point,
                   doc="the box-fixed point of the kinematic loops (4-19): fixed at the grasp (as written) or the "
                       "current one"))
register(Departure("extension_instants", "s (t_fw of modes 0, 1; Z of modes 0, 1)",
                   ("0.5,2;50,200", "0.6,2.2;50,200", "0.6,2.2;57,220"), _extension, _extension_label,
                   doc="the instants t_fw the ProMPs extend to; with Z scaled to keep the thesis's basis spacing"))


def parse_seeds(text: str) -> list[int]:
    """``"A..B"`` (inclusive) or ``"A"`` -> the seeds; one clear error otherwise."""
    try:
        if ".." in text:
            a, b = (int(x) for x in text.split("..", 1))
        else:
            a = b = int(text)
    except ValueError:
        raise InputError(f"--seeds {text!r}: give a range A..B of non-negative integers, e.g. 0..19") from None
    if a < 0 or b < a:
        raise InputError(f"--seeds {text!r} is an empty range; give A..B with 0 <= A <= B, e.g. 0..19")
    return list(range(a, b + 1))


def check_departures(names: Sequence[str] | None, task: str = "planar") -> list[str]:
    deps = ablation_task(task).departures
    names = list(deps) if not names else list(names)
    bad = [n for n in names if n not in deps]
    if bad:
        what = "" if task == "planar" else f" of the {task} task"
        raise InputError(f"unknown departure(s) {', '.join(map(repr, bad))}; valid departures{what}: "
                         f"{', '.join(deps)}")
    return names


def _job(name: str, value, seed: int, params_dict: dict, scenarios: Sequence[str]) -> dict[str, Any]:
    """Worker: the demonstrations, the learning and RS in every scenario for one (departure, value, seed)."""
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import learn

    params = DEPARTURES[name].apply(Params.from_dict(params_dict), value)
    row: dict[str, Any] = {"departure": name, "value": value, "seed": seed, "demo_success": [], "rs": {}}
    try:
        logs = generate_demos(5, seed, params, "mujoco", progress=False)
        row["demo_success"] = [bool(lg.success) for lg in logs]
        model = learn(logs, params, provenance={"task": task_statistics(logs, params)})
    except ImpactLfdError as e:
        row["error"] = f"{type(e).__name__}: {e}"
        return row
    for sc in scenarios:
        try:
            log, m = run_execution(model, sc, "rs", "mujoco", params)
        except ImpactLfdError as e:
            row["rs"][sc] = {"success": False, "failure": f"{type(e).__name__}: {e}"}
            continue
        ev = m["events"]
        phase = (ev["grasp_complete"] - ev["first_ee_contact"]
                 if ev.get("grasp_complete") is not None and ev.get("first_ee_contact") is not None else None)
        row["rs"][sc] = {"success": m["success"], "failure": m["failure"], "first_impact_phase_s": phase,
                         "peak_input_N": float(np.abs(log.u).max()),
                         "min_normal_force_after_ramp_N": m["min_normal_force_N_mode1_after_ramp"]}
    return row


def _key(row) -> tuple:
    return row["departure"], json.dumps(row["value"]), row["seed"]


def summarize(rows: list[dict[str, Any]], seeds: list[int], names: list[str], scenarios: list[str],
              params, task: str = "planar") -> dict[str, Any]:
    """The ``ablation.json`` of the given rows (see the module docstring)."""
    at = ablation_task(task)
    out: dict[str, Any] = {"seeds": seeds, "scenarios": scenarios, "departures": {}}
    if task != "planar":                     # a planar ablation.json is as before
        out["task"] = task
    for name in names:
        d = at.departures[name]
        entry: dict[str, Any] = {"unit": d.unit, "doc": d.doc, "values": list(d.values),
                                 "chosen": d.current(params), "demo_success": {}, "rs_success": {},
                                 **{key: {} for key in (*at.metrics, *at.floor_metrics)}, "failures": {},
                                 "runs": {}}
        for v in d.values:
            k = str(v)
            mine = [r for r in rows if r["departure"] == name and r["value"] == v and r["seed"] in seeds]
            demos = [s for r in mine for s in r["demo_success"]]
            rs = [(r["seed"], sc, x) for r in mine for sc, x in r["rs"].items()]
            entry["runs"][k] = {"seeds": len(mine), "demos": len(demos), "rs": len(rs)}
            entry["demo_success"][k] = (sum(demos) / len(demos)) if demos else None
            entry["rs_success"][k] = (sum(x["success"] for *_, x in rs) / len(rs)) if rs else None
            for key in at.metrics:
                vals = [x[key] for *_, x in rs if x.get(key) is not None and math.isfinite(x[key])]
                entry[key][k] = [float(np.median(vals)), float(np.max(vals))] if vals else None
            for key in at.floor_metrics:
                vals = [x[key] for *_, x in rs if x.get(key) is not None and math.isfinite(x[key])]
                entry[key][k] = [float(np.median(vals)), float(np.min(vals))] if vals else None
            entry["failures"][k] = ([f"seed {r['seed']}: {r['error']}" for r in mine if "error" in r]
                                    + [f"seed {s} {sc}: {x['failure']}" for s, sc, x in rs if not x["success"]])
        out["departures"][name] = entry
    return out


def ablate(out_dir, seeds: list[int], names: Sequence[str] | None = None, params=None,
           workers: int = 2, scenarios: Sequence[str] | None = None, progress: bool = True,
           task: str = "planar") -> dict[str, Any]:
    """Run (or resume) the ablation of ``task`` (:data:`ABLATION_TASKS`) into ``out_dir``; returns
    ``ablation.json``'s content."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    from impact_lfd.io import write_json
    from impact_lfd.pipeline import make_pool
    from impact_lfd.rows import RowWriter, read_rows

    at = ablation_task(task)
    DEPARTURES = at.departures  # noqa: N806  (this task's registry)
    params = params or at.params()
    names = check_departures(names, task)
    scenarios = list(scenarios or at.scenarios())
    bad = [sc for sc in scenarios if sc not in at.scenarios()]
    if bad:
        raise InputError(f"unknown {task} scenario(s) {', '.join(map(repr, bad))}; valid: "
                         f"{', '.join(at.scenarios())}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "ablation.jsonl"
    rows = read_rows(rows_path)
    done = {_key(r) for r in rows}
    todo = [(n, v, s) for n in names for v in DEPARTURES[n].values for s in seeds
            if (n, json.dumps(v), s) not in done]
    # every departure at its default value is the same run (the defaults): run each distinct
    # (parameters, seed) once and file its row under every (departure, value) that asks for it
    def config(n, v, s) -> str:
        return json.dumps([at.to_dict(DEPARTURES[n].apply(params, v)), s], sort_keys=True)

    have = {config(r["departure"], r["value"], r["seed"]): r for r in rows if r["departure"] in DEPARTURES}
    groups: dict[str, list[tuple]] = {}
    for job in todo:
        groups.setdefault(config(*job), []).append(job)
    if groups:
        with make_pool(workers) as pool, RowWriter(rows_path) as f:
            def file(row, jobs):
                for n, v, s in jobs:
                    r = dict(row, departure=n, value=v, seed=s)
                    if (n, v) != (row["departure"], row["value"]):
                        r["same_run_as"] = [row["departure"], row["value"]]
                    f.write(r)
                    rows.append(r)

            futs = {}
            for key, jobs in groups.items():
                if key in have:                        # resumed: the same run is already recorded
                    file(have[key], jobs)
                else:
                    futs[pool.submit(at.job, *jobs[0], at.to_dict(params), scenarios)] = jobs
            for fut in tqdm(as_completed(futs), total=len(futs), desc="ablation", unit="job",
                            disable=not progress):
                jobs = futs[fut]
                file(fut.result(), jobs)
    res = summarize(rows, seeds, names, scenarios, params, task)
    write_json(out / "ablation.json", res)
    plot_ablation(res, out / "ablation.png")
    return res


@dataclass(frozen=True)
class AblationTask:
    """What :func:`ablate` needs of a task.

    Attributes:
        name: the task (``planar``, ``dual_panda``).
        departures: its registry of :class:`Departure`.
        job: the worker, a top-level function (departure, value, seed, params dict, scenarios) -> row with
            ``demo_success`` (list of bool), ``rs`` ({scenario: {success, failure, METRIC...}}), maybe ``error``.
        params: () -> the default parameters; to_dict: params -> a JSON-able dict (what a job receives).
        scenarios: () -> the scenarios RS runs in (default all of them).
        metrics: the per-RS-run numbers summarized as [median, max] per value.
        floor_metrics: the per-RS-run numbers summarized as [median, min] per value (a floor that matters,
            such as the lifting normal force against lambda_N^min).
    """

    name: str
    departures: dict[str, Departure]
    job: Callable[..., dict[str, Any]]
    params: Callable[[], Any]
    to_dict: Callable[[Any], dict]
    scenarios: Callable[[], list[str]]
    metrics: tuple[str, ...]
    floor_metrics: tuple[str, ...] = ()


def _planar_scenarios() -> list[str]:
    from impact_lfd.execution import SCENARIOS

    return list(SCENARIOS)


def _planar_job(*args) -> dict[str, Any]:
    """The planar worker, :func:`_job` looked up when the job runs (a test may replace it)."""
    return _job(*args)


#: the planar task's (as every task module holds its ``ABLATION_TASK``)
ABLATION_TASK = AblationTask("planar", DEPARTURES, _planar_job, Params, lambda p: p.to_dict(), _planar_scenarios,
                             ("first_impact_phase_s", "peak_input_N"), ("min_normal_force_after_ramp_N",))
#: the tasks ``ablate`` runs -> the module holding its :class:`AblationTask` as ``ABLATION_TASK``
ABLATION_TASKS = {"planar": __name__, "dual_panda": "impact_lfd.dual_panda.ablation"}


def ablation_task(name: str) -> AblationTask:
    """The :class:`AblationTask` of ``name`` (:data:`ABLATION_TASKS`)."""
    from impact_lfd.registry import task_part

    return task_part(ABLATION_TASKS, name, "ABLATION_TASK", "the ablation runs")


def load_ablation(path) -> dict[str, Any]:
    """An ``ablation.json`` written by :func:`ablate` (or its directory), checked; one clear error otherwise.

    Raises:
        InputError: the file is missing, is not JSON, or lacks ``seeds``/``scenarios``/``departures``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "ablation.json"
    hint = "write one with `impact-lfd ablate [--task dual_panda] --seeds 0..19 --out DIR` and pass DIR/ablation.json"
    try:
        a = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(f"--ablation {str(path)!r}: no such file; {hint}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"--ablation {str(path)!r} is not a readable JSON file ({type(e).__name__}); {hint}") \
            from None
    missing = [k for k in ("seeds", "scenarios", "departures") if not isinstance(a, dict) or k not in a]
    if missing or not isinstance(a.get("departures"), dict):
        what = ", ".join(missing) or "'departures' as a mapping"
        raise InputError(f"--ablation {str(path)!r} is not an ablation.json (missing {what}); {hint}")
    for name, e in a["departures"].items():
        need = [k for k in ("values", "chosen", "demo_success", "rs_success") if k not in e]
        if need:
            raise InputError(f"--ablation {str(path)!r}: departure {name!r} lacks {', '.join(need)}; {hint}")
    return a


def chosen_mismatch(res: dict[str, Any], params: Params, departures: dict[str, Departure] | None = None
                    ) -> dict[str, Any]:
    """Departures whose ``chosen`` value in an ablation differs from ``params``'s: {name: [ablation's, run's]}
    (``departures``: the task's grid definitions, default the planar :data:`DEPARTURES`)."""
    departures = DEPARTURES if departures is None else departures
    out = {}
    for name, e in res["departures"].items():
        if name in departures:
            mine = departures[name].current(params)
            if mine != e["chosen"]:
                out[name] = [e["chosen"], mine]
    return out


def value_label(name: str, value) -> str:
    """A grid value in words: the extension instants' ``"t_fw0,t_fw1;Z0,Z1"`` as ``t_fw = (...) s, Z = (...)``."""
    if name == "extension_instants" and isinstance(value, str) and ";" in value:
        t, z = value.split(";", 1)
        return f"t_fw = ({t.replace(',', ', ')}) s, Z = ({z.replace(',', ', ')})"
    return str(value)


def plot_ablation(res: dict[str, Any], path) -> Path:
    """One panel per departure: RS success and demonstration success against the value, the first impact
    phase (median) on a second axis; the default marked."""
    from impact_lfd import figstyle

    names = list(res["departures"])
    fig, axes = figstyle.new(len(names), 1, size=(9.0, 2.3 * len(names)), sharex=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        e = res["departures"][name]
        labels = [value_label(name, v) + (" (default)" if v == e["chosen"] else "") for v in e["values"]]
        x = np.arange(len(labels))
        rs = [100 * (e["rs_success"].get(str(v)) or 0.0) for v in e["values"]]
        demo = [100 * (e["demo_success"].get(str(v)) or 0.0) for v in e["values"]]
        ax.bar(x - 0.2, demo, width=0.4, label="demonstrations ok [%]", color="0.6")
        ax.bar(x + 0.2, rs, width=0.4, label="RS runs ok [%]", color="C0")
        ax.set_ylim(0, 105)
        ax.set_xticks(x, labels, fontsize=7)
        unit = f" [{e['unit']}]" if e["unit"] else ""
        ax.set_title(f"{name.replace('_', ' ')}{unit}: {e.get('doc', '')}", fontsize=8)
        ax.set_ylabel("success [%]")
        ph = [e["first_impact_phase_s"].get(str(v)) for v in e["values"]]
        ax2 = ax.twinx()
        ax2.plot(x, [np.nan if p is None else 1e3 * p[0] for p in ph], "o-", color="C3",
                 label="first impact phase, median [ms]")
        ax2.set_ylabel("first impact\nphase [ms]", color="C3")
        if ax is axes[0, 0]:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    fig.suptitle(f"Each departure over its grid, seeds {res['seeds'][0]}–{res['seeds'][-1]}, the others at "
                 "their defaults")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return figstyle.save(fig, path.parent, path.name)


def replace_grid(name: str, values: tuple) -> Departure:
    """The registered departure ``name`` with another grid."""
    from dataclasses import replace

    return replace(DEPARTURES[check_departures([name])[0]], values=tuple(values))


def replace_value(p: Params, name: str, value) -> Params:
    """``p`` with departure ``name`` set to ``value`` (for callers outside the ablation)."""
    return DEPARTURES[check_departures([name])[0]].apply(p, value)


__all__ = ["DEPARTURES", "Departure", "AblationTask", "ablation_task", "ABLATION_TASKS", "ablate",
           "check_departures", "parse_seeds", "register", "replace_grid", "summarize"]
