"""The content-hash cache of demonstrations and learned models (impact_lfd.cache)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from impact_lfd.cache import DEMOS_FILES, MODEL_FILES, Cache, demos_key, model_key
from impact_lfd.cli import main
from impact_lfd.log import RolloutLog
from impact_lfd.params import Params


def _same_logs(a: list[RolloutLog], b: list[RolloutLog]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for k in RolloutLog.ARRAYS:
            u, v = getattr(x, k), getattr(y, k)
            assert u.dtype == v.dtype and u.shape == v.shape and u.tobytes() == v.tobytes(), k
        assert json.dumps(x.events) == json.dumps(y.events)
        assert (x.first_ee, x.first_corner, x.success, x.failure) == (y.first_ee, y.first_corner, y.success,
                                                                       y.failure)
        assert x.meta == y.meta


def _arrays(path) -> dict[str, bytes]:
    """Every array of a model/demos file but its JSON header (which records when and how it was written)."""
    with np.load(path) as z:
        return {k: z[k].tobytes() for k in z.files if not k.startswith("__")}


@pytest.fixture(scope="module")
def filled(tmp_path_factory, seed0_demos):
    """A cache holding seed 0's 5 demonstrations and their model, filled by a first (missing) call."""
    c = Cache(tmp_path_factory.mktemp("cache"))
    logs, d = c.demos(Params(), 0, 5)
    m = c.model(d)
    return c, logs, d, m


def test_a_second_call_hits_and_returns_the_same_bits(filled, seed0_demos, tmp_path):
    from impact_lfd.demos import save_demos
    from impact_lfd.learning import learn_command

    c, logs, d, m = filled
    assert (d.status, m.status) == ("miss", "miss")
    _same_logs(logs, seed0_demos)                  # the generated set is the usual one
    logs2, d2 = c.demos(Params(), 0, 5)
    m2 = c.model(d2)
    assert (d2.status, m2.status) == ("hit", "hit") and (d2.key, m2.key) == (d.key, m.key)
    _same_logs(logs2, seed0_demos)                 # loaded from the cache, bit for bit
    # the cached model has the arrays of a model learned afresh from the same demonstrations
    save_demos(tmp_path / "demos.npz", seed0_demos, Params(), 0, "mujoco")
    diag = learn_command(tmp_path / "demos.npz", tmp_path / "model.npz", verbose=False)
    assert _arrays(m2.path / "model.npz") == _arrays(tmp_path / "model.npz")
    assert json.loads((m2.path / "model.json").read_text()) == json.loads((tmp_path / "model.json").read_text())
    assert not math.isnan(diag["boundary_issue_ratio"])
    man = json.loads((d2.path / "manifest.json").read_text())
    assert man["inputs"]["seed"] == 0 and man["inputs"]["n"] == 5 and set(DEMOS_FILES) <= set(man["files"])


def test_every_input_changes_the_key(monkeypatch, filled):
    import impact_lfd.cache as cache

    c, _, d, _ = filled
    p = Params()
    base = demos_key(p, 0, 5, "mujoco", "contact")
    assert base == d.key
    changed = [
        demos_key(p.replace(detector=p.detector.replace(sensor_noise_pos=1e-4)), 0, 5, "mujoco", "contact"),
        demos_key(p.replace(sim=p.sim.replace(mj_substeps=p.sim.mj_substeps + 1)), 0, 5, "mujoco", "contact"),
        demos_key(p, 1, 5, "mujoco", "contact"),
        demos_key(p, 0, 4, "mujoco", "contact"),
        demos_key(p, 0, 5, "ode", "contact"),
        demos_key(p, 0, 5, "mujoco", "observer"),
    ]
    monkeypatch.setattr(cache, "_SOURCE_HASH", "0" * 64)               # as if a source file had changed
    changed.append(demos_key(p, 0, 5, "mujoco", "contact"))
    monkeypatch.setattr(cache, "library_versions", lambda: {"mujoco": "9.9.9"})
    changed.append(demos_key(p, 0, 5, "mujoco", "contact"))
    assert len(set(changed)) == len(changed) and base not in changed
    assert model_key(base) != model_key(changed[0])
    for k in changed:                                                   # a changed input is a miss
        assert c.check("demos", k, DEMOS_FILES) == "miss"


def test_a_corrupt_entry_is_detected_and_regenerated(filled, seed0_demos):
    c, _, d, m = filled
    npz = d.path / "demos.npz"
    b = bytearray(npz.read_bytes())
    b[len(b) // 2] ^= 0xFF                                              # one flipped byte
    npz.write_bytes(bytes(b))
    logs, d2 = c.demos(Params(), 0, 5)
    assert d2.status == "corrupt"
    _same_logs(logs, seed0_demos)
    assert c.demos(Params(), 0, 5)[1].status == "hit"                  # the regenerated entry is whole
    good = _arrays(m.path / "model.npz")
    (m.path / "model.npz").write_bytes((m.path / "model.npz").read_bytes()[:1000])   # truncated
    m2 = c.model(d2)
    assert m2.status == "corrupt" and _arrays(m2.path / "model.npz") == good
    (m2.path / "manifest.json").unlink()                               # no manifest: not an entry to trust
    assert c.check("models", m2.key, MODEL_FILES) == "corrupt" and not m2.path.exists()


_KILLED_WRITER = """
import sys, time
from pathlib import Path
from impact_lfd.cache import Cache
def write(d):
    (d / "demos.npz").write_bytes(b"half a file")
    Path(sys.argv[2]).write_text("writing")
    time.sleep(60)
Cache(sys.argv[1]).store("demos", "k" * 64, {}, write)
"""


def test_a_writer_killed_mid_entry_leaves_no_entry(tmp_path):
    flag = tmp_path / "flag"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(tmp_path / "c"), str(flag)])
    deadline = time.time() + 60
    while not flag.exists() and time.time() < deadline:
        time.sleep(0.05)
    assert flag.exists(), "the writer did not start"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    c = Cache(tmp_path / "c")
    assert c.check("demos", "k" * 64, ["demos.npz"]) == "miss"          # the half-written folder is not an entry
    c.store("demos", "k" * 64, {}, lambda d: (d / "demos.npz").write_bytes(b"whole"))
    assert c.check("demos", "k" * 64, ["demos.npz"]) == "hit"


def test_a_write_that_raises_leaves_nothing(tmp_path):
    c = Cache(tmp_path)

    def write(d):
        (d / "demos.npz").write_bytes(b"x")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        c.store("demos", "a" * 64, {}, write)
    assert c.check("demos", "a" * 64, ["demos.npz"]) == "miss"
    assert not list((tmp_path / "tmp").iterdir())


def test_cache_and_no_cache_together_is_one_line(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--cache", str(tmp_path / "c"), "--no-cache"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--no-cache" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "r").exists()


def test_reproduce_stages_copy_the_cached_files(filled, tmp_path):
    """reproduce's demos and learning stages: a hit puts the entry's bytes in DIR and the same numbers in the
    summary as the miss that made it."""
    from impact_lfd.pipeline import _Run

    c, _, d, m = filled
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        out.mkdir()
        r = _Run(out, 0, Params(), False, "contact", c)
        r._demos()
        r._learn()
        runs.append(r)
        for f in DEMOS_FILES:
            assert (out / f).read_bytes() == (d.path / f).read_bytes()
        for f in MODEL_FILES:
            assert (out / f).read_bytes() == (m.path / f).read_bytes()
    a, b = (r.summary for r in runs)
    assert a["cache"]["demos"] in ("hit", "miss") and a["cache"]["model"] in ("hit", "miss")
    assert b["cache"]["demos"] == b["cache"]["model"] == "hit"
    assert a["demos"] == b["demos"] and a["learning"] == b["learning"]
    assert a["learning"]["boundary_issue_ratio"] > 0


def test_seed_sweep_jobs_go_to_the_callers_backend_and_hit_the_cache(filled):
    from concurrent.futures import ThreadPoolExecutor

    from impact_lfd.executors import Backend
    from impact_lfd.pipeline import seed_sweep

    c, _, _, _ = filled
    ex = ThreadPoolExecutor(1)
    with Backend(ex, "threads", 1, close=lambda: ex.shutdown(wait=True)) as b:
        res = seed_sweep([0], backend=b, scenarios=("nominal",), progress=False, cache=c)
        assert ex.submit(lambda: 1).result() == 1          # the caller's executor is left open
    assert res["executor"] == "threads" and res["per_seed"][0]["cache"] == {"demos": "hit", "model": "hit"}
    assert res["cache"]["demos"]["hit"] == 1 and res["demos_success"] == 5
    assert set(res["table"]["nominal"]) == {"rs", "classical", "classical_interim"}
    assert res["table"]["nominal"]["rs"] == 1
    # the smallest lifting normal force after the ramp is the run's own, and above the bound the QP holds
    mf = res["min_normal_force_after_ramp"]["nominal"]["rs"]
    run = res["per_seed"][0]["executions"]["nominal"]["rs"]
    assert mf == {"min_N": run["min_normal_force_after_ramp_N"], "seed": 0}
    from impact_lfd.params import Params
    assert mf["min_N"] > Params().controller.lambda_N_min


def test_the_source_hash_covers_the_package_and_the_mjcf_assets(monkeypatch, tmp_path):
    import shutil

    import impact_lfd.cache as cache
    import impact_lfd.model as model

    monkeypatch.setattr(cache, "_SOURCE_HASH", None)
    base = cache.source_hash()
    assert cache.source_hash() == base                                  # computed once, stable
    assets = tmp_path / "assets"
    shutil.copytree(model.assets_dir(), assets)
    monkeypatch.setattr(model, "assets_dir", lambda: assets)
    monkeypatch.setattr(cache, "_SOURCE_HASH", None)
    assert cache.source_hash() == base                                  # the same files: the same hash
    xml = assets / model.MJCF_NAME
    xml.write_text(xml.read_text().replace("<mujoco", "<mujoco ", 1))  # one byte more in the MJCF
    monkeypatch.setattr(cache, "_SOURCE_HASH", None)
    assert cache.source_hash() != base
