"""BLAS / OpenMP threads: one per process.

The pipeline's linear algebra is small (ProMP least squares, 7-dof QPs), and
its parallelism is one process per job. A multi-threaded BLAS on top of that
oversubscribes the cores: on 2 shared cores ``learn`` spends most of its time
in OpenBLAS threads waiting for each other (13 s instead of 1 s).

* :func:`pin_env` sets ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` /
  ``MKL_NUM_THREADS`` to 1 unless already set (a user can override them); it
  acts only if it runs before numpy is first imported, so the command line
  calls it first (``impact_lfd.cli.main``, ``python -m impact_lfd``), and
  subprocesses inherit it.
* :func:`limited` (threadpoolctl) limits the BLAS libraries already loaded,
  for library users who imported numpy before impact_lfd.
* :func:`worker_init` is the initializer of every process pool: both of the
  above, in the worker.

This module imports neither numpy nor anything that does.
"""

from __future__ import annotations

import os

ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pin_env() -> None:
    """Set the BLAS/OpenMP thread variables to 1 where the user has not set them."""
    for v in ENV_VARS:
        os.environ.setdefault(v, "1")


def threads() -> int:
    """The BLAS thread count to use: the first of :data:`ENV_VARS` that is set to a positive
    integer (the user's choice, or 1 from :func:`pin_env`), else 1."""
    for v in ENV_VARS:
        try:
            n = int(os.environ.get(v, ""))
        except ValueError:
            continue
        if n >= 1:
            return n
    return 1


def limited():
    """Context manager: the loaded BLAS and OpenMP libraries limited to :func:`threads` threads
    (restored on exit)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=threads())


_WORKER_LIMITS = None


def worker_init() -> None:
    """Process-pool initializer: pin the threads before the worker imports numpy (spawned
    workers inherit nothing else), then limit whatever BLAS is already loaded."""
    global _WORKER_LIMITS
    pin_env()
    import numpy  # noqa: F401  (load numpy's BLAS now, under the pinned environment)

    _WORKER_LIMITS = limited()  # kept: the limit holds for the worker's life


def blas_threads() -> int:
    """The largest thread count threadpoolctl reports among the loaded BLAS libraries (numpy's
    loaded first)."""
    import numpy  # noqa: F401
    from threadpoolctl import threadpool_info

    return max((i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"), default=0)
