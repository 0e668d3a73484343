"""``impact-lfd demos|learn|execute|reproduce --task dual_panda``: the dual-Panda task on the command line.

Files (written with :func:`impact_lfd.io.save_npz`, a JSON header with the provenance):

* demonstrations (``kind = "dual_panda_demos"``): per demonstration k the arrays ``d{k}_t``, ``_q``,
  ``_qd``, ``_u``, ``_mode``, ``_wrench``, ``_support``, ``_edges``, ``_depth``; the header holds the parameters,
  the seed and each demonstration's events, success and reason;
* a learned model (``kind = "dual_panda_model"``): the free-motion, lifting and time-indexed ProMPs
  (:meth:`impact_lfd.promp.ProMP.to_arrays`), the demonstrations' event times and mean final box
  position; the header holds the parameters;
* an execution (``kind = "dual_panda_execution"``): t, q, qd, u, mode, wrench, support, edges, depth, error;
  its metrics in a ``.json`` beside it.

``execute --scenario`` takes every scenario of this task by its name (``plates_reversed``,
``corners_reversed``, ...), and the planar ``reversed`` (the box corners land in the reversed order) as
this task's ``corners_reversed``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from impact_lfd.dual_panda import params as P
from impact_lfd.errors import DataFileError, InputError

__all__ = ["run", "params_to_dict", "params_from_dict", "save_demos", "load_demos", "save_model", "load_model"]

_DEMOS, _MODEL, _EXEC = "dual_panda_demos", "dual_panda_model", "dual_panda_execution"
_ARRAYS = ("t", "q", "qd", "u", "mode", "wrench", "support", "edges", "depth")
#: the scenario names this task runs from the command line -> this task's scenario: every scenario of
#: :data:`impact_lfd.dual_panda.scenarios.SCENARIOS` by its name, and the planar ``reversed`` (the box
#: corners land in the reversed order) as ``corners_reversed``
CLI_SCENARIOS = {"nominal": "nominal", "offset": "offset", "disturbed": "disturbed",
                 "impact_timing_early": "impact_timing_early", "impact_timing_late": "impact_timing_late",
                 "reversed": "corners_reversed", "plates_reversed": "plates_reversed",
                 "corners_reversed": "corners_reversed"}


def params_to_dict(p: P.DualPandaParams) -> dict:
    return dataclasses.asdict(p)


def params_from_dict(d: dict) -> P.DualPandaParams:
    """The inverse of :func:`params_to_dict` (lists back to tuples)."""
    parts = {}
    for f in dataclasses.fields(P.DualPandaParams):
        cls = {"scene": P.SceneParams, "contact": P.ContactParams, "sim": P.PandaSimParams,
               "controller": P.PandaControllerParams, "script": P.ScriptParams, "learn": P.PandaLearnParams}[f.name]
        sub = d.get(f.name, {})
        parts[f.name] = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in sub.items()})
    return P.DualPandaParams(**parts)


def save_demos(path: Path, runs, params, seed: int) -> Path:
    from impact_lfd.io import save_npz

    arrays = {}
    for k, r in enumerate(runs):
        for name in _ARRAYS:
            arrays[f"d{k}_{name}"] = getattr(r, {"edges": "shelf_edges"}.get(name, name))
    header = {"params": params_to_dict(params), "seed": seed, "n": len(runs),
              "demos": [{"events": r.events, "success": bool(r.success), "reason": r.reason} for r in runs]}
    return save_npz(path, arrays, kind=_DEMOS, schema_version=1, header=header)


def load_demos(path):
    from impact_lfd.dual_panda.scripted import ScriptedRun
    from impact_lfd.io import load_npz

    arrays, header = load_npz(path, kind=_DEMOS, schema_version=1)
    params = params_from_dict(header["params"])
    runs = []
    try:
        for k, info in enumerate(header["demos"]):
            a = {n: arrays[f"d{k}_{n}"] for n in _ARRAYS}
            ev = {e: (math.nan if v is None else float(v)) for e, v in info["events"].items()}
            r = ScriptedRun(a["t"], a["q"], a["qd"], a["u"], a["mode"], a["wrench"], np.zeros(len(a["t"])),
                            ev["first_plate_contact"], ev["grasp_complete"], a["support"], a["edges"], ev)
            r.success, r.reason, r.depth = bool(info["success"]), info["reason"], a["depth"]
            runs.append(r)
    except KeyError as e:
        raise DataFileError(path, f"incomplete dual_panda demonstrations (missing {e})") from None
    return runs, params


def save_model(path: Path, learned, params) -> Path:
    from impact_lfd.io import save_npz

    arrays, info = {}, {}
    for name in ("free", "lift", "classical"):
        a, i = getattr(learned, name).to_arrays(name + "_")
        arrays.update(a)
        info[name] = i
    arrays.update(t_impact=learned.t_impact, t_grasp=learned.t_grasp, t_shelf=learned.t_shelf,
                  final_box_mean=learned.final_box_mean)
    header = {"params": params_to_dict(params), "promps": info, "duration": learned.duration,
              "events_mean": learned.events_mean}
    return save_npz(path, arrays, kind=_MODEL, schema_version=1, header=header)


def load_model(path):
    from impact_lfd.dual_panda.learning import LearnedPanda
    from impact_lfd.io import load_npz
    from impact_lfd.promp import ProMP

    arrays, h = load_npz(path, kind=_MODEL, schema_version=1)
    try:
        pm = {n: ProMP.from_arrays(arrays, h["promps"][n], n + "_") for n in ("free", "lift", "classical")}
        learned = LearnedPanda(pm["free"], pm["lift"], arrays["t_impact"], arrays["t_grasp"], float(h["duration"]),
                               pm["classical"], arrays["t_shelf"], arrays["final_box_mean"], h["events_mean"])
    except KeyError as e:
        raise DataFileError(path, f"incomplete dual_panda model (missing {e})") from None
    return learned, params_from_dict(h["params"])


def _demos(args) -> int:
    from impact_lfd.dual_panda.learning import noisy_params
    from impact_lfd.dual_panda.scripted import run_scripted
    from impact_lfd.io import check_output_file

    if getattr(args, "plant", "mujoco") not in (None, "mujoco"):
        raise InputError(f"--task dual_panda runs on the MuJoCo plant only; drop --plant {args.plant}")
    out = check_output_file(args.out, suffix=".npz", force=args.force)
    params = _resolved(P.DualPandaParams(), args)
    if args.solver is not None:
        params = params.replace(controller=params.controller.replace(qp_solver=args.solver))
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    runs = []
    for k in range(args.n):
        r = run_scripted(noisy_params(params, rng))
        ev = " ".join(f"{e}={v:.3f}" for e, v in r.events.items() if math.isfinite(v))
        print(f"demo {k}: {'ok' if r.success else 'FAIL (' + str(r.reason) + ')'} {ev}", flush=True)
        runs.append(r)
    save_demos(out, runs, params, args.seed)
    n_ok = sum(r.success for r in runs)
    print(f"{n_ok}/{len(runs)} succeeded; wrote {out} ({time.perf_counter() - t0:.1f} s)")
    return 0 if n_ok == len(runs) else 1


def _learn(args) -> int:
    from impact_lfd.dual_panda.learning import learn
    from impact_lfd.errors import LearningError
    from impact_lfd.io import check_output_file

    out = check_output_file(args.out, suffix=".npz", force=args.force)
    runs, params = load_demos(args.demos)
    params = _resolved(params, args)
    bad = [k for k, r in enumerate(runs) if not r.success]
    if bad:
        raise LearningError(f"{args.demos}: demonstration(s) {bad} failed; learn from successful ones only")
    learned = learn(runs, params)
    save_model(out, learned, params)
    print(f"learned from {len(runs)} demonstrations: free-motion ProMP on [{learned.free.t_bw:.3f}, "
          f"{learned.free.t_fw:.3f}] s, lifting on [{learned.lift.t_bw:.3f}, {learned.lift.t_fw:.3f}] s; wrote {out}")
    return 0


def _execute(args) -> int:
    from impact_lfd.dual_panda.learning import run_scenario
    from impact_lfd.io import check_output_file, save_npz, write_json

    if args.scenario not in CLI_SCENARIOS:
        raise InputError(f"scenario {args.scenario!r} does not exist in the dual_panda task; valid scenarios: "
                         f"{', '.join(CLI_SCENARIOS)}")
    out = check_output_file(args.out, suffix=".npz", force=args.force)
    learned, params = load_model(args.model)
    params = _resolved(params, args)
    t0 = time.perf_counter()
    r = run_scenario(params, learned, CLI_SCENARIOS[args.scenario], args.controller, args.solver)
    arrays = {n: getattr(r, {"edges": "shelf_edges"}.get(n, n)) for n in _ARRAYS}
    arrays["error"] = r.error
    save_npz(out, arrays, kind=_EXEC, schema_version=1,
             header={"model": str(args.model), "scenario": args.scenario, "controller": args.controller,
                     "params": params_to_dict(params)})
    m = dict(r.metrics, success=bool(r.success), reason=r.reason)
    js = out.with_suffix(".json")
    write_json(js, m)
    ev = " ".join(f"{e}={v:.3f}" if math.isfinite(v) else f"{e}=--" for e, v in r.events.items())
    print(f"{args.scenario} / {args.controller}: {'ok' if r.success else 'FAIL'} {ev}")
    if not r.success:
        print(f"  failure: {r.reason}")
    print(f"  peak torque rate {m['peak_torque_rate_Nm_per_ms']:.2f} N m/ms; wrote {out} and {js} "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0 if r.success else (3 if r.failure else 1)


#: the planar ``reproduce`` options this task has no use for, and their defaults
_PLANAR_ONLY = {"variant": "stabilized", "detector": "contact", "sensor_noise": None, "ref_acceleration": None}


def _resolved(params: P.DualPandaParams, args) -> P.DualPandaParams:
    """``params`` with the line's ``--params FILE.toml`` and ``--set group.key=value`` (the groups of
    :class:`~impact_lfd.dual_panda.params.DualPandaParams`: scene, contact, sim, controller, script, learn)."""
    from impact_lfd.config import resolve_params

    return resolve_params(params, getattr(args, "params", None), getattr(args, "set", None))


def _reproduce(args) -> int:
    """``reproduce --task dual_panda`` (:func:`impact_lfd.dual_panda.reproduce.reproduce`)."""
    from impact_lfd.dual_panda.reproduce import reproduce

    given = [k for k, v in _PLANAR_ONLY.items() if getattr(args, k, v) != v]
    if given:
        raise InputError(f"--{given[0].replace('_', '-')} is a planar-task option; reproduce --task dual_panda "
                         "takes --out, --seed, --params, --set, --ablation, --sweep, --no-video and --force")
    ablation = sweep = None
    if getattr(args, "ablation", None):
        from impact_lfd.ablation import load_ablation

        ablation = load_ablation(args.ablation)
    if getattr(args, "sweep", None):
        from impact_lfd.sweep import load_sweep_dir

        sweep = load_sweep_dir(args.sweep, family="dual_panda")
    s = reproduce(args.out, seed=args.seed, params=_resolved(P.DualPandaParams(), args), video=not args.no_video,
                  force=args.force, progress=True, ablation=ablation, sweep=sweep)
    for sc, d in (s.get("executions") or {}).items():
        print(f"{sc:>20s}: " + ", ".join(f"{c} {'ok' if m.get('success') else 'FAIL'}" for c, m in d.items()))
    for c, h in (s.get("headline") or {}).items():
        print(f"{c}: {h['success']}/{h['runs']} placed")
    print(f"wrote {Path(args.out) / 'summary.json'} and {Path(args.out) / 'report.md'} "
          f"({s['wall_time_s']['total']:.1f} s)")
    if s.get("stages_failed"):
        import sys

        print(f"impact-lfd: stage(s) failed: {', '.join(s['stages_failed'])}; see summary.json", file=sys.stderr)
        return 1
    return 0


def run(args) -> int:
    """Dispatch ``demos`` / ``learn`` / ``execute`` / ``reproduce`` with ``--task dual_panda``."""
    return {"demos": _demos, "learn": _learn, "execute": _execute, "reproduce": _reproduce}[args.command](args)
