"""The thesis-set-up figures: references (4-5, C-1 .. C-5), boundary issue (3-6), 4-13, 4-16, and captions."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from impact_lfd import captions, figstyle, plots_exec, plots_learning, plots_refs
from impact_lfd.errors import InputError
from impact_lfd.log import LIFT
from impact_lfd.params import Params

P = Params()
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _low_dpi(monkeypatch):
    monkeypatch.setattr(figstyle, "DPI", 40)     # the content, not the resolution, is under test


def _png(paths, name: str) -> None:
    assert [p.name for p in paths] == [name]
    assert paths[0].stat().st_size > 3_000 and paths[0].read_bytes()[:8] == PNG


@pytest.fixture(scope="module")
def runs(seed0_model):
    from impact_lfd.execution import run_execution

    return {sc: run_execution(seed0_model, sc, "rs", "mujoco", P)[0] for sc in ("lift_offset", "nominal")}


# -------------------------------------------------------------------- references


@pytest.mark.parametrize("fn, name", [
    (plots_refs.fig_4_5, "fig4-5_refs_yb_mode1.png"), (plots_refs.fig_C_1, "figC-1_refs_ee_mode0.png"),
    (plots_refs.fig_C_2, "figC-2_data_ee_mode0.png"), (plots_refs.fig_C_3, "figC-3_refs_box_forces_mode1.png"),
    (plots_refs.fig_C_4, "figC-4_refs_theta_b_mode1.png"),
    (plots_refs.fig_C_5, "figC-5_refs_data_lambda_N1_mode1.png")])
def test_reference_figures_write_a_png(seed0_demos, tmp_path, fn, name):
    _png(fn(seed0_demos, P, tmp_path), name)


def test_the_references_drawn_are_the_ones_tracked(seed0_demos):
    refs = plots_refs.demo_references(seed0_demos)
    for r, lg in zip(refs, seed0_demos, strict=True):
        # the lifting reference starts at the demonstration's grasp, from the box state measured there
        k = int(np.argmax(lg.t >= lg.events["grasp_complete"]))
        assert r.lift.box.t[0] == pytest.approx(lg.t[k])
        np.testing.assert_allclose(r.lift.box.p[0], lg.q[k, 0:3], atol=1e-12)
        assert r.lift.box.t.size == 5 and r.ee.t.size == 2       # four quintics in mode 1, one in mode 0
        np.testing.assert_allclose(r.ee.p[0], lg.q[0, 3:7], atol=1e-12)


def test_reference_figures_refuse_logs_without_references(seed0_demos, tmp_path):
    bare = [copy.copy(lg) for lg in seed0_demos]
    bare[1].meta = {}
    with pytest.raises(InputError, match="demonstration 1 holds no"):
        plots_refs.fig_C_1(bare, P, tmp_path)
    jobs = plots_exec.figure_jobs(None, bare, {}, P, tmp_path)
    assert plots_refs.fig_4_5 not in [f for f, _, _ in jobs]      # skipped, not failed, by the pipeline


# -------------------------------------------------------------------- fig. 3-6


def test_boundary_fit_shows_the_boundary_issue_and_the_extension_removes_it(seed0_model, seed0_demos):
    from impact_lfd.learning import boundary_fit

    b = boundary_fit(seed0_model, seed0_demos, mode=0, demo=0, signal="x_1")
    near = b["t"] >= b["boundary"] - np.sqrt(seed0_model.promps[0].h)
    err = {k: np.abs(np.interp(b["t"][near], b["grid"], b[k][1]) - b["xd"][near]).max() for k in ("without", "with")}
    assert err["without"] > 10 * err["with"]                 # sec. 3-2-1: the velocity is off at the boundary
    assert b["boundary"] == b["t"][-1] < seed0_demos[0].events["first_ee_contact"]
    with pytest.raises(InputError, match="fits a position"):
        boundary_fit(seed0_model, seed0_demos, signal="u_1x")


def test_fig_3_6_writes_a_png_and_is_a_learning_job(seed0_model, seed0_demos, tmp_path):
    _png(plots_learning.fig_3_6(seed0_model, seed0_demos, tmp_path), "fig3-6_boundary_issue.png")
    assert plots_learning.fig_3_6 in [f for f, _, _ in plots_learning.figure_jobs(seed0_model, seed0_demos, tmp_path)]


# -------------------------------------------------------------------- figs. 4-13, 4-16


@pytest.mark.slow
def test_fig_4_13_uses_the_run_started_in_lifting(seed0_model, seed0_demos, runs, tmp_path):
    assert tuple(runs["lift_offset"].mode[0]) == LIFT
    logs = {(sc, "rs", "mujoco"): lg for sc, lg in runs.items()}
    jobs = [(f, a) for f, a, _ in plots_exec.figure_jobs(seed0_model, seed0_demos, logs, P, tmp_path)
            if f is plots_exec.fig_4_13]
    assert len(jobs) == 1 and jobs[0][1][1] is runs["lift_offset"]
    _png(plots_exec.fig_4_13(seed0_model, runs["lift_offset"], P, tmp_path, "lift_offset"),
         "fig4-13_rs_box_force_tracking_mode1_lift_offset.png")


@pytest.mark.slow
def test_fig_4_16_writes_a_png_with_the_distribution_bands(seed0_model, runs, tmp_path, monkeypatch):
    bands = []
    real = plots_exec._tube
    monkeypatch.setattr(plots_exec, "_tube", lambda a, mean, cov, *r: (bands.append(cov), real(a, mean, cov, *r)))
    _png(plots_exec.fig_4_16(seed0_model, runs["nominal"], P, tmp_path, "nominal"),
         "fig4-16_snapshots_distributions_nominal.png")
    assert len(bands) == 3                                  # EE 1, EE 2 (mode 0), box (mode 1)
    assert all(np.all(np.linalg.eigvalsh(c) > -1e-12) and np.any(c > 0) for c in bands)


# -------------------------------------------------------------------- captions


def test_captions_match_stems_exactly_and_read_the_run():
    s = {"executions_figures": {"lift_offset": {"rs": {"min_normal_force_N_mode1_after_ramp": 12.0,
                                                       "success": True, "description": "d"}}},
         "params": {"controller": {"lambda_N_min": 15.0}},
         "demos": [{"theta_sign": -1.0}] * 4 + [{"theta_sign": 1.0}]}
    c = captions.caption("fig4-13_rs_box_force_tracking_mode1_lift_offset", s)
    assert "12.0 N, **below** lambda_N^min = 15 N" in c and "placed" in c
    assert "does not match" in captions.caption("fig4-13_rs_box_force_tracking_mode1_offset", s)
    assert "negative for 4 of 5 (as in the thesis)" in captions.caption("figC-4_refs_theta_b_mode1", s)
    assert captions.caption("fig4-1_other", s) is None and captions.caption("fig4-1", s) is None
    assert captions.caption("fig4-10_theta_b_velocity", s).startswith("Fig. 4-10.")
