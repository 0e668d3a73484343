"""The ``dual_panda`` task: two torque-controlled Franka Pandas grab a box at speed and place it on a shelf.

The thesis's recommended experiment (section 5-2-3), in simulation, on the
package's control core:

* :mod:`~impact_lfd.dual_panda.params` -- every number (its own ``DualPandaParams``; the planar
  ``Params`` is untouched);
* :mod:`~impact_lfd.dual_panda.model` -- the scene, built with MjSpec from the vendored Panda;
* :mod:`~impact_lfd.dual_panda.plant` -- :class:`DualPandaPlant` (the Plant interface);
* :mod:`~impact_lfd.dual_panda.robot` -- :class:`PandaRobot`, which fills the ControlContext from
  ``mj_fullM``, the bias forces, ``mj_jacSite`` and ``mj_jacDot``;
* :mod:`~impact_lfd.dual_panda.control` -- free-motion and lifting QPs, the impact feedforward,
  the mode tracker, the controller;
* :mod:`~impact_lfd.dual_panda.scripted` -- the scripted task (grasp, lift, place) with quintic references,
  its metrics and its success check;
* :mod:`~impact_lfd.dual_panda.learning` -- demonstrations, segmentation, extension, ProMPs, and the
  executions (``rs``, ``classical_interim``, ``classical``);
* :mod:`~impact_lfd.dual_panda.scenarios` -- the scenarios of this task;
* :mod:`~impact_lfd.dual_panda.commands` -- ``demos`` / ``learn`` / ``execute --task dual_panda``.
* :mod:`~impact_lfd.dual_panda.perturbations` -- the knobs and the space ``dual_panda`` of ``sweep --task
  dual_panda`` (the planar sweep's machinery, :class:`impact_lfd.sweep.SweepTask`);
* :mod:`~impact_lfd.dual_panda.ablation` -- the departures of ``ablate --task dual_panda`` (the planar
  ablation's machinery, :class:`impact_lfd.ablation.AblationTask`).
"""
