"""Parameter files, --set overrides and provenance (impact_lfd.config)."""

import tomllib

import pytest

from impact_lfd.cli import main
from impact_lfd.config import apply_overrides, load_params_file, provenance, to_toml, write_config
from impact_lfd.errors import InputError
from impact_lfd.params import Params


def test_file_then_overrides_set_the_fields(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[controller]\nkp = 400\nkd = 40.0\n\n[promp]\nZ = [60, 210]\nt_fw = [0.5, 2.0]\n")
    p = load_params_file(f)
    assert p.controller.kp == 400.0 and isinstance(p.controller.kp, float) and p.controller.kd == 40.0
    assert p.promp.Z == (60, 210) and p.promp.t_fw == (0.5, 2.0)
    p = apply_overrides(p, ["controller.kp=900", "departures.loop_point=current", "promp.h=2e-4"])
    assert p.controller.kp == 900.0 and p.departures.loop_point == "current" and p.promp.h == 2e-4
    assert p.model == Params().model                       # untouched groups keep their defaults


@pytest.mark.parametrize("item, what", [
    ("controller.kpp=1", "did you mean 'kp'"),
    ("contoller.kp=1", "did you mean 'controller'"),
    ("controller.kp=[1, 2]", "takes a number"),
    ("promp.Z=[50]", "a list of 2 integers"),
    ("promp.Z=[50.5, 200]", "takes a integer"),
    ("controller.kd=0", "must be > 0"),
    ("promp.t_fw=[0.5, -1.0]", "must be <"),
    ("controller.ref_acceleration=jerk", "use one of"),
    ("controller.kp", "section.key=value"),
    ("controller.kp=nan", "finite"),
])
def test_bad_overrides_name_the_field(item, what):
    with pytest.raises(InputError, match=what.replace("[", r"\[")):
        apply_overrides(Params(), [item])


def test_bad_files(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[controller\nkp = 1\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_params_file(f)
    f.write_text("[sim]\ndtt = 0.001\n")
    with pytest.raises(InputError, match="did you mean 'dt'"):
        load_params_file(f)
    f.write_text("controller = 1\n")
    with pytest.raises(InputError, match="must be a table"):
        load_params_file(f)


def test_config_round_trips_and_records_provenance(tmp_path):
    p = apply_overrides(Params.as_written(), ["controller.kp=123", "promp.Z=[40, 190]"])
    path = write_config(tmp_path, p, ["impact-lfd", "demos"])
    data = tomllib.loads(path.read_text())
    prov = data["provenance"]
    assert prov["command"] == "impact-lfd demos"
    assert {"impact_lfd", "mujoco", "numpy", "scipy", "qpsolvers", "piqp", "git_commit"} <= set(prov)
    assert load_params_file(path) == p                       # a config.toml is a --params file
    assert tomllib.loads(to_toml(Params())) .keys() >= {"model", "departures", "sim", "controller", "promp"}


def test_provenance_has_versions():
    prov = provenance(["x"])
    assert prov["mujoco"] and prov["numpy"] and prov["command"] == "x"


def test_learn_takes_hyper_parameters_from_set(tmp_path, seed0_demos):
    from impact_lfd.demos import save_demos
    from impact_lfd.learning import load_model

    demos = tmp_path / "d.npz"
    save_demos(demos, seed0_demos, Params(), 0, "mujoco")
    out = tmp_path / "m.npz"
    assert main(["learn", str(demos), "--out", str(out), "--set", "promp.Z=[40, 180]"]) == 0
    m = load_model(out)
    assert (m.promps[0].Z, m.promps[1].Z) == (40, 180)
    cfg = tomllib.loads((tmp_path / "m.config.toml").read_text())
    assert cfg["promp"]["Z"] == [40, 180]
    assert main(["learn", str(demos), "--out", str(out)]) == 2          # exists: --force needed


def test_file_headers_record_their_provenance(tmp_path):
    import numpy as np

    from impact_lfd.io import read_header, save_npz

    save_npz(tmp_path / "x.npz", {"a": np.zeros(2)}, kind="k", schema_version=1)
    prov = read_header(tmp_path / "x.npz")["provenance"]
    assert {"impact_lfd", "mujoco", "numpy", "qpsolvers", "piqp", "git_commit", "command"} <= set(prov)


def test_overrides_and_files_take_a_tasks_own_parameter_groups(tmp_path, capsys):
    """``--set`` / ``--params`` work on the dual-Panda task's DualPandaParams as on Params."""
    from impact_lfd.dual_panda.params import DualPandaParams

    p = apply_overrides(DualPandaParams(), ["contact.impratio=1", "script.t_transport=1.0"])
    assert p.contact.impratio == 1.0 and p.script.t_transport == 1.0 and p.scene == DualPandaParams().scene
    f = tmp_path / "dp.toml"
    f.write_text(to_toml(p))
    assert load_params_file(f, DualPandaParams()) == p
    with pytest.raises(InputError, match=r"unknown parameter group 'model'.*groups: scene, contact, sim"):
        apply_overrides(DualPandaParams(), ["model.m_b=2"])
    with pytest.raises(InputError, match="must be > 0"):
        apply_overrides(DualPandaParams(), ["contact.impratio=-1"])
    # on the command line: one line, exit 2, before anything runs
    assert main(["demos", "--task", "dual_panda", "--set", "contact.impratoi=1", "--out",
                 str(tmp_path / "d.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown parameter contact.impratoi; did you mean 'impratio'?" in err[0]
    assert not (tmp_path / "d.npz").exists()
