"""impact-lfd export-model: the compiled MJCF of the actual parameters reloads to the same physics."""

import mujoco
import numpy as np
import pytest

from impact_lfd.cli import main
from impact_lfd.model import build_model, model_xml
from impact_lfd.params import Params

PHYSICAL = ("body_mass", "body_inertia", "body_ipos", "geom_size", "geom_pos", "site_pos", "pair_solref",
            "pair_solimp", "pair_friction", "pair_solreffriction", "pair_margin", "dof_damping",
            "body_invweight0", "key_qpos")


@pytest.mark.parametrize("params", [Params(), Params.as_written(),
                                    Params().replace(model=Params().model.replace(m_b=1.7, w_b=0.13))],
                         ids=["stabilized", "as_written", "changed"])
def test_reload_gives_the_same_physical_values(params):
    m = build_model(params)
    m2 = mujoco.MjModel.from_xml_string(model_xml(params))
    for f in PHYSICAL:
        np.testing.assert_array_equal(getattr(m2, f), getattr(m, f), err_msg=f)
    assert m2.opt.timestep == m.opt.timestep
    assert m2.opt.impratio == m.opt.impratio
    assert m2.opt.integrator == m.opt.integrator and m2.opt.cone == m.opt.cone
    np.testing.assert_array_equal(m2.opt.gravity, m.opt.gravity)


def test_cli_export_model(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "scene.xml"
    assert main(["export-model", "--out", str(out)]) == 0       # parent folders created
    m = mujoco.MjModel.from_xml_path(str(out))
    np.testing.assert_array_equal(m.pair_solref, build_model(Params()).pair_solref)
    assert main(["export-model", "--out", str(out)]) == 2       # no overwrite without --force
    assert "--force" in capsys.readouterr().err
    assert main(["export-model", "--out", str(out), "--force", "--variant", "as_written"]) == 0
    np.testing.assert_array_equal(mujoco.MjModel.from_xml_path(str(out)).dof_damping,
                                  build_model(Params.as_written()).dof_damping)
