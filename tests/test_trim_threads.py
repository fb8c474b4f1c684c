"""The trim cache (:func:`nrotor_core.trim.trim`) is shared by the threads of a sweep and the
dashboard: threads that fill and evict it at the same time must each get their own vehicle's
trim, never a KeyError from two evictions of the same oldest entry."""

from __future__ import annotations

import importlib
import sys
import threading

import numpy as np

import nrotor_core as nc

trim_module = importlib.import_module("nrotor_core.trim")  # nc.trim is the function


def test_threads_filling_and_evicting_the_cache_at_once_each_get_their_trim(crazyflie, monkeypatch):
    # a cache of 2 entries and many distinct vehicles: nearly every call evicts, from 8 threads at once
    monkeypatch.setattr(trim_module, "_TRIM_CACHE_SIZE", 2)
    monkeypatch.setattr(trim_module, "_TRIM_CACHE", {})
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    masses = [crazyflie.mass * (0.9 + 0.2 * i / 23) for i in range(24)]
    vehicles = [crazyflie.replace(mass=m) for m in masses]
    errors, wrong = [], []
    start = threading.Barrier(8)

    def hammer(offset):
        start.wait()
        try:
            for k in range(120):
                v = vehicles[(offset + 5 * k) % len(vehicles)]
                f = nc.trim(v).thrusts
                # eq. 4.1 for rotors along z: the thrusts carry the weight m g, whichever thread asked
                if not np.isclose(f.sum(), v.mass * v.gravity, rtol=1e-9, atol=0.0):
                    wrong.append((v.mass, f.sum()))
        except Exception as err:  # noqa: BLE001 - collected and reported below
            errors.append(repr(err))

    threads = [threading.Thread(target=hammer, args=(i,)) for i in range(8)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old_switch)
    assert errors == [], errors[:3]
    assert wrong == []
    assert len(trim_module._TRIM_CACHE) <= 2
