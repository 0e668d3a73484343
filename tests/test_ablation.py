"""impact-lfd ablate: the grid of departures, written as the jobs finish, resumable."""

import json

import pytest

from impact_lfd.ablation import DEPARTURES, ablate, parse_seeds
from impact_lfd.cli import main
from impact_lfd.params import Params


def test_parse_seeds():
    assert parse_seeds("0..3") == [0, 1, 2, 3] and parse_seeds("7") == [7]


@pytest.mark.parametrize("argv, needle", [
    (["ablate", "--seeds", "5..3", "--out", "x"], "empty range"),
    (["ablate", "--seeds", "a..b", "--out", "x"], "give a range A..B"),
    (["ablate", "--seeds", "0..1", "--out", "x", "--departures", "ee_damping,friction"],
     "unknown departure(s) 'friction'; valid departures: ee_damping"),
])
def test_bad_input_is_one_line(argv, needle, capsys, tmp_path):
    argv = [a if a != "x" else str(tmp_path / "x") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_departures_set_their_parameter():
    p = Params()
    assert DEPARTURES["ee_damping"].apply(p, 25.0).departures.ee_joint_damping == 25.0
    q = DEPARTURES["extension_instants"].apply(p, "0.5,2;50,200")
    assert q.promp.t_fw == (0.5, 2.0) and q.promp.Z == (50, 200)
    assert DEPARTURES["ee_damping"].current(p) == p.departures.ee_joint_damping


@pytest.mark.slow
def test_tiny_grid_writes_every_key_and_resumes(tmp_path, monkeypatch):
    import impact_lfd.ablation as A

    monkeypatch.setitem(A.DEPARTURES, "baumgarte_kd", A.replace_grid("baumgarte_kd", (75.0,)))
    res = ablate(tmp_path, [0], ["baumgarte_kd"], workers=1, scenarios=["nominal"], progress=False)
    d = res["departures"]["baumgarte_kd"]
    for key in ("unit", "values", "demo_success", "rs_success", "first_impact_phase_s", "peak_input_N", "chosen",
                "failures", "min_normal_force_after_ramp_N"):
        assert key in d, key
    fmed, fmin = d["min_normal_force_after_ramp_N"]["75.0"]     # [median, min]: a floor
    assert Params().controller.lambda_N_min < fmin <= fmed
    assert d["values"] == [75.0] and d["chosen"] == Params().departures.loop_baumgarte_kd
    assert d["demo_success"]["75.0"] == 1.0 and d["rs_success"]["75.0"] == 1.0
    med, mx = d["first_impact_phase_s"]["75.0"]
    assert 0.0 < med <= mx < 0.2
    assert json.loads((tmp_path / "ablation.json").read_text())["seeds"] == [0]
    assert (tmp_path / "ablation.png").stat().st_size > 10_000          # the figure beside it
    # a rerun skips the finished job: the rows file does not grow
    n = len((tmp_path / "ablation.jsonl").read_text().splitlines())
    ablate(tmp_path, [0], ["baumgarte_kd"], workers=1, scenarios=["nominal"], progress=False)
    assert len((tmp_path / "ablation.jsonl").read_text().splitlines()) == n == 1


def test_the_default_run_is_made_once_and_filed_under_every_departure(tmp_path, monkeypatch):
    """Each departure at its default is the same (parameters, seed): one job, one row per departure."""
    import impact_lfd.ablation as A
    import impact_lfd.pipeline as P
    from inline_pool import InlinePool

    calls = []

    def fake_job(name, value, seed, params_dict, scenarios):
        calls.append((name, value, seed))
        return {"departure": name, "value": value, "seed": seed, "demo_success": [True],
                "rs": {"nominal": {"success": True, "failure": None, "first_impact_phase_s": 0.05,
                                   "peak_input_N": 10.0 + value,
                                   "min_normal_force_after_ramp_N": 20.0 - seed}}}

    p = Params()
    ee, corner = p.departures.ee_joint_damping, p.departures.ground_damping
    monkeypatch.setattr(A, "_job", fake_job)
    monkeypatch.setattr(P, "make_pool", InlinePool)
    monkeypatch.setitem(A.DEPARTURES, "ee_damping", A.replace_grid("ee_damping", (50.0, ee)))
    monkeypatch.setitem(A.DEPARTURES, "corner_damping", A.replace_grid("corner_damping", (0.0, corner)))
    res = ablate(tmp_path, [0, 1], ["ee_damping", "corner_damping"], scenarios=["nominal"], progress=False)
    assert len(calls) == 6                          # 8 (departure, value, seed), the defaults shared per seed
    rows = [json.loads(ln) for ln in (tmp_path / "ablation.jsonl").read_text().splitlines()]
    assert len(rows) == 8
    shared = [r for r in rows if "same_run_as" in r]
    assert len(shared) == 2 and all(r["rs"]["nominal"]["peak_input_N"] == 10.0 + ee for r in shared)
    assert res["departures"]["corner_damping"]["peak_input_N"][str(corner)] == [10.0 + ee, 10.0 + ee]
    assert res["departures"]["corner_damping"]["min_normal_force_after_ramp_N"][str(corner)] == [19.5, 19.0]
    # resumed with a row lost: the same run already on file serves it, no job runs
    (tmp_path / "ablation.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows
                                                     if not (r["departure"] == "corner_damping"
                                                             and r["value"] == corner and r["seed"] == 1)))
    ablate(tmp_path, [0, 1], ["ee_damping", "corner_damping"], scenarios=["nominal"], progress=False)
    assert len(calls) == 6 and len((tmp_path / "ablation.jsonl").read_text().splitlines()) == 8
