"""``impact-lfd bench --quick``: the record the README's speed table is rendered from has every field of
the issue's schema, each a finite positive number where it is one (timing itself is not tested)."""

from __future__ import annotations

import json
import math

import pytest

from impact_lfd.cli import main
from impact_lfd.results import floor_realtime_factor, speed

PARTS = ("median", "physics", "readout", "reference", "qp_build", "qp_solve", "other")


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.mark.slow
def test_bench_quick_writes_the_schema_and_the_readme_renders_it(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    b = json.loads(out.read_text())
    for mode in ("free_motion", "lifting"):
        assert all(_positive(b["step_us"][mode][k]) for k in PARTS), b["step_us"][mode]
        assert _positive(b["floor_us"][mode]) and _positive(b["step_over_floor"][mode])
        assert b["step_us"][mode]["steps"] >= 1
    assert all(_positive(b["rollout_s"][k]) for k in ("mujoco", "ode", "ode_over_mujoco"))
    assert _positive(b["realtime_factor_mujoco"]) and _positive(b["learn_s"])
    assert b["reproduce_no_video_s"] is None                        # not timed with --quick
    assert b["solver"] == "piqp" and b["machine"]["threads"] == 1 and b["machine"]["cores"] >= 1
    w = b["workers"]
    assert _positive(w["runs_per_s_1"]) and _positive(w["runs_per_s_2"]) and len(w["speedup_repeats"]) == 1
    assert w["speedup_2_over_1"] == w["speedup_repeats"][0]
    # the README's table and the floor-bound real-time factor come out of it
    assert _positive(floor_realtime_factor(b))
    text = speed({"bench": b})
    assert "| lifting |" in text and "× real time" in text and "alternating repeats" in text
    assert "lifting step" in capsys.readouterr().out
