"""The control core: a per-step context, uniform tasks and constraints, mode QPs, solvers, controllers.

* :mod:`~impact_lfd.control.context` -- :class:`ControlContext`, filled once per
  step by a robot model (:class:`PlanarModel` for the planar task).
* :mod:`~impact_lfd.control.terms` -- tasks (``objective(ctx)``, ``set_target``)
  and constraints (``equality(ctx)`` / ``inequality(ctx)``) of section 4-3.
* :mod:`~impact_lfd.control.modeqp` -- ``ModeQP(layout, tasks, constraints)``
  and ``build_qp(mode_qp, ctx, workspace)`` into preallocated buffers.
* :mod:`~impact_lfd.control.solvers` -- piqp (default), daqp, and any
  qpsolvers backend, with checked answers and typed errors.
* :mod:`~impact_lfd.control.controllers` -- a reference provider (the error
  definition) plus a phase map (mode -> QP, feedforward or hold).
"""

from impact_lfd.control.context import ControlContext, PlanarModel, contact_jacobian, smooth_step
from impact_lfd.control.controllers import (
    Controller,
    DemoPhases,
    DemoReferences,
    ImpactAwarePhases,
    NoImpactPhases,
    SpreadReference,
    StepTimer,
    TimeIndexedReference,
)
from impact_lfd.control.modeqp import (
    FREE_LAYOUT,
    LAM_N,
    LAM_T,
    LIFT_LAYOUT,
    ModeQP,
    QPWorkspace,
    build_qp,
    free_motion_qp,
    lifting_qp,
)
from impact_lfd.control.solvers import make_solver, solver_names
from impact_lfd.control.terms import (
    AccelerationTask,
    Equality,
    ForceTask,
    FreeMotionDynamics,
    FrictionCone,
    Inequality,
    KinematicLoops,
    Layout,
    LiftDynamics,
    NormalForceBound,
    Objective,
    VariableBounds,
    desired_acceleration,
)

__all__ = [
    "AccelerationTask", "ControlContext", "Controller", "DemoPhases", "DemoReferences", "Equality", "FREE_LAYOUT",
    "ForceTask", "FreeMotionDynamics", "FrictionCone", "ImpactAwarePhases", "Inequality", "KinematicLoops",
    "LAM_N", "LAM_T", "LIFT_LAYOUT", "Layout", "LiftDynamics", "ModeQP", "NoImpactPhases", "NormalForceBound",
    "Objective", "PlanarModel", "QPWorkspace", "SpreadReference", "StepTimer", "TimeIndexedReference",
    "VariableBounds", "build_qp", "contact_jacobian", "desired_acceleration", "free_motion_qp", "lifting_qp",
    "make_solver", "smooth_step", "solver_names",
]
