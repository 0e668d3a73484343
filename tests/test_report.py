"""The Markdown report (impact_lfd.report): sections, their order, and the pipeline re-export."""

from impact_lfd import pipeline, report

HEADINGS = ["# Impact-aware learning from demonstration: reproduction report", "## The task and the method",
            "## Demonstrations", "## Learning", "## Executions", "### Nominal executions on the ODE plant",
            "## Cross-validation: MuJoCo vs the ODE model", "## Wall times", "## Figures", "## Videos"]


def _summary(tmp_path):
    m = {"success": True, "events": {"first_ee_contact": 0.3, "grasp_complete": 0.35, "first_shelf_contact": 1.0,
                                     "placed": 1.1},
         "peak_error_near_impacts": {"position": 0.01, "velocity": 0.2}}
    return {"seed": 7, "complete": True,
            "demos": [{"success": True, "events": m["events"], "first_ee": "left", "first_corner": "right"}],
            "learning": {"modes": {"0": {"signals": {"x_1": {"rms_residual": 1e-4, "range": 0.2, "unit": "m"}}}},
                         "boundary_issue_ratio": 3.0},
            "executions": {"nominal": {"rs": m, "classical": m, "classical_no_interim": m}},
            "executions_ode": {"nominal": {"rs": m}},
            "cross_validation": {"tolerances": {"drop": {"peak_force_N": 0.03}},
                                 "drop": {"ode": {"peak_force_N": 10.0}, "mujoco": {"peak_force_N": 11.0},
                                          "relative_error": {"peak_force_N": 0.1}},
                                 "figures": [str(tmp_path / "validation" / "validate_drop.png")]},
            "wall_time_s": {"total": 1.0},
            "figures_execution": ["figures/peaking_nominal.png"], "figures_learning": ["figures/fig4-5.png"],
            "videos": {"skipped": "--no-video"}}


def test_every_section_in_order_and_missing_ones_left_out(tmp_path):
    s = _summary(tmp_path)
    text = report.write_report(tmp_path / "report.md", s).read_text()
    lines = text.splitlines()
    pos = [lines.index(h) for h in HEADINGS]
    assert pos == sorted(pos)
    assert "| drop | `peak_force_N` | 10 | 11 | 1.00e-01 | 0.03 | **out** |" in lines
    assert "![validate_drop](validation/validate_drop.png)" in lines   # relative to the report's directory
    assert any(ln.startswith("**RS vs the classical baselines") for ln in lines)
    for key, heading in (("demos", "## Demonstrations"), ("learning", "## Learning"),
                         ("executions", "## Executions"), ("cross_validation", "## Cross-validation")):
        s2 = dict(s)
        s2.pop(key)
        text2 = report.write_report(tmp_path / "r2.md", s2).read_text()
        assert not any(ln.startswith(heading) for ln in text2.splitlines()), key


def test_pipeline_reexports_the_report():
    assert pipeline.write_report is report.write_report
    assert pipeline.peak_velocity_ratios is report.peak_velocity_ratios
    assert pipeline.baseline_failed is report.baseline_failed
