"""Golden-log parity: the control-core refactor moved no trajectory (tests/golden/, recorded before it).

The record is the seed-0 pipeline before the refactor: 5 demonstrations, the
three controllers in the 6 scenarios on MuJoCo and 2 runs on the ODE plant
(controllers then named ``classical`` -> today's ``classical_interim``,
``classical_no_interim`` -> today's ``classical``). Every event, success and
sample count is identical, and so is every bit of t, q, qd, u, the contact
forces and the modes. Only the logged indentations, now from a scalar readout
without numpy's fused multiply-add, may differ in the last bit (<= 1e-15 m).
That holds on the MuJoCo of the record (``golden.RECORDED_MUJOCO``, which the test
extra installs) with the piqp build of the record (``golden.RECORDED_PIQP_BUILD``: piqp
loads its AVX-512 build where the CPU has AVX-512F, else its AVX2 build). On another
MuJoCo or another piqp build the events, successes and lengths must still be identical
and the trajectories within ``golden.CROSS_VERSION_TOL`` / ``golden.CROSS_BUILD_TOL``.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import golden  # noqa: E402

RENAME = {"classical": "classical_interim", "classical_no_interim": "classical"}


@pytest.mark.slow
def test_golden_logs_parity():
    from impact_lfd.execution import SCENARIOS

    logs = golden.run_all(["rs", "classical_interim", "classical"], list(SCENARIOS))
    rep = golden.diff(logs, rename=RENAME)
    meta, _ = golden.load()
    assert len(rep) == len(meta) == 25
    import mujoco

    build = golden.piqp_build()
    bounds = golden.tolerance(mujoco.__version__, build)
    for name, r in rep.items():
        assert r["same_length"] and r["events_equal"] and r["success_equal"], name
        if bounds is None:        # the recorded engine and solver build: every bit
            for a in golden.BITWISE:
                assert r["bitwise_arrays"][a], (name, a, r["per_array"][a])
            assert r["per_array"]["delta"] <= golden.DELTA_TOL, name
        else:                     # another MuJoCo or piqp build: the same events, the trajectories within its rounding
            for a, tol in bounds.items():
                assert r["per_array"][a] <= tol, (name, a, r["per_array"][a], mujoco.__version__, build)


def test_golden_bounds_follow_the_engine_and_the_solver_build():
    """Every bit on the record's MuJoCo and piqp build; otherwise the larger bound of each difference."""
    rec_mj, rec_b = golden.RECORDED_MUJOCO, golden.RECORDED_PIQP_BUILD
    other_b = "avx2" if rec_b != "avx2" else "avx512f"
    assert golden.tolerance(rec_mj, rec_b) is None
    assert golden.tolerance("9.9.9", rec_b) == golden.CROSS_VERSION_TOL
    assert golden.tolerance(rec_mj, other_b) == golden.CROSS_BUILD_TOL
    both = golden.tolerance("9.9.9", other_b)
    assert both["q"] == max(golden.CROSS_VERSION_TOL["q"], golden.CROSS_BUILD_TOL["q"]) and both["t"] == 0.0
    assert golden.piqp_build() in ("avx512f", "avx2", "generic")
