"""``impact-lfd sweep``: robustness maps of a learned model over a perturbation space, on any executor.

Each of ``--runs N`` perturbations is sampled from the space
(:mod:`impact_lfd.perturbations`; a Generator seeded with (seed, index)) and
run with every requested controller on the same values. The jobs go to a
:class:`concurrent.futures.Executor`: spawned local processes by default
(:func:`impact_lfd.executors.local_backend`, one BLAS thread each), or the workers
of a ``dask.distributed`` scheduler (``--dask ADDRESS``, the ``cluster``
extra): the executors of :mod:`impact_lfd.executors`, which ``reproduce`` and
the seed sweep use too. A job carries the model's bytes and their SHA-256 (:class:`ModelBlob`);
a worker loads each model once and keeps it in a cache keyed by that hash, so
no job relies on a path only one machine has.

Outputs in ``DIR``::

    runs.jsonl           one row per run, appended (flushed, fsynced) as each finishes
    sweep.json           success rates with Wilson 95 % intervals, bins over the mismatch, runs/min
    analysis.json        the intervals of all-success, the peak velocity error ratios, per-knob bins,
                         the timing calibration and its error, every invocation's rows, wall time, runs/min
                         and the machine's phase (``python_loop_ms``: a fixed Python loop's time [ms] before
                         the jobs and after the last, :func:`impact_lfd.bench.python_loop_ms`) and its
                         ``machine`` (CPU, cores, piqp's build: :func:`impact_lfd.bench.machine_info`)
    sweep_config.json    model hash, seed and space: a rerun must match it
    calibration.json     the timing calibration (spaces with mismatch_ms)
    figures/*.png        success and peak velocity error against the mismatch; success against each knob

The space says which task it perturbs (:attr:`~impact_lfd.perturbations.Space.family`); what the sweep
needs of that task -- the worker, the model loader, the default controllers -- is a :class:`SweepTask`
(:func:`sweep_task`): the planar one here, the ``dual_panda`` one in
:mod:`impact_lfd.dual_panda.perturbations` (its rows are the same, with this task's metrics).

A rerun of the same command skips the runs already in ``runs.jsonl`` (a larger
``--runs`` or more controllers add runs). A run that raises is a row with its
``error``; a worker process that dies stops the sweep with every finished row
kept.

Row fields: ``index`` (the perturbation), ``controller``, ``seed``, ``space``,
``perturbation`` (knob -> value, and the calibrated ``timing_shift_s``),
``requested_mismatch_ms``, ``mismatch_ms`` (measured: the run's first
end-effector contact minus the demonstrated mean first contact), ``success``,
``failure``, ``error``, ``metrics`` (:func:`impact_lfd.execution.metrics`),
``wall_s``, ``worker``, and the run settings ``detector`` (``--detector``, default
``contact``) and ``sensor_noise`` (``--sensor-noise``: [pos, vel] stds, or null).

The mismatch that bins a perturbation (the same for all its controllers) is
the requested one where the space sets it, else the mismatch measured in its
RS run (else in the run itself).
"""

from __future__ import annotations

import hashlib
import sys
import time
from collections.abc import Callable
from concurrent.futures import CancelledError, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import ImpactLfdError, InputError
from impact_lfd.executors import (  # noqa: F401  (re-exported: the sweep's executors are the package's)
    DASK_SCHEMES,
    Backend,
    ModelBlob,
    _shutdown,
    backend_for,
    cache_dir,
    check_dask_address,
    dask_backend,
    default_workers,
    load_blob,
    local_backend,
    pin_blas,
    worker_init,
    worker_name,
)
from impact_lfd.perturbations import (
    CALIBRATION_GRID,
    SHIFT_KEY,
    Space,
    calibration_table,
    knobs_of,
    measured_mismatch_ms,
    resolve_space,
    shift_for_mismatch,
)

ROWS, SUMMARY, ANALYSIS, CONFIG, CALIBRATION = ("runs.jsonl", "sweep.json", "analysis.json", "sweep_config.json",
                                                "calibration.json")
#: the controllers of a sweep unless told
DEFAULT_CONTROLLERS = ("rs", "classical", "classical_interim")
#: the controllers of a task-instance sweep (``generalization``) unless told
TASK_CONTROLLERS = ("rs",)
#: bins per axis of the task-instance success map (analysis.json "task_map", figures/success_map.png)
TASK_MAP_BINS = 10
#: the peak velocity error ratio is taken over |mismatch| >= this [ms]
RATIO_MIN_MISMATCH_MS = 20.0
#: bins per knob in analysis.json and the per-knob figure
KNOB_BINS = 6


class SweepStopped(ImpactLfdError):
    """The executor broke (a worker process died): the finished rows are kept; rerun to resume.

    Not a numerical failure: the command exits 1, as for a run that failed its task.
    """

    exit_code = 1


# --------------------------------------------------------------------------
# jobs (top-level functions: they run in spawned processes or on dask workers)

def run_row(spec: dict[str, Any], run) -> dict[str, Any]:
    """A sweep's row for ``spec``: ``run()`` returns its {mismatch_ms, success, failure, metrics}. Never raises:
    a run that raises is a row with its error. Any task's job (:class:`SweepTask`) builds its row here."""
    pin_blas()
    t0 = time.perf_counter()
    row = dict(spec)
    row.update(mismatch_ms=None, success=False, failure=None, error=None, metrics=None)
    try:
        row.update(run())
    except Exception as e:  # a run that raises is a row with its error; the sweep goes on
        row["error"] = f"{type(e).__name__}: {e}"
        row["failure"] = row["error"]
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = worker_name()
    return row


def run_job(blob: ModelBlob, spec: dict[str, Any]) -> dict[str, Any]:
    """Worker: one run (a perturbation with one controller); returns its row. Never raises."""
    from impact_lfd.perturbations import run_perturbed

    def run():
        model = load_blob(blob)
        params = run_params(model, spec.get("sensor_noise"))
        _, m = run_perturbed(model, spec["perturbation"], spec["controller"], params,
                             detector=spec.get("detector", "contact"))
        return dict(mismatch_ms=measured_mismatch_ms(m, model.provenance["task"]), success=bool(m["success"]),
                    failure=m["failure"], metrics=m)

    return run_row(spec, run)


def run_params(model, sensor_noise=None):
    """The model's parameters (None: as the model holds them), with ``sensor_noise`` = (pos, vel) stds applied."""
    if sensor_noise is None:
        return None
    from impact_lfd.params import Params

    p = Params.from_dict(model.params) if model.params else Params()
    pos, vel = (float(x) for x in sensor_noise)
    return p.replace(detector=p.detector.replace(sensor_noise_pos=pos, sensor_noise_vel=vel))


def check_detector(detector: str, sensor_noise=None) -> tuple[str, list[float] | None]:
    """``--detector`` and ``--sensor-noise`` (None or (pos, vel) stds >= 0): InputError with one line."""
    import math

    from impact_lfd.registry import DETECTORS

    DETECTORS.check([detector])
    if sensor_noise is None:
        return detector, None
    if detector == "contact":
        raise InputError("--sensor-noise applies to the kinematic detectors only (the contact detector reads "
                         f"the simulator's indentations); pick --detector {' or '.join(DETECTORS.names('kinematic'))}")
    try:
        pos, vel = (float(x) for x in sensor_noise)
    except (TypeError, ValueError):
        raise InputError(f"sensor noise {sensor_noise!r}: give (pos, vel), two stds in m and m/s") from None
    if not (math.isfinite(pos) and math.isfinite(vel) and pos >= 0 and vel >= 0):
        raise InputError(f"sensor noise {sensor_noise!r}: the stds must be finite and >= 0")
    return detector, [pos, vel]


def calibration_job(blob: ModelBlob, shift: float) -> tuple[float, float | None]:
    """Worker: one point of the timing calibration (:func:`impact_lfd.perturbations.calibration_point`)."""
    from impact_lfd.perturbations import calibration_point

    pin_blas()
    return shift, calibration_point(load_blob(blob), shift)


# --------------------------------------------------------------------------
# inputs


def check_controllers(controllers, task: SweepTask | None = None) -> list[str]:
    """``--controllers``: a comma-separated list (or sequence) of registered controllers, no repeats (the
    planar registry's, or ``task``'s)."""
    from impact_lfd.registry import CONTROLLERS

    default = task.controllers if task is not None else DEFAULT_CONTROLLERS
    names = [c.strip() for c in controllers.split(",")] if isinstance(controllers, str) else list(controllers)
    if not names or any(not c for c in names):
        raise InputError(f"--controllers {controllers!r}: give a comma-separated list, e.g. "
                         f"{','.join(default)}")
    if len(set(names)) != len(names):
        raise InputError(f"--controllers {controllers!r} names a controller twice")
    if task is None or task.name == "planar":
        return CONTROLLERS.check(names)
    bad = [c for c in names if c not in task.controllers]
    if bad:
        raise InputError(f"unknown {task.name} controller(s) {', '.join(map(repr, bad))}; valid: "
                         f"{', '.join(task.controllers)}")
    return names


# --------------------------------------------------------------------------
# what the sweep needs of a task


@dataclass(frozen=True)
class SweepTask:
    """What :func:`sweep` needs of the task a space perturbs (:attr:`Space.family`).

    Attributes:
        name: the task (``planar``, ``dual_panda``).
        job: the worker, a top-level function (model blob, spec) -> row that never raises.
        loader: model file path -> model (None: the planar :func:`impact_lfd.learning.load_model`).
        controllers: the controllers of a sweep unless told (and, for a task other than planar, the only
            valid ones).
        detectors: does the task take ``--detector`` / ``--sensor-noise`` (else the contact events only)?
    """

    name: str
    job: Callable[..., dict[str, Any]]
    loader: Callable[..., Any] | None
    controllers: tuple[str, ...]
    detectors: bool = True


#: the planar task's (as every task module holds its ``SWEEP_TASK``)
SWEEP_TASK = SweepTask("planar", run_job, None, DEFAULT_CONTROLLERS)
#: the tasks a sweep runs -> the module holding its :class:`SweepTask` as ``SWEEP_TASK`` (planar: this one)
SWEEP_TASKS = {"planar": __name__, "dual_panda": "impact_lfd.dual_panda.perturbations"}


def sweep_task(name: str) -> SweepTask:
    """The :class:`SweepTask` of ``name`` (:data:`SWEEP_TASKS`)."""
    from impact_lfd.registry import task_part

    return task_part(SWEEP_TASKS, name, "SWEEP_TASK", "the sweep runs")


#: what a rerun must match, and the value a config written before the key existed had
_CONFIG_KEYS = {"model_sha256": None, "seed": None, "space": None, "detector": "contact", "sensor_noise": None}


def _check_config(out: Path, config: dict[str, Any]) -> None:
    import json

    from impact_lfd.io import write_json

    p = out / CONFIG
    if p.exists():
        old = json.loads(p.read_text())
        diff = [k for k, dflt in _CONFIG_KEYS.items() if old.get(k, dflt) != config[k]]
        if diff:
            raise InputError(f"{out} holds a sweep with another {', '.join(diff)}; choose another --out "
                             "(a rerun must use the same model, --seed, --space, --detector and --sensor-noise)")
    else:
        write_json(p, config)


# --------------------------------------------------------------------------
# the timing calibration (cached by the model's hash)


def timing_calibration(blob: ModelBlob, backend: Backend | None, out: Path | None = None,
                       progress: bool = False) -> dict[str, Any]:
    """The calibration table of ``blob``'s model (:func:`impact_lfd.perturbations.calibration_table`).

    Read from ``out/calibration.json`` or the cache when one for this model and
    grid exists; else measured, one job per grid point, on ``backend`` (or here).
    """
    import json

    from impact_lfd.io import write_json

    grid = [float(x) for x in CALIBRATION_GRID]
    key = hashlib.sha256(json.dumps(grid).encode()).hexdigest()[:12]
    cached = cache_dir() / "calibration" / f"{blob.sha256}-{key}.json"
    for p in ([out / CALIBRATION] if out else []) + [cached]:
        if p.exists():
            t = json.loads(p.read_text())
            if t.get("model_sha256") == blob.sha256 and t.get("grid_s") == grid:
                if out and p != out / CALIBRATION:
                    write_json(out / CALIBRATION, t)
                return t
    t0 = time.perf_counter()
    if backend is None:
        res = [calibration_job(blob, s) for s in grid]
    else:
        ref = backend.ref(blob)
        futs = [backend.executor.submit(calibration_job, ref, s) for s in grid]
        res = [f.result() for f in futs]
    if progress:
        print(f"sweep: timing calibration, {len(grid)} runs in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    got = dict(res)
    table = calibration_table(grid, [got[s] for s in grid])
    table.update(model_sha256=blob.sha256, grid_s=grid)
    cached.parent.mkdir(parents=True, exist_ok=True)
    write_json(cached, table)
    if out:
        write_json(out / CALIBRATION, table)
    return table


# --------------------------------------------------------------------------
# the sweep


def _key(row) -> tuple[int, str]:
    return int(row["index"]), str(row["controller"])


def plan(space: Space, runs: int, seed: int, calibration: dict[str, Any] | None = None) -> list[dict[str, float]]:
    """The perturbations 0..runs-1 (with the calibrated shift where the space has mismatch_ms)."""
    out = []
    for i in range(runs):
        v = space.sample(seed, i)
        if "mismatch_ms" in v:
            if calibration is None:
                raise InputError(f"space {space.name!r} sets mismatch_ms: it needs the timing calibration")
            v[SHIFT_KEY] = shift_for_mismatch(calibration, v["mismatch_ms"])
        out.append(v)
    return out


def sweep(model, runs: int, seed: int, out, *, space="default", controllers=None,
          workers: int | None = None, dask: str | None = None, dask_timeout: float = 10.0,
          backend: Backend | None = None, figures: bool = True, progress: bool = True, detector: str = "contact",
          sensor_noise=None) -> dict[str, Any]:
    """Run (or resume) a sweep into ``out``; returns the content of ``sweep.json``.

    Args:
        model: the learned model file (.npz).
        runs: the number of perturbations (each run with every controller).
        space: a registered space, a TOML file or a :class:`~impact_lfd.perturbations.Space`.
        controllers: the controllers (default :data:`DEFAULT_CONTROLLERS`; ``rs`` for a task-instance space
            such as ``generalization``, whose runs are labelled CONTROLLER:conditioned and
            CONTROLLER:unconditioned, :meth:`~impact_lfd.perturbations.Space.labels`).
        workers: local processes (default: every core); not with ``dask``.
        dask: the address of a dask.distributed scheduler.
        backend: an executor of the caller's (kept open); overrides workers and dask.
        detector: the registered impact detector of every run's mode switches (default ``contact``); the
            timing calibration keeps ``contact`` (it measures the physical first contact), a row's
            ``mismatch_ms`` is the run's own (detected) first contact.
        sensor_noise: (pos, vel) stds [m, m/s] of the noise a kinematic detector sees (default none).
    """
    from impact_lfd.io import check_output_dir, write_json
    from impact_lfd.rows import RowWriter, read_rows

    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise InputError(f"--runs must be an integer >= 1, got {runs!r}")
    if not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {seed!r}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"--workers must be an integer >= 1, got {workers!r}")
    if workers is not None and dask:
        raise InputError("--workers sets local processes; with --dask the cluster's workers run the jobs")
    space = resolve_space(space)
    task = sweep_task(space.family)
    if controllers is None:
        controllers = TASK_CONTROLLERS if space.task else task.controllers
    controllers = space.labels(check_controllers(controllers, task))
    if not task.detectors and (detector != "contact" or sensor_noise is not None):
        raise InputError(f"the {task.name} task runs on its contact events only; drop --detector and --sensor-noise")
    detector, sensor_noise = check_detector(detector, sensor_noise)
    if dask:
        check_dask_address(dask)
    blob = ModelBlob.from_path(model)
    load_blob(blob, loader=task.loader)  # a readable model file of the space's task, before anything starts
    out = check_output_dir(out)
    _check_config(out, {"model_sha256": blob.sha256, "seed": seed, "space": space.to_dict(), "detector": detector,
                        "sensor_noise": sensor_noise})
    rows_path = out / ROWS
    rows = {}
    for r in read_rows(rows_path):
        rows.setdefault(_key(r), r)
    from impact_lfd.bench import machine_info, python_loop_ms

    # the machine's phase (its speed drifts with other tenants' load): a fixed Python loop, before and after
    loop_ms = [python_loop_ms(3)]
    t_all = time.perf_counter()
    own = backend is None
    if own:
        backend = backend_for(workers, dask, dask_timeout)
    stopped: BaseException | None = None
    n_new, t_first, t_last = 0, None, None
    try:
        cal = timing_calibration(blob, backend, out, progress) if space.calibrated else None
        perts = plan(space, runs, seed, cal)
        todo = [(i, c) for i in range(runs) for c in controllers if (i, c) not in rows]
        if progress:
            print(f"sweep: {len(todo)} of {runs * len(controllers)} runs to do ({len(rows)} rows in {rows_path}); "
                  f"{backend.workers} {backend.kind} worker(s)", file=sys.stderr)
            if backend.note:
                print(f"sweep: {backend.note}", file=sys.stderr)
        if todo:
            from tqdm import tqdm

            ref = backend.ref(blob)
            t_first = time.perf_counter()
            futs = {}
            for i, c in todo:
                spec = {"index": i, "controller": c, "seed": seed, "space": space.name, "perturbation": perts[i],
                        "requested_mismatch_ms": perts[i].get("mismatch_ms"), "detector": detector,
                        "sensor_noise": sensor_noise}
                futs[backend.executor.submit(task.job, ref, spec)] = spec
            with RowWriter(rows_path) as w:
                for fut in tqdm(as_completed(futs), total=len(futs), desc="sweep", unit="run",
                                disable=not progress):
                    spec = futs[fut]
                    try:
                        row = fut.result()
                    except BrokenProcessPool as e:
                        stopped = e
                        break
                    except CancelledError:
                        continue
                    except Exception as e:  # the executor lost the job (a dask worker killed it, ...)
                        row = {**spec, "mismatch_ms": None, "success": False, "failure": None, "metrics": None,
                               "error": f"{type(e).__name__}: {e}", "wall_s": None, "worker": None}
                        row["failure"] = row["error"]
                    w.write(row)
                    rows[_key(row)] = row
                    n_new += 1
                    t_last = time.perf_counter()
        # with every job done and the workers idle (after their shutdown they may still be exiting); not
        # counted in the wall time
        t_loop = time.perf_counter()
        loop_ms.append(python_loop_ms(3))
        t_all += time.perf_counter() - t_loop
    finally:
        if own:
            backend.shutdown()
    rpm = (60.0 * n_new / (t_last - t_first)) if n_new and t_last > t_first else None
    history = _invocations(out)
    if rpm is None and history:
        rpm = history[-1]["runs_per_min"]
    wall = time.perf_counter() - t_all
    if n_new:
        info = machine_info()
        history.append({"new_rows": n_new, "wall_s": wall, "runs_per_min": rpm, "workers": backend.workers,
                        "executor": backend.kind, "controllers": list(controllers), "runs": runs,
                        "python_loop_ms": loop_ms if len(loop_ms) == 2 else None,
                        # this process's machine (a dask cluster's workers may run on others)
                        "machine": {k: info[k] for k in ("cpu", "cores", "piqp_build") if k in info}})
    mine = [rows[k] for k in sorted(rows) if k[0] < runs and k[1] in controllers]
    summary = summarize(mine, runs, space, controllers, rpm, backend.workers, backend.kind)
    analysis = analyze(mine, runs, space, controllers, cal)
    analysis.update(seed=seed, model_sha256=blob.sha256, wall_s=wall, new_rows=n_new, invocations=history,
                    detector=detector, sensor_noise=sensor_noise)
    write_json(out / SUMMARY, summary)
    write_json(out / ANALYSIS, analysis)
    if figures and mine:
        from impact_lfd.plots_sweep import plot_sweep

        plot_sweep(mine, summary, analysis, space, out / "figures")
    if stopped is not None:
        raise SweepStopped(f"a worker process died ({type(stopped).__name__}); {len(mine)} of "
                           f"{runs * len(controllers)} runs are in {rows_path}: rerun the same command to finish")
    return summary


def _invocations(out: Path) -> list[dict[str, Any]]:
    """The earlier invocations that added rows to ``out`` (from its analysis.json and sweep.json)."""
    import json

    try:
        prev = json.loads((out / ANALYSIS).read_text())
        summ = json.loads((out / SUMMARY).read_text())
    except (OSError, ValueError):
        return []
    if "invocations" in prev:
        return list(prev["invocations"])
    if not prev.get("new_rows"):     # written before invocations were recorded: its last one
        return []
    return [{"new_rows": prev["new_rows"], "wall_s": prev.get("wall_s"), "runs_per_min": summ.get("runs_per_min"),
             "workers": summ.get("workers"), "executor": summ.get("executor"), "controllers": prev.get("controllers"),
             "runs": prev.get("runs")}]


# --------------------------------------------------------------------------
# summaries


def wilson(k: int, n: int) -> list[float] | None:
    """The Wilson 95 % interval of k successes in n (scipy); None for n = 0."""
    if n == 0:
        return None
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return [float(ci.low), float(ci.high)]


def peak_velocity_error(row) -> float | None:
    """The run's peak velocity error near the impacts [m/s] (None: no impact, or the run raised)."""
    m = row.get("metrics") or {}
    return (m.get("peak_error_near_impacts") or {}).get("velocity")


def bin_mismatch(rows: list[dict[str, Any]]) -> dict[tuple[int, str], float | None]:
    """Per run, the mismatch [ms] its perturbation is binned by (see the module docstring)."""
    by_index: dict[int, dict[str, dict]] = {}
    for r in rows:
        by_index.setdefault(int(r["index"]), {})[r["controller"]] = r
    out = {}
    for r in rows:
        if r.get("requested_mismatch_ms") is not None:
            v = r["requested_mismatch_ms"]
        else:
            rs = by_index[int(r["index"])].get("rs")
            v = rs.get("mismatch_ms") if rs is not None else r.get("mismatch_ms")
        out[_key(r)] = None if v is None else float(v)
    return out


def _binned(rows, values, edges) -> dict[str, list]:
    e = np.asarray(edges, float)
    nb = len(e) - 1
    ok, n = [0] * nb, [0] * nb
    pv: list[list[float]] = [[] for _ in range(nb)]
    for r in rows:
        v = values.get(_key(r))
        if v is None or not e[0] <= v <= e[-1]:
            continue
        b = min(int(np.searchsorted(e, v, side="right")) - 1, nb - 1)
        n[b] += 1
        ok[b] += int(bool(r["success"]))
        p = peak_velocity_error(r)
        if p is not None:
            pv[b].append(p)
    return {"runs": n, "success_rate": [k / m if m else None for k, m in zip(ok, n, strict=True)],
            "ci95": [wilson(k, m) for k, m in zip(ok, n, strict=True)],
            "peak_vel_error_median": [float(np.median(x)) if x else None for x in pv],
            "peak_vel_error_p90": [float(np.percentile(x, 90)) if x else None for x in pv]}


def summarize(rows: list[dict[str, Any]], runs: int, space: Space, controllers, runs_per_min, workers: int,
              executor: str) -> dict[str, Any]:
    """``sweep.json`` of the rows (the issue's schema)."""
    mis = bin_mismatch(rows)
    ctl: dict[str, Any] = {}
    bins: dict[str, Any] = {"variable": "mismatch_ms", "edges": list(space.edges)}
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        k = sum(bool(r["success"]) for r in mine)
        ctl[c] = {"runs": len(mine), "success_rate": k / len(mine) if mine else None, "ci95": wilson(k, len(mine))}
        b = _binned(mine, mis, space.edges)
        bins[c] = {key: b[key] for key in ("success_rate", "ci95", "peak_vel_error_median", "peak_vel_error_p90")}
    return {"runs": runs, "space": space.name, "controllers": ctl, "bins": bins, "runs_per_min": runs_per_min,
            "workers": workers, "executor": executor}


def all_success_interval(points: list[tuple[float, bool]]) -> dict[str, Any]:
    """The interval of mismatch around 0 over which every run succeeded, and the nearest failures.

    ``points``: (mismatch [ms], success). The interval spans the successful
    runs between the nearest failure below 0 and the nearest at or above 0.
    """
    fails = [m for m, s in points if not s]
    below = max((m for m in fails if m < 0), default=None)
    above = min((m for m in fails if m >= 0), default=None)
    inside = [m for m, s in points if s and (below is None or m > below) and (above is None or m < above)]
    return {"interval_ms": [min(inside), max(inside)] if inside else None, "runs_inside": len(inside),
            "nearest_failure_below_ms": below, "nearest_failure_above_ms": above,
            "runs": len(points), "failures": len(fails)}


def analyze(rows: list[dict[str, Any]], runs: int, space: Space, controllers,
            calibration: dict[str, Any] | None = None) -> dict[str, Any]:
    """``analysis.json``: what the README reports beyond ``sweep.json``."""
    mis = bin_mismatch(rows)
    by = {c: {int(r["index"]): r for r in rows if r["controller"] == c} for c in controllers}
    out: dict[str, Any] = {"runs": runs, "space": space.to_dict(), "controllers": list(controllers),
                           "rows": len(rows), "mismatch": {
                               "binned_by": "requested" if "mismatch_ms" in space.knobs else "measured in RS's run",
                               "unbinned": {c: sum(mis[_key(r)] is None for r in by[c].values())
                                            for c in controllers}},
                           "errors": {c: sum(r.get("error") is not None for r in by[c].values()) for c in controllers}}
    out["all_success"] = {c: all_success_interval([(mis[_key(r)], bool(r["success"])) for r in by[c].values()
                                                   if mis[_key(r)] is not None]) for c in controllers}
    if "rs" in controllers:
        ratio = {"min_abs_mismatch_ms": RATIO_MIN_MISMATCH_MS}
        for b in [c for c in controllers if c != "rs"]:
            pairs, missing = [], 0
            rs_v, b_v = [], []
            for i, r in by["rs"].items():
                m = mis[_key(r)]
                if m is None or abs(m) < RATIO_MIN_MISMATCH_MS or i not in by[b]:
                    continue
                x, y = peak_velocity_error(r), peak_velocity_error(by[b][i])
                if x is not None:
                    rs_v.append(x)
                if y is not None:
                    b_v.append(y)
                if x is None or y is None:
                    missing += 1
                elif x > 0:
                    pairs.append(y / x)
            ratio[b] = {"ratio_of_medians": (float(np.median(b_v) / np.median(rs_v)) if rs_v and b_v else None),
                        "median_of_ratios": float(np.median(pairs)) if pairs else None,
                        "rs_median": float(np.median(rs_v)) if rs_v else None,
                        "baseline_median": float(np.median(b_v)) if b_v else None,
                        "pairs": len(pairs), "without_impact": missing}
        out["peak_vel_error_ratio"] = ratio
    knobs = {}
    for k, lo, hi in space.variables:
        if hi <= lo:
            continue
        edges = np.linspace(lo, hi, KNOB_BINS + 1).tolist()
        vals = {_key(r): float(r["perturbation"][k]) for r in rows}
        per = {"unit": knobs_of(space.family)[k].unit, "edges": edges}
        for c in controllers:
            b = _binned(list(by[c].values()), vals, edges)
            per[c] = {key: b[key] for key in ("runs", "success_rate", "ci95")}
        knobs[k] = per
    out["by_knob"] = knobs
    if space.task:
        out["task_map"] = task_map(rows, space, controllers)
    if calibration is not None:
        cal = {k: calibration[k] for k in ("shift_s", "measured_ms", "monotone", "controller")}
        err = {}
        for c in controllers:
            d = [r["mismatch_ms"] - r["requested_mismatch_ms"] for r in by[c].values()
                 if r.get("mismatch_ms") is not None and r.get("requested_mismatch_ms") is not None]
            a = np.abs(d)
            err[c] = {"runs": len(d), "mean_ms": float(np.mean(d)) if d else None,
                      "median_abs_ms": float(np.median(a)) if d else None,
                      "p95_abs_ms": float(np.percentile(a, 95)) if d else None,
                      "max_abs_ms": float(np.max(a)) if d else None}
        cal["error"] = err
        out["calibration"] = cal
    return out


def task_map(rows: list[dict[str, Any]], space: Space, labels) -> dict[str, Any]:
    """Success over the task instances (box x offset x shelf height offset), binned on a
    :data:`TASK_MAP_BINS` square grid, per run label; and the perturbations where RS conditioned succeeds
    and the unconditioned mean fails (and the other way round).

    Grids are indexed [shelf][box]; an empty cell is None.
    """
    from impact_lfd.perturbations import TASK_KNOBS

    rng = {k: (lo, hi) for k, lo, hi in space.variables}
    fixed = dict(space.fixed)
    axes = {}
    for k in TASK_KNOBS:
        lo, hi = rng.get(k, (fixed.get(k, 0.0), fixed.get(k, 0.0)))
        nb = TASK_MAP_BINS if hi > lo else 1
        axes[k] = np.linspace(lo, hi, nb + 1) if hi > lo else np.array([lo - 0.5, lo + 0.5])
    ex, eh = axes["task_box_dx_mm"], axes["task_shelf_dh_mm"]

    def cell(r):
        p = r["perturbation"]
        i = min(max(int(np.searchsorted(ex, p.get("task_box_dx_mm", 0.0), side="right")) - 1, 0), len(ex) - 2)
        j = min(max(int(np.searchsorted(eh, p.get("task_shelf_dh_mm", 0.0), side="right")) - 1, 0), len(eh) - 2)
        return j, i

    out: dict[str, Any] = {"box_x_offset_edges_mm": ex.tolist(), "shelf_height_offset_edges_mm": eh.tolist(),
                           "box_x_offsets_mm": (0.5 * (ex[1:] + ex[:-1])).tolist(),
                           "shelf_height_offsets_mm": (0.5 * (eh[1:] + eh[:-1])).tolist()}
    by = {c: {int(r["index"]): r for r in rows if r["controller"] == c} for c in labels}
    for c in labels:
        n = np.zeros((len(eh) - 1, len(ex) - 1), int)
        k = np.zeros_like(n)
        for r in by[c].values():
            j, i = cell(r)
            n[j, i] += 1
            k[j, i] += int(bool(r["success"]))
        out[c] = {"runs": n.tolist(), "successes": k.tolist(),
                  "success_rate": [[(k[j, i] / n[j, i]) if n[j, i] else None for i in range(n.shape[1])]
                                   for j in range(n.shape[0])],
                  "out_of_range": sum(str(r.get("error") or "").startswith("ConditioningError")
                                      for r in by[c].values())}
    cond, unc = by.get("rs:conditioned"), by.get("rs:unconditioned")
    if cond is not None and unc is not None:
        both = sorted(set(cond) & set(unc))

        def pt(i):
            p = cond[i]["perturbation"]
            return [p.get("task_box_dx_mm", 0.0), p.get("task_shelf_dh_mm", 0.0)]

        out["rs_conditioned_only"] = [pt(i) for i in both if cond[i]["success"] and not unc[i]["success"]]
        out["rs_unconditioned_only"] = [pt(i) for i in both if unc[i]["success"] and not cond[i]["success"]]
        inner = [i for i in both if all(abs(v) <= 50.0 + 1e-9 for v in pt(i))]
        out["within_50mm"] = {"perturbations": len(inner),
                              "rs:conditioned": sum(bool(cond[i]["success"]) for i in inner),
                              "rs:unconditioned": sum(bool(unc[i]["success"]) for i in inner)}
    return out


def load_sweep_dir(path, family: str | None = None) -> dict[str, Any]:
    """A finished sweep's output directory, read for a report: ``{"sweep", "analysis", "rows", "family",
    "figures"}`` (``figures``: its PNGs). One clear error otherwise.

    Args:
        family: the task the sweep's space must perturb (``planar``, ``dual_panda``), or any.

    Raises:
        InputError: not a sweep's directory (no ``sweep.json`` or ``analysis.json``, not JSON), or a space
            of another task.
    """
    import json

    from impact_lfd.registry import SPACES
    from impact_lfd.rows import read_rows

    d = Path(path)
    hint = "pass the --out directory of a finished `impact-lfd sweep` (it holds sweep.json and analysis.json)"
    got = {}
    for name in (SUMMARY, ANALYSIS):
        try:
            got[name] = json.loads((d / name).read_text())
        except FileNotFoundError:
            raise InputError(f"--sweep {str(path)!r}: no {name} there; {hint}") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"--sweep {str(path)!r}: {name} is not readable JSON ({type(e).__name__}); {hint}") \
                from None
    sw = got[SUMMARY]
    if not isinstance(sw, dict) or not {"space", "runs", "controllers"} <= set(sw):
        raise InputError(f"--sweep {str(path)!r}: {SUMMARY} lacks space/runs/controllers; {hint}")
    fam = SPACES.get(sw["space"]).family if sw["space"] in SPACES.names() else None
    if family is not None and fam != family:
        raise InputError(f"--sweep {str(path)!r}: its space {sw['space']!r} perturbs the {fam or 'unknown'} task, "
                         f"not {family}; run `impact-lfd sweep --task {family} ...` and pass its --out")
    figs = sorted((d / "figures").glob("*.png")) if (d / "figures").is_dir() else []
    return {"sweep": sw, "analysis": got[ANALYSIS], "rows": read_rows(d / ROWS, repair=False), "family": fam,
            "figures": figs}


__all__ = ["ModelBlob", "Backend", "SweepTask", "sweep_task", "SWEEP_TASKS", "load_sweep_dir",
           "sweep", "summarize", "analyze", "wilson", "local_backend", "dask_backend",
           "check_dask_address", "check_controllers", "timing_calibration", "plan", "run_job", "SweepStopped"]
