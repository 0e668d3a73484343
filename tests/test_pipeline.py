"""The whole pipeline (reproduce) and the execute / reproduce commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from impact_lfd.cli import main
from impact_lfd.execution import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]

KEYS = ("seed", "package_version", "params", "demos", "executions", "executions_ode", "cross_validation",
        "learning", "wall_time_s", "complete")
METRIC_KEYS = ("success", "events", "placement_error_m", "min_normal_force_N_mode1",
               "peak_error_near_impacts", "peak_input_near_impacts_N", "rms_tracking_error")


@pytest.mark.slow
def test_reproduce_writes_summary_report_figures(tmp_path, monkeypatch):
    from impact_lfd import pipeline
    from impact_lfd.pipeline import reproduce

    out = tmp_path / "run"
    scen = ("nominal", "disturbed")      # a subset of SCENARIOS (and one ODE run) keeps the test under a minute
    full = pipeline.executions_plan
    monkeypatch.setattr(pipeline, "executions_plan",
                        lambda scenarios=None: [r for r in full(scen) if r != ("nominal", "classical", "ode")])
    from impact_lfd.ablation import load_ablation

    abl = load_ablation(ROOT / "docs" / "results" / "ablation.json")
    s = reproduce(out, seed=0, video=False, progress=False, scenarios=scen, validation_cases=("drop",),
                  ablation=abl)
    disk = json.loads((out / "summary.json").read_text())
    for k in KEYS:
        assert k in disk, k
    assert disk["complete"] is True and not disk["stages_failed"]
    from impact_lfd.control.solvers import piqp_build

    assert disk["machine"]["piqp_build"] == piqp_build() and disk["machine"]["cores"] >= 1
    assert len(disk["demos"]) == 5 and all("events" in d for d in disk["demos"])
    assert set(disk["executions"]) == set(scen)
    for sc in scen:
        for ctl in ("rs", "classical"):
            m = disk["executions"][sc][ctl]
            for k in METRIC_KEYS:
                assert k in m, (sc, ctl, k)
            assert (out / "runs" / f"{sc}_{ctl}_mujoco.npz").exists()
    assert set(disk["executions_ode"]["nominal"]) == {"rs"}
    assert "drop" in disk["cross_validation"]
    assert "boundary_issue_ratio" in disk["learning"]
    for st in ("demos", "learning", "executions", "cross_validation", "figures", "report", "total"):
        assert disk["wall_time_s"][st] >= 0
    assert s["seed"] == 0
    report = (out / "report.md").read_text()
    assert f"piqp build {piqp_build()}" in report
    for sc in scen:
        assert sc in report
    figs = {p.name for p in (out / "figures").glob("*.png")}
    for prefix in ("fig4-5_", "fig4-6_", "fig4-12_", "fig4-14_", "fig4-16_", "peaking_rs_vs_classical_disturbed",
                   "fig4-9_"):
        assert any(f.startswith(prefix) for f in figs), prefix
    for f in figs:
        assert f"figures/{f}" in report
    # the ablation brought in: its table (one row per value), its figure and its caption
    assert "ablation.png" in figs and "## Ablation of the departures" in report
    n_values = sum(len(e["values"]) for e in abl["departures"].values())
    section = report.split("## Ablation of the departures", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and not ln.startswith("| -")]
    assert len(rows) == n_values + 1                                               # + the header row
    assert disk["ablation"]["seeds"] == abl["seeds"] and disk["ablation"]["chosen_differs"] == {}
    # the loaded log of a run holds the same events as its metrics
    from impact_lfd.log import load_rollouts

    lg = load_rollouts(out / "runs" / "nominal_rs_mujoco.npz", kind="execution")[0][0]
    assert lg.summary()["events"] == disk["executions"]["nominal"]["rs"]["events"]


def test_report_mentions_every_scenario(tmp_path):
    """write_report on a synthetic summary lists every scenario and controller."""
    from impact_lfd.pipeline import peak_velocity_ratios, write_report

    m = {"success": True, "events": {}, "placement_error_m": 0.001, "min_normal_force_N_mode1": 5.0,
         "peak_error_near_impacts": {"position": 0.01, "velocity": 0.2}, "peak_input_near_impacts_N": 30.0,
         "rms_tracking_error": {"mode0": {"position": 0.001, "velocity": 0.01},
                                "mode1": {"position": 0.001, "velocity": 0.01}}}
    cl = dict(m, peak_error_near_impacts={"position": 0.02, "velocity": 0.4})
    ni = dict(m, success=False, failure="missing event(s): placed",
              peak_error_near_impacts={"position": 0.02, "velocity": 0.8})
    s = {"seed": 0, "executions": {sc: {"rs": m, "classical_interim": cl, "classical": ni} for sc in SCENARIOS},
         "wall_time_s": {}}
    p = write_report(tmp_path / "report.md", s)
    text = p.read_text()
    for sc in SCENARIOS:
        assert sc in text
    assert peak_velocity_ratios(s, "classical_interim") == {sc: 0.5 for sc in SCENARIOS}
    assert peak_velocity_ratios(s) == {sc: 0.25 for sc in SCENARIOS}          # the textbook baseline
    # a failed baseline's ratio is marked, a successful one's is not (baselines in registry order)
    rows = [ln for ln in text.splitlines() if ln.startswith("| nominal | 0.250")]
    assert rows == ["| nominal | 0.250 (baseline failed) | – | 0.500 | – |"]


def test_reproduce_refuses_previous_run(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    rc = main(["reproduce", "--out", str(tmp_path), "--no-video"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "--force" in err[0]


def test_force_clears_previous_files(tmp_path, monkeypatch):
    from impact_lfd import pipeline

    (tmp_path / "summary.json").write_text("{}")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "stale_rs_mujoco.npz").write_bytes(b"old")
    (tmp_path / "keep.txt").write_text("not ours")
    pipeline.clear_previous(tmp_path)
    assert not (tmp_path / "runs").exists() and not (tmp_path / "summary.json").exists()
    assert (tmp_path / "keep.txt").exists()


def test_execute_unknown_scenario(tmp_path, capsys):
    rc = main(["execute", str(tmp_path / "model.npz"), "--scenario", "bogus", "--out", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1
    for sc in SCENARIOS:
        assert sc in err[0]


def test_execute_corrupted_model(tmp_path, capsys):
    bad = tmp_path / "model.npz"
    bad.write_bytes(b"\x00garbage\xff" * 10)
    rc = main(["execute", str(bad), "--out", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1 and "model.npz" in err[0]
    assert not (tmp_path / "r.npz").exists()


def test_execute_bad_output_path_checked_first(tmp_path, capsys):
    rc = main(["execute", str(tmp_path / "missing.npz"), "--out", "/dev/null/no_dir/r.npz"])
    assert rc == 2
    assert "cannot create output directory" in capsys.readouterr().err


@pytest.mark.parametrize("content, why", [(None, "no such file"), ("{not json", "not a readable JSON"),
                                          ('{"seeds": [0]}', "not an ablation.json"),
                                          ('{"seeds": [0], "scenarios": [], "departures": {"x": {}}}', "lacks")])
def test_reproduce_bad_ablation_is_one_line_before_anything_runs(tmp_path, capsys, content, why):
    f = tmp_path / "ablation.json"
    if content is not None:
        f.write_text(content)
    out = tmp_path / "run"
    rc = main(["reproduce", "--out", str(out), "--no-video", "--ablation", str(f)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and why in err[0] and "impact-lfd ablate" in err[0]
    assert not out.exists()


def test_ablation_section_marks_defaults_that_differ(tmp_path):
    """The report's ablation section: one row per value, and a run whose defaults differ says so."""
    from impact_lfd.ablation import chosen_mismatch, load_ablation
    from impact_lfd.params import Params
    from impact_lfd.report import ablation_section
    from impact_lfd.results import slim_ablation

    abl = load_ablation(ROOT / "docs" / "results")               # a directory holding ablation.json
    assert chosen_mismatch(abl, Params()) == {}
    p = Params()
    p = p.replace(departures=p.departures.replace(loop_point="current"))
    differs = chosen_mismatch(abl, p)
    assert differs == {"loop_point": [abl["departures"]["loop_point"]["chosen"], "current"]}
    text = "\n".join(ablation_section({"ablation": dict(slim_ablation(abl), chosen_differs=differs)}))
    assert "differ from this run's" in text and "`loop_point`" in text
    assert ablation_section({}) == []
