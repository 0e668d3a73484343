"""The ``generalization`` sweep space (issue 13 item 4): task instances run conditioned and unconditioned."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import pytest

from impact_lfd.errors import InputError
from impact_lfd.perturbations import GENERALIZATION, TASK_KNOBS, Space, run_perturbed
from impact_lfd.registry import SPACES
from impact_lfd.sweep import Backend, sweep


def _threads() -> Backend:
    ex = ThreadPoolExecutor(max_workers=1)
    return Backend(ex, "threads", 1, close=lambda: ex.shutdown(wait=True))


def test_the_space_is_registered_and_labels_its_runs():
    g = SPACES.get("generalization")
    assert g is GENERALIZATION and g.task and not g.calibrated
    assert dict((k, (lo, hi)) for k, lo, hi in g.variables) == {k: (-100.0, 100.0) for k in TASK_KNOBS}
    assert g.labels(["rs"]) == ["rs:conditioned", "rs:unconditioned"]
    assert g.labels(["rs", "classical"]) == ["rs:conditioned", "rs:unconditioned", "classical:unconditioned"]
    assert SPACES.get("default").labels(["rs", "classical"]) == ["rs", "classical"]
    with pytest.raises(InputError, match="cannot be combined"):
        Space("mixed", "", (("task_box_dx_mm", -1.0, 1.0), ("box_mass_pct", -1.0, 1.0)))


def test_a_task_instance_run_needs_a_reference(seed0_model):
    with pytest.raises(InputError, match="REFERENCE"):
        run_perturbed(seed0_model, {"task_box_dx_mm": 10.0}, "rs:sideways")
    with pytest.raises(InputError, match="no conditioned reference"):
        run_perturbed(seed0_model, {"task_box_dx_mm": 10.0}, "classical:conditioned")


def test_a_tiny_generalization_sweep(model_file, tmp_path, seed0_model):
    """Every perturbation runs conditioned and unconditioned on the same instance; the analysis has the success
    map, and the figure is drawn."""
    from impact_lfd.execution import run_conditioned

    out = tmp_path / "gen"
    s = sweep(model_file, 2, 0, out, space="generalization", backend=_threads(), progress=False)
    assert set(s["controllers"]) == {"rs:conditioned", "rs:unconditioned"}
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted((r["index"], r["controller"]) for r in rows) == [
        (0, "rs:conditioned"), (0, "rs:unconditioned"), (1, "rs:conditioned"), (1, "rs:unconditioned")]
    by = {(r["index"], r["controller"]): r for r in rows}
    for i in (0, 1):
        a, b = by[(i, "rs:conditioned")], by[(i, "rs:unconditioned")]
        assert a["perturbation"] == b["perturbation"] and set(a["perturbation"]) == set(TASK_KNOBS)
        assert a["error"] is None or a["error"].startswith("ConditioningError")
        if a["metrics"] is not None:
            assert a["metrics"]["reference"] == "conditioned" and a["metrics"]["conditioned"] is True
    # a row is what execute --box-x-offset/--shelf-height-offset gives on the same instance
    p = by[(0, "rs:conditioned")]["perturbation"]
    _, m = run_conditioned(seed0_model, 1e-3 * p["task_box_dx_mm"], 1e-3 * p["task_shelf_dh_mm"])
    assert m["success"] == by[(0, "rs:conditioned")]["success"]
    assert m["events"] == by[(0, "rs:conditioned")]["metrics"]["events"]
    tm = json.loads((out / "analysis.json").read_text())["task_map"]
    for c in ("rs:conditioned", "rs:unconditioned"):
        assert sum(map(sum, tm[c]["runs"])) == 2
        assert sum(map(sum, tm[c]["successes"])) == sum(by[(i, c)]["success"] for i in (0, 1))
    assert tm["within_50mm"]["perturbations"] <= 2
    assert (out / "figures" / "success_map.png").stat().st_size > 0


def test_default_sweep_figures(model_file, tmp_path):
    """The sweep figures are drawn (with the shared figure style)."""
    sweep(model_file, 1, 0, tmp_path, controllers="rs", backend=_threads(), progress=False)
    assert {p.name for p in (tmp_path / "figures").glob("*.png")} == {
        "success_vs_mismatch.png", "peak_velocity_error_vs_mismatch.png", "success_vs_knobs.png"}
