"""``python -m impact_lfd``: the command line (see :mod:`impact_lfd.cli`)."""

from impact_lfd import _blas

_blas.pin_env()  # before anything imports numpy

if __name__ == "__main__":  # not when a spawned worker re-imports the main module
    from impact_lfd.cli import main

    raise SystemExit(main())
