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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from impact_lfd.errors import ParameterError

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

    _positive = ("m_1", "m_2", "m_b", "h_b", "w_b", "k_ccm", "n_ccm", "mu_w", "k_w",
                 "y_shelf", "g", "d_b", "ee_radius")
    _nonneg = ("c_ccm",)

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
    """

    name: str = "as_written"
    ee_joint_damping: float = 0.0
    ground_damping: float = 0.0
    loop_baumgarte_kd: float = 0.0

    _nonneg = ("ee_joint_damping", "ground_damping", "loop_baumgarte_kd")

    @classmethod
    def as_written(cls) -> "Departures":
        return cls()

    @classmethod
    def stabilized(cls) -> "Departures":
        return cls(name="stabilized", ee_joint_damping=25.0, ground_damping=25.0,
                   loop_baumgarte_kd=75.0)


@dataclass(frozen=True)
class SimParams(_Validated):
    """Time stepping of both plants.

    Attributes:
        dt: control period; u is held constant over it [s].
        mj_substeps: MuJoCo physics steps per control period.
        mj_integrator: MuJoCo integrator name.
        impratio: MuJoCo frictional-to-normal impedance ratio (elliptic cone).
        ode_method / ode_rtol / ode_atol: scipy ``solve_ivp`` settings of the
            ODE plant (stiff implicit integrator, analogue of ``ode15s``).
        ode_max_step: largest ODE step [s], so no contact onset is skipped.
    """

    dt: float = 1e-3
    mj_substeps: int = 1
    mj_integrator: str = "implicitfast"
    impratio: float = 1e4
    ode_method: str = "Radau"
    ode_rtol: float = 1e-6
    ode_atol: float = 1e-9
    ode_max_step: float = 2.5e-4

    _positive = ("dt", "mj_substeps", "impratio", "ode_rtol", "ode_atol", "ode_max_step")

    def validate(self) -> None:
        if self.mj_integrator not in ("Euler", "implicitfast", "implicit", "RK4"):
            raise ParameterError(f"SimParams.mj_integrator = {self.mj_integrator!r}; "
                                 "use Euler, implicitfast, implicit or RK4")
        if self.ode_method not in ("Radau", "BDF", "LSODA"):
            raise ParameterError(f"SimParams.ode_method = {self.ode_method!r}; use Radau, BDF or LSODA")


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
            convex (not in the thesis; it changes the optimum by < 1e-6 relative).
        qp_solver: qpsolvers backend.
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

    _positive = ("kp", "kd", "w_pos", "w_force", "delta_st", "delta_im")
    _nonneg = ("lambda_N_min", "w_reg")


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
    """Demonstration references (Appendix C). Filled in by references.py's owner."""

    duration: float = 2.5     # longest rollout [s]


@dataclass(frozen=True)
class Params(_Validated):
    """All parameters of one run."""

    model: ModelParams = field(default_factory=ModelParams)
    departures: Departures = field(default_factory=Departures.stabilized)
    sim: SimParams = field(default_factory=SimParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    promp: ProMPParams = field(default_factory=ProMPParams)
    demo: DemoParams = field(default_factory=DemoParams)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Params":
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
    def as_written(cls) -> "Params":
        """The thesis model exactly as written (no departures)."""
        return cls(departures=Departures.as_written())


def _tuplify(v: list) -> list:
    return [tuple(_tuplify(x)) if isinstance(x, list) else x for x in v]
