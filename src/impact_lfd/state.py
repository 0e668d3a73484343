"""Coordinates, state and contact readout shared by every module.

The generalized coordinates follow Table 4-2 of the thesis:
``q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2]`` (the thesis's y is MuJoCo's z).
Use the named slices below everywhere; never index ``q`` with bare numbers.

Contact indices follow the thesis: 0 and 1 are end effectors 1 (left) and 2
(right) on the box's sides, 2 and 3 are the box's bottom-left corner p_3 and
bottom-right corner p_4 against the floor or the shelf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Q_NAMES: tuple[str, ...] = ("x_b", "y_b", "theta_b", "x_1", "y_1", "x_2", "y_2")
U_NAMES: tuple[str, ...] = ("u_1x", "u_1y", "u_2x", "u_2y")
CONTACT_NAMES: tuple[str, ...] = ("ee1", "ee2", "corner_left", "corner_right")
NQ = 7
NU = 4

BOX = slice(0, 3)       # q_b = [x_b, y_b, theta_b]
BOX_POS = slice(0, 2)   # [x_b, y_b]
THETA = 2               # theta_b
EE = slice(3, 7)        # q_ee = [x_1, y_1, x_2, y_2]
EE1 = slice(3, 5)       # p_1 = [x_1, y_1]
EE2 = slice(5, 7)       # p_2 = [x_2, y_2]
U1 = slice(0, 2)        # u_1 in u = [u_1x, u_1y, u_2x, u_2y]
U2 = slice(2, 4)
C_EE = slice(0, 2)      # end-effector contacts in a (4,) contact array
C_CORNER = slice(2, 4)  # corner contacts in a (4,) contact array


@dataclass
class State:
    """Plant state.

    Attributes:
        q: generalized positions, shape (7,), order of :data:`Q_NAMES` [m, rad].
        qd: generalized velocities, shape (7,) [m/s, rad/s].
        t: time [s].
    """

    q: np.ndarray
    qd: np.ndarray
    t: float = 0.0

    def copy(self) -> State:
        return State(np.array(self.q, dtype=float), np.array(self.qd, dtype=float), float(self.t))


@dataclass
class Contacts:
    """Contact readout in the thesis's frames and sign conventions.

    All arrays have shape (4,), indexed as :data:`CONTACT_NAMES`.

    Attributes:
        delta: indentations delta_1..delta_4 (eqs. 4-6, 4-7, 4-9, 4-10) [m];
            positive means contact.
        delta_dot: their time derivatives [m/s].
        lambda_N: normal force magnitudes (>= 0) [N]. For the end effectors
            this is lambda_N,z of eq. (4-3), for the corners lambda_N,z of (4-8).
        lambda_T: tangential forces [N]. End effectors: lambda_T,z of (4-3),
            the force on the box along the box's +y axis (frame B). Corners:
            lambda_T,z of (4-8), the force on the box along world x is
            -lambda_T,z.
        on_shelf: for the corners, whether the shelf (True) or the floor
            (False) is the active surface (4-9, 4-10); False for the end effectors.
        ee_alongside: shape (2,) bool, whether each end effector is level with
            its side of the box (:func:`impact_lfd.kinematics.ee_alongside`);
            None means both are.
    """

    delta: np.ndarray
    delta_dot: np.ndarray
    lambda_N: np.ndarray
    lambda_T: np.ndarray
    on_shelf: np.ndarray
    ee_alongside: np.ndarray | None = None

    def ee_touching(self) -> np.ndarray:
        """Per end effector, shape (2,) bool: delta_j > 0 while level with its side."""
        on = np.asarray(self.delta[:2]) > 0.0
        return on if self.ee_alongside is None else on & np.asarray(self.ee_alongside, dtype=bool)

    def both_ee_touching(self) -> bool:
        """``all(ee_touching())`` on floats (the control loop asks it every step until the grasp)."""
        d1, d2 = np.asarray(self.delta[:2], dtype=float).tolist()
        if not (d1 > 0.0 and d2 > 0.0):
            return False
        return self.ee_alongside is None or all(np.asarray(self.ee_alongside, dtype=bool).tolist())


def check_box_force(f_box, t: float) -> np.ndarray:
    """``f_box`` of ``Plant.step`` as a finite (3,) array [N, N, N m]; raises SimulationDiverged."""
    from impact_lfd.errors import SimulationDiverged

    f = np.asarray(f_box, dtype=float).reshape(-1)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise SimulationDiverged(f"box force f_box must be 3 finite numbers [f_x, f_y, tau], got {f_box!r}", t=t)
    return f


def check_input(u, t: float, q=None, qd=None) -> np.ndarray:
    """``u`` of ``Plant.step`` as a (4,) float array.

    Raises:
        InputError: u is not 4 numbers (a caller's mistake).
        SimulationDiverged: u holds NaN/Inf (a numerical failure upstream).
    """
    from impact_lfd.errors import InputError, SimulationDiverged

    a = np.asarray(u, dtype=float)
    if a.shape != (NU,):
        raise InputError(f"input u must have shape ({NU},) [u_1x, u_1y, u_2x, u_2y] in N, got shape {a.shape}")
    if not (np.isfinite(a).all()):
        raise SimulationDiverged(f"input u = {a.tolist()} has NaN/Inf", t=t, q=q, qd=qd)
    return a


class Plant:
    """Interface of a plant: MuJoCo (:class:`impact_lfd.plant.MujocoPlant`) or
    the thesis's ODE model (:class:`impact_lfd.ode.OdePlant`).

    ``step(u, f_box=None)`` advances one control period ``params.sim.dt`` with
    the input ``u = [u_1x, u_1y, u_2x, u_2y]`` [N] held constant and, if given,
    an external generalized force ``f_box = [f_x, f_y, tau]`` [N, N, N m] on
    the box coordinates [x_b, y_b, theta_b] (scenario disturbances).
    """

    name: str = "plant"

    def reset(self, state: State) -> None:
        raise NotImplementedError

    def step(self, u: np.ndarray, f_box: np.ndarray | None = None) -> None:
        raise NotImplementedError

    @property
    def state(self) -> State:
        raise NotImplementedError

    def read_state(self, q_out: np.ndarray, qd_out: np.ndarray) -> float:
        """Write q, qd into the given (7,) arrays and return t (the rollout's per-step read)."""
        s = self.state
        q_out[...] = s.q
        qd_out[...] = s.qd
        return float(s.t)

    def contacts(self) -> Contacts:
        raise NotImplementedError

    def sample_times(self, t: float, n: int) -> list[float] | None:
        """The times of the n samples from t on (t first) as this plant's clock will read them, one
        control period apart (:func:`clock_times`), or None where the plant cannot say. Time-indexed
        references evaluate ahead at them in batches (:class:`impact_lfd.promp.ScalarEvaluator`): a
        wrong answer costs time, never a value."""
        return None


def clock_times(t: float, n: int, h: float, k: int = 1) -> list[float]:
    """n sample times from t on (t first) of a clock that adds ``h`` to itself ``k`` times per period, on
    floats: the same bits as the clock's own additions (``Plant.sample_times``)."""
    out = [t]
    for _ in range(n - 1):
        for _ in range(k):
            t += h
        out.append(t)
    return out
