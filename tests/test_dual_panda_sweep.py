"""``sweep``, ``ablate`` and ``execute --scenario`` with ``--task dual_panda``: the space, the departures, the
records they write and their bad input."""

import dataclasses
import json

import pytest

from impact_lfd.cli import main
from impact_lfd.errors import InputError


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# --------------------------------------------------------------------------
# the space and the departures (no rollout)


def test_the_space_takes_its_ranges_from_the_scenarios():
    from impact_lfd.dual_panda import scenarios as S
    from impact_lfd.dual_panda.params import PandaSweepParams
    from impact_lfd.registry import SPACES

    sp = SPACES.get("dual_panda")
    v = {k: (lo, hi) for k, lo, hi in sp.variables}
    assert sp.family == "dual_panda" and sp.to_dict()["task"] == "dual_panda"
    assert v["timing_ms"] == (-1e3 * S.ImpactTimingEarly().shift, 1e3 * S.ImpactTimingLate().shift)
    assert v["push_N"] == (-S.Disturbed().push, S.Disturbed().push)
    assert v["pitch_Nm"] == (-S.CornersReversed().torque, S.CornersReversed().torque)
    off = 1e3 * max(abs(x) for p in S.Offset().offset for x in p)
    assert v["plate_l_dx_mm"] == (-off, off) == v["plate_r_dz_mm"]
    assert v["friction_pct"][1] == PandaSweepParams().friction_pct and v["box_dx_mm"][1] == PandaSweepParams().box_dx_mm
    # a planar space's dict (a planar sweep_config.json) has no task key: old outputs resume
    assert "task" not in SPACES.get("default").to_dict() and SPACES.get("default").family == "planar"
    assert SPACES.names("planar") == ["default", "timing", "disturbance", "generalization"]


def test_a_perturbation_builds_the_scenarios_it_composes():
    from impact_lfd.dual_panda.params import DualPandaParams
    from impact_lfd.dual_panda.perturbations import build_run

    p = DualPandaParams()
    sc, plant = build_run({"timing_ms": -20.0, "push_N": 5.0, "friction_pct": 10.0, "plate_r_dz_mm": 3.0}, p)
    assert sc.timing_shift == pytest.approx(-0.02) and sc.push == 5.0 and sc.plate_offset[1] == (0.0, 0.003)
    assert plant.contact.mu == pytest.approx(1.1 * p.contact.mu) and plant.controller == p.controller
    _, same = build_run({"timing_ms": 5.0}, p)
    assert same == p                                   # no friction knob: the plant is the model's
    with pytest.raises(InputError, match="unknown knob.*'mismatch_ms'.*of the dual_panda task"):
        build_run({"mismatch_ms": 5.0}, p)


def test_unknown_knob_in_a_space_of_the_task(tmp_path):
    from impact_lfd.perturbations import Space, load_space

    with pytest.raises(InputError, match="unknown knob.*'box_mass_pct'.*valid knobs of the dual_panda task: "
                                         "plate_l_dx_mm"):
        Space("x", "d", (("box_mass_pct", 0.0, 1.0),), family="dual_panda")
    f = tmp_path / "s.toml"
    f.write_text('task = "dual_panda"\n[variables]\ntiming_ms = [-10, 10]\n')
    s = load_space(f)
    assert s.family == "dual_panda" and s.variables == (("timing_ms", -10.0, 10.0),)
    f.write_text('task = "triple_panda"\n[variables]\ntiming_ms = [-10, 10]\n')
    with pytest.raises(InputError, match="task = 'triple_panda'; use one of planar, dual_panda"):
        load_space(f)


def test_departures_set_their_parameter():
    from impact_lfd.dual_panda.ablation import DEPARTURES
    from impact_lfd.dual_panda.params import DualPandaParams

    p = DualPandaParams()
    q = DEPARTURES["cone_impratio"].apply(p, "pyramidal,1")
    assert (q.contact.cone, q.contact.impratio) == ("pyramidal", 1.0)
    assert DEPARTURES["cone_impratio"].current(p) == "elliptic,100" == f"{p.contact.cone},{p.contact.impratio:g}"
    assert DEPARTURES["torque_rate"].apply(p, "off").controller.torque_rate_on is False
    r = DEPARTURES["torque_rate"].apply(p, 500.0).controller
    assert r.torque_rate_on and r.torque_rate == 500.0
    assert DEPARTURES["torque_rate"].current(p) == p.controller.torque_rate
    assert DEPARTURES["squeeze"].apply(p, 15.0).controller.squeeze == 15.0
    f = DEPARTURES["friction_timeconst"]
    assert f.apply(p, 0.003).contact.solreffriction == (0.003, p.contact.solref[1])
    assert f.current(f.apply(p, 0.003)) == 0.003
    # MuJoCo's (0, 0) means the contact's solref: its time constant
    q = p.replace(contact=p.contact.replace(solreffriction=(0.0, 0.0)))
    assert f.current(q) == q.contact.solref[0] == 0.02
    n = DEPARTURES["normal_timeconst"]
    assert n.apply(p, 0.01).contact.solref == (0.01, p.contact.solref[1]) and n.current(p) == 0.02
    m = DEPARTURES["moment_cost"]
    assert m.apply(p, 0.0).controller.w_moment == 0.0 and m.current(p) == p.controller.w_moment == 1e-3
    for d in DEPARTURES.values():                      # each grid holds the default
        assert d.current(p) in d.values, d.name


@pytest.mark.parametrize("argv, needle", [
    (["sweep", "--task", "dual_panda", "m.npz", "--runs", "1", "--out", "x", "--space", "default"],
     "space 'default' perturbs the planar task, not dual_panda; with --task dual_panda use --space dual_panda"),
    (["sweep", "m.npz", "--runs", "1", "--out", "x", "--space", "dual_panda"],
     "space 'dual_panda' perturbs the dual_panda task, not planar; add --task dual_panda"),
    (["sweep", "--task", "dual_panda", "m.npz", "--runs", "1", "--out", "x", "--controllers", "rs,pid"],
     "unknown dual_panda controller(s) 'pid'; valid: rs, classical_interim, classical"),
    (["sweep", "--task", "dual_panda", "m.npz", "--runs", "1", "--out", "x", "--detector", "observer"],
     "the dual_panda task runs on its contact events only"),
    (["ablate", "--task", "dual_panda", "--seeds", "0..1", "--out", "x", "--departures", "squeeze,ee_damping"],
     "unknown departure(s) 'ee_damping'; valid departures of the dual_panda task: cone_impratio, squeeze, "
     "torque_rate"),
    (["ablate", "--task", "dual_panda", "--seeds", "0", "--out", "x", "--set", "controller.kpp=1"],
     "--set controller.kpp=1: unknown parameter controller.kpp; did you mean 'kp'?"),
    (["execute", "--task", "dual_panda", "m.npz", "--scenario", "earthquake", "--out", "x.npz"],
     "argument --scenario: invalid choice: 'earthquake' (choose from 'nominal', 'offset', 'disturbed', "
     "'impact_timing_early', 'impact_timing_late', 'reversed', 'plates_reversed', 'corners_reversed')"),
    (["execute", "m.npz", "--scenario", "plates_reversed", "--out", "x.npz"],
     "argument --scenario: invalid choice: 'plates_reversed' (choose from 'nominal', 'offset', 'disturbed', "
     "'reversed',"),
    (["execute", "m.npz", "--scenario=lift_offset", "--task=dual_panda", "--out", "x.npz"],
     "invalid choice: 'lift_offset' (choose from 'nominal', 'offset', 'disturbed', 'impact_timing_early'"),
])
def test_bad_input_is_one_line(argv, needle, capsys, tmp_path):
    argv = [str(tmp_path / a) if a in ("x", "x.npz", "m.npz") else a for a in argv]
    assert main(argv) == 2
    assert needle in _one_line(capsys)
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------
# runs (a 2-demonstration model)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from impact_lfd.dual_panda.commands import save_model
    from impact_lfd.dual_panda.learning import demonstrate, learn
    from impact_lfd.dual_panda.params import DualPandaParams

    p = DualPandaParams()
    path = tmp_path_factory.mktemp("dp") / "model.npz"
    save_model(path, learn(demonstrate(p, 0, n=2), p), p)
    return path


@pytest.mark.slow
def test_execute_plates_reversed_from_the_cli(model, tmp_path, capsys):
    out = tmp_path / "r.npz"
    rc = main(["execute", "--task", "dual_panda", str(model), "--scenario", "plates_reversed", "--out", str(out)])
    text = capsys.readouterr().out
    m = json.loads(out.with_suffix(".json").read_text())
    assert text.startswith("plates_reversed / rs: ") and m["scenario"] == "plates_reversed"
    assert m["first_plate"] == "r"                     # what the scenario is for: plate r touches first
    assert rc == (0 if m["success"] else 1)


@pytest.mark.slow
def test_tiny_sweep_writes_every_key_and_resumes(model, tmp_path):
    from impact_lfd.executors import Backend
    from impact_lfd.registry import SPACES
    from impact_lfd.sweep import sweep
    from inline_pool import InlinePool

    backend = Backend(InlinePool(), "inline", 1)
    s = sweep(model, 1, 0, tmp_path, space="dual_panda", controllers="rs,classical_interim", backend=backend,
              progress=False)
    planar_keys = {"runs", "space", "controllers", "bins", "runs_per_min", "workers", "executor"}
    assert set(s) == planar_keys and s["space"] == "dual_panda" and s["runs"] == 1
    for c in ("rs", "classical_interim"):
        d = s["controllers"][c]
        assert d["runs"] == 1 and d["success_rate"] in (0.0, 1.0) and len(d["ci95"]) == 2
        assert set(s["bins"][c]) == {"success_rate", "ci95", "peak_vel_error_median", "peak_vel_error_p90"}
    rows = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [(r["index"], r["controller"]) for r in sorted(rows, key=lambda r: r["controller"])] == [
        (0, "classical_interim"), (0, "rs")]
    for r in rows:
        assert r["error"] is None, r["error"]
        assert set(r["perturbation"]) == {k for k, *_ in SPACES.get("dual_panda").variables}
        assert r["metrics"]["scenario"] == "perturbed" and r["wall_s"] > 0
        assert "velocity" in r["metrics"]["peak_error_near_impacts"]
    rs = next(r for r in rows if r["controller"] == "rs")       # perturbation 0: a late timing, +25 ms
    assert rs["perturbation"]["timing_ms"] > 20 and rs["success"] and 10 < rs["mismatch_ms"] < 60
    assert rs["metrics"]["peak_error_near_impacts"]["velocity"] > 0
    a = json.loads((tmp_path / "analysis.json").read_text())
    assert set(a["by_knob"]) == set(rows[0]["perturbation"]) and a["by_knob"]["timing_ms"]["unit"] == "ms"
    assert a["space"]["task"] == "dual_panda" and "rs" in a["all_success"] and "classical_interim" in \
        a["peak_vel_error_ratio"]
    assert json.loads((tmp_path / "sweep_config.json").read_text())["space"]["task"] == "dual_panda"
    assert (tmp_path / "figures" / "success_vs_knobs.png").stat().st_size > 10_000
    # a rerun skips the finished runs; a planar space on this output is refused
    sweep(model, 1, 0, tmp_path, space="dual_panda", controllers="rs,classical_interim", backend=backend,
          progress=False, figures=False)
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2
    with pytest.raises(InputError, match="holds a sweep with another space"):
        sweep(model, 1, 0, tmp_path, space="disturbance", backend=backend, progress=False)


@pytest.mark.slow
def test_tiny_ablation_writes_every_key_and_resumes(tmp_path, monkeypatch):
    import impact_lfd.dual_panda.ablation as DA
    import impact_lfd.pipeline
    from impact_lfd.ablation import ablate
    from impact_lfd.dual_panda.params import DualPandaParams
    from inline_pool import InlinePool

    monkeypatch.setattr(impact_lfd.pipeline, "make_pool", InlinePool)
    monkeypatch.setitem(DA.DEPARTURES, "squeeze", dataclasses.replace(DA.DEPARTURES["squeeze"], values=(30.0,)))
    p = DualPandaParams()
    p = p.replace(learn=p.learn.replace(n_demos=2))
    res = ablate(tmp_path, [0], ["squeeze"], params=p, workers=1, scenarios=["nominal"], progress=False,
                 task="dual_panda")
    assert res["seeds"] == [0] and res["scenarios"] == ["nominal"] and res["task"] == "dual_panda"
    d = res["departures"]["squeeze"]
    for key in ("unit", "doc", "values", "chosen", "demo_success", "rs_success", "first_impact_phase_s",
                "peak_torque_rate_Nm_per_ms", "slip_mm", "failures", "runs"):
        assert key in d, key
    assert d["values"] == [30.0] and d["chosen"] == p.controller.squeeze and d["unit"] == "N"
    assert d["demo_success"]["30.0"] == 1.0 and d["rs_success"]["30.0"] == 1.0 and d["failures"]["30.0"] == []
    med, mx = d["first_impact_phase_s"]["30.0"]
    assert 0.0 < med <= mx < 0.2
    assert d["peak_torque_rate_Nm_per_ms"]["30.0"][1] <= 1.0 + 1e-6          # the limit holds
    assert json.loads((tmp_path / "ablation.json").read_text()) == json.loads(json.dumps(res))
    assert (tmp_path / "ablation.png").stat().st_size > 10_000
    n = len((tmp_path / "ablation.jsonl").read_text().splitlines())
    ablate(tmp_path, [0], ["squeeze"], params=p, workers=1, scenarios=["nominal"], progress=False, task="dual_panda")
    assert len((tmp_path / "ablation.jsonl").read_text().splitlines()) == n == 1
    with pytest.raises(InputError, match="unknown dual_panda scenario.*'reversed'"):
        ablate(tmp_path, [0], ["squeeze"], params=p, scenarios=["reversed"], task="dual_panda")
