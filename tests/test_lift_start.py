"""A run that starts in the lifting mode with an offset (thesis fig. 4-13, section 4-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_lfd.errors import InputError
from impact_lfd.kinematics import ee_in_box
from impact_lfd.log import FREE, IMPACT1, IMPACT2, LIFT
from impact_lfd.modes import ModeTracker
from impact_lfd.params import Params
from impact_lfd.state import BOX, Contacts

P = Params()


def _contacts(delta, on_shelf=(False, False, False, False)) -> Contacts:
    z = np.zeros(4)
    return Contacts(delta=np.asarray(delta, dtype=float), delta_dot=z, lambda_N=z, lambda_T=z,
                    on_shelf=np.asarray(on_shelf, dtype=bool))


def test_tracker_started_in_lift_has_the_grasp_at_its_first_update_and_goes_on_from_there():
    tr = ModeTracker(P, initial_mode=LIFT)
    grasped = (1e-4, 1e-4, -0.3, -0.3)
    assert tr.update(0.5, _contacts(grasped)) == LIFT
    assert tr.events["first_ee_contact"] == tr.events["grasp_complete"] == 0.5
    assert math.isnan(tr.events["first_shelf_contact"]) and tr.first_ee is None
    assert tr.update(0.501, _contacts((1e-4, 1e-4, 1e-4, -1e-3), (False, False, True, True))) == IMPACT2
    assert tr.events["first_shelf_contact"] == 0.501 and tr.first_corner == "left"
    tr.reset()                                     # back to the initial mode, not to FREE
    assert tr.mode == LIFT and math.isnan(tr.events["grasp_complete"])


def test_tracker_default_start_is_free_and_impact_phases_are_refused():
    tr = ModeTracker(P)
    assert tr.update(0.0, _contacts((-0.1, -0.1, 1e-4, 1e-4))) == FREE
    assert math.isnan(tr.events["grasp_complete"])
    with pytest.raises(InputError, match="starts in FREE"):
        ModeTracker(P, initial_mode=IMPACT1)


def test_rollout_refuses_an_empty_time_span(seed0_model):
    from impact_lfd.execution import make_controller
    from impact_lfd.plant import MujocoPlant
    from impact_lfd.rollout import rollout

    with pytest.raises(InputError, match="t0 < t_end"):
        rollout(MujocoPlant(P), make_controller("rs", seed0_model, P), P, np.zeros(7), t0=1.0, t_end=1.0)


@pytest.fixture(scope="module")
def lift_run(seed0_model):
    from impact_lfd.execution import run_execution

    return run_execution(seed0_model, "lift_offset", "rs", "mujoco", P)


@pytest.mark.slow
def test_lift_offset_starts_grasped_in_lift_at_the_mean_grasp_time_with_the_offset(seed0_model, lift_run):
    from impact_lfd.registry import SCENARIOS

    log, m = lift_run
    task = seed0_model.provenance["task"]
    sc = SCENARIOS.get("lift_offset")
    t0 = round(task["events_mean"]["grasp_complete"] / P.sim.dt) * P.sim.dt
    assert tuple(log.mode[0]) == LIFT and not log.mode_mask(FREE).any() and not log.mode_mask(IMPACT1).any()
    assert log.t[0] == pytest.approx(t0, abs=1e-12) and log.events["grasp_complete"] == log.t[0]
    # the box starts box_offset away from the learned mode-1 mean, the grasp as demonstrated
    ref0 = seed0_model.reference().q_ref(float(log.t[0]), 1)
    np.testing.assert_allclose(log.q[0, BOX] - ref0, sc.box_offset, atol=1e-9)
    np.testing.assert_allclose(ee_in_box(log.q[0]).reshape(4), task["ee_in_box_grasp_mean"], atol=1e-9)
    assert np.all(log.delta[0, :2] > 0) and np.all(log.lambda_N[0, :2] > 0)      # in contact from the start
    assert np.all(np.abs(log.qd[0]) == 0.0)


def _box_error(log, ref, t_from: float, t_to: float) -> np.ndarray:
    """|(x_b, y_b) - q_ref(t, 1)| [m] at the lifting samples in [t_from, t_to]."""
    ks = np.flatnonzero(log.mode_mask(LIFT) & (log.t >= t_from - 1e-9) & (log.t <= t_to + 1e-9))
    return np.array([np.linalg.norm(log.q[k, :2] - ref.q_ref(float(log.t[k]), 1)[:2]) for k in ks])


@pytest.mark.slow
def test_lift_offset_converges_to_the_nominal_runs_tracking_and_places_the_box(seed0_model, lift_run):
    from impact_lfd.execution import run_execution
    from impact_lfd.registry import SCENARIOS

    log, m = lift_run
    off = SCENARIOS.get("lift_offset").box_offset
    ref = seed0_model.reference()
    nominal, _ = run_execution(seed0_model, "nominal", "rs", "mujoco", P)
    t0 = float(log.t[0])
    assert _box_error(log, ref, t0, t0)[0] == pytest.approx(math.hypot(off[0], off[1]))
    # 0.3 s on, the offset is gone: the error is the nominal run's (the lag of the zero-acceleration law 4-30)
    a, b = _box_error(log, ref, t0 + 0.3, t0 + 1.0), _box_error(nominal, ref, t0 + 0.3, t0 + 1.0)
    assert a.size == b.size > 600
    assert np.max(np.abs(a - b)) < 1e-3
    assert m["success"], m["failure"]
    assert m["min_normal_force_N_mode1_after_ramp"] >= 0.9 * P.controller.lambda_N_min


def test_lift_offset_needs_the_grasp_placement():
    from impact_lfd.registry import SCENARIOS

    task = {"events_mean": {"grasp_complete": 0.4}}
    with pytest.raises(InputError, match="re-run 'impact-lfd learn'"):
        SCENARIOS.get("lift_offset").setup(task, object(), P)
