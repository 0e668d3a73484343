"""The public Python API (impact_lfd.api), exported from the package."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import impact_lfd as il
from impact_lfd.errors import DataFileError, InputError
from impact_lfd.params import Params


def test_generate_demos_is_the_seeded_set(seed0_demos):
    demos = il.generate_demos(n=1, seed=0)
    assert isinstance(demos, il.DemoSet) and len(demos) == 1 and demos.seed == 0 and demos.plant == "mujoco"
    np.testing.assert_array_equal(demos[0].q, seed0_demos[0].q)
    assert demos.n_success == 1


def test_save_load_round_trips(tmp_path, seed0_demos, seed0_model):
    demos = il.DemoSet(seed0_demos, Params(), 0, "mujoco")
    il.save(demos, tmp_path / "d.npz")
    back = il.load(tmp_path / "d.npz")
    assert isinstance(back, il.DemoSet) and back.seed == 0 and back.params == Params() and len(back) == 5
    np.testing.assert_array_equal(back[3].u, seed0_demos[3].u)
    il.save(seed0_model, tmp_path / "m.npz")
    m = il.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(m.promps[1].mean_w, seed0_model.promps[1].mean_w)


def test_learn_then_execute(tmp_path, seed0_demos, seed0_model):
    model = il.learn(il.DemoSet(seed0_demos, Params(), 0))
    np.testing.assert_array_equal(model.promps[0].mean_w, seed0_model.promps[0].mean_w)
    log, m = il.execute(model, "nominal", "rs")
    assert m["success"] and log.success
    il.save(log, tmp_path / "run.npz")
    back = il.load(tmp_path / "run.npz")
    np.testing.assert_array_equal(back.q, log.q)
    cols = back.columns()
    assert list(cols)[:8] == ["t", "x_b", "y_b", "theta_b", "x_1", "y_1", "x_2", "y_2"]
    assert {"u_1x", "u_2y", "lambda_N1", "lambda_N2", "lambda_T4", "delta_3", "mode_i", "mode_k"} <= set(cols)
    np.testing.assert_array_equal(cols["lambda_N2"], log.lambda_N[:, 1])
    df = back.to_dataframe()
    assert df.shape[0] == len(log) and df["mode_i"].max() == 2


@pytest.mark.parametrize("call, what", [
    (lambda: il.generate_demos(n=0), "integer >= 1"),
    (lambda: il.generate_demos(seed=-1), "non-negative"),
    (lambda: il.generate_demos(plant="bullet"), "bullet"),
    (lambda: il.learn([]), "non-empty"),
    (lambda: il.save(object(), "x.npz"), "cannot save"),
    (lambda: il.save([], "x.txt"), "must end in .npz"),
])
def test_bad_input_is_one_clear_error(call, what):
    with pytest.raises(InputError, match=what):
        call()


def test_load_refuses_what_it_does_not_know(tmp_path):
    from impact_lfd.io import save_npz

    save_npz(tmp_path / "x.npz", {"a": np.zeros(2)}, kind="something", schema_version=1)
    with pytest.raises(DataFileError, match="something"):
        il.load(tmp_path / "x.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataFileError, match="not a readable"):
        il.load(tmp_path / "junk.npz")


@pytest.mark.slow
def test_the_example_script_runs(tmp_path):
    script = Path(__file__).resolve().parents[1] / "examples" / "quickstart.py"
    r = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "q")], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "rs: success True" in r.stdout
    assert (tmp_path / "q" / "model.npz").exists() and (tmp_path / "q" / "rs.npz").exists()
