"""``nrotor``'s flight commands: ``simulate`` flies the preset's reference, ``analyse`` studies its closed loop."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from .analysis import analyse
from .cli_input import _load
from .cli_output import _emit, _table
from .errors import PresetError, escape_text
from .simulation import simulate, simulate_euler_replay


def _euler_replay(p, args):
    """The flight recorded at every step and its Euler-angle replay (``--euler-replay``, 2.6.3 f)."""
    return simulate_euler_replay(p, args.duration)


def cmd_simulate(args):
    p = _load(args)
    replay = None
    if args.euler_replay:
        result, replay = _euler_replay(p, args)
    else:
        result = simulate(p, args.duration)
    replay_out = None
    if args.out:
        try:
            result.to_csv(args.out)
            if replay is not None:  # beside it: run.csv -> run_euler_replay.csv
                out = Path(args.out)
                replay_out = str(out.with_name(f"{out.stem}_euler_replay{out.suffix or '.csv'}"))
                replay.to_csv(replay_out)
        except OSError as err:
            raise PresetError(f"cannot write {args.out}: {err.strerror}", "--out") from None
    crash = result.crash
    payload = {
        "preset": p.name,
        "duration": float(result.t[-1]) if len(result.t) else 0.0,
        "crashed": crash is not None,
        "crash": None if crash is None else {"time": crash.time, "reason": crash.reason},
        "metrics": result.metrics(),
        "events": [{"time": t, "event": text} for t, text in result.events],
        "estimation": {
            "rms": result.estimation_metrics(),
            "estimators": {"attitude": p.estimation.attitude.estimator, "position": p.estimation.position.estimator},
        },
    }
    if len(result.t):
        end = result.states[-1]
        payload["final"] = {"time": float(result.t[-1]), "position": end[0:3].tolist(),
                            "speed": float(np.linalg.norm(end[3:6])), "attitude_deg": np.degrees(end[6:9]).tolist()}  # fmt: skip
    rows = []
    for ch, m in payload["metrics"].items():
        rows.append([ch, m.get("rise_time"), m.get("overshoot_percent"), m.get("settling_time"),
                     m.get("steady_state_error"), m["rms_error"]])  # fmt: skip
    crash_text = f"at t = {crash.time:.3f} s: {escape_text(crash.reason)}" if crash else ""
    text = [
        f"{escape_text(p.name)}: {payload['duration']:.3f} s simulated with {p.controller.type.upper()}"
        + (f" -- CRASH {crash_text}" if crash else ""),
        _table(["channel", "rise [s]", "overshoot [%]", "settling 2% [s]", "steady err", "rms err"], rows),
    ]
    if "final" in payload:
        f = payload["final"]
        pos = ", ".join(f"{round(v, 4) + 0.0:.4f}" for v in f["position"])
        roll, pitch, yaw = (round(a, 2) + 0.0 for a in f["attitude_deg"])
        text.append(f"at the end (t = {f['time']:.3f} s): position ({pos}) m, speed {round(f['speed'], 4) + 0.0:.4f} m/s, "
                    f"roll {roll:.2f} deg, pitch {pitch:.2f} deg, yaw {yaw:.2f} deg")  # fmt: skip
    for ch, m in payload["metrics"].items():
        if m.get("wrapped"):
            what = (
                "the same heading: nothing to turn, so no rise, overshoot or settling"
                if m["step_size"] == 0.0
                else f"a turn of {m['step_size']:+.3g} rad the short way round, which the metrics measure"
            )
            text.append(f"{ch}: the reference jumped by {m['reference_step_size']:+.3g} rad, {what}")  # fmt: skip
    if not p.estimation.ideal:
        e = payload["estimation"]["rms"]
        text.append(f"estimation ({p.estimation.attitude.estimator} attitude, {p.estimation.position.estimator} "
                    f"position), RMS error: position {e['position']:.3g} m, velocity {e['velocity']:.3g} m/s, "
                    f"attitude {e['attitude']:.3g} rad, Euler rates {e['euler_rates']:.3g} rad/s")  # fmt: skip
    text += [f"t = {t:.3f} s: {escape_text(what)}" for t, what in result.events]
    if replay is not None:
        k = replay.parted_index
        payload["euler_replay"] = {
            "parted_at": replay.parted_at,
            "flight_pitch_at_parting_deg": None if k is None else math.degrees(result.states[k, 7]),
            "replay_pitch_at_parting_deg": None if k is None else math.degrees(replay.states[k, 7]),
            "attitude_error_at_parting_deg": None if k is None else math.degrees(replay.attitude_error[k]),
            "stopped_at": replay.stopped_at,
            "reason": replay.reason,
            "max_euler_rate": replay.max_euler_rate,
            "summary": replay.summary(result.states),
        }
        text.append("Euler-angle replay (eq. 2.15 integrated with RK4 on [p, p_dot, psi, psi_dot], fed this "
                    "quaternion flight's produced thrusts and kicks, discussion 2.6.3 f): "
                    + replay.summary(result.states))  # fmt: skip
    if args.out:
        text.append(f"wrote {escape_text(args.out)}")
    if replay_out is not None:
        payload["euler_replay"]["csv"] = replay_out
        text.append(f"wrote the Euler-angle replay to {escape_text(replay_out)}")
    _emit(args, payload, text)
    if crash and not args.json:
        print(f"nrotor simulate: crash {crash_text}", file=sys.stderr)


def _db(v) -> str:
    return "-" if v is None else f"{v:+.3g}"


def cmd_analyse(args):
    p = _load(args)
    a = analyse(p)
    payload = a.to_dict()
    rows, notes = [], []
    for name, ch in a.channels.items():
        eig = ", ".join(f"{e.real:.3g}{e.imag:+.3g}j" if abs(e.imag) > 1e-9 else f"{e.real:.3g}"
                        for e in ch.eigenvalues)  # fmt: skip
        gm = _db(ch.gain_margin_db) + (" (cond.)" if ch.conditionally_stable else "")
        rows.append([name, ch.stable, gm, ch.phase_margin_deg, eig])
        if ch.conditionally_stable:
            notes.append(f"{name}: conditionally stable: gain margin {ch.gain_margin_db:.3g} dB is a gain-reduction "
                         f"margin: the loop tolerates a gain reduction by up to {-ch.gain_margin_db:.3g} dB "
                         f"(to {ch.gain_margin:.3g} x), and goes unstable if its gain drops further")  # fmt: skip
    lag = f", motor lag {a.motor_time_constant:g} s" if a.motor_time_constant > 0 else ", no motor lag"
    fast = "the motors' pole 1/tau" if a.separation_inner_from == "motors" else a.separation_inner_from
    separation = (f" (slowest inner pole {a.separation_inner:.3g} 1/s: {fast}; fastest outer pole "
                  f"{a.separation_outer:.3g} 1/s: {a.separation_outer_from}, inner loop ideal)"
                  if a.separation_inner_from and a.separation_outer_from else "")  # fmt: skip
    text = [
        f"{escape_text(p.name)}: {p.controller.type.upper()}, outer {a.outer_rate_hz:g} Hz, inner {a.inner_rate_hz:g} Hz"
        + lag,
        f"full sampled loop: {'stable' if a.stable else 'UNSTABLE'} (spectral radius {a.spectral_radius:.4f})",
        f"inner/outer separation ratio: {a.separation_ratio:.3g}{separation}"
        + ("  -- WARNING: below 5, the cascade assumption of sec. 4.3.2 is weak" if a.separation_warning else ""),
        "channels as flown: x, y and yaw around their inner loop and the motors, z through the motors, "
        "the rate axes with the motors",
        _table(["channel", "stable", "gain margin [dB]", "phase margin [deg]", "eigenvalues [1/s]"], rows),
        "gain margin: how much the loop gain (loop broken at the channel's input) may change before the loop "
        "goes unstable; above 0 dB an increase, below 0 dB a reduction (cond. = conditionally stable); "
        "'-': the phase never crosses -180 deg, no gain limit found",
        *notes,
        *([a.note] if a.note else []),
    ]
    _emit(args, payload, text)
