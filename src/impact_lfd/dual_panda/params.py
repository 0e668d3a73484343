"""Every number of the ``dual_panda`` task, in frozen, validated dataclasses (as :mod:`impact_lfd.params`).

The planar task's :class:`~impact_lfd.params.Params` is not touched: this task
has its own top-level :class:`DualPandaParams`. Frames: world z up; both arm
bases stand on the floor side by side at ``y = +-base_y``, facing +x; the box
sits on a table between the plates; the plates squeeze it along y.

Arm ``l`` is the one at ``y = +base_y`` (its plate presses towards -y), arm
``r`` the one at ``y = -base_y``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from impact_lfd.errors import ParameterError
from impact_lfd.params import _Validated

__all__ = ["SceneParams", "ContactParams", "PandaSimParams", "PandaControllerParams", "ScriptParams",
           "PandaLearnParams", "DualPandaParams", "PandaSweepParams", "ARMS"]

#: the two arms' name prefixes in the MuJoCo model, in the order of every per-arm array
ARMS = ("l", "r")


@dataclass(frozen=True)
class SceneParams(_Validated):
    """Geometry, masses and actuator limits of the dual-arm scene."""

    base_x: float = 0.0                 # x of both arm bases [m]
    base_y: float = 0.45                # |y| of the arm bases [m]
    #: motor limits of joints 1..7 [N m] (Panda datasheet: 87 on joints 1-4, 12 on 5-7)
    torque_limit: tuple[float, ...] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    #: viscous joint damping [N m s / rad] (the vendored position-servo model's 40 / 2 are replaced)
    joint_damping: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    armature: float = 0.1               # rotor inertia per joint [kg m^2] (the vendored model's value)
    plate_half: float = 0.06            # half side of the square plate [m] (12 x 12 cm)
    plate_thickness: float = 0.01       # [m]
    plate_mass: float = 0.4             # [kg]
    flange_offset: float = 0.107        # flange along link7's z, where the hand was [m]
    box_size: float = 0.3               # side of the cubic box [m]
    box_mass: float = 1.0               # [kg]
    #: x of the box centre on the table [m]; 0.38 (not the prototype's 0.45) so that the placed box,
    #: wholly on the shelf, stays within the arms' reach (at x 0.76 the IK fails; at 0.72 the plate
    #: Jacobian's smallest singular value is 0.08)
    box_x: float = 0.38
    table_top: float = 0.25             # [m]
    table_half: tuple[float, float] = (0.15, 0.16)   # half extents of the table top in x, y [m]
    shelf_top: float = 0.35             # [m]
    shelf_x: float = 0.55               # x of the shelf's near edge [m] (2 cm beyond the box on the table)
    shelf_half: tuple[float, float] = (0.2, 0.4)     # half extents of the shelf top in x, y [m]
    g: float = 9.81                     # [m/s^2]

    _positive = ("base_y", "plate_half", "plate_thickness", "plate_mass", "box_size", "box_mass", "table_top",
                 "shelf_top", "g", "table_half", "shelf_half", "torque_limit")
    _nonneg = ("joint_damping", "armature", "flange_offset")

    def validate(self) -> None:
        if len(self.torque_limit) != 7 or len(self.joint_damping) != 7:
            raise ParameterError("SceneParams: torque_limit and joint_damping need 7 values (joints 1..7)")
        if self.box_size / 2 >= self.base_y:
            raise ParameterError(f"SceneParams: the box (side {self.box_size} m) reaches the arm bases at "
                                 f"y = +-{self.base_y} m")


@dataclass(frozen=True)
class ContactParams(_Validated):
    """Contact model of the prototype: explicit pairs only (plate-box, box-table/shelf/floor)."""

    cone: str = "elliptic"              # with "pyramidal" and impratio 1 the held box creeps ~2.5 mm/s
    impratio: float = 100.0
    #: the normal dimension's time constant: 20 ms, softer than the prototype's 10 ms, so that a plate that
    #: meets the face tilted by a few tenths of a degree presses on a patch and not on one corner, about
    #: which the held box would turn (README "Dual-Panda contact"; issue 16)
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, float, float] = (0.9, 0.95, 0.001)
    #: solref of the contacts' frictional dimensions (MuJoCo's pair ``solreffriction``; (0, 0): solref's):
    #: 3 ms, because MuJoCo's friction rows damp the tangential velocity and have no position term, so a
    #: held box creeps at a rate that grows with this time constant (10 ms: ~2 mm over the task)
    solreffriction: tuple[float, float] = (0.003, 1.0)
    mu: float = 1.0                     # friction of every pair (the simulated truth)
    condim: int = 3

    _positive = ("impratio", "mu", "solref", "solimp")

    def validate(self) -> None:
        if self.cone not in ("elliptic", "pyramidal"):
            raise ParameterError(f"ContactParams.cone = {self.cone!r}; use 'elliptic' or 'pyramidal'")
        if self.condim not in (1, 3, 4, 6):
            raise ParameterError(f"ContactParams.condim = {self.condim!r}; use 1, 3, 4 or 6")


#: the contact and controller settings of the feasibility prototype, the defaults until issue 16's slip target
#: was met: one solref for every dimension of every pair (``solreffriction`` MuJoCo's (0, 0)), no cost on the
#: plates' moments. Records made before (``docs/results/dual_panda_previous.json`` and the contact variants
#: measured beside it) changed their ``--set`` parameters from these.
PROTOTYPE_SETTINGS = {"contact": {"solref": (0.01, 1.0), "solreffriction": (0.0, 0.0)},
                      "controller": {"w_moment": 0.0}}


@dataclass(frozen=True)
class PandaSimParams(_Validated):
    """Time stepping: a 1 kHz controller, MuJoCo substeps of 0.5 ms."""

    dt: float = 1e-3                    # control period [s]
    mj_substeps: int = 2                # MuJoCo steps per control period
    integrator: str = "implicitfast"

    _positive = ("dt", "mj_substeps")


@dataclass(frozen=True)
class PandaControllerParams(_Validated):
    """Gains, weights and limits of the free-motion, impact and lifting phases."""

    kp: float = 400.0                   # plate- and box-pose tasks [1/s^2]
    kd: float = 40.0                    # [1/s]
    w_pose: float = 1.0                 # weight of the 6-D pose tasks
    w_posture: float = 1e-3             # light posture term (the arms' 1-D null spaces)
    kp_posture: float = 25.0
    kd_posture: float = 10.0
    w_force: float = 1e-3               # normal-force task of lifting
    #: lifting: a cost pulling each plate's three moments towards 0 (0: none). Without it the Tikhonov term
    #: lets the QP use the plates' moments, internal to the grasp, to save joint torque: they sit at the
    #: wrench cone's centre-of-pressure and torsion limits, and a plate tips onto a corner when the real
    #: normal force dips below the commanded one after the grasp (issue 16)
    w_moment: float = 1e-3
    w_reg: float = 1e-7                 # Tikhonov term on every variable (keeps P positive definite)
    squeeze: float = 30.0               # impact-phase feedforward along the plate normal [N] (15 N rebounds)
    lambda_ref: float = 30.0            # lifting normal-force reference per plate [N]
    lambda_min: float = 12.0            # lifting normal-force minimum per plate [N]
    delta_st: float = 0.05              # ramp of the normal-force minimum after the grasp [s]
    mu_assumed: float = 0.6             # friction coefficient of the wrench cone
    cop_margin: float = 0.8             # centre of pressure within this fraction of the half-width
    torsion: float = 0.01               # |m_z| <= torsion * f_N [m]
    loop_kd: float = 20.0               # velocity correction of the kinematic loops [1/s]
    grasp_settle: float = 0.02          # both plates in contact and f_N >= lambda_min for this long [s]
    #: ... and both f_N <= this [N] (the impact transient is over). A choice, 2 lambda_ref: with only the
    #: lambda_min rule the impact phase of seed 3 ``disturbed`` (plate l hits 36 ms before r) ended 20 ms after
    #: r's impact while r still rebounded at 117 N; the lifting QP then squeezed a separating contact and
    #: plate l let go for 4 ms (issue 16)
    grasp_force_max: float = 60.0
    contact_force_min: float = 1.0      # a plate is "in contact" above this normal force [N]
    torque_rate: float = 1000.0         # |d tau / dt| limit [N m / s] (1 N m per ms, the Panda's)
    torque_rate_on: bool = True
    qp_solver: str = "daqp"
    # placing: the "placed" rule (PandaModeTracker) -- the shelf carries the box on both bottom edges
    place_settle: float = 0.02          # both edges loaded and the shelf force above the fraction for this long [s]
    place_force_frac: float = 0.5       # the shelf's normal force must reach this fraction of the box weight
    squeeze_place: float = 30.0         # shelf-impact feedforward along the plate normal [N] (no box weight)
    release_gap: float = 0.05           # placed: the plates back off this far along their normals [m]
    t_release: float = 0.3              # over this time (quintic) [s]

    _positive = ("kp", "kd", "w_pose", "w_force", "w_reg", "lambda_min", "delta_st", "mu_assumed", "cop_margin",
                 "torque_rate", "grasp_settle", "grasp_force_max", "place_settle", "place_force_frac", "release_gap",
                 "t_release")
    _nonneg = ("w_posture", "kp_posture", "kd_posture", "squeeze", "lambda_ref", "torsion", "loop_kd",
               "contact_force_min", "w_moment")


@dataclass(frozen=True)
class ScriptParams(_Validated):
    """The scripted task: quintic plate approach, impact, box lift, transport over the shelf, lowering.

    The box reference after the grasp is one quintic spline through via points
    (section 4-4, App. C): the grasp pose, ``lift`` above it (at rest), over
    the shelf at ``place_x`` with its bottom ``clearance`` above the shelf top
    (at rest), and ``place_inset`` below the shelf top, reached at
    ``v_place`` downwards (so that the box hits the shelf at speed, as the
    plates hit the box).
    """

    gap: float = 0.05                   # plate-to-face distance at the start [m]
    inset: float = 0.02                 # the approach reference ends this far inside the face [m]
    v_impact: float = 0.45              # approach reference speed at its end [m/s]
    t_approach: float = 0.3             # duration of the approach quintic [s]
    plate_z: float = 0.0                # plate centre height above the box centre [m]
    lift: float = 0.16                  # box lift height [m]
    t_lift: float = 0.6                 # duration of the lift segment [s]
    t_hold: float = 0.3                 # hold after the lift when not placing (lift-only runs) [s]
    t_settle: float = 0.05              # settle before the approach [s]
    place: bool = True                  # False: the lift-only task of the first slice (lift, then hold)
    place_x: float = 0.72               # x of the box centre when placed [m] (wholly on the shelf: 2 cm margin)
    clearance: float = 0.03             # box bottom above the shelf top at the end of the transport [m]
    #: duration of the transport segment [s]. A choice: 1.4 s (peak box speed 0.45 m/s), not 0.7 s (0.9 m/s):
    #: above about 0.5 m/s the held box vibrates between the plates at 150-250 Hz and the plates walk ~3 mm
    #: down its faces (issue 16: slip 3.4 mm at 0.7 s, 2.6 at 1.0 s, 1.9 at 1.4 s in the scripted task)
    t_transport: float = 1.4
    t_lower: float = 0.3                # duration of the lowering segment [s]
    v_place: float = 0.1                # downward speed of the lowering reference at its end [m/s]
    place_inset: float = 0.01           # the lowering reference ends this far below the shelf top [m]
    t_end_hold: float = 0.2             # after the release, before the run ends [s]

    # demonstration noise (Appendix C style): approach speed, timing, lift and place via points (1 sigma)
    v_impact_std: float = 0.05          # [m/s]
    t_approach_std: float = 0.02        # [s]
    lift_std: float = 0.01              # [m]
    place_x_std: float = 0.004          # [m]
    v_place_std: float = 0.02           # [m/s]
    t_transport_std: float = 0.03       # [s]

    _positive = ("gap", "v_impact", "t_approach", "t_lift", "t_transport", "t_lower", "v_place")
    _nonneg = ("inset", "lift", "t_hold", "t_settle", "v_impact_std", "t_approach_std", "lift_std", "clearance",
               "place_inset", "t_end_hold", "place_x_std", "v_place_std", "t_transport_std")


@dataclass(frozen=True)
class PandaLearnParams(_Validated):
    """Demonstrations and the per-mode ProMPs in task space."""

    n_demos: int = 5
    Z_free: int = 20                    # basis functions of the free-motion ProMP
    Z_lift: int = 30                    # basis functions of the lifting ProMP
    Z_classical: int = 60               # basis functions of the time-indexed (classical) ProMP
    margin: float = 0.1                 # extension beyond the demonstrations' impact / grasp times [s]

    _positive = ("n_demos", "Z_free", "Z_lift", "Z_classical", "margin")


@dataclass(frozen=True)
class DualPandaParams(_Validated):
    """All parameters of the ``dual_panda`` task."""

    scene: SceneParams = field(default_factory=SceneParams)
    contact: ContactParams = field(default_factory=ContactParams)
    sim: PandaSimParams = field(default_factory=PandaSimParams)
    controller: PandaControllerParams = field(default_factory=PandaControllerParams)
    script: ScriptParams = field(default_factory=ScriptParams)
    learn: PandaLearnParams = field(default_factory=PandaLearnParams)

    def validate(self) -> None:
        sc, sp = self.scene, self.script
        h = self.sim.dt / self.sim.mj_substeps
        for name in ("solref", "solreffriction"):
            tc = getattr(self.contact, name)[0]
            if 0 < tc < 2 * h:
                # MuJoCo would clamp it to 2 timesteps without a word (its refsafe flag)
                raise ParameterError(f"ContactParams.{name} time constant {tc:g} s is below twice MuJoCo's "
                                     f"timestep ({2 * h:g} s = 2 sim.dt / sim.mj_substeps), where MuJoCo clamps it; "
                                     "give at least that, or raise sim.mj_substeps")
        if sp.place and not (sc.shelf_x < sp.place_x - sc.box_size / 2
                             and sp.place_x + sc.box_size / 2 < sc.shelf_x + 2 * sc.shelf_half[0]):
            raise ParameterError(f"ScriptParams.place_x = {sp.place_x} m puts the box (side {sc.box_size} m) "
                                 f"partly off the shelf (x {sc.shelf_x} to {sc.shelf_x + 2 * sc.shelf_half[0]} m)")


@dataclass(frozen=True)
class PandaSweepParams(_Validated):
    """The ranges of the ``dual_panda`` perturbation space that no scenario of this task sets.

    The other ranges are the scenarios' magnitudes (:mod:`impact_lfd.dual_panda.perturbations`): the
    plate offsets of ``offset``, the timing shifts of ``impact_timing_early`` / ``impact_timing_late``, the
    push of ``disturbed`` and the pitching torque of ``corners_reversed``, each +- (not a field of
    :class:`DualPandaParams`: a learned model's parameters do not hold it).
    """

    box_dx_mm: float = 10.0             # initial box x offset on the table, +- [mm] (the planar default space's)
    friction_pct: float = 20.0          # friction change of every contact pair, +- [%] (the planar default's)

    _positive = ("box_dx_mm", "friction_pct")
