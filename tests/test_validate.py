"""Cross-validation of MuJoCo against the ODE model (issue: physics, "Numbers to reach")."""

import json

import pytest

from impact_lfd.cli import main
from impact_lfd.params import Params
from impact_lfd.validate import TOLERANCES, check_tolerances, run_validation


@pytest.fixture(scope="module")
def results():
    return run_validation(Params(), cases=("drop", "squeeze", "push"))[0]


@pytest.mark.parametrize("case", ["drop", "squeeze", "push"])
def test_plants_agree_within_the_stated_tolerances(results, case):
    ok = check_tolerances(results)[case]
    rel = results[case]["relative_error"]
    assert all(ok.values()), {k: (rel.get(k), TOLERANCES[case][k]) for k in ok}


def test_drop_stiffness_is_2k_and_static_penetration_mg_over_2k(results):
    p = Params().model
    for plant in ("ode", "mujoco"):
        r = results["drop"][plant]
        assert r["fitted_stiffness_Npm"] == pytest.approx(2 * p.k_ccm, rel=0.02)
        assert r["static_penetration_m"] == pytest.approx(p.m_b * p.g / (2 * p.k_ccm), rel=0.05)


def test_squeeze_is_mirror_symmetric_on_both_plants(results):
    for plant in ("ode", "mujoco"):
        assert results["squeeze"][plant]["normal_force_asymmetry_N"] < 1e-6
        assert results["squeeze"][plant]["normal_force_N"] == pytest.approx(20.0, rel=0.01)


def test_as_written_drop_is_nearly_elastic():
    r = run_validation(Params.as_written(), cases=("drop",), plants=("ode",))[0]["drop"]["ode"]
    assert r["rebound_velocity_mps"] / 0.5 > 0.99


@pytest.mark.slow
def test_validate_command_writes_json_and_plots(tmp_path):
    out = tmp_path / "v"
    assert main(["validate", "--out", str(out)]) == 0
    js = json.loads((out / "validate.json").read_text())
    assert set(js) >= {"drop", "corner_drop", "squeeze", "push"}
    assert set(js["drop"]["ode"]) >= {"static_penetration_m", "peak_force_N", "contact_duration_s",
                                      "rebound_velocity_mps", "fitted_stiffness_Npm"}
    assert set(js["corner_drop"]["mujoco"]) >= {"first_contact_corner", "time_between_corner_contacts_s"}
    assert js["corner_drop"]["mujoco"]["first_contact_corner"] == js["corner_drop"]["ode"]["first_contact_corner"]
    assert all((out / f"validate_{c}.png").stat().st_size > 10_000 for c in ("drop", "squeeze", "push"))
    # an existing run is not overwritten without --force
    assert main(["validate", "--out", str(out)]) == 2


def _fake_validation(rel_err: float):
    """A ``write_validation`` stand-in whose drop case has ``rel_err`` on every drop tolerance."""

    def write_validation(out, params, cases, progress=None):
        out.mkdir(parents=True, exist_ok=True)
        (out / "validate.json").write_text("{}")
        return {"drop": {"relative_error": {k: rel_err for k in TOLERANCES["drop"]}}}

    return write_validation


@pytest.mark.parametrize("rel_err, code", [(0.0, 0), (1.0, 1)])
def test_validate_command_exits_1_when_a_check_is_out_of_tolerance(tmp_path, monkeypatch, capsys,
                                                                   rel_err, code):
    import impact_lfd.validate as validate

    monkeypatch.setattr(validate, "write_validation", _fake_validation(rel_err))
    assert main(["validate", "--out", str(tmp_path / "v"), "--cases", "drop"]) == code
    cap = capsys.readouterr()
    # every check is still printed, and the json is still written
    assert all(k in cap.out for k in TOLERANCES["drop"])
    assert (tmp_path / "v" / "validate.json").exists()
    assert ("OUT OF TOLERANCE" in cap.out) == (code == 1)
    assert ("out of tolerance" in cap.err) == (code == 1)


def test_one_job_per_case_writes_the_same_validate_json(tmp_path):
    """validate_case per case (as the pipeline's pool runs them, here in reverse order) and
    assemble_validation give write_validation's validate.json, byte for byte."""
    from impact_lfd.validate import assemble_validation, validate_case, write_validation

    cases = ("corner_drop", "push")
    one, split = tmp_path / "one", tmp_path / "split"
    one.mkdir()
    split.mkdir()
    write_validation(one, Params(), cases=cases)
    done = {c: validate_case(split, Params(), c) for c in reversed(cases)}
    assemble_validation(split, Params(), [(c, *done[c]) for c in cases])
    a = (one / "validate.json").read_text().replace(str(one), "DIR")
    b = (split / "validate.json").read_text().replace(str(split), "DIR")
    assert '"push"' in a and "validate_push.png" in a
    assert a == b
    assert sorted(p.name for p in split.glob("*.png")) == sorted(p.name for p in one.glob("*.png"))


@pytest.mark.parametrize("case", ["drop", "corner_drop", "squeeze", "push", "task"])
def test_validation_figure_has_one_legend_entry_per_plant(case, tmp_path, monkeypatch):
    """Panels with two curves per plant (two indentations, two forces) label the plant once."""
    import numpy as np

    from impact_lfd import figstyle, plots
    from impact_lfd.validate import Trace

    monkeypatch.setattr(figstyle, "DPI", 30)
    n = 50
    tr = Trace(np.linspace(0.0, 0.05, n), np.zeros((n, 7)), np.zeros((n, 7)), np.zeros((n, 4)), np.zeros((n, 4)),
               np.zeros((n, 4)))
    legends = []
    real = figstyle.save

    def save(fig, out_dir, name):
        legends.append([t.get_text() for t in fig.axes[-1].get_legend().get_texts()])
        return real(fig, out_dir, name)

    monkeypatch.setattr(figstyle, "save", save)
    [path] = plots.plot_validation({case: {"ode": {"a": tr}, "mujoco": {"a": tr}}}, tmp_path)
    assert path.is_file() and len(legends) == 1
    assert sorted(legends[0]) == sorted(plots.PLANT_STYLE[p]["label"] for p in ("ode", "mujoco"))
