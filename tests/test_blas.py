"""One BLAS thread per process: the command line, library use, the pool workers.

Each check runs in a fresh interpreter with the thread variables removed from its
environment, so that nothing this test process has loaded or set leaks in.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import impact_lfd
from impact_lfd import _blas

SRC = str(Path(impact_lfd.__file__).resolve().parents[1])
THREADS = "from impact_lfd._blas import blas_threads; print(blas_threads())"
multicore = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="OpenBLAS starts one thread on one core")


def _run(code: str, **env_extra: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in _blas.ENV_VARS}
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    env.update(env_extra)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()[-1]


def test_the_cli_entry_imports_no_numpy():
    """The console entry (impact_lfd.cli:main) can pin the threads only if importing it loads no numpy."""
    assert _run("import sys, impact_lfd.cli; print('numpy' in sys.modules)") == "False"


@pytest.mark.parametrize("entry", ["from impact_lfd.cli import main; main(['no-such-command'])",
                                   "import impact_lfd.__main__"])
def test_the_entry_points_pin_blas_to_one_thread(entry):
    assert _run(f"{entry}\nimport numpy\n{THREADS}") == "1"


@multicore
def test_without_the_entry_point_blas_starts_several_threads():
    """What the pinning prevents (and proof that the check above can fail)."""
    assert int(_run(f"import numpy\n{THREADS}")) > 1


@multicore
def test_a_user_setting_wins():
    assert _run(f"import impact_lfd.__main__\nimport numpy\n{THREADS}", OPENBLAS_NUM_THREADS="2") == "2"


@multicore
def test_limited_covers_numpy_imported_before_impact_lfd():
    code = ("import numpy\nfrom impact_lfd import _blas\nwith _blas.limited():\n    a = _blas.blas_threads()\n"
            "print(f'{a},{_blas.blas_threads()}')")
    inside, after = _run(code).split(",")
    assert inside == "1" and int(after) > 1  # limited inside, restored after


@multicore
def test_pool_workers_run_one_blas_thread():
    """Spawned workers of the pipeline's pool, from a parent that imported numpy unpinned."""
    code = ("import numpy\nfrom impact_lfd import _blas\nfrom impact_lfd.pipeline import make_pool\n"
            "with make_pool(2) as pool:\n    r = [pool.submit(_blas.blas_threads).result() for _ in range(2)]\n"
            "print(f'{_blas.blas_threads()},{max(r)}')")
    parent, workers = _run(code).split(",")
    assert int(parent) > 1 and workers == "1"
