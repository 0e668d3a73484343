"""Each scenario's intended effect, on a small model learned from 3 demonstrations."""

import pytest

from impact_lfd import execution, learning

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    out = tmp_path_factory.mktemp("scen")
    dpath, mpath = out / "d.npz", out / "m.npz"
    import subprocess
    import sys
    subprocess.run([sys.executable, "-m", "impact_lfd", "demos", "--n", "3", "--seed", "0", "--out", str(dpath)],
                   check=True)
    subprocess.run([sys.executable, "-m", "impact_lfd", "learn", str(dpath), "--out", str(mpath)], check=True)
    return learning.load_model(str(mpath))


def _run(model, scenario):
    return execution.run_execution(model, scenario, "rs")[1]


def test_reversed_corner_order(model):
    m = _run(model, "reversed")
    task = model.provenance["task"]
    assert m["success"], m["failure"]
    assert m["first_corner"] in ("left", "right")
    assert m["first_corner"] != task["first_corner_majority"]


def test_impact_timing_early(model):
    m = _run(model, "impact_timing_early")
    t_first = model.provenance["task"]["events_mean"]["first_ee_contact"]
    assert m["success"], m["failure"]
    assert m["first_ee"] == "left"
    assert m["events"]["first_ee_contact"] - t_first == pytest.approx(-0.03, abs=0.006)


def test_impact_timing_late(model):
    m = _run(model, "impact_timing_late")
    tm = model.provenance["task"]["ee_contact_time_mean"]
    assert m["success"], m["failure"]
    for a, b in zip(m["ee_contact_times"], tm, strict=True):
        assert a - b == pytest.approx(0.03, abs=0.006)


def test_disturbed_timing(model):
    m = _run(model, "disturbed")
    tm = model.provenance["task"]["ee_contact_time_mean"]
    assert m["success"], m["failure"]
    assert max(abs(a - b) for a, b in zip(m["ee_contact_times"], tm, strict=True)) >= 0.02
