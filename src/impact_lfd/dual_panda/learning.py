"""Demonstrations, segmentation, extension, ProMPs per mode and the executions of the ``dual_panda`` task.

As in the planar task:

* demonstrations: the scripted task (:mod:`~impact_lfd.dual_panda.scripted`: grasp, lift, place) with
  noisy approach speed, approach timing, transport timing, lift and place via points and lowering
  speed (``ScriptParams.*_std``); each must succeed (:func:`~impact_lfd.dual_panda.scripted.evaluate_success`);
* segmentation by the recorded mode (the contact events): the free-motion samples before the first
  plate contact and the lifting samples from ``grasp_complete`` to ``first_shelf_contact``; the impact
  phases are feedforward and the placed mode's release is designed
  (:class:`~impact_lfd.dual_panda.control.ReleaseReference`), neither is learned;
* extension (3-19): the free-motion signals forward past the latest plate contact by a first-order
  hold; the lifting signals backward before the earliest plate contact and forward past the latest
  shelf contact, the poses by a first-order hold, the forces and torques by a zero-order hold;
* one :class:`~impact_lfd.promp.ProMP` per mode in task space: the plate poses (orientation as a
  log map about the nominal plate rotation) in free motion; the box pose (log map about the
  identity), the two normal forces and the 14 applied torques in lifting (the torques are learned
  but not used by the lifting QP, which computes its own);
* the time-indexed ProMP of the classical baselines (2-3): the same 34 signals over whole
  demonstrations, unsegmented, on [0, the shortest demonstration's end];
* executions (:func:`run_controller`): ``rs`` -- the mean of the extended ProMP of the current mode
  at the current time (3-19) with zero reference acceleration, the impact-aware phases;
  ``classical_interim`` -- the time-indexed mean, the same phases (it differs from ``rs`` in the
  reference provider only); ``classical`` -- the time-indexed mean and no impact phase (fig. 2-1a).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impact_lfd.dual_panda.control import FREE, LIFT, ImpactAwarePhases, NoImpactPhases
from impact_lfd.dual_panda.model import build_model
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.robot import PandaRobot, rot_exp, rot_log
from impact_lfd.dual_panda.scripted import ScriptedRun, nominal_plate_rotations, run_scripted
from impact_lfd.errors import LearningError
from impact_lfd.promp import ProMP

__all__ = ["noisy_params", "demonstrate", "LearnedPanda", "learn", "LearnedReference", "TimeIndexedReference",
           "run_rs", "run_controller", "run_scenario", "CONTROLLERS", "FREE_NAMES", "LIFT_NAMES"]

FREE_NAMES = tuple(f"{a}_{s}" for a in ("l", "r") for s in ("x", "y", "z", "rx", "ry", "rz"))
LIFT_NAMES = ("box_x", "box_y", "box_z", "box_rx", "box_ry", "box_rz", "fN_l", "fN_r") + tuple(
    f"u{i}" for i in range(14))
_POSE = 6          # pose signals at the start of the lifting ProMP (first-order hold); the rest zero-order


def noisy_params(params: DualPandaParams, rng: np.random.Generator) -> DualPandaParams:
    """One demonstration's parameters: approach speed and timing, lift height, transport timing, place x and
    lowering speed drawn around nominal (the first three only for a lift-only task)."""
    sp = params.script
    n = rng.standard_normal(6)
    script = sp.replace(v_impact=sp.v_impact + sp.v_impact_std * n[0],
                        t_approach=sp.t_approach + sp.t_approach_std * n[1],
                        lift=sp.lift + sp.lift_std * n[2])
    if sp.place:
        script = script.replace(t_transport=sp.t_transport + sp.t_transport_std * n[3],
                                place_x=sp.place_x + sp.place_x_std * n[4],
                                v_place=sp.v_place + sp.v_place_std * n[5])
    return params.replace(script=script)


def demonstrate(params: DualPandaParams, seed: int = 0, n: int | None = None) -> list[ScriptedRun]:
    """``n`` (default ``learn.n_demos``) noisy scripted demonstrations; each must succeed (lift only: grasp).

    Raises:
        LearningError: a demonstration failed (naming it, the seed and the reason).
    """
    rng = np.random.default_rng(seed)
    runs = []
    for k in range(n or params.learn.n_demos):
        r = run_scripted(noisy_params(params, rng))
        if not (r.mode == LIFT).any():
            raise LearningError(f"dual_panda demonstration {k} (seed {seed}) never grasped the box")
        if params.script.place and not r.success:
            raise LearningError(f"dual_panda demonstration {k} (seed {seed}) failed: {r.reason}")
        runs.append(r)
    return runs


def _signals(run: ScriptedRun, robot: PandaRobot):
    """Per sample: the free-motion signals (T, 12) and plate twists (T, 12); the lifting signals (T, 22) and
    box twist (T, 6)."""
    ctx = robot.new_context()
    Rn = nominal_plate_rotations()
    free, free_v, lift, lift_v = [], [], [], []
    for i in range(len(run.t)):
        robot.update(ctx, run.t[i], run.q[i], run.qd[i])
        free.append(np.concatenate([np.concatenate([ctx.pos[k], rot_log(ctx.R[k] @ Rn[k].T)]) for k in range(2)]))
        free_v.append(ctx.vel.reshape(-1).copy())
        lift.append(np.concatenate([ctx.box_pos, rot_log(ctx.box_R), run.wrench[i, :, 2], run.u[i]]))
        lift_v.append(ctx.box_vel.copy())
    return np.array(free), np.array(free_v), np.array(lift), np.array(lift_v)


@dataclass
class LearnedPanda:
    """The learned model: one ProMP per learned mode, the time-indexed ProMP, the demonstrations' events."""

    free: ProMP
    lift: ProMP
    t_impact: np.ndarray
    t_grasp: np.ndarray
    duration: float
    classical: ProMP | None = None
    t_shelf: np.ndarray | None = None
    #: the demonstrations' mean final box position (placement error's target)
    final_box_mean: np.ndarray | None = None
    #: mean event times of the demonstrations (the "near demonstrated impacts" windows)
    events_mean: dict | None = None


def learn(runs: list[ScriptedRun], params: DualPandaParams) -> LearnedPanda:
    """Segment, extend and fit (module docstring)."""
    lp, dt = params.learn, params.sim.dt
    robot = PandaRobot(params, build_model(params))
    t_imp = np.array([r.t_impact for r in runs])
    t_gr = np.array([r.t_grasp for r in runs])
    t_sh = np.array([r.events.get("first_shelf_contact", math.nan) for r in runs])
    placing = bool(np.isfinite(t_sh).all())
    t_end = min(float(r.t[-1]) for r in runs)
    f_end = float(t_imp.max() + lp.margin)
    l_start = float(t_imp.min() - lp.margin)
    l_end = float(t_sh.max() + lp.margin) if placing else t_end
    ts_f, xs_f, ts_l, xs_l, ts_c, xs_c = [], [], [], [], [], []
    for r in runs:
        free, free_v, lift, lift_v = _signals(r, robot)
        m0 = np.flatnonzero(r.mode == FREE)
        m2 = np.flatnonzero((r.mode == LIFT) & (r.t <= t_end + 1e-9))
        # free motion, extended forward with a first-order hold from its last sample
        i = m0[-1]
        te = np.arange(r.t[i] + dt, f_end + 0.5 * dt, dt)
        ext = free[i] + (te - r.t[i])[:, None] * free_v[i]
        ts_f.append(np.concatenate([r.t[m0], te]))
        xs_f.append(np.vstack([free[m0], ext]))
        # lifting, extended backward: poses first-order, forces and torques zero-order
        j = m2[0]
        tb = np.arange(l_start, r.t[j] - 0.5 * dt, dt)
        ext = np.repeat(lift[j][None], len(tb), axis=0)
        ext[:, :_POSE] += (tb - r.t[j])[:, None] * lift_v[j]
        parts_t, parts_x = [tb, r.t[m2]], [ext, lift[m2]]
        if placing:
            # and forward past the shelf contact, the same holds from the last lifting sample
            k = m2[-1]
            tf = np.arange(r.t[k] + dt, l_end + 0.5 * dt, dt)
            ext = np.repeat(lift[k][None], len(tf), axis=0)
            ext[:, :_POSE] += (tf - r.t[k])[:, None] * lift_v[k]
            parts_t.append(tf)
            parts_x.append(ext)
        ts_l.append(np.concatenate(parts_t))
        xs_l.append(np.vstack(parts_x))
        # the time-indexed signals: everything over the whole demonstration (no segmentation)
        whole = r.t <= t_end + 1e-9
        ts_c.append(r.t[whole])
        xs_c.append(np.hstack([free, lift])[whole])
    t0 = float(min(t[0] for t in ts_f))
    free = ProMP.fit(ts_f, xs_f, Z=lp.Z_free, h=((f_end - t0) / lp.Z_free) ** 2, t_bw=t0, t_fw=f_end,
                     names=FREE_NAMES, what="dual_panda free-motion ProMP")
    lift = ProMP.fit(ts_l, xs_l, Z=lp.Z_lift, h=((l_end - l_start) / lp.Z_lift) ** 2, t_bw=l_start, t_fw=l_end,
                     names=LIFT_NAMES, what="dual_panda lifting ProMP")
    c0 = float(min(t[0] for t in ts_c))
    classical = ProMP.fit(ts_c, xs_c, Z=lp.Z_classical, h=((t_end - c0) / lp.Z_classical) ** 2, t_bw=c0,
                          t_fw=t_end, names=FREE_NAMES + LIFT_NAMES, what="dual_panda time-indexed ProMP")
    bq = robot.box_qadr
    events_mean = {e: float(np.mean([r.events[e] for r in runs])) for e in runs[0].events
                   if all(math.isfinite(r.events[e]) for r in runs)}
    return LearnedPanda(free, lift, t_imp, t_gr, t_end, classical, t_sh if placing else None,
                        np.mean([r.q[-1, bq:bq + 3] for r in runs], axis=0), events_mean)


class LearnedReference:
    """RS's reference provider: the extended mean of the current mode's ProMP at the current time (3-19)."""

    def __init__(self, learned: LearnedPanda, posture: np.ndarray):
        self.learned = learned
        self.posture = posture
        self.duration = learned.duration
        self._Rn = nominal_plate_rotations()
        self._z = np.zeros(6)
        self._lift_t = None
        self._lift_xv = None

    @staticmethod
    def _at(promp: ProMP, t: float):
        # past the domain's end: hold the end with its velocity (first order) -- only reached after a late event
        te = min(max(t, promp.t_bw), promp.t_fw)
        x, v = promp.mean(te), promp.velocity(te)
        return x + (t - te) * v, v

    def _free(self, t: float):
        """(x, v) of the plate-pose signals at t."""
        return self._at(self.learned.free, t)

    def plates(self, t: float):
        x, v = self._free(t)
        out = []
        for k in range(2):
            s = slice(6 * k, 6 * k + 6)
            out.append((x[s][:3], rot_exp(x[s][3:]) @ self._Rn[k], v[s], self._z))
        return out

    def _lift(self, t: float):
        if t != self._lift_t:                   # box() and force() of one step share one evaluation
            self._lift_t, self._lift_xv = t, self._at(self.learned.lift, t)
        return self._lift_xv

    def box(self, t: float, t_grasp: float):
        x, v = self._lift(t)
        return x[:3], rot_exp(x[3:6]), v[:6], self._z

    def force(self, t: float):
        return self._lift(t)[0][6:8]


class TimeIndexedReference(LearnedReference):
    """The classical time-indexed reference alpha(t) (2-3): the whole-demonstration ProMP's mean at t.

    Past the ends of its domain (0 to the shortest demonstration's end) alpha holds its value with zero
    velocity, as the planar :class:`impact_lfd.control.controllers.TimeIndexedReference`.
    """

    _NF = len(FREE_NAMES)

    def __init__(self, learned: LearnedPanda, posture: np.ndarray):
        if learned.classical is None:
            raise LearningError("this dual_panda model has no time-indexed ProMP; learn it again")
        super().__init__(learned, posture)
        self._c = learned.classical

    def _alpha(self, t: float):
        c = self._c
        te = min(max(t, c.t_bw), c.t_fw)
        x, v = c.mean(te), c.velocity(te)
        if te != t:
            v = np.zeros_like(v)
        return x, v

    def _free(self, t: float):
        return self._alpha(t)                   # the plates' signals lead alpha's (x[:_NF])

    def _lift(self, t: float):
        if t != self._lift_t:
            x, v = self._alpha(t)
            self._lift_t, self._lift_xv = t, (x[self._NF:], v[self._NF:])
        return self._lift_xv


#: the registered executions of this task: name -> (reference provider class, phase map factory)
CONTROLLERS = {
    "rs": (LearnedReference, lambda params: ImpactAwarePhases()),
    "classical_interim": (TimeIndexedReference, lambda params: ImpactAwarePhases()),
    "classical": (TimeIndexedReference, lambda params: NoImpactPhases(params)),
}


def run_controller(params: DualPandaParams, learned: LearnedPanda, controller: str = "rs",
                   solver: str | None = None, **kw) -> ScriptedRun:
    """Execute a learned model with one of :data:`CONTROLLERS` from the nominal initial state (``kw``: the
    scenario's ``disturbance`` / ``initial``, see :func:`~impact_lfd.dual_panda.scripted.run_scripted`)."""
    if controller not in CONTROLLERS:
        from impact_lfd.errors import InputError

        raise InputError(f"unknown dual_panda controller {controller!r}; valid: {', '.join(CONTROLLERS)}")
    ref_cls, phases = CONTROLLERS[controller]
    return run_scripted(params, solver=solver, reference=lambda posture: ref_cls(learned, posture),
                        phases=phases(params), **kw)


def run_rs(params: DualPandaParams, learned: LearnedPanda, solver: str | None = None, **kw) -> ScriptedRun:
    """Reference-spreading execution of a learned model from the nominal initial state."""
    return run_controller(params, learned, "rs", solver, **kw)


def run_scenario(params: DualPandaParams, learned: LearnedPanda, scenario: str, controller: str = "rs",
                 solver: str | None = None) -> ScriptedRun:
    """Execute ``controller`` in one of :data:`impact_lfd.dual_panda.scenarios.SCENARIOS`."""
    from impact_lfd.dual_panda.scenarios import scenario as get

    setup = get(scenario).setup(params, learned, build_model(params))
    run = run_controller(params, learned, controller, solver, initial=setup.initial,
                         disturbance=setup.disturbance)
    run.metrics["scenario"] = scenario
    run.metrics["scenario_description"] = setup.description
    return run
