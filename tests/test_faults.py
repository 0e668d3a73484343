"""Fault injection: each fault gives its typed error and exit code, and every file written before it is intact.

A QP made infeasible mid-rollout, a NaN in the plant state, a MuJoCo warning, a
truncated .npz, a demonstration missing its second impact, and SIGINT during
``reproduce``. (A killed sweep worker: tests/test_sweep.py.)
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import impact_lfd as il
from impact_lfd.cli import main
from impact_lfd.errors import QPError
from impact_lfd.params import Params


@pytest.fixture()
def files(tmp_path, seed0_demos, seed0_model):
    """A demonstrations file and a model file, written before the fault."""
    d, m = tmp_path / "demos.npz", tmp_path / "model.npz"
    il.save(il.DemoSet(seed0_demos, Params(), 0), d)
    seed0_model.save(m)
    return d, m


def _intact(d, m):
    assert len(il.load(d)) == 5
    assert il.load(m).promps[1].Z == Params().promp.Z[1]


def _last_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    return err[-1] if err else ""


def test_infeasible_qp_mid_rollout(files, tmp_path, monkeypatch, capsys):
    from impact_lfd.control import solvers

    real, calls = solvers.PiqpSolver.solve, {"n": 0}

    def solve(self, ws, ctx=None, mode=None):
        calls["n"] += 1
        if calls["n"] > 400:
            raise QPError(f"{ws.mode_qp.name} QP not solved (infeasible; injected)", t=ctx.t, mode=mode)
        return real(self, ws, ctx, mode)

    monkeypatch.setattr(solvers.PiqpSolver, "solve", solve)
    out = tmp_path / "run.npz"
    assert main(["execute", str(files[1]), "--out", str(out)]) == 3
    log = il.load(out)                                   # the samples up to the failure are kept
    assert not log.success and log.failure.startswith("QPError") and len(log) > 400
    assert f"t = {log.t[-1]:.4f} s" in log.failure          # kept up to the failing step
    _intact(*files)


@pytest.mark.parametrize("fault", ["nan", "warning"])
def test_plant_faults(files, tmp_path, monkeypatch, fault):
    import mujoco

    from impact_lfd.plant import MujocoPlant

    real, calls = MujocoPlant.step, {"n": 0}

    def step(self, u, f_box=None):
        calls["n"] += 1
        if calls["n"] == 300:
            if fault == "nan":
                self.data.qvel[0] = np.nan
            else:
                self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1
        return real(self, u, f_box)

    monkeypatch.setattr(MujocoPlant, "step", step)
    out = tmp_path / "run.npz"
    assert main(["execute", str(files[1]), "--out", str(out)]) == 3
    log = il.load(out)
    assert log.failure.startswith("SimulationDiverged") and len(log) >= 299
    assert ("BADQPOS" in log.failure or "BADQVEL" in log.failure) if fault == "nan" else "BADQACC" in log.failure
    assert f"starting at (t = {log.t[-1]:.4f} s)" in log.failure
    _intact(*files)


def test_truncated_npz(files, tmp_path, capsys):
    bad = tmp_path / "cut.npz"
    bad.write_bytes(files[1].read_bytes()[:1000])
    assert main(["execute", str(bad), "--out", str(tmp_path / "run.npz")]) == 2
    assert "cut.npz" in _last_line(capsys) and not (tmp_path / "run.npz").exists()
    _intact(*files)


def test_demonstration_missing_its_second_impact(files, tmp_path, seed0_demos, capsys):
    cut = seed0_demos[2]
    k = int(np.argmax(cut.t >= cut.events["first_shelf_contact"])) - 5
    from impact_lfd.log import RolloutLog

    short = RolloutLog(t=cut.t[:k], q=cut.q[:k], qd=cut.qd[:k], u=cut.u[:k], lambda_N=cut.lambda_N[:k],
                       lambda_T=cut.lambda_T[:k], delta=cut.delta[:k], mode=cut.mode[:k],
                       events={**cut.events, "first_shelf_contact": np.nan, "placed": np.nan},
                       first_ee=cut.first_ee, first_corner=None, success=False, failure="cut short")
    bad = tmp_path / "bad_demos.npz"
    il.save(il.DemoSet([*seed0_demos[:2], short, *seed0_demos[3:]], Params(), 0), bad)
    assert main(["learn", str(bad), "--out", str(tmp_path / "m2.npz")]) == 3
    line = _last_line(capsys)
    assert "MissingEventError" in line and "first_shelf_contact" in line
    assert not (tmp_path / "m2.npz").exists()
    assert len(il.load(bad)) == 5
    _intact(*files)


@pytest.mark.slow
def test_sigint_during_reproduce_leaves_complete_files(tmp_path):
    out = tmp_path / "rep"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    # SIGINT at its default in the child (a test run in the background of a shell inherits it ignored)
    proc = subprocess.Popen([sys.executable, "-m", "impact_lfd", "reproduce", "--out", str(out), "--no-video"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 300
    while time.time() < deadline and not (out / "model.npz").exists():
        time.sleep(0.2)
    assert (out / "model.npz").exists(), "reproduce did not reach the learning stage"
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err.decode()[-2000:]
    assert "interrupted" in err.decode()
    summary = json.loads((out / "summary.json").read_text())       # complete JSON, not a torn write
    assert summary["complete"] is False
    assert len(il.load(out / "demos.npz")) == 5 and il.load(out / "model.npz").promps
    for p in (out / "runs").glob("*.npz") if (out / "runs").exists() else ():
        il.load(p)
    assert not list(out.rglob("*.tmp*"))
