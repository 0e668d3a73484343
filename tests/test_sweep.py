"""impact-lfd sweep: spaces, rows that survive a SIGKILL, failed runs, Dask = local, timing calibration, bad input."""

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from impact_lfd.cli import main
from impact_lfd.errors import InputError
from impact_lfd.executors import (
    DASK_COMPUTE_CONFIG,
    compute_config_note,
    dask_backend,
    dask_compute_env,
    local_cluster,
    worker_config,
)
from impact_lfd.params import Params
from impact_lfd.perturbations import (
    DEFAULT,
    SHIFT_KEY,
    DelayedStart,
    Space,
    build_run,
    calibration_point,
    load_space,
    resolve_space,
    shift_for_mismatch,
)
from impact_lfd.registry import CONTROLLERS, SPACES
from impact_lfd.rows import RowWriter, read_rows
from impact_lfd.sweep import Backend, ModelBlob, all_success_interval, sweep, timing_calibration, wilson

ROOT = Path(__file__).resolve().parents[1]
#: what differs between two runs of the same job: its timing and where it ran
VOLATILE = ("wall_s", "worker")


def _rows(d: Path) -> dict:
    rows = read_rows(d / "runs.jsonl")
    return {(r["index"], r["controller"]): {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}


def _thread_backend() -> Backend:
    ex = ThreadPoolExecutor(max_workers=1)
    return Backend(ex, "threads", 1, close=lambda: ex.shutdown(wait=True))


# --------------------------------------------------------------------------
# spaces and rows


def test_registered_spaces_and_reproducible_sampling():
    assert SPACES.names()[:3] == ["default", "timing", "disturbance"]
    d = SPACES.get("default")
    assert set(d.knobs) >= {"ee_dx1_mm", "box_dx_mm", "start_delay_ms", "box_mass_pct", "friction_pct",
                            "shelf_height_mm"}
    a, b = d.sample(3, 7), d.sample(3, 7)
    assert a == b and a != d.sample(3, 8) and a != d.sample(4, 7)
    for k, lo, hi in d.variables:
        assert lo <= a[k] <= hi
    assert SPACES.get("timing").calibrated and not d.calibrated


def test_toml_space(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('doc = "x"\nedges = [-20, 0, 20]\n[variables]\nmismatch_ms = [-20, 20]\n'
                 '[fixed]\nbox_mass_pct = 5\n')
    s = resolve_space(str(p))
    assert s.name == "mine" and s.edges == (-20.0, 0.0, 20.0) and s.calibrated
    assert s.sample(0, 0)["box_mass_pct"] == 5.0
    p.write_text('[variables]\nmass = [0, 1]\n')
    with pytest.raises(InputError, match="unknown knob"):
        load_space(p)


def test_build_run_changes_the_plant_only():
    p = Params()
    run = build_run({"box_mass_pct": 10.0, "friction_pct": -20.0, "shelf_height_mm": 20.0, "start_delay_ms": 30.0,
                     "ee_dx1_mm": 5.0, "box_dx_mm": -2.0}, p)
    assert run.plant_params.model.m_b == pytest.approx(1.1 * p.model.m_b)
    assert run.plant_params.model.mu_w == pytest.approx(0.8 * p.model.mu_w)
    assert run.plant_params.model.y_shelf == pytest.approx(p.model.y_shelf + 0.02)
    assert run.start_delay == pytest.approx(0.03)
    assert run.scenario.ee_offset[0] == pytest.approx(0.005) and run.scenario.box_dx == pytest.approx(-0.002)
    assert p.model.m_b == 1.0      # frozen: nothing changed in place


def test_delayed_start_holds_the_end_effectors(seed0_model):
    from impact_lfd.execution import make_controller
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.rollout import rollout

    p = Params()
    q0 = np.array(seed0_model.provenance["task"]["q0_mean"])
    log = rollout(MujocoPlant(p), DelayedStart(make_controller("rs", seed0_model, p), 0.05), p, q0, t_end=0.1)
    held = log.t < 0.05
    assert np.abs(log.q[held][:, 3:] - q0[3:]).max() < 1e-4
    assert np.abs(log.q[-1, 3:] - q0[3:]).max() > 1e-3      # and they move after


def test_rows_survive_a_truncated_last_line(tmp_path):
    p = tmp_path / "r.jsonl"
    with RowWriter(p) as w:
        w.write({"a": 1})
        w.write({"a": float("nan")})
    with p.open("a") as f:
        f.write('{"a": 3, "b"')          # a writer killed mid-line
    assert read_rows(p) == [{"a": 1}, {"a": None}]
    with RowWriter(p) as w:
        w.write({"a": 4})
    assert read_rows(p) == [{"a": 1}, {"a": None}, {"a": 4}]


def test_wilson_and_all_success_interval():
    lo, hi = wilson(10, 10)
    assert hi == pytest.approx(1.0) and 0.69 < lo < 0.73    # 0.722 (Wilson, not the exact 0.692)
    assert wilson(0, 0) is None
    pts = [(-50.0, False), (-30.0, True), (-5.0, True), (10.0, True), (35.0, False), (40.0, True)]
    r = all_success_interval(pts)
    assert r["interval_ms"] == [-30.0, 10.0] and r["nearest_failure_below_ms"] == -50.0
    assert r["nearest_failure_above_ms"] == 35.0 and r["runs_inside"] == 3


# --------------------------------------------------------------------------
# failures, resume


def test_a_run_that_raises_is_a_row_and_the_sweep_finishes(model_file, tmp_path):
    def boom(model, params, solver=None):
        raise RuntimeError("boom")

    CONTROLLERS.register("boom", boom, "always raises (test)")
    try:
        s = sweep(model_file, 2, 0, tmp_path, controllers="rs,boom", backend=_thread_backend(), figures=False,
                  progress=False)
    finally:
        CONTROLLERS.unregister("boom")
    rows = _rows(tmp_path)
    assert sorted(rows) == [(0, "boom"), (0, "rs"), (1, "boom"), (1, "rs")]
    for i in (0, 1):
        assert rows[(i, "boom")]["error"] == "RuntimeError: boom" and rows[(i, "boom")]["success"] is False
        assert rows[(i, "rs")]["error"] is None and rows[(i, "rs")]["metrics"]["success"] is not None
    assert s["controllers"]["boom"] == {"runs": 2, "success_rate": 0.0, "ci95": wilson(0, 2)}
    analysis = json.loads((tmp_path / "analysis.json").read_text())
    assert analysis["errors"] == {"rs": 0, "boom": 2}
    # the invocation records the machine's phase: the fixed Python loop's time before and after [ms]
    (inv,) = analysis["invocations"]
    assert inv["new_rows"] == 4 and len(inv["python_loop_ms"]) == 2 and all(x > 0 for x in inv["python_loop_ms"])
    # and the machine it ran on (piqp's AVX-512 and AVX2 builds time apart)
    from impact_lfd.control.solvers import piqp_build

    assert inv["machine"]["piqp_build"] == piqp_build() and inv["machine"]["cores"] >= 1


def test_a_perturbation_that_raises_in_a_worker_is_a_row(model_file, tmp_path):
    space = tmp_path / "bad.toml"
    space.write_text("[fixed]\nbox_mass_pct = -150\n")     # a negative box mass: ParameterError in the worker
    s = sweep(model_file, 1, 0, tmp_path / "out", space=str(space), controllers="rs", workers=1, figures=False,
              progress=False)
    (row,) = _rows(tmp_path / "out").values()
    assert row["error"].startswith("ParameterError") and "m_b" in row["error"]
    assert s["controllers"]["rs"]["runs"] == 1 and s["controllers"]["rs"]["success_rate"] == 0.0


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_and_signal(argv, env, rows_path: Path, sig, rows: int = 2) -> subprocess.Popen:
    """Start the sweep in its own process group; once ``rows`` rows are written, send ``sig`` to the group
    (SIGKILL: the sweep and its workers die; SIGINT: Ctrl-C in a terminal)."""
    # SIGINT back at its default in the child: a test run started in the background of a non-interactive
    # shell inherits it ignored, and Python then installs no KeyboardInterrupt handler
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 120:
            if rows_path.exists() and len(rows_path.read_text().splitlines()) >= rows:
                break
            assert proc.poll() is None, "the sweep ended before it could be stopped"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, sig)
    return proc


def _argv(model_file, out: Path, runs: int) -> list[str]:
    return [sys.executable, "-m", "impact_lfd", "sweep", str(model_file), "--runs", str(runs), "--seed", "1",
            "--out", str(out), "--workers", "1", "--controllers", "rs", "--no-figures"]


def test_killed_sweep_resumes_with_every_run_once(model_file, tmp_path):
    out = tmp_path / "out"
    argv = _argv(model_file, out, 5)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    rows_path = out / "runs.jsonl"
    proc = _start_and_signal(argv, env, rows_path, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    n_killed = len(read_rows(rows_path, repair=False))
    assert 2 <= n_killed < 5
    with rows_path.open("a") as f:                   # as if it died mid-row
        f.write('{"index": 4, "controller": "rs", "seed"')
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    keys = [(row["index"], row["controller"]) for row in read_rows(rows_path)]
    assert sorted(keys) == [(i, "rs") for i in range(5)]          # every run exactly once
    assert rows_path.read_text().count("\n") == 5
    assert json.loads((out / "sweep.json").read_text())["controllers"]["rs"]["runs"] == 5


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the worker processes through /proc")
def test_a_killed_worker_keeps_every_finished_row_and_a_rerun_finishes(model_file, tmp_path):
    """Fault injection: one worker process is SIGKILLed mid-sweep; the sweep stops with exit 1 and one line,
    every finished row is intact, and a rerun does each remaining run once."""
    out = tmp_path / "out"
    argv = _argv(model_file, out, 6)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    rows_path = out / "runs.jsonl"
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    killed = False
    while time.monotonic() - t0 < 120 and proc.poll() is None:
        if rows_path.exists() and len(rows_path.read_text().splitlines()) >= 2:
            workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()
                       .replace("\0", " ")] if _children(proc.pid) else []
            if workers:
                os.kill(workers[0], signal.SIGKILL)
                killed = True
                break
        time.sleep(0.02)
    assert killed, "no worker process to kill"
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("impact-lfd:"), err
    before = read_rows(rows_path, repair=False)
    assert 2 <= len(before) < 6
    assert len({r["index"] for r in before}) == len(before)                 # no duplicate
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    keys = sorted((row["index"], row["controller"]) for row in read_rows(rows_path))
    assert keys == [(i, "rs") for i in range(6)]                           # every run exactly once


def test_ctrl_c_keeps_the_rows_and_says_so(model_file, tmp_path):
    out = tmp_path / "out"
    argv = _argv(model_file, out, 4)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    rows_path = out / "runs.jsonl"
    proc = _start_and_signal(argv, env, rows_path, signal.SIGINT, rows=1)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] .startswith("impact-lfd: interrupted"), err
    assert "Traceback" not in err
    text = rows_path.read_text()
    assert text.endswith("\n") and len(read_rows(rows_path, repair=False)) == text.count("\n") >= 1
    assert subprocess.run(argv, env=env, capture_output=True, timeout=300).returncode == 0
    assert sorted((r["index"], r["controller"]) for r in read_rows(rows_path)) == [(i, "rs") for i in range(4)]


# --------------------------------------------------------------------------
# Dask


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_rows(model_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    kw = dict(controllers="rs,classical", figures=False, progress=False)
    local = sweep(model_file, 3, 2, tmp_path / "local", workers=2, **kw)
    with local_cluster(2) as cluster, distributed.Client(cluster) as client:
        # the workers run with the compute settings (the nannies pass the configuration on)
        assert list(client.run(worker_config).values()) == [DASK_COMPUTE_CONFIG] * 2
        with dask_backend(cluster.scheduler_address) as backend:
            assert backend.note is None
        on_dask = sweep(model_file, 3, 2, tmp_path / "dask", dask=cluster.scheduler_address, **kw)
    with local_cluster(1, config={}) as cluster, dask_backend(cluster.scheduler_address) as backend:
        assert backend.note.startswith("1 of 1 dask workers run dask's default housekeeping")
    assert local["executor"] == "processes" and on_dask["executor"] == "dask" and on_dask["workers"] == 2
    a, b = _rows(tmp_path / "local"), _rows(tmp_path / "dask")
    assert len(a) == 6 and a == b
    assert {k: v for k, v in local.items() if k not in ("runs_per_min", "executor")} == \
        {k: v for k, v in on_dask.items() if k not in ("runs_per_min", "executor")}


def test_compute_config_note_names_the_workers_off_the_config():
    other = dict(DASK_COMPUTE_CONFIG, **{"distributed.worker.profile.enabled": True})
    assert compute_config_note({"a": dict(DASK_COMPUTE_CONFIG), "b": dict(DASK_COMPUTE_CONFIG)}) is None
    assert compute_config_note({"a": dict(DASK_COMPUTE_CONFIG), "b": other}).startswith("1 of 2 dask workers")


def test_dask_compute_env_reads_back_as_the_config():
    dask = pytest.importorskip("dask")
    env = dask_compute_env()
    assert all(k.startswith("DASK_DISTRIBUTED__") for k in env)
    # what `dask worker` started with these variables reads
    got = dask.config.collect_env(env)
    assert {k: dask.config.get(k, config=got) for k in DASK_COMPUTE_CONFIG} == DASK_COMPUTE_CONFIG
    # and every key is one dask knows (a misspelt key would be silently ignored by dask)
    for k in DASK_COMPUTE_CONFIG:
        dask.config.get(k)


# --------------------------------------------------------------------------
# the timing calibration


@pytest.mark.slow
def test_timing_calibration_within_5_ms(seed0_model, model_file, capsys):
    table = timing_calibration(ModelBlob.from_path(model_file), None)
    assert table["monotone"]
    requested = [-60.0, -47.3, -31.1, -12.7, -2.2, 0.0, 1.4, 7.9, 26.6, 41.8, 60.0]
    errors = []
    for r in requested:
        measured = calibration_point(seed0_model, shift_for_mismatch(table, r))
        errors.append(measured - r)
    with capsys.disabled():
        print(f"\ntiming calibration: requested - measured max |error| {max(map(abs, errors)):.2f} ms "
              f"over {len(requested)} points in [-60, 60] ms")
    assert max(map(abs, errors)) <= 5.0, errors
    # the timing space uses it: perturbation 0 of a sweep carries its calibrated shift
    from impact_lfd.sweep import plan

    (v,) = plan(SPACES.get("timing"), 1, 0, table)
    assert v[SHIFT_KEY] == shift_for_mismatch(table, v["mismatch_ms"])


# --------------------------------------------------------------------------
# bad input: one line, exit code 2


def _bad(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("extra, needle", [
    (["--runs", "0"], "--runs: count (a positive integer) must be an integer >= 1, got '0'"),
    (["--runs", "many"], "must be an integer >= 1, got 'many'"),
    (["--workers", "0"], "--workers: count (a positive integer) must be an integer >= 1"),
    (["--space", "nope"], "unknown perturbation space 'nope'; valid spaces: default, timing, disturbance"),
    (["--space", "missing.toml"], "no such file"),
    (["--space", "BAD_TOML"], "not valid TOML"),
    (["--space", "BAD_KNOB"], "unknown knob(s) 'mass'"),
    (["--controllers", "rs,nope"], "unknown controller(s) 'nope'; valid controllers: rs"),
    (["--controllers", ""], "give a comma-separated list"),
    (["--controllers", "rs,rs"], "names a controller twice"),
    (["--dask", "http://127.0.0.1:8786"], "'http' is not a dask.distributed scheme"),
    (["--dask", "somehost"], "give the scheduler as tcp://HOST:PORT"),
    (["--dask", "tcp://127.0.0.1:8786", "--workers", "2"], "with --dask the cluster's workers run the jobs"),
    (["--dask", "tcp://127.0.0.1:8786", "--dask-timeout", "0"], "positive number of seconds"),
])
def test_bad_values_are_one_line(extra, needle, model_file, tmp_path, capsys):
    extra = [_bad(tmp_path, "bad.toml", "[variables\nx = 1") if a == "BAD_TOML" else
             _bad(tmp_path, "knob.toml", "[variables]\nmass = [0, 1]\n") if a == "BAD_KNOB" else
             str(tmp_path / a) if a == "missing.toml" else a for a in extra]
    argv = ["sweep", str(model_file), "--runs", "2", "--out", str(tmp_path / "o"), *extra]
    if "--runs" in extra:
        argv[2:4] = []
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("impact-lfd: error: ") and needle in err[0], err
    assert not (tmp_path / "o" / "runs.jsonl").exists()


def test_dask_missing_or_unreachable_is_one_line(model_file, tmp_path, capsys, monkeypatch):
    argv = ["sweep", str(model_file), "--runs", "1", "--out", str(tmp_path / "o"), "--dask", "tcp://127.0.0.1:9",
            "--dask-timeout", "1"]
    pytest.importorskip("distributed")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no dask scheduler answered within 1 s" in err[0], err
    monkeypatch.setitem(sys.modules, "distributed", None)       # as if dask were not installed
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs dask.distributed, which is not installed" in err[0] and "[cluster]" in err[0]


def test_a_rerun_with_another_seed_is_refused(model_file, tmp_path):
    (tmp_path / "sweep_config.json").write_text(json.dumps({"model_sha256": "x", "seed": 0, "space": {}}))
    with pytest.raises(InputError, match="another model_sha256, space"):
        sweep(model_file, 1, 0, tmp_path, backend=_thread_backend(), progress=False)


def test_space_dataclass_rejects_bad_ranges():
    with pytest.raises(InputError, match="finite low <= high"):
        Space("x", "", (("box_mass_pct", 5.0, -5.0),))
    assert DEFAULT.to_dict()["variables"]["box_mass_pct"] == [-20.0, 20.0]
