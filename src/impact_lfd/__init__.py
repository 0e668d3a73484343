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

__all__ = ["Params", "__version__"]
