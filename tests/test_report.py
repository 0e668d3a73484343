"""The Markdown report (impact_lfd.report): sections, their order, and the pipeline re-export."""

from impact_lfd import pipeline, report

HEADINGS = ["# Impact-aware learning from demonstration: reproduction report", "## Headline",
            "## Departures from the thesis model", "## How to read this", "## The task and the method",
            "## Demonstrations", "## Learning", "## Executions", "### Nominal executions on the ODE plant",
            "## Cross-validation: MuJoCo vs the ODE model", "## Wall times", "## Figures", "## Videos"]


def _summary(tmp_path):
    m = {"success": True, "events": {"first_ee_contact": 0.3, "grasp_complete": 0.35, "first_shelf_contact": 1.0,
                                     "placed": 1.1},
         "peak_error_near_impacts": {"position": 0.01, "velocity": 0.2}}
    (tmp_path / "validation").mkdir(exist_ok=True)
    (tmp_path / "validation" / "validate_drop.png").write_bytes(b"")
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
    assert any(ln.startswith("*Figure `peaking_nominal`.* Peaking") for ln in lines)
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


# --------------------------------------------------------------------------
# report.md and report.html of a real-shaped summary: headline, captions, narrow tables, files, HTML parses

import html.parser  # noqa: E402
import re  # noqa: E402

PNG = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                    "1f15c4890000000d49444154789c6360000002000100e221bc330000000049454e44ae426082")


def _full_summary(tmp_path):
    ok = {"success": True, "events": {"first_ee_contact": 0.35, "grasp_complete": 0.41,
                                      "first_shelf_contact": 1.74, "placed": 1.86},
          "placement_error_m": 0.003, "peak_error_near_impacts": {"position": 0.003, "velocity": 0.06},
          "peak_error_near_demonstrated_impacts": {"velocity": 0.065}, "peak_input_near_impacts_N": 59.0}
    bad = {"success": False, "failure": "missing event(s): first_ee_contact", "events": {
        "first_ee_contact": None, "grasp_complete": None, "first_shelf_contact": None, "placed": None},
        "placement_error_m": 1.1, "peak_error_near_impacts": {"position": None, "velocity": None},
        "peak_error_near_demonstrated_impacts": {"velocity": 0.3}}
    cl = dict(ok, peak_error_near_impacts={"position": 0.004, "velocity": 0.4})
    figs = ["figures/fig4-12_indentation_impact1_disturbed.png", "figures/peaking_rs_vs_classical_disturbed.png"]
    for f in figs + ["validation/validate_drop.png"]:
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_bytes(PNG)
    (tmp_path / "videos").mkdir()
    (tmp_path / "videos" / "side_by_side.mp4").write_bytes(b"\0")
    return {"seed": 0, "complete": True,
            "params": {"departures": {"name": "stabilized", "ee_joint_damping": 123.0, "ground_damping": 4.5,
                                      "loop_baumgarte_kd": 0.0, "loop_point": "grasp"}},
            "executions": {"nominal": {"rs": ok, "classical": cl, "classical_interim": ok},
                           "impact_timing_late": {"rs": ok, "classical": bad, "classical_interim": ok}},
            "cross_validation": {"drop": {"ode": {"peak_force_N": 10.0}, "mujoco": {"peak_force_N": 10.1},
                                          "relative_error": {"peak_force_N": 0.01}},
                                 "figures": [str(tmp_path / "validation" / "validate_drop.png")]},
            "wall_time_s": {"total": 50.0, "demos": 3.0, "executions_since_submit": 11.0},
            "figures_execution": figs, "figures_learning": [],
            "videos": {"files": {"side_by_side": {"path": "videos/side_by_side.mp4", "frames": 10}}}}


class _Parser(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.tags, self.videos, self.imgs = [], [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "video":
            self.videos.append(a["src"])
        if tag == "img":
            self.imgs.append(a["src"])
        if tag not in ("img", "meta", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (tag, self.stack[-3:])
        self.stack.pop()


def test_report_md_and_html_hold_headline_captions_narrow_tables_and_existing_files(tmp_path):
    s = _full_summary(tmp_path)
    md = report.write_report(tmp_path / "report.md", s).read_text()
    page = (tmp_path / "report.html").read_text()
    head = md[:md.index("## The task and the method")]
    # the headline: success counts and ratios per baseline, the seed; the departures with the run's sizes
    assert "## Headline" in head and "seed 0 only" in head and "no multi-seed data" in head
    assert "| `classical` | 2/2 | 1/2 | 0.150 |" in head                       # 0.06 / 0.4
    assert "impact_timing_late (missing event(s): first_ee_contact)" in head
    assert "| `ee_joint_damping` | 123 (departs) | 0 | N s/m |" in head          # read from the params
    assert "| `ground_damping` | 4.5 (departs) |" in head
    assert "## How to read this" in head
    # every figure has its caption, every referenced file exists
    imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(imgs) == 3
    lines = md.splitlines()
    for k, ln in enumerate(lines):
        if ln.startswith("!["):
            assert lines[k + 2].startswith("*Figure `"), ln
    for ref in imgs + re.findall(r"\]\(([^)]+\.mp4)\)", md):
        assert (tmp_path / ref).is_file(), ref
    # tables at most 9 columns, every numeric header with units; a failed run shows "–" and its reason
    for ln in lines:
        if ln.startswith("|"):
            assert ln.count("|") - 1 <= report.MAX_COLUMNS, ln
    assert "**no**: missing event(s): first_ee_contact" in md
    assert "| impact_timing_late | `classical` | – | – | – |" in md
    assert "executions_since_submit" not in md and "executions since submit" not in md
    # the HTML parses, embeds the figures, plays the video, holds the same headline and captions
    p = _Parser()
    p.feed(page)
    p.close()
    assert not p.stack
    assert len(p.imgs) == 3 and all(i.startswith("data:image/png;base64,") for i in p.imgs)
    assert p.videos == ["videos/side_by_side.mp4"]
    assert "<h2>Headline</h2>" in page and "<h2>How to read this</h2>" in page
    assert page.count("<figcaption>") == 3
    assert max(len(re.findall("<th>", t)) for t in page.split("<table>")[1:]) <= report.MAX_COLUMNS
