"""The dual-arm MuJoCo scene, built with MjSpec from :class:`~impact_lfd.dual_panda.params.DualPandaParams`.

Two torque-controlled Franka Pandas derived from the vendored
``assets/franka_emika_panda/panda.xml`` (see ``CHANGES.md`` there):

* the hand, both fingers, the finger equality and the 8 position actuators are
  removed;
* 7 motors per arm are added, ``ctrlrange = forcerange = +-torque_limit``
  (87 N m on joints 1-4, 12 N m on joints 5-7);
* a flat square plate (``plate_half``, ``plate_mass``) is attached at the
  flange, with a site ``<arm>_plate`` at the centre of its contact face whose
  z axis is the face's outward normal;
* the joint damping is ``scene.joint_damping`` (MuJoCo 4's MjSpec holds joint
  damping as a 3-vector: the first entry is the linear damping).

The arms are attached with prefixes ``l_`` (base at ``y = +base_y``) and ``r_``
(``y = -base_y``), both facing +x. A free 1 kg cube stands on a table; a shelf
stands beyond it. Contacts are explicit pairs only: each plate with the box,
and the box with the table, the shelf and the floor. Every arm geom has
``contype = conaffinity = 0`` already.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from impact_lfd.dual_panda.params import ARMS, DualPandaParams

__all__ = ["build_spec", "build_model", "panda_xml", "JOINTS", "arm_joint_names", "plate_site", "motor_names"]

#: joints of one arm, without prefix
JOINTS = tuple(f"joint{i}" for i in range(1, 8))


def panda_xml() -> Path:
    """The vendored Panda MJCF (a source checkout's ``assets/`` or the wheel's package data)."""
    from impact_lfd.model import assets_dir

    p = assets_dir() / "franka_emika_panda" / "panda.xml"
    if not p.exists():
        raise FileNotFoundError(f"cannot find the vendored Panda model at {p}; reinstall impact-lfd")
    return p


def arm_joint_names(arm: str) -> list[str]:
    return [f"{arm}_{j}" for j in JOINTS]


def motor_names(arm: str) -> list[str]:
    return [f"{arm}_motor{i}" for i in range(1, 8)]


def plate_site(arm: str) -> str:
    return f"{arm}_plate"


def _torque_arm(params: DualPandaParams) -> mujoco.MjSpec:
    """One torque-controlled arm with a plate at the flange (no prefix)."""
    sc = params.scene
    spec = mujoco.MjSpec.from_file(str(panda_xml()))
    # the hand (and the fingers below it), the finger equality, the position actuators
    spec.delete(spec.body("hand"))
    for eq in list(spec.equalities):
        spec.delete(eq)
    for act in list(spec.actuators):
        spec.delete(act)
    for t in list(spec.tendons):
        spec.delete(t)
    for i, name in enumerate(JOINTS):
        j = spec.joint(name)
        j.damping = np.array([sc.joint_damping[i], 0.0, 0.0])
        j.armature = sc.armature
        lim = sc.torque_limit[i]
        spec.add_actuator(name=f"motor{i + 1}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[1.0] + [0.0] * 9,
                          biastype=mujoco.mjtBias.mjBIAS_NONE, ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                          ctrlrange=[-lim, lim], forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                          forcerange=[-lim, lim])
    # the plate: a thin box whose contact face is the plane z = thickness of its body frame
    h, th, m = sc.plate_half, sc.plate_thickness, sc.plate_mass
    plate = spec.body("link7").add_body(name="plate", pos=[0.0, 0.0, sc.flange_offset])
    ixx = m * (4 * h * h + th * th) / 12.0
    plate.mass = m
    plate.ipos = [0.0, 0.0, th / 2]
    plate.inertia = [ixx, ixx, m * 8 * h * h / 12.0]
    plate.explicitinertial = True
    plate.add_geom(name="plate", type=mujoco.mjtGeom.mjGEOM_BOX, size=[h, h, th / 2], pos=[0.0, 0.0, th / 2],
                   contype=0, conaffinity=0, rgba=[0.2, 0.5, 0.8, 1.0], group=1)
    plate.add_site(name="plate", pos=[0.0, 0.0, th], size=[0.01, 0.01, 0.01])
    return spec


def build_spec(params: DualPandaParams | None = None) -> mujoco.MjSpec:
    """The whole scene as an MjSpec (not compiled)."""
    p = params or DualPandaParams()
    sc, cp = p.scene, p.contact
    spec = mujoco.MjSpec()
    spec.modelname = "dual_panda"
    o = spec.option
    o.timestep = p.sim.dt / p.sim.mj_substeps
    o.gravity = [0.0, 0.0, -sc.g]
    o.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cp.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    o.impratio = cp.impratio
    o.integrator = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                    "euler": mujoco.mjtIntegrator.mjINT_EULER,
                    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                    "rk4": mujoco.mjtIntegrator.mjINT_RK4}[p.sim.integrator]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    wb = spec.worldbody
    wb.add_light(name="top", pos=[0.4, 0.0, 2.0], dir=[0, 0, -1])
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.05], contype=0, conaffinity=0,
                rgba=[0.8, 0.8, 0.8, 1.0])
    for name, cx, top, (hx, hy) in (("table", sc.box_x, sc.table_top, sc.table_half),
                                     ("shelf", sc.shelf_x + sc.shelf_half[0], sc.shelf_top, sc.shelf_half)):
        wb.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, top / 2], pos=[cx, 0.0, top / 2],
                    contype=0, conaffinity=0, rgba=[0.6, 0.45, 0.3, 1.0])
    half = sc.box_size / 2
    box = wb.add_body(name="box", pos=[sc.box_x, 0.0, sc.table_top + half])
    box.add_freejoint(name="box")
    box.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half] * 3, mass=sc.box_mass, contype=0,
                 conaffinity=0, rgba=[0.9, 0.6, 0.2, 1.0])
    box.add_site(name="box", size=[0.01, 0.01, 0.01])
    for a, y in zip(ARMS, (sc.base_y, -sc.base_y), strict=True):
        frame = wb.add_frame(pos=[sc.base_x, y, 0.0])
        spec.attach(_torque_arm(p), prefix=f"{a}_", frame=frame)
    # explicit contact pairs only
    friction = [cp.mu, cp.mu, 0.005, 0.0001, 0.0001]
    pairs = [(f"{a}_plate", "box") for a in ARMS] + [("table", "box"), ("shelf", "box"), ("floor", "box")]
    for g1, g2 in pairs:
        spec.add_pair(name=f"{g1}_{g2}", geomname1=g1, geomname2=g2, condim=cp.condim, friction=friction,
                      solref=list(cp.solref), solimp=list(cp.solimp) + [0.5, 2.0],
                      solreffriction=list(cp.solreffriction))
    return spec


def build_model(params: DualPandaParams | None = None) -> mujoco.MjModel:
    """The compiled scene."""
    return build_spec(params).compile()
