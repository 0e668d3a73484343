"""Exception hierarchy of impact-lfd.

One root (:class:`ImpactLfdError`), one subclass per kind of failure. Each
message says what was wrong, the value seen and how to fix it; numerical
failures carry the context needed to reproduce them (problem, state, time).
"""

from __future__ import annotations

from typing import Any


class ImpactLfdError(Exception):
    """Root of every error raised on purpose by impact-lfd."""


class ParameterError(ImpactLfdError, ValueError):
    """A parameter value is out of its valid range (negative mass, NaN, ...)."""


class InputError(ImpactLfdError, ValueError):
    """Bad user input (command-line argument, output path, ...)."""


class ConditioningError(InputError):
    """A new task instance (box offset, shelf offset) is outside what the conditioned references can reach.

    Attributes:
        supported: ``{"box_x_offset": (lo, hi), "shelf_height_offset": (lo, hi)}`` [m].
    """

    def __init__(self, message: str, supported: dict | None = None):
        self.supported = dict(supported or {})
        super().__init__(message)


class DataFileError(ImpactLfdError):
    """A data file (demonstrations, model, run) is unreadable or of another schema.

    Attributes:
        path: the offending file.
    """

    def __init__(self, path: Any, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class SimulationDiverged(ImpactLfdError):
    """The physics produced NaN/Inf, MuJoCo raised a warning, or a body left the workspace.

    Attributes:
        t: simulation time [s]; q, qd: last finite state (may be None).
    """

    def __init__(self, message: str, t: float | None = None, q: Any = None, qd: Any = None):
        self.t, self.q, self.qd = t, q, qd
        super().__init__(message if t is None else f"{message} (t = {t:.4f} s)")


class QPError(ImpactLfdError):
    """A QP was infeasible or the solver failed.

    Attributes:
        problem: the ``qpsolvers.Problem`` that failed; solution: the solver's
        ``qpsolvers.Solution`` (or None); t: time [s]; mode: (i, k); q, qd: state.
    """

    def __init__(self, message: str, problem: Any = None, solution: Any = None,
                 t: float | None = None, mode: Any = None, q: Any = None, qd: Any = None):
        self.problem, self.solution = problem, solution
        self.t, self.mode, self.q, self.qd = t, mode, q, qd
        where = "" if t is None else f" at t = {t:.4f} s in mode {mode}"
        super().__init__(message + where)


class MissingEventError(ImpactLfdError):
    """An event that a later stage needs (e.g. ``grasp_complete``) never happened."""


class LearningError(ImpactLfdError):
    """Bad data or hyper-parameters for segmentation, extension or ProMP fitting."""


class DomainError(LearningError, ValueError):
    """A learned reference was evaluated outside its extended time domain."""


class RenderUnavailable(ImpactLfdError):
    """No OpenGL/EGL context could be created for offscreen rendering."""
