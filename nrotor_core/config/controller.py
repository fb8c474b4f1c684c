"""The preset's ``controller:`` section as validated objects (data and checks only).

The architecture is the cascaded, decoupled one of sec. 4.3 (Figures 4.2-4.4):

* **outer loop** (position and attitude, at ``outer_rate_hz``): the inertial
  x-y error is rotated into the yaw frame by the measured yaw (Figure 4.3);
  x is controlled through pitch, y through roll, z through the total thrust,
  yaw through the yaw rate. Outputs: ``f_total`` and the body-rate
  references ``omega_ref``.
* **inner loop** (body rates, at ``inner_rate_hz``): one controller per body
  axis (Figure 4.4), output the body torques.
* **allocation**: ``[f_total, tau]`` to rotor thrusts through the controller
  model's layout (:mod:`nrotor_core.control.allocation`).

PID gains are in acceleration units so that one set of numbers reads the same
on a 30 g and a 6 kg vehicle: the position loops output a desired acceleration
[m/s^2] per metre of error (turned into a tilt ``a / g`` for x and y and a
thrust ``m (g + a)`` for z), the attitude loops a body rate [rad/s] per rad,
and the rate loops an angular acceleration [rad/s^2] per rad/s (turned into a
torque by the controller model's inertia ``J``).

LQR weights ``Q`` (diagonal, per state) and ``R`` are per decoupled channel on
the models of eq. 4.12 (x: ``[p_x, v_x, pitch]``, input ``omega_y,ref``; y:
``[p_y, v_y, roll]``, input ``omega_x,ref``; z: ``[p_z, v_z]``, input
``Delta f_total``; yaw: ``[yaw]``, input ``omega_z,ref``) and eq. 4.11 per
body axis (state ``omega_i``, input ``tau_i``). A channel with ``integral:
true`` gets one more state, the integral of its error (``p - r``, ``yaw -
r`` or ``omega - omega_ref``), and one more ``Q`` entry: z needs it against
a mass mismatch, the rate loops against the torque of a damaged rotor or a
CoG offset.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from ..errors import PresetError
from ..validation import Limit, check_number, check_vector, reject_unknown

CONTINUOUS = "continuous"
RATE_LIMIT = Limit(1.0, 10000.0, "Hz")

GAIN = Limit(0.0, 1.0e6, "")
FILTER = Limit(0.0, 10.0, "s")
INTEGRAL_LIMIT = Limit(0.0, 1.0e6, "")
WEIGHT = Limit(0.0, 1.0e12, "")
R_WEIGHT = Limit(0.0, 1.0e15, "", low_open=True)


@dataclass(frozen=True)
class PIDGains:
    """One PID channel: ``u = kp e + ki int(e) - kd d(y)/dt`` (derivative on the measurement).

    ``filter`` is the time constant of the first-order filter on the
    derivative term [s] (0: none); ``integral_limit`` bounds ``|ki int(e)|``
    in output units (anti-windup, together with conditional integration while
    the output saturates).
    """

    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    filter: float = 0.0
    integral_limit: float = 1.0e6

    def to_dict(self) -> dict:
        return {
            "kp": self.kp,
            "ki": self.ki,
            "kd": self.kd,
            "filter": self.filter,
            "integral_limit": self.integral_limit,
        }


PID_GROUPS = {"position": ("x", "y", "z"), "attitude": ("roll", "pitch", "yaw"), "rate": ("roll", "pitch", "yaw")}
PID_UNITS = {
    "position": "m/s^2 per m (ki: per m s, kd: per m/s)",
    "attitude": "rad/s per rad",
    "rate": "rad/s^2 per rad/s",
}


@dataclass(frozen=True)
class PIDConfig:
    """Gains of every loop and channel, ``groups[group][channel] -> PIDGains``."""

    position: dict = field(
        default_factory=lambda: {
            "x": PIDGains(10.0, 0.5, 5.0),
            "y": PIDGains(10.0, 0.5, 5.0),
            "z": PIDGains(64.0, 24.0, 12.0),
        }
    )
    attitude: dict = field(
        default_factory=lambda: {"roll": PIDGains(10.0, 10.0), "pitch": PIDGains(10.0, 10.0), "yaw": PIDGains(6.0, 4.0)}
    )
    rate: dict = field(default_factory=lambda: {
        "roll": PIDGains(80.0), "pitch": PIDGains(80.0), "yaw": PIDGains(60.0)})  # fmt: skip

    def gains(self, group: str, channel: str) -> PIDGains:
        return getattr(self, group)[channel]

    def with_gain(self, group: str, channel: str, **changes) -> PIDConfig:
        groups = {g: dict(getattr(self, g)) for g in PID_GROUPS}
        groups[group][channel] = replace(groups[group][channel], **changes)
        return PIDConfig(**groups)

    def to_dict(self) -> dict:
        return {g: {c: getattr(self, g)[c].to_dict() for c in PID_GROUPS[g]} for g in PID_GROUPS}


LQR_CHANNELS = {"x": 3, "y": 3, "z": 2, "yaw": 1}
LQR_RATE_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class LQRWeights:
    """Diagonal ``Q`` (one entry per channel state, one more with ``integral``) and scalar ``R``."""

    Q: tuple[float, ...]
    R: float
    integral: bool = False

    def to_dict(self) -> dict:
        return {"Q": list(self.Q), "R": self.R, "integral": self.integral}


@dataclass(frozen=True)
class LQRConfig:
    """LQR weights per channel (defaults sized for the Crazyflie; presets set their own)."""

    x: LQRWeights = LQRWeights((1.0, 0.3, 0.1), 1.0)
    y: LQRWeights = LQRWeights((1.0, 0.3, 0.1), 1.0)
    z: LQRWeights = LQRWeights((1.0, 0.03, 3.0), 0.03, True)
    yaw: LQRWeights = LQRWeights((1.0, 1.0), 0.03, True)
    # rate loops: R = 1 / (120 J_ii)^2 puts the proportional pole near 120 rad/s on the Crazyflie
    rate: dict = field(default_factory=lambda: {
        "roll": LQRWeights((1.0, 1.0e4), 2.5e5, True), "pitch": LQRWeights((1.0, 1.0e4), 2.5e5, True),
        "yaw": LQRWeights((1.0, 1.0e4), 8.1e4, True)})  # fmt: skip

    def weights(self, channel: str) -> LQRWeights:
        return getattr(self, channel)

    def to_dict(self) -> dict:
        out = {c: getattr(self, c).to_dict() for c in LQR_CHANNELS}
        out["rate"] = {a: self.rate[a].to_dict() for a in LQR_RATE_AXES}
        return out


@dataclass(frozen=True)
class Limits:
    """Output limits of the outer loop [rad, rad/s]; thrust is limited by the rotors' range.

    The rate loops' torque requests have no setting: they are limited to what the
    allocation can produce about each axis at hover
    (:func:`nrotor_core.control.allocation.torque_authority`), with their
    integrators frozen while a request lies beyond it (anti-windup).
    """

    max_tilt: float = 0.5
    max_rate: float = 6.0
    max_yaw_rate: float = 3.0

    def to_dict(self) -> dict:
        return {"max_tilt": self.max_tilt, "max_rate": self.max_rate, "max_yaw_rate": self.max_yaw_rate}


LIMIT_RANGES = {
    "max_tilt": Limit(0.01, 1.5, "rad"),
    "max_rate": Limit(0.1, 100.0, "rad/s"),
    "max_yaw_rate": Limit(0.1, 100.0, "rad/s"),
}


@dataclass(frozen=True)
class ControllerConfig:
    """The ``controller:`` section.

    Attributes
    ----------
    type : "pid" or "lqr"
    inner_rate_hz, outer_rate_hz : float or "continuous"
        Update rates; ``"continuous"`` evaluates the loop at every plant step.
        Between updates the outputs are held (zero-order hold). A rate is
        realised as a whole number of plant steps (the nearest one).
    model : dict
        Overrides of the vehicle fields for the controller's belief
        ("_for_controller"); empty means an exact copy of the true vehicle.
    pid, lqr : PIDConfig, LQRConfig
    limits : Limits
    """

    type: str = "pid"
    inner_rate_hz: float | str = 500.0
    outer_rate_hz: float | str = 100.0
    model: dict = field(default_factory=dict)
    pid: PIDConfig = field(default_factory=PIDConfig)
    lqr: LQRConfig = field(default_factory=LQRConfig)
    limits: Limits = field(default_factory=Limits)

    def to_dict(self) -> dict:
        return {
            "type": self.type,
            "inner_rate_hz": self.inner_rate_hz,
            "outer_rate_hz": self.outer_rate_hz,
            "model": _plain(self.model),
            "pid": self.pid.to_dict(),
            "lqr": self.lqr.to_dict(),
            "limits": self.limits.to_dict(),
        }


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def decimation(rate, dt: float) -> int:
    """Plant steps per controller update for ``rate`` (``"continuous"``: 1)."""
    if rate == CONTINUOUS:
        return 1
    return max(1, round(1.0 / (float(rate) * dt)))


# ------------------------------------------------------------------ parsing
def _rate(value, path):
    if value == CONTINUOUS:
        return CONTINUOUS
    if isinstance(value, str):
        raise PresetError(f"must be a rate in {RATE_LIMIT.describe()} or 'continuous', got {value!r}", path)
    return check_number(value, path, RATE_LIMIT)


def _mapping(data, path, allowed):
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise PresetError("must be a mapping", path)
    reject_unknown(data, allowed, path)
    return data


def pid_gains_from_dict(data, path, default: PIDGains) -> PIDGains:
    data = _mapping(data, path, ("kp", "ki", "kd", "filter", "integral_limit"))
    limits = {"kp": GAIN, "ki": GAIN, "kd": GAIN, "filter": FILTER, "integral_limit": INTEGRAL_LIMIT}
    changes = {k: check_number(v, f"{path}.{k}", limits[k]) for k, v in data.items()}
    return replace(default, **changes)


def pid_from_dict(data, path="controller.pid", default: PIDConfig | None = None) -> PIDConfig:
    default = default or PIDConfig()
    data = _mapping(data, path, PID_GROUPS)
    groups = {}
    for group, channels in PID_GROUPS.items():
        gdata = _mapping(data.get(group), f"{path}.{group}", channels)
        groups[group] = {
            c: pid_gains_from_dict(gdata.get(c), f"{path}.{group}.{c}", default.gains(group, c)) for c in channels
        }
    return PIDConfig(**groups)


def _weights(data, path, n, default: LQRWeights) -> LQRWeights:
    """One channel's ``{Q, R, integral}``; ``n`` states without the integral."""
    data = _mapping(data, path, ("Q", "R", "integral"))
    integral = data.get("integral", default.integral)
    if not isinstance(integral, bool):
        raise PresetError(f"must be true or false, got {integral!r}", f"{path}.integral")
    n_states = n + (1 if integral else 0)
    if "Q" in data:
        Q = check_vector(data["Q"], f"{path}.Q", n_states, WEIGHT)
    else:  # the default, resized when integral action was switched
        Q = (default.Q + (default.Q[-1],))[:n] + ((default.Q[n] if len(default.Q) > n else 1.0),) * (n_states - n)
    R = check_number(data["R"], f"{path}.R", R_WEIGHT) if "R" in data else default.R
    return LQRWeights(tuple(Q), R, integral)


def lqr_from_dict(data, path="controller.lqr", default: LQRConfig | None = None) -> LQRConfig:
    default = default or LQRConfig()
    data = _mapping(data, path, tuple(LQR_CHANNELS) + ("rate",))
    kw = {c: _weights(data.get(c), f"{path}.{c}", n, default.weights(c)) for c, n in LQR_CHANNELS.items()}
    rdata = _mapping(data.get("rate"), f"{path}.rate", LQR_RATE_AXES)
    kw["rate"] = {a: _weights(rdata.get(a), f"{path}.rate.{a}", 1, default.rate[a]) for a in LQR_RATE_AXES}
    return LQRConfig(**kw)


CONTROLLER_KEYS = ("type", "inner_rate_hz", "outer_rate_hz", "model", "pid", "lqr", "limits")
MODEL_KEYS = ("mass", "gravity", "inertia", "cog_offset", "body_drag", "motor_time_constant", "rotors", "efficiency")


def controller_from_dict(data, path="controller") -> ControllerConfig:
    """A :class:`ControllerConfig` from a preset's ``controller:`` section (every field optional)."""
    data = _mapping(data, path, CONTROLLER_KEYS)
    kind = data.get("type", "pid")
    if kind not in ("pid", "lqr"):
        raise PresetError(f"must be 'pid' or 'lqr', got {kind!r}", f"{path}.type")
    inner = _rate(data.get("inner_rate_hz", 500.0), f"{path}.inner_rate_hz")
    outer = _rate(data.get("outer_rate_hz", 100.0), f"{path}.outer_rate_hz")
    model = _mapping(data.get("model"), f"{path}.model", MODEL_KEYS)
    ldata = _mapping(data.get("limits"), f"{path}.limits", tuple(LIMIT_RANGES))
    limits = Limits(**{k: check_number(v, f"{path}.limits.{k}", LIMIT_RANGES[k]) for k, v in ldata.items()})
    return ControllerConfig(
        type=kind,
        inner_rate_hz=inner,
        outer_rate_hz=outer,
        model=dict(model),
        pid=pid_from_dict(data.get("pid"), f"{path}.pid"),
        lqr=lqr_from_dict(data.get("lqr"), f"{path}.lqr"),
        limits=limits,
    )


def rate_hz(rate, dt: float) -> float:
    """The rate actually realised for ``rate`` with plant step ``dt`` [Hz]."""
    return 1.0 / (decimation(rate, dt) * dt)
