"""The MJCF model, the parameters and the contact tuning (issue: physics)."""

import math

import mujoco
import numpy as np
import pytest

from impact_lfd.errors import ParameterError
from impact_lfd.model import assets_dir, build_model, contact_tuning, equivalent_linear_damping, pair_invweights
from impact_lfd.params import ModelParams, Params, ProMPParams
from impact_lfd.plant import MujocoPlant
from impact_lfd.state import State


def test_model_compiles_steps_without_warnings_and_names_everything():
    m = build_model(Params())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(500):
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning)
    for objtype, n in ((mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
                       (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom), (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
                       (mujoco.mjtObj.mjOBJ_PAIR, m.npair), (mujoco.mjtObj.mjOBJ_SITE, m.nsite)):
        for i in range(1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0, n):  # body 0 is the world
            assert mujoco.mj_id2name(m, objtype, i), f"unnamed {objtype} {i}"
    assert m.nkey >= 1 and m.nq == 7 and m.nu == 4


def test_end_effectors_collide_only_with_the_box():
    m = build_model(Params())
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
    for p in range(m.npair):
        assert box in (m.pair_geom1[p], m.pair_geom2[p])


def test_params_reach_the_model():
    p = Params(model=ModelParams(m_b=2.0, w_b=0.2, x_shelf=0.9, y_shelf=0.8))
    m = build_model(p)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "box")
    assert m.body_mass[b] == pytest.approx(2.0)
    assert m.body_inertia[b][1] == pytest.approx(p.model.I_b)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "shelf")
    assert m.geom_pos[g][0] - m.geom_size[g][0] == pytest.approx(0.9)
    assert m.geom_pos[g][2] + m.geom_size[g][2] == pytest.approx(0.8)


@pytest.mark.parametrize("bad", [dict(m_b=-1.0), dict(m_1=float("nan")), dict(k_ccm=0.0), dict(w_b=float("inf"))])
def test_parameter_validation_rejects_bad_values(bad):
    name = next(iter(bad))
    with pytest.raises(ParameterError, match=name):
        ModelParams(**bad)


def test_promp_params_validation():
    with pytest.raises(ParameterError, match="t_bw"):
        ProMPParams(t_bw=(0.9, 0.0))
    with pytest.raises(ParameterError, match="Z"):
        ProMPParams(Z=(0, 200))
    with pytest.raises(ParameterError, match="h"):
        ProMPParams(h=0.0)


def test_params_round_trip_through_dict():
    p = Params()
    assert Params.from_dict(p.to_dict()) == p
    assert Params.from_dict(Params.as_written().to_dict()) == Params.as_written()


def test_contact_tuning_is_a_spring_damper_of_k():
    """Direct solref S = k Â per contact, k/2 per floor contact (two per corner)."""
    p = Params.as_written()
    m = build_model(p)
    A = pair_invweights(m)
    t = contact_tuning(p, A)
    assert -t["ee1_box"].solref[0] == pytest.approx(p.model.k_ccm * A["ee1_box"])
    assert -t["box_floor"].solref[0] == pytest.approx(p.model.k_ccm / 2 * A["box_floor"])
    # the thesis damping is tiny: the contacts are nearly elastic
    assert equivalent_linear_damping(1e5, 20.0, 0.5, 0.5) < 0.05


def test_mujoco_static_penetration_of_the_flat_box_is_mg_over_2k():
    p = Params()
    pl = MujocoPlant(p)
    q = np.array([0.4, p.model.h_b / 2, 0, -1.0, 0.5, 2.0, 0.5])
    pl.reset(State(q, np.zeros(7)))
    u = np.array([0, p.model.m_1 * p.model.g, 0, p.model.m_2 * p.model.g])
    for _ in range(600):
        pl.step(u)
    c = pl.contacts()
    expected = p.model.m_b * p.model.g / (2 * p.model.k_ccm)
    np.testing.assert_allclose(c.delta[2:], expected, rtol=0.01)
    np.testing.assert_allclose(c.lambda_N[2:].sum(), p.model.m_b * p.model.g, rtol=0.01)


def test_mujoco_readout_signs_positive_delta_means_contact():
    p = Params()
    pl = MujocoPlant(p)
    pen = 1e-3
    q = np.array([0.4, 0.5, 0.0, 0.35 + pen, 0.5, 0.6, 0.5])  # EE 1 1 mm inside the left side
    pl.reset(State(q, np.zeros(7)))
    c = pl.contacts()
    assert c.delta[0] == pytest.approx(pen)
    assert c.lambda_N[0] > 0 and c.lambda_N[1] == 0
    assert c.delta[1] < 0
    assert np.all(c.delta[2:] < 0) and np.all(c.lambda_N[2:] == 0)


def test_assets_dir_has_the_mjcf():
    assert (assets_dir() / "box_shelf.xml").exists()
    assert math.isfinite(Params().model.I_b)


def test_derived_contact_numbers_match_an_integrated_impact():
    """The README's derived restitution and damping of (2-35) (``derived.*`` markers) against a simulated impact."""
    from scipy.integrate import solve_ivp

    from impact_lfd.model import derived_contact_numbers

    p = Params()
    mp, v = p.model, p.sim.mj_damping_ref_speed
    d = derived_contact_numbers(p)
    m = mp.m_b / 2

    def rhs(_, y):  # a corner of effective mass m_b / 2 hitting the floor: (2-35) to first order
        return [y[1], -(mp.k_ccm * y[0] + mp.c_ccm * y[0] * y[1]) / m]

    def out(_, y):
        return y[0]
    out.terminal, out.direction = True, -1
    sol = solve_ivp(rhs, (0, 1.0), [0.0, v], events=out, rtol=1e-11, atol=1e-14, max_step=1e-5,
                    first_step=1e-7)
    e = -sol.y_events[0][0][1] / v
    assert 0.999 < e < 1.0
    assert d["restitution"] == pytest.approx(e, abs=1e-6)
    # the linear damper that dissipates the same energy restitutes the same
    zeta = d["linear_damping"] / (2 * math.sqrt(mp.k_ccm * m))
    assert math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)) == pytest.approx(e, abs=1e-6)


def test_state_selectors_are_slices_for_contiguous_joints_and_index_arrays_otherwise():
    import numpy as np

    from impact_lfd.plant import _selector

    x = np.arange(10.0) * 1.5
    assert _selector(np.arange(2, 9)) == slice(2, 9)
    order = np.array([0, 1, 2, 5, 6, 3, 4])
    sel = _selector(order)
    assert isinstance(sel, np.ndarray) and x[sel].tolist() == np.take(x, order).tolist()
