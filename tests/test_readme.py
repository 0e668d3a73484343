"""The README's result tables are what scripts/render_readme.py makes of docs/results/ (no number typed by hand)."""

from pathlib import Path

import pytest

from impact_lfd import results

ROOT = Path(__file__).resolve().parents[1]


def test_readme_tables_equal_their_rendering():
    readme = (ROOT / "README.md").read_text()
    names = results.marked(readme)
    assert set(names) == set(results.TABLES), names       # every table is marked, none unknown
    rendered = results.render(readme, results.load(ROOT / "docs" / "results"))
    assert rendered == readme, "README tables are out of date: run python scripts/render_readme.py"


def test_a_changed_number_is_caught():
    readme = (ROOT / "README.md").read_text()
    data = results.load(ROOT / "docs" / "results")
    data["validate"]["drop"]["ode"]["peak_force_N"] += 1.0
    assert results.render(readme, data) != readme


def test_no_table_is_wider_than_nine_columns():
    data = results.load(ROOT / "docs" / "results")
    for name, fn in results.TABLES.items():
        header = fn(data).splitlines()[0]
        assert header.count("|") - 1 <= 9, name


def test_no_rendered_table_shows_a_raw_value():
    """A missing value is rendered as a dash and a number with its unit's precision: no table shows Python's
    None, nan or a float's full repr (a renderer that formats with the wrong helper shows them)."""
    import re

    data = results.load(ROOT / "docs" / "results")
    raw = re.compile(r"\bNone\b|\bnan\b|\d\.\d{9,}")
    for name, fn in results.TABLES.items():
        if name == "bad-inputs":           # quotes commands and their messages verbatim ('nan' in a CSV)
            continue
        bad = raw.findall(fn(data))
        assert not bad, (name, bad[:3])


def test_an_unknown_marked_table_is_an_error():
    with pytest.raises(KeyError, match="unknown table 'nope'"):
        results.render("<!-- table: nope -->\n<!-- end table: nope -->\n", {})


def test_no_merge_conflict_markers_in_tracked_text():
    import re
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        files = subprocess.run(["git", "-C", str(root), "ls-files"], capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        files = [str(p.relative_to(root)) for p in root.rglob("*.py")] + ["README.md"]
    marker = re.compile(r"^(<{7} |>{7} |={7}$)", re.M)
    bad = [f for f in files if f.endswith((".py", ".md", ".toml", ".cff", ".json"))
           and (root / f).is_file() and marker.search((root / f).read_text(errors="replace"))]
    assert not bad, f"merge-conflict markers in {bad}"


def test_inline_settings_come_from_the_parameter_dataclasses():
    """The settings the README quotes in prose are ``value`` markers rendered from Params and the spaces."""
    from impact_lfd.params import Params

    readme = (ROOT / "README.md").read_text()
    keys = results.values_marked(readme)
    assert "params.sim.mj_substeps" in keys and "space.default.ee_dx1_mm.high" in keys
    p = Params()
    assert results.setting("params.promp.t_fw[1]") == p.promp.t_fw[1]
    assert results.setting("params.sim.mj_substeps") == p.sim.mj_substeps
    from impact_lfd.execution import NEAR_IMPACT_WINDOW
    from impact_lfd.model import derived_contact_numbers
    from impact_lfd.registry import SCENARIOS

    assert results.setting("scenario.lift_offset.box_offset[2]") == SCENARIOS.get("lift_offset").box_offset[2]
    assert results.setting("constant.execution.NEAR_IMPACT_WINDOW") == NEAR_IMPACT_WINDOW
    assert results.setting("derived.restitution") == derived_contact_numbers(p)["restitution"]
    for bad in ("scenario.lift_offset.nope", "derived.nope", "params.sim"):
        with pytest.raises(KeyError):
            results.setting(bad)
    # a quoted setting typed over by hand is rendered back
    text = "<!-- value: params.sim.mj_substeps -->7<!-- /value --> substeps, <!-- value: params.sim.dt x1000 .1f -->" \
           "2<!-- /value --> ms"
    assert results.render_values(text) == (f"<!-- value: params.sim.mj_substeps -->{p.sim.mj_substeps}<!-- /value -->"
                                           f" substeps, <!-- value: params.sim.dt x1000 .1f -->{1e3 * p.sim.dt:.1f}"
                                           "<!-- /value --> ms")


def test_no_inline_setting_inside_a_code_span():
    """GitHub hides an HTML comment in prose but prints it inside backticks."""
    import re

    readme = (ROOT / "README.md").read_text()
    spans = [m.group(0) for line in readme.splitlines() for m in re.finditer(r"`[^`]*`", line)]
    assert spans and not [s for s in spans if "<!-- value" in s]


@pytest.mark.parametrize("key", ["params.sim.nope", "params.sim", "space.default.nope.low", "model.m_b"])
def test_an_unknown_inline_setting_is_an_error(key):
    with pytest.raises(KeyError):
        results.render_values(f"<!-- value: {key} -->1<!-- /value -->")


def test_dual_panda_settings_and_nested_constants_are_rendered():
    """``dparams.GROUP.FIELD`` quotes DualPandaParams; ``constant.PKG.MODULE.NAME`` a subpackage's constant."""
    from impact_lfd.dual_panda import scripted
    from impact_lfd.dual_panda.params import DualPandaParams

    p = DualPandaParams()
    assert results.setting("dparams.scene.torque_limit[4]") == p.scene.torque_limit[4]
    assert results.setting("dparams.controller.torque_rate") == p.controller.torque_rate
    assert results.setting("constant.dual_panda.scripted.REST_WINDOW") == scripted.REST_WINDOW
    keys = results.values_marked((ROOT / "README.md").read_text())
    assert "dparams.scene.plate_mass" in keys and "constant.dual_panda.scripted.SUCCESS_HEIGHT_TOL" in keys
    for bad in ("dparams.scene.nope", "dparams.nope.x"):
        with pytest.raises(KeyError):
            results.setting(bad)


def test_prose_claims_hold_in_the_committed_results():
    """Two claims the README's prose makes about generated results, checked against the JSON they come from
    (so that a regeneration that breaks them fails here rather than leaving the prose stale)."""
    import json
    import re

    readme = (ROOT / "README.md").read_text()
    res = ROOT / "docs" / "results"
    # the dual-Panda slip grows with one time constant of every contact dimension from 3 to 20 ms
    assert "grows with the contacts' time constant from 3 to 20 ms" in readme
    slip = {round(r["solref_timeconst_s"] * 1e3): r["slip_mm"]
            for r in json.loads((res / "dual_panda_slip.json").read_text())["contact_timeconst"]}
    assert slip[3] < slip[5] < slip[10] < slip[20]
    # ... and it is the frictional dimensions' time constant that sets it; the other settings leave it
    rec = json.loads((res / "dual_panda_slip.json").read_text())
    ft = [r["slip_mm"] for r in sorted(rec["friction_timeconst"], key=lambda r: r["solreffriction_timeconst_s"])]
    assert ft == sorted(ft) and ft[0] < 0.2 * ft[-1]
    assert all(abs(r["slip_mm"] - rec["default"]["slip_mm"]) < 0.1 for r in rec["other_contact"])
    assert "where impratio, mu, solimp and the\ntorsional friction of condim 4 left it where it was" in readme
    # the observer_trace examples the prose names are events the tables list beyond tolerance: with the package's
    # thresholds in detect.json, with --learn samples in detect_samples.json (the objective before)
    examples = re.findall(r'observer_trace\.py --seed (\d+) --run\s+(?:"([^"]+)"|(\S+)) --event (\w+)'
                          r'( --learn samples)?', readme)
    assert len(examples) >= 2, "the README names its observer_trace.py examples"
    offs = {rec: json.loads((res / f"{rec}.json").read_text())["detectors"]["observer"]["beyond_tolerance"]
            for rec in ("detect", "detect_samples")}
    for seed, quoted, bare, event, samples in examples:
        listed = [(e["seed"], e["run"], e["event"]) for e in offs["detect_samples" if samples else "detect"]]
        assert (int(seed), quoted or bare, event) in listed, (seed, quoted or bare, event)
    flat = " ".join(readme.split())
    # the `placed` events the prose explains: with the objective before, three came hundreds of ms early, at a
    # reference that moves under a few um; with the package's objective none is that far off
    far = [e for e in offs["detect_samples"] if abs(e["error_s"]) > 0.1]
    assert len(far) == 3 and all(e["event"] == "placed" and e["error_s"] < 0 and e["truth_moves_at_m"] <= 5e-6
                                 for e in far)
    assert "three `placed` events came hundreds of milliseconds early" in flat
    assert "In one cycle the lift-off is a few micrometres" in flat
    assert not [e for e in offs["detect"] if e["error_s"] is None or abs(e["error_s"]) > 0.1]
    # "one threshold per run and per event, chosen knowing the reference, leaves almost none of them"
    orc = json.loads((res / "detect.json").read_text())["detectors"]["observer"]["threshold_oracle"]
    assert "leaves almost none of them" in flat and orc["beyond_tolerance"] <= len(offs["detect"]) // 5


def test_observer_estimator_prose_matches_its_record():
    """The README says the one-step residual's leak was the whole of the `grasp_complete` errors beyond the
    tolerance, that the mean pose takes the rest of the error out of the box in the air, and that the last
    formulation is the current observer (its scores are detect-eval's)."""
    import json

    flat = " ".join((ROOT / "README.md").read_text().split())
    res = ROOT / "docs" / "results"
    v = json.loads((res / "observer_estimator.json").read_text())["variants"]
    assert list(v) == ["before", "one_step", "friction_split", "overlap_middle", "mean_pose"]
    assert "It was the whole of the `grasp_complete` errors beyond the tolerance" in flat
    assert v["before"]["by_event_beyond"]["grasp_complete"] > 0
    assert all(x["by_event_beyond"]["grasp_complete"] == 0 for k, x in v.items() if k != "before")
    assert "The period's mean pose takes the rest of the error out of the box in the air" in flat
    air = [x["zero_force_N"]["corner_in_air"]["max"] for x in v.values()]
    assert air[-1] < 0.5 * min(air[:-1])
    det = json.loads((res / "detect.json").read_text())["detectors"]["observer"]
    assert v["mean_pose"]["beyond_tolerance"] == len(det["beyond_tolerance"])
    assert abs(v["mean_pose"]["max_abs_error_s"] - det["max_abs_error_s"]) < 1e-9


def test_bench_prose_matches_the_committed_bench():
    """The README says the lifting step is within 2x its floor in the committed run and the five before it; that
    a first RS execution ran above 10x real time in the committed run and four of those five, and just below it
    in the fifth, the record it replaced (whose warm run stayed above, and whose rounded figure reads 10.0); and
    that the records before reached neither.
    """
    import json

    readme = (ROOT / "README.md").read_text()
    bench = json.loads((ROOT / "docs" / "results" / "bench.json").read_text())
    flat = " ".join(readme.split())
    assert "In the committed run a lifting step is within 2× its floor, and so it was in the five runs before it" \
        in flat
    assert "the fifth, the record the committed run replaced, met a slower one and came just below it" in flat
    five = bench["earlier"][-5:]
    assert all(r["step_over_floor"]["lifting"] <= 2.0 for r in [bench, *five])
    assert all(r["realtime_factor_mujoco"] >= 10.0 for r in [bench, *five[:-1]])
    assert 9.95 <= five[-1]["realtime_factor_mujoco"] < 10.0 and five[-1]["realtime_factor_mujoco_warm"] >= 10.0
    assert all(e["step_over_floor"]["lifting"] > 2.0 and e["realtime_factor_mujoco"] < 10.0
               for e in bench["earlier"][:-5])
    # the least wall time of reproduce --no-video, its CPU time over the cores, on both sides of 15 s
    import statistics

    bounds = [statistics.median(bench["reproduce_no_video_cpu_s"]) / bench["machine"]["cores"]]
    bounds += [e["reproduce_no_video_cpu_s"] / e["cores"] for e in bench["earlier"] if "reproduce_no_video_cpu_s" in e]
    assert "`reproduce --no-video` is\nbound by its CPU time" in readme and min(bounds) < 15.0 < max(bounds)


def test_stiffer_dual_panda_contact_prose_matches_its_record():
    """The README says the 5 ms contact lowers RS's median slip but loses the grasp in some late and
    reversed-plate runs (so it is not taken)."""
    import json
    import statistics

    g = json.loads((ROOT / "docs" / "results" / "dual_panda_solref5.json").read_text())
    # the record these variants changed: the prototype's settings (the previous default)
    d = json.loads((ROOT / "docs" / "results" / "dual_panda_previous.json").read_text())

    def med(rec):
        return statistics.median(x["slip_mm"] for r in rec["per_seed"] for x in r["rs"].values()
                                 if x.get("slip_mm") is not None)

    failed = {sc for r in g["per_seed"] for sc, x in r["rs"].items() if not x["success"]}
    assert g["params_changed"] == {"contact.solref": "[0.005,1.0]"}
    assert med(g) < med(d) and failed == {"impact_timing_late", "plates_reversed"}
    # the stiffer frictional dimensions: the median RS run slips about as the scripted one, the largest slip
    # stays above the 1 mm target, and at 3 ms RS loses the grasp in some runs
    for tc in (5, 3):
        f = json.loads((ROOT / "docs" / "results" / f"dual_panda_solreffriction{tc}.json").read_text())
        assert f["params_changed"] == {"contact.solreffriction": f"[0.00{tc},1.0]"}
        assert abs(med(f) - f["runs"]["scripted"]["slip_mm"]) < 0.05
        assert max(x["slip_mm"] for r in f["per_seed"] for x in r["rs"].values() if x.get("slip_mm")) > 1.0
        lost = [x for r in f["per_seed"] for x in r["rs"].values() if not x["success"]]
        assert (tc == 3) == bool(lost) and all("grasp lost" in x["reason"] for x in lost)
    assert "RS loses the grasp\nin some runs of the late and reversed-plate scenarios" in \
        (ROOT / "README.md").read_text()


def test_dual_panda_ablation_prose_matches_its_record():
    """The README says every grid value passes on the ablation's seeds but the prototype's normal time
    constant, which loses the grasp in plates_reversed, and that the frictional time constants above the
    default slip more than 1 mm."""
    import json

    from impact_lfd.dual_panda.params import PROTOTYPE_SETTINGS, DualPandaParams

    a = json.loads((ROOT / "docs" / "results" / "dual_panda_ablation.json").read_text())
    failing = {(name, v) for name, e in a["departures"].items() for v in e["values"]
               if e["rs_success"][str(v)] < 1.0 or e["demo_success"][str(v)] < 1.0}
    assert failing == {("normal_timeconst", PROTOTYPE_SETTINGS["contact"]["solref"][0])}
    nt = a["departures"]["normal_timeconst"]
    assert all("plates_reversed" in f for f in nt["failures"][str(PROTOTYPE_SETTINGS["contact"]["solref"][0])])
    ft = a["departures"]["friction_timeconst"]
    default = DualPandaParams().contact.solreffriction[0]
    assert ft["chosen"] == default
    for v in ft["values"]:
        assert (ft["slip_mm"][str(v)][1] > 1.0) == (v > default), v      # [median, max]
    assert "every value on\nthe grid passes on these two seeds but the prototype's normal time constant" in \
        (ROOT / "README.md").read_text()


def test_dual_panda_slip_target_prose_matches_the_records():
    """The README says the three settings together keep every RS run of the ten seeds under 1 mm of slip,
    that without the moment cost the largest slips are `disturbed` runs, and that the stiff friction with
    the prototype's normal dimension loses the grasp in `plates_reversed` runs."""
    import json

    from impact_lfd.dual_panda.params import DualPandaParams

    res = ROOT / "docs" / "results"

    def rs_runs(name):
        rec = json.loads((res / f"{name}.json").read_text())
        return [(sc, x) for r in rec["per_seed"] for sc, x in r["rs"].items()]

    default = rs_runs("dual_panda")
    assert len(default) == 70 and all(x["success"] and x["slip_mm"] <= 1.0 for _, x in default)
    assert min(x["min_normal_force_after_ramp_N"] for _, x in default) >= DualPandaParams().controller.lambda_min
    over = [sc for sc, x in rs_runs("dual_panda_no_moment_cost") if x["slip_mm"] > 1.0]
    assert over and set(over) == {"disturbed"}
    lost = [(sc, x["reason"]) for sc, x in rs_runs("dual_panda_solreffriction3") if not x["success"]]
    assert lost and all(sc == "plates_reversed" and "grasp lost" in why for sc, why in lost)
    readme = (ROOT / "README.md").read_text()
    assert "with both, every RS run of the ten\nseeds slips less than 1 mm" in readme
    assert "(the row `w_moment 0`, whose largest slips are `disturbed` runs)" in readme


def test_a_new_scaling_record_keeps_the_one_it_replaces():
    """render_readme --scaling: the replaced record's headline goes to the new one's ``earlier`` list (oldest
    first, its own earlier records before it), and the README sentence lists them."""
    import json

    old = json.loads((ROOT / "docs" / "results" / "sweep_scaling.json").read_text())
    new = json.loads(json.dumps(old))
    new.pop("earlier", None)
    new["speedup_2_over_1"] = 9.99
    out = results.with_earlier(new, old, "abc1234")
    assert out["earlier"][:-1] == old.get("earlier", [])
    last = out["earlier"][-1]
    assert last["commit"] == "abc1234" and last["speedup_2_over_1"] == old["speedup_2_over_1"]
    assert last["runs_per_min_2"] == old["runs_per_min"]["processes_2"]["median"]
    txt = results._scaling_earlier(out)
    assert f"The {len(out['earlier'])} earlier records" in txt and f"{old['speedup_2_over_1']:.2f}×" in txt
    assert "above their median" in txt
    assert results.with_earlier(new, None) == new and results._scaling_earlier(new) == ""


def test_a_timed_sweep_is_one_fresh_invocation():
    """The 1000-run timing record comes from a sweep into a fresh directory: a resumed one (two invocations)
    would mix the wall times of two commands."""
    import json

    rec = json.loads((ROOT / "docs" / "results" / "sweep_1000.json").read_text())
    sweep = {"space": rec["space"], "controllers": {c: {"success_rate": v} for c, v in rec["success_rate"].items()}}
    analysis = {"invocations": [rec["invocation"]], "seed": rec["seed"], "model_sha256": rec["model_sha256"]}
    assert results.slim_sweep_timed(sweep, analysis) == {k: v for k, v in rec.items() if k != "earlier"}
    with pytest.raises(ValueError, match="one invocation"):
        results.slim_sweep_timed(sweep, {**analysis, "invocations": [rec["invocation"]] * 2})


def test_a_new_timed_sweep_record_keeps_the_one_it_replaces():
    """render_readme --sweep-1000: the replaced record's wall time and runs/min go to ``earlier``, and the
    README sentence lists them after the new one."""
    import json

    old = json.loads((ROOT / "docs" / "results" / "sweep_1000.json").read_text())
    new = {k: v for k, v in json.loads(json.dumps(old)).items() if k != "earlier"}
    new["invocation"] = {**new["invocation"], "wall_s": 123.0, "runs_per_min": 487.8}
    out = results.with_earlier(new, old, "abc1234", results.sweep_timed_headline)
    assert out["earlier"][:-1] == old.get("earlier", [])
    last = out["earlier"][-1]
    assert last["commit"] == "abc1234" and last["wall_s"] == old["invocation"]["wall_s"]
    txt = results.sweep_1000({"sweep_1000": out})
    assert txt.startswith(f"A sweep of {new['invocation']['new_rows']} runs") and "took 2.0 min" in txt
    assert (f"{old['invocation']['wall_s'] / 60:.1f} min ({old['invocation']['runs_per_min']:.0f} runs/min, abc1234"
            f"{results._loop_phase(old['invocation'])})") in txt
    assert "earlier record" not in results.sweep_1000({"sweep_1000": new})


def test_a_timed_sweep_states_the_machines_phase():
    """A sweep measures the fixed Python loop before and after (the machine's speed drifts); the README
    sentence gives both beside the committed bench run's, and an earlier record keeps its own."""
    rec = {"invocation": {"new_rows": 4, "runs": 2, "controllers": ["rs", "classical"], "wall_s": 60.0,
                          "runs_per_min": 4.0, "workers": 2, "executor": "processes", "python_loop_ms": [21.5, 24.25]},
           "space": "default", "seed": 0, "success_rate": {"rs": 1.0, "classical": 0.5}}
    txt = results.sweep_1000({"sweep_1000": rec, "bench": {"machine": {"python_loop_ms": [17.4, 17.3]}}})
    assert "took 21.5 ms before the sweep and 24.2 ms after it (the committed bench run: 17.4 ms)" in txt
    head = results.sweep_timed_headline(rec, "abc1234")
    assert head["python_loop_ms"] == [21.5, 24.25]
    assert results._loop_phase(head) == "; Python loop 21.5 -> 24.2 ms"
    assert results._loop_phase({"wall_s": 1.0}) == ""
    assert "machine's phase" not in results.sweep_1000({"sweep_1000": {**rec, "invocation": {
        k: v for k, v in rec["invocation"].items() if k != "python_loop_ms"}}})


def test_a_new_bench_record_keeps_the_one_it_replaces():
    """render_readme --bench: the replaced bench.json's headline goes to ``earlier`` with its commit, and the
    speed sentence names it beside the new record's machine."""
    import json

    old = json.loads((ROOT / "docs" / "results" / "bench.json").read_text())
    new = {**old, "machine": {**old["machine"], "piqp_build": "avx512f", "python_loop_ms": [7.0, 7.5]}}
    new.pop("earlier", None)
    out = results.with_earlier(new, old, "abc1234", results.bench_headline)
    last = out["earlier"][-1]
    assert last["commit"] == "abc1234" and last["step_over_floor"] == old["step_over_floor"]
    assert last["reproduce_no_video_s"] == old["reproduce_no_video_s"]
    txt = results.speed({"bench": out})
    assert "piqp build avx512f" in txt and "abc1234" in txt
    assert f"lifting {old['step_over_floor']['lifting']:.2f}× its floor" in txt
    assert "earlier" not in results.speed({"bench": new})
    job = json.loads((ROOT / "docs" / "results" / "main_job.json").read_text())
    intro = results.what_you_get({"bench": out, "main_job": job})
    assert f"{old['reproduce_no_video_s']:.0f} s in the earlier records" in intro
    assert "earlier records" not in results.what_you_get({"bench": new, "main_job": job})


def test_the_ab_record_ratios_come_from_its_rounds():
    """bench_ab.json's head / base ratios are the medians of its rounds' own ratios, and the README table shows
    them beside both commits."""
    import json
    import statistics

    a = json.loads((ROOT / "docs" / "results" / "bench_ab.json").read_text())
    for key in ("rollout_s", "free_motion_us", "lifting_us"):
        ratios = [r["head"][key] / r["base"][key] for r in a["rollout_rounds"]]
        assert a["median_ratio"][key] == statistics.median(ratios)
    if a["sweep_rounds"]:
        ratios = [r["head"]["run_wall_sum_s"] / r["base"]["run_wall_sum_s"] for r in a["sweep_rounds"]]
        assert a["median_ratio"]["sweep_run_wall"] == statistics.median(ratios)
    txt = results.speed_ab({"bench_ab": a})
    assert f"| {a['base']} (base) |" in txt and f"{a['median_ratio']['lifting_us']:.3f}" in txt


def test_bench_ab_refuses_an_unknown_commit(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_ab", ROOT / "scripts" / "bench_ab.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--base", "no-such-commit", "--out", str(tmp_path / "ab.json")]) == 2
    assert "is not a commit of this repository" in capsys.readouterr().err
    assert mod.main(["--base", "HEAD", "--out", str(tmp_path / "ab.txt")]) == 2
    assert "must end in .json" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
