"""Parameters: the one place where the thesis's numbers live.

Every dataclass here is frozen and validated on construction. Nothing else in
the package repeats these numbers; everything refers to a :class:`Params`.

* :class:`ModelParams` -- Appendix B, Table B-1 (masses, box, contact, shelf).
* :class:`Departures` -- the documented, selectable departures from the thesis
  model that restore its behaviour (see README, "Departures").
* :class:`SimParams` -- control period, MuJoCo and ODE integrator settings.
* :class:`ControllerParams` -- QP gains and weights (section 4-6).
* :class:`ProMPParams` -- Appendix D hyper-parameters, extension instants
  (figs. 4-7, 4-8).
* :class:`DemoParams` -- quintic via points and noise (Appendix C).
* :class:`DetectorParams` -- kinematic impact detectors and sensor noise (beyond the thesis).
* :class:`ConditioningParams` -- generalization by ProMP conditioning (beyond the thesis).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from impact_lfd.errors import ParameterError

#: the choices of ``Departures.loop_point``
LOOP_POINTS = ("grasp", "current")
#: how the momentum observer takes the slide damping's impulse (DetectorParams.observer_damping_impulse)
DAMPING_IMPULSES = ("auto", "position", "velocity")
#: what a learned observer threshold optimises (DetectorParams.observer_learn)
OBSERVER_OBJECTIVES = ("events", "samples")

# --------------------------------------------------------------------------
# validation helpers


def _check(cls_name: str, name: str, value: Any, *, positive: bool = False,
           nonneg: bool = False, finite: bool = True) -> None:
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        v = float(value)
        if finite and not math.isfinite(v):
            raise ParameterError(f"{cls_name}.{name} = {value!r} is not finite; give a real number")
        if positive and not v > 0:
            raise ParameterError(f"{cls_name}.{name} = {value!r} must be > 0")
        if nonneg and not v >= 0:
            raise ParameterError(f"{cls_name}.{name} = {value!r} must be >= 0")
    elif isinstance(value, tuple):
        for i, x in enumerate(value):
            _check(cls_name, f"{name}[{i}]", x, positive=positive, nonneg=nonneg, finite=finite)


class _Validated:
    """Mixin: `_positive` / `_nonneg` name the fields checked in __post_init__."""

    _positive: tuple[str, ...] = ()
    _nonneg: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                continue
            _check(name, f.name, v, positive=f.name in self._positive,
                   nonneg=f.name in self._nonneg)
        self.validate()

    def validate(self) -> None:  # extra cross-field checks
        pass

    def replace(self, **changes: Any):
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


# --------------------------------------------------------------------------
# Appendix B


@dataclass(frozen=True)
class ModelParams(_Validated):
    """Appendix B, Table B-1, plus the two geometric values MuJoCo needs.

    Units: kg, m, N/m, N s/m. The thesis's y axis is MuJoCo's z axis.
    """

    m_1: float = 1.0          # mass of end effector 1 (left) [kg]
    m_2: float = 1.0          # mass of end effector 2 (right) [kg]
    m_b: float = 1.0          # mass of the box [kg]
    h_b: float = 0.1          # height of the box [m]
    w_b: float = 0.1          # width of the box [m]
    k_ccm: float = 1e5        # stiffness of the exponential contact model (2-35) [N/m]
    c_ccm: float = 20.0       # damping coefficient of (2-35) [N s/m]
    n_ccm: float = 1.0        # exponent n of (2-35)
    mu_w: float = 0.7         # friction coefficient of (2-36)
    k_w: float = 100.0        # slope of (2-36) at zero velocity [s/m]
    x_shelf: float = 0.7      # x of the shelf's left edge [m]
    y_shelf: float = 1.0      # height of the shelf top [m]
    g: float = 9.81           # gravity [m/s^2], g = [0, -g]
    # Not in Table B-1: the planar model has no depth; MuJoCo needs one.
    d_b: float = 0.1          # depth of the box along MuJoCo's y [m] (MuJoCo only)
    ee_radius: float = 0.01   # radius of the end-effector sphere geom [m] (MuJoCo only)

    _positive = ("m_1", "m_2", "m_b", "h_b", "w_b", "k_ccm", "n_ccm", "k_w",
                 "y_shelf", "g", "d_b", "ee_radius")
    _nonneg = ("c_ccm", "mu_w")

    @property
    def I_b(self) -> float:
        """Box inertia about its CG [kg m^2].

        Table B-1 writes 1/12 (w_b^2 + h_b^2), which is m_b/12 (w_b^2 + h_b^2)
        for its m_b = 1 kg; the mass factor is kept so that a changed m_b is
        physically consistent.
        """
        return self.m_b * (self.w_b**2 + self.h_b**2) / 12.0


@dataclass(frozen=True)
class Departures(_Validated):
    """Departures from the thesis model, all zero in the as-written variant.

    The thesis's contact law is nearly elastic (restitution 0.9999), has no
    joint damping and uses acceleration-level kinematic loops; as written the
    closed loop does not settle (README, "Departures", gives the numbers).

    Attributes:
        ee_joint_damping: viscous damping on the end-effector slides [N s/m];
            the QPs compensate for it.
        ground_damping: extra linear damping D of each box-corner contact with
            the floor or shelf [N s/m], f = f_ccm + D * ddelta (clipped >= 0).
        loop_baumgarte_kd: Baumgarte velocity gain on the kinematic loops (4-19)
            [1/s]: (J1 - J2) qdd + (J1dot - J2dot) qd = -Kd (J1 - J2) qd.
        loop_point: the box-fixed point each kinematic loop (4-19) and the contact
            Jacobian (4-20) use: ``"grasp"`` -- the end effector's location on the
            box when the lifting mode starts, as section 4-3-3 writes it ("the
            location of the end effectors and their initial location on the
            box"); ``"current"`` -- the box-fixed point that coincides with the
            end effector at each step.
    """

    name: str = "as_written"
    ee_joint_damping: float = 0.0
    ground_damping: float = 0.0
    loop_baumgarte_kd: float = 0.0
    loop_point: str = "grasp"

    _nonneg = ("ee_joint_damping", "ground_damping", "loop_baumgarte_kd")

    def validate(self) -> None:
        if self.loop_point not in LOOP_POINTS:
            raise ParameterError(f"Departures.loop_point = {self.loop_point!r}; use one of {', '.join(LOOP_POINTS)}")

    @classmethod
    def as_written(cls) -> Departures:
        return cls()

    @classmethod
    def stabilized(cls) -> Departures:
        """The smallest departures that give 100 % success over seeds 0-19 (demonstrations and RS in every
        scenario) and keep the lifting normal force above lambda_N^min after the ramp, with the thesis's
        extension instants: ``impact-lfd ablate`` and the README's table.

        End-effector damping below 100 N s/m lengthens the first impact phase past the thesis's mode-0
        domain (t_fw = 0.5 s); without corner damping the second impact phase runs past its mode-1
        domain (2.0 s) in 2 of 120 RS runs. The Baumgarte term of the loops is not needed for success, but
        without it the grip force rings below lambda_N^min just after the ramp (fig. 4-13 keeps it above):
        25 1/s is the smallest value on the ablation's grid that keeps every run above the bound
        (the ablation table's normal-force column); 0, as written, stays selectable (``--set
        departures.loop_baumgarte_kd=0``). It also lowers the demonstrations' normal-force fit residual
        and leaves the end effectors' slip along the box side unchanged (``scripts/baumgarte_residual.py``,
        ``docs/results/baumgarte.json``). The kinematic
        loops use the end effector's location on the box at the grasp, as written (4-19); the current point
        passes as well and is no departure.
        """
        return cls(name="stabilized", ee_joint_damping=100.0, ground_damping=10.0, loop_baumgarte_kd=25.0)


@dataclass(frozen=True)
class SimParams(_Validated):
    """Time stepping of both plants.

    Attributes:
        dt: control period; u is held constant over it [s].
        mj_substeps: MuJoCo physics steps per control period.
        mj_integrator: MuJoCo integrator name.
        impratio: MuJoCo frictional-to-normal impedance ratio (elliptic cone).
        mj_friction_ref_force: normal force [N] at which MuJoCo's viscous
            friction regularisation matches the slope of (2-36) (model.friction_damping).
        mj_damping_ref_speed: impact speed [m/s] at which the linear damping of the
            MuJoCo contacts dissipates what the Hunt-Crossley term of (2-35) dissipates
            in one impact (model.equivalent_linear_damping; the demonstrated impact
            speeds are about this).
        ode_method / ode_rtol / ode_atol: scipy ``solve_ivp`` settings of the
            ODE plant (stiff implicit integrator, analogue of ``ode15s``).
        ode_max_step: largest ODE step [s], so no contact onset is skipped.
        settle_time: how long a rollout runs on after ``placed`` [s], holding
            the impact-phase feedforward, before the success check.
        workspace_limit: a rollout in which any coordinate x, y of the box or
            an end effector leaves [-limit, limit] is stopped as diverged [m]
            (the scene spans about 1 m; not a thesis value).
    """

    dt: float = 1e-3
    mj_substeps: int = 4
    mj_integrator: str = "implicitfast"
    impratio: float = 1e4
    mj_friction_ref_force: float = 20.0
    mj_damping_ref_speed: float = 0.5
    ode_method: str = "Radau"
    ode_rtol: float = 1e-6
    ode_atol: float = 1e-9
    ode_max_step: float = 2.5e-4
    settle_time: float = 0.1
    workspace_limit: float = 5.0

    _positive = ("dt", "mj_substeps", "impratio", "mj_friction_ref_force", "mj_damping_ref_speed", "ode_rtol",
                 "ode_atol",
                 "ode_max_step", "settle_time", "workspace_limit")

    def validate(self) -> None:
        if self.mj_integrator not in ("Euler", "implicitfast", "implicit", "RK4"):
            raise ParameterError(f"SimParams.mj_integrator = {self.mj_integrator!r}; "
                                 "use Euler, implicitfast, implicit or RK4")
        if self.ode_method not in ("Radau", "BDF", "LSODA"):
            raise ParameterError(f"SimParams.ode_method = {self.ode_method!r}; use Radau, BDF or LSODA")


#: choices of ControllerParams.ref_acceleration
REF_ACCELERATIONS = ("zero", "promp")


@dataclass(frozen=True)
class ControllerParams(_Validated):
    """QP controller settings (sections 4-3, 4-6).

    Attributes:
        kp, kd: task gains k_m^p [1/s^2], k_m^d [1/s] (4-30), equal for every task.
        w_pos: weight of each position/orientation task.
        w_force: weight w_z^force of each normal-force task (4-17).
        lambda_N_min: lower bound on the normal forces (4-22) [N].
        delta_st: duration of the smooth step f_N^step (4-23) [s].
        delta_im: delay Delta_im closing an impact phase (4-26, 4-28) [s].
        w_reg: tiny Tikhonov weight on all QP variables, so each QP is strictly
            convex (not in the thesis; measured: accelerations change by < 1e-6
            relative, u and lambda by about w_reg / w_force = 1e-5 relative).
        qp_solver: QP solver (``impact_lfd.control.solvers.solver_names``).
        ref_acceleration: the reference acceleration gdd_ref of (3-18) when tracking a learned
            reference: ``"zero"`` as the thesis's execution law (4-30), or ``"promp"``, the analytic
            second derivative of the ProMP mean (beyond the thesis).
    """

    kp: float = 900.0
    kd: float = 60.0
    w_pos: float = 1.0
    w_force: float = 1e-3
    lambda_N_min: float = 15.0
    delta_st: float = 0.05
    delta_im: float = 0.02
    w_reg: float = 1e-8
    qp_solver: str = "piqp"
    ref_acceleration: str = "zero"

    _positive = ("kp", "kd", "w_pos", "w_force", "delta_st", "delta_im")
    _nonneg = ("lambda_N_min", "w_reg")

    def validate(self) -> None:
        if self.ref_acceleration not in REF_ACCELERATIONS:
            raise ParameterError(f"ControllerParams.ref_acceleration = {self.ref_acceleration!r}; use one of "
                                 f"{', '.join(REF_ACCELERATIONS)}")


@dataclass(frozen=True)
class ProMPParams(_Validated):
    """Appendix D hyper-parameters and the extension instants (figs. 4-7, 4-8).

    Attributes:
        Z: number of RBFs per mode (Z = 50 in mode 0, Z = 200 in mode 1).
        h: RBF width (2-7) [s^2].
        lambda_reg: ridge parameter of (2-8).
        t_bw, t_fw: per mode, instants t_i^bw, t_i^fw the data is extended to [s].
    """

    Z: tuple[int, int] = (50, 200)
    h: float = 1e-4
    lambda_reg: float = 0.0
    t_bw: tuple[float, float] = (-0.2, 0.0)
    t_fw: tuple[float, float] = (0.5, 2.0)

    _positive = ("h",)
    _nonneg = ("lambda_reg",)

    def validate(self) -> None:
        for i in range(2):
            if int(self.Z[i]) < 1:
                raise ParameterError(f"ProMPParams.Z[{i}] = {self.Z[i]} must be >= 1")
            if not self.t_bw[i] < self.t_fw[i]:
                raise ParameterError(f"ProMPParams: t_bw[{i}] = {self.t_bw[i]} must be < "
                                     f"t_fw[{i}] = {self.t_fw[i]}")


@dataclass(frozen=True)
class DemoParams(_Validated):
    """Demonstration references: quintic via points and their noise (sec. 4-4, App. C).

    The thesis gives the structure (one quintic per end-effector coordinate in
    mode 0, four sequential quintics for x_b, y_b, theta_b in mode 1, noise on
    the initial positions, the final end-effector velocities, the 3rd and 5th
    via points of x_b and y_b and the 4th and 5th of theta_b with a Bernoulli
    sign) but not the numbers; these are chosen so the task is physically
    sensible for Table B-1 (1 kg box, w = h = 0.1 m, shelf edge x = 0.7 m,
    top y = 1.0 m, mu = 0.7, lambda_N^min = 15 N). Units: m, s, rad, N.

    Mode 0 (end effectors in free motion, times from t = 0):
        The box rests at x_b(0) = 0.40 (its right side 0.25 m left of the shelf
        edge, so end effector 2 never passes under the shelf). The end
        effectors start 0.15 m from the box sides and 5 cm above the box
        centre, at rest, and move in ``ee_t_end`` = 0.40 s to a point
        ``ee_inset`` = 15 mm inside the NOMINAL box sides at mid-height, with a
        final inward speed of 0.4 m/s (zero acceleration; peak reference
        acceleration ~4 m/s^2). Contact therefore happens ~35 ms before the
        reference ends, at t ~ 0.36 s and ~0.43 m/s. The noise on x_b(0)
        (std 5 mm) moves one side towards and the other away from its end
        effector (5 mm is ~12 ms at 0.4 m/s), so the two contacts come in
        either order (~50/50), on average ~20 ms apart. Initial end-effector
        noise (5 mm) and final-speed noise (0.15 m/s, x only: the vertical
        final velocity stays 0 so the contact point stays at mid-height) add
        spread. (Measured on MuJoCo, seeds 0-19: with 0.05 m/s the first
        contacts of a set of 5 spread by only 6-9 ms in 4 of 20 sets, with
        0.15 m/s by 18-73 ms in every set; first contacts 0.29-0.37 s.)

    Mode 1 (lifting, times tau relative to t_1^0 = grasp_complete ~ 0.4 s):
        Via point 1 is the measured box state (p, v, a). Via points 2..5
        (values, with velocity and acceleration in brackets):

        ==  ====  ==================  ===================  ========  =====================
        vp  tau   x_b (v, a)          y_b (v, a)           theta_b   why
        ==  ====  ==================  ===================  ========  =====================
        2   0.45  0.40  (0.04, 0.6)   0.355 (1.5, 4.0)     0         climb, x nearly still
        3   0.85  0.525 (0.61, 1.0)   0.975 (1.0, -4.0)    0         braking the climb
        4   1.15  0.77  (0.69, -3.3)  1.095 (-0.19, -3.9)  -+0.02    over the shelf, tilt
        5   1.40  0.85  (0, 0)        1.035 (-0.2, 0)      -+0.02    15 mm into the shelf
        ==  ====  ==================  ===================  ========  =====================

        The numbers come from minimising the peak box accelerations (plus a
        little jerk) under a shelf-edge clearance constraint, then rounding:
        the climb is as fast as |a_y| ~ 4 m/s^2 allows (quintics cannot do
        better than ~5.8 D / T^2 rest to rest; the accelerations prescribed
        at via points 2-4 give a near trapezoidal profile), x_b is held back
        until y_b is high and crosses with v_x ~ 0.7 m/s. Nominally the right
        bottom corner passes x = 0.7 at tau ~ 1.0 s with the bottom 33 mm above
        the shelf top (>= 24 mm over 1000 noisy draws). The final x_b = 0.85
        leaves the box's left side 0.1 m right of the edge. The final
        y_b = y_shelf + h/2 - 4 mm, reached going down at 0.1 m/s, makes the
        shelf impact happen at non-zero speed ~40 ms before the reference ends
        (t ~ 1.75 s for a grasp at 0.4 s; the lift is over before 2 s), and the
        first-order hold after the end keeps pushing down if it comes late.
        (Measured: with 4 mm / 0.1 m/s the input held after the shelf contact
        (C-4) pressed the box down with only ~5 N, the corners chattered and
        ``placed`` never came in 2 of 2 demonstrations; with 15 mm / 0.2 m/s,
        20 of 20 demonstrations of seeds 0-3 were placed.)
        The tilt of -+0.02 rad lowers one bottom corner by w sin(0.02) = 2 mm,
        i.e. ~20 ms at 0.1 m/s: the corners land near-simultaneously (<= 31 ms
        apart), the right one (p_4) first when theta_b < 0 (probability 0.8,
        fig. C-4). Peak box reference accelerations: |a_x| 3.4, |a_y| 4.2 m/s^2,
        |a_theta| 1.3 rad/s^2 nominally; <= 5.2, 5.2 m/s^2 and 2.3 rad/s^2 with
        noise. Holding the box then needs lambda_N >= m (g + a) / (2 mu)
        <= 10.7 N < lambda_N^min = 15 N < force_ref = 25 N.

        Noise (std): x_b via point 3: 5 mm, via point 5: 7.5 mm (final place);
        y_b via point 3: 5 mm (height of the climb), via point 5: 1 mm (keeps
        the target below the shelf top); theta_b via points 4 and 5: 0.005 rad
        (four standard deviations below 0.02, so the sign is the Bernoulli
        draw's). Larger noise on via point 3 eats the edge clearance and
        pushes the peak accelerations above ~6 m/s^2.

        Force reference: a quintic ramp (zero slope at both ends) from the
        start value to 25 N in 0.1 s, then constant; 25 N > lambda_N^min = 15 N
        leaves margin for the friction cone at the peak accelerations.

    Attributes:
        n_demos: number of demonstrations D (section 4-4: five).
        duration: longest rollout [s]; the lift ends by ~1.8 s.
        box_x0, box_x0_std: nominal initial box x_b(0) and its noise std [m].
        ee_q0, ee_q0_std: nominal initial [x_1, y_1, x_2, y_2] and noise std [m].
        ee_t_end: end time of the mode-0 quintic [s].
        ee_inset: depth of the final mode-0 via point inside the nominal box
            sides [m] (x_1 = x_b - w/2 + inset, x_2 = x_b + w/2 - inset).
        ee_y_final: height of the final end-effector via point above the box
            centre h_b/2 [m].
        ee_vf, ee_vf_std: final velocities of [x_1, y_1, x_2, y_2] and noise
            std [m/s]; x_1 inwards is +, x_2 inwards is -.
        lift_tau: mode-1 via-point times relative to grasp_complete, (5,),
            first 0 (the measured state) [s].
        lift_x, lift_vx, lift_ax, lift_x_std: via points 2..5 of x_b: value,
            velocity, acceleration, noise std on the value, (4,) each.
        lift_y, lift_vy, lift_ay, lift_y_std: the same for y_b.
        lift_theta, lift_vtheta, lift_atheta, lift_theta_std: the same for
            theta_b [rad]; the signed ones hold magnitudes.
        lift_theta_signed: which theta via points 2..5 get the Bernoulli sign.
        p_theta_negative: probability that the sign is negative (App. C: 0.8).
        force_ref: constant normal-force reference lambda_N1 = lambda_N2 after
            the ramp [N], equal between demonstrations (fig. C-5).
        force_ramp_time: duration of the quintic force ramp from its start
            value (default 0) to ``force_ref`` [s].
    """

    n_demos: int = 5
    duration: float = 2.5
    # ---- initial state
    box_x0: float = 0.40
    box_x0_std: float = 0.005
    ee_q0: tuple[float, ...] = (0.20, 0.10, 0.60, 0.10)
    ee_q0_std: tuple[float, ...] = (0.005, 0.005, 0.005, 0.005)
    # ---- mode 0
    ee_t_end: float = 0.40
    ee_inset: float = 0.015
    ee_y_final: float = 0.0
    ee_vf: tuple[float, ...] = (0.4, 0.0, -0.4, 0.0)
    ee_vf_std: tuple[float, ...] = (0.15, 0.0, 0.15, 0.0)
    # ---- mode 1 (via points 2..5; via point 1 is measured)
    lift_tau: tuple[float, ...] = (0.0, 0.45, 0.85, 1.15, 1.40)
    lift_x: tuple[float, ...] = (0.40, 0.525, 0.77, 0.85)
    lift_vx: tuple[float, ...] = (0.04, 0.61, 0.69, 0.0)
    lift_ax: tuple[float, ...] = (0.6, 1.0, -3.3, 0.0)
    lift_x_std: tuple[float, ...] = (0.0, 0.005, 0.0, 0.0075)
    lift_y: tuple[float, ...] = (0.355, 0.975, 1.095, 1.035)
    lift_vy: tuple[float, ...] = (1.5, 1.0, -0.19, -0.2)
    lift_ay: tuple[float, ...] = (4.0, -4.0, -3.9, 0.0)
    lift_y_std: tuple[float, ...] = (0.0, 0.005, 0.0, 0.001)
    lift_theta: tuple[float, ...] = (0.0, 0.0, 0.02, 0.02)
    lift_vtheta: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    lift_atheta: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    lift_theta_std: tuple[float, ...] = (0.0, 0.0, 0.005, 0.005)
    lift_theta_signed: tuple[bool, ...] = (False, False, True, True)
    p_theta_negative: float = 0.8
    # ---- normal-force reference (mode 1)
    force_ref: float = 25.0
    force_ramp_time: float = 0.1

    _positive = ("n_demos", "duration", "ee_t_end", "force_ramp_time")
    _nonneg = ("box_x0_std", "ee_q0_std", "ee_vf_std", "lift_x_std", "lift_y_std", "lift_theta_std",
               "ee_inset", "force_ref", "lift_tau")

    def validate(self) -> None:
        n = "DemoParams"
        if int(self.n_demos) != self.n_demos:
            raise ParameterError(f"{n}.n_demos = {self.n_demos!r} must be an integer")
        for name in ("ee_q0", "ee_q0_std", "ee_vf", "ee_vf_std"):
            if len(getattr(self, name)) != 4:
                raise ParameterError(f"{n}.{name} has {len(getattr(self, name))} entries; give 4 "
                                     "([x_1, y_1, x_2, y_2])")
        for name in ("lift_x", "lift_vx", "lift_ax", "lift_x_std", "lift_y", "lift_vy", "lift_ay",
                     "lift_y_std", "lift_theta", "lift_vtheta", "lift_atheta", "lift_theta_std",
                     "lift_theta_signed"):
            if len(getattr(self, name)) != 4:
                raise ParameterError(f"{n}.{name} has {len(getattr(self, name))} entries; give 4 "
                                     "(via points 2..5; via point 1 is the measured state)")
        tau = self.lift_tau
        if len(tau) != 5 or tau[0] != 0.0 or not all(b > a for a, b in zip(tau, tau[1:], strict=False)):
            raise ParameterError(f"{n}.lift_tau = {tau!r}: give 5 strictly increasing times starting at 0.0")
        if not 0.0 <= self.p_theta_negative <= 1.0:
            raise ParameterError(f"{n}.p_theta_negative = {self.p_theta_negative!r} must be in [0, 1]")
        if not self.ee_q0[0] < self.box_x0 < self.ee_q0[2]:
            raise ParameterError(f"{n}: end effector 1 must start left and 2 right of the box: "
                                 f"x_1(0) = {self.ee_q0[0]}, x_b(0) = {self.box_x0}, "
                                 f"x_2(0) = {self.ee_q0[2]}")
        if not (self.ee_vf[0] > 0 and self.ee_vf[2] < 0):
            raise ParameterError(f"{n}.ee_vf = {self.ee_vf!r}: the final x velocities must point into the "
                                 "box (x_1 > 0, x_2 < 0) so that contact happens at non-zero speed")
        if not self.duration > self.ee_t_end:
            raise ParameterError(f"{n}.duration = {self.duration} must exceed ee_t_end = {self.ee_t_end}")


@dataclass(frozen=True)
class DetectorParams(_Validated):
    """Kinematic impact detectors (beyond the thesis: sections 3-1-1 and 5-2-1 leave detection open).

    The detectors of :mod:`impact_lfd.detectors` see what a robot measures: the
    end-effector positions and velocities, the commanded input and the box pose
    and twist from a camera, sampled at ``SimParams.dt``. They never read the
    simulator's contacts.

    Attributes:
        observer_gain: gain K of the generalized-momentum observer [1/s]; its
            residual is a first-order filter (time constant 1/K) of the external
            force on each end effector and on the box. Without sensor noise the
            default (1e12 1/s, a = 1 - 1e-9) is the one-step residual, the period's
            mean force: each estimate keeps 1 - a of the one before, 0.1 uN of a
            100 N grasp, under the open-contact floor. (The earlier 1e6 1/s kept
            1/1001: 78 mN of a 78 N push leaked into the next period, above the
            thresholds learned from the demonstrations; a filter lags the end of a
            micro impact by ~1.5 ms per 1000 1/s, measured.)
        observer_gain_noisy: the gain used when the sensors are noisy
            (``sensor_noise_vel`` > 0) [1/s]: chosen on held-out seeds (100..119)
            with ``detect-eval``'s noise by ``scripts/observer_gain.py``
            (``docs/results/observer_gain.json``); a lower gain averages the noise
            but lags through the bounces that end an impact phase.
        observer_damping_impulse: how the observer takes the slide damping's
            impulse D int qd dt over a period: ``"position"`` -- D (q[n] - q[n-1]),
            exact; ``"velocity"`` -- the trapezoidal rule D dt (qd[n-1] + qd[n]) / 2;
            ``"auto"`` -- position unless the positions are noisy
            (``sensor_noise_pos`` > 0: the difference of two noisy positions costs
            D sqrt(2) sigma_p / dt of force noise).
        observer_contact_depth: where along a contact's overlap the observer's
            model puts its force, as a fraction of the overlap (0: the surface, 1:
            the full depth): 0.5 is MuJoCo's contact point, the middle of the
            overlap between the geoms (the detectors run on MuJoCo); 1 is the
            thesis's model (4-1) and the ``ode`` plant, which apply an end
            effector's force at its point q_j and a corner's at the corner. The
            overlaps are the indentations (4-6, 4-7, 4-9, 4-10) of the measured
            poses; the moment arms of the friction forces depend on them (a 0.4 mm
            overlap under a 40 N friction force is a 0.008 N m couple).
        ee_force_threshold: estimated normal push on an end effector above which it
            is in contact [N], when the thresholds are not learned from demonstrations
            (:func:`impact_lfd.detectors.learn_observer_thresholds`, which
            ``detect-eval`` uses).
        shelf_force_threshold: the same for the normal force of a box corner over
            the shelf [N].
        noise_sigmas: with sensor noise, these two fixed thresholds are raised by
            this many standard deviations of the residual's noise (the robot knows
            its sensors' noise); learned thresholds see the noise in the
            demonstrations instead.
        hold_sigmas: with sensor noise and the fixed thresholds, a contact that is
            on stays on while its estimate exceeds the fixed threshold raised by
            this many standard deviations only (at most ``noise_sigmas``; learned
            thresholds have no such hold): chosen on held-out seeds by
            ``scripts/observer_gain.py`` (``docs/results/observer_gain.json``,
            ``"hold"``).
        observer_floor_margin: a learned observer threshold is at least this
            times the largest estimate the demonstrations show where the contact is
            known to be open (free motion, lifting over the shelf).
        observer_learn: what a learned observer threshold optimises
            (:func:`impact_lfd.detectors.learn_observer_thresholds`): ``"events"`` --
            the agreement of the observer's events with the demonstrations' labelled
            events; ``"samples"`` -- the classification of the impact phases'
            samples as in contact or not (the objective before; kept for comparison).
        observer_learn_candidates: how many thresholds, spaced geometrically from
            the floor to the largest estimate, the ``"events"`` objective tries.
        observer_learn_slack: the ``"events"`` objective takes every threshold whose
            summed timing error is within this many samples per demonstration of
            the least as equally good, and chooses the middle of the widest run of
            them (the demonstrations' events lie on the sampling grid: a sample of
            difference is not evidence).
        observer_learn_pad: the impact-phase samples a learned observer threshold
            classifies (``observer_learn = "samples"``) run from this before the
            phase's first contact to this after its end event [s].
        jerk_margin: the jerk bound is the largest jerk of the demonstrations'
            free motion (end effectors) and lifting over the shelf (box corners)
            times this margin.
        jerk_bound_ee, jerk_bound_corner: the bounds [m/s^3] the ``jerk`` detector
            uses when it is given no demonstrations (``execute``, ``reproduce``);
            ``detect-eval`` learns them per seed from its demonstrations.
        sensor_noise_pos, sensor_noise_vel: std of the white noise added to every
            measured position [m, rad] and velocity [m/s, rad/s]; 0: none.
        sensor_noise_seed: seed of that noise (each rollout restarts it).
        eval_noise_pos, eval_noise_vel: the noise ``detect-eval`` tests with.
        truth_shifts: ``detect-eval`` also reruns the contact rules with the
            contact condition delta > +-s for each s here [m], to show how far a
            reference event moves under a change of the indentation by micrometres
            (a contact whose force dips to almost zero, or separates for a sample)
            [m].
        tolerance: the timing error ``detect-eval`` reports each event beyond [s]
            (with how far the reference itself moves under ``truth_shifts``).
        match_window: a detected event within this of the contact-derived one
            matches it; otherwise it counts as missed and false [s].
    """

    observer_gain: float = 1e12
    observer_gain_noisy: float = 800.0
    observer_damping_impulse: str = "auto"
    observer_contact_depth: float = 0.5
    ee_force_threshold: float = 1.0
    shelf_force_threshold: float = 1.0
    noise_sigmas: float = 4.0
    hold_sigmas: float = 2.0
    observer_floor_margin: float = 1.5
    observer_learn: str = "events"
    observer_learn_candidates: int = 96
    observer_learn_slack: float = 1.0
    observer_learn_pad: float = 0.005
    jerk_margin: float = 1.5
    jerk_bound_ee: float = 2.0e3
    jerk_bound_corner: float = 2.0e3
    sensor_noise_pos: float = 0.0
    sensor_noise_vel: float = 0.0
    sensor_noise_seed: int = 0
    eval_noise_pos: float = 1e-4
    eval_noise_vel: float = 1e-3
    truth_shifts: tuple[float, ...] = (1e-6, 2e-6, 5e-6)
    tolerance: float = 0.01
    match_window: float = 0.05

    _positive = ("observer_gain", "observer_gain_noisy", "ee_force_threshold", "shelf_force_threshold", "jerk_margin",
                 "jerk_bound_ee", "observer_floor_margin", "observer_learn_candidates",
                 "jerk_bound_corner", "match_window", "tolerance")
    _nonneg = ("noise_sigmas", "hold_sigmas", "sensor_noise_pos", "sensor_noise_vel", "sensor_noise_seed",
               "eval_noise_pos", "eval_noise_vel", "observer_learn_pad",
               "observer_learn_slack")

    def validate(self) -> None:
        if self.observer_damping_impulse not in DAMPING_IMPULSES:
            raise ParameterError(f"DetectorParams.observer_damping_impulse = {self.observer_damping_impulse!r}; "
                                 f"use one of {', '.join(DAMPING_IMPULSES)}")
        if not 0.0 <= self.observer_contact_depth <= 1.0:
            raise ParameterError(f"DetectorParams.observer_contact_depth = {self.observer_contact_depth!r}; give "
                                 "a fraction of the overlap in [0, 1] (0.5: MuJoCo's contact point, 1: the thesis's "
                                 "(4-1))")
        if self.observer_learn not in OBSERVER_OBJECTIVES:
            raise ParameterError(f"DetectorParams.observer_learn = {self.observer_learn!r}; "
                                 f"use one of {', '.join(OBSERVER_OBJECTIVES)}")


@dataclass(frozen=True)
class ConditioningParams(_Validated):
    """Generalization by conditioning the learned ProMPs (beyond the thesis; :mod:`impact_lfd.generalization`).

    The thesis never conditions its ProMPs. These are choices of this package, not
    the thesis's numbers; ``--set conditioning.NAME=VALUE`` changes them.

    Attributes:
        prior_std: std of the smooth prior Sigma_0 = prior_std^2 C added to the
            conditioned position signals' weight covariance (2-11) [m]: the
            demonstrations spread only ~5 mm and their covariance has rank <= D - 1,
            so without it a via point 10 cm away is not reachable.
        prior_length: time scale of the prior's correlation between neighbouring
            basis weights, per mode (0, 1) [s].
        sigma_y: std of the position via points' noise Sigma_y* [m].
        sigma_yd: std of the velocity via points' noise [m/s].
        shelf_clearance: clearance kept between the box's right side at the start
            and the shelf edge when the box is moved [m] (the lift climbs before it
            moves right).
    """

    prior_std: float = 0.1
    prior_length: tuple[float, float] = (0.08, 0.15)
    sigma_y: float = 1e-4
    sigma_yd: float = 1e-3
    shelf_clearance: float = 0.10

    _positive = ("prior_std", "prior_length", "sigma_y", "sigma_yd")
    _nonneg = ("shelf_clearance",)

    def validate(self) -> None:
        if len(self.prior_length) != 2:
            raise ParameterError(f"ConditioningParams.prior_length = {self.prior_length!r}: give one time "
                                 "scale per mode, (mode 0, mode 1) [s]")


@dataclass(frozen=True)
class Params(_Validated):
    """All parameters of one run."""

    model: ModelParams = field(default_factory=ModelParams)
    departures: Departures = field(default_factory=Departures.stabilized)
    sim: SimParams = field(default_factory=SimParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    promp: ProMPParams = field(default_factory=ProMPParams)
    demo: DemoParams = field(default_factory=DemoParams)
    detector: DetectorParams = field(default_factory=DetectorParams)
    conditioning: ConditioningParams = field(default_factory=ConditioningParams)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Params:
        kinds = {f.name: f.default_factory for f in fields(cls)}  # type: ignore[misc]
        kw = {}
        for name, sub in d.items():
            if name not in kinds:
                raise ParameterError(f"unknown parameter group {name!r}")
            sub_cls = type(kinds[name]())
            sub_fields = {f.name: f for f in fields(sub_cls)}
            vals = {}
            for k, v in sub.items():
                if k not in sub_fields:
                    raise ParameterError(f"unknown parameter {name}.{k}")
                vals[k] = tuple(_tuplify(v)) if isinstance(v, list) else v
            kw[name] = sub_cls(**vals)
        return cls(**kw)

    @classmethod
    def as_written(cls) -> Params:
        """The thesis model exactly as written (no departures)."""
        return cls(departures=Departures.as_written())


def _tuplify(v: list) -> list:
    return [tuple(_tuplify(x)) if isinstance(x, list) else x for x in v]
