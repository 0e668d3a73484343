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
                "failures"):
        assert key in d, key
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
