"""The whole reproduction: demos, learning, executions, cross-validation, figures, report, videos.

:func:`reproduce` runs every stage into one output directory::

    DIR/demos.npz, demos.json          5 demonstrations on MuJoCo (section 4-4)
    DIR/model.npz, model.json          the learned per-mode ProMPs and the classical baseline
                                       (both copied from the content-hash cache when it holds them,
                                       :mod:`impact_lfd.cache`; ``summary["cache"]`` says which)
    DIR/runs/<scenario>_<controller>_<plant>.npz (+ .json)   every execution log and its metrics
    DIR/validation/                    ODE vs MuJoCo cross-validation
    DIR/figures/*.png                  learning and execution figures
    DIR/report.md, DIR/report.html     the report (the HTML self-contained: figures embedded, videos linked)
    DIR/videos/*.mp4                   unless ``video=False``
    DIR/summary.json                   every number, written after each stage ("complete": false/true)
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import ImpactLfdError, InputError, RenderUnavailable
from impact_lfd.executors import Backend, ModelBlob, local_backend, make_pool  # noqa: F401  (make_pool: re-exported)

MARKER = "summary.json"
N_DEMOS = 5
#: what a previous run leaves in DIR (removed with ``force``)
RUN_OUTPUTS = ("demos.npz", "demos.json", "model.npz", "model.json", "runs", "validation", "figures",
               "videos", "report.md", "report.html", MARKER)
#: the scenario shown in the RS vs classical videos
VIDEO_SCENARIO = "disturbed"
#: further RS vs classical side-by-side videos (late contacts: the classical baseline stalls short of the box)
VIDEO_EXTRA_SIDE_BY_SIDE = ("impact_timing_late", "impact_timing_early")


def _say(progress: bool, msg: str) -> None:
    if progress:
        print(f"reproduce: {msg}", file=sys.stderr, flush=True)


def clear_previous(out: Path, names=RUN_OUTPUTS) -> None:
    """Remove the files a previous run wrote in ``out`` (``names``: that task's outputs; nothing else)."""
    for name in names:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def run_name(scenario: str, controller: str, plant: str) -> str:
    return f"{scenario}_{controller}_{plant}"


def _failed_metrics(scenario: str, controller: str, plant: str, err: Exception) -> dict[str, Any]:
    return {"success": False, "failure": f"{type(err).__name__}: {err}", "scenario": scenario,
            "controller": controller, "plant": plant, "error": f"{type(err).__name__}: {err}"}


#: runs that only a figure needs, reported apart (``summary["executions_figures"]``): fig. 4-13 starts RS in
#: the lifting mode with an offset (scenario ``lift_offset``)
FIGURE_RUNS: tuple[tuple[str, str, str], ...] = (("lift_offset", "rs", "mujoco"),)


def executions_plan(scenarios=None) -> list[tuple[str, str, str]]:
    """(scenario, controller, plant) of every execution of the pipeline (with :data:`FIGURE_RUNS` unless
    ``scenarios`` picks a subset)."""
    from impact_lfd.execution import CONTROLLERS, SCENARIOS

    scen = SCENARIOS if scenarios is None else tuple(scenarios)
    plan = [(s, c, "mujoco") for s in scen for c in CONTROLLERS]
    plan += [("nominal", c, "ode") for c in ("rs", "classical")]
    if scenarios is None:
        plan += list(FIGURE_RUNS)
    return plan


def _summary_key(run: tuple[str, str, str]) -> str:
    """Where a run's metrics go in the summary."""
    if run in FIGURE_RUNS:
        return "executions_figures"
    return "executions" if run[2] == "mujoco" else "executions_ode"


def _validation_case_job(out_dir, params_dict, case):
    """Worker: one cross-validation case on both plants and its figure (see
    :func:`impact_lfd.validate.validate_case`); returns (results, figures, wall time)."""
    from impact_lfd.params import Params
    from impact_lfd.validate import validate_case

    t0 = time.perf_counter()
    res, figs = validate_case(out_dir, Params.from_dict(params_dict), case)
    return res, figs, time.perf_counter() - t0


def _execution_job(blob: ModelBlob, scenario, controller, plant, params_dict, errors: bool = False,
                   detector: str = "contact"):
    """Worker: one execution; returns (log or None, metrics, tracking error or None).

    ``blob``: the model's bytes and hash (loaded once per worker through a temporary file,
    :func:`impact_lfd.executors.load_blob`). With ``errors``, also the run's (e_pos, e_vel) of
    :func:`impact_lfd.plots_exec.run_tracking_error`, for the figures (computed once, here).
    ``detector``: the registered impact detector driving the mode switches (a name: jobs stay picklable).
    """
    from impact_lfd.execution import run_execution
    from impact_lfd.executors import load_blob, pin_blas
    from impact_lfd.params import Params

    pin_blas()
    t0 = time.perf_counter()
    params = Params.from_dict(params_dict)
    model = load_blob(blob, disk=False)
    try:
        log, m = run_execution(model, scenario, controller, plant, params, detector=detector)
    except ImpactLfdError as e:
        log, m = None, _failed_metrics(scenario, controller, plant, e)
    m["wall_time_s"] = time.perf_counter() - t0
    err = None
    if errors and log is not None:
        from impact_lfd.plots_exec import run_tracking_error

        err = run_tracking_error(model, log, controller, params)
    return log, m, err


def _figure_job(fn, args, kwargs):
    """Worker: one figure function (top-level, of plots_learning / plots_exec); returns its paths."""
    return fn(*args, **kwargs)


def reproduce(out_dir, seed: int = 0, params=None, video: bool = True, force: bool = False,
              progress: bool = True, scenarios=None, validation_cases=None, workers: int = 2,
              detector: str = "contact", ablation: dict[str, Any] | None = None, cache="default",
              backend: Backend | None = None) -> dict[str, Any]:
    """Run the whole pipeline into ``out_dir``; returns the summary (also in ``DIR/summary.json``).

    The demonstrations and the learning run in this process (or come from the cache); the
    cross-validation (one job per case), the executions and the figures are jobs on the executor
    of :mod:`impact_lfd.executors` that the sweep uses: ``workers`` spawned local processes
    (stage wall times therefore overlap). BLAS is limited to one thread here and in every worker.

    Args:
        scenarios: subset of :data:`impact_lfd.execution.SCENARIOS` (default all; for tests).
        validation_cases: subset of :data:`impact_lfd.validate.CASES` (default all; for tests).
        workers: processes of the pool.
        detector: the registered impact detector (:data:`impact_lfd.registry.DETECTORS`) that drives the
            mode switches of the demonstrations (so their segmentation, hence the learning) and of every
            execution; its sensor noise is ``params.detector.sensor_noise_pos/vel``. A kinematic detector
            starts in free motion only: the runs that start in the lifting mode (:data:`FIGURE_RUNS`) keep
            the ``contact`` detector (``summary["detector_fallback"]`` says which).
        ablation: an ``ablation.json`` of ``impact-lfd ablate`` (:func:`impact_lfd.ablation.load_ablation`),
            shown in the report with its figure (``figures/ablation.png``); the ablation runs many seeds, so
            it is run separately and only its result is brought in.
        cache: where the demonstrations and the learned model are cached by content hash
            (:mod:`impact_lfd.cache`): a folder, ``"default"`` (``$IMPACT_LFD_CACHE``, else
            ``~/.cache/impact-lfd``) or None (generate and learn here, read and write no cache).
            ``summary["cache"]`` says whether each was a hit.
        backend: an executor of the caller's (:class:`impact_lfd.executors.Backend`, kept open) instead of
            ``workers`` local processes; its workers must see this machine's files (``shared_fs``): the
            figure and cross-validation jobs write into ``out_dir``.

    Raises:
        InputError: ``out_dir`` holds a previous run and not ``force``, an unknown ``detector``, or a
            backend whose workers do not share this machine's files.
    """
    from impact_lfd import _blas
    from impact_lfd.cache import open_cache
    from impact_lfd.registry import DETECTORS

    DETECTORS.check([detector])
    if backend is not None and not backend.shared_fs:
        raise InputError(f"reproduce writes its figures and cross-validation from the workers into the output "
                         f"folder; a {backend.kind} backend whose workers do not share this machine's files "
                         "cannot run it: use local processes (--workers)")
    cache = open_cache(cache)
    with _blas.limited():
        return _reproduce(out_dir, seed, params, video, force, progress, scenarios, validation_cases, workers,
                          detector, ablation, cache, backend)


def _reproduce(out_dir, seed, params, video, force, progress, scenarios, validation_cases, workers,
               detector="contact", ablation=None, cache=None, backend=None) -> dict[str, Any]:
    from impact_lfd.io import check_output_dir
    from impact_lfd.params import Params

    out = check_output_dir(out_dir, force=force, marker=MARKER)
    clear_previous(out)
    return _Run(out, seed, params or Params(), progress, detector, cache).run(video, scenarios, validation_cases,
                                                                             workers, ablation, backend)


class _Stage:
    """A timed stage of a :class:`_Run`: recorded in the summary; a failed non-fatal stage lets the run go on."""

    def __init__(self, run: _Run, name: str, fatal: bool):
        self.run, self.name, self.fatal = run, name, fatal

    def __enter__(self):
        _say(self.run.progress, f"stage {self.name} ...")
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, et, ev, tb):
        r, dt = self.run, time.perf_counter() - self.t0
        r.summary["wall_time_s"][self.name] = dt
        if ev is not None:
            r.summary["stages_failed"][self.name] = f"{type(ev).__name__}: {ev}"
            _say(r.progress, f"stage {self.name} FAILED after {dt:.1f} s: {type(ev).__name__}: {ev}")
        else:
            _say(r.progress, f"stage {self.name} done in {dt:.1f} s")
        r.save()
        return ev is not None and not self.fatal and isinstance(ev, Exception)


class _Run:
    """One ``reproduce`` into ``out``: the stages in order, the pool beside them, the summary saved after each.

    The demonstrations and the learning run in this process (or come from ``cache``); the cross-validation
    (one job per case), the executions and the figures are jobs on the backend
    (:mod:`impact_lfd.executors`), so the stage wall times overlap.
    """

    def __init__(self, out: Path, seed: int, params, progress: bool, detector: str = "contact", cache=None):
        from impact_lfd.bench import machine_info
        from impact_lfd.io import package_version

        self.out, self.seed, self.params, self.progress = out, seed, params, progress
        self.detector, self.cache = detector, cache
        self.t_all = time.perf_counter()
        self.summary: dict[str, Any] = {"complete": False, "seed": seed, "package_version": package_version(),
                                        "params": params.to_dict(), "out_dir": str(out), "stages_failed": {},
                                        "wall_time_s": {}, "detector": detector,
                                        "cache": {"dir": str(cache.root)} if cache else {"dir": None},
                                        # the machine (its piqp build and BLAS kernels set a run's last bits)
                                        "machine": machine_info()}
        self.logs: dict[tuple[str, str, str], Any] = {}
        self.errors: dict[tuple[str, str, str], Any] = {}
        self.demo_logs: list = []

    def save(self) -> None:
        from impact_lfd.io import write_json

        self.summary["wall_time_s"]["total"] = time.perf_counter() - self.t_all
        write_json(self.out / MARKER, self.summary)

    def stage(self, name: str, fatal: bool = False) -> _Stage:
        return _Stage(self, name, fatal)

    def run(self, video: bool, scenarios, validation_cases, workers: int, ablation=None,
            backend: Backend | None = None) -> dict[str, Any]:
        from impact_lfd import plots_exec, plots_learning
        from impact_lfd.validate import CASES

        self.save()
        own = backend is None
        backend = local_backend(workers) if own else backend
        self.backend, pool = backend, backend.executor
        try:
            cases = tuple(validation_cases or CASES)
            fut_cv = self._submit_validation(pool, cases)
            self._demos()
            model = self._learn()
            plan = executions_plan(scenarios)
            futs = self._submit_executions(pool, plan)
            fut_lf = [pool.submit(_figure_job, *job)       # the learning figures queue behind them
                      for job in plots_learning.figure_jobs(model, self.demo_logs, self.out / "figures")]
            self._collect_executions(futs, plan)
            t_fig = time.perf_counter()
            try:                                           # the execution figures, behind the learning ones
                fut_ef: Any = [pool.submit(_figure_job, *job) for job in plots_exec.figure_jobs(
                    model, self.demo_logs, self.logs, self.params, self.out / "figures", self.errors)]
            except Exception as e:  # recorded as the failure of the figures stage below
                fut_ef = e
            with self.stage("learning_figures"):
                self.summary["figures_learning"] = [str(p.relative_to(self.out)) for f in fut_lf
                                                    for p in f.result()]
            self._collect_validation(fut_cv, cases)
            with self.stage("figures"):
                if isinstance(fut_ef, Exception):
                    raise fut_ef
                self.summary["figures_execution"] = [str(p.relative_to(self.out)) for f in fut_ef
                                                     for p in f.result()]
                self.summary["wall_time_s"]["figures_since_submit"] = time.perf_counter() - t_fig
        finally:
            if own:
                pool.shutdown(wait=True, cancel_futures=True)
        if ablation is not None:
            self._ablation(ablation)
        self._videos(video)
        return self._report()

    # -- the stages -----------------------------------------------------------
    def _submit_validation(self, pool, cases) -> dict:
        """The cross-validation needs only the parameters: one job per case, at once, the longest (task) first."""
        (self.out / "validation").mkdir(exist_ok=True)
        self.t_cv = time.perf_counter()
        return {case: pool.submit(_validation_case_job, self.out / "validation", self.params.to_dict(), case)
                for case in sorted(cases, key=lambda c: c != "task")}

    def _demos(self) -> None:
        from impact_lfd.cache import DEMOS_FILES, copy_entry
        from impact_lfd.demos import generate_demos, save_demos

        with self.stage("demos", fatal=True):
            if self.cache is None:
                self.demo_logs = generate_demos(N_DEMOS, self.seed, self.params, "mujoco", progress=self.progress,
                                                detector=self.detector)
                save_demos(self.out / "demos.npz", self.demo_logs, self.params, self.seed, "mujoco")
            else:
                self.demo_logs, self.demos_hit = self.cache.demos(self.params, self.seed, N_DEMOS, "mujoco",
                                                                  self.detector, progress=self.progress)
                copy_entry(self.demos_hit, DEMOS_FILES, self.out)
                self.summary["cache"].update(demos=self.demos_hit.status, demos_key=self.demos_hit.key)
                _say(self.progress, f"  demonstrations: cache {self.demos_hit.status} ({self.demos_hit.path})")
            # with the Bernoulli sign of each demonstration's theta_b via points (fig. C-4's caption)
            self.summary["demos"] = [dict(lg.summary(), theta_sign=lg.meta["reference"]["theta_sign"])
                                     for lg in self.demo_logs]

    def _learn(self):
        import json

        from impact_lfd.cache import MODEL_FILES, copy_entry
        from impact_lfd.learning import learn_command, load_model

        with self.stage("learning", fatal=True):
            if self.cache is None:
                self.summary["learning"] = learn_command(self.out / "demos.npz", self.out / "model.npz")
            else:
                hit = self.cache.model(self.demos_hit)
                copy_entry(hit, MODEL_FILES, self.out)
                self.summary["learning"] = json.loads((self.out / "model.json").read_text())
                self.summary["cache"].update(model=hit.status, model_key=hit.key)
                _say(self.progress, f"  model: cache {hit.status} ({hit.path})")
            self.model_blob = ModelBlob.from_path(self.out / "model.npz")
            return load_model(self.out / "model.npz")

    def _submit_executions(self, pool, plan) -> dict:
        """Every planned execution as a pool job, the ODE runs (the longest) first."""
        from impact_lfd.plots_exec import PEAKING_SCENARIOS

        (self.out / "runs").mkdir(exist_ok=True)
        for key in ("executions", "executions_ode", "executions_figures"):
            self.summary[key] = {}
        self.t_ex = time.perf_counter()
        ref = self.backend.ref(self.model_blob)
        return {pool.submit(_execution_job, ref, sc, ctl, pl, self.params.to_dict(),
                            pl == "mujoco" and sc in PEAKING_SCENARIOS, self._detector_of((sc, ctl, pl))):
                (sc, ctl, pl) for sc, ctl, pl in sorted(plan, key=lambda r: r[2] != "ode")}

    def _detector_of(self, run: tuple[str, str, str]) -> str:
        """The detector of one execution: the run's, but ``contact`` for the runs that start in the lifting
        mode (a kinematic detector starts in free motion only); recorded in the summary."""
        if self.detector == "contact" or run not in FIGURE_RUNS:
            return self.detector
        self.summary.setdefault("detector_fallback", {})[run_name(*run)] = (
            "contact: the run starts in the lifting mode, and the kinematic detectors start in free motion only")
        return "contact"

    def _collect_executions(self, futs: dict, plan) -> None:
        from concurrent.futures import as_completed

        from tqdm import tqdm

        with self.stage("executions"):
            for fut in tqdm(as_completed(futs), total=len(futs), desc="executions", unit="run",
                            disable=not self.progress, leave=False):
                self._record(futs[fut], fut)
            # report in the plan's order, not in completion order
            s = self.summary
            for key in ("executions", "executions_ode", "executions_figures"):
                order = [sc for sc, _, _ in plan if sc in s[key]]
                s[key] = {sc: {c: s[key][sc][c] for _, c, _ in plan if c in s[key][sc]}
                          for sc in dict.fromkeys(order)}
            s["wall_time_s"]["executions_since_submit"] = time.perf_counter() - self.t_ex

    def _record(self, run: tuple[str, str, str], fut) -> None:
        """One finished execution: its log and metrics written, its place in the summary."""
        from tqdm import tqdm

        from impact_lfd.io import write_json
        from impact_lfd.log import save_rollouts

        sc, ctl, pl = run
        name = run_name(sc, ctl, pl)
        try:
            log, m, err = fut.result()
        except Exception as e:  # a worker died: record it, keep the rest
            log, m, err = None, _failed_metrics(sc, ctl, pl, e), None
        if log is not None:
            self.logs[run] = log
            save_rollouts(self.out / "runs" / f"{name}.npz", [log], kind="execution",
                          header={"params": self.params.to_dict(), "seed": self.seed, "scenario": sc,
                                  "controller": ctl, "plant": pl})
        if err is not None:
            self.errors[run] = err
        write_json(self.out / "runs" / f"{name}.json", m)
        self.summary[_summary_key(run)].setdefault(sc, {})[ctl] = m
        if self.progress:
            tqdm.write(f"  {name}: {'ok' if m.get('success') else 'FAIL'}"
                       + ("" if m.get("success") else f" ({m.get('failure')})"), file=sys.stderr)
        self.save()

    def _collect_validation(self, fut_cv: dict, cases) -> None:
        from impact_lfd.validate import assemble_validation

        with self.stage("cross_validation"):
            per_case, dt_cv = [], 0.0
            for case in cases:
                res, cv_figs, dt = fut_cv[case].result()
                per_case.append((case, res, cv_figs))
                dt_cv += dt
            w = self.summary["wall_time_s"]
            self.summary["cross_validation"] = assemble_validation(self.out / "validation", self.params, per_case)
            w["cross_validation_worker"] = dt_cv
            w["cross_validation_since_start"] = time.perf_counter() - self.t_cv

    def _ablation(self, res: dict[str, Any]) -> None:
        """An ablation of ``impact-lfd ablate`` into the summary and its figure beside the others."""
        from impact_lfd.ablation import chosen_mismatch, plot_ablation
        from impact_lfd.results import slim_ablation

        with self.stage("ablation"):
            self.summary["ablation"] = dict(slim_ablation(res), chosen_differs=chosen_mismatch(res, self.params))
            path = plot_ablation(res, self.out / "figures" / "ablation.png")
            self.summary["figures_ablation"] = [str(path.relative_to(self.out))]

    def _videos(self, video: bool) -> None:
        if not video:
            self.summary["videos"] = {"skipped": "video=False (--no-video)"}
            return
        with self.stage("videos"):
            self.summary["videos"] = _videos(self.out, self.demo_logs, self.logs, self.params, self.progress)

    def _report(self) -> dict[str, Any]:
        s, out = self.summary, self.out
        with self.stage("report"):
            s["wall_time_s"]["total"] = time.perf_counter() - self.t_all
            write_report(out / "report.md", s)
        s["complete"] = not s["stages_failed"]
        self.save()
        if "report" not in s["stages_failed"]:              # the report shows the final total
            write_report(out / "report.md", s)
        if isinstance(s.get("videos"), dict) and "error" in s["videos"]:
            print(f"impact-lfd: videos not rendered: {s['videos']['error']}\n"
                  "  everything else was written; install/enable offscreen GL (see the message) or pass "
                  "--no-video", file=sys.stderr)
        _say(self.progress, f"wrote {out / MARKER} and {out / 'report.md'} ({s['wall_time_s']['total']:.1f} s total)")
        return s


def _videos(out: Path, demo_logs, logs, params, progress: bool, scenario: str = VIDEO_SCENARIO
            ) -> dict[str, Any]:
    """Render the videos; on :class:`RenderUnavailable` return ``{"error": msg}``."""
    from impact_lfd import render

    try:
        render.check_gl()
    except RenderUnavailable as e:
        return {"error": str(e)}
    vdir = out / "videos"
    vdir.mkdir(exist_ok=True)
    files: dict[str, Any] = {}

    try:  # the velocity-error norm of each run, for the strip charts (skipped without the model)
        from impact_lfd.api import load
        from impact_lfd.plots_exec import run_tracking_error

        model = load(out / "model.npz")
    except Exception:
        model = None

    def _series(lg, ctl):
        if model is None or lg is None:
            return None
        try:
            return {"||e_vel|| [m/s]": run_tracking_error(model, lg, ctl, params)[1]}
        except Exception:
            return None

    def _one(name: str, fn, *a, **kw):
        try:
            p = fn(*a, **kw)
            files[name] = {"path": str(Path(p).relative_to(out)), **_decoded(p)}
            lgs = a[0] if isinstance(a[0], (list, tuple)) else [a[0]]  # frames the slow-motion timeline asks for
            files[name]["expected_frames"] = int(len(render._times(
                min(float(g.t[0]) for g in lgs), max(float(g.t[-1]) for g in lgs),
                [e for g in lgs for e in g.events.values()], render.DEFAULT_FPS, render.DEFAULT_SLOW_FACTOR,
                render.DEFAULT_SLOW_WINDOW)[0]))
        except ImpactLfdError as e:
            files[name] = {"error": f"{type(e).__name__}: {e}"}
        _say(progress, f"  video {name}: {files[name]}")

    for d, lg in enumerate(demo_logs):
        _one(f"demo_{d}", render.render_rollout, lg, params, vdir / f"demo_{d}.mp4", label=f"demo {d}")
    sc = scenario
    rs, cl = logs.get((sc, "rs", "mujoco")), logs.get((sc, "classical", "mujoco"))
    for kind, lg in (("rs", rs), ("classical", cl)):
        if lg is not None:
            _one(f"{kind}_{sc}", render.render_rollout, lg, params, vdir / f"{kind}_{sc}.mp4",
                 label=f"{'RS' if kind == 'rs' else 'classical'} - {sc}", series=_series(lg, kind))
    if rs is not None and cl is not None:
        _one("side_by_side", render.render_side_by_side, [rs, cl], [f"RS - {sc}", f"classical - {sc}"],
             params, vdir / "side_by_side.mp4", series=[_series(rs, "rs"), _series(cl, "classical")])
    for sc2 in VIDEO_EXTRA_SIDE_BY_SIDE:
        rs2, cl2 = logs.get((sc2, "rs", "mujoco")), logs.get((sc2, "classical", "mujoco"))
        if sc2 != sc and rs2 is not None and cl2 is not None:
            _one(f"side_by_side_{sc2}", render.render_side_by_side, [rs2, cl2],
                 [f"RS - {sc2}", f"classical - {sc2}"], params, vdir / f"side_by_side_{sc2}.mp4",
                 series=[_series(rs2, "rs"), _series(cl2, "classical")])
    return {"scenario": sc, "files": files}


def _decoded(path) -> dict[str, Any]:
    """Frames, width and height of the MP4 ``path`` as ffmpeg decodes it (None where it cannot)."""
    try:
        import imageio_ffmpeg

        gen = imageio_ffmpeg.read_frames(str(path))
        w, h = next(gen)["size"]
        n = sum(1 for _ in gen)   # every frame decoded, one at a time
        return {"frames": n, "width": int(w), "height": int(h)}
    except Exception:
        return {"frames": _frame_count(path), "width": None, "height": None}


def _frame_count(path) -> int | None:
    try:
        import imageio_ffmpeg

        n, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
        return int(n)
    except Exception:
        return None


# --------------------------------------------------------------------------
# report: see impact_lfd.report (write_report and the ratio helpers, re-exported here)

from impact_lfd.report import baseline_failed, peak_velocity_ratios, write_report  # noqa: E402, F401


def render_videos_from_dir(out: Path, scenario: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Render the videos of a finished (or ``--no-video``) run in ``out``; updates its summary.json."""
    import json

    from impact_lfd.errors import InputError
    from impact_lfd.io import write_json
    from impact_lfd.log import load_rollouts
    from impact_lfd.params import Params

    out = Path(out)
    if not (out / MARKER).exists():
        raise InputError(f"{out} holds no reproduction run ({MARKER} missing)")
    summary = json.loads((out / MARKER).read_text())
    demo_logs, header = load_rollouts(out / "demos.npz")
    params = Params.from_dict(header["params"]) if header.get("params") else Params()
    sc = scenario or VIDEO_SCENARIO
    logs = {}
    for sc_i in dict.fromkeys((sc, *VIDEO_EXTRA_SIDE_BY_SIDE)):
        for ctl in ("rs", "classical"):
            p = out / "runs" / f"{run_name(sc_i, ctl, 'mujoco')}.npz"
            if p.exists():
                logs[(sc_i, ctl, "mujoco")] = load_rollouts(p, kind="execution")[0][0]
    t0 = time.perf_counter()
    v = _videos(out, demo_logs, logs, params, progress, scenario=sc)
    summary["videos"] = v
    summary.setdefault("wall_time_s", {})["videos"] = time.perf_counter() - t0
    write_json(out / MARKER, summary)
    return v


# --------------------------------------------------------------------------
# success over seeds


def _seed_job(seed: int, params_dict: dict, scenarios, cache=None) -> dict[str, Any]:
    """Worker: demos, learning and every MuJoCo execution of one seed.

    ``cache``: None (learn here, write nothing), or the cache of the demonstrations and the model
    (:func:`impact_lfd.cache.open_cache`: a folder on the worker's machine, or ``"default"``, the worker's
    own default cache); ``result["cache"]`` says whether each was a hit.
    """
    from impact_lfd.cache import open_cache
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.execution import CONTROLLERS, SCENARIOS, run_execution
    from impact_lfd.executors import pin_blas
    from impact_lfd.learning import fit_classical, learn, load_model
    from impact_lfd.params import Params

    pin_blas()
    params = Params.from_dict(params_dict)
    c = open_cache(cache)
    if c is None:
        logs = generate_demos(N_DEMOS, seed, params, "mujoco", progress=False)
        model = learn(logs, params, provenance={"task": task_statistics(logs)})
        model.classical = fit_classical(logs, params)
        status = None
    else:
        logs, demos = c.demos(params, seed, N_DEMOS, "mujoco")
        learned = c.model(demos)
        model = load_model(learned.path / "model.npz")
        status = {"demos": demos.status, "model": learned.status}
    out: dict[str, Any] = {"seed": seed, "demos_success": [bool(lg.success) for lg in logs], "executions": {},
                           "cache": status}
    for sc in scenarios or SCENARIOS:
        for ctl in CONTROLLERS:
            try:
                _, m = run_execution(model, sc, ctl, "mujoco", params)
                out["executions"].setdefault(sc, {})[ctl] = {
                    "success": m["success"], "failure": m["failure"],
                    "peak_velocity_error": m["peak_error_near_impacts"]["velocity"],
                    "peak_velocity_error_demonstrated": m["peak_error_near_demonstrated_impacts"]["velocity"],
                    "first_corner": m["first_corner"],
                    "min_normal_force_after_ramp_N": m["min_normal_force_N_mode1_after_ramp"]}
            except ImpactLfdError as e:
                out["executions"].setdefault(sc, {})[ctl] = {"success": False, "failure": str(e)}
    return out


def seed_sweep(seeds, params=None, workers: int | None = 2, scenarios=None, progress: bool = True,
               dask: str | None = None, dask_timeout: float = 10.0, backend: Backend | None = None,
               cache="default") -> dict[str, Any]:
    """Success of every scenario and controller over ``seeds`` (each seed learns its own model).

    One job per seed on the executors of :mod:`impact_lfd.executors` (as the sweep's): ``workers`` local
    processes, the ``dask`` scheduler's workers, or the caller's ``backend`` (kept open). ``cache``: the
    demonstrations and models by content hash (:mod:`impact_lfd.cache`; a folder, ``"default"`` or None);
    on dask, ``"default"`` is each worker's own default cache and a folder is a folder on the workers.

    Returns ``{"seeds": [...], "per_seed": [...], "table": {scenario: {controller: n_success}}, "ratios": ...,
    "min_normal_force_after_ramp": {scenario: {controller: {"min_N", "seed"}}}}`` (the lifting normal force's
    smallest value after the smooth-step ramp, over the seeds' runs that lift).
    """
    from tqdm import tqdm

    from impact_lfd.cache import open_cache
    from impact_lfd.executors import backend_for
    from impact_lfd.params import Params

    params = params or Params()
    seeds = list(seeds)
    own = backend is None
    backend = backend_for(workers, dask, dask_timeout) if own else backend
    if cache is not None and not (backend.kind == "dask" and cache == "default"):
        c = open_cache(cache)
        cache = None if c is None else str(c.root)
    try:
        futs = [backend.executor.submit(_seed_job, s, params.to_dict(), scenarios, cache) for s in seeds]
        per_seed = [f.result() for f in tqdm(futs, desc="seeds", unit="seed", disable=not progress)]
    finally:
        if own:
            backend.shutdown()
    table: dict[str, dict[str, int]] = {}
    for r in per_seed:
        for sc, d in r["executions"].items():
            for ctl, m in d.items():
                table.setdefault(sc, {}).setdefault(ctl, 0)
                table[sc][ctl] += int(bool(m["success"]))
    # RS / baseline peak velocity error ratios per seed, and their medians and ranges over the seeds
    ratios: dict[str, dict[str, dict[str, Any]]] = {}
    for sc in table:
        for b in [c for c in table[sc] if c != "rs"]:
            for key in ("peak_velocity_error", "peak_velocity_error_demonstrated"):
                vals = []
                for r in per_seed:
                    d = r["executions"].get(sc, {})
                    rs, cl = d.get("rs", {}).get(key), d.get(b, {}).get(key)
                    if rs is not None and cl:
                        vals.append(rs / cl)
                if vals:
                    ratios.setdefault(sc, {}).setdefault(b, {})[key] = {
                        "median": float(np.median(vals)), "min": float(np.min(vals)), "max": float(np.max(vals)),
                        "n": len(vals)}
    # the smallest lifting normal force after the smooth-step ramp, per scenario and controller, over the seeds
    min_force: dict[str, dict[str, dict[str, Any]]] = {}
    for r in per_seed:
        for sc, d in r["executions"].items():
            for ctl, m in d.items():
                f = m.get("min_normal_force_after_ramp_N")
                cur = min_force.setdefault(sc, {}).get(ctl)
                if f is not None and (cur is None or f < cur["min_N"]):
                    min_force[sc][ctl] = {"min_N": float(f), "seed": r["seed"]}
    hits = [r["cache"] for r in per_seed if r.get("cache")]
    cached = {k: {st: sum(h[k] == st for h in hits) for st in ("hit", "miss", "corrupt")} for k in ("demos", "model")}
    return {"seeds": seeds, "n_seeds": len(seeds), "table": table, "ratios": ratios,
            "min_normal_force_after_ramp": min_force,
            "cache": cached if hits else None, "executor": backend.kind, "workers": backend.workers,
            "demos_success": int(sum(sum(r["demos_success"]) for r in per_seed)),
            "demos_total": int(sum(len(r["demos_success"]) for r in per_seed)), "per_seed": per_seed}
