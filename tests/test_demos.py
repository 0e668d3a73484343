"""Closed-loop demonstrations, the rollout log and the demos/validate commands."""

import json

import numpy as np
import pytest

from impact_lfd.cli import main
from impact_lfd.demos import demo_rngs, run_demo
from impact_lfd.log import EVENTS, load_rollouts
from impact_lfd.params import Params


@pytest.fixture(scope="module")
def demo():
    return run_demo(Params(), demo_rngs(0, 1)[0], "mujoco")


def test_one_demonstration_succeeds_on_mujoco(demo):
    assert demo.success, demo.failure
    ev = demo.events
    assert all(np.isfinite(ev[e]) for e in EVENTS)
    assert ev["first_ee_contact"] < ev["grasp_complete"] < ev["first_shelf_contact"] < ev["placed"]
    assert 0.25 < ev["first_ee_contact"] < 0.45  # issue 3: first contact at ~0.3-0.4 s
    assert demo.first_ee in ("left", "right") and demo.first_corner in ("left", "right")
    # modes appear in order and the log is finite
    modes = [tuple(m) for m in demo.mode]
    firsts = [modes.index(m) for m in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 0))]
    assert firsts == sorted(firsts)
    assert np.all(np.isfinite(demo.q)) and np.all(np.isfinite(demo.u))


def test_lifting_normal_force_stays_above_the_bound_after_the_ramp(demo):
    p = Params()
    lift = demo.mode_mask((1, 0)) & (demo.t > demo.events["grasp_complete"] + p.controller.delta_st)
    assert demo.lambda_N[lift][:, :2].min() > 0.8 * p.controller.lambda_N_min


def test_same_seed_gives_the_same_log_bit_for_bit(demo):
    again = run_demo(Params(), demo_rngs(0, 1)[0], "mujoco")
    for k in ("t", "q", "qd", "u", "lambda_N", "delta", "mode"):
        assert np.array_equal(getattr(demo, k), getattr(again, k)), k


def test_demos_command_writes_npz_and_json(tmp_path, capsys):
    out = tmp_path / "d.npz"
    rc = main(["demos", "--n", "1", "--seed", "3", "--out", str(out)])
    assert rc == 0
    logs, header = load_rollouts(out)
    assert header["seed"] == 3 and "params" in header and header["schema_version"] == 1
    js = json.loads(out.with_suffix(".json").read_text())
    assert set(js["demos"][0]) >= {"success", "failure", "events", "first_ee", "first_corner"}
    assert js["demos"][0]["success"] is True
    assert "demo 0: ok" in capsys.readouterr().out


@pytest.mark.parametrize("argv, what", [
    (["demos", "--seed", "-1"], "seed"),
    (["demos", "--seed", "abc"], "seed"),
    (["demos", "--n", "0"], "positive"),
    (["demos", "--plant", "bullet"], "plant"),
    (["demos", "--out", "/dev/null/x.npz"], "cannot create output directory"),
    (["demos", "--set", "controller.kpp=1"], "did you mean 'kp'"),
    (["demos", "--set", "controler.kp=1"], "did you mean 'controller'"),
    (["demos", "--set", "controller.kp=abc"], "takes a number"),
    (["demos", "--set", "controller.kp=-1"], "must be > 0"),
    (["demos", "--set", "departures.loop_point=initial"], "use one of grasp, current"),
    (["demos", "--set", "kp=1"], "section.key=value"),
    (["demos", "--params", "/no/such.toml"], "no such file"),
])
def test_demos_bad_input_is_one_line_exit_2(argv, what, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and what in err[0] and err[0].startswith("impact-lfd: error:")


def test_validate_refuses_existing_file_and_unwritable_path(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["validate", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    import os

    if os.geteuid() != 0:  # root can write anywhere
        assert main(["validate", "--out", str(ro / "sub")]) == 2
    assert main(["validate", "--out", "/proc/impact_lfd_cannot_write_here"]) == 2
    assert "cannot create" in capsys.readouterr().err
    assert main(["validate", "--out", str(tmp_path / "v"), "--cases", "nope"]) == 2
    assert "unknown case" in capsys.readouterr().err


class _PushAway:
    """A controller that pushes end effector 1 away from the box with a constant force."""

    name = "push_away"

    def __init__(self, params):
        self.last_u = np.zeros(4)

    def reset(self):
        self.last_u = np.zeros(4)

    def __call__(self, ctx, detector, mode):
        self.last_u = np.array([-2000.0, 0.0, 0.0, 0.0])
        return self.last_u


def test_a_runaway_closed_loop_stops_with_a_typed_failure_and_keeps_its_log():
    """An end effector leaving the workspace ends the rollout as SimulationDiverged, not a silent run."""
    from impact_lfd.demos import make_plant
    from impact_lfd.params import Params
    from impact_lfd.rollout import rollout

    p = Params()
    q0 = np.array([0.4, 0.05, 0.0, 0.2, 0.05, 0.6, 0.05])
    log = rollout(make_plant("mujoco", p), _PushAway(p), p, q0, t_end=2.0)
    assert not log.success and log.failure.startswith("SimulationDiverged") and "x_1" in log.failure
    # the joint damping caps the speed at 2000 N / b (20 m/s): 5.2 m takes ~0.3 s, not the 2 s asked for
    assert log.t[-1] < 0.5 and len(log) == round(log.t[-1] / p.sim.dt) + 1
    assert abs(log.q[-1, 3]) > p.sim.workspace_limit and np.all(np.isfinite(log.q))


def test_task_contact_times_ignore_an_end_effector_past_the_side_line(demo):
    """delta_1 > 0 above the box is no contact (rollout.ee_touching): the contact time stays put."""
    import dataclasses

    from impact_lfd.demos import ee_contact_times, task_statistics
    from impact_lfd.state import BOX_POS, EE1

    p = Params()
    t_true = ee_contact_times(demo, p)
    assert t_true[0] == pytest.approx(task_statistics([demo])["ee_contact_time_mean"][0])
    fake = dataclasses.replace(demo, q=demo.q.copy(), delta=demo.delta.copy())
    fake.q[:10, EE1.start + 1] = fake.q[:10, BOX_POS.start + 1] + 10 * p.model.h_b  # far above the box ...
    fake.delta[:10, 0] = 1e-3                                         # ... beyond the side's line
    assert ee_contact_times(fake, p) == t_true
    assert task_statistics([fake], p)["ee_contact_time_mean"] == task_statistics([demo], p)["ee_contact_time_mean"]


def test_existing_output_needs_force_and_parent_folders_are_created(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "x.npz"
    assert main(["demos", "--n", "1", "--out", str(out)]) == 0
    assert out.exists() and (out.parent / "x.config.toml").exists()
    capsys.readouterr()
    assert main(["demos", "--n", "1", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["demos", "--n", "1", "--out", str(out), "--force"]) == 0
