"""Golden-log parity: the control-core refactor moved no trajectory (tests/golden/, recorded before it).

The record is the seed-0 pipeline before the refactor (controllers then named
``classical`` -> today's ``classical_interim``, ``classical_no_interim`` ->
today's ``classical``). The refactor changed the rounding of the contact
readout and the loop-point velocities (scalar instead of 2 x 2 numpy
products, one ulp), so the logs are not bit-identical; every event, success
and sample count must be, and q, qd, u must agree to the tolerances below
(measured: q <= 1.1e-8 m, qd <= 3.1e-6 m/s, u <= 9.1e-5 N, README).
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import golden  # noqa: E402

RENAME = {"classical": "classical_interim", "classical_no_interim": "classical"}
TOL = {"q": 1e-7, "qd": 1e-5, "u": 1e-3}


@pytest.mark.slow
def test_golden_logs_parity():
    from impact_lfd.execution import SCENARIOS

    logs = golden.run_all(["rs", "classical_interim", "classical"], list(SCENARIOS))
    rep = golden.diff(logs, rename=RENAME)
    meta, _ = golden.load()
    assert len(rep) == len(meta) == 25
    for name, r in rep.items():
        assert r["same_length"] and r["events_equal"] and r["success_equal"], name
        for a, tol in TOL.items():
            assert r["per_array"][a] <= tol, (name, a, r["per_array"][a])
