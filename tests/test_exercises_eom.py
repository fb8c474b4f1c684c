"""The EOM exercise (issue 16, sec. 3.1.3-3.1.4): a student's equations of motion checked against eq. 2.15.

The student solutions here are written in plain Python from the script (eq. 2.3, 2.5, 2.8,
2.10-2.14, A.6), independently of nrotor_core; each common mistake is planted into that
solution by one switch, as a student would make it, and the check must name it.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from nrotor_core.exercises import EomParams, ExerciseError, catalogue, check_eom, numba_eom
from nrotor_core.exercises.eom_cases import FAMILIES, check_vehicles, make_cases

# ----------------------------------------------------------------------------- the student's pieces, from the script


def R_intrinsic(roll, pitch, yaw):
    """(I)R(B) of eq. 2.3, as printed."""
    sg, cg, sb, cb, sa, ca = (
        math.sin(roll),
        math.cos(roll),
        math.sin(pitch),
        math.cos(pitch),
        math.sin(yaw),
        math.cos(yaw),
    )
    return np.array([
        [ca * cb, -sa * cg + ca * sb * sg, sa * sg + ca * sb * cg],
        [sa * cb, ca * cg + sa * sb * sg, -ca * sg + sa * sb * cg],
        [-sb, cb * sg, cb * cg],
    ])  # fmt: skip


def Rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def Ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def Rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def T_of(roll, pitch):
    """T(psi), eq. 2.11."""
    return np.array([[1, 0, -math.sin(pitch)],
                     [0, math.cos(roll), math.sin(roll) * math.cos(pitch)],
                     [0, -math.sin(roll), math.cos(roll) * math.cos(pitch)]])  # fmt: skip


def T_inv_of(roll, pitch):
    """T^-1(psi), eq. 2.13."""
    sg, cg, tb, secb = math.sin(roll), math.cos(roll), math.tan(pitch), 1 / math.cos(pitch)
    return np.array([[1, sg * tb, cg * tb], [0, cg, -sg], [0, sg * secb, cg * secb]])


def T_dot_of(roll, pitch, droll, dpitch):
    """T_dot(psi, psi_dot), eq. A.6."""
    sg, cg, sb, cb = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    return np.array([[0, 0, -dpitch * cb],
                     [0, -droll * sg, droll * cg * cb - dpitch * sg * sb],
                     [0, -droll * cg, -droll * sg * cb - dpitch * cg * sb]])  # fmt: skip


def student(*mistakes: str, equivalent: bool = False) -> types.ModuleType:
    """A student's all-in-one solution (Figure 3.17) with the named mistakes planted.

    ``equivalent`` writes the right equations differently (np.linalg.solve for J^-1,
    np.linalg.inv for T^-1, R from its three elementary rotations).
    """
    bad = set(mistakes)

    def state_derivative(full_state, thrusts, params):
        p_dot = full_state[3:6]
        roll, pitch, yaw = full_state[6:9]
        psi_dot = full_state[9:12]
        m, g, J, J_inv = params.mass, params.g, params.inertia, params.inertia_inv
        x, y, c = params.layout
        # translation, eq. 2.4-2.5
        R = Rz(yaw) @ Ry(pitch) @ Rx(roll) if equivalent else R_intrinsic(roll, pitch, yaw)
        if "rotation.transposed" in bad:
            R = R.T
        if "rotation.extrinsic" in bad:
            R = Rx(roll) @ Ry(pitch) @ Rz(yaw)
        if "rotation.extrinsic_transposed" in bad:
            R = (Rx(roll) @ Ry(pitch) @ Rz(yaw)).T
        if "rotation.not_rotated" in bad:
            R = np.eye(3)
        g_used = 9.81 if "gravity.hard_coded" in bad else g
        f_gravity = np.array([0.0, 0.0, -m * g_used])
        if "gravity.sign" in bad:
            f_gravity = -f_gravity
        if "gravity.no_mass" in bad:
            f_gravity = np.array([0.0, 0.0, -g])
        if "gravity.missing" in bad:
            f_gravity = np.zeros(3)
        force = R @ np.array([0.0, 0.0, np.sum(thrusts)]) + f_gravity
        p_ddot = force if "mass.missing" in bad else force / m
        # rotation, eq. 2.8, 2.10-2.14
        tau = np.array([y @ thrusts, -(x @ thrusts), c @ thrusts])
        if "tau_x.sign" in bad:
            tau[0] = -tau[0]
        if "tau_x.uses_x" in bad:
            tau[0] = x @ thrusts
        if "tau_y.sign" in bad:
            tau[1] = x @ thrusts
        if "tau_y.uses_y" in bad:
            tau[1] = -(y @ thrusts)
        if "tau_z.sign" in bad:
            tau[2] = -(c @ thrusts)
        omega = T_of(roll, pitch) @ psi_dot
        w = psi_dot if "body_rates.psi_dot" in bad else omega
        gyro = np.cross(w, J @ w)
        if "gyroscopic.sign" in bad:
            gyro = np.cross(J @ w, w)  # the cross product's order swapped
        if "gyroscopic.missing" in bad:
            gyro = np.zeros(3)
        M = J_inv
        if "inertia.not_inverted" in bad:
            M = J
        if "inertia.diagonal" in bad:
            M = np.diag(1.0 / np.diag(J))
        if "gyroscopic.outside" in bad:
            omega_dot = M @ tau - gyro
        elif equivalent:
            omega_dot = np.linalg.solve(J, tau - gyro)
        else:
            omega_dot = M @ (tau - gyro)
        E = np.linalg.inv(T_of(roll, pitch)) if equivalent else T_inv_of(roll, pitch)
        if "euler_map.T" in bad:
            E = T_of(roll, pitch)
        if "euler_map.none" in bad:
            E = np.eye(3)
        if "euler_map.transposed" in bad:
            E = T_inv_of(roll, pitch).T
        t_dot_term = T_dot_of(roll, pitch, psi_dot[0], psi_dot[1]) @ psi_dot
        if "t_dot.missing" in bad:
            t_dot_term = np.zeros(3)
        if "t_dot.sign" in bad:
            t_dot_term = -t_dot_term
        psi_ddot = E @ (omega_dot - t_dot_term)
        if "order.p_ddot_is_psi_dot" in bad:  # [p_dot, psi_dot, p_ddot, psi_ddot]
            return np.concatenate([p_dot, psi_dot, p_ddot, psi_ddot])
        if "zero.p_dot" in bad:
            p_dot = np.zeros(3)
        return np.concatenate([p_dot, p_ddot, psi_dot, psi_ddot])

    module = types.ModuleType("student_" + "_".join(sorted(bad)).replace(".", "_"))
    module.state_derivative = state_derivative
    return module


# ----------------------------------------------------------------------------- passing


def test_the_scripts_equations_written_by_hand_pass_at_over_a_thousand_cases():
    report = check_eom(student())
    assert report.passed, report.text()
    assert report.n_cases >= 1000
    (fn,) = report.functions
    assert fn.name == "state_derivative"
    assert [b.name for b in fn.blocks] == ["p_dot", "p_ddot", "psi_dot", "psi_ddot"]
    assert all(b.max_error <= 1e-9 for b in fn.blocks)
    assert report.mistakes == []


def test_the_same_equations_computed_another_way_pass_the_tolerance():
    # solve() instead of J^-1, inv(T) instead of eq. 2.13, R from its three rotations: the same
    # physics, other rounding
    assert check_eom(student(equivalent=True)).passed


def test_the_cases_cover_tilted_yawed_spinning_offset_full_inertia_and_five_rotors():
    vehicles = check_vehicles()
    cases = make_cases(vehicles)
    assert len(cases) >= 1000
    states = np.array([c.state for c in cases])
    pitch = states[:, 7]
    assert np.max(np.abs(pitch)) < math.radians(85)  # away from the singularity of eq. 2.13
    assert np.max(np.abs(pitch)) > math.radians(70)  # but steeply tilted
    assert np.max(np.abs(states[:, 6])) > math.radians(150)  # rolled nearly upside down
    assert np.ptp(states[:, 8]) > math.radians(300)  # yaw all round
    assert np.max(np.abs(states[:, 9:12])) > 5.0  # spinning
    assert set(FAMILIES) == {c.family for c in cases}
    by_name = {name: v for name, _d, v in vehicles}
    assert any(np.any(v.cog_offset) for v in by_name.values())
    assert any(np.count_nonzero(v.inertia - np.diag(np.diag(v.inertia))) for v in by_name.values())
    assert any(v.n_rotors == 5 for v in by_name.values())
    assert any(v.gravity != 9.81 for v in by_name.values())
    # the layout passed to the student is relative to the CoG (the body-frame origin, sec. 2.1)
    offset = next(v for v in by_name.values() if np.any(v.cog_offset))
    case = next(c for c in cases if c.params.mass == offset.mass)
    np.testing.assert_allclose(case.params.layout[0], offset.positions[:, 0] - offset.cog_offset[0])
    np.testing.assert_allclose(case.params.inertia @ case.params.inertia_inv, np.eye(3), atol=1e-12)


def test_hover_cases_are_an_equilibrium_of_the_students_correct_model():
    # sec. 4.1: at hover with the thrusts of eq. 4.1 every acceleration is zero
    module = student()
    for case in (c for c in make_cases(check_vehicles()) if c.family == "hover"):
        out = module.state_derivative(case.state, case.thrusts, case.params)
        np.testing.assert_allclose(out, 0.0, atol=1e-9)


def test_a_tolerance_outside_its_range_is_refused_naming_it():
    with pytest.raises(ExerciseError, match=r"^rtol: must be in \(0, 0.001\], got 0.1$"):
        check_eom(student(), rtol=0.1)


def test_a_preset_adds_its_vehicle_to_the_check():
    report = check_eom(student(), "hexa_x")
    assert report.passed
    assert report.vehicles[0][0].startswith("preset")
    assert report.n_cases > check_eom(student()).n_cases


# ----------------------------------------------------------------------------- recognised mistakes
PLANTED = {
    "rotation.transposed": "p_ddot",
    "rotation.extrinsic": "p_ddot",
    "rotation.extrinsic_transposed": "p_ddot",
    "rotation.not_rotated": "p_ddot",
    "gravity.sign": "p_ddot",
    "gravity.no_mass": "p_ddot",
    "gravity.missing": "p_ddot",
    "gravity.hard_coded": "p_ddot",
    "mass.missing": "p_ddot",
    "tau_x.sign": "psi_ddot",
    "tau_x.uses_x": "psi_ddot",
    "tau_y.sign": "psi_ddot",
    "tau_y.uses_y": "psi_ddot",
    "tau_z.sign": "psi_ddot",
    "inertia.not_inverted": "psi_ddot",
    "inertia.diagonal": "psi_ddot",
    "gyroscopic.missing": "psi_ddot",
    "gyroscopic.sign": "psi_ddot",
    "gyroscopic.outside": "psi_ddot",
    "body_rates.psi_dot": "psi_ddot",
    "euler_map.T": "psi_ddot",
    "euler_map.none": "psi_ddot",
    "euler_map.transposed": "psi_ddot",
    "t_dot.missing": "psi_ddot",
    "t_dot.sign": "psi_ddot",
}


@pytest.mark.parametrize("mistake", sorted(PLANTED))
def test_each_common_mistake_is_named_exactly(mistake):
    report = check_eom(student(mistake))
    assert not report.passed
    blocks = {b.name: b for b in report.function("state_derivative").blocks}
    wrong = PLANTED[mistake]
    assert [n for n, b in blocks.items() if not b.passed] == [wrong]
    assert [[m.key for m in combo] for combo in blocks[wrong].mistakes] == [[mistake]]
    assert [m.key for m in report.mistakes] == [mistake]
    assert blocks[wrong].worst.error > 1e-9


def test_the_required_mistakes_are_in_the_catalogue_with_the_equation_to_fix_them():
    keys = {m.key: m.text for m in catalogue()}
    for key in ("rotation.extrinsic", "rotation.transposed", "euler_map.T", "t_dot.missing", "gyroscopic.missing",
                "tau_z.sign", "rotation.not_rotated", "gravity.sign"):  # fmt: skip
        assert "eq." in keys[key]


def test_two_mistakes_in_different_blocks_and_in_one_block_are_both_named():
    report = check_eom(student("rotation.extrinsic", "gyroscopic.missing", "t_dot.missing"))
    blocks = {b.name: b for b in report.function("state_derivative").blocks}
    assert [[m.key for m in c] for c in blocks["p_ddot"].mistakes] == [["rotation.extrinsic"]]
    assert [sorted(m.key for m in c) for c in blocks["psi_ddot"].mistakes] == [["gyroscopic.missing", "t_dot.missing"]]


def test_blocks_in_the_wrong_order_and_an_unwritten_block_are_named():
    report = check_eom(student("order.p_ddot_is_psi_dot"))
    blocks = {b.name: b for b in report.function("state_derivative").blocks}
    assert [m.key for m in blocks["p_ddot"].mistakes[0]] == ["order.p_ddot_is_psi_dot"]
    assert "[p_dot, p_ddot, psi_dot, psi_ddot]" in blocks["p_ddot"].mistakes[0][0].text
    report = check_eom(student("zero.p_dot"))
    blocks = {b.name: b for b in report.function("state_derivative").blocks}
    assert [m.key for m in blocks["p_dot"].mistakes[0]] == ["zero.p_dot"]


def test_an_unknown_mistake_reports_the_worst_component_and_where_it_fails():
    module = student()
    right = module.state_derivative

    def state_derivative(full_state, thrusts, params):
        out = right(full_state, thrusts, params)
        out[11] += 0.01 * full_state[9] * full_state[10]  # a made-up yaw term in roll_rate * pitch_rate
        return out

    odd = types.ModuleType("odd")
    odd.state_derivative = state_derivative
    report = check_eom(odd)
    blocks = {b.name: b for b in report.function("state_derivative").blocks}
    b = blocks["psi_ddot"]
    assert not b.passed and not b.recognised
    assert b.worst.component.startswith("full_state_dot[11]")  # the yaw acceleration, the only one changed
    assert b.worst.family == "spinning"
    assert b.failing["families"] == ["spinning"]  # zero rates: the made-up term vanishes
    assert any("rate terms" in h for h in b.hints)
    # the values reported are the reference and the student's at that case
    case = make_cases(check_vehicles())[b.worst.index]
    assert b.worst.expected == pytest.approx(right(case.state, case.thrusts, case.params)[11], rel=1e-12)
    assert b.worst.got == pytest.approx(state_derivative(case.state, case.thrusts, case.params)[11], rel=1e-12)
    assert all(blocks[n].passed for n in ("p_dot", "p_ddot", "psi_dot"))


def test_the_report_text_is_printable_lines_naming_the_mistake():
    report = check_eom(student("euler_map.T"))
    lines = report.lines()
    assert all(line.isprintable() for line in lines)
    text = report.text()
    assert "FAILED" in text and "T^-1(psi)" in text and "eq. 2.14" in text
    d = report.to_dict()
    assert d["functions"][0]["blocks"][3]["mistakes"][0][0]["key"] == "euler_map.T"


# ----------------------------------------------------------------------------- block by block (sec. 3.1.4)


def blocks_student(*mistakes: str, written=None) -> types.ModuleType:
    """A block-by-block solution (sec. 3.1.4): each block its own function; ``written`` limits
    which blocks are written (the others raise NotImplementedError, as in the template)."""
    bad = set(mistakes)
    mod = types.ModuleType("blocks")

    def rotation_matrix(psi):
        roll, pitch, yaw = psi
        if "rotation.extrinsic" in bad:
            return Rx(roll) @ Ry(pitch) @ Rz(yaw)
        return R_intrinsic(roll, pitch, yaw)

    def euler_rate_matrix(psi):
        if "t_matrix.inverse" in bad:
            return T_inv_of(psi[0], psi[1])
        return T_of(psi[0], psi[1]).T if "t_matrix.transposed" in bad else T_of(psi[0], psi[1])

    def euler_rate_matrix_inv(psi):
        if "t_inverse.not_inverted" in bad:
            return T_of(psi[0], psi[1])
        return T_inv_of(psi[0], psi[1]).T if "t_inverse.transposed" in bad else T_inv_of(psi[0], psi[1])

    def euler_rate_matrix_dot(psi, psi_dot):
        T_dot = T_dot_of(psi[0], psi[1], psi_dot[0], psi_dot[1])
        if "t_derivative.transposed" in bad:
            return T_dot.T
        return -T_dot if "t_derivative.sign" in bad else T_dot

    def body_torques(thrusts, params):
        x, y, c = params.layout
        return np.array([y @ thrusts, -(x @ thrusts), (-1 if "tau_z.sign" in bad else 1) * (c @ thrusts)])

    def body_rates_derivative(omega, thrusts, params):
        J = params.inertia
        gyro = np.zeros(3) if "gyroscopic.missing" in bad else np.cross(omega, J @ omega)
        return params.inertia_inv @ (mod.body_torques(thrusts, params) - gyro)

    def rotation(full_state, thrusts, params):
        psi, psi_dot = full_state[6:9], full_state[9:12]
        omega = mod.euler_rate_matrix(psi) @ psi_dot
        omega_dot = mod.body_rates_derivative(omega, thrusts, params)
        return mod.euler_rate_matrix_inv(psi) @ (omega_dot - mod.euler_rate_matrix_dot(psi, psi_dot) @ psi_dot)

    def translation(full_state, thrusts, params):
        R = mod.rotation_matrix(full_state[6:9])
        return (R @ np.array([0.0, 0.0, np.sum(thrusts)]) + np.array([0.0, 0.0, -params.mass * params.g])) / params.mass

    def state_derivative(full_state, thrusts, params):
        return np.concatenate([full_state[3:6], mod.translation(full_state, thrusts, params), full_state[9:12],
                               mod.rotation(full_state, thrusts, params)])  # fmt: skip

    for f in (rotation_matrix, euler_rate_matrix, euler_rate_matrix_inv, euler_rate_matrix_dot, body_torques,
              body_rates_derivative, rotation, translation, state_derivative):  # fmt: skip
        if written is None or f.__name__ in written or f.__name__ == "state_derivative":
            setattr(mod, f.__name__, f)
        else:

            def unwritten(*args, _name=f.__name__):
                raise NotImplementedError(f"write {_name}")

            unwritten.__name__ = f.__name__
            setattr(mod, f.__name__, unwritten)
    return mod


def test_a_block_by_block_solution_passes_block_by_block():
    report = check_eom(blocks_student())
    assert report.passed, report.text()
    assert [f.name for f in report.functions] == ["state_derivative", "translation", "rotation", "body_torques",
                                                  "body_rates_derivative", "rotation_matrix", "euler_rate_matrix",
                                                  "euler_rate_matrix_inv", "euler_rate_matrix_dot"]  # fmt: skip


def test_each_block_is_checked_on_its_own():
    report = check_eom(blocks_student("rotation.extrinsic"))
    r = {f.name: f for f in report.functions}
    assert not r["rotation_matrix"].passed and [m.key for m in r["rotation_matrix"].blocks[0].mistakes[0]] == [
        "rotation.extrinsic"]  # fmt: skip
    assert [m.key for m in r["translation"].blocks[0].mistakes[0]] == ["rotation.extrinsic"]
    assert r["rotation"].passed and r["body_torques"].passed and r["euler_rate_matrix"].passed

    report = check_eom(blocks_student("gyroscopic.missing", "tau_z.sign"))
    r = {f.name: f for f in report.functions}
    assert [m.key for m in r["body_torques"].blocks[0].mistakes[0]] == ["tau_z.sign"]
    assert sorted(m.key for m in r["body_rates_derivative"].blocks[0].mistakes[0]) == ["gyroscopic.missing",
                                                                                      "tau_z.sign"]  # fmt: skip
    assert r["translation"].passed and r["rotation_matrix"].passed

    report = check_eom(blocks_student("t_matrix.inverse", "t_inverse.transposed"))
    r = {f.name: f for f in report.functions}
    assert [m.key for m in r["euler_rate_matrix"].blocks[0].mistakes[0]] == ["t_matrix.inverse"]
    assert [m.key for m in r["euler_rate_matrix_inv"].blocks[0].mistakes[0]] == ["t_inverse.transposed"]


BLOCK_PLANTED = {
    "t_matrix.inverse": "euler_rate_matrix",
    "t_matrix.transposed": "euler_rate_matrix",
    "t_inverse.not_inverted": "euler_rate_matrix_inv",
    "t_inverse.transposed": "euler_rate_matrix_inv",
    "t_derivative.transposed": "euler_rate_matrix_dot",
    "t_derivative.sign": "euler_rate_matrix_dot",
}


@pytest.mark.parametrize("mistake", sorted(BLOCK_PLANTED))
def test_each_mistake_in_the_matrices_of_sec_2_3_is_named_in_its_block(mistake):
    report = check_eom(blocks_student(mistake))
    r = {f.name: f for f in report.functions}
    (block,) = r[BLOCK_PLANTED[mistake]].blocks
    assert [[m.key for m in combo] for combo in block.mistakes] == [[mistake]]
    assert r["body_torques"].passed and r["translation"].passed


def test_every_recognised_mistake_has_a_planted_test():
    assert {m.key for m in catalogue()} == set(PLANTED) | set(BLOCK_PLANTED)


def test_unwritten_blocks_say_so_and_written_ones_are_checked():
    report = check_eom(blocks_student(written={"body_torques", "rotation_matrix"}))
    r = {f.name: f for f in report.functions}
    assert r["body_torques"].passed and r["rotation_matrix"].passed
    assert "not written yet" in r["translation"].error
    assert "not written yet" in r["state_derivative"].error
    assert not report.passed


def test_the_params_are_the_scripts_five_and_read_only():
    (case,) = [c for c in make_cases(check_vehicles()) if c.family == "hover"][:1]
    assert isinstance(case.params, EomParams)
    assert set(EomParams._fields) == {"mass", "g", "inertia", "inertia_inv", "layout"}

    def state_derivative(full_state, thrusts, params):
        params.layout[0, 0] = 0.0  # a student writing into the lab's data
        return np.zeros(12)

    writer = types.ModuleType("writer")
    writer.state_derivative = state_derivative
    report = check_eom(writer)
    assert "read-only" in report.function("state_derivative").error


# ----------------------------------------------------------------------------- Numba


def test_a_numba_compatible_solution_compiles_and_agrees(tmp_path):
    path = tmp_path / "fast_eom.py"
    path.write_text(NUMBA_SOLUTION)
    assert check_eom(path).passed
    variant = numba_eom(path)
    assert variant.compiled and variant.agrees, variant.message
    (case,) = [c for c in make_cases(check_vehicles()) if c.family == "spinning"][:1]
    fast = variant.functions["state_derivative"]
    params = EomParams(*(np.array(v) if isinstance(v, np.ndarray) else v for v in case.params))
    np.testing.assert_allclose(
        fast(case.state, case.thrusts, params),
        student().state_derivative(case.state, case.thrusts, case.params),
        rtol=1e-9,
        atol=1e-9,
    )


def test_a_solution_numba_cannot_compile_says_why_and_still_checks(tmp_path):
    path = tmp_path / "plain_eom.py"
    path.write_text(NUMBA_SOLUTION.replace("    return out\n", "    return list(out) + [str(params)][:0]\n"))
    variant = numba_eom(path)
    assert not variant.compiled and variant.agrees is None
    assert "plain Python" in variant.message and variant.message.isprintable()


NUMBA_SOLUTION = """
import math
import numpy as np


def state_derivative(full_state, thrusts, params):
    g_, b, a = full_state[6], full_state[7], full_state[8]
    dg, db, da = full_state[9], full_state[10], full_state[11]
    sg, cg, sb, cb = math.sin(g_), math.cos(g_), math.sin(b), math.cos(b)
    sa, ca = math.sin(a), math.cos(a)
    m, g, J, Ji, L = params.mass, params.g, params.inertia, params.inertia_inv, params.layout
    F = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(thrusts.shape[0]):
        F += thrusts[i]
        tx += thrusts[i] * L[1, i]
        ty -= thrusts[i] * L[0, i]
        tz += thrusts[i] * L[2, i]
    out = np.empty(12)
    out[0:3] = full_state[3:6]
    out[3] = (sa * sg + ca * sb * cg) * F / m
    out[4] = (-ca * sg + sa * sb * cg) * F / m
    out[5] = cb * cg * F / m - g
    out[6:9] = full_state[9:12]
    w0 = dg - sb * da
    w1 = cg * db + sg * cb * da
    w2 = -sg * db + cg * cb * da
    h0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    h1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    h2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    r0 = tx - (w1 * h2 - w2 * h1)
    r1 = ty - (w2 * h0 - w0 * h2)
    r2 = tz - (w0 * h1 - w1 * h0)
    a0 = Ji[0, 0] * r0 + Ji[0, 1] * r1 + Ji[0, 2] * r2
    a1 = Ji[1, 0] * r0 + Ji[1, 1] * r1 + Ji[1, 2] * r2
    a2 = Ji[2, 0] * r0 + Ji[2, 1] * r1 + Ji[2, 2] * r2
    q0 = a0 + db * cb * da
    q1 = a1 - (-dg * sg * db + (dg * cg * cb - db * sg * sb) * da)
    q2 = a2 - (-dg * cg * db + (-dg * sg * cb - db * cg * sb) * da)
    out[9] = q0 + sg * sb / cb * q1 + cg * sb / cb * q2
    out[10] = cg * q1 - sg * q2
    out[11] = sg / cb * q1 + cg / cb * q2
    return out
"""
