"""The rotations explorer (discussion points 2.6.3 a-c and 2.6.4 a-b).

For a roll ``gamma``, pitch ``beta`` and yaw ``alpha`` (intrinsic z-y'-x'' Euler angles,
sec. 2.3.1), :func:`explore_rotation` returns every matrix of sec. 2.3.1 and 2.4.2:

* the three coordinate rotations of Figure 2.6: ``(A1)R(I)`` (eq. 2.1, yaw about
  ``z^(I)``), ``(A2)R(A1)`` (pitch about ``y^(A1)``) and ``(B)R(A2)`` (roll about
  ``x^(A2)``). Each is *passive*: it turns the coordinates, so a vector fixed in space is
  seen turned the other way (2.6.3 a: ``(A1)R(I)`` is the active rotation by ``-alpha``);
* their product in the script's order, ``(B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I)`` (eq. 2.2),
  and its transpose ``(I)R(B)`` (eq. 2.3); the same three matrices multiplied in the other
  order (roll first: the intrinsic x-y'-z'' angles of sec. 2.3.3) and the difference, which
  is not zero (2.6.3 b: rotations do not commute);
* ``T(psi)`` of eq. 2.11 with ``det T = cos(beta)``, and ``T^-1`` of eq. 2.13, or why it does
  not exist (2.6.4 a-b);
* the intermediate frames ``A1`` and ``A2`` (and ``I``, ``B``) as axes in inertial
  coordinates, for a 3D view of Figure 2.6;
* gimbal lock (sec. 2.3.2, 2.6.3 c): at pitch +-90 deg the roll axis ``x''`` lies on the
  yaw axis ``z``, so roll and yaw turn about one line and ``R`` depends on one combination
  of them only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SingularityError
from ..rotation import SINGULAR_COS_PITCH, euler_rate_matrix, euler_rate_matrix_inv

#: the script's order and the other one, as the products of the single-axis matrices
ORDER = "intrinsic (z, y', x''): yaw, then pitch, then roll; (B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I) (eq. 2.2)"
OTHER_ORDER = "intrinsic (x, y', z''): roll, then pitch, then yaw (sec. 2.3.3); the same matrices in reverse order"
#: below this |cos(pitch)| the explorer says the attitude is near gimbal lock (T^-1 has entries above 20)
NEAR_LOCK_COS = 0.05


def yaw_matrix(alpha: float) -> np.ndarray:
    """``(A1)R(I)``, eq. 2.1: coordinates in ``I`` to coordinates in ``A1`` (yaw ``alpha`` about ``z^(I)``)."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def pitch_matrix(beta: float) -> np.ndarray:
    """``(A2)R(A1)`` of Figure 2.6 (pitch ``beta`` about ``y^(A1)``)."""
    c, s = np.cos(beta), np.sin(beta)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def roll_matrix(gamma: float) -> np.ndarray:
    """``(B)R(A2)`` of Figure 2.6 (roll ``gamma`` about ``x^(A2)``)."""
    c, s = np.cos(gamma), np.sin(gamma)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


@dataclass(frozen=True)
class GimbalLock:
    """How close the attitude is to gimbal lock (sec. 2.3.2, 2.6.3 c, 2.6.4 b).

    Attributes
    ----------
    locked : bool
        ``|cos(pitch)|`` below :data:`~nrotor_core.rotation.SINGULAR_COS_PITCH`: pitch at +-90 deg.
    near : bool
        ``|cos(pitch)|`` below :data:`NEAR_LOCK_COS`.
    cos_pitch : float
        ``det T(psi)`` (eq. 2.11).
    axes : tuple of str
        The two axes that coincide at the lock: the roll axis ``x''`` (``x^(A2) = x^(B)``)
        and the yaw axis ``z`` (``z^(I) = z^(A1)``).
    axis_angle_deg : float
        The angle between the roll axis and the line of the yaw axis [deg]: ``90 - |pitch|``
        for a pitch within +-90 deg; 0 at the lock.
    alignment : int
        At the lock, +1 where the roll axis points along ``+z^(I)`` (pitch -90 deg), -1 where
        it points along ``-z^(I)`` (pitch +90 deg); 0 otherwise.
    combination : str
        At the lock, the one combination of roll and yaw that ``R`` depends on: ``"roll - yaw"``
        (pitch +90 deg) or ``"roll + yaw"`` (pitch -90 deg); empty otherwise.
    text : str
        The same in words.
    """

    locked: bool
    near: bool
    cos_pitch: float
    axes: tuple = ("x'' (roll axis, x^(A2) = x^(B))", "z (yaw axis, z^(I) = z^(A1))")
    axis_angle_deg: float = 90.0
    alignment: int = 0
    combination: str = ""
    text: str = ""

    def to_dict(self) -> dict:
        return {"locked": self.locked, "near": self.near, "cos_pitch": self.cos_pitch, "axes": list(self.axes),
                "axis_angle_deg": self.axis_angle_deg, "alignment": self.alignment,
                "combination": self.combination, "text": self.text}  # fmt: skip


@dataclass(frozen=True)
class RotationReport:
    """The matrices of sec. 2.3.1 and 2.4.2 for one attitude (see the module docstring).

    Attributes
    ----------
    roll, pitch, yaw : float
        ``gamma, beta, alpha`` [rad].
    R_yaw, R_pitch, R_roll : (3, 3) ndarray
        ``(A1)R(I)`` (eq. 2.1), ``(A2)R(A1)``, ``(B)R(A2)`` (Figure 2.6).
    B_R_I, I_R_B : (3, 3) ndarray
        Their product in the script's order (eq. 2.2) and its transpose (eq. 2.3).
    B_R_I_other : (3, 3) ndarray
        ``R_yaw R_pitch R_roll``: the same matrices in the other order (:data:`OTHER_ORDER`).
    difference : (3, 3) ndarray
        ``B_R_I - B_R_I_other``.
    commute : bool
        The two orders agree (to 1e-12): only when at most one angle turns, or by coincidence.
    T : (3, 3) ndarray
        ``T(psi)`` of eq. 2.11, ``omega = T psi_dot``.
    det_T : float
        ``det T``, which is ``cos(pitch)``.
    T_inv : (3, 3) ndarray or None
        ``T^-1(psi)`` of eq. 2.13; None at gimbal lock.
    T_inv_reason : str
        Why ``T_inv`` is None (empty otherwise).
    frames : dict
        ``{"I", "A1", "A2", "B"}`` -> (3, 3): each frame's x, y and z axes (the columns) in
        inertial coordinates: ``(I)R(F)``.
    gimbal_lock : GimbalLock
    notes : tuple of str
        The discussion points the numbers answer, in words.
    """

    roll: float
    pitch: float
    yaw: float
    R_yaw: np.ndarray
    R_pitch: np.ndarray
    R_roll: np.ndarray
    B_R_I: np.ndarray
    I_R_B: np.ndarray
    B_R_I_other: np.ndarray
    difference: np.ndarray
    commute: bool
    T: np.ndarray
    det_T: float
    T_inv: np.ndarray | None
    T_inv_reason: str
    frames: dict
    gimbal_lock: GimbalLock
    notes: tuple = field(default_factory=tuple)

    def to_dict(self) -> dict:
        """Plain JSON data (matrices as lists of rows)."""
        m = lambda a: None if a is None else np.asarray(a, dtype=float).tolist()  # noqa: E731
        return {
            "angles": {"roll": self.roll, "pitch": self.pitch, "yaw": self.yaw},
            "order": ORDER,
            "other_order": OTHER_ORDER,
            "R_yaw": m(self.R_yaw),
            "R_pitch": m(self.R_pitch),
            "R_roll": m(self.R_roll),
            "B_R_I": m(self.B_R_I),
            "I_R_B": m(self.I_R_B),
            "B_R_I_other": m(self.B_R_I_other),
            "difference": m(self.difference),
            "commute": self.commute,
            "T": m(self.T),
            "det_T": self.det_T,
            "T_inv": m(self.T_inv),
            "T_inv_reason": self.T_inv_reason,
            "frames": {k: m(v) for k, v in self.frames.items()},
            "gimbal_lock": self.gimbal_lock.to_dict(),
            "notes": list(self.notes),
        }


def _gimbal_lock(pitch: float, I_R_B: np.ndarray) -> GimbalLock:
    cb = float(np.cos(pitch))
    along = float(I_R_B[2, 0])  # z^(I) . x^(B) = -sin(pitch)
    angle = float(np.degrees(np.arccos(min(1.0, abs(along)))))
    locked = abs(cb) < SINGULAR_COS_PITCH
    near = abs(cb) < NEAR_LOCK_COS
    if locked:
        alignment = 1 if along > 0 else -1
        combination = "roll - yaw" if alignment < 0 else "roll + yaw"
        side = "-z^(I) (down)" if alignment < 0 else "+z^(I) (up)"
        text = (f"gimbal lock: pitch {np.degrees(pitch):+.6g} deg puts the roll axis x'' on the yaw axis z, pointing "
                f"along {side}; roll and yaw turn about the same line, so R depends on {combination} only and one "
                "degree of freedom is lost (sec. 2.3.2); det T = cos(pitch) = 0: T^-1 does not exist (2.6.4 b)")  # fmt: skip
        return GimbalLock(True, True, cb, axis_angle_deg=angle, alignment=alignment, combination=combination, text=text)
    text = (f"no gimbal lock: the roll axis x'' is {angle:.4g} deg off the yaw axis z (they coincide at pitch "
            "+-90 deg)")  # fmt: skip
    if near:
        text += f"; near it: det T = cos(pitch) = {cb:.3g}, so T^-1 has entries up to {1 / abs(cb):.3g}"
    return GimbalLock(False, near, cb, axis_angle_deg=angle, text=text)


def explore_rotation(roll: float, pitch: float, yaw: float) -> RotationReport:
    """Every matrix of sec. 2.3.1 and 2.4.2 at ``psi = (roll, pitch, yaw)`` [rad] (see the module docstring)."""
    roll, pitch, yaw = float(roll), float(pitch), float(yaw)
    R_yaw, R_pitch, R_roll = yaw_matrix(yaw), pitch_matrix(pitch), roll_matrix(roll)
    B_R_I = R_roll @ R_pitch @ R_yaw
    other = R_yaw @ R_pitch @ R_roll
    difference = B_R_I - other
    psi = (roll, pitch, yaw)
    T = euler_rate_matrix(psi)
    try:
        T_inv, reason = euler_rate_matrix_inv(psi), ""
    except SingularityError as err:
        T_inv, reason = None, str(err)
    frames = {"I": np.eye(3), "A1": R_yaw.T, "A2": (R_pitch @ R_yaw).T, "B": B_R_I.T}
    lock = _gimbal_lock(pitch, B_R_I.T)
    commute = bool(np.max(np.abs(difference)) <= 1e-12)
    if commute:
        order = "2.6.3 b: the two orders happen to agree at these angles (try two nonzero angles)"
    else:
        order = (f"2.6.3 b: the order matters: the other order differs by up to {np.max(np.abs(difference)):.3g} "
                 "in an entry; rotation matrices do not commute")  # fmt: skip
    notes = (
        "2.6.3 a: (A1)R(I) turns the coordinates, not the vector: A1 is I turned by +yaw about z, so a vector fixed "
        "in space has coordinates turned by -yaw in A1; (A1)R(I) is the active rotation by -yaw, the transpose of "
        "the active one by +yaw",
        order,
        "2.6.3 c / 2.6.4 b: " + lock.text,
    )
    return RotationReport(roll, pitch, yaw, R_yaw, R_pitch, R_roll, B_R_I, B_R_I.T, other, difference, commute, T,
                          float(np.linalg.det(T)), T_inv, reason, frames, lock, notes)  # fmt: skip


__all__ = ["NEAR_LOCK_COS", "ORDER", "OTHER_ORDER", "GimbalLock", "RotationReport", "explore_rotation",
           "pitch_matrix", "roll_matrix", "yaw_matrix"]  # fmt: skip
