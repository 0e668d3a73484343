"""``impact-lfd reproduce --task dual_panda``: demonstrations, learning, every execution, figures, report, videos.

:func:`reproduce` runs every stage of the dual-Panda task into one output directory::

    DIR/demos.npz                      the noisy scripted demonstrations (:func:`commands.save_demos`)
    DIR/model.npz                      the learned model (:func:`commands.save_model`)
    DIR/runs/<scenario>_<controller>.npz (+ .json)   every execution log and its metrics
    DIR/figures/*.png                  the figures (:mod:`impact_lfd.dual_panda.figures`)
    DIR/report.md, DIR/report.html     the report (:mod:`impact_lfd.dual_panda.report`)
    DIR/videos/*.mp4                   unless ``video=False`` (:mod:`impact_lfd.dual_panda.video`)
    DIR/summary.json                   every number, written after each stage ("complete": false/true)

The executions: ``rs``, ``classical_interim`` and the textbook ``classical`` in every scenario of
:data:`impact_lfd.dual_panda.scenarios.SCENARIOS`, with the task's parameters (the torque-rate limit
on), and :data:`EXTRA_RUNS`: the textbook ``classical`` on the nominal scenario with the torque-rate
limit off (with it on, its lifting QP is infeasible at the switch to the box task; the figures and the
side-by-side video show it without the limit where it fails with it). The executions run in a pool of
``workers`` spawned processes (:func:`impact_lfd.pipeline.make_pool`); the demonstrations and the
learning run in this process. A failed stage is recorded in ``summary["stages_failed"]`` and the run
goes on (the demonstrations and the learning are fatal: nothing after them can run).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.dual_panda import params as P
from impact_lfd.errors import ImpactLfdError

__all__ = ["reproduce", "MARKER", "RUN_OUTPUTS", "EXEC_KEYS", "EXTRA_RUNS", "execution_metrics", "load_run",
           "run_name"]

MARKER = "summary.json"
#: what a previous run leaves in DIR (removed with ``force``)
RUN_OUTPUTS = ("demos.npz", "model.npz", "runs", "figures", "videos", "report.md", "report.html", MARKER)
#: per execution, the metrics the summary keeps (those of ``scripts/dual_panda_results.py``)
EXEC_KEYS = ("success", "reason", "failure", "first_plate", "plate_contact_times", "first_edge",
             "edge_contact_times", "events", "min_normal_force_after_ramp_N", "slip_mm",
             "peak_torque_rate_Nm_per_ms", "peak_torque_rate_at_switches_Nm_per_ms", "peak_torque_at_switches_Nm",
             "peak_position_error_near_impacts_m", "peak_velocity_error_near_impacts_mps", "place_dx_mm",
             "place_bottom_mm", "placement_error_mm", "impact_peak_normal_force_N", "shelf_peak_force_N",
             "lift_mm", "tilt_deg", "t_placed", "scenario_description")
#: runs beside the scenario grid: name -> (scenario, controller, torque-rate limit on)
EXTRA_RUNS = {"nominal_classical_no_limit": ("nominal", "classical", False)}
_ARRAYS = ("t", "q", "qd", "u", "mode", "wrench", "support", "edges", "depth", "error")


def _say(progress: bool, msg: str) -> None:
    if progress:
        print(f"reproduce --task dual_panda: {msg}", file=sys.stderr, flush=True)


def run_name(scenario: str, controller: str) -> str:
    return f"{scenario}_{controller}"


def _clean(v):
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def execution_metrics(run, learned) -> dict[str, Any]:
    """The summary's metrics of one execution (:data:`EXEC_KEYS`): the task's own metrics, success, and the
    planar placement error (the final box position against the demonstrations' mean (x, y), successful runs)."""
    m = dict(run.metrics)
    m["success"], m["reason"], m["failure"] = bool(run.success), run.reason, run.failure
    m["events"] = dict(run.events)
    if learned.final_box_mean is not None and run.success:
        m["placement_error_mm"] = 1e3 * float(np.linalg.norm(run.q[-1, :2] - learned.final_box_mean[:2]))
    return {k: _clean(m.get(k)) for k in EXEC_KEYS}


def _params_with_limit(params: P.DualPandaParams, limit_on: bool) -> P.DualPandaParams:
    if limit_on == params.controller.torque_rate_on:
        return params
    return params.replace(controller=params.controller.replace(torque_rate_on=limit_on))


def _execution_job(model_path: str, runs_dir: str, name: str, scenario: str, controller: str,
                   limit_on: bool) -> tuple[str, dict[str, Any]]:
    """Worker: one execution; writes ``runs/<name>.npz`` and ``.json``; returns (name, metrics)."""
    from impact_lfd.dual_panda.commands import load_model, params_to_dict
    from impact_lfd.dual_panda.learning import run_scenario
    from impact_lfd.io import save_npz, write_json

    t0 = time.perf_counter()
    learned, params = load_model(model_path)
    params = _params_with_limit(params, limit_on)
    try:
        r = run_scenario(params, learned, scenario, controller)
    except ImpactLfdError as e:
        # the run did not produce a log at all (e.g. diverged at its first step): recorded, never silent
        m = {k: None for k in EXEC_KEYS}
        m.update(success=False, reason=f"{type(e).__name__}: {e}", failure=f"{type(e).__name__}: {e}")
    else:
        m = execution_metrics(r, learned)
        arrays = {n: getattr(r, {"edges": "shelf_edges"}.get(n, n)) for n in _ARRAYS}
        save_npz(Path(runs_dir) / f"{name}.npz", arrays, kind="dual_panda_execution", schema_version=1,
                 header={"model": str(model_path), "scenario": scenario, "controller": controller,
                         "torque_rate_on": limit_on, "params": params_to_dict(params), "events": m["events"],
                         "success": m["success"], "reason": m["reason"]})
    m.update(scenario=scenario, controller=controller, torque_rate_on=limit_on,
             wall_time_s=time.perf_counter() - t0)
    write_json(Path(runs_dir) / f"{name}.json", m)
    return name, m


class RunLog:
    """An execution log read back from ``runs/<name>.npz`` (what the figures and the videos need)."""

    def __init__(self, arrays: dict, header: dict):
        for n in _ARRAYS:
            setattr(self, n, arrays[n])
        self.events = {k: (math.nan if v is None else float(v)) for k, v in header["events"].items()}
        self.success, self.reason = bool(header["success"]), header["reason"]
        self.scenario, self.controller = header["scenario"], header["controller"]
        self.torque_rate_on = bool(header["torque_rate_on"])


def load_run(path) -> RunLog:
    from impact_lfd.io import load_npz

    arrays, header = load_npz(path, kind="dual_panda_execution", schema_version=1)
    return RunLog(arrays, header)


def plan(scenarios=None) -> dict[str, tuple[str, str, bool]]:
    """name -> (scenario, controller, torque-rate limit on) of every execution."""
    from impact_lfd.dual_panda.learning import CONTROLLERS
    from impact_lfd.dual_panda.scenarios import SCENARIOS, scenario

    scen = tuple(SCENARIOS) if scenarios is None else tuple(scenarios)
    for s in scen:
        scenario(s)                                   # an unknown name: InputError before anything runs
    out = {run_name(s, c): (s, c, True) for s in scen for c in CONTROLLERS}
    out.update({k: v for k, v in EXTRA_RUNS.items() if v[0] in scen})
    return out


def reproduce(out_dir, seed: int = 0, params: P.DualPandaParams | None = None, video: bool = True,
              force: bool = False, progress: bool = True, scenarios=None, workers: int = 2,
              n_demos: int | None = None, ablation: dict[str, Any] | None = None,
              sweep: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the dual-Panda task's whole pipeline into ``out_dir``; returns the summary (``DIR/summary.json``).

    Args:
        scenarios: subset of the task's scenarios (default all; for tests).
        workers: processes of the execution pool (1: sequential, in this process).
        n_demos: demonstrations (default ``params.learn.n_demos``; for tests).
        ablation: an ``ablation.json`` of ``impact-lfd ablate --task dual_panda``
            (:func:`impact_lfd.ablation.load_ablation`), shown in the report with its table and figure
            (``figures/ablation.png``) and whether its defaults are this run's; it runs many seeds, so it is
            brought in, not run here.
        sweep: a finished ``impact-lfd sweep --task dual_panda`` directory as
            :func:`impact_lfd.sweep.load_sweep_dir` reads it, shown in the report with its table and its
            figures (copied to ``figures/sweep_*.png``).

    Raises:
        InputError: ``out_dir`` holds a previous run and not ``force``; an unknown scenario; an ablation or a
            sweep of another task.
    """
    from impact_lfd import _blas
    from impact_lfd.io import check_output_dir
    from impact_lfd.pipeline import clear_previous

    the_plan = plan(scenarios)
    _check_brought_in(ablation, sweep)
    out = check_output_dir(out_dir, force=force, marker=MARKER)
    clear_previous(out, RUN_OUTPUTS)
    with _blas.limited():
        return _Run(out, seed, params or P.DualPandaParams(), progress).run(the_plan, video, workers, n_demos,
                                                                          ablation, sweep)


def _check_brought_in(ablation: dict[str, Any] | None, sweep: dict[str, Any] | None) -> None:
    """An ablation or a sweep of the planar task is refused before anything runs."""
    from impact_lfd.dual_panda.ablation import DEPARTURES
    from impact_lfd.errors import InputError

    if ablation is not None:
        other = [n for n in ablation.get("departures", {}) if n not in DEPARTURES]
        if ablation.get("task") != "dual_panda" or other:
            raise InputError("--ablation: not an ablation of the dual_panda task"
                             + (f" (departures {', '.join(other)})" if other else "")
                             + "; write one with `impact-lfd ablate --task dual_panda --seeds 0..1 --out DIR`")
    if sweep is not None and sweep.get("family") != "dual_panda":
        raise InputError(f"--sweep: its space {sweep['sweep'].get('space')!r} is not the dual_panda task's; run "
                         "`impact-lfd sweep MODEL.npz --task dual_panda --runs N --out DIR` and pass DIR")


class _Run:
    def __init__(self, out: Path, seed: int, params: P.DualPandaParams, progress: bool):
        from impact_lfd.dual_panda.commands import params_to_dict
        from impact_lfd.io import package_version

        self.out, self.seed, self.params, self.progress = out, seed, params, progress
        self.t_all = time.perf_counter()
        self.summary: dict[str, Any] = {
            "complete": False, "task": "dual_panda", "seed": seed, "package_version": package_version(),
            "params": _clean(params_to_dict(params)), "out_dir": str(out), "stages_failed": {}, "wall_time_s": {},
            "load_average": {"start": list(os.getloadavg()), "cores": os.cpu_count()}}
        self.demos: list = []
        self.learned = None

    def save(self) -> None:
        from impact_lfd.io import write_json

        self.summary["wall_time_s"]["total"] = time.perf_counter() - self.t_all
        self.summary["load_average"]["end"] = list(os.getloadavg())
        write_json(self.out / MARKER, self.summary)

    def stage(self, name: str, fatal: bool = False):
        from impact_lfd.pipeline import _Stage  # the planar run's timed, recorded stage

        return _Stage(self, name, fatal)

    def run(self, the_plan: dict, video: bool, workers: int, n_demos: int | None, ablation=None,
            sweep=None) -> dict[str, Any]:
        self.save()
        self._demos(n_demos)
        self._learn()
        self._executions(the_plan, workers)
        self._headline()
        if ablation is not None:
            self._ablation(ablation)
        if sweep is not None:
            self._sweep(sweep)
        self._figures()
        self._videos(video)
        return self._report()

    def _demos(self, n_demos: int | None) -> None:
        from impact_lfd.dual_panda.commands import save_demos
        from impact_lfd.dual_panda.learning import demonstrate

        with self.stage("demos", fatal=True):
            self.demos = demonstrate(self.params, seed=self.seed, n=n_demos)   # raises if one fails
            save_demos(self.out / "demos.npz", self.demos, self.params, self.seed)
            self.summary["demos"] = [{"success": bool(r.success), "reason": r.reason,
                                      "events": _clean(dict(r.events)),
                                      "peak_torque_rate_Nm_per_ms": _clean(r.metrics["peak_torque_rate_Nm_per_ms"])}
                                     for r in self.demos]

    def _learn(self) -> None:
        from impact_lfd.dual_panda.commands import save_model
        from impact_lfd.dual_panda.learning import learn

        with self.stage("learning", fatal=True):
            self.learned = lp = learn(self.demos, self.params)
            save_model(self.out / "model.npz", lp, self.params)
            self.summary["model"] = {
                "free_domain_s": [lp.free.t_bw, lp.free.t_fw], "lift_domain_s": [lp.lift.t_bw, lp.lift.t_fw],
                "classical_domain_s": [lp.classical.t_bw, lp.classical.t_fw],
                "events_mean_s": _clean(lp.events_mean), "final_box_mean_m": _clean(list(lp.final_box_mean))}

    def _executions(self, the_plan: dict, workers: int) -> None:
        runs = self.out / "runs"
        runs.mkdir(exist_ok=True)
        ex = self.summary["executions"] = {}
        extra = self.summary["executions_extra"] = {}
        args = {name: (str(self.out / "model.npz"), str(runs), name, *spec) for name, spec in the_plan.items()}

        def record(name: str, m: dict) -> None:
            sc, ctl, _ = the_plan[name]
            if name in EXTRA_RUNS:
                extra[name] = m
            else:
                ex.setdefault(sc, {})[ctl] = m
            _say(self.progress, f"  {name}: {'ok' if m['success'] else 'FAIL (' + str(m['reason']) + ')'}"
                                f" ({m['wall_time_s']:.1f} s)")
            self.save()

        with self.stage("executions"):
            failed: dict[str, str] = {}
            if workers <= 1:
                for name, a in args.items():
                    try:
                        record(*_execution_job(*a))
                    except Exception as e:   # a bug in one run: recorded, the others go on
                        failed[name] = f"{type(e).__name__}: {e}"
            else:
                from impact_lfd.pipeline import make_pool

                pool = make_pool(workers)
                try:
                    futs = {name: pool.submit(_execution_job, *a) for name, a in args.items()}
                    for name, f in futs.items():
                        try:
                            record(*f.result())
                        except Exception as e:
                            failed[name] = f"{type(e).__name__}: {e}"
                finally:
                    pool.shutdown(wait=True, cancel_futures=True)
            if failed:
                self.summary["executions_failed"] = failed
                raise RuntimeError(f"{len(failed)} execution job(s) raised: "
                                   + "; ".join(f"{k}: {v}" for k, v in failed.items()))

    def _headline(self) -> None:
        from impact_lfd.dual_panda.learning import CONTROLLERS

        with self.stage("headline"):
            self.summary["headline"] = headline(self.summary.get("executions") or {}, tuple(CONTROLLERS))

    def _ablation(self, res: dict[str, Any]) -> None:
        """An ``ablate --task dual_panda`` result into the summary, with its figure and whether its defaults
        (``chosen``) are this run's parameters."""
        from impact_lfd.ablation import chosen_mismatch, plot_ablation
        from impact_lfd.dual_panda.ablation import DEPARTURES
        from impact_lfd.results import slim_ablation

        with self.stage("ablation"):
            self.summary["ablation"] = dict(slim_ablation(res),
                                            chosen_differs=chosen_mismatch(res, self.params, DEPARTURES))
            (self.out / "figures").mkdir(exist_ok=True)
            path = plot_ablation(res, self.out / "figures" / "ablation.png")
            self.summary["figures_ablation"] = [str(path.relative_to(self.out))]

    def _sweep(self, sw: dict[str, Any]) -> None:
        """A ``sweep --task dual_panda`` result into the summary, with its figures copied beside the others;
        whether it ran on this run's model (its SHA-256) is recorded."""
        import hashlib
        import shutil

        from impact_lfd.results import slim_dual_panda_sweep

        with self.stage("sweep"):
            slim = slim_dual_panda_sweep(sw["sweep"], sw["analysis"], sw["rows"])
            mine = hashlib.sha256((self.out / "model.npz").read_bytes()).hexdigest()
            slim["same_model"] = slim["analysis"].get("model_sha256") == mine
            self.summary["sweep"] = slim
            figs = self.out / "figures"
            figs.mkdir(exist_ok=True)
            self.summary["figures_sweep"] = []
            for f in sw["figures"]:
                dst = figs / f"sweep_{f.name}"
                shutil.copyfile(f, dst)
                self.summary["figures_sweep"].append(str(dst.relative_to(self.out)))

    def _figures(self) -> None:
        with self.stage("figures"):
            from impact_lfd.dual_panda.figures import make_figures

            self.summary["figures"] = make_figures(self.out, self.summary, self.params)

    def _videos(self, video: bool) -> None:
        if not video:
            self.summary["videos"] = {"skipped": "video=False (--no-video)"}
            return
        with self.stage("videos"):
            from impact_lfd.dual_panda.video import render_videos

            self.summary["videos"] = render_videos(self.out, self.summary, self.params, self.progress)

    def _report(self) -> dict[str, Any]:
        s = self.summary
        with self.stage("report"):
            from impact_lfd.dual_panda.report import write_report

            write_report(self.out / "report.md", s)
        s["complete"] = not s["stages_failed"]
        self.save()
        if "report" not in s["stages_failed"]:          # the report shows the final total and "complete"
            from impact_lfd.dual_panda.report import write_report

            write_report(self.out / "report.md", s)
        _say(self.progress, f"wrote {self.out / MARKER} and {self.out / 'report.md'} "
                            f"({s['wall_time_s']['total']:.1f} s total)")
        return s


def _max(rows: list[dict], key: str):
    x = [r[key] for r in rows if r.get(key) is not None]
    return max(x) if x else None


def _median(rows: list[dict], key: str):
    x = [r[key] for r in rows if r.get(key) is not None]
    return float(np.median(x)) if x else None


def headline(ex: dict[str, dict[str, dict]], controllers) -> dict[str, Any]:
    """Per controller over the scenarios: successes, the largest peak torque rate and torque at the switches,
    the median and largest peak velocity error near the events, and the scenarios it failed (with the first
    words of the reason)."""
    out = {}
    for c in controllers:
        rows = [d[c] for d in ex.values() if c in d]
        out[c] = {"success": sum(bool(r["success"]) for r in rows), "runs": len(rows),
                  "peak_torque_rate_max_Nm_per_ms": _max(rows, "peak_torque_rate_Nm_per_ms"),
                  "peak_torque_at_switches_max_Nm": _max(rows, "peak_torque_at_switches_Nm"),
                  "peak_velocity_error_near_impacts_median_mps": _median(rows, "peak_velocity_error_near_impacts_mps"),
                  "peak_velocity_error_near_impacts_max_mps": _max(rows, "peak_velocity_error_near_impacts_mps"),
                  "failed": {sc: str(d[c]["reason"]) for sc, d in ex.items() if c in d and not d[c]["success"]}}
    return out
