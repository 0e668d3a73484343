"""Mode tracker on synthetic contact sequences (sections 2-1-2, 4-3-5, eqs. 4-25..4-28)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impact_lfd.log import DONE, EVENTS, FREE, IMPACT1, IMPACT2, LIFT
from impact_lfd.modes import ModeTracker
from impact_lfd.params import ControllerParams, Params
from impact_lfd.state import Contacts

DT = 1e-3
PARAMS = Params()
DIM = PARAMS.controller.delta_im          # 0.02 s


def contacts(delta, on_shelf=(False, False, False, False)) -> Contacts:
    z = np.zeros(4)
    return Contacts(delta=np.asarray(delta, dtype=float), delta_dot=z, lambda_N=z, lambda_T=z,
                    on_shelf=np.asarray(on_shelf, dtype=bool))


def run(seq, params=PARAMS):
    """Feed ``seq`` = list of (delta(4), on_shelf(4)) at t = n * DT; return tracker and modes."""
    tr = ModeTracker(params)
    modes = [tr.update(n * DT, contacts(d, s)) for n, (d, s) in enumerate(seq)]
    return tr, modes


# a floor-resting box: both corners slightly indented, floor active
FLOOR = (1e-4, 1e-4)
NOSHELF = (False, False, False, False)
SHELF = (False, False, True, True)


def scenario(n_ee1: int, n_ee2: int, n_c3: int, n_c4: int, n_end: int = 2000, bounce=None):
    """Synthetic rollout: EE 1/2 touch at samples n_ee1/n_ee2 and stay; the box leaves the
    floor at sample 700, corners p_3/p_4 touch the shelf at n_c3/n_c4 and stay."""
    seq = []
    for n in range(n_end):
        d1 = 1e-3 if n >= n_ee1 else -0.01
        d2 = 1e-3 if n >= n_ee2 else -0.01
        if bounce is not None and bounce[0] <= n < bounce[1]:
            d2 = -1e-4
        if n < 700:                                   # on the floor
            d3, d4 = FLOOR
            flags = NOSHELF
        elif n < 1200:                                # in the air, corners left of the shelf
            d3, d4 = -0.3, -0.3
            flags = NOSHELF
        else:                                         # over the shelf
            d3 = 2e-4 if n >= n_c3 else -0.005
            d4 = 2e-4 if n >= n_c4 else -0.005
            flags = SHELF
        seq.append(((d1, d2, d3, d4), flags))
    return seq


@pytest.mark.parametrize("first_ee", ["left", "right"])
@pytest.mark.parametrize("first_corner", ["left", "right"])
def test_full_sequence_both_orders(first_ee, first_corner):
    n_a, n_b = 360, 372                                   # first and second EE contact
    n_ee1, n_ee2 = (n_a, n_b) if first_ee == "left" else (n_b, n_a)
    m_a, m_b = 1750, 1762                                 # first and second shelf contact
    n_c3, n_c4 = (m_a, m_b) if first_corner == "left" else (m_b, m_a)
    tr, modes = run(scenario(n_ee1, n_ee2, n_c3, n_c4))
    assert tr.first_ee == first_ee and tr.first_corner == first_corner
    ev = tr.events
    assert ev["first_ee_contact"] == pytest.approx(n_a * DT)
    # eq. (4-26): first sample with t > t_init + Delta_im, t_init = n_b * DT
    assert ev["grasp_complete"] == pytest.approx(n_b * DT + DIM + DT)
    assert ev["first_shelf_contact"] == pytest.approx(m_a * DT)
    assert ev["placed"] == pytest.approx(m_b * DT + DIM + DT)
    # the mode sequence is FREE, IMPACT1, LIFT, IMPACT2, DONE, entered at the event samples
    modes = np.array(modes)
    changes = [0] + [n for n in range(1, len(modes)) if tuple(modes[n]) != tuple(modes[n - 1])]
    assert [tuple(modes[n]) for n in changes] == [FREE, IMPACT1, LIFT, IMPACT2, DONE]
    for name, n in zip(EVENTS, changes[1:], strict=True):
        assert ev[name] == pytest.approx(n * DT)
    assert tr.mode == DONE and tr.done and tr.t_mode_start == pytest.approx(ev["placed"])


def test_floor_contacts_do_not_trigger_shelf_event():
    """The box rests on the floor at the start of lifting: corners positive, on_shelf False."""
    tr, modes = run(scenario(300, 305, 10**9, 10**9, n_end=1200))
    assert tr.mode == LIFT
    assert math.isnan(tr.events["first_shelf_contact"]) and tr.first_corner is None
    # floor contacts all through lifting (the box was never lifted) still do not count
    seq = [((1e-3, 1e-3, 1e-3, 1e-3), NOSHELF)] * 500
    tr, _ = run(seq)
    assert tr.mode == LIFT


def test_corner_on_floor_while_other_on_shelf():
    """p_3 still over the floor (on_shelf False) and p_4 on the shelf: only p_4 counts."""
    seq = [((1e-3, 1e-3, 1e-4, 1e-4), NOSHELF)] * 100
    seq += [((1e-3, 1e-3, 1e-3, 2e-4), (False, False, False, True))] * 200
    tr, modes = run(seq)
    assert tr.mode == IMPACT2 and tr.first_corner == "right"
    assert tr.events["first_shelf_contact"] == pytest.approx(100 * DT)
    assert math.isnan(tr.events["placed"])


def test_delta_im_delay_exactly():
    # both EEs in contact from sample 50
    seq = [((-1.0, -1.0, 0.0, 0.0), NOSHELF)] * 50 + [((1e-3, 1e-3, 0.0, 0.0), NOSHELF)] * 100
    tr = ModeTracker(PARAMS)
    modes = [tr.update(n * DT, contacts(d, s)) for n, (d, s) in enumerate(seq)]
    n_switch = modes.index(LIFT)
    assert modes[50] == IMPACT1                      # simultaneous first contact
    assert tr.first_ee == "left"                     # tie -> left
    assert n_switch == 50 + round(DIM / DT) + 1      # t > t_init + Delta_im, strictly
    # a longer Delta_im delays the switch accordingly
    p = Params(controller=ControllerParams(delta_im=0.05))
    tr2 = ModeTracker(p)
    modes2 = [tr2.update(n * DT, contacts(d, s)) for n, (d, s) in enumerate(seq)]
    assert modes2.index(LIFT) == 50 + 50 + 1


def test_simultaneous_first_contact_larger_indentation_wins():
    for d, want in (((1e-4, 3e-4), "right"), ((3e-4, 1e-4), "left")):
        tr = ModeTracker(PARAMS)
        tr.update(0.0, contacts((-1, -1, 0, 0)))
        assert tr.update(DT, contacts((*d, 0, 0))) == IMPACT1
        assert tr.first_ee == want
        assert tr.t_init == pytest.approx(DT)
    for d, want in (((1e-4, 3e-4), "right"), ((3e-4, 1e-4), "left")):
        tr = ModeTracker(PARAMS)
        tr.update_flags(0.0, (1, 1, 1e-4, 1e-4), NOSHELF)
        tr.update_flags(0.1, (1, 1, 1e-4, 1e-4), NOSHELF)
        assert tr.mode == LIFT
        assert tr.update_flags(0.2, (1, 1, *d), SHELF) == IMPACT2
        assert tr.first_corner == want


def test_contact_lost_before_delta_im_resets_t_init():
    # EE 2 bounces off (delta_2 <= 0) for 5 samples, 10 samples after both touched
    seq = scenario(360, 372, 10**9, 10**9, n_end=700, bounce=(382, 387))
    tr, modes = run(seq)
    # t_init restarts at 387: switch at 387 + 21
    assert tr.events["grasp_complete"] == pytest.approx(387 * DT + DIM + DT)
    assert all(m == IMPACT1 for m in modes[360:408])
    # same on the shelf: p_4 loses contact briefly
    seq = [((1e-3, 1e-3, 1e-4, 1e-4), NOSHELF)] * 30
    seq += [((1e-3, 1e-3, 2e-4, 2e-4), SHELF)] * 10
    seq += [((1e-3, 1e-3, 2e-4, -1e-5), SHELF)] * 3
    seq += [((1e-3, 1e-3, 2e-4, 2e-4), SHELF)] * 40
    tr, modes = run(seq)
    assert tr.events["first_shelf_contact"] == pytest.approx(30 * DT)
    assert tr.events["placed"] == pytest.approx(43 * DT + DIM + DT)


def test_both_lost_during_impact_phase_stays_in_impact_phase():
    seq = [((1e-3, -1e-3, 0, 0), NOSHELF)] * 10 + [((-1e-3, -1e-3, 0, 0), NOSHELF)] * 100
    tr, modes = run(seq)
    assert tr.mode == IMPACT1 and set(modes) == {IMPACT1}
    assert tr.first_ee == "left" and tr.events["first_ee_contact"] == 0.0


def test_done_is_absorbing_and_initial_state():
    tr = ModeTracker(PARAMS)
    assert tr.mode == FREE and (tr.i, tr.k) == (0, 0) and math.isnan(tr.t_mode_start)
    assert all(math.isnan(tr.events[e]) for e in EVENTS) and tr.first_ee is None
    tr.update(0.0, contacts((-1, -1, 1e-4, 1e-4), SHELF))     # shelf flags ignored in FREE
    assert tr.mode == FREE and tr.t_mode_start == 0.0
    seq_t = 0.0
    for d, s in [((1, 1, 0, 0), NOSHELF)] * 30 + [((1, 1, 1, 1), SHELF)] * 30:
        seq_t += DT
        tr.update(seq_t, contacts(d, s))
    assert tr.mode == DONE and not tr.in_impact_phase
    placed = tr.events["placed"]
    tr.update(seq_t + DT, contacts((-1, -1, -1, -1)))
    assert tr.mode == DONE and tr.events["placed"] == placed
    s = tr.summary()
    assert s["mode"] == [2, 0] and s["first_corner"] == "left" and s["events"]["placed"] == placed
    tr.reset()
    assert tr.mode == FREE and tr.first_corner is None and math.isnan(tr.events["placed"])


def test_an_end_effector_off_the_side_is_no_contact_whatever_its_delta():
    """delta_j > 0 above the box (past the side's line, 4-6) fires no event; level with the side it does."""
    z = np.zeros(4)
    d = np.array([2e-3, 1e-3, -1.0, -1.0])
    above = Contacts(delta=d, delta_dot=z, lambda_N=z, lambda_T=z, on_shelf=np.zeros(4, bool),
                     ee_alongside=np.array([False, False]))
    tr = ModeTracker(PARAMS)
    for n in range(50):
        assert tr.update(n * DT, above) == FREE
    assert above.ee_touching().tolist() == [False, False]
    level1 = Contacts(delta=d, delta_dot=z, lambda_N=z, lambda_T=z, on_shelf=np.zeros(4, bool),
                      ee_alongside=np.array([True, False]))
    assert tr.update(50 * DT, level1) == IMPACT1 and tr.first_ee == "left"
    assert level1.ee_touching().tolist() == [True, False]
    # the readout of both plants reports the flag; None (synthetic readouts) means level
    assert contacts(d).ee_touching().tolist() == [True, True]


def test_ee_alongside_is_the_side_extent_in_the_box_frame():
    from impact_lfd.kinematics import ee_alongside

    m = PARAMS.model
    q = np.array([0.4, 0.05, 0.0, 0.35, 0.05, 0.45, 0.05])
    assert ee_alongside(q, m).tolist() == [True, True]
    q2 = q.copy()
    q2[4] = q[1] + m.h_b / 2 + m.ee_radius + 1e-3          # end effector 1 just over the top corner's reach
    assert ee_alongside(q2, m).tolist() == [False, True]
    # tilted box: the test is in the box frame (a point on the side line stays level)
    th = 0.3
    q3 = q.copy()
    q3[2] = th
    q3[3:5] = q[:2] + np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ [-m.w_b / 2, 0.04]
    assert ee_alongside(q3, m)[0]
    np.testing.assert_array_equal(ee_alongside(np.stack([q, q2, q3]), m),
                                  [ee_alongside(x, m) for x in (q, q2, q3)])
