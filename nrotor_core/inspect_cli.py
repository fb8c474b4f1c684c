"""``nrotor``'s inspection commands: validate, layout, trim, linearize, eom, rotation and allocate.

Each reads a preset (or, for ``rotation``, three angles), computes with the course script's
equations and prints a table or, with ``--json``, strict JSON; nothing here flies the vehicle
(``simulate`` and ``analyse`` live in :mod:`nrotor_core.flight_cli`).
"""

from __future__ import annotations

import math

import numpy as np

from . import actuators, dynamics, linearisation
from .cli_input import ARGUMENT, _load
from .cli_output import _emit, _fmt, _matrix, _table
from .errors import NRotorError, PresetError, SingularityError, escape_text
from .explore import explore_allocation, explore_rotation, figure_2_8_letters
from .trim import single_failure_report, torque_ranges, trim
from .validation import check_number, check_vector


def _rotor_names(n):
    return [f"f{i + 1}" for i in range(n)]


def cmd_validate(args):
    p = _load(args)
    v = p.vehicle
    _emit(
        args,
        {"valid": True, "name": p.name, "rotors": v.n_rotors, "mass": v.mass},
        f"{escape_text(args.preset)}: valid ({escape_text(p.name)}: {v.n_rotors} rotors, {v.mass:g} kg)",
    )


def cmd_layout(args):
    # a layout that cannot hover or actuate every torque is what this command explains
    v = _load(args, flyable=False).vehicle
    rep = actuators.actuation_report(v)
    ranges = torque_ranges(v)
    failures = single_failure_report(v)
    try:
        t = trim(v)
        trim_info = {"thrusts": t.thrusts.tolist(), "margin": t.margin}
        trim_text = f"trim margin: {t.margin:.6g} N (rotors at it: {', '.join(str(i + 1) for i in t.limiting)})"
    except NRotorError as err:
        trim_info = {"error": str(err)}
        trim_text = f"trim: impossible: {err}"
    letters = figure_2_8_letters(v)
    wrench = {
        "tilted": rep.tilted,
        "M_wrench": rep.wrench_matrix.tolist(),
        "wrench_rank": rep.wrench_rank,
        "fully_actuated": rep.fully_actuated,
        "wrench_condition_number": _finite_or_none(rep.wrench_condition_number),
        "wrench_scaled_condition_number": _finite_or_none(rep.wrench_scaled_condition_number),
        "wrench_missing_actuation": list(rep.wrench_missing),
        "directions": v.directions.tolist(),
    }
    payload = {
        "M_layout": rep.matrix.tolist(),
        "rank": rep.rank,
        "condition_number": rep.condition_number if np.isfinite(rep.condition_number) else None,
        "scaled_condition_number": rep.scaled_condition_number if np.isfinite(rep.scaled_condition_number) else None,
        "arm_length": rep.arm_length,
        "missing_actuation": list(rep.missing),
        "trim": trim_info,
        "authority": {k: {"min": a, "max": b} for k, (a, b) in ranges.items()},
        "single_failure": [
            {"rotor": c.rotor + 1, "can_hover": c.can_hover, "margin": c.margin,
             "full_actuation": c.full_actuation, "reason": c.reason}
            for c in failures
        ],
    }  # fmt: skip
    payload.update(wrench)
    if letters is not None:
        payload["figure_2_8"] = letters
    text = _layout_matrix_text(v, rep) + [
        trim_text,
        "",
        "torque authority at hover (each torque alone, f_total = m g, others zero) [N m]:",
        _table(["torque", "min", "max"], [[k, a, b] for k, (a, b) in ranges.items()]),
        "",
        "single-rotor failure (discussion 2.6.2 b iii):",
        _table(
            ["rotor", "can hover", "margin [N]", "full actuation", "why not"],
            [[c.rotor + 1, c.can_hover, c.margin, c.full_actuation, c.reason or ""] for c in failures],
        ),
    ]
    if letters is not None:
        text += ["", *_figure_2_8_text(letters)]
    _emit(args, payload, "\n".join(text))


def _finite_or_none(v):
    return v if np.isfinite(v) else None


def _layout_matrix_text(v, rep) -> list[str]:
    """``nrotor layout``'s matrix, rank and condition lines: ``M_layout`` (eq. 2.17) for rotors along
    ``z^(B)``, ``M_wrench`` (6 x N) with the thrust directions for tilted ones."""
    conditions = (f"(rows in N and N m, so it changes with the size); scaled: {{}} (torques over the arm length "
                  f"L = {rep.arm_length:.4g} m: the layout's shape alone)")  # fmt: skip
    if not rep.tilted:
        return [
            "M_layout (eq. 2.17), columns = rotors, positions relative to the CoG:",
            _matrix(rep.matrix, actuators.ACTUATORS, _rotor_names(v.n_rotors)),
            "",
            f"rank: {rep.rank} of 4" + ("" if rep.full_rank else " -- cannot actuate independently:"),
            *[f"  - {m}" for m in rep.missing],
            f"condition number: {_fmt(rep.condition_number)} " + conditions.format(_fmt(rep.scaled_condition_number)),
            f"thrust directions: every rotor along z^(B) (sec. 2.1 ii), so no thrust combination gives a sideways "
            f"force (M_wrench, force and torque, 6 x {v.n_rotors}: rank {rep.wrench_rank} of 6)",
        ]
    tilts = [[i + 1, *r.direction, np.degrees(r.tilt)] for i, r in enumerate(v.rotors)]
    six = ("every body force and torque can be set independently: it can hover in place at a tilted attitude "
           "(a controller whose model has rank 6 flies the full-wrench mode)")  # fmt: skip
    return [
        "thrust directions d_i (unit vectors, body frame; the script's rotors: 0 0 1):",
        _table(["rotor", "d_x", "d_y", "d_z", "tilt [deg]"], tilts),
        "",
        "M_wrench (6 x N, rotors tilted: eq. 2.4 and 2.8 with thrust f_i d_i at (x_i, y_i) and drag torque "
        "c_i f_i d_i), columns = rotors, positions relative to the CoG:",
        _matrix(rep.wrench_matrix, actuators.WRENCH, _rotor_names(v.n_rotors)),
        "",
        f"rank: {rep.wrench_rank} of 6" + (f": {six}" if rep.fully_actuated else " -- cannot actuate independently:"),
        *[f"  - {m}" for m in rep.wrench_missing],
        f"condition number: {_fmt(rep.wrench_condition_number)} "
        + conditions.format(_fmt(rep.wrench_scaled_condition_number)),
        f"M_layout (rows f_z, tau_x, tau_y, tau_z of M_wrench: the cascade's actuators): rank {rep.rank} of 4"
        + ("" if rep.full_rank else ": " + "; ".join(rep.missing)),
    ]


def _figure_2_8_text(letters: dict) -> list[str]:
    """The positions a preset chose for Figure 2.8's open letters a-d, as lines."""
    mouth = letters["mouth"]
    lines = [
        "Figure 2.8 (discussion 2.6.2 b) leaves a, b, c and d open; this preset chose "
        f"a = {letters['a']:.4g} m, b = {letters['b']:.4g} m and (c, d) per rotor (positions about the geometric "
        "centre):",
        _table(["#", "x letter", "x [m]", "y letter", "y [m]"],
               [[r["rotor"], r["x_letter"], r["x"], r["y_letter"], r["y"]] for r in letters["rotors"]]),
    ]  # fmt: skip
    if mouth is not None:
        lines.append(f"rotors 3-7 on an arc of radius {mouth['radius']:.3g} m from {mouth['from_deg']:.3g} to "
                     f"{mouth['to_deg']:.3g} deg (the smiley's mouth)")  # fmt: skip
    return lines


def cmd_trim(args):
    v = _load(args).vehicle
    t = trim(v)
    payload = {"thrusts": t.thrusts.tolist(), "margin": t.margin, "commands": t.commands.tolist(),
               "limiting_rotors": [i + 1 for i in t.limiting]}  # fmt: skip
    eq = ("eq. 4.1 with the six rows of M_wrench: [0, 0, m g, 0, 0, 0], no sideways force; the thrusts add up to "
          f"{t.thrusts.sum():.6g} N, their part along z^(B) to m g" if v.tilted else "eq. 4.1")  # fmt: skip
    text = [
        f"equilibrium thrusts ({eq}), m g = {v.weight:.6g} N:",
        _table(
            ["rotor", "thrust [N]", "command [N]", "min [N]", "max [N]", "efficiency"],
            [
                [i + 1, t.thrusts[i], t.commands[i], r.thrust_min, r.thrust_max, r.efficiency]
                for i, r in enumerate(v.rotors)
            ],
        ),
        f"margin to the nearest thrust limit: {t.margin:.6g} N (rotors {', '.join(str(i + 1) for i in t.limiting)})",
    ]
    _emit(args, payload, "\n".join(text))


_MODELS = {
    "thrusts": lambda v, yaw: linearisation.hover_model(v, yaw),
    "actuators": lambda v, yaw: linearisation.actuator_model(v, yaw),
    "outer": lambda v, yaw: linearisation.outer_model(v, yaw),
    "inner": lambda v, yaw: linearisation.inner_model(v),
    "wrench": lambda v, yaw: linearisation.wrench_model(v, yaw),
}
_MODEL_EQ = {"thrusts": "eq. 4.8 / A.25", "actuators": "eq. A.26", "outer": "eq. 4.10", "inner": "eq. 4.11",
             "wrench": "eq. A.26 with the six body-frame force and torque components as inputs"}  # fmt: skip


def cmd_linearize(args):
    v = _load(args).vehicle
    args.yaw = check_number(args.yaw, "--yaw", ARGUMENT)
    lm = _MODELS[args.model](v, args.yaw)
    payload = {"A": lm.A.tolist(), "B": lm.B.tolist(), "states": list(lm.states), "inputs": list(lm.inputs)}
    text = [
        f"linearisation about hover at yaw {args.yaw:g} rad ({_MODEL_EQ[args.model]}):",
        "A =",
        _matrix(lm.A, lm.states, lm.states),
        "",
        "B =",
        _matrix(lm.B, lm.states, lm.inputs),
    ]
    _emit(args, payload, "\n".join(text))


#: A derivative smaller than this many units in the last place of the sum of its terms'
#: magnitudes is zero to rounding (eq. 2.15 adds a few dozen products per component).
ROUNDING_ULPS = 64


def rounding_resolution(func, state, thrusts) -> np.ndarray:
    """Per component of ``func(state, thrusts)``, the size below which it is zero to rounding.

    ``ROUNDING_ULPS * eps * sum_j |z_j d func / d z_j|`` over the inputs ``z`` (state
    and thrusts): each term is one input's first-order contribution, so the sum is the
    magnitude of the terms the component adds up (for a torque ``sum_i c_i f_i / J`` it
    is ``sum_i |c_i f_i| / J`` exactly). Central differences with a relative step of
    1e-6; a zero input contributes nothing.
    """
    z = np.concatenate([np.asarray(state, float), np.asarray(thrusts, float)])
    n = len(state)
    scale = np.zeros_like(np.asarray(func(z[:n], z[n:]), float))
    h = 1e-6
    for j in np.flatnonzero(z):
        up, down = z.copy(), z.copy()
        up[j] *= 1.0 + h
        down[j] *= 1.0 - h
        try:
            scale += np.abs(func(up[:n], up[n:]) - func(down[:n], down[n:])) / (2.0 * h)
        except SingularityError:  # a step onto pitch = +-90 deg: this input's terms unknown
            scale += np.inf
    return ROUNDING_ULPS * np.finfo(float).eps * scale


def cmd_eom(args):
    v = _load(args).vehicle
    if len(args.thrusts) != v.n_rotors:
        raise PresetError(f"needs {v.n_rotors} values, one per rotor, got {len(args.thrusts)}", "--thrusts")
    args.state = list(check_vector(args.state, "--state", 12, ARGUMENT))
    args.thrusts = [check_number(f, f"--thrusts (rotor {i + 1})", ARGUMENT) for i, f in enumerate(args.thrusts)]
    d = dynamics.state_derivative(v, args.state, args.thrusts)
    if not np.all(np.isfinite(d)):
        raise PresetError("the state derivative of eq. 2.15 is not finite at this state and these thrusts "
                          "(the numbers overflow): give smaller ones", "--state")  # fmt: skip
    resolution = rounding_resolution(lambda s, f: dynamics.state_derivative(v, s, f), args.state, args.thrusts)
    resolution = np.where(np.isfinite(resolution), resolution, 0.0)  # unknown: round nothing
    rounded = (np.abs(d) <= resolution) & (d != 0.0)
    d = np.where(rounded, 0.0, d)
    names = [f"d({n})/dt" for n in dynamics.STATE_NAMES]
    text = ["state derivative (eq. 2.15):", _table(["", "value"], zip(names, d, strict=False))]
    if rounded.any():
        text.append(f"(shown as 0: {', '.join(n for n, r in zip(names, rounded, strict=False) if r)}, zero to rounding: below "
                    f"{ROUNDING_ULPS} eps x the magnitude of the terms they sum)")  # fmt: skip
    _emit(args, {"state_dot": d.tolist(), "resolution": resolution.tolist()}, text)


# --------------------------------------------------------------- explorers
_FRAME_AXES = {f: [f"{a}^({f})" for a in "xyz"] for f in ("I", "A1", "A2", "B", "B'")}
#: matrix entries of the rotations explorer below this print as 0 (cos(pi / 2) is 6e-17 in floating point)
ROTATION_ROUNDING = 1e-12


def _rotation_matrix_text(title: str, M, rows: str, cols: str) -> list[str]:
    """A frame transformation ``(rows)R(cols)``: rows are coordinates in ``rows``, columns in ``cols``."""
    M = np.where(np.abs(M) < ROTATION_ROUNDING, 0.0, M)
    return [title, _matrix(M, _FRAME_AXES[rows], _FRAME_AXES[cols]), ""]


def _angle(value: float, deg: bool, name: str) -> float:
    value = check_number(value, f"--{name}", ARGUMENT)
    return math.radians(value) if deg else value


def cmd_rotation(args):
    r = explore_rotation(*(_angle(getattr(args, k), args.deg, k) for k in ("roll", "pitch", "yaw")))
    payload = r.to_dict()
    payload["angles_deg"] = {k: math.degrees(payload["angles"][k]) for k in ("roll", "pitch", "yaw")}
    deg = payload["angles_deg"]
    rates = ["roll_dot", "pitch_dot", "yaw_dot"]
    text = [
        f"roll {deg['roll']:.6g} deg, pitch {deg['pitch']:.6g} deg, yaw {deg['yaw']:.6g} deg "
        f"({r.roll:.6g}, {r.pitch:.6g}, {r.yaw:.6g} rad), intrinsic (z, y', x'') Euler angles (sec. 2.3.1)",
        "",
        *_rotation_matrix_text("(A1)R(I): yaw about z^(I) (eq. 2.1), I coordinates to A1's:", r.R_yaw, "A1", "I"),
        *_rotation_matrix_text("(A2)R(A1): pitch about y^(A1) (Figure 2.6):", r.R_pitch, "A2", "A1"),
        *_rotation_matrix_text("(B)R(A2): roll about x^(A2) (Figure 2.6):", r.R_roll, "B", "A2"),
        *_rotation_matrix_text("(B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I), yaw first (eq. 2.2):", r.B_R_I, "B", "I"),
        *_rotation_matrix_text("(I)R(B) = (B)R(I)^T, body to inertial (eq. 2.3):", r.I_R_B, "I", "B"),
        *_rotation_matrix_text("the other order, (A1)R(I) (A2)R(A1) (B)R(A2): roll first, the intrinsic "
                               "(x, y', z'') angles of sec. 2.3.3, to another body frame B':", r.B_R_I_other, "B'", "I"),
        *_rotation_matrix_text("difference, (B)R(I) minus (B')R(I) (2.6.3 b):", r.difference, "B", "I"),
        "T(psi), omega = T psi_dot (eq. 2.10, 2.11); det T = cos(pitch) = "
        + (f"{r.det_T:.6g}:" if abs(r.det_T) >= ROTATION_ROUNDING else "0 (to rounding):"),
        _matrix(np.where(np.abs(r.T) < ROTATION_ROUNDING, 0.0, r.T), ["omega_x", "omega_y", "omega_z"], rates),
        "",
    ]  # fmt: skip
    if r.T_inv is not None:
        text += ["T^-1(psi), psi_dot = T^-1 omega (eq. 2.13):",
                 _matrix(np.where(np.abs(r.T_inv) < ROTATION_ROUNDING, 0.0, r.T_inv), rates,
                         ["omega_x", "omega_y", "omega_z"]), ""]  # fmt: skip
    else:
        text += [f"T^-1(psi) does not exist: {r.T_inv_reason}", ""]
    text.append("frames (Figure 2.6): each frame's axes in inertial coordinates, one column per axis:")
    for name in ("A1", "A2", "B"):
        text += _rotation_matrix_text(f"{name}:", r.frames[name], "I", name)[:2]
    text += ["", *r.notes, f"(matrix entries below {ROTATION_ROUNDING:g} print as 0; --json has them as computed)"]
    _emit(args, payload, text)


def cmd_allocate(args):
    p = _load(args, flyable=False)  # a layout that cannot hover is what this command explains
    v = p.vehicle
    if args.wrench is not None:
        args.wrench = list(check_vector(args.wrench, "--wrench", len(args.wrench), ARGUMENT))
    r = explore_allocation(v, args.wrench)
    payload = {"preset": p.name, **r.to_dict()}
    hover = args.wrench is None
    names = r.actuators
    six = len(names) == 6
    mname = "M_wrench" if six else "M_layout"
    wrench = ", ".join(f"{a} {x:.4g}" for a, x in zip(names, r.wrench, strict=True))
    solutions = (f"the solutions form a {r.null_dimension}-dimensional set: any one plus a combination of the "
                 f"null space of {mname} (basis below)" if r.null_dimension else "at most one solution (no null space)")  # fmt: skip
    text = [
        f"{escape_text(p.name)}: thrusts f with " + (
            "M_wrench f = w (tilted rotors: eq. 2.4 and 2.8 with each thrust along its rotor's direction)"
            if six else "M_layout f = w (eq. 2.17)") + f", w = [{wrench}] [N, N m]"
        + (" (hover, eq. 4.1)" if hover else ""),
        f"rank {r.rank} of {len(names)}, {r.n_rotors} rotors: {solutions}",
        f"within the thrust limits: {'yes' if r.feasible else 'NO SOLUTION'}"
        + (f" (max margin {r.margin:.4g} N, rotors at it: {', '.join(map(str, r.limiting_rotors))})"
           if r.feasible else ""),
    ]  # fmt: skip
    columns = r.rotor_columns()
    headers = ["#", *(f"{heading} [N]" for heading, _ in columns)]
    text.append(_table(headers, [[i + 1, *(c[i] for _, c in columns)] for i in range(r.n_rotors)]))
    if r.feasible:
        text.append("lowest / highest: each rotor's range over every solution within the limits (linear programmes)")
    if r.pseudo_inverse_violations:
        text.append("the pseudo-inverse M^+ w (least norm) breaks the limits (sec. 4.3.1): "
                    + "; ".join(x.text() for x in r.pseudo_inverse_violations))  # fmt: skip
    else:
        text.append("the pseudo-inverse M^+ w (least norm) is within the limits")
    if not r.feasible:
        text += [
            f"no solution: {r.reason}",
            "nearest attainable actuation (least squares within the limits, torques over the arm length "
            f"{r.arm_length:.4g} m):",
            _table(["actuator", "wanted", "attainable", "short by"],
                   [[a, r.wrench[k], r.attainable[k], r.shortfall[k]] for k, a in enumerate(names)]),
        ]  # fmt: skip
    if r.null_dimension:
        text += [f"null space of {mname} (orthonormal columns: thrust changes that change no actuator):",
                 _matrix(r.null_basis, _rotor_names(r.n_rotors), [f"n{k + 1}" for k in range(r.null_dimension)])]  # fmt: skip
    if r.closed_form_inverse is not None:
        text += [
            "symmetric quad (rows of M_layout orthogonal, 2.6.5 c): f_i = f_total / 4 + y_i tau_x / sum y^2 "
            "- x_i tau_y / sum x^2 + c_i tau_z / sum c^2, i.e. M_layout^-1 =",
            _matrix(r.closed_form_inverse, _rotor_names(r.n_rotors), actuators.ACTUATORS),
        ]
    _emit(args, payload, text)
