"""Golden-log parity: the control-core refactor moved no trajectory (tests/golden/, recorded before it).

The record is the seed-0 pipeline before the refactor: 5 demonstrations, the
three controllers in the 6 scenarios on MuJoCo and 2 runs on the ODE plant
(controllers then named ``classical`` -> today's ``classical_interim``,
``classical_no_interim`` -> today's ``classical``). Every event, success and
sample count is identical, and so is every bit of t, q, qd, u, the contact
forces and the modes. Only the logged indentations, now from a scalar readout
without numpy's fused multiply-add, may differ in the last bit (<= 1e-15 m).
That holds on the MuJoCo of the record (``golden.RECORDED_MUJOCO``, which the test
extra installs); on another MuJoCo the events must still be identical and the
trajectories within ``golden.CROSS_VERSION_TOL``.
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

    exact = mujoco.__version__ == golden.RECORDED_MUJOCO
    for name, r in rep.items():
        assert r["same_length"] and r["events_equal"] and r["success_equal"], name
        if exact:                 # the recorded engine: every bit
            for a in golden.BITWISE:
                assert r["bitwise_arrays"][a], (name, a, r["per_array"][a])
            assert r["per_array"]["delta"] <= golden.DELTA_TOL, name
        else:                     # another MuJoCo: the same events, the trajectories within its rounding
            for a, tol in golden.CROSS_VERSION_TOL.items():
                assert r["per_array"][a] <= tol, (name, a, r["per_array"][a], mujoco.__version__)
