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

    from impact_lfd.control.solvers import piqp_build

    # on the recorded engine and solver build every bit; on another MuJoCo or piqp build the same events,
    # the trajectories within its rounding
    bounds = golden.tolerance(mujoco.__version__, piqp_build())
    failures = golden.parity_failures(rep, bounds)
    assert not failures, (mujoco.__version__, piqp_build(), failures)


def _report(**per_array):
    """One log's entry of ``golden.diff``'s report: equal everything, except the differences given."""
    pa = {a: per_array.get(a, 0.0) for a in golden.ARRAYS}
    return {"same_length": True, "events_equal": True, "success_equal": True, "per_array": pa,
            "bitwise_arrays": {a: pa[a] == 0.0 for a in golden.ARRAYS}}


def test_parity_failures_name_what_breaks_it():
    """Bitwise mode rejects any difference of the bitwise arrays and delta beyond DELTA_TOL; bounded mode
    rejects only a difference beyond its bound; both reject a changed event, success or length."""
    assert golden.parity_failures({"a": _report(delta=1e-16)}, None) == []
    assert golden.parity_failures({"a": _report(q=1e-18)}, None) == ["a: q not bit for bit (max diff 1e-18)"]
    assert golden.parity_failures({"a": _report(delta=1e-12)}, None)[0].startswith("a: delta off by")
    tol = golden.CROSS_BUILD_TOL
    assert golden.parity_failures({"a": _report(q=tol["q"] / 2)}, tol) == []
    assert golden.parity_failures({"a": _report(q=tol["q"] * 2)}, tol)[0].startswith("a: q off by")
    moved = {**_report(), "events_equal": False}
    assert golden.parity_failures({"a": moved}, tol) == ["a: not events_equal"]
    assert golden.parity_failures({"a": moved}, None) == ["a: not events_equal"]


def test_golden_bounds_follow_the_engine_and_the_solver_build():
    """Every bit on the record's MuJoCo and piqp build; otherwise the larger bound of each difference."""
    from impact_lfd.control.solvers import piqp_build

    rec_mj, rec_b = golden.RECORDED_MUJOCO, golden.RECORDED_PIQP_BUILD
    other_b = "avx2" if rec_b != "avx2" else "avx512f"
    assert golden.tolerance(rec_mj, rec_b) is None
    assert golden.tolerance("9.9.9", rec_b) == golden.CROSS_VERSION_TOL
    assert golden.tolerance(rec_mj, other_b) == golden.CROSS_BUILD_TOL
    both = golden.tolerance("9.9.9", other_b)
    assert both["q"] == max(golden.CROSS_VERSION_TOL["q"], golden.CROSS_BUILD_TOL["q"]) and both["t"] == 0.0
    assert piqp_build() in ("avx512f", "avx2", "generic")
