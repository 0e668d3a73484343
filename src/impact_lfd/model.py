"""The MuJoCo model: MJCF from ``assets/`` + :class:`~impact_lfd.params.Params`.

:func:`build_model` loads ``assets/box_shelf.xml`` into a :class:`mujoco.MjSpec`,
writes the Appendix B values into it (masses, box size and inertia, shelf
position) and the contact parameters derived by :func:`contact_tuning`, then
compiles. Changing a mass, the box size or the shelf position therefore needs
no hand-edited XML.

Contact tuning from (k, c)
--------------------------
MuJoCo's soft constraints give, for a contact with impedance d and the
"direct" reference ``solref = (-S, -D)``, the reference acceleration
``aref = -D/d_max * v - S d/d_max^2 * r`` and the force
``f = (aref - a0) / (A + R)`` with ``R = (1 - d)/d * Â``, where r = -delta is
the signed distance, v = -ddelta its rate, A the inverse inertia seen by the
contact and Â MuJoCo's approximation of it (the summed translational
``body_invweight0`` of the two bodies). With a near-zero, constant impedance
``solimp = (1e-4, 1e-4, 0.001, 0.5, 2)`` (d = d_min = d_max), R dominates A
and the force becomes a plain spring-damper,

    f ~= (S delta + D ddelta) / Â   (error of order d),

so ``S = k Â`` and ``D = c_lin Â`` reproduce a contact of stiffness k and
linear damping c_lin. Each contact point of the thesis (eq. 4-4) carries the
full law. MuJoCo's box-plane (and box-box) collision puts two contacts at
each bottom corner, one at the front and one at the back of the box's depth,
so each of those gets k/2 (and c_lin/2).

The exponential model (2-35) has no linear damping: to first order it is
``k delta + c delta ddelta`` (Hunt-Crossley), whose damping vanishes with
delta. :func:`equivalent_linear_damping` gives the c_lin that dissipates the
same energy in one impact at a given speed (4 c A / (3 pi) with A the
penetration amplitude); for Appendix B it is about 0.01 N s/m, i.e. the
thesis contacts are nearly elastic (restitution 0.9999 at 0.5 m/s,
:func:`derived_contact_numbers`). The
departure ``Departures.ground_damping`` adds a real linear damping D to the
box-floor and box-shelf contacts (the same in the ODE plant).

Friction needs an elliptic cone, a large ``impratio`` and a negative
``solreffriction``: MuJoCo scales the friction regulariser by 1/impratio, so
with d = 1e-4 friction is soft unless impratio is ~1e4 (measured: with the
default impratio the box slips out of the grasp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from impact_lfd.errors import ParameterError
from impact_lfd.params import Params

MJCF_NAME = "box_shelf.xml"
#: near-zero constant impedance -> force = spring-damper (see module docstring)
SOLIMP_DIRECT = (1e-4, 1e-4, 0.001, 0.5, 2.0)
#: contacts per bottom corner produced by MuJoCo's box-plane / box-box collision
CONTACTS_PER_CORNER = 2
#: names of the joints in thesis order (Table 4-2)
JOINT_NAMES = ("box_x", "box_z", "box_theta", "ee1_x", "ee1_z", "ee2_x", "ee2_z")
ACTUATOR_NAMES = ("u_1x", "u_1y", "u_2x", "u_2y")
SHELF_LENGTH = 0.6  # [m] extent of the shelf to the right of x_shelf (not in the thesis: a half-plane)
SHELF_DEPTH = 0.5   # [m] along MuJoCo's y


def assets_dir() -> Path:
    """Directory holding the MJCF, from a wheel (package data) or a source checkout."""
    here = Path(__file__).resolve().parent
    for cand in (here / "assets", here.parents[1] / "assets"):
        if (cand / MJCF_NAME).exists():
            return cand
    raise FileNotFoundError(f"cannot find {MJCF_NAME}: looked in {here / 'assets'} and "
                            f"{here.parents[1] / 'assets'}; reinstall impact-lfd")


@dataclass(frozen=True)
class PairTuning:
    """MuJoCo parameters of one contact pair."""

    solref: tuple[float, float]
    solimp: tuple[float, float, float, float, float]
    friction: tuple[float, float, float, float, float]
    solreffriction: tuple[float, float]


def equivalent_linear_damping(k: float, c: float, m_eff: float, v_impact: float, n: float = 1.0) -> float:
    """Linear damping [N s/m] dissipating what (2-35) dissipates in one impact.

    To first order (2-35) is k delta + c delta ddelta. Over a half sine of
    amplitude A = v/omega (omega = sqrt(k/m)) the Hunt-Crossley term dissipates
    (2/3) c A^3 omega, a linear damper c_lin pi/2 A^2 omega; equal for
    c_lin = 4 c A / (3 pi). Only n = 1 is supported.
    """
    if n != 1.0:
        raise ParameterError(f"equivalent_linear_damping supports n_ccm = 1 only, got {n}")
    omega = math.sqrt(k / m_eff)
    A = abs(v_impact) / omega
    return 4.0 * c * A / (3.0 * math.pi)


def hunt_crossley_restitution(k: float, c: float, v_impact: float, n: float = 1.0) -> float:
    """Coefficient of restitution of the law k delta + c delta ddelta (2-35 to first order) at ``v_impact``.

    Hunt and Crossley's relation c = 3 k (1 - e) / (2 v), to first order in c v / k: e = 1 - 2 c v / (3 k).
    Only n = 1 is supported.
    """
    if n != 1.0:
        raise ParameterError(f"hunt_crossley_restitution supports n_ccm = 1 only, got {n}")
    return 1.0 - 2.0 * c * abs(v_impact) / (3.0 * k)


def derived_contact_numbers(params: Params) -> dict[str, float]:
    """Numbers the README quotes that follow from Appendix B's contact law (``derived.NAME`` markers).

    * ``linear_damping``: the linear damping [N s/m] that dissipates, at the impact speed
      ``SimParams.mj_damping_ref_speed``, what (2-35) dissipates (a box corner, effective mass m_b / 2);
    * ``restitution``: the restitution of (2-35) at that speed (:func:`hunt_crossley_restitution`).
    """
    mp, v = params.model, params.sim.mj_damping_ref_speed
    return {"linear_damping": equivalent_linear_damping(mp.k_ccm, mp.c_ccm, mp.m_b / 2, v, mp.n_ccm),
            "restitution": hunt_crossley_restitution(mp.k_ccm, mp.c_ccm, v, mp.n_ccm)}


def contact_tuning(params: Params, invweight: dict[str, float]) -> dict[str, PairTuning]:
    """Derive each pair's MuJoCo parameters from (k_ccm, c_ccm, mu_w).

    Args:
        params: the run's parameters.
        invweight: pair name -> Â, the summed translational ``body_invweight0``
            of the pair's two bodies [1/kg] (see :func:`pair_invweights`).
    Returns:
        pair name -> :class:`PairTuning`.
    """
    mp, dep = params.model, params.departures
    k, v = mp.k_ccm, params.sim.mj_damping_ref_speed
    out = {}
    for name, A in invweight.items():
        if name in ("box_floor", "box_shelf"):
            # a flat box: each corner carries m_b g / 2 -> per-corner effective mass m_b / 2
            c_lin = equivalent_linear_damping(k, mp.c_ccm, mp.m_b / 2, v, mp.n_ccm)
            k_c = k / CONTACTS_PER_CORNER
            D_c = (c_lin + dep.ground_damping) / CONTACTS_PER_CORNER
        else:
            m_eff = 1.0 / (1.0 / mp.m_b + 1.0 / mp.m_1)
            c_lin = equivalent_linear_damping(k, mp.c_ccm, m_eff, v, mp.n_ccm)
            k_c, D_c = k, c_lin
        out[name] = PairTuning(
            solref=(-k_c * A, -max(D_c * A, 1e-12)),
            solimp=SOLIMP_DIRECT,
            friction=(mp.mu_w, mp.mu_w, 0.0, 0.0, 0.0),
            # friction: no position term; a stiff damping reference (see docstring)
            solreffriction=(-1e-12, -friction_damping(params)),
        )
    return out


def friction_damping(params: Params) -> float:
    """``-solreffriction[1]`` of every pair [-].

    Below the cone MuJoCo's regularised friction is viscous; measured here
    (squeeze test, impratio 1e4, d = 1e-4) its coefficient is
    ``-solreffriction[1] / d_max``. The thesis law (2-36) is viscous below
    |v| < 1/k_w with slope mu_w k_w lambda_N, which depends on lambda_N; we match
    it at the nominal grip force ``SimParams.mj_friction_ref_force`` (20 N:
    1400 N s/m). Twice this value still steps stably at 1 ms.
    """
    mp = params.model
    return mp.mu_w * mp.k_w * params.sim.mj_friction_ref_force * SOLIMP_DIRECT[1]


def pair_invweights(model: mujoco.MjModel) -> dict[str, float]:
    """Â per contact pair: summed translational ``body_invweight0`` [1/kg]."""
    out = {}
    for p in range(model.npair):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_PAIR, p)
        g1, g2 = model.pair_geom1[p], model.pair_geom2[p]
        b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
        out[name] = float(model.body_invweight0[b1, 0] + model.body_invweight0[b2, 0])
    return out


def build_spec(params: Params | None = None) -> mujoco.MjSpec:
    """The MJCF with the geometry and inertia of ``params`` (contacts not yet tuned)."""
    params = params or Params()
    mp, sp = params.model, params.sim
    spec = mujoco.MjSpec.from_file(str(assets_dir() / MJCF_NAME))
    spec.option.timestep = sp.dt / sp.mj_substeps
    spec.option.integrator = {
        "Euler": mujoco.mjtIntegrator.mjINT_EULER,
        "RK4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    }[sp.mj_integrator]
    spec.option.impratio = sp.impratio
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.gravity = [0.0, 0.0, -mp.g]

    box = spec.geom("box")
    box.size = [mp.w_b / 2, mp.d_b / 2, mp.h_b / 2]
    box.mass = mp.m_b  # a uniform box: I_yy = m_b (w_b^2 + h_b^2) / 12 = Table B-1's I_b
    spec.site("corner_left").pos = [-mp.w_b / 2, 0, -mp.h_b / 2]
    spec.site("corner_right").pos = [mp.w_b / 2, 0, -mp.h_b / 2]
    for name, m, sign in (("ee1", mp.m_1, -1.0), ("ee2", mp.m_2, 1.0)):
        g = spec.geom(name)
        g.size = [mp.ee_radius, 0, 0]
        g.pos = [sign * mp.ee_radius, 0, 0]  # the sphere's tip facing the box is the joint point p_z
        g.mass = m
        for ax in ("x", "z"):
            jd = np.zeros(3)  # MuJoCo >= 4: [linear, 0, 0] damping coefficients
            jd[0] = params.departures.ee_joint_damping
            spec.joint(f"{name}_{ax}").damping = jd
    shelf = spec.geom("shelf")
    shelf.size = [SHELF_LENGTH / 2, SHELF_DEPTH / 2, mp.y_shelf / 2]
    shelf.pos = [mp.x_shelf + SHELF_LENGTH / 2, 0, mp.y_shelf / 2]
    return spec


def build_tuned_spec(params: Params | None = None) -> mujoco.MjSpec:
    """The spec of ``params`` with its contacts tuned by :func:`contact_tuning` (compiled once for Â)."""
    params = params or Params()
    spec = build_spec(params)
    model = spec.compile()
    tuning = contact_tuning(params, pair_invweights(model))
    for pair in spec.pairs:
        t = tuning[pair.name]
        pair.solref = list(t.solref)
        pair.solimp = list(t.solimp)
        pair.friction = list(t.friction)
        pair.solreffriction = list(t.solreffriction)
        pair.margin = 0.0
        pair.gap = 0.0
    return spec


def build_model(params: Params | None = None) -> mujoco.MjModel:
    """Compile the model of ``params``, with contacts tuned by :func:`contact_tuning`."""
    return build_tuned_spec(params).compile()


# --------------------------------------------------------------------------
# the compiled MJCF of the actual parameters

#: numeric attributes rewritten at full precision from the spec (MjSpec.to_xml writes 6 digits);
#: orientations are left as written (the spec may hold them as xyaxes, not quat)
_NUMERIC_ATTRS = ("pos", "size", "mass", "axis", "damping", "solref", "solimp", "friction",
                  "solreffriction", "margin", "gap", "fovy")
_NAMED = {"geom": "geom", "site": "site", "joint": "joint", "body": "body", "camera": "camera"}


def _num(x: float) -> str:
    """Shortest text that reads back as exactly ``x`` (Python's repr of a float)."""
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def _nums(v, n: int | None = None) -> str:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    return " ".join(_num(x) for x in (a if n is None else a[:n]))


def model_xml(params: Params | None = None, comment: str | None = None) -> str:
    """The MJCF of the model :func:`build_model` compiles for ``params``, at full precision.

    ``MjSpec.to_xml`` of the tuned spec, with every numeric attribute that the
    parameters set (sizes, positions, masses, damping, the pairs' solref /
    solimp / friction, the timestep, gravity, impratio) rewritten with the
    shortest digits that read back bit for bit (``to_xml`` writes 6 significant
    digits), and each body geom's mass written even where it equals the
    density's. Loading the text gives the same physical values as
    :func:`build_model` (tested). ``comment`` is put at the top.
    """
    import xml.etree.ElementTree as ET

    params = params or Params()
    spec = build_tuned_spec(params)
    spec.compile()  # to_xml needs a compiled spec
    root = ET.fromstring(spec.to_xml())
    opt = root.find("option")
    if opt is None:
        opt = ET.SubElement(root, "option")
    opt.set("timestep", _num(spec.option.timestep))
    opt.set("impratio", _num(spec.option.impratio))
    opt.set("gravity", _nums(spec.option.gravity))
    pairs = {p.name: p for p in spec.pairs}
    for el in root.iter():
        name = el.get("name")
        if name is None:
            continue
        if el.tag == "pair":
            obj = pairs.get(name)
        elif el.tag in _NAMED:
            obj = getattr(spec, _NAMED[el.tag])(name)
        else:
            continue
        if obj is None:
            continue
        for attr in _NUMERIC_ATTRS:
            text = el.get(attr)
            if text is None or not hasattr(obj, attr):
                continue
            el.set(attr, _nums(getattr(obj, attr), len(text.split())))
        if el.tag == "geom" and math.isfinite(obj.mass) and obj.mass > 0:
            el.set("mass", _num(obj.mass))
    if comment:
        root.insert(0, ET.Comment(f" {comment} "))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def export_model(path, params: Params | None = None, *, force: bool = False, comment: str | None = None):
    """Write :func:`model_xml` to ``path`` (atomically; parent folders are created).

    Raises:
        InputError: ``path`` exists and ``force`` is false, or is a directory.
    """
    import os

    from impact_lfd.errors import InputError

    path = Path(path)
    if path.is_dir():
        raise InputError(f"output path {path} is a directory; give a file name")
    if path.exists() and not force:
        raise InputError(f"{path} exists; pass --force to overwrite it")
    text = model_xml(params, comment)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create output directory {path.parent}: {e.strerror}") from None
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def qpos_adr(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the joints in thesis order, shape (7,)."""
    return np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                     for n in JOINT_NAMES])


def dof_adr(model: mujoco.MjModel) -> np.ndarray:
    """qvel addresses of the joints in thesis order, shape (7,)."""
    return np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                     for n in JOINT_NAMES])
