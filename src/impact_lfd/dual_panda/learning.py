"""Demonstrations, segmentation, extension, ProMPs per mode and RS execution of the ``dual_panda`` task.

As in the planar task, on a small scale:

* demonstrations: the scripted grasp-and-lift (:mod:`~impact_lfd.dual_panda.scripted`) with noisy
  approach speed, approach timing and lift via point (``ScriptParams.*_std``);
* segmentation by the recorded mode (the contact events): the free-motion samples before the first
  impact and the lifting samples after the grasp; the impact phase is not learned (feedforward);
* extension: the free-motion signals forward past the latest impact by a first-order hold, the
  lifting poses backward before the earliest impact by a first-order hold, its forces and torques
  by a zero-order hold;
* one :class:`~impact_lfd.promp.ProMP` per mode in task space: the plate poses (orientation as a
  log map about the nominal plate rotation) in free motion; the box pose (log map about the
  identity), the two normal forces and the 14 applied torques in lifting (the torques are learned
  but not used by the lifting QP, which computes its own);
* RS execution: the mean of the extended ProMP of the current mode at the current time (3-19), zero
  reference acceleration, the same phases and QPs as the demonstrations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impact_lfd.dual_panda.control import FREE, LIFT
from impact_lfd.dual_panda.model import build_model
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.robot import PandaRobot, rot_exp, rot_log
from impact_lfd.dual_panda.scripted import ScriptedRun, nominal_plate_rotations, run_scripted
from impact_lfd.errors import LearningError
from impact_lfd.promp import ProMP

__all__ = ["noisy_params", "demonstrate", "LearnedPanda", "learn", "LearnedReference", "run_rs", "FREE_NAMES",
           "LIFT_NAMES"]

FREE_NAMES = tuple(f"{a}_{s}" for a in ("l", "r") for s in ("x", "y", "z", "rx", "ry", "rz"))
LIFT_NAMES = ("box_x", "box_y", "box_z", "box_rx", "box_ry", "box_rz", "fN_l", "fN_r") + tuple(
    f"u{i}" for i in range(14))
_POSE = 6          # pose signals at the start of the lifting ProMP (first-order hold); the rest zero-order


def noisy_params(params: DualPandaParams, rng: np.random.Generator) -> DualPandaParams:
    """One demonstration's parameters: approach speed, approach timing and lift height drawn around nominal."""
    sp = params.script
    script = sp.replace(v_impact=sp.v_impact + sp.v_impact_std * rng.standard_normal(),
                        t_approach=sp.t_approach + sp.t_approach_std * rng.standard_normal(),
                        lift=sp.lift + sp.lift_std * rng.standard_normal())
    return params.replace(script=script)


def demonstrate(params: DualPandaParams, seed: int = 0, n: int | None = None) -> list[ScriptedRun]:
    """``n`` (default ``learn.n_demos``) noisy scripted demonstrations; each must lift the box."""
    rng = np.random.default_rng(seed)
    runs = []
    for k in range(n or params.learn.n_demos):
        r = run_scripted(noisy_params(params, rng))
        if not (r.mode == LIFT).any():
            raise LearningError(f"dual_panda demonstration {k} (seed {seed}) never grasped the box")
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
    """The learned model: one ProMP per learned mode and the demonstrations' event times."""

    free: ProMP
    lift: ProMP
    t_impact: np.ndarray
    t_grasp: np.ndarray
    duration: float


def learn(runs: list[ScriptedRun], params: DualPandaParams) -> LearnedPanda:
    """Segment, extend and fit (module docstring)."""
    lp, dt = params.learn, params.sim.dt
    robot = PandaRobot(params, build_model(params))
    t_imp = np.array([r.t_impact for r in runs])
    t_gr = np.array([r.t_grasp for r in runs])
    t_end = min(float(r.t[-1]) for r in runs)
    f_end = float(t_imp.max() + lp.margin)
    l_start = float(t_imp.min() - lp.margin)
    ts_f, xs_f, ts_l, xs_l = [], [], [], []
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
        ts_l.append(np.concatenate([tb, r.t[m2]]))
        xs_l.append(np.vstack([ext, lift[m2]]))
    t0 = float(min(t[0] for t in ts_f))
    free = ProMP.fit(ts_f, xs_f, Z=lp.Z_free, h=((f_end - t0) / lp.Z_free) ** 2, t_bw=t0, t_fw=f_end,
                     names=FREE_NAMES, what="dual_panda free-motion ProMP")
    lift = ProMP.fit(ts_l, xs_l, Z=lp.Z_lift, h=((t_end - l_start) / lp.Z_lift) ** 2, t_bw=l_start, t_fw=t_end,
                     names=LIFT_NAMES, what="dual_panda lifting ProMP")
    return LearnedPanda(free, lift, t_imp, t_gr, t_end)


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

    def plates(self, t: float):
        x, v = self._at(self.learned.free, t)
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


def run_rs(params: DualPandaParams, learned: LearnedPanda, solver: str | None = None) -> ScriptedRun:
    """Reference-spreading execution of a learned model from the nominal initial state."""
    return run_scripted(params, solver=solver, reference=lambda posture: LearnedReference(learned, posture))
