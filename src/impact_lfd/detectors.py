"""Impact detectors: what turns a rollout's observations into the hybrid time (i, k) and its events.

The rollout injects one detector (``rollout(..., detector=...)``); the
controllers read its ``mode`` and ``events``. A detector implements
:class:`ImpactDetector`:

* ``reset()`` -- back to FREE with no events;
* ``observe(t, q, qd, contacts, u) -> (i, k)`` -- called once per control
  step with increasing t: the state, the contact readout of the step, and the
  input applied over the previous period (None at the first step);
* ``mode``, ``events`` (name -> time, NaN until it happens), ``first_ee``,
  ``first_corner``.

The built-in ``contact`` detector is :class:`impact_lfd.modes.ModeTracker`,
the thesis's event rules (4-25..4-28) on the simulator's indentations. A
detector that sees only kinematics (end-effector positions and velocities,
the commanded input) implements the same protocol and is registered in
:data:`impact_lfd.registry.DETECTORS`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

__all__ = ["ImpactDetector"]


@runtime_checkable
class ImpactDetector(Protocol):
    name: str
    mode: tuple[int, int]
    events: dict[str, float]
    first_ee: str | None
    first_corner: str | None

    def reset(self) -> None: ...

    def observe(self, t: float, q, qd, contacts, u=None) -> tuple[int, int]: ...


# ==========================================================================
# kinematic detectors (beyond the thesis: sections 3-1-1, 5-2-1)

import math  # noqa: E402

import numpy as np  # noqa: E402

from impact_lfd.errors import InputError  # noqa: E402
from impact_lfd.log import DONE, EVENTS, FREE, IMPACT1, IMPACT2, LIFT  # noqa: E402

__all__ += ["KinematicDetector", "MomentumObserver", "JerkBound", "learn_jerk_bounds", "learn_observer_thresholds",
            "pair_rule_events", "observer_rule_events", "observer_estimates", "detect_offline",
            "kinematic_names"]

#: relative tolerance on the sampling period a kinematic detector accepts
_DT_RTOL = 1e-3
_T_TOL = 1e-9


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


class KinematicDetector:
    """Base of the detectors that see only kinematics (no ``contacts``).

    What it measures at each step: the end-effector positions q[3:7] and
    velocities qd[3:7], the box pose q[0:3] and twist qd[0:3] (a camera and its
    tracker, at the control rate), and the input u applied over the previous
    period. With ``DetectorParams.sensor_noise_pos/vel`` > 0, seeded white noise
    is added to every measured position and velocity before the detector sees
    them (the rng restarts at ``reset``).

    The detector is tuned for the control period ``params.sim.dt``: samples at
    another spacing raise :class:`~impact_lfd.errors.InputError` (resample the
    data to ``dt`` first).
    """

    name = "kinematic"

    def __init__(self, params):
        self.params = params
        self.dp = params.detector
        self.mp = params.model
        self.dt = float(params.sim.dt)
        self.delta_im = float(params.controller.delta_im)
        self.noise = (float(self.dp.sensor_noise_pos), float(self.dp.sensor_noise_vel))
        self.reset()

    # -- protocol ------------------------------------------------------------
    def reset(self) -> None:
        self.mode: tuple[int, int] = FREE
        self.events: dict[str, float] = {e: math.nan for e in EVENTS}
        self.first_ee: str | None = None
        self.first_corner: str | None = None
        self._t_prev: float | None = None
        self._prev = None
        self._rng = np.random.default_rng(int(self.dp.sensor_noise_seed))
        self._reset_state()

    def observe(self, t: float, q, qd, contacts=None, u=None) -> tuple[int, int]:
        """One sample: ``contacts`` is ignored (a robot has no contact sensor)."""
        t = float(t)
        if self._t_prev is not None:
            step = t - self._t_prev
            if abs(step - self.dt) > _DT_RTOL * self.dt:
                raise InputError(f"detector {self.name!r} is tuned for samples every {self.dt * 1e3:g} ms "
                                 f"(SimParams.dt); got {step * 1e3:.6g} ms between t = {self._t_prev:.6g} s "
                                 f"and {t:.6g} s: resample the data to {self.dt * 1e3:g} ms")
        self._t_prev = t
        q = np.array(q, dtype=float)
        qd = np.array(qd, dtype=float)
        sp, sv = self.noise
        if sp > 0:
            q += self._rng.normal(0.0, sp, q.shape)
        if sv > 0:
            qd += self._rng.normal(0.0, sv, qd.shape)
        u = None if u is None else np.asarray(u, dtype=float)
        if self.mode != DONE:
            self._step(t, q, qd, u)
        return self.mode

    # -- for subclasses ------------------------------------------------------
    def _reset_state(self) -> None:
        pass

    def _step(self, t, q, qd, u) -> None:
        raise NotImplementedError

    def _enter(self, mode, event: str, t: float) -> None:
        self.mode = mode
        self.events[event] = t

    def corners_over_shelf(self, q) -> tuple[np.ndarray, np.ndarray]:
        """World corners p_3, p_4 (2, 2) and whether each is over the shelf (x >= x_shelf, as 4-9, 4-10)."""
        from impact_lfd.kinematics import corners_world

        c = corners_world(q, self.mp)
        return c, c[:, 0] >= self.mp.x_shelf

    def summary(self) -> dict:
        return {"mode": list(self.mode),
                "events": {k: (None if math.isnan(v) else v) for k, v in self.events.items()},
                "first_ee": self.first_ee, "first_corner": self.first_corner}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(mode={self.mode}, noise={self.noise})"


class _PairRule:
    """The Delta_im rule of eqs. (4-26), (4-28) on two boolean contact estimates.

    ``update(t, a, b)`` -> True once both have been on continuously for more
    than Delta_im (t_init is the start of the current run in which both are on).
    """

    def __init__(self, delta_im: float):
        self.delta_im = delta_im
        self.t_init: float | None = None

    def update(self, t: float, a: bool, b: bool) -> bool:
        if a and b:
            if self.t_init is None:
                self.t_init = t
            return t - self.t_init > self.delta_im + _T_TOL
        self.t_init = None
        return False


class MomentumObserver(KinematicDetector):
    """``observer``: generalized-momentum observer (force residual) per end effector and for the box.

    The robot's own model of each end effector on its x/y slides (the model of
    eq. 4-2 without the contact terms): m_j qdd_j = u_j + m_j g - D qd_j + f_ext,j
    with g = [0, -g] and D the slide damping (``Departures.ee_joint_damping``).
    Integrated over one control period (n-1, n] with u held, this is the
    momentum balance

        m_j (qd_j[n] - qd_j[n-1]) = dt (u_j[n-1] + m_j g) - D int qd_j dt + int f_ext,j dt,

    so the period's mean external force is

        f^_j[n] = m_j (qd_j[n] - qd_j[n-1]) / dt - u_j[n-1] - m_j g + D I_j[n] / dt,
        r_j[n]  = r_j[n-1] + a (f^_j[n] - r_j[n-1]),   a = K dt / (1 + K dt),

    the standard first-order momentum observer r = K (p - int(u + m g - D qd + r))
    sampled at dt. The damping impulse I_j = int qd_j dt over the period is the
    position increment q_j[n] - q_j[n-1], exactly (for any motion, and for
    MuJoCo's implicit substeps); with position noise (``sensor_noise_pos`` > 0)
    that costs D sqrt(2) sigma_p / dt of force noise (14 N at 1e-4 m), and the
    trapezoidal rule on the measured velocities, dt (qd[n-1] + qd[n]) / 2, is
    used instead (``DetectorParams.observer_damping_impulse``). r_j estimates the
    mean external force on end effector j over the period; its push into the
    box is the component along the box side's inward normal (the box's x axis
    from the camera's theta_b): contact when it exceeds the end-effector
    threshold.

    The box: with the camera's box twist, the same residual on the box's
    momentum, m_b a_b - m_b g + r_1 + r_2 (the end effectors push on the box with
    -r_j, at their contact points p_j on the box's sides, :meth:`contact_points`)
    and I_b thetadd_b + sum_j (p_j - c) x r_j, estimates the wrench (f_x, f_y,
    tau) of the support. The moment arms are taken at the period's mean pose,
    (q[n-1] + q[n]) / 2, since the residual is the period's mean force (at the
    end pose, the box's rotation within the period put a couple of up to ~0.005
    N m into the balance of a box in free flight). It is split into vertical forces
    n_3, n_4 at the two bottom corners' contact points (:meth:`support_points`)
    with their horizontal (friction) forces taken in proportion, f_x,j = f_x n_j /
    f_y (the ratio clipped at the friction coefficient mu_w), two linear equations:

        n_3 + n_4 = f_y,    sum_j n_j (r_x,j - r_y,j f_x / f_y) = tau,

    exact whenever one corner carries the support, which is when the split
    decides an event (taking the friction at the corners' mean height instead
    put ~0.1 % of a landed corner's force on the corner still in the air). A
    corner over the shelf is supported when its force exceeds the corner
    threshold.

    Events: the rules of the contact detector (4-25..4-28) on these estimates:
    first_ee_contact when either push crosses its threshold; grasp_complete
    when both have been above it continuously for Delta_im; first_shelf_contact
    when either corner over the shelf is supported; placed when both have been
    for Delta_im. ``first_ee`` / ``first_corner``: the larger estimate at the
    entering sample.

    Thresholds: ``thresholds=(ee, corner)`` [N], as learned from demonstrations
    by :func:`learn_observer_thresholds`; without them ``ee_force_threshold`` and
    ``shelf_force_threshold``, raised with sensor noise by ``noise_sigmas``
    standard deviations of the residual's noise (from the known velocity noise
    std) to start a contact, and by ``hold_sigmas`` only to keep one that is on
    (a hysteresis: the box rings on the shelf under the held grip, and a held
    corner's estimate dips below the raised threshold). Learned thresholds, and
    all thresholds without noise, start and keep a contact at the same level.
    """

    name = "observer"

    def __init__(self, params, thresholds: tuple[float, float] | None = None):
        super().__init__(params)
        K = float(self.dp.observer_gain_noisy if self.noise[1] > 0 else self.dp.observer_gain)
        dt = self.dt
        self.alpha = K * dt / (1.0 + K * dt)
        mode = self.dp.observer_damping_impulse
        self.damping_impulse = ("velocity" if self.noise[0] > 0 else "position") if mode == "auto" else mode
        self.depth = float(self.dp.observer_contact_depth)
        if thresholds is not None:
            self.thr_ee, self.thr_corner = (float(x) for x in thresholds)
            # learned thresholds: a contact is on above them, whether it was on before or not
            self.hold_ee, self.hold_corner = self.thr_ee, self.thr_corner
        else:
            sv = self.noise[1]
            # std of the filtered residual for white velocity noise: m sqrt(2) sv / dt * sqrt(a / (2 - a))
            gain = math.sqrt(2.0) * sv / dt * math.sqrt(self.alpha / (2.0 - self.alpha))
            m_ee = max(self.mp.m_1, self.mp.m_2)
            # a corner's force: about the box's total vertical force (m_b and both end effectors' noise)
            sig_ee, sig_c = m_ee * gain, math.sqrt(self.mp.m_b**2 + 2 * m_ee**2) * gain
            s, h = self.dp.noise_sigmas, min(self.dp.hold_sigmas, self.dp.noise_sigmas)
            self.thr_ee = float(self.dp.ee_force_threshold) + s * sig_ee
            self.thr_corner = float(self.dp.shelf_force_threshold) + s * sig_c
            # a contact already on stays on above the fixed threshold raised by hold_sigmas only (the same
            # threshold without noise): a held corner that rings under the grip is not read as lifting off
            self.hold_ee = float(self.dp.ee_force_threshold) + h * sig_ee
            self.hold_corner = float(self.dp.shelf_force_threshold) + h * sig_c
        self.m = np.array([self.mp.m_1, self.mp.m_1, self.mp.m_2, self.mp.m_2])
        self.mg = self.m * np.array([0.0, -self.mp.g, 0.0, -self.mp.g])
        self.D = float(params.departures.ee_joint_damping)

    def _reset_state(self) -> None:
        self.r_ee = np.zeros(4)
        self.r_box = np.zeros(3)
        self._q_mean = None
        self.push = np.zeros(2)
        self.corner_force = np.zeros(2)
        self._pair = _PairRule(self.delta_im)
        self._on_ee = np.zeros(2, dtype=bool)
        self._on_c = np.zeros(2, dtype=bool)

    def residuals(self, q, qd, u):
        """Update and return (r_ee (4,), r_box (3,)) from one sample (first sample: zeros)."""
        if self._prev is None or u is None:
            self._prev = (q, qd)
            self._q_mean = q
            return self.r_ee, self.r_box
        q0, qd0 = self._prev
        self._prev = (q, qd)
        dt, a, mp = self.dt, self.alpha, self.mp
        v, v0 = qd[3:7], qd0[3:7]
        if self.damping_impulse == "position":
            impulse = q[3:7] - q0[3:7]                          # int qd dt, exactly
        else:
            impulse = 0.5 * dt * (v0 + v)                       # trapezoidal rule
        f_ee = self.m * (v - v0) / dt - u - self.mg + self.D * impulse / dt
        self.r_ee += a * (f_ee - self.r_ee)
        # box: support wrench = m_b a_b - m_b g + sum_j f_ext,j (about the box centre), the moment arms at the
        # period's mean pose
        qm = self.moment_pose(q0, q)
        self._q_mean = qm
        ab = (qd[0:3] - qd0[0:3]) / dt
        c = qm[0:2]
        f1, f2 = f_ee[0:2], f_ee[2:4]
        fx = mp.m_b * ab[0] + f1[0] + f2[0]
        fy = mp.m_b * ab[1] + mp.m_b * mp.g + f1[1] + f2[1]
        # the end effectors act on the box at their contact points on its sides
        p1, p2 = self.contact_points(qm)
        tau = mp.I_b * ab[2] + _cross(p1 - c, f1) + _cross(p2 - c, f2)
        self.r_box += a * (np.array([fx, fy, tau]) - self.r_box)
        return self.r_ee, self.r_box

    def moment_pose(self, q0, q):
        """The pose at which the period (n-1, n]'s moment arms are taken: its mean, (q[n-1] + q[n]) / 2."""
        return 0.5 * (q0 + q)

    def contact_points(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Where each end effector's force acts on its box side, (2,) each [m].

        q_j is the sphere's tip facing the box along the world x axis (the
        joint point of 4-6, 4-7: the end effectors translate on their x/y
        slides and do not rotate), its centre C_j = q_j -+ r e_x (r =
        ``ee_radius``). A sphere touches a face along the face's normal through
        its centre (n the box's x axis); it overlaps the face by

            o_1 = r + w_b / 2 + (C_1 - c) . n,    o_2 = r + w_b / 2 - (C_2 - c) . n

        (c the box centre; contact where o_j > 0), and the force acts at the
        depth rho o_j of that overlap (rho = ``DetectorParams.observer_contact_depth``:
        MuJoCo's contact point is the middle, rho = 1/2; the thesis's model (4-1)
        takes the deepest point, rho = 1):

            p_1 = C_1 + (r - (1 - rho) o_1^+) n,    p_2 = C_2 - (r - (1 - rho) o_2^+) n.

        Level and touching, p_j = q_j; tilted by theta, p_j is r sin(theta)
        above/below q_j, so that taking the force at q_j would put a moment of
        about r theta (lambda_N1 + lambda_N2) into the box balance that is no
        support (5 N/rad of corner force at the grasp's ~50 N); and the grasp's
        friction (~5 N each) at the deepest point instead of MuJoCo's is a couple
        of ~1e-3 N m at a 0.4 mm overlap.
        """
        mp, r = self.mp, self.mp.ee_radius
        th = q[2]
        n = np.array([math.cos(th), math.sin(th)])
        c = q[0:2]
        C1, C2 = q[3:5] - (r, 0.0), q[5:7] + (r, 0.0)
        o1 = r + mp.w_b / 2 + float((C1 - c) @ n)
        o2 = r + mp.w_b / 2 - float((C2 - c) @ n)
        k = 1.0 - self.depth
        return C1 + (r - k * max(o1, 0.0)) * n, C2 - (r - k * max(o2, 0.0)) * n

    def support_points(self, q) -> np.ndarray:
        """Where the support's forces act on the two bottom corners, rows (2, 2) [m]: each corner p_3, p_4
        (4-9, 4-10) raised by (1 - rho) of its overlap with the surface under it (the shelf where it is over it,
        x >= x_shelf, the floor otherwise), rho = ``DetectorParams.observer_contact_depth``."""
        mp = self.mp
        p = self._corners(q).copy()
        surface = np.where(p[:, 0] >= mp.x_shelf, mp.y_shelf, 0.0)
        p[:, 1] += (1.0 - self.depth) * np.maximum(surface - p[:, 1], 0.0)
        return p

    def estimates(self, q, qd, u) -> tuple[np.ndarray, np.ndarray]:
        """Update the residuals with one sample; return (push (2,), corner_force (2,)) [N]."""
        r, rb = self.residuals(q, qd, u)
        qm = q if self._q_mean is None else self._q_mean
        th = qm[2]
        nx = np.array([math.cos(th), math.sin(th)])
        # the box pushes end effector 1 along -x_B, end effector 2 along +x_B
        self.push = np.array([-float(r[0:2] @ nx), float(r[2:4] @ nx)])
        self.corner_force = self.split_support(qm, rb)
        return self.push, self.corner_force

    def split_support(self, q, wrench) -> np.ndarray:
        """The support wrench (f_x, f_y, tau) about the box centre split into the vertical forces (n_3, n_4) [N]
        at the corners' :meth:`support_points`, each corner's friction in proportion to its normal force:
        n_3 + n_4 = f_y, sum_j n_j (r_x,j - r_y,j f_x / f_y) = tau (f_x / f_y clipped at mu_w)."""
        pts = self.support_points(q)
        rx, ry = pts[:, 0] - q[0], pts[:, 1] - q[1]
        fx, fy, tau = (float(x) for x in wrench)
        mu = self.mp.mu_w
        ratio = min(max(fx / fy, -mu), mu) if abs(fy) > 1e-12 else 0.0
        a3, a4 = rx[0] - ry[0] * ratio, rx[1] - ry[1] * ratio
        n4 = (tau - a3 * fy) / (a4 - a3) if abs(a4 - a3) > 1e-9 else fy / 2
        return np.array([fy - n4, n4])

    def _corners(self, q):
        from impact_lfd.kinematics import corners_world

        return corners_world(q, self.mp)

    def _step(self, t, q, qd, u) -> None:
        self.estimates(q, qd, u)
        over = self._corners(q)[:, 0] >= self.mp.x_shelf
        on_ee = self.push > np.where(self._on_ee, self.hold_ee, self.thr_ee)
        on_c = (self.corner_force > np.where(self._on_c, self.hold_corner, self.thr_corner)) & over
        self._on_ee, self._on_c = on_ee, on_c
        m = self.mode
        if m == FREE:
            if on_ee.any():                                          # (4-25)
                self.first_ee = _larger(self.push, on_ee)
                self._enter(IMPACT1, "first_ee_contact", t)
                self._pair.update(t, on_ee[0], on_ee[1])
        elif m == IMPACT1:
            if self._pair.update(t, on_ee[0], on_ee[1]):              # (4-26)
                self._enter(LIFT, "grasp_complete", t)
                self._pair = _PairRule(self.delta_im)
        elif m == LIFT:
            if on_c.any():                                           # (4-27)
                self.first_corner = _larger(self.corner_force, on_c)
                self._enter(IMPACT2, "first_shelf_contact", t)
                self._pair.update(t, on_c[0], on_c[1])
        elif m == IMPACT2:
            if self._pair.update(t, on_c[0], on_c[1]):                # (4-28)
                self._enter(DONE, "placed", t)


def learn_observer_thresholds(logs, params, observer=None) -> tuple[float, float]:
    """The ``observer``'s contact thresholds (end effector, corner) [N] from labelled demonstrations.

    The demonstrations come with contact labels (their indentations, the
    thesis's delta > 0 of 4-25..4-28, and the events those rules give); the
    observer runs over them seeing only kinematics (with the params' sensor
    noise, as it will in use):

    * floor: the largest |estimate| where the contact is known to be open -- an
      end effector in free motion (before 2 samples ahead of first_ee_contact),
      a corner over the shelf while lifting (10 ms after grasp_complete to 2
      samples ahead of first_shelf_contact) -- times
      ``DetectorParams.observer_floor_margin``: the residual's model error and
      noise, below which no estimate is evidence of contact;
    * threshold, at or above the floor, by ``DetectorParams.observer_learn``:

      - ``"events"`` (default): the one with which the observer's rules give the
        demonstrations' labelled events most closely -- the sum over the
        demonstrations of |detected - labelled| for the two events the threshold
        decides (first_ee_contact and grasp_complete; first_shelf_contact and
        placed, the corner rules started after the labelled grasp_complete), each
        clipped at ``match_window`` (a missed event costs the window), minimised
        over ``observer_learn_candidates`` thresholds spaced geometrically from
        the floor to the largest estimate in the demonstrations. Costs within
        ``observer_learn_slack`` samples per demonstration of the least count as
        equal (the events lie on the sampling grid), and the threshold is the
        middle (geometrically) of the widest run of candidates at that cost: the
        farthest, in ratio, from where the events change;
      - ``"samples"`` (before): the value that misclassifies the fewest samples of
        the impact phases (from first contact to the event, widened by
        ``observer_learn_pad`` each side), contact meaning delta > 0 at the
        sample: a one-feature classifier of the labels the events are defined on.

      The observer's estimate is the mean force over the sampling period, the
      label the indentation at its end. Where a contact opens or closes within
      the period, or a corner's force dips to a fraction of a newton, the two
      disagree, and the events the rules give are what the threshold is for: the
      ``"events"`` objective scores them directly (``docs/results/detect.json``
      and ``detect_samples.json`` score the two on seeds 0-19).

    ``observer``: the :class:`MomentumObserver` class (or a subclass) to learn
    them for (default: :class:`MomentumObserver`).
    """
    det = (observer or MomentumObserver)(params, thresholds=(math.inf, math.inf))
    dp = params.detector
    runs, floor = observer_estimates(det, logs, params)
    if not runs:
        raise InputError("learn_observer_thresholds: the demonstrations hold no complete impact phases "
                         "(every event of 4-25..4-28)")
    floor = [f * float(dp.observer_floor_margin) for f in floor]
    if dp.observer_learn == "samples":
        return _thresholds_by_samples(runs, floor, params)
    return _thresholds_by_events(runs, floor, params)


def observer_estimates(det, logs, params):
    """The observer's estimates over the labelled logs with complete events: [(t, push, corner, over, log)]
    with (N,), (N, 2) arrays (the first sample's estimates are zeros), and the open-contact floor (ee, corner)."""
    dt = params.sim.dt
    floor = [0.0, 0.0]
    runs = []
    for lg in logs:
        ev = lg.events
        if not all(math.isfinite(ev[e]) for e in EVENTS):
            continue
        det.reset()
        n = len(lg)
        push, corner, over = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2), dtype=bool)
        for k in range(n):
            det.observe(float(lg.t[k]), lg.q[k], lg.qd[k], None, None if k == 0 else lg.u[k - 1])
            push[k], corner[k] = det.push, det.corner_force
            over[k] = det._corners(lg.q[k])[:, 0] >= det.mp.x_shelf
        t = np.asarray(lg.t, dtype=float)
        live = np.arange(n) >= 2
        free = live & (t < ev["first_ee_contact"] - 2 * dt)
        lift = live & (t > ev["grasp_complete"] + 0.01) & (t < ev["first_shelf_contact"] - 2 * dt)
        if free.any():
            floor[0] = max(floor[0], float(np.abs(push[free]).max()))
        c = np.abs(corner[lift])[over[lift]]
        if c.size:
            floor[1] = max(floor[1], float(c.max()))
        runs.append((t, push, corner, over, lg))
    return runs, floor


def pair_rule_events(t, on, start: int, delta_im: float) -> tuple[float | None, float | None]:
    """The rules 4-25/4-26 (or 4-27/4-28) of :class:`MomentumObserver` on (N, 2) contact estimates ``on``,
    from sample ``start``: (the first sample with either on, the first sample at which both have been on
    continuously for more than Delta_im since the start of their run, the run starting at or after the
    first), as times; None where the rule never fires. The same events as the observer's state machine
    (a test holds them equal)."""
    anyon = on[start:].any(axis=1)
    if not anyon.any():
        return None, None
    i0 = start + int(np.argmax(anyon))
    both = on[i0:].all(axis=1)
    if not both.any():
        return float(t[i0]), None
    edge = np.diff(np.concatenate([[False], both, [False]]).astype(np.int8))
    starts, ends = np.flatnonzero(edge == 1) + i0, np.flatnonzero(edge == -1) + i0
    done = np.searchsorted(t, t[starts] + delta_im + _T_TOL, side="right")
    ok = done < ends
    return float(t[i0]), (float(t[done[np.argmax(ok)]]) if ok.any() else None)


def observer_rule_events(t, push, corner, over, thresholds, delta_im: float, grasp: float | None = None
                         ) -> tuple[float | None, ...]:
    """The four events (:data:`~impact_lfd.log.EVENTS`) of :class:`MomentumObserver`'s rules (4-25..4-28) on
    offline estimates (a run of :func:`observer_estimates`) with ``thresholds`` = (end effector, corner) [N]:
    the end-effector rules from the second sample, the corner rules from the sample after ``grasp`` [s]
    (default: the rules' own grasp_complete, where the state machine starts them). None where a rule never
    fires."""
    first, done = pair_rule_events(t, push > thresholds[0], 1, delta_im)
    g = done if grasp is None else grasp
    if g is None:
        return first, done, None, None
    start = int(np.searchsorted(t, g + _T_TOL, side="right"))
    return (first, done) + pair_rule_events(t, (corner > thresholds[1]) & over, start, delta_im)


def _event_cost(runs, k: int, thr: float, params) -> float:
    """Sum over the runs of the clipped |detected - labelled| of the two events threshold ``k`` (0: end
    effectors, 1: corners) decides, with threshold ``thr``."""
    w = float(params.detector.match_window)
    dim = float(params.controller.delta_im)
    names = ("first_ee_contact", "grasp_complete") if k == 0 else ("first_shelf_contact", "placed")
    cost = 0.0
    for t, push, corner, over, lg in runs:
        if k == 0:
            got = pair_rule_events(t, push > thr, 1, dim)
        else:
            start = int(np.searchsorted(t, lg.events["grasp_complete"] + _T_TOL, side="right"))
            got = pair_rule_events(t, (corner > thr) & over, start, dim)
        for e, g in zip(names, got, strict=True):
            cost += w if g is None else min(w, abs(g - lg.events[e]))
    return cost


def _thresholds_by_events(runs, floor, params) -> tuple[float, float]:
    out = []
    n = int(params.detector.observer_learn_candidates)
    for k in range(2):
        x = np.concatenate([(r[1] if k == 0 else np.where(r[3], r[2], 0.0)).ravel() for r in runs])
        lo = max(floor[k], 1e-6)
        hi = max(float(x.max()), 2.0 * lo)
        cand = np.geomspace(lo, hi, n)
        cost = np.array([_event_cost(runs, k, float(c), params) for c in cand])
        # events come on the sampling grid: costs within `slack` samples per demonstration of the least are ties
        slack = float(params.detector.observer_learn_slack) * len(runs) * float(params.sim.dt)
        best = cost <= cost.min() + slack + 1e-12
        edge = np.diff(np.concatenate([[False], best, [False]]).astype(np.int8))
        s, e = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
        j = int(np.argmax(e - s))
        out.append(float(cand[(s[j] + e[j] - 1) // 2]))
    return out[0], out[1]


def _thresholds_by_samples(runs, floor, params) -> tuple[float, float]:
    from impact_lfd.kinematics import ee_alongside

    mp = params.model
    pad = float(params.detector.observer_learn_pad)
    xs: tuple[list, list] = ([], [])
    ys: tuple[list, list] = ([], [])
    for t, push, corner, over, lg in runs:
        ev = lg.events
        w1 = (t >= ev["first_ee_contact"] - pad) & (t <= ev["grasp_complete"] + pad)
        w2 = (t >= ev["first_shelf_contact"] - pad) & (t <= ev["placed"] + pad)
        w1[:2] = w2[:2] = False
        for n in np.flatnonzero(w1):
            al = ee_alongside(lg.q[n], mp)
            for j in range(2):
                xs[0].append(push[n, j])
                ys[0].append(bool(lg.delta[n, j] > 0 and al[j]))
        for n in np.flatnonzero(w2):
            for j in range(2):
                if over[n, j]:
                    xs[1].append(corner[n, j])
                    ys[1].append(bool(lg.delta[n, 2 + j] > 0))
    if not xs[0] or not xs[1]:
        raise InputError("learn_observer_thresholds: the demonstrations hold no impact-phase samples to classify")
    out = []
    for k in range(2):
        f = floor[k]
        x, y = np.array(xs[k]), np.array(ys[k], dtype=bool)
        cand = np.unique(np.concatenate([[f], x[x > f]]))
        xp, xn = np.sort(x[y]), np.sort(x[~y])
        # misclassified: contacts at or below the threshold, open contacts above it
        err = np.searchsorted(xp, cand, side="right") + (len(xn) - np.searchsorted(xn, cand, side="right"))
        out.append(float(cand[int(np.argmin(err))]))
    return out[0], out[1]


def _larger(x, on) -> str:
    """'left' or 'right': the one that is on, the larger if both are (ties: left)."""
    if on[0] and on[1]:
        return "left" if x[0] >= x[1] else "right"
    return "left" if on[0] else "right"


class JerkBound(KinematicDetector):
    """``jerk``: a bound on the jerk of the measured motion (section 5-2-1, the thesis's reference [11]).

    Reference [11] bounds the acceleration (or jerk) of the free motion and
    declares an impact when the measured motion leaves what the bound allows
    over one period. Here, per end effector and per bottom box corner (the
    corner's velocity from the box twist), the jerk is the second backward
    difference of the measured velocity over dt; the bounds are the largest
    jerk of the demonstrations where they are applied (end effectors in free
    motion, corners over the shelf while lifting) times ``jerk_margin``
    (:func:`learn_jerk_bounds`); without demonstrations, ``jerk_bound_ee`` and
    ``jerk_bound_corner``.

    The detector needs no model and no input, and knows no contact state: an
    impact is a sample above the bound. Events:
    first_ee_contact at the first end-effector impact; grasp_complete when both
    end effectors have had an impact and none has for Delta_im since the last
    (the end of the last micro impact plus Delta_im, as 4-26 counts from the
    start of the last run of contacts); first_shelf_contact at the first impact
    of a corner over the shelf; placed when both corners have had one and none
    for Delta_im.
    """

    name = "jerk"

    def __init__(self, params, bounds: tuple[float, float] | None = None):
        dp = params.detector
        self.bounds = tuple(float(b) for b in bounds) if bounds is not None else \
            (float(dp.jerk_bound_ee), float(dp.jerk_bound_corner))
        super().__init__(params)

    def _reset_state(self) -> None:
        self._v = []            # last velocities of the 4 points (EE 1, EE 2, corner 3, corner 4), (4, 2) each
        self.jerk = np.zeros(4)
        self._hit = np.zeros(2, dtype=bool)
        self._t_last: float | None = None

    def point_jerks(self, q, qd) -> np.ndarray:
        """|jerk| of EE 1, EE 2, corner 3, corner 4 at this sample (zeros for the first two samples)."""
        from impact_lfd.kinematics import corners_world

        c = corners_world(q, self.mp) - q[0:2]
        w = qd[2]
        vc = qd[0:2] + w * np.column_stack([-c[:, 1], c[:, 0]])
        v = np.vstack([qd[3:5], qd[5:7], vc])
        self._v.append(v)
        if len(self._v) > 3:
            self._v.pop(0)
        if len(self._v) < 3:
            return np.zeros(4)
        v2, v1, v0 = self._v
        j = (v0 - 2 * v1 + v2) / self.dt**2
        return np.linalg.norm(j, axis=1)

    def _step(self, t, q, qd, u) -> None:
        j = self.point_jerks(q, qd)
        self.jerk = j
        b_ee, b_c = self.bounds
        m = self.mode
        if m in (FREE, IMPACT1):
            spike = j[0:2] > b_ee
        elif m in (LIFT, IMPACT2):
            spike = (j[2:4] > b_c) & self.corners_over_shelf(q)[1]
        else:
            return
        if m in (FREE, LIFT):
            if spike.any():
                if m == FREE:
                    self.first_ee = _larger(j[0:2], spike)
                    self._enter(IMPACT1, "first_ee_contact", t)
                else:
                    self.first_corner = _larger(j[2:4], spike)
                    self._enter(IMPACT2, "first_shelf_contact", t)
                self._hit = spike.copy()
                self._t_last = t
            return
        if spike.any():
            self._hit |= spike
            self._t_last = t
        elif self._hit.all() and t - self._t_last > self.delta_im + _T_TOL:
            if m == IMPACT1:
                self._enter(LIFT, "grasp_complete", t)
            else:
                self._enter(DONE, "placed", t)
            self._hit[:] = False


def learn_jerk_bounds(logs, params) -> tuple[float, float]:
    """The ``jerk`` detector's bounds from demonstrations (with the params' sensor noise applied).

    End effectors: the largest jerk in free motion (before 2 samples ahead of
    first_ee_contact); corners: the largest jerk of a corner over the shelf in
    lifting (from 10 ms after grasp_complete to 2 samples ahead of
    first_shelf_contact), each times ``DetectorParams.jerk_margin``. The
    segments are the logs' (contact-derived) modes, the labels a demonstration
    comes with.
    """
    det = JerkBound(params)
    dt = params.sim.dt
    b_ee, b_c = 0.0, 0.0
    for lg in logs:
        det.reset()
        ev = lg.events
        t1 = ev["first_ee_contact"] - 2 * dt
        g0 = ev["grasp_complete"] + 0.01
        s1 = ev["first_shelf_contact"] - 2 * dt
        for n in range(len(lg)):
            t = float(lg.t[n])
            q = np.array(lg.q[n], float)
            qd = np.array(lg.qd[n], float)
            sp, sv = det.noise
            if sp > 0:
                q += det._rng.normal(0.0, sp, q.shape)
            if sv > 0:
                qd += det._rng.normal(0.0, sv, qd.shape)
            j = det.point_jerks(q, qd)
            if n < 2:
                continue
            if t < t1:
                b_ee = max(b_ee, float(j[0:2].max()))
            elif g0 < t < s1:
                over = det.corners_over_shelf(q)[1]
                if over.any():
                    b_c = max(b_c, float(j[2:4][over].max()))
    k = params.detector.jerk_margin
    if b_ee == 0.0 or b_c == 0.0:
        raise InputError("learn_jerk_bounds: the demonstrations hold no free motion or no lifting over the shelf")
    return b_ee * k, b_c * k


def detect_offline(detector, log) -> dict:
    """Run ``detector`` over a logged rollout (t, q, qd, u only; contacts=None).

    Returns: {"events": {name: time or None}, "first_ee", "first_corner", "mode": (N, 2) int array}.
    """
    detector.reset()
    n = len(log)
    modes = np.zeros((n, 2), dtype=np.int64)
    for k in range(n):
        u = None if k == 0 else log.u[k - 1]
        modes[k] = detector.observe(float(log.t[k]), log.q[k], log.qd[k], None, u)
    return {"events": {e: (None if math.isnan(v) else float(v)) for e, v in detector.events.items()},
            "first_ee": detector.first_ee, "first_corner": detector.first_corner, "mode": modes}


def kinematic_names() -> list[str]:
    """The registered detectors that need no contacts (all but ``contact``)."""
    from impact_lfd.registry import DETECTORS

    return [n for n in DETECTORS.names("kinematic")]
