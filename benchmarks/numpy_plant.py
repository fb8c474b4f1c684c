"""The plant step of :mod:`nrotor_core.kernels.plant` in plain NumPy.

A reference for benchmarks: the same model as the Numba kernel, written the
way a NumPy user would write it (small-array operations, ``np.cross``, matrix
products), without Numba and without deliberate slow-downs. It takes the
arrays of :meth:`nrotor_core.vehicle.Vehicle.plant_arrays` and has the same
signature as :func:`nrotor_core.kernels.plant.integrate_plant`.

Model (identical to the kernel):

* internal state (13,): ``[p (inertial), v (inertial), q (w, x, y, z, body to
  inertial), omega (body)]``;
* actuators: commands saturated to ``[thrust_min, thrust_max]`` and held over
  the step; first-order motor lag with time constant ``tau`` solved exactly
  and evaluated at the RK4 stage times ``0, dt/2, dt/2, dt`` (``tau = 0``:
  thrust follows at once); produced thrust and drag torque scaled by the
  rotor's efficiency;
* translation: thrust along body z plus quadratic body drag
  ``-c_d v_b |v_b|`` on the body-frame velocity, gravity along -z;
* rotation: Euler's equation ``J omega_dot = tau - omega x J omega`` with the
  full inertia matrix, quaternion kinematics ``q_dot = q (x) (0, omega) / 2``;
* classic RK4, quaternion renormalised after each step;
* output 12-state ``[p, v, roll, pitch, yaw, Euler rates]`` as in
  ``state_from_internal``.
"""

import math

import numpy as np

COS_PITCH_FLOOR = 1e-12
E_Z = np.array([0.0, 0.0, 1.0])


def rotation_matrix(q):
    """Body-to-inertial rotation matrix of the unit quaternion ``q = (w, x, y, z)``."""
    w, x, y, z = q
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def quaternion_rate(q, omega):
    """``q (x) (0, omega) / 2``."""
    w, v = q[0], q[1:]
    return 0.5 * np.concatenate(([-v @ omega], w * omega + np.cross(v, omega)))


class NumpyPlant:
    """The vehicle's constant arrays, unpacked once into NumPy-friendly form."""

    def __init__(self, body, J, J_inv, rotors):
        self.mass = float(body[0])
        self.gravity = np.array([0.0, 0.0, float(body[1])])
        self.drag = np.array(body[2:5], dtype=float)
        self.tau = float(body[5])
        self.J = np.array(J, dtype=float)
        self.J_inv = np.array(J_inv, dtype=float)
        rotors = np.asarray(rotors, dtype=float)
        self.n = rotors.shape[0]
        # (3, N): body torque per unit produced thrust of each rotor, [y, -x, c]
        self.torque_map = np.vstack([rotors[:, 1], -rotors[:, 0], rotors[:, 2]])
        self.f_min = rotors[:, 3].copy()
        self.f_max = rotors[:, 4].copy()
        self.eff = rotors[:, 5].copy()

    # -------------------------------------------------------------- physics
    def wrench(self, motor_thrust):
        """Total thrust and body torque (3,) of the motors' thrusts (before efficiency)."""
        f = self.eff * motor_thrust
        return f.sum(), self.torque_map @ f

    def derivative(self, x, f_total, torque):
        p_dot = x[3:6]
        q = x[6:10]
        omega = x[10:13]
        R = rotation_matrix(q)
        v_body = R.T @ p_dot
        force_body = -self.drag * v_body * np.abs(v_body) + f_total * E_Z
        v_dot = R @ force_body / self.mass - self.gravity
        omega_dot = self.J_inv @ (torque - np.cross(omega, self.J @ omega))
        return np.concatenate((p_dot, v_dot, quaternion_rate(q, omega), omega_dot))

    def step(self, x, motor, command, dt):
        """One RK4 step; returns the new ``(x, motor)``."""
        target = np.clip(command, self.f_min, self.f_max)
        if self.tau > 0.0:
            d_half = math.exp(-0.5 * dt / self.tau)
            d_full = d_half * d_half
            d_start = 1.0
        else:
            d_half = d_full = d_start = 0.0
        # motor thrust at the stage times t, t + dt/2, t + dt (exact lag)
        w1 = self.wrench(target + (motor - target) * d_start)
        w2 = self.wrench(target + (motor - target) * d_half)
        w4 = self.wrench(target + (motor - target) * d_full)
        k1 = self.derivative(x, *w1)
        k2 = self.derivative(x + 0.5 * dt * k1, *w2)
        k3 = self.derivative(x + 0.5 * dt * k2, *w2)
        k4 = self.derivative(x + dt * k3, *w4)
        x_new = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        x_new[6:10] /= np.linalg.norm(x_new[6:10])
        return x_new, target + (motor - target) * d_full


def state_from_internal(x):
    """The 12-state ``[p, v, roll, pitch, yaw, Euler rates]`` of an internal state."""
    R = rotation_matrix(x[6:10])
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(min(1.0, max(-1.0, -R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    sg, cg = math.sin(roll), math.cos(roll)
    cb = math.cos(pitch)
    if abs(cb) < COS_PITCH_FLOOR:
        cb = COS_PITCH_FLOOR if cb >= 0.0 else -COS_PITCH_FLOOR
    tb = math.sin(pitch) / cb
    T_inv = np.array([[1.0, sg * tb, cg * tb], [0.0, cg, -sg], [0.0, sg / cb, cg / cb]])
    return np.concatenate((x[0:6], [roll, pitch, yaw], T_inv @ x[10:13]))


def integrate_plant(x, motor, commands, dt, body, J, J_inv, rotors, states, internals, motors):
    """Same contract as :func:`nrotor_core.kernels.plant.integrate_plant`."""
    plant = NumpyPlant(body, J, J_inv, rotors)
    xk = np.array(x, dtype=float)
    mk = np.array(motor, dtype=float)
    internals[0] = xk
    motors[0] = mk
    states[0] = state_from_internal(xk)
    for k in range(commands.shape[0]):
        xk, mk = plant.step(xk, mk, commands[k], dt)
        internals[k + 1] = xk
        motors[k + 1] = mk
        states[k + 1] = state_from_internal(xk)
    x[:] = xk
    motor[:] = mk
