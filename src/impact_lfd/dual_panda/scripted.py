"""A scripted grasp-and-lift of the ``dual_panda`` task with quintic references, and its metrics.

The plates start ``script.gap`` from the box faces (joint positions by IK),
approach along the face normals with a quintic that ends ``script.inset``
inside the face at ``script.v_impact``, hit, squeeze in the impact phase, and
lift the box by ``script.lift`` with a quintic of the box pose (the box
rotation reference is the identity).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from impact_lfd.dual_panda.control import IMPACT, LIFT, PandaController
from impact_lfd.dual_panda.model import build_model
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.plant import DualPandaPlant
from impact_lfd.dual_panda.robot import PandaRobot, solve_ik
from impact_lfd.references import QuinticSpline
from impact_lfd.state import State

__all__ = ["nominal_plate_rotations", "plate_targets", "ScriptedReference", "initial_state", "run_scripted",
           "ScriptedRun"]

#: a joint seed per arm for the IK (elbow up, wrist turned towards the box)
_SEED = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.0, 0.8])


def nominal_plate_rotations() -> list[np.ndarray]:
    """Plate frames at the grasp: z (the face normal) towards the box, x along +x world."""
    out = []
    for s in (1.0, -1.0):            # arm l at +y presses towards -y
        z = np.array([0.0, -s, 0.0])
        x = np.array([1.0, 0.0, 0.0])
        out.append(np.column_stack([x, np.cross(z, x), z]))
    return out


def plate_targets(params: DualPandaParams, offset: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Plate poses ``offset`` outside the box faces (negative: inside), ``ARMS`` order."""
    sc, sp = params.scene, params.script
    zc = sc.table_top + sc.box_size / 2 + sp.plate_z
    half = sc.box_size / 2
    Rs = nominal_plate_rotations()
    return [(np.array([sc.box_x, s * (half + offset), zc]), R) for s, R in zip((1.0, -1.0), Rs, strict=True)]


def initial_state(params: DualPandaParams, model=None) -> State:
    """Plates ``script.gap`` from the faces, at rest; the box on the table. Raises InputError when out of reach."""
    model = model if model is not None else build_model(params)
    q0 = model.qpos0.copy()
    robot = PandaRobot(params, model)
    for qa in robot.arm_qadr:
        q0[qa] = _SEED
    q = solve_ik(model, q0, plate_targets(params, params.script.gap))
    return State(q, np.zeros(model.nv), 0.0)


class ScriptedReference:
    """Quintic plate approach and quintic box lift (the reference provider of :class:`PandaController`)."""

    def __init__(self, params: DualPandaParams, posture: np.ndarray):
        sc, sp, c = params.scene, params.script, params.controller
        self.params = params
        self.posture = posture
        t0, t1 = sp.t_settle, sp.t_settle + sp.t_approach
        self._plates = []
        for (p0, R), (p1, _) in zip(plate_targets(params, sp.gap), plate_targets(params, -sp.inset), strict=True):
            n = R[:, 2]
            spline = QuinticSpline([0.0, t0, t1], np.stack([p0, p0, p1]),
                                   np.stack([np.zeros(3), np.zeros(3), sp.v_impact * n]), np.zeros((3, 3)))
            self._plates.append((spline, R))
        self.box0 = np.array([sc.box_x, 0.0, sc.table_top + sc.box_size / 2])
        self._lift = None
        self._t_lift0 = math.nan
        self.lambda_ref = c.lambda_ref

    def plates(self, t: float):
        out = []
        for spline, R in self._plates:
            p, v, a = spline(t)
            out.append((p, R, np.concatenate([v, np.zeros(3)]), np.concatenate([a, np.zeros(3)])))
        return out

    def box(self, t: float, t_grasp: float):
        sp = self.params.script
        if self._lift is None or self._t_lift0 != t_grasp:
            p0 = self.box0
            p1 = p0 + np.array([0.0, 0.0, sp.lift])
            self._lift = QuinticSpline([t_grasp, t_grasp + sp.t_lift], np.stack([p0, p1]), np.zeros((2, 3)),
                                       np.zeros((2, 3)))
            self._t_lift0 = t_grasp
        p, v, a = self._lift(t)
        return p, np.eye(3), np.concatenate([v, np.zeros(3)]), np.concatenate([a, np.zeros(3)])

    def force(self, t: float) -> float:
        return self.lambda_ref


@dataclass
class ScriptedRun:
    """Log and metrics of one run."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    mode: np.ndarray
    wrench: np.ndarray          # (T, 2, 6) plate wrenches on the box (plate frames)
    step_s: np.ndarray          # controller time per step [s]
    t_impact: float
    t_grasp: float
    metrics: dict = field(default_factory=dict)


def run_scripted(params: DualPandaParams | None = None, duration: float | None = None,
                 solver: str | None = None, reference=None) -> ScriptedRun:
    """Run the scripted grasp-and-lift; returns the log and :func:`metrics`.

    ``reference``: a factory ``posture (14,) -> reference provider`` (default the
    :class:`ScriptedReference`; :mod:`impact_lfd.dual_panda.learning` passes a learned one).
    """
    p = params or DualPandaParams()
    sp = p.script
    model = build_model(p)
    plant = DualPandaPlant(p, model)
    s0 = initial_state(p, model)
    plant.reset(s0)
    robot = PandaRobot(p, model)
    arms_q = np.concatenate(robot.arm_qadr)
    ref = (reference or (lambda posture: ScriptedReference(p, posture)))(s0.q[arms_q])
    ctrl = PandaController(p, robot, ref, solver)
    robot.update(ctrl.ctx, 0.0, s0.q, s0.qd)
    ctrl.reset(np.array(ctrl.ctx.bias[robot.arms]))
    T = duration if duration is not None else getattr(ref, "duration", None)
    if T is None:
        T = sp.t_settle + sp.t_approach + 0.1 + sp.t_lift + sp.t_hold
    n = int(round(T / p.sim.dt))
    log = {k: [] for k in ("t", "q", "qd", "u", "mode", "wrench", "step")}
    q, qd = np.zeros(plant.nq), np.zeros(plant.nv)
    for _ in range(n):
        t = plant.read_state(q, qd)
        con = plant.contacts()
        t0 = time.perf_counter()
        u = ctrl.step(t, q, qd, con)
        log["step"].append(time.perf_counter() - t0)
        log["t"].append(t)
        log["q"].append(q.copy())
        log["qd"].append(qd.copy())
        log["u"].append(u)
        log["mode"].append(ctrl.tracker.mode)
        log["wrench"].append(con.wrench)
        plant.step(u)
    run = ScriptedRun(np.array(log["t"]), np.array(log["q"]), np.array(log["qd"]), np.array(log["u"]),
                      np.array(log["mode"]), np.array(log["wrench"]), np.array(log["step"]),
                      ctrl.tracker.t_impact, ctrl.tracker.t_grasp)
    run.metrics = metrics(run, p, robot)
    return run


def metrics(run: ScriptedRun, params: DualPandaParams, robot: PandaRobot) -> dict:
    """Lift height, tilt, normal forces, slip while held, impact peak force, torque rates, step cost."""
    sc, c = params.scene, params.controller
    z0 = sc.table_top + sc.box_size / 2
    bq = robot.box_qadr
    box_z = run.q[:, bq + 2]
    quat = run.q[-1, bq + 3:bq + 7]
    tilt = math.degrees(2.0 * math.acos(min(1.0, abs(float(quat[0])))))
    lift = run.mode == LIFT
    impact = run.mode == IMPACT
    fN = run.wrench[:, :, 2]
    out = {"t_impact": run.t_impact, "t_grasp": run.t_grasp,
           "impact_phase_ms": 1e3 * (run.t_grasp - run.t_impact),
           "lift_mm": 1e3 * float(box_z[-1] - z0), "tilt_deg": tilt,
           "peak_normal_force_N": float(fN.max()),
           "peak_torque_rate_Nm_per_ms": float(np.abs(np.diff(run.u, axis=0)).max()) * 1e-3 / params.sim.dt,
           "step_ms_median": 1e3 * float(np.median(run.step_s)),
           "lift_step_ms_median": 1e3 * float(np.median(run.step_s[lift])) if lift.any() else math.nan}
    if lift.any():
        ramp = lift & (run.t >= run.t_grasp + c.delta_st)
        out["min_normal_force_after_ramp_N"] = float(fN[ramp].min()) if ramp.any() else math.nan
        out["slip_mm"], out["normal_drift_mm"] = slip_mm(run, robot, lift)
    if impact.any():
        out["impact_peak_normal_force_N"] = float(fN[impact | (np.roll(impact, -1))].max())
    return out


def slip_mm(run: ScriptedRun, robot: PandaRobot, held: np.ndarray) -> tuple[float, float]:
    """Largest drift [mm] of each plate's contact-face centre in the box frame over the held samples.

    Returns (tangential, normal): the drift in the plate's plane (slip) and along its normal (the soft
    contacts' change of penetration with the force).
    """
    import mujoco

    m, d = robot.model, robot.data
    idx = np.flatnonzero(held)
    pts, normals = [], []
    for i in idx:
        d.qpos[:] = run.q[i]
        mujoco.mj_kinematics(m, d)
        Rb = d.xmat[robot.box_body].reshape(3, 3)
        pb = d.xpos[robot.box_body]
        pts.append([Rb.T @ (d.site_xpos[s] - pb) for s in robot.sites])
        normals.append([Rb.T @ d.site_xmat[s].reshape(3, 3)[:, 2] for s in robot.sites])
    drift = np.array(pts) - np.array(pts)[0]             # (n, 2, 3)
    n0 = np.array(normals)[0]                             # (2, 3)
    along = np.einsum("tkj,kj->tk", drift, n0)
    tang = drift - along[:, :, None] * n0[None]
    return 1e3 * float(np.linalg.norm(tang, axis=2).max()), 1e3 * float(np.abs(along).max())
