"""impact-lfd: Impact-Aware Learning from Demonstration with MuJoCo.

Reproduces S.W. de Zwart, *Impact-Aware Learning from Demonstration*
(MSc thesis, TU Delft): two planar end effectors grab a box at non-zero speed,
lift it and set it on a shelf; demonstrations are segmented by impacts,
extended, fit with one ProMP per mode and tracked with reference spreading.
"""

import os as _os

# headless rendering by default; mujoco reads MUJOCO_GL when it is first imported
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from impact_lfd.params import Params  # noqa: E402


def make_env(*args, **kwargs):
    """A ``dm_env`` environment of the task: :func:`impact_lfd.env.make_env` (dm_control is imported on first use)."""
    from impact_lfd.env import make_env as _make_env

    return _make_env(*args, **kwargs)


#: the public API (:mod:`impact_lfd.api`), imported on first use: the console entry must pin BLAS to one
#: thread before anything imports numpy
_API = ("DemoSet", "generate_demos", "learn", "execute", "save", "load")


def __getattr__(name: str):
    if name in _API:
        from impact_lfd import api

        return getattr(api, name)
    raise AttributeError(f"module 'impact_lfd' has no attribute {name!r}")


__all__ = ["Params", "__version__", "make_env", "DemoSet", "generate_demos", "learn", "execute", "save", "load"]
