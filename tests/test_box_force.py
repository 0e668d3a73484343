"""External box force of the scenarios (Plant.step(u, f_box)): both plants apply it alike."""

import numpy as np
import pytest

from impact_lfd.errors import SimulationDiverged
from impact_lfd.ode import OdePlant
from impact_lfd.params import Params
from impact_lfd.plant import MujocoPlant
from impact_lfd.state import BOX, NQ, State


def _free_flight_state() -> State:
    q = np.zeros(NQ)
    q[BOX] = [0.4, 0.6, 0.0]                   # box in the air, far from floor and shelf edge
    q[3:] = [-0.5, 1.5, 1.5, 1.5]              # end effectors far away
    return State(q, np.zeros(NQ), 0.0)


@pytest.mark.parametrize("plant_cls", [MujocoPlant, OdePlant])
def test_box_force_is_a_generalized_force_on_x_y_theta(plant_cls):
    p = Params()
    plant = plant_cls(p)
    f = np.array([3.0, 1.0, 0.02])              # [N, N, N m]
    mp = p.model
    expected = (f / np.array([mp.m_b, mp.m_b, mp.I_b]) + [0.0, -mp.g, 0.0]) * p.sim.dt
    plant.reset(_free_flight_state())
    plant.step(np.zeros(4), f)
    np.testing.assert_allclose(plant.state.qd[BOX], expected, rtol=1e-6, atol=1e-9)
    # the force lasts one step only: the next step without it is gravity alone
    plant.step(np.zeros(4))
    np.testing.assert_allclose(plant.state.qd[BOX] - expected, [0.0, -mp.g * p.sim.dt, 0.0], atol=1e-9)


@pytest.mark.parametrize("plant_cls", [MujocoPlant, OdePlant])
def test_bad_box_force_raises(plant_cls):
    plant = plant_cls(Params())
    plant.reset(_free_flight_state())
    with pytest.raises(SimulationDiverged, match="f_box"):
        plant.step(np.zeros(4), [1.0, np.nan, 0.0])
