"""Perturbation spaces of ``impact-lfd sweep``: knobs, spaces, sampling and the timing calibration.

A *knob* is one perturbation of an execution (:data:`KNOBS`), in readable
units (mm, ms, %). A *space* (:class:`Space`) samples some knobs uniformly on
their ranges and may fix others; the registered spaces
(:data:`impact_lfd.registry.SPACES`) are

* ``default`` -- initial end-effector offsets (x, y of both, +-15 mm), initial
  box offset (x, +-10 mm), a start delay (0-50 ms), box mass (+-20 %),
  friction (+-20 %) and shelf height (+-20 mm), all at once;
* ``timing`` -- the impact-timing mismatch alone, -60..+60 ms;
* ``disturbance`` -- a push on the box (-40..+40 N along x, 40 ms) starting
  -150..+50 ms from the demonstrated mean first contact;
* ``generalization`` -- new task instances (:mod:`impact_lfd.generalization`):
  the box x offset and the shelf height offset, +-100 mm each; each
  perturbation runs with the references conditioned on the instance
  (label ``rs:conditioned``) and with the unconditioned mean
  (``CONTROLLER:unconditioned``, every controller);
* ``dual_panda`` -- the ``dual_panda`` task's knobs (:mod:`impact_lfd.dual_panda.perturbations`; a space's
  ``family`` names its task, :data:`KNOB_SETS`).

A TOML file is a space too (:func:`load_space`)::

    name = "wide_timing"                 # optional (default: the file's stem)
    doc = "what it is"                   # optional
    task = "planar"                      # optional: the task whose knobs it samples (planar, dual_panda)
    edges = [-80, -60, -40, -20, 0, 20, 40, 60, 80]   # optional: the bins over mismatch_ms
    [variables]                          # knob = [low, high], sampled uniformly
    mismatch_ms = [-80, 80]
    box_mass_pct = [-10, 10]
    [fixed]                              # knob = value
    push_duration_ms = 40

How each knob acts (:func:`build_run`):

* initial offsets are added to the mean demonstrated initial state;
* box mass, friction (every pair's mu_w, MuJoCo) and shelf height change the
  *plant* only; the controllers and the impact detector keep the model's
  parameters (they do not know), and the success check uses the true shelf;
* the start delay holds both end effectors where they start while the
  reference clock runs (:class:`DelayedStart`): they start that far behind;
* ``mismatch_ms`` < 0 moves the box towards the end effector that touches
  first (:func:`early_box_shift`, continuous through 0), > 0 holds both end effectors behind their
  references with the outward lag load of ``impact_timing_late``. The
  scenario parameter that gives a requested mismatch comes from a calibration
  table measured on the model (:func:`calibration_grid`,
  :func:`shift_for_mismatch`): the *measured* mismatch, the first
  end-effector contact of RS minus the demonstrated mean first contact,
  then matches the requested one;
* the push is ``disturbed``'s push on the box, at the given magnitude, start
  and duration.

Every perturbation is a frozen :class:`Perturbed` scenario built from the
registered scenarios, so a sweep runs the same physics as ``execute``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.params import Params
from impact_lfd.scenarios import Scenario, ScenarioSetup
from impact_lfd.state import EE, NQ

# --------------------------------------------------------------------------
# knobs


@dataclass(frozen=True)
class Knob:
    """One perturbation: its unit and what it does."""

    name: str
    unit: str
    doc: str


KNOBS: dict[str, Knob] = {k.name: k for k in (
    Knob("ee_dx1_mm", "mm", "initial x offset of end effector 1"),
    Knob("ee_dy1_mm", "mm", "initial y offset of end effector 1"),
    Knob("ee_dx2_mm", "mm", "initial x offset of end effector 2"),
    Knob("ee_dy2_mm", "mm", "initial y offset of end effector 2"),
    Knob("box_dx_mm", "mm", "initial x offset of the box (+: towards end effector 2)"),
    Knob("start_delay_ms", "ms", "the end effectors are held where they start for this long while the reference "
                                 "clock runs"),
    Knob("box_mass_pct", "%", "box mass change (plant only)"),
    Knob("friction_pct", "%", "friction coefficient change, every contact pair (plant only)"),
    Knob("shelf_height_mm", "mm", "shelf height change (plant only; the success check uses the true shelf)"),
    Knob("mismatch_ms", "ms", "impact-timing mismatch, calibrated: < 0 the box is moved towards the first end "
                              "effector, > 0 a lag load holds both end effectors behind their references"),
    Knob("push_N", "N", "push on the box along x (+: towards end effector 2)"),
    Knob("push_timing_ms", "ms", "start of the push relative to the demonstrated mean first contact"),
    Knob("push_duration_ms", "ms", "duration of the push (default 40 ms)"),
    Knob("task_box_dx_mm", "mm", "new task instance: the box starts this far along x; run with the references "
                                 "conditioned on it and with the unconditioned mean (generalization)"),
    Knob("task_shelf_dh_mm", "mm", "new task instance: the shelf top moves this far up (the plant changes); "
                                   "conditioned and unconditioned, as task_box_dx_mm"),
)}

#: the knobs of a new task instance (:mod:`impact_lfd.generalization`): a space with them has no other knob,
#: and each of its perturbations runs with the conditioned references and with the unconditioned mean
TASK_KNOBS = ("task_box_dx_mm", "task_shelf_dh_mm")
#: the references a task-instance perturbation runs with (a run's label is CONTROLLER:REFERENCE)
REFERENCES = ("conditioned", "unconditioned")
#: the controllers whose references are conditioned (the classical baselines' time-indexed fit is not a ProMP:
#: they run the unconditioned mean only)
CONDITIONABLE = ("rs",)

#: what the main process adds to a perturbation before it is run: the calibrated scenario parameter
SHIFT_KEY = "timing_shift_s"


#: the tasks a space may perturb -> the module that holds its knobs (as ``KNOBS``; planar: this one)
KNOB_SETS = {"planar": __name__, "dual_panda": "impact_lfd.dual_panda.perturbations"}


def knobs_of(family: str = "planar") -> dict[str, Knob]:
    """The knobs of the task ``family`` (:data:`KNOB_SETS`); InputError for an unknown task."""
    from impact_lfd.registry import task_part

    return task_part(KNOB_SETS, family, "KNOBS", "a perturbation space perturbs one of the tasks")


def check_knobs(names, where: str, family: str = "planar") -> None:
    knobs = knobs_of(family)
    bad = [n for n in names if n not in knobs]
    if bad:
        task = "" if family == "planar" else f" of the {family} task"
        raise InputError(f"{where}: unknown knob(s) {', '.join(map(repr, bad))}; valid knobs{task}: "
                         f"{', '.join(knobs)}")


# --------------------------------------------------------------------------
# spaces

#: default bins over the mismatch [ms]
DEFAULT_EDGES = tuple(float(x) for x in range(-60, 61, 10))


@dataclass(frozen=True)
class Space:
    """A perturbation space: knobs sampled uniformly on [low, high], others fixed.

    Attributes:
        name, doc: its name and a one-line description.
        variables: ((knob, low, high), ...), sampled in this order.
        fixed: ((knob, value), ...).
        edges: the bins of ``sweep.json`` over mismatch_ms [ms].
        family: the task it perturbs (:data:`KNOB_SETS`: ``planar``, ``dual_panda``); its knobs are that
            task's.
    """

    name: str
    doc: str
    variables: tuple[tuple[str, float, float], ...]
    fixed: tuple[tuple[str, float], ...] = ()
    edges: tuple[float, ...] = DEFAULT_EDGES
    family: str = "planar"

    def __post_init__(self):
        where = f"space {self.name!r}"
        check_knobs([v[0] for v in self.variables] + [f[0] for f in self.fixed], where, self.family)
        names = [v[0] for v in self.variables] + [f[0] for f in self.fixed]
        if len(set(names)) != len(names):
            raise InputError(f"{where}: a knob is given twice ({', '.join(names)})")
        if not names:
            raise InputError(f"{where}: give at least one variable or fixed knob")
        for k, lo, hi in self.variables:
            if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and math.isfinite(lo)
                    and math.isfinite(hi) and lo <= hi):
                raise InputError(f"{where}: variable {k} needs [low, high] with finite low <= high, got [{lo}, {hi}]")
        for k, v in self.fixed:
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InputError(f"{where}: fixed {k} must be a finite number, got {v!r}")
        task = [k for k in names if k in TASK_KNOBS]
        if task and len(task) != len(names):
            raise InputError(f"{where}: the task-instance knobs ({', '.join(TASK_KNOBS)}) cannot be combined with "
                             f"other knobs ({', '.join(k for k in names if k not in TASK_KNOBS)})")
        e = self.edges
        if len(e) < 2 or not all(math.isfinite(x) for x in e) or any(b <= a for a, b in zip(e, e[1:], strict=False)):
            raise InputError(f"{where}: edges must be at least 2 strictly increasing numbers, got {list(e)}")

    @property
    def knobs(self) -> list[str]:
        return [v[0] for v in self.variables] + [f[0] for f in self.fixed]

    @property
    def task(self) -> bool:
        """Does this space move the task instance (runs conditioned and unconditioned)?"""
        return any(k in TASK_KNOBS for k in self.knobs)

    def labels(self, controllers) -> list[str]:
        """The run labels of each perturbation: the controllers, or for a task space CONTROLLER:REFERENCE
        (conditioned for :data:`CONDITIONABLE` controllers, unconditioned for all)."""
        if not self.task:
            return list(controllers)
        return [f"{c}:{r}" for c in controllers for r in REFERENCES if r == "unconditioned" or c in CONDITIONABLE]

    @property
    def calibrated(self) -> bool:
        """Does a run of this space need the timing calibration?"""
        return "mismatch_ms" in self.knobs

    def sample(self, seed: int, index: int) -> dict[str, float]:
        """Perturbation ``index`` of the sweep with ``seed``: a Generator seeded with (seed, index)."""
        rng = np.random.default_rng([int(seed), int(index)])
        out = {k: float(rng.uniform(lo, hi)) for k, lo, hi in self.variables}
        out.update({k: float(v) for k, v in self.fixed})
        return out

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "doc": self.doc, "variables": {k: [lo, hi] for k, lo, hi in self.variables},
             "fixed": dict(self.fixed), "edges": list(self.edges)}
        if self.family != "planar":       # a planar space's dict (sweep_config.json) is as before
            d["task"] = self.family
        return d


def load_space(path) -> Space:
    """A space from a TOML file (see the module docstring); InputError on any problem."""
    from impact_lfd.io import read_toml

    path = Path(path)
    d = read_toml(path, f"--space {str(path)!r}", "no such file (and not a registered space)")
    extra = set(d) - {"name", "doc", "variables", "fixed", "edges", "task"}
    if extra:
        raise InputError(f"--space {str(path)!r}: unknown key(s) {', '.join(sorted(extra))}; "
                         "use name, doc, task, edges, [variables], [fixed]")
    family = d.get("task", "planar")
    if family not in KNOB_SETS:
        raise InputError(f"--space {str(path)!r}: task = {family!r}; use one of {', '.join(KNOB_SETS)}")
    var, fix = d.get("variables", {}), d.get("fixed", {})
    if not isinstance(var, dict) or not isinstance(fix, dict):
        raise InputError(f"--space {str(path)!r}: [variables] and [fixed] must be tables")
    variables = []
    for k, v in var.items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
            raise InputError(f"--space {str(path)!r}: variable {k} must be [low, high], got {v!r}")
        variables.append((k, float(v[0]), float(v[1])))
    edges = d.get("edges", DEFAULT_EDGES)
    if not (isinstance(edges, (list, tuple)) and all(isinstance(x, (int, float)) for x in edges)):
        raise InputError(f"--space {str(path)!r}: edges must be a list of numbers")
    fixed = []
    for k, v in fix.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"--space {str(path)!r}: fixed {k} must be a number, got {v!r}")
        fixed.append((k, float(v)))
    return Space(str(d.get("name", path.stem)), str(d.get("doc", f"from {path.name}")), tuple(variables),
                 tuple(fixed), tuple(float(x) for x in edges), family)


def resolve_space(text, family: str | None = None) -> Space:
    """``--space``: a registered name, or a path to a TOML file (an unknown name's error lists the spaces of
    the task ``family``, default every space)."""
    from impact_lfd.registry import SPACES

    if isinstance(text, Space):
        return text
    text = str(text)
    if text in SPACES:
        return SPACES.get(text)
    if text.endswith(".toml") or Path(text).exists():
        return load_space(text)
    raise InputError(f"unknown perturbation space {text!r}; valid spaces: {', '.join(SPACES.names(family))}, "
                     "or a .toml file")


DEFAULT = Space("default", "initial EE (+-15 mm) and box (+-10 mm) offsets, start delay 0-50 ms, box mass, "
                           "friction +-20 %, shelf height +-20 mm",
                (("ee_dx1_mm", -15.0, 15.0), ("ee_dy1_mm", -15.0, 15.0), ("ee_dx2_mm", -15.0, 15.0),
                 ("ee_dy2_mm", -15.0, 15.0), ("box_dx_mm", -10.0, 10.0), ("start_delay_ms", 0.0, 50.0),
                 ("box_mass_pct", -20.0, 20.0), ("friction_pct", -20.0, 20.0), ("shelf_height_mm", -20.0, 20.0)))
TIMING = Space("timing", "impact-timing mismatch -60..+60 ms (early: box moved towards the first end effector; late: "
                         "lag load), calibrated on the model", (("mismatch_ms", -60.0, 60.0),))
DISTURBANCE = Space("disturbance", "push on the box -40..+40 N for 40 ms, starting -150..+50 ms from the "
                                   "demonstrated mean first contact",
                    (("push_N", -40.0, 40.0), ("push_timing_ms", -150.0, 50.0)), (("push_duration_ms", 40.0),))

GENERALIZATION = Space("generalization", "new task instances: box x offset +-10 cm, shelf height +-10 cm (beyond the "
                                         "demonstrated spread), each run with the conditioned references and with "
                                         "the unconditioned mean",
                       (("task_box_dx_mm", -100.0, 100.0), ("task_shelf_dh_mm", -100.0, 100.0)))


# --------------------------------------------------------------------------
# one perturbed execution


class _Sum:
    """The sum of several disturbances (each may be stateful)."""

    def __init__(self, parts):
        self.parts = list(parts)

    def __call__(self, t, c):
        f = np.zeros(NQ)
        for p in self.parts:
            f = f + np.asarray(p(t, c), float)
        return f


@dataclass(frozen=True)
class Perturbed(Scenario):
    """One perturbation of a sweep, composed from the registered scenarios.

    Attributes:
        ee_offset: added to the mean initial x_1, y_1, x_2, y_2 [m].
        box_dx: added to the mean initial x_b [m] (after the early shift).
        timing_shift: < 0: the box moved towards the first end effector by :func:`early_box_shift`
            of -timing_shift; > 0: ``impact_timing_late`` with shift = timing_shift [s]; 0: neither.
        push, push_start, push_duration: ``disturbed``'s push [N] along x, starting
            push_start after the demonstrated mean first contact [s], for push_duration [s].
    """

    name: ClassVar[str] = "perturbed"
    needs_reference: ClassVar[bool] = True
    ee_offset: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    box_dx: float = 0.0
    timing_shift: float = 0.0
    push: float = 0.0
    push_start: float = 0.0
    push_duration: float = 0.04

    def setup(self, task, model_ref=None, params=None):
        from impact_lfd.registry import SCENARIOS

        params = params or Params()
        if self.timing_shift > 0:
            base = replace(SCENARIOS.get("impact_timing_late"), shift=self.timing_shift)
        else:
            base = SCENARIOS.get("nominal")
        s = base.setup(task, model_ref, params)
        q0 = np.array(s.q0, float)
        if self.timing_shift < 0:
            q0[0] += early_box_shift(model_ref, q0, params, -self.timing_shift)
        q0[0] += self.box_dx
        q0[EE] += np.asarray(self.ee_offset, float)
        parts, desc = ([s.disturbance] if s.disturbance is not None else []), [s.description]
        if self.push:
            p = replace(SCENARIOS.get("disturbed"), push=self.push, lead=-self.push_start,
                        duration=self.push_duration).setup(task, model_ref, params)
            parts.append(p.disturbance)
            desc.append(f"{self.push:+.1f} N push on the box for {self.push_duration * 1e3:.0f} ms from "
                        f"{self.push_start * 1e3:+.0f} ms after the mean first contact")
        if any(self.ee_offset) or self.box_dx:
            desc.append(f"initial offsets EE {tuple(round(x * 1e3, 1) for x in self.ee_offset)} mm, "
                        f"box {self.box_dx * 1e3:+.1f} mm")
        dist = None if not parts else parts[0] if len(parts) == 1 else _Sum(parts)
        return ScenarioSetup(q0, dist, "; ".join(desc))


def early_box_shift(model_ref, q0: np.ndarray, params: Params, shift: float) -> float:
    """The box x offset [m] that makes the first contact come ``shift`` [s] early.

    The end effector whose learned (extended, impact-free) mode-0 reference
    reaches its side of the box at ``q0`` first, at t_j, would touch ``shift``
    earlier if the box were moved towards it by the distance its reference
    covers over [t_j - shift, t_j]. Unlike ``impact_timing_early`` (which puts
    the box where end effector 1's reference is ``shift`` before the mean first
    contact) the offset is zero at zero shift, so the mismatch is continuous
    through 0.
    """
    if shift <= 0:
        return 0.0
    w = params.model.w_b
    lo, hi = model_ref.domain(0)
    ts = np.arange(max(lo, 0.0), hi, 1e-3)
    x = np.array([model_ref.q_ref(float(t), 0) for t in ts])
    left, right = q0[0] - w / 2, q0[0] + w / 2
    hit = [np.flatnonzero(x[:, 0] >= left), np.flatnonzero(x[:, 2] <= right)]
    if not hit[0].size and not hit[1].size:
        raise InputError("neither end effector's learned reference reaches the box; no early shift")
    t_hit = [ts[h[0]] if h.size else math.inf for h in hit]
    j = int(np.argmin(t_hit))
    xj = 2 * j
    t_j = float(t_hit[j])
    before = float(model_ref.q_ref(max(t_j - shift, float(ts[0])), 0)[xj])
    return before - float(model_ref.q_ref(t_j, 0)[xj])


class DelayedStart:
    """A controller whose end effectors are held where they start for ``delay`` while the clock runs.

    Before ``delay`` the input supports the end effectors' weight and holds
    them with the task gains (kp, kd of ``ControllerParams``) at their initial
    position; from ``delay`` on the wrapped controller acts, its references
    ``delay`` ahead of where the end effectors are. Everything else is the
    wrapped controller's.
    """

    def __init__(self, inner, delay: float):
        object.__setattr__(self, "inner", inner)
        object.__setattr__(self, "delay", float(delay))
        object.__setattr__(self, "_hold", None)
        object.__setattr__(self, "_u", np.zeros(4))
        object.__setattr__(self, "_started", False)

    def reset(self) -> None:
        self.inner.reset()
        object.__setattr__(self, "_hold", None)
        object.__setattr__(self, "_u", np.zeros(4))
        object.__setattr__(self, "_started", False)

    def __call__(self, ctx, detector, mode=None):
        if not self._started and ctx.t < self.delay - 1e-9:
            if self._hold is None:
                object.__setattr__(self, "_hold", ctx.q[EE].copy())
            cp = self.inner.params.controller
            m = np.diag(ctx.M)[EE]
            u = ctx.bias[EE] + m * (cp.kp * (self._hold - ctx.q[EE]) - cp.kd * ctx.qd[EE])
            object.__setattr__(self, "_u", u)
            return u
        object.__setattr__(self, "_started", True)
        return self.inner(ctx, detector, mode)

    @property
    def last_u(self):
        return self.inner.last_u if self._started else self._u

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def __setattr__(self, name, value):
        setattr(self.inner, name, value)   # e.g. the rollout's ``timer``


@dataclass(frozen=True)
class RunSetup:
    """What one perturbation changes: the scenario, the plant's parameters and the start delay."""

    scenario: Perturbed
    plant_params: Params
    start_delay: float = 0.0
    changed: dict[str, Any] = field(default_factory=dict)


def build_run(values: dict[str, float], params: Params) -> RunSetup:
    """The scenario, plant parameters and start delay of the perturbation ``values`` (knob -> value).

    ``mismatch_ms`` must come with its calibrated ``timing_shift_s`` (added by
    the sweep from the calibration table).
    """
    check_knobs([k for k in values if k != SHIFT_KEY], "perturbation")
    g = values.get
    if "mismatch_ms" in values and SHIFT_KEY not in values:
        raise InputError("a perturbation with mismatch_ms needs its calibrated timing_shift_s")
    sc = Perturbed(ee_offset=tuple(1e-3 * g(k, 0.0) for k in ("ee_dx1_mm", "ee_dy1_mm", "ee_dx2_mm", "ee_dy2_mm")),
                   box_dx=1e-3 * g("box_dx_mm", 0.0), timing_shift=float(g(SHIFT_KEY, 0.0)),
                   push=float(g("push_N", 0.0)), push_start=1e-3 * g("push_timing_ms", 0.0),
                   push_duration=1e-3 * g("push_duration_ms", 40.0))
    mp = params.model
    changes = {}
    if g("box_mass_pct"):
        changes["m_b"] = mp.m_b * (1.0 + 1e-2 * g("box_mass_pct"))
    if g("friction_pct"):
        changes["mu_w"] = mp.mu_w * (1.0 + 1e-2 * g("friction_pct"))
    if g("shelf_height_mm"):
        changes["y_shelf"] = mp.y_shelf + 1e-3 * g("shelf_height_mm")
    plant = params.replace(model=mp.replace(**changes)) if changes else params
    return RunSetup(sc, plant, 1e-3 * g("start_delay_ms", 0.0), changes)


def run_perturbed(model, values: dict[str, float], controller: str = "rs", params: Params | None = None, *,
                  t_end: float | None = None, detector: str = "contact"):
    """One execution of ``model`` under the perturbation ``values``; returns (log, metrics).

    As :func:`impact_lfd.execution.run_execution` on MuJoCo, except that the
    plant (and the success check) get the perturbed parameters while the
    controller and the impact detector (the registered ``detector``, with the
    sensor noise of ``params.detector``) keep ``params`` (the model's), the
    controller may start late (:class:`DelayedStart`), and the rollout may end
    at ``t_end``.
    """
    from impact_lfd.execution import make_controller, metrics
    from impact_lfd.registry import DETECTORS, PLANTS
    from impact_lfd.rollout import rollout
    from impact_lfd.scenarios import scenario_setup

    controller, _, reference = controller.partition(":")
    if reference or any(k in TASK_KNOBS for k in values):
        return _run_task_instance(model, values, controller, reference, params, detector)
    params = params or (Params.from_dict(model.params) if model.params else Params())
    task = model.provenance.get("task")
    if task is None:
        raise InputError("this model file holds no task statistics; re-run 'impact-lfd learn'")
    run = build_run(values, params)
    ctrl = make_controller(controller, model, params)
    if run.start_delay > 0:
        ctrl = DelayedStart(ctrl, run.start_delay)
    setup = scenario_setup(run.scenario, task, model.reference(), params)
    log = rollout(PLANTS.get("mujoco")(run.plant_params), ctrl, run.plant_params, setup.q0,
                  disturbance=setup.disturbance, t_end=t_end,
                  meta={"scenario": "perturbed", "description": setup.description},
                  detector=DETECTORS.get(detector)(params))
    m = metrics(log, ctrl, task, run.plant_params)
    m["scenario"], m["controller"], m["plant"] = "perturbed", controller, "mujoco"
    m["description"] = setup.description
    log.meta["metrics"] = m
    return log, m


def _run_task_instance(model, values, controller: str, reference: str, params, detector: str):
    """A task-instance perturbation (:data:`TASK_KNOBS`) with ``reference`` conditioned or unconditioned
    (:func:`impact_lfd.generalization.run_conditioned`; ConditioningError before any rollout out of range)."""
    from impact_lfd.generalization import run_conditioned

    check_knobs(list(values), "perturbation")
    other = [k for k in values if k not in TASK_KNOBS]
    if other:
        raise InputError(f"a task-instance perturbation takes {', '.join(TASK_KNOBS)} only, got {', '.join(other)}")
    if reference not in REFERENCES:
        raise InputError(f"a task-instance run needs CONTROLLER:REFERENCE with REFERENCE one of "
                         f"{', '.join(REFERENCES)}, got {controller}:{reference}")
    if reference == "conditioned" and controller not in CONDITIONABLE:
        raise InputError(f"controller {controller!r} has no conditioned reference (only {', '.join(CONDITIONABLE)})")
    dx, dh = 1e-3 * values.get("task_box_dx_mm", 0.0), 1e-3 * values.get("task_shelf_dh_mm", 0.0)
    log, m = run_conditioned(model, dx, dh, condition=reference == "conditioned", controller=controller,
                             params=params, detector=detector)
    m["reference"] = reference
    return log, m


def measured_mismatch_ms(m: dict[str, Any], task: dict[str, Any]) -> float | None:
    """First end-effector contact of a run minus the demonstrated mean first contact [ms] (None: no contact)."""
    t = (m.get("events") or {}).get("first_ee_contact")
    t0 = task["events_mean"]["first_ee_contact"]
    return None if t is None else 1e3 * (float(t) - float(t0))


# --------------------------------------------------------------------------
# timing calibration

#: the scenario parameter grid of the calibration [s]: < 0 early shift, > 0 late shift
CALIBRATION_GRID = tuple(round(x, 4) for x in np.arange(-0.100, 0.1001, 0.005))
#: the controller whose first contact defines the measured mismatch
CALIBRATION_CONTROLLER = "rs"
#: the calibration rollouts end this long after the demonstrated mean first contact [s]
CALIBRATION_TAIL = 0.2


def calibration_point(model, shift: float) -> float | None:
    """The measured mismatch [ms] of RS with the calibrated timing shift ``shift`` [s] (None: no contact)."""
    task = model.provenance["task"]
    t_end = float(task["events_mean"]["first_ee_contact"]) + abs(shift) + CALIBRATION_TAIL
    _, m = run_perturbed(model, {SHIFT_KEY: shift}, CALIBRATION_CONTROLLER, t_end=t_end)
    return measured_mismatch_ms(m, task)


def calibration_table(grid, measured) -> dict[str, Any]:
    """The table (shift [s], measured mismatch [ms]) and its monotone part used to invert it."""
    pts = [(float(s), float(m)) for s, m in zip(grid, measured, strict=True) if m is not None]
    pts.sort()
    shifts = np.array([p[0] for p in pts])
    mis = np.array([p[1] for p in pts])
    # keep the increasing part (a contact time is quantised to the 1 ms control period)
    keep = np.concatenate([[True], np.diff(mis) > 0]) if mis.size else np.zeros(0, bool)
    return {"shift_s": shifts.tolist(), "measured_ms": mis.tolist(),
            "monotone": bool(np.all(np.diff(mis) > 0)), "inverse_shift_s": shifts[keep].tolist(),
            "inverse_measured_ms": mis[keep].tolist(), "controller": CALIBRATION_CONTROLLER}


def shift_for_mismatch(table: dict[str, Any], mismatch_ms: float) -> float:
    """The scenario shift [s] that gives ``mismatch_ms`` by the calibration table (linear interpolation)."""
    m, s = np.array(table["inverse_measured_ms"]), np.array(table["inverse_shift_s"])
    if m.size < 2:
        raise InputError("the timing calibration has fewer than two usable points")
    if not m[0] <= mismatch_ms <= m[-1]:
        raise InputError(f"mismatch {mismatch_ms:.1f} ms is outside the calibrated range "
                         f"[{m[0]:.1f}, {m[-1]:.1f}] ms")
    return float(np.interp(mismatch_ms, m, s))


__all__ = ["KNOBS", "Knob", "Space", "Perturbed", "DelayedStart", "build_run", "run_perturbed", "load_space",
           "resolve_space", "calibration_table", "shift_for_mismatch", "measured_mismatch_ms", "DEFAULT", "TIMING",
           "DISTURBANCE", "GENERALIZATION", "TASK_KNOBS", "REFERENCES", "KNOB_SETS", "knobs_of"]
