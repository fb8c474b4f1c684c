"""The reference model in pieces, the common mistakes planted into it, and recognising them.

The equations of motion (eq. 2.15) are written here as pipelines of pieces over many cases
at once: translation (eq. 2.4, 2.5), body torques (eq. 2.8's right-hand side, Figure 3.20),
body-rate dynamics (eq. 2.8 / 3.2) and the Euler-angle accelerations (eq. 2.10-2.14, A.6).
Each piece sits in a **slot**; a slot's first variant is the script's, the others are the
mistakes students make in that piece (written as a small change of the reference piece).

A student's output is *recognised* when it equals the pipeline with some mistakes planted,
at every case, to the same tolerance as the check itself (:func:`recognise`): the diagnosis
is an exact match, never a guess from the size of the error. The fewest mistakes that explain
the output are reported; several slots may be wrong at once (up to :data:`MAX_MISTAKES`).

With no mistake planted, the pipelines are :func:`nrotor_core.dynamics.state_derivative`
(tested to rounding), so what is planted is a change of the reference model itself.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..rotation import euler_rate_matrix, euler_rate_matrix_dot, euler_rate_matrix_inv, rotation_matrix

#: most mistakes combined when looking for an explanation of one block
MAX_MISTAKES = 3
_TINY = 1e-300


@dataclass(frozen=True)
class Variant:
    """One way of writing a piece: ``key`` ``"ok"`` is the script's; ``text`` says what is wrong and the fix."""

    key: str
    text: str


@dataclass(frozen=True)
class Slot:
    """A piece of the model and its variants (the first is the script's)."""

    name: str
    piece: str
    variants: tuple[Variant, ...]

    def variant(self, key: str) -> Variant:
        return next(v for v in self.variants if v.key == key)


@dataclass(frozen=True)
class Mistake:
    """A recognised mistake: ``key`` is ``"<slot>.<variant>"`` (e.g. ``"rotation.transposed"``)."""

    key: str
    piece: str
    text: str


_OK = Variant("ok", "as in the script")


def _slot(name, piece, **variants):
    return Slot(name, piece, (_OK, *(Variant(k, t) for k, t in variants.items())))


# ---------------------------------------------------------------------------- the catalogue
ROTATION = _slot(
    "rotation", "(I)R(B)(psi) of eq. 2.3",
    transposed="the rotation matrix is transposed: (B)R(I) of eq. 2.2 (inertial to body) is used where eq. 2.5 "
               "needs (I)R(B) = ((B)R(I))^T of eq. 2.3 (body to inertial)",
    extrinsic="the rotations are multiplied in extrinsic z-y-x order, R_x(roll) R_y(pitch) R_z(yaw): the angles "
              "are intrinsic z-y'-x'' (sec. 2.3.1), so (I)R(B) = R_z(yaw) R_y(pitch) R_x(roll) (eq. 2.3)",
    extrinsic_transposed="the rotation matrix is built in extrinsic order and transposed, (R_x(roll) R_y(pitch) "
                         "R_z(yaw))^T: use (I)R(B) = R_z(yaw) R_y(pitch) R_x(roll) of eq. 2.3 (intrinsic "
                         "z-y'-x'', sec. 2.3.1)",
    not_rotated="the thrust is not rotated into the inertial frame: [0, 0, sum f_i] is in body coordinates "
                "(eq. 2.4) and eq. 2.5 multiplies it by (I)R(B)(psi)",
)  # fmt: skip
GRAVITY = _slot(
    "gravity", "f_gravity of eq. 2.4",
    sign="gravity has the wrong sign: z^(I) points up, against gravity (sec. 2.1), so f_gravity = [0, 0, -m g] "
         "(eq. 2.4)",
    no_mass="the gravity force is written [0, 0, -g]: as a force it is [0, 0, -m g] (eq. 2.4), divided by m "
            "with the thrust in eq. 2.5",
    missing="gravity is missing: eq. 2.5 adds f_gravity = [0, 0, -m g] to the rotated thrust",
    hard_coded="g is a number in the code (9.81), not params.g: one vehicle of the check flies where "
               "g = 3.71 m/s^2",
)  # fmt: skip
MASS = _slot(
    "mass", "the division by m in eq. 2.5",
    missing="the forces are not divided by the mass: p_ddot = (R f_thrust + f_gravity) / m (eq. 2.5)",
)  # fmt: skip
TAU_X = _slot(
    "tau_x", "tau_x = sum f_i y_i (eq. 2.8, Figure 2.3)",
    sign="tau_x has the wrong sign: the moment about x^(B) is + f_i y_i (Figure 2.3, eq. 2.8)",
    uses_x="tau_x is computed from x_i: the moment about x^(B) is f_i y_i (Figure 2.3); layout row 0 is x_i, "
           "row 1 y_i, row 2 c_i",
)  # fmt: skip
TAU_Y = _slot(
    "tau_y", "tau_y = -sum f_i x_i (eq. 2.8, Figure 2.3)",
    sign="tau_y has the wrong sign: the moment about y^(B) is - f_i x_i (Figure 2.3, eq. 2.8)",
    uses_y="tau_y is computed from y_i: the moment about y^(B) is -f_i x_i (Figure 2.3); layout row 0 is x_i, "
           "row 1 y_i, row 2 c_i",
)  # fmt: skip
TAU_Z = _slot(
    "tau_z", "tau_z = sum c_i f_i (eq. 2.8)",
    sign="the yaw torque has the wrong sign: tau_z = + sum c_i f_i with each c_i as given (its sign is the "
         "rotor's spin direction, sec. 2.2; eq. 2.8)",
)  # fmt: skip
INERTIA = _slot(
    "inertia", "J^-1 in eq. 3.2",
    not_inverted="the bracket is multiplied by J where J^-1 belongs: omega_dot = J^-1 (tau - omega x J omega) "
                 "(eq. 3.2)",
    diagonal="the inertia is treated as diagonal (dividing by J_x, J_y, J_z as in eq. 2.9): two vehicles of the "
             "check have products of inertia, use the full J^-1 (eq. 3.2)",
)  # fmt: skip
GYRO = _slot(
    "gyroscopic", "omega x J omega in eq. 2.8",
    missing="the term omega x J omega is missing: J omega_dot + omega x J omega = tau (eq. 2.8), so omega_dot = "
            "J^-1 (tau - omega x J omega) (eq. 3.2); it matters whenever the vehicle turns",
    sign="omega x J omega has the wrong sign (or the cross product's order is swapped, (J omega) x omega = "
         "-(omega x J omega)): omega_dot = J^-1 (tau - omega x J omega) (eq. 3.2)",
    outside="J^-1 multiplies only the torques: it multiplies the whole bracket, omega_dot = J^-1 (tau - omega x "
            "J omega) (eq. 3.2)",
)  # fmt: skip
GYRO_OMEGA = _slot(
    "body_rates", "omega = T(psi) psi_dot (eq. 2.10)",
    psi_dot="omega x J omega is computed with the Euler-angle rates psi_dot: the body rates are omega = "
            "T(psi) psi_dot (eq. 2.10, T of eq. 2.11)",
)  # fmt: skip
EULER = _slot(
    "euler_map", "T^-1(psi) in eq. 2.14",
    T="T(psi) is used where T^-1(psi) belongs: psi_ddot = T^-1(psi) (omega_dot - T_dot psi_dot) (eq. 2.14, "
      "T^-1 of eq. 2.13)",
    none="omega_dot is not transformed: it is in body axes, and psi_ddot = T^-1(psi) (omega_dot - T_dot "
         "psi_dot) (eq. 2.14, T^-1 of eq. 2.13)",
    transposed="T^-1(psi) is transposed: use the matrix of eq. 2.13 as printed",
)  # fmt: skip
TDOT = _slot(
    "t_dot", "the T_dot(psi, psi_dot) psi_dot term of eq. 2.14",
    missing="the T_dot(psi, psi_dot) psi_dot term of eq. 2.14 is missing: psi_ddot = T^-1(psi) (omega_dot - "
            "T_dot psi_dot), with T_dot of eq. A.6",
    sign="the T_dot psi_dot term has the wrong sign: psi_ddot = T^-1(psi) (omega_dot - T_dot(psi, psi_dot) "
         "psi_dot) (eq. 2.14)",
)  # fmt: skip
# the matrices of sec. 2.3-2.4 checked on their own (block-by-block, sec. 3.1.4)
T_MATRIX = _slot(
    "t_matrix", "T(psi) of eq. 2.11",
    inverse="this is T^-1(psi) of eq. 2.13: T(psi) of eq. 2.11 maps Euler-angle rates to body rates, "
            "omega = T(psi) psi_dot (eq. 2.10)",
    transposed="T(psi) is transposed: use the matrix of eq. 2.11 as printed",
)  # fmt: skip
T_INVERSE = _slot(
    "t_inverse", "T^-1(psi) of eq. 2.13",
    not_inverted="this is T(psi) of eq. 2.11, not its inverse T^-1(psi) of eq. 2.13",
    transposed="T^-1(psi) is transposed: use the matrix of eq. 2.13 as printed",
)  # fmt: skip
T_DERIVATIVE = _slot(
    "t_derivative", "T_dot(psi, psi_dot) of eq. A.6",
    transposed="T_dot is transposed: use the matrix of eq. A.6, the time derivative of T(psi) of eq. 2.11 "
               "element by element",
    sign="T_dot has the wrong sign: it is d/dt T(psi) of eq. 2.11 (eq. A.6)",
)  # fmt: skip

#: every slot, for listing the mistakes the check recognises
SLOTS = (ROTATION, GRAVITY, MASS, TAU_X, TAU_Y, TAU_Z, INERTIA, GYRO, GYRO_OMEGA, EULER, TDOT, T_MATRIX, T_INVERSE,
         T_DERIVATIVE)  # fmt: skip


def catalogue() -> list[Mistake]:
    """Every mistake the check recognises (one per slot variant other than the script's)."""
    return [Mistake(f"{s.name}.{v.key}", s.piece, v.text) for s in SLOTS for v in s.variants[1:]]


# ---------------------------------------------------------------------------- the pieces
def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _mv(M, v):
    return np.einsum("kij,kj->ki", M, v)


def _norm(M):
    """Infinity norm per case of (K, 3) vectors or (K, 3, 3) matrices."""
    if M.ndim == 2:
        return np.max(np.abs(M), axis=1)
    return np.max(np.sum(np.abs(M), axis=2), axis=1)


@dataclass(frozen=True, eq=False)
class Pieces:
    """The pieces of eq. 2.15 at ``K`` cases (states, thrusts, vehicles), as arrays.

    Built by :meth:`build`; the rotation, ``T``, ``T^-1`` and ``T_dot`` matrices are those of
    :mod:`nrotor_core.rotation`, the extrinsic product is built from the elementary rotations.
    """

    p_dot: np.ndarray  # (K, 3)
    psi: np.ndarray  # (K, 3)
    psi_dot: np.ndarray  # (K, 3)
    f_total: np.ndarray  # (K,)
    sum_fx: np.ndarray  # (K,) sum f_i x_i
    sum_fy: np.ndarray  # (K,) sum f_i y_i
    sum_fc: np.ndarray  # (K,) sum f_i c_i
    torque_scale: np.ndarray  # (K,) sum |f_i| (|x_i| + |y_i| + |c_i|)
    mass: np.ndarray  # (K,)
    g: np.ndarray  # (K,)
    J: np.ndarray  # (K, 3, 3)
    J_inv: np.ndarray  # (K, 3, 3)
    R: np.ndarray  # (K, 3, 3)
    R_extrinsic: np.ndarray
    T: np.ndarray
    T_inv: np.ndarray
    T_dot: np.ndarray
    omega: np.ndarray  # (K, 3) = T psi_dot

    @classmethod
    def build(cls, states, thrusts, params) -> Pieces:
        """From the cases: ``states`` (K, 12), ``thrusts`` (K sequences, one per rotor), ``params``
        (K :class:`~nrotor_core.exercises.params.EomParams`)."""
        states = np.asarray(states, dtype=float)
        psi, psi_dot = states[:, 6:9], states[:, 9:12]
        sums = np.array([[f.sum(), f @ p.layout[0], f @ p.layout[1], f @ p.layout[2],
                          np.abs(f) @ np.abs(p.layout).sum(axis=0)] for f, p in zip(thrusts, params, strict=True)])  # fmt: skip
        R = np.array([rotation_matrix(a) for a in psi])
        T = np.array([euler_rate_matrix(a) for a in psi])
        return cls(
            p_dot=states[:, 3:6], psi=psi, psi_dot=psi_dot,
            f_total=sums[:, 0], sum_fx=sums[:, 1], sum_fy=sums[:, 2], sum_fc=sums[:, 3], torque_scale=sums[:, 4],
            mass=np.array([p.mass for p in params]), g=np.array([p.g for p in params]),
            J=np.array([p.inertia for p in params]), J_inv=np.array([p.inertia_inv for p in params]),
            R=R, R_extrinsic=_rx(psi[:, 0]) @ _ry(psi[:, 1]) @ _rz(psi[:, 2]),
            T=T, T_inv=np.array([euler_rate_matrix_inv(a) for a in psi]),
            T_dot=np.array([euler_rate_matrix_dot(a, d) for a, d in zip(psi, psi_dot, strict=True)]),
            omega=_mv(T, psi_dot),
        )  # fmt: skip

    def __len__(self) -> int:
        return len(self.f_total)


# ---------------------------------------------------------------------------- pipelines
def _eye(K):
    return np.broadcast_to(np.eye(3), (K, 3, 3))


def _rotation_matrix(P: Pieces, key: str):
    return {"ok": P.R, "transposed": np.swapaxes(P.R, 1, 2), "extrinsic": P.R_extrinsic,
            "extrinsic_transposed": np.swapaxes(P.R_extrinsic, 1, 2), "not_rotated": _eye(len(P))}[key]  # fmt: skip


def translation(P: Pieces, c: dict):
    """``p_ddot`` of eq. 2.5 without drag (eq. 2.15a), with the mistakes ``c`` planted; (value, scale)."""
    R = _rotation_matrix(P, c.get("rotation", "ok"))
    thrust = R[:, :, 2] * P.f_total[:, None]  # R [0, 0, sum f_i]
    g = 9.81 if c.get("gravity") == "hard_coded" else P.g
    fg = {"ok": -P.mass * g, "hard_coded": -P.mass * g, "sign": P.mass * g, "no_mass": -P.g,
          "missing": np.zeros(len(P))}[c.get("gravity", "ok")]  # fmt: skip
    div = P.mass if c.get("mass", "ok") == "ok" else np.ones(len(P))
    value = (thrust + np.stack([0 * fg, 0 * fg, fg], axis=1)) / div[:, None]
    scale = (np.abs(P.f_total) + np.abs(fg)) / div
    return value, scale


def torques(P: Pieces, c: dict):
    """``tau^(B)`` of eq. 2.8 (Figure 3.20) with the mistakes ``c``; (value, scale)."""
    tx = {"ok": P.sum_fy, "sign": -P.sum_fy, "uses_x": P.sum_fx}[c.get("tau_x", "ok")]
    ty = {"ok": -P.sum_fx, "sign": P.sum_fx, "uses_y": -P.sum_fy}[c.get("tau_y", "ok")]
    tz = {"ok": P.sum_fc, "sign": -P.sum_fc}[c.get("tau_z", "ok")]
    return np.stack([tx, ty, tz], axis=1), P.torque_scale


def _omega_dot(P: Pieces, c: dict, omega):
    tau, tau_scale = torques(P, c)
    inv = c.get("inertia", "ok")
    M = {"ok": P.J_inv, "not_inverted": P.J,
         "diagonal": np.einsum("ki,ij->kij", 1.0 / np.einsum("kii->ki", P.J), np.eye(3))}[inv]  # fmt: skip
    w = P.psi_dot if c.get("body_rates", "ok") == "psi_dot" else omega
    cross = np.cross(w, _mv(P.J, w))
    gyro = {"ok": -_mv(M, cross), "missing": np.zeros_like(cross), "sign": _mv(M, cross),
            "outside": -cross}[c.get("gyroscopic", "ok")]  # fmt: skip
    value = _mv(M, tau) + gyro
    scale = _norm(M) * tau_scale + _norm(gyro)
    return value, scale


def body_rates_derivative(P: Pieces, c: dict):
    """``omega_dot`` of eq. 3.2 (from eq. 2.8) at the body rates ``omega = T psi_dot``; (value, scale)."""
    return _omega_dot(P, c, P.omega)


def rotation(P: Pieces, c: dict):
    """``psi_ddot`` of eq. 2.14 (eq. 2.15b, c) with the mistakes ``c``; (value, scale)."""
    omega_dot, od_scale = _omega_dot(P, c, P.omega)
    E = {"ok": P.T_inv, "T": P.T, "none": _eye(len(P)), "transposed": np.swapaxes(P.T_inv, 1, 2)}[
        c.get("euler_map", "ok")]  # fmt: skip
    tdot = _mv(P.T_dot, P.psi_dot)
    term = {"ok": -tdot, "missing": np.zeros_like(tdot), "sign": tdot}[c.get("t_dot", "ok")]
    return _mv(E, omega_dot + term), _norm(E) * (od_scale + _norm(term))


def rotation_matrix_piece(P: Pieces, c: dict):
    """``(I)R(B)`` of eq. 2.3 flattened row by row (K, 9); scale 1."""
    return _rotation_matrix(P, c.get("rotation", "ok")).reshape(len(P), 9), np.ones(len(P))


def t_matrix_piece(P: Pieces, c: dict):
    T = {"ok": P.T, "inverse": P.T_inv, "transposed": np.swapaxes(P.T, 1, 2)}[c.get("t_matrix", "ok")]
    return T.reshape(len(P), 9), _norm(T)


def t_inverse_piece(P: Pieces, c: dict):
    T = {"ok": P.T_inv, "not_inverted": P.T, "transposed": np.swapaxes(P.T_inv, 1, 2)}[c.get("t_inverse", "ok")]
    return T.reshape(len(P), 9), _norm(T)


def t_derivative_piece(P: Pieces, c: dict):
    T = {"ok": P.T_dot, "transposed": np.swapaxes(P.T_dot, 1, 2), "sign": -P.T_dot}[c.get("t_derivative", "ok")]
    return T.reshape(len(P), 9), _norm(P.psi_dot) + _norm(T)


@dataclass(frozen=True)
class Pipeline:
    """A piece of the model to compare with: ``evaluate(pieces, choice) -> (value, scale)`` and its slots."""

    name: str
    evaluate: object
    slots: tuple[Slot, ...]


_TORQUE_SLOTS = (TAU_X, TAU_Y, TAU_Z)
PIPELINES = {
    "translation": Pipeline("translation", translation, (ROTATION, GRAVITY, MASS)),
    "torques": Pipeline("torques", torques, _TORQUE_SLOTS),
    "body_rates_derivative": Pipeline("body_rates_derivative", body_rates_derivative, _TORQUE_SLOTS + (INERTIA, GYRO)),
    "rotation": Pipeline("rotation", rotation, _TORQUE_SLOTS + (INERTIA, GYRO, GYRO_OMEGA, EULER, TDOT)),
    "rotation_matrix": Pipeline(
        "rotation_matrix", rotation_matrix_piece, (Slot(ROTATION.name, ROTATION.piece, ROTATION.variants[:4]),)
    ),
    "t_matrix": Pipeline("t_matrix", t_matrix_piece, (T_MATRIX,)),
    "t_inverse": Pipeline("t_inverse", t_inverse_piece, (T_INVERSE,)),
    "t_derivative": Pipeline("t_derivative", t_derivative_piece, (T_DERIVATIVE,)),
}


def _valid(choice: dict) -> bool:
    """Whether every planted mistake changes the model (the body rates of a missing term do not)."""
    return not (choice.get("body_rates", "ok") != "ok" and choice.get("gyroscopic") == "missing")


def relative_errors(got, expected, scale) -> np.ndarray:
    """(K, d) ``|got - expected| / max(|expected|, scale)``: relative to the size of the terms of the
    equation at that case, so that a result that cancels to about zero is judged by its terms."""
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    denom = np.maximum(np.abs(expected), np.maximum(np.asarray(scale, dtype=float), _TINY)[:, None])
    return np.abs(got - expected) / denom


def recognise(got, pieces: Pieces, pipeline: Pipeline, rtol: float, max_mistakes: int = MAX_MISTAKES) -> list:
    """The fewest planted mistakes that reproduce ``got`` (K, d) at every case to ``rtol``.

    Returns
    -------
    list of tuple of Mistake
        Each entry one explanation (usually one); empty when none of up to ``max_mistakes``
        combined mistakes of ``pipeline``'s slots matches.
    """
    got = np.asarray(got, dtype=float)
    slots = pipeline.slots
    for n in range(1, max_mistakes + 1):
        found = []
        for chosen in itertools.combinations(slots, n):
            for variants in itertools.product(*(s.variants[1:] for s in chosen)):
                choice = {s.name: v.key for s, v in zip(chosen, variants, strict=True)}
                if not _valid(choice):
                    continue
                value, scale = pipeline.evaluate(pieces, choice)
                if np.all(relative_errors(got, value, scale) <= rtol):
                    found.append(
                        tuple(
                            Mistake(f"{s.name}.{v.key}", s.piece, v.text) for s, v in zip(chosen, variants, strict=True)
                        )
                    )
        if found:
            return found
    return []
