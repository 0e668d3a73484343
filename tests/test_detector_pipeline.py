"""The pipeline from detected events: ``reproduce --detector`` and ``sweep --detector`` (issue 13 items 1, 3)."""

from __future__ import annotations

import json

import pytest

from impact_lfd.cli import main
from impact_lfd.errors import InputError
from impact_lfd.log import load_rollouts


@pytest.mark.slow
def test_reproduce_with_the_observer_detects_every_event(tmp_path, monkeypatch):
    """Demonstrations, their segmentation and learning, and the executions all run on the observer's events;
    the run that starts in the lifting mode keeps the contact detector and says so."""
    from impact_lfd import pipeline

    plan = [("nominal", "rs", "mujoco"), ("lift_offset", "rs", "mujoco")]
    monkeypatch.setattr(pipeline, "executions_plan", lambda scenarios=None: list(plan))
    out = tmp_path / "run"
    s = pipeline.reproduce(out, seed=0, video=False, progress=False, scenarios=("nominal",),
                           validation_cases=("drop",), detector="observer")
    disk = json.loads((out / "summary.json").read_text())
    assert disk["detector"] == s["detector"] == "observer"
    assert not disk["stages_failed"] and disk["complete"]
    demos, _ = load_rollouts(out / "demos.npz")
    assert [lg.meta["detector"] for lg in demos] == ["observer"] * 5
    assert all(lg.success for lg in demos)
    m = disk["executions"]["nominal"]["rs"]
    assert m["success"] and all(v is not None for v in m["events"].values())
    for k in ("peak_error_near_impacts", "placement_error_m", "rms_tracking_error"):
        assert k in m
    lg = load_rollouts(out / "runs" / "nominal_rs_mujoco.npz", kind="execution")[0][0]
    assert lg.meta["detector"] == "observer"
    lf = load_rollouts(out / "runs" / "lift_offset_rs_mujoco.npz", kind="execution")[0][0]
    assert lf.meta["detector"] == "contact"
    assert list(disk["detector_fallback"]) == ["lift_offset_rs_mujoco"]
    assert "Impact detector: `observer`" in (out / "report.md").read_text()


def test_reproduce_sensor_noise_needs_a_kinematic_detector(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--no-video", "--sensor-noise", "1e-4,1e-3"])
    assert rc == 2 and "kinematic detectors only" in capsys.readouterr().err
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--no-video", "--detector", "bogus"])
    assert rc == 2 and "invalid choice" in capsys.readouterr().err


def test_sweep_with_the_observer(model_file, tmp_path, capsys):
    """Rows carry the detector and the noise; the jobs run in a spawned worker; a rerun with another detector
    is refused."""
    from impact_lfd.sweep import sweep

    out = tmp_path / "sw"
    s = sweep(model_file, 2, 0, out, controllers="rs", workers=1, figures=False, progress=False,
              detector="observer")
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["detector"] == "observer" and r["sensor_noise"] is None for r in rows)
    assert all(r["error"] is None and r["metrics"]["events"]["first_ee_contact"] is not None for r in rows)
    assert s["controllers"]["rs"]["runs"] == 2
    assert json.loads((out / "analysis.json").read_text())["detector"] == "observer"
    with pytest.raises(InputError, match="detector"):
        sweep(model_file, 2, 0, out, controllers="rs", workers=1, figures=False, progress=False, detector="jerk")
    with pytest.raises(InputError, match="kinematic detectors only"):
        sweep(model_file, 1, 0, tmp_path / "c", controllers="rs", workers=1, sensor_noise=(1e-4, 1e-3))
    rc = main(["sweep", str(model_file), "--runs", "1", "--out", str(tmp_path / "n"), "--controllers", "rs",
               "--workers", "1", "--no-figures", "--detector", "jerk", "--sensor-noise", "1e-4,1e-3"])
    assert rc == 0
    (row,) = [json.loads(line) for line in (tmp_path / "n" / "runs.jsonl").read_text().splitlines()]
    assert row["detector"] == "jerk" and row["sensor_noise"] == [1e-4, 1e-3] and row["error"] is None
