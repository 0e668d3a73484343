"""Generalization by conditioning (issue 13 item 4): ProMP.condition, the task-instance conditioning,
its range check, the execute flags and one conditioned execution."""

from __future__ import annotations

import numpy as np
import pytest

from impact_lfd.errors import ConditioningError, ImpactLfdError, InputError, LearningError
from impact_lfd.promp import ProMP


def _synthetic(seed=0, D=8):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 101)
    xis = [np.column_stack([np.sin(2 * np.pi * t) + rng.normal(0, 0.1) + rng.normal(0, 0.05) * t,
                            t + rng.normal(0, 0.02)]) for _ in range(D)]
    return ProMP.fit([t] * D, xis, Z=15, h=0.005, t_bw=0.0, t_fw=1.0, names=("a", "b")), t


def test_via_point_mean_passes_through_and_variance_shrinks():
    p, _ = _synthetic()
    tv, yv, sigma = 0.4, float(p.mean(0.4)[0]) + 1.5 * float(p.std(0.4)[0]), 1e-3
    c = p.condition(tv, [yv], names=["a"], sigma_y=sigma)
    assert abs(float(c.mean(tv)[0]) - yv) < 3 * sigma
    assert float(c.std(tv)[0]) < 0.2 * float(p.std(tv)[0])
    assert float(c.std(tv)[0]) <= 3 * sigma
    # away from the via point the variance shrinks less (or not at all) than at it
    assert c.var(0.95)[0] / p.var(0.95)[0] > c.var(tv)[0] / p.var(tv)[0]
    # the other signal's variance never grows
    assert np.all(c.var(np.linspace(0, 1, 21))[:, 1] <= p.var(np.linspace(0, 1, 21))[:, 1] + 1e-12)


def test_velocity_via_point_and_nan_entries():
    p, _ = _synthetic(1)
    v = float(p.velocity(0.6)[0]) + 0.3
    c = p.condition(0.6, [np.nan, np.nan], yd=[v, np.nan], sigma_y=1e-3, sigma_yd=1e-3)
    assert abs(float(c.velocity(0.6)[0]) - v) < 3e-3


def test_far_via_point_needs_a_prior():
    """Sigma_w (2-11) has rank D - 1: a via point far outside the spread is reached only with a prior."""
    p, _ = _synthetic(2, D=3)
    y = float(p.mean(0.5)[0]) + 1.0
    plain = p.condition(0.5, [y], names=["a"], sigma_y=1e-3)
    prior = p.condition(0.5, [y], names=["a"], sigma_y=1e-3, prior_cov=p.smooth_prior(1.0, 0.1, ["a"]))
    assert abs(float(prior.mean(0.5)[0]) - y) < 3e-3
    assert abs(float(plain.mean(0.5)[0]) - y) > abs(float(prior.mean(0.5)[0]) - y)


def test_condition_bad_input():
    p, _ = _synthetic()
    with pytest.raises(LearningError):
        p.condition(0.5, [np.nan], names=["a"])
    with pytest.raises(LearningError):
        p.condition(0.5, [1.0], names=["a"], sigma_y=0.0)
    with pytest.raises(LearningError):
        p.condition(0.5, [1.0], names=["nope"])
    with pytest.raises(LearningError):
        p.condition(1.5, [1.0], names=["a"])            # outside the domain: DomainError


def test_zero_offset_leaves_the_mean_unchanged(seed0_model):
    from impact_lfd.generalization import condition_model
    from impact_lfd.params import ConditioningParams

    c = condition_model(seed0_model, 0.0, 0.0)
    for i in (0, 1):
        t = np.linspace(*seed0_model.promps[i].domain, 300)
        diff = np.abs(c.promps[i].mean(t) - seed0_model.promps[i].mean(t))
        assert diff.max() < 3 * ConditioningParams().sigma_y


def test_offsets_move_the_via_points(seed0_model):
    from impact_lfd.generalization import condition_model, crossing_time

    dx, dh = 0.04, -0.03
    c = condition_model(seed0_model, dx, dh)
    task = seed0_model.provenance["task"]
    p0, q0 = seed0_model.promps[0], c.promps[0]
    for j, name in enumerate(("x_1", "x_2")):
        tc = task["ee_contact_time_mean"][j]
        k = p0.index(name)
        assert abs(q0.mean(tc)[k] - p0.mean(tc)[k] - dx) < 1e-3
        assert abs(q0.mean(0.0)[k] - p0.mean(0.0)[k]) < 1e-3
    p1, q1 = seed0_model.promps[1], c.promps[1]
    tx, ts = crossing_time(seed0_model), task["events_mean"]["first_shelf_contact"]
    iy, ix = p1.index("y_b"), p1.index("x_b")
    for t in (tx, ts):
        assert abs(q1.mean(t)[iy] - p1.mean(t)[iy] - dh) < 1e-3
        assert abs(q1.mean(t)[ix] - p1.mean(t)[ix]) < 1e-3
    tg = task["events_mean"]["grasp_complete"]
    assert abs(q1.mean(tg)[ix] - p1.mean(tg)[ix] - dx) < 1e-3
    assert c.provenance["task"]["q0_mean"][0] == pytest.approx(task["q0_mean"][0] + dx)
    assert seed0_model.provenance["task"]["q0_mean"][0] == task["q0_mean"][0]      # the original is untouched


@pytest.mark.parametrize("dx, dh", [(-0.5, 0.0), (0.3, 0.0), (0.0, 2.0), (0.0, -0.95)])
def test_out_of_range_raises_before_any_rollout(seed0_model, monkeypatch, dx, dh):
    import impact_lfd.execution as ex
    from impact_lfd.generalization import supported_range

    def no_rollout(*a, **k):
        raise AssertionError("a rollout started")

    monkeypatch.setattr(ex, "rollout", no_rollout)
    for cond in (True, False):
        with pytest.raises(ConditioningError) as e:
            ex.run_conditioned(seed0_model, dx, dh, condition=cond)
        assert isinstance(e.value, InputError) and isinstance(e.value, ImpactLfdError)
        assert "supported range" in str(e.value)
        assert e.value.supported == supported_range(seed0_model)


def test_supported_range_covers_5cm(seed0_model):
    from impact_lfd.generalization import supported_range

    r = supported_range(seed0_model)
    for lo, hi in r.values():
        assert lo < -0.05 and hi > 0.05


def test_cli_flags_parse():
    from impact_lfd.cli import build_parser

    a = build_parser().parse_args(["execute", "m.npz", "--box-x-offset", "0.03", "--shelf-height-offset",
                                   "-0.02", "--no-condition"])
    assert (a.box_x_offset, a.shelf_height_offset, a.no_condition) == (0.03, -0.02, True)
    a = build_parser().parse_args(["execute", "m.npz"])
    assert (a.box_x_offset, a.shelf_height_offset, a.no_condition) == (None, None, False)


@pytest.mark.parametrize("argv", [["--box-x-offset", "abc"], ["--shelf-height-offset", "nan"],
                                  ["--box-x-offset", "inf"], ["--box-x-offset"]])
def test_cli_bad_values_one_line_exit_2(tmp_path, capsys, argv):
    from impact_lfd.cli import main

    rc = main(["execute", str(tmp_path / "m.npz"), "--out", str(tmp_path / "r.npz"), *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("impact-lfd: error:")


@pytest.fixture(scope="module")
def model_file(seed0_model, tmp_path_factory):
    p = tmp_path_factory.mktemp("cond") / "m.npz"
    seed0_model.save(p)
    return p


def test_cli_out_of_range_exit_2_and_no_run_file(model_file, tmp_path, capsys):
    from impact_lfd.cli import main

    out = tmp_path / "r.npz"
    rc = main(["execute", str(model_file), "--out", str(out), "--shelf-height-offset", "3"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "supported range" in err
    assert not out.exists()
    rc = main(["execute", str(model_file), "--out", str(out), "--no-condition"])
    assert rc == 2 and "--no-condition needs" in capsys.readouterr().err


@pytest.mark.slow
def test_conditioned_execution_succeeds(seed0_model, model_file, tmp_path, capsys):
    import json

    from impact_lfd.cli import main

    out = tmp_path / "r.npz"
    rc = main(["execute", str(model_file), "--out", str(out), "--box-x-offset", "0.03",
               "--shelf-height-offset", "0.03"])
    m = json.loads(out.with_suffix(".json").read_text())
    assert rc == 0 and m["success"], m["failure"]
    assert m["conditioned"] and m["box_x_offset"] == 0.03 and m["shelf_height_offset"] == 0.03
    assert m["scenario"] == "task_offset"
    from impact_lfd.log import load_rollouts

    log = load_rollouts(out, kind="execution")[0][0]
    assert log.q[0, 0] == pytest.approx(seed0_model.provenance["task"]["q0_mean"][0] + 0.03)
    # the shelf moved: the box rests 3 cm higher than the nominal target
    assert m["final_box_pose"][1] == pytest.approx(seed0_model.provenance["task"]["final_box_pose_mean"][1] + 0.03,
                                                   abs=5e-3)
