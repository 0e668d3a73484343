"""From demonstrations to mode-dependent extended references (thesis ch. 3, 4-5).

Pipeline (``learn``):

1. **Segmentation** (3-1-1): each demonstration is split by its mode column.
   Mode ``i = 0`` is the samples with mode FREE (end effectors in free motion),
   mode ``i = 1`` the samples with mode LIFT (box lifted). The impact phases
   (IMPACT1, IMPACT2) and DONE are left out. Signals (Appendix C)::

       i = 0:  xi = [x_1, y_1, x_2, y_2, u_1x, u_1y, u_2x, u_2y]                  (C-1)
       i = 1:  xi = [x_b, y_b, theta_b, u_1x, u_1y, u_2x, u_2y, lambda_N1, lambda_N2]  (C-3)

2. **Extension** (3-1 .. 3-6): positions and angles with a first-order hold
   (3-1, 3-2), inputs and forces with a zero-order hold (3-3, 3-4), keeping
   the demonstration's sampling step, backwards to ``t_bw[i]`` and forwards
   to ``t_fw[i]`` with the point counts of (3-5), (3-6).

3. **Mode-dependent ProMPs** (3-2-3): one :class:`~impact_lfd.promp.ProMP` per
   mode, RBF centres spread over ``[t_bw[i], t_fw[i]]`` (3-7 .. 3-10).

:class:`LearnedReference` evaluates ``q_ref``, ``qd_ref``, ``u_ff`` and
``lambda_ref`` of a mode at a time, fast enough for a 1 ms control loop.
:func:`fit_classical` is the classical baseline: one ProMP over whole,
unsegmented, unextended demonstrations.

Modules: :mod:`~impact_lfd.learning.segmentation` (signals, validation,
segmentation, extension), :mod:`~impact_lfd.learning.references` (fast
reference evaluation), :mod:`~impact_lfd.learning.model` (the learned model
and its file), :mod:`~impact_lfd.learning.fit` (``learn``, ``fit_classical``),
:mod:`~impact_lfd.learning.diagnostics` (fit quality, boundary issue) and
:mod:`~impact_lfd.learning.command` (``impact-lfd learn``). Every public name
is re-exported here: ``from impact_lfd.learning import X`` works as before.
"""

from impact_lfd.learning.command import learn_command
from impact_lfd.learning.diagnostics import boundary_fit, boundary_issue, diagnostics
from impact_lfd.learning.fit import fit_classical, learn
from impact_lfd.learning.model import MODEL_KIND, MODEL_SCHEMA, LearnedModel, load_model
from impact_lfd.learning.references import ClassicalReference, LearnedReference
from impact_lfd.learning.segmentation import (
    CLASSICAL_SIGNALS,
    HOLDS,
    LAMBDA_NAMES,
    LAMBDA_SIGNALS,
    MODE_EVENTS,
    MODE_OF,
    MODE_SIGNALS,
    MODES,
    REQUIRED_EVENTS,
    U_SIGNALS,
    Extended,
    Segment,
    Signal,
    extend,
    extend_foh,
    extend_segment,
    extend_zoh,
    extended_data,
    extension_counts,
    segment,
    signal_matrix,
    validate_log,
)

__all__ = [
    "CLASSICAL_SIGNALS", "HOLDS", "LAMBDA_NAMES", "LAMBDA_SIGNALS", "MODEL_KIND", "MODEL_SCHEMA", "MODES",
    "MODE_EVENTS", "MODE_OF", "MODE_SIGNALS", "REQUIRED_EVENTS", "U_SIGNALS",
    "ClassicalReference", "Extended", "LearnedModel", "LearnedReference", "Segment", "Signal",
    "boundary_fit", "boundary_issue", "diagnostics", "extend", "extend_foh", "extend_segment", "extend_zoh",
    "extended_data",
    "extension_counts", "fit_classical", "learn", "learn_command", "load_model", "segment", "signal_matrix",
    "validate_log",
]
