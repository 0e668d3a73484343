"""Each scenario's intended effect, on a small model learned from 3 demonstrations."""

import numpy as np
import pytest

from impact_lfd import execution, learning
from impact_lfd.registry import SCENARIOS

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


@pytest.fixture(scope="module")
def nominal(model):
    return _run(model, "nominal")


def _first_contact_peak(m):
    return m["peak_error_near_impacts"]["per_event"]["first_ee_contact"]["velocity"]


def test_impact_timing_late(model, nominal):
    m = _run(model, "impact_timing_late")
    assert m["success"], m["failure"]
    # both contacts ~30 ms after those of the nominal run ...
    for a, b in zip(m["ee_contact_times"], nominal["ee_contact_times"], strict=True):
        assert a - b == pytest.approx(0.03, abs=0.008)
    # ... and the steady load leaves no velocity error of its own before them
    assert _first_contact_peak(m) <= 1.25 * _first_contact_peak(nominal)


def test_impact_timing_late_pulse(model):
    m = _run(model, "impact_timing_late_pulse")
    tm = model.provenance["task"]["ee_contact_time_mean"]
    assert m["success"], m["failure"]
    for a, b in zip(m["ee_contact_times"], tm, strict=True):
        assert a - b == pytest.approx(0.03, abs=0.008)


def test_disturbed_timing(model, nominal):
    log, m = execution.run_execution(model, "disturbed", "rs")
    assert m["success"], m["failure"]
    shift = [a - b for a, b in zip(m["ee_contact_times"], nominal["ee_contact_times"], strict=True)]
    assert shift[1] <= -0.02 and shift[0] > 0.0     # pushed towards EE 2: EE 2 early, EE 1 late
    d = SCENARIOS.get("disturbed")
    np.testing.assert_allclose(log.meta["box_disturbance_impulse_Ns"], [d.push * d.duration, 0.0, 0.0], rtol=0.03)
    (t0, t1, *f), = log.meta["disturbance"]        # one constant piece, for the videos to draw
    assert t1 - t0 == pytest.approx(d.duration, abs=1.5 * log.dt) and f == [d.push] + [0.0] * 6
    # the box is not tracked in free motion: the push does not show in RS's error
    assert _first_contact_peak(m) <= 1.25 * _first_contact_peak(nominal)


def test_disturbed_ee_push_timing(model):
    m = _run(model, "disturbed_ee_push")
    tm = model.provenance["task"]["ee_contact_time_mean"]
    assert m["success"], m["failure"]
    assert max(abs(a - b) for a, b in zip(m["ee_contact_times"], tm, strict=True)) >= 0.02


def test_free_motion_load_ramps_in_and_lets_go_at_contact():
    from impact_lfd.state import Contacts

    def c(d1, d2):
        z = np.zeros(4)
        return Contacts(delta=np.array([d1, d2, -1.0, -1.0]), delta_dot=z, lambda_N=z, lambda_T=z,
                        on_shelf=np.zeros(2, dtype=bool))

    load = execution.FreeMotionLoad([-10.0, 0.0, 12.0, 0.0], t_ramp=0.1)
    np.testing.assert_allclose(load(0.0, c(-1, -1))[3:], 0.0)
    np.testing.assert_allclose(load(0.05, c(-1, -1))[3:], [-5.0, 0.0, 6.0, 0.0])   # smooth step at 1/2
    np.testing.assert_allclose(load(0.2, c(-1, -1))[3:], [-10.0, 0.0, 12.0, 0.0])
    np.testing.assert_allclose(load(0.3, c(1e-4, -1))[3:], [0.0, 0.0, 12.0, 0.0])   # EE 1 touched
    np.testing.assert_allclose(load(0.31, c(-1, -1))[3:], [0.0, 0.0, 12.0, 0.0])    # and stays released
    np.testing.assert_allclose(load(0.32, c(-1, 1e-4)), 0.0)
