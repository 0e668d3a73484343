"""Golden-log parity: the control-core refactor moved no trajectory (tests/golden/, recorded before it).

The record is the seed-0 pipeline before the refactor: 5 demonstrations, the
three controllers in the 6 scenarios on MuJoCo and 2 runs on the ODE plant
(controllers then named ``classical`` -> today's ``classical_interim``,
``classical_no_interim`` -> today's ``classical``). Every event, success and
sample count is identical, and so is every bit of t, q, qd, u, the contact
forces and the modes. Only the logged indentations, now from a scalar readout
without numpy's fused multiply-add, may differ in the last bit (<= 1e-15 m).
That holds on the MuJoCo of the records (``golden.RECORDED_MUJOCO``, which the test
extra installs) with a piqp build and OpenBLAS core that have a record (``golden.RECORDS``:
piqp loads its AVX-512 build where the CPU has AVX-512F, else its AVX2 build; OpenBLAS picks
its kernels by the CPU too; the first record's core was not recorded). Otherwise the events,
successes and lengths must still be identical and the trajectories within
``golden.CROSS_VERSION_TOL`` / ``golden.CROSS_BUILD_TOL``.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import golden  # noqa: E402


@pytest.mark.slow
def test_golden_logs_parity():
    import mujoco

    from impact_lfd.control.solvers import piqp_build
    from impact_lfd.execution import SCENARIOS

    path = golden.record_path(piqp_build(), golden.blas_core())
    logs = golden.run_all(list(golden.CONTROLLERS), list(SCENARIOS))
    rep = golden.diff(logs, path, rename=golden.RENAME)
    meta, _ = golden.load(path)
    assert len(rep) == len(meta) == 25
    # with the record's engine, solver build and BLAS core every bit; otherwise the same events and the
    # trajectories within its rounding
    bounds = golden.tolerance(mujoco.__version__, piqp_build(), golden.blas_core())
    failures = golden.parity_failures(rep, bounds)
    assert not failures, (mujoco.__version__, piqp_build(), golden.blas_core(), path.name, failures)


def test_the_records_agree_on_every_event():
    """The records of every piqp build and BLAS core hold the same logs with the same events, successes and
    lengths."""
    a, _ = golden.load(golden.HERE / golden.RECORDS[0][2])
    assert len(golden.RECORDS) >= 3 and len(a) == 25
    for _, _, name in golden.RECORDS[1:]:
        b, _ = golden.load(golden.HERE / name)
        assert set(a) == set(b), name
        for k in a:
            assert (a[k]["events"], a[k]["success"], a[k]["n"], a[k]["first_ee"]) == \
                (b[k]["events"], b[k]["success"], b[k]["n"], b[k]["first_ee"]), (name, k)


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
    """Every bit on the record's MuJoCo with a recorded piqp build (and its OpenBLAS core where the record names
    one); otherwise the larger bound of each difference."""
    from impact_lfd.control.solvers import piqp_build

    mj = golden.RECORDED_MUJOCO
    assert golden.tolerance(mj, "avx512f") is None and golden.tolerance(mj, "avx512f", "SkylakeX") is None
    assert golden.tolerance(mj, "avx2", "Haswell") is None
    assert golden.tolerance(mj, "avx512f", "Haswell") is None                  # its own record
    assert golden.record_path("avx512f", "Haswell").name == "seed0_avx512f_haswell.npz"
    assert golden.record_path("avx512f", "SkylakeX") == golden.record_path("avx512f") == golden.DEFAULT
    assert golden.tolerance(mj, "avx2", "Zen") == golden.CROSS_BUILD_TOL         # another BLAS core
    assert golden.tolerance(mj, "generic") == golden.CROSS_BUILD_TOL             # a build without a record
    assert golden.tolerance("9.9.9", "avx512f") == golden.CROSS_VERSION_TOL
    both = golden.tolerance("9.9.9", "generic")
    assert both["q"] == max(golden.CROSS_VERSION_TOL["q"], golden.CROSS_BUILD_TOL["q"]) and both["t"] == 0.0
    assert golden.record_path("avx2").name == "seed0_avx2.npz"
    assert golden.record_path("generic") == golden.record_path("avx512f") == golden.DEFAULT
    assert piqp_build() in ("avx512f", "avx2", "generic")
