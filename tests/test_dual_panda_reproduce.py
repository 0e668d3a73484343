"""``impact-lfd reproduce --task dual_panda`` (issue 16 item 4): summary, report, figures, videos, bad input."""

import json
import re

import numpy as np
import pytest

from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.errors import InputError

P = DualPandaParams()


@pytest.mark.parametrize("argv, message", [
    (["--variant", "as_written"], "--variant is a planar-task option; reproduce --task dual_panda takes --out, "
                                   "--seed, --params, --set, --ablation, --sweep, --no-video and --force"),
    (["--ablation", "nowhere.json"], "--ablation 'nowhere.json': no such file"),
    (["--ablation", "docs/results/ablation.json"], "--ablation: not an ablation of the dual_panda task "
                                                   "(departures ee_damping"),
    (["--sweep", "nowhere"], "--sweep 'nowhere': no sweep.json there"),
    (["--detector", "jerk"], "--detector is a planar-task option"),
])
def test_reproduce_task_dual_panda_planar_options_are_one_line_exit_2(tmp_path, capsys, argv, message,
                                                                     monkeypatch):
    from pathlib import Path

    from impact_lfd.cli import main

    monkeypatch.chdir(Path(__file__).resolve().parents[1])

    assert main(["reproduce", "--task", "dual_panda", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("impact-lfd: error: ") and message in err[0]
    assert not (tmp_path / "o").exists()                       # refused before anything ran


def test_reproduce_task_dual_panda_bad_out_is_one_line_exit_2(tmp_path, capsys):
    from impact_lfd.cli import main

    f = tmp_path / "a_file"
    f.write_text("x")
    assert main(["reproduce", "--task", "dual_panda", "--out", str(f), "--no-video"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"impact-lfd: error: output path {f} exists and is a file; give a directory"]
    prev = tmp_path / "prev"
    prev.mkdir()
    (prev / "summary.json").write_text("{}")
    assert main(["reproduce", "--task", "dual_panda", "--out", str(prev), "--no-video"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds a previous run" in err[0] and "--force" in err[0]


def test_an_unknown_scenario_is_an_input_error_before_anything_runs(tmp_path):
    from impact_lfd.dual_panda.reproduce import reproduce

    with pytest.raises(InputError, match="unknown dual_panda scenario 'quake'"):
        reproduce(tmp_path / "o", scenarios=["nominal", "quake"], video=False, progress=False)
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """``impact-lfd reproduce --task dual_panda --no-video`` with one seed, two demonstrations and the nominal
    scenario only (the CLI has no such options: they are put into the call), the 2-worker pool."""
    import contextlib
    import io

    import impact_lfd.dual_panda.reproduce as R
    from impact_lfd import figstyle
    from impact_lfd.cli import main

    out = tmp_path_factory.mktemp("dp_reproduce")
    full = R.reproduce
    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(stdout):
        mp.setattr(R, "reproduce", lambda *a, **k: full(*a, **k, scenarios=["nominal"], n_demos=2))
        mp.setattr(figstyle, "DPI", 40)           # the content, not the resolution, is under test
        rc = main(["reproduce", "--task", "dual_panda", "--out", str(out), "--seed", "0", "--no-video"])
    s = json.loads((out / "summary.json").read_text())
    return out, s, rc, stdout.getvalue()


@pytest.mark.slow
def test_the_cli_prints_each_run_and_exits_0_when_every_stage_ran(small_run):
    out, s, rc, text = small_run
    assert rc == 0 and s["complete"] is True
    ok = {c: "ok" if m["success"] else "FAIL" for c, m in s["executions"]["nominal"].items()}
    assert f"nominal: rs {ok['rs']}, classical_interim {ok['classical_interim']}, classical {ok['classical']}" in text
    h = s["headline"]["rs"]
    assert f"rs: {h['success']}/{h['runs']} placed" in text
    assert f"wrote {out / 'summary.json'} and {out / 'report.md'}" in text


@pytest.mark.slow
def test_reproduce_dual_panda_writes_the_summary_runs_and_models(small_run):
    from impact_lfd.dual_panda.commands import load_demos, load_model
    from impact_lfd.dual_panda.learning import CONTROLLERS
    from impact_lfd.dual_panda.reproduce import EXEC_KEYS, EXTRA_RUNS, load_run

    out, s, _, _ = small_run
    assert s["complete"] is True and s["stages_failed"] == {}, s["stages_failed"]
    assert s["task"] == "dual_panda" and s["seed"] == 0
    for k in ("demos", "model", "executions", "executions_extra", "headline", "figures", "videos", "wall_time_s",
              "load_average"):
        assert k in s, k
    assert s["videos"] == {"skipped": "video=False (--no-video)"}
    runs, params = load_demos(out / "demos.npz")
    assert len(runs) == len(s["demos"]) == 2 and params == P
    learned, _ = load_model(out / "model.npz")
    assert learned.classical is not None
    assert set(s["executions"]) == {"nominal"} and set(s["executions"]["nominal"]) == set(CONTROLLERS)
    assert set(s["executions_extra"]) == set(EXTRA_RUNS)
    for ctl, m in s["executions"]["nominal"].items():
        assert set(EXEC_KEYS) <= set(m), set(EXEC_KEYS) - set(m)
        on_disk = json.loads((out / "runs" / f"nominal_{ctl}.json").read_text())
        assert on_disk["success"] == m["success"] and on_disk["peak_torque_rate_Nm_per_ms"] == \
            m["peak_torque_rate_Nm_per_ms"]
        lg = load_run(out / "runs" / f"nominal_{ctl}.npz")
        assert lg.success == m["success"] and lg.torque_rate_on
        # the recorded peak torque rate is the log's
        rate = np.abs(np.diff(lg.u, axis=0)).max() * 1e-3 / P.sim.dt
        assert rate == pytest.approx(m["peak_torque_rate_Nm_per_ms"], rel=1e-9)
    rs = s["executions"]["nominal"]["rs"]
    assert rs["success"], rs["reason"]
    assert rs["peak_torque_rate_Nm_per_ms"] <= P.controller.torque_rate * 1e-3 + 1e-6
    assert rs["placement_error_mm"] is not None and rs["min_normal_force_after_ramp_N"] > 0
    off = load_run(out / "runs" / "nominal_classical_no_limit.npz")
    assert not off.torque_rate_on
    h = s["headline"]
    assert set(h) == set(CONTROLLERS)
    for ctl, m in h.items():
        assert m["runs"] == 1 and m["success"] == int(s["executions"]["nominal"][ctl]["success"])
        assert m["peak_torque_rate_max_Nm_per_ms"] == s["executions"]["nominal"][ctl]["peak_torque_rate_Nm_per_ms"]


@pytest.mark.slow
def test_reproduce_dual_panda_report_has_its_sections_and_every_figure_exists(small_run):
    from impact_lfd.dual_panda.figures import FIGURES
    from impact_lfd.dual_panda.report import SECTIONS

    out, s, _, _ = small_run
    md = (out / "report.md").read_text()
    assert md.startswith("# impact-lfd reproduction: the dual-Panda task") and "**COMPLETE**" in md
    heads = re.findall(r"^## (.+)$", md, flags=re.M)
    assert heads == list(SECTIONS)
    assert [f["name"] for f in s["figures"]] == list(FIGURES)
    linked = re.findall(r"^!\[[^\]]*\]\(([^)]+)\)$", md, flags=re.M)
    assert linked == [f["path"] for f in s["figures"]]
    for f in s["figures"]:
        p = out / f["path"]
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"*Figure `{f['name']}`.* {f['caption']}" in md and len(f["caption"]) > 100
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(s["figures"]) and "<table>" in html
    # the headline row of RS shows the summary's numbers
    h = s["headline"]["rs"]
    assert f"| `rs` | {h['success']}/{h['runs']} | {h['peak_torque_rate_max_Nm_per_ms']:.3f} |" in md


@pytest.mark.slow
def test_a_failed_stage_is_in_the_report(small_run, tmp_path):
    from impact_lfd.dual_panda.report import write_report

    _, s, _, _ = small_run
    bad = dict(s, complete=False, stages_failed={"figures": "RuntimeError: boom"}, figures=[])
    write_report(tmp_path / "report.md", bad)
    md = (tmp_path / "report.md").read_text()
    assert "**INCOMPLETE**" in md and "`figures`: RuntimeError: boom" in md
    assert "None drawn (the figures stage failed)." in md


@pytest.mark.slow
def test_a_short_video_decodes_to_the_frames_rendered(small_run, tmp_path):
    from impact_lfd import render
    from impact_lfd.dual_panda.reproduce import load_run
    from impact_lfd.dual_panda.video import frame_times, render_run_video
    from impact_lfd.errors import RenderUnavailable

    try:
        render.check_gl()
    except RenderUnavailable as e:
        pytest.skip(f"no offscreen GL: {e}")
    out, _, _, _ = small_run
    lg = load_run(out / "runs" / "nominal_rs.npz")
    keep = lg.t <= 0.1                                  # a short slice: a few frames
    for n in ("t", "q", "qd", "u", "mode", "wrench", "support", "edges", "depth", "error"):
        setattr(lg, n, getattr(lg, n)[keep])
    lg.events = {}
    info = render_run_video([lg, lg], ["a", "b"], P, tmp_path / "v.mp4", width=320, height=180)
    assert info["frames"] == info["frames_rendered"] == len(frame_times([lg])) >= 3
    assert (info["width"], info["height"]) == (320, 180)
    assert render.read_video(tmp_path / "v.mp4").shape == (info["frames"], 180, 320, 3)


def test_a_failed_stage_is_recorded_and_saved_and_the_run_goes_on_unless_fatal(tmp_path):
    from impact_lfd.dual_panda.reproduce import MARKER, _Run

    run = _Run(tmp_path, 0, P, progress=False)
    with run.stage("figures"):
        raise RuntimeError("boom")
    # reached only because the non-fatal stage swallowed the error
    saved = json.loads((tmp_path / MARKER).read_text())
    assert saved["stages_failed"] == {"figures": "RuntimeError: boom"} and saved["complete"] is False
    assert "figures" in saved["wall_time_s"]
    with pytest.raises(RuntimeError, match="no demos"), run.stage("demos", fatal=True):
        raise RuntimeError("no demos")
    assert json.loads((tmp_path / MARKER).read_text())["stages_failed"]["demos"] == "RuntimeError: no demos"


def test_planar_reproduce_refuses_sweep_in_one_line(tmp_path, capsys):
    from impact_lfd.cli import main

    assert main(["reproduce", "--out", str(tmp_path / "o"), "--sweep", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sweep is an option of reproduce --task dual_panda" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_brought_in_ablation_and_sweep_are_in_the_summary_and_the_report(small_run, tmp_path):
    """``reproduce --task dual_panda --ablation FILE --sweep DIR`` (issue 16 item 4): a one-run sweep on the
    small run's model and the committed ablation, put into a copy of the small run's summary by the same
    stages, and the report's sections, tables and figures."""
    import shutil
    from pathlib import Path

    import impact_lfd.dual_panda.reproduce as R
    from impact_lfd.ablation import load_ablation
    from impact_lfd.cli import main
    from impact_lfd.dual_panda.ablation import DEPARTURES
    from impact_lfd.dual_panda.report import BROUGHT_IN, SECTIONS, write_report
    from impact_lfd.sweep import load_sweep_dir

    out, s, _, _ = small_run
    sw_dir = tmp_path / "sweep"
    assert main(["sweep", str(out / "model.npz"), "--task", "dual_panda", "--runs", "1", "--controllers", "rs",
                 "--workers", "1", "--out", str(sw_dir)]) in (0, 1)
    run_dir = tmp_path / "run"
    shutil.copytree(out, run_dir)
    root = Path(__file__).resolve().parents[1]
    r = R._Run(run_dir, 0, P, progress=False)
    r.summary = dict(s, figures=[])
    r._ablation(load_ablation(root / "docs" / "results" / "dual_panda_ablation.json"))
    r._sweep(load_sweep_dir(sw_dir, family="dual_panda"))
    assert not r.summary["stages_failed"]
    a, g = r.summary["ablation"], r.summary["sweep"]
    assert a["chosen_differs"] == {} and set(a["departures"]) == set(DEPARTURES)
    assert g["same_model"] is True and g["sweep"]["runs"] == 1 and set(g["sweep"]["controllers"]) == {"rs"}
    write_report(run_dir / "report.md", r.summary)
    md = (run_dir / "report.md").read_text()
    heads = re.findall(r"^## (.+)$", md, flags=re.M)
    i = heads.index("Executions per scenario")
    assert heads[i + 1:i + 3] == list(BROUGHT_IN) and [h for h in heads if h not in BROUGHT_IN] == list(SECTIONS)
    assert "| cone_impratio [cone,impratio] | elliptic,100 ★ |" in md and "on this run's model." in md
    assert "| `rs` | " in md.split("## Robustness sweep")[1]
    for f in r.summary["figures_ablation"] + r.summary["figures_sweep"]:
        assert (run_dir / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({f})" in md
    assert r.summary["figures_sweep"], "the sweep drew figures"
    # another model: the report says so
    r.summary["sweep"] = dict(g, same_model=False)
    write_report(run_dir / "report.md", r.summary)
    assert "on **another model** than this run's" in (run_dir / "report.md").read_text()
