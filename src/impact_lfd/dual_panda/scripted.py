"""The scripted ``dual_panda`` task with quintic references (grasp, lift, place), its metrics and success.

The plates start ``script.gap`` from the box faces (joint positions by IK),
approach along the face normals with a quintic that ends ``script.inset``
inside the face at ``script.v_impact``, hit, squeeze in the impact phase, and
move the box with a quintic spline of its position through the via points of
:class:`~impact_lfd.dual_panda.params.ScriptParams` (lift, transport over the
shelf, lowering into it at ``v_place``; the box rotation reference is the
identity). The shelf impact, the placed mode and the release follow
(:mod:`impact_lfd.dual_panda.control`). With ``script.place = False`` the box
is lifted and held (the first slice's lift-only task).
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
from impact_lfd.errors import ImpactLfdError, SimulationDiverged
from impact_lfd.references import QuinticSpline
from impact_lfd.state import State

__all__ = ["nominal_plate_rotations", "plate_targets", "ScriptedReference", "initial_state", "run_scripted",
           "ScriptedRun", "box_via_points", "task_duration", "evaluate_success", "SUCCESS_HEIGHT_TOL",
           "REST_WINDOW", "plates_in_box_frame"]

#: tolerance of the box bottom against the shelf top in the success check [m] (the planar task's)
SUCCESS_HEIGHT_TOL = 2e-3
#: window at the end of a run over which the box must rest on the shelf [s] (the planar task's)
REST_WINDOW = 0.05
#: half-width of the window around each switch of the phase map for the "at the switches" metrics [s]
SWITCH_WINDOW = 0.01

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
    check_reach(params, model, q)
    return State(q, np.zeros(model.nv), 0.0)


def check_reach(params: DualPandaParams, model, q0: np.ndarray) -> None:
    """Every box via point must be within the arms' reach with the plates at the grasp (IK per via point).

    Raises:
        InputError: naming the via point; before any rollout.
    """
    from impact_lfd.errors import InputError

    sc = params.scene
    half = sc.box_size / 2
    Rs = nominal_plate_rotations()
    q = q0
    _, ps, _ = box_via_points(params, 0.0)
    for j, p in enumerate(ps[1:], start=1):
        targets = [(p + np.array([0.0, s * half, params.script.plate_z]), R) for s, R in zip((1.0, -1.0), Rs,
                                                                                               strict=True)]
        try:
            q = solve_ik(model, q, targets)
        except InputError as e:
            raise InputError(f"box via point {j} at {np.round(p, 3).tolist()} is out of the arms' reach ({e}); "
                             f"move it closer (ScriptParams.lift / place_x / clearance)") from None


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
        self.duration = task_duration(params)

    def plates(self, t: float):
        out = []
        for spline, R in self._plates:
            p, v, a = spline(t)
            out.append((p, R, np.concatenate([v, np.zeros(3)]), np.concatenate([a, np.zeros(3)])))
        return out

    def box(self, t: float, t_grasp: float):
        if self._lift is None or self._t_lift0 != t_grasp:
            ts, ps, vs = box_via_points(self.params, t_grasp)
            self._lift = QuinticSpline(ts, ps, vs, np.zeros_like(ps))
            self._t_lift0 = t_grasp
        p, v, a = self._lift(t)
        return p, np.eye(3), np.concatenate([v, np.zeros(3)]), np.concatenate([a, np.zeros(3)])

    def force(self, t: float) -> float:
        return self.lambda_ref


def box_via_points(params: DualPandaParams, t_grasp: float):
    """The box-position via points after the grasp: times (K,), positions (K, 3), velocities (K, 3).

    Grasp pose (rest) -> ``lift`` above it (rest) [-> over the shelf at ``place_x``, bottom ``clearance``
    above the shelf top (rest) -> ``place_inset`` below the shelf top at ``v_place`` downwards].
    """
    sc, sp = params.scene, params.script
    p0 = np.array([sc.box_x, 0.0, sc.table_top + sc.box_size / 2])
    p1 = p0 + np.array([0.0, 0.0, sp.lift])
    ts, ps, vs = [t_grasp, t_grasp + sp.t_lift], [p0, p1], [np.zeros(3), np.zeros(3)]
    if sp.place:
        z_placed = sc.shelf_top + sc.box_size / 2
        ts += [ts[-1] + sp.t_transport, ts[-1] + sp.t_transport + sp.t_lower]
        ps += [np.array([sp.place_x, 0.0, z_placed + sp.clearance]), np.array([sp.place_x, 0.0,
                                                                                 z_placed - sp.place_inset])]
        vs += [np.zeros(3), np.array([0.0, 0.0, -sp.v_place])]
    return np.array(ts), np.stack(ps), np.stack(vs)


def task_duration(params: DualPandaParams) -> float:
    """The run's length [s]: every segment, 0.1 s for the grasp impact, and the release and end hold
    (lift only: ``t_hold`` after the lift)."""
    sp, c = params.script, params.controller
    T = sp.t_settle + sp.t_approach + 0.1 + sp.t_lift
    if not sp.place:
        return T + sp.t_hold
    return T + sp.t_transport + sp.t_lower + 0.1 + c.t_release + sp.t_end_hold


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
    support: np.ndarray         # (T, 3) table, shelf, floor normal forces on the box [N]
    shelf_edges: np.ndarray     # (T, 2) shelf normal force on the box's near / far bottom half [N]
    events: dict = field(default_factory=dict)
    error: np.ndarray | None = None   # (T, 2) the fed-back task's position [m] and velocity [m/s] error
    action: np.ndarray | None = None  # (T,) what the phase map ran (control.PLATES, ...)
    metrics: dict = field(default_factory=dict)
    success: bool = False
    reason: str | None = None
    failure: str | None = None        # the error that ended the run early (an infeasible QP), or None
    depth: np.ndarray | None = None   # (T, 2) per plate the deepest penetration into the box [m] (> 0: touching)


def run_scripted(params: DualPandaParams | None = None, duration: float | None = None,
                 solver: str | None = None, reference=None, phases=None, disturbance=None,
                 initial: State | None = None) -> ScriptedRun:
    """Run the task (grasp, lift, place); returns the log, :func:`metrics` and :func:`evaluate_success`.

    Args:
        reference: a factory ``posture (14,) -> reference provider`` (default the
            :class:`ScriptedReference`; :mod:`impact_lfd.dual_panda.learning` passes learned ones).
        phases: the phase map (default :class:`~impact_lfd.dual_panda.control.ImpactAwarePhases`).
        disturbance: ``(t, contacts) -> (box wrench (6,) or None, plate wrenches (2, 6) or None)``, world
            frame (scenarios).
        initial: the initial state (default :func:`initial_state`).
    """
    p = params or DualPandaParams()
    sp = p.script
    model = build_model(p)
    plant = DualPandaPlant(p, model)
    s0 = initial if initial is not None else initial_state(p, model)
    plant.reset(s0)
    robot = PandaRobot(p, model)
    arms_q = np.concatenate(robot.arm_qadr)
    ref = (reference or (lambda posture: ScriptedReference(p, posture)))(s0.q[arms_q])
    ctrl = PandaController(p, robot, ref, solver, phases)
    robot.update(ctrl.ctx, 0.0, s0.q, s0.qd)
    ctrl.reset(np.array(ctrl.ctx.bias[robot.arms]))
    T = duration if duration is not None else getattr(ref, "duration", None)
    if T is None:
        T = task_duration(p)
    n = int(round(T / p.sim.dt))
    log = {k: [] for k in ("t", "q", "qd", "u", "mode", "wrench", "step", "support", "edges", "err", "action",
                           "depth")}
    q, qd = np.zeros(plant.nq), np.zeros(plant.nv)
    failure = None
    for _ in range(n):
        t = plant.read_state(q, qd)
        con = plant.contacts()
        t0 = time.perf_counter()
        try:
            u = ctrl.step(t, q, qd, con)
        except ImpactLfdError as e:
            # an infeasible QP ends the run (as the planar rollout): recorded, never silent
            failure = f"{type(e).__name__}: {e}"
            break
        log["step"].append(time.perf_counter() - t0)
        log["t"].append(t)
        log["q"].append(q.copy())
        log["qd"].append(qd.copy())
        log["u"].append(u)
        log["mode"].append(ctrl.tracker.mode)
        log["wrench"].append(con.wrench)
        log["support"].append(con.support)
        log["edges"].append(con.shelf_edges)
        log["err"].append(ctrl.last_error)
        log["depth"].append(con.depth)
        log["action"].append(ctrl.last_action)
        try:
            plant.step(u, *(disturbance(t, con) if disturbance is not None else (None, None)))
        except SimulationDiverged as e:
            failure = f"{type(e).__name__}: {e}"
            break
    if not log["t"]:
        raise SimulationDiverged(f"dual_panda run failed at its first step: {failure}")
    run = ScriptedRun(np.array(log["t"]), np.array(log["q"]), np.array(log["qd"]), np.array(log["u"]),
                      np.array(log["mode"]), np.array(log["wrench"]), np.array(log["step"]),
                      ctrl.tracker.t_impact, ctrl.tracker.t_grasp, np.array(log["support"]),
                      np.array(log["edges"]), ctrl.tracker.events, np.array(log["err"]), np.array(log["action"]))
    run.failure = failure
    run.depth = np.array(log["depth"])
    run.metrics = metrics(run, p, robot)
    if sp.place:
        run.success, run.reason = evaluate_success(run, p, robot)
        run.metrics["success"] = run.success
    return run


def metrics(run: ScriptedRun, params: DualPandaParams, robot: PandaRobot) -> dict:
    """Lift height, tilt, normal forces, slip while held, impact peak forces, torque rates, placement, step cost.

    ``lift_mm`` is the box's highest rise above the table; ``slip_mm`` / ``normal_drift_mm`` are taken
    over the lifting mode (from ``grasp_complete`` to ``first_shelf_contact``: the lift and the transport
    when placing).
    """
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
           "lift_mm": 1e3 * float(box_z.max() - z0), "tilt_deg": tilt,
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
    ev = run.events
    if ev and math.isfinite(ev.get("first_shelf_contact", math.nan)):
        out["t_shelf"] = ev["first_shelf_contact"]
        out["t_placed"] = ev["placed"]
        out["shelf_phase_ms"] = 1e3 * (ev["placed"] - ev["first_shelf_contact"])
        out["shelf_peak_force_N"] = float(run.support[:, 1].max())
        corners = box_corners(run.q[-1], robot, sc.box_size / 2)
        out["place_dx_mm"] = 1e3 * float(run.q[-1, bq] - params.script.place_x)
        out["place_bottom_mm"] = 1e3 * float(corners[:, 2].min() - sc.shelf_top)
    out.update(contact_order(run, params))
    out.update(impact_metrics(run, params))
    return out


def contact_order(run: ScriptedRun, params: DualPandaParams) -> dict:
    """Each plate's first contact time, each bottom half's first shelf-contact time, and which came first.

    A plate touches at its first sample with ``f_N > contact_force_min``; a half at its first sample with
    shelf force above it. Ties (one sample): the larger force first.
    """
    f_min = params.controller.contact_force_min

    def first(x):
        on = x > f_min
        ts = [float(run.t[np.argmax(on[:, j])]) if on[:, j].any() else None for j in range(2)]
        if None in ts:
            who = None if ts == [None, None] else (0 if ts[1] is None else 1)
        elif ts[0] != ts[1]:
            who = int(ts[1] < ts[0])
        else:
            i = int(np.argmax(on[:, 0]))
            who = int(x[i, 1] > x[i, 0])
        return ts, who

    tp, wp = first(run.wrench[:, :, 2])
    te, we = first(run.shelf_edges)
    return {"plate_contact_times": tp, "first_plate": None if wp is None else ("l", "r")[wp],
            "edge_contact_times": te, "first_edge": None if we is None else ("near", "far")[we]}


def impact_metrics(run: ScriptedRun, params: DualPandaParams) -> dict:
    """The fed-back error near the events and the torques at the phase map's switches.

    * ``peak_{position,velocity}_error_near_impacts``: the largest fed-back task error within
      ``NEAR_IMPACT_WINDOW`` (the planar task's 50 ms) of any event [m, m/s] (feedforward steps have none);
    * ``peak_torque_rate_at_switches_Nm_per_ms`` / ``peak_torque_at_switches_Nm``: the largest
      ``|d tau| / dt`` and ``|tau|`` over the joints within ``SWITCH_WINDOW`` of a switch of the phase map
      (what runs: plate QP, feedforward, box QP, release).
    """
    from impact_lfd.execution import NEAR_IMPACT_WINDOW

    out: dict = {}
    t = run.t
    if run.error is None or len(t) < 2:
        return out
    near = np.zeros(len(t), dtype=bool)
    for te in run.events.values():
        if math.isfinite(te):
            near |= np.abs(t - te) <= NEAR_IMPACT_WINDOW + 1e-9
    for j, name in enumerate(("position_error_near_impacts_m", "velocity_error_near_impacts_mps")):
        x = run.error[near, j]
        x = x[np.isfinite(x)]
        out[f"peak_{name}"] = float(x.max()) if x.size else None
    rate = np.zeros(len(t))
    rate[1:] = np.abs(np.diff(run.u, axis=0)).max(axis=1) * 1e-3 / params.sim.dt
    sw = np.flatnonzero(run.action[1:] != run.action[:-1]) + 1
    at = np.zeros(len(t), dtype=bool)
    for i in sw:
        at |= np.abs(t - t[i]) <= SWITCH_WINDOW + 1e-9
    out["switches"] = [[float(t[i]), str(run.action[i - 1]), str(run.action[i])] for i in sw]
    out["peak_torque_rate_at_switches_Nm_per_ms"] = float(rate[at].max()) if at.any() else None
    out["peak_torque_at_switches_Nm"] = float(np.abs(run.u[at]).max()) if at.any() else None
    return out


def plates_in_box_frame(run: ScriptedRun, robot: PandaRobot, idx) -> tuple[np.ndarray, np.ndarray]:
    """Each plate's contact-face centre (n, 2, 3) [m] and orientation (n, 2, 3, 3) in the box frame at the
    samples ``idx`` of ``run`` (``robot``'s data is overwritten)."""
    import mujoco

    m, d = robot.model, robot.data
    pts, rots = [], []
    for i in idx:
        d.qpos[:] = run.q[i]
        mujoco.mj_kinematics(m, d)
        Rb = d.xmat[robot.box_body].reshape(3, 3)
        pb = d.xpos[robot.box_body]
        pts.append([Rb.T @ (d.site_xpos[s] - pb) for s in robot.sites])
        rots.append([Rb.T @ d.site_xmat[s].reshape(3, 3) for s in robot.sites])
    return np.array(pts).reshape(-1, 2, 3), np.array(rots).reshape(-1, 2, 3, 3)


def slip_mm(run: ScriptedRun, robot: PandaRobot, held: np.ndarray) -> tuple[float, float]:
    """Largest drift [mm] of each plate's contact-face centre in the box frame over the held samples.

    Returns (tangential, normal): the drift in the plate's plane (slip) and along its normal (the soft
    contacts' change of penetration with the force).
    """
    pts, rots = plates_in_box_frame(run, robot, np.flatnonzero(held))
    drift = pts - pts[0]                                  # (n, 2, 3)
    n0 = rots[0, :, :, 2]                                 # (2, 3): the plates' normals
    along = np.einsum("tkj,kj->tk", drift, n0)
    tang = drift - along[:, :, None] * n0[None]
    return 1e3 * float(np.linalg.norm(tang, axis=2).max()), 1e3 * float(np.abs(along).max())


def box_corners(q: np.ndarray, robot: PandaRobot, half: float) -> np.ndarray:
    """The box's 8 corners in the world at q, shape (8, 3)."""
    import mujoco

    qa = robot.box_qadr
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q[qa + 3:qa + 7], dtype=float))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return q[qa:qa + 3] + (half * signs) @ R.reshape(3, 3).T


def evaluate_success(run: ScriptedRun, params: DualPandaParams, robot: PandaRobot) -> tuple[bool, str | None]:
    """The planar task's success definition (:func:`impact_lfd.rollout.evaluate_success`) on this task.

    A run succeeds when no event is missing, both plates stayed in contact (a penetration > 0, the planar
    ``ee_touching``: indentation > 0; where a run has no recorded depth, ``f_N > contact_force_min``) from
    ``grasp_complete`` to ``first_shelf_contact``, and at the end the box rests on the shelf: over
    the last :data:`REST_WINDOW` both bottom halves carry shelf force on average, the box bottom is at
    the shelf top within :data:`SUCCESS_HEIGHT_TOL`, and the box lies wholly over the shelf top.

    Returns:
        (success, reason): reason is None on success, else the first failed check.
    """
    sc, c = params.scene, params.controller
    if run.failure is not None:
        return False, run.failure
    missing = [e for e, t in run.events.items() if not math.isfinite(t)]
    if missing:
        return False, f"missing event(s): {', '.join(missing)}"
    g, s1 = run.events["grasp_complete"], run.events["first_shelf_contact"]
    held = (run.t >= g) & (run.t < s1)
    touching = run.depth > 0.0 if run.depth is not None else run.wrench[:, :, 2] > c.contact_force_min
    lost = held & ~touching.all(axis=1)
    if lost.any():
        return False, f"grasp lost at t = {float(run.t[lost][0]):.3f} s"
    last = run.t >= run.t[-1] - REST_WINDOW
    edges = run.shelf_edges[last].mean(axis=0)
    if not (edges > 0.0).all():
        return False, (f"the box does not rest on the shelf at the end (mean shelf force on its near / far "
                       f"half {edges[0]:.2f} / {edges[1]:.2f} N over the last {REST_WINDOW * 1e3:.0f} ms)")
    corners = box_corners(run.q[-1], robot, sc.box_size / 2)
    bottom = float(corners[:, 2].min())
    if abs(bottom - sc.shelf_top) > SUCCESS_HEIGHT_TOL:
        return False, (f"box bottom at z = {bottom:.4f} m, not within {SUCCESS_HEIGHT_TOL * 1e3:.0f} mm of the "
                       f"shelf top")
    x0, x1 = sc.shelf_x, sc.shelf_x + 2 * sc.shelf_half[0]
    if not ((corners[:, 0] > x0).all() and (corners[:, 0] < x1).all()
            and (np.abs(corners[:, 1]) < sc.shelf_half[1]).all()):
        return False, (f"the box is not wholly over the shelf (corner x from {corners[:, 0].min():.4f} to "
                       f"{corners[:, 0].max():.4f} m; the shelf spans {x0:.3f} to {x1:.3f} m)")
    return True, None
