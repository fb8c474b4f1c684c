"""Real-time engine: the closed loop in its own thread, paced to the wall clock.

INTERFACE CONTRACT (issue 4); the dashboard (app/) and tests rely on it.

    eng = Engine(preset, history_seconds=30.0)
    eng.start()                    # starts the simulation thread (running, speed 1.0)
    eng.pause(); eng.resume()
    eng.step(n=1)                  # while paused: advance n plant steps, return when done
    eng.reset(start=None)          # back to the preset's initial state; start "hover"|"ground"|None
    eng.set_speed(2.0)             # 0.1 .. 10 (PresetError outside)
    ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 8.0}}}}})
                                   # nested dict in the preset format, deep-merged into the
                                   # current configuration (dicts merge, lists replace), validated
                                   # with nrotor_core.presets.preset_from_dict in the CALLER's thread
                                   # (PresetError raised there, running config untouched), packed
                                   # (trim, LQR design, allocation) in the caller's thread, then
                                   # swapped in whole at the next step boundary.
                                   # Returns a Change: .version (int), .wait(timeout) -> bool
    eng.submit_preset(preset)      # replace the whole configuration (keeps the flight state)
    eng.load_preset(preset)        # replace configuration and reset to its initial state
    eng.kick(force=(fx, fy, fz), torque=(tx, ty, tz), duration=0.05)   # N, N m (body frame for
                                   # torque, inertial for force), applied from the next step
    eng.set_rotor_efficiency(i, value)  # true vehicle only (the controller does not know)
    eng.fail_rotor(i); eng.repair_rotor(i)
    eng.add_mass(dm)               # payload on the true vehicle, kg (may be negative)
    snap = eng.snapshot()          # Snapshot, never blocks the sim thread more than microseconds
    hist = eng.history(seconds=None)   # dict of numpy arrays, decimated (see History)
    eng.events                     # list[Event(t, kind, text)]: every injected event and crash
    eng.counters                   # Counters(steps, chunks, overruns, rtf, lateness_p50, lateness_p99)
    eng.preset                     # the current configuration as a Preset
    eng.config_version             # int, increments with every applied change
    eng.status                     # "running" | "paused" | "crashed" | "stopped" | "error"
    eng.stop(timeout=2.0)          # join the thread

Snapshot fields: t, state (12,), quaternion (4,), body_rates (3,), reference (4,),
commands (N,), thrusts (N,) produced, saturated (N,) bool, internals (7,)
(omega_ref, f_total, tau), integrators (9,), config_version, status, crash (str or None),
speed, rtf.
"""
