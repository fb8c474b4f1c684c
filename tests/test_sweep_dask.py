"""Sweeps on a Dask distributed cluster (issue 15): the same table as local threads, bit for bit;
each worker loads the kernels once, not per chunk; a worker killed mid-sweep loses no flight.

A LocalCluster of two worker processes (one thread each) is started once for the file; the
sweeps are a few dozen flights of one simulated second.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import dask
import pytest
from distributed import Client, LocalCluster

import nrotor_core as nc
from nrotor_core.sweeps import FAIL_ROTOR, SweepError, sweep

pytestmark = pytest.mark.engine  # worker processes: the slower tier

ROOT = Path(__file__).resolve().parent.parent
VARY = {"vehicle.mass": [0.028, 0.032, 0.036], "controller.pid.position.x.kp": [5.0, 10.0, 20.0, 40.0],
        FAIL_ROTOR: [None, 2]}  # fmt: skip


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(ROOT / "presets" / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def client():
    with (LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
          Client(cluster) as c):  # fmt: skip
        yield c


@pytest.fixture(scope="module")
def local(cf):
    return sweep(cf, VARY, test="step-x", duration=1.0)


def assert_same_table(a, b):
    assert a.names == b.names and len(a) == len(b) == a.planned
    for name in a.names:
        for x, y in zip(a.columns[name], b.columns[name], strict=True):
            nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
            assert nan or (type(x) is type(y) and x == y), (name, x, y)


def test_a_dask_cluster_gives_the_local_table_bit_for_bit(cf, client, local):
    table = sweep(cf, VARY, test="step-x", duration=1.0, client=client, chunk=2)
    assert table.complete and table.info["runner"] == "dask" and table.info["workers"] == 2
    assert_same_table(table, local)
    # both workers flew, and each loaded the kernels on its first chunk only (12 chunks, 2 loads at most)
    assert table.info["chunks"] == 12
    assert len(table.info["processes"]) == 2 and os.getpid() not in table.info["processes"]
    assert table.info["kernel_loads"] <= 2
    again = sweep(cf, VARY, test="step-x", duration=1.0, client=client, chunk=3)
    assert again.info["kernel_loads"] == 0  # the workers kept them
    assert_same_table(again, local)


def test_a_random_sample_on_the_cluster_is_the_local_sample(cf, client):
    vary = {"vehicle.mass": nc.sweeps.Uniform(0.028, 0.036), "controller.pid.position.x.kp": [5.0, 20.0]}
    a = sweep(cf, vary, sample=10, seed=3, test="hover", duration=0.5, client=client, chunk=3)
    b = sweep(cf, vary, sample=10, seed=3, test="hover", duration=0.5)
    assert_same_table(a, b)


def test_a_worker_killed_mid_sweep_loses_no_flight(cf, client, local):
    pids = client.run(os.getpid)  # worker address -> process id
    killed = []

    def progress(done, total):
        if done >= 2 and not killed:  # the sweep is under way: kill one worker process outright
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    table = sweep(cf, VARY, test="step-x", duration=1.0, client=client, chunk=1, progress=progress)
    assert killed and killed[0] not in client.run(os.getpid).values()  # it died (its nanny started another)
    assert table.complete
    assert_same_table(table, local)


def test_the_cli_flies_on_a_local_cluster(tmp_path):
    out = tmp_path / "s.csv"
    run = subprocess.run([sys.executable, "-m", "nrotor_core.sweep_cli", "crazyflie2", "--vary",
                          "vehicle.mass=0.03,0.034", "--test", "hover", "--duration", "0.5", "--dask", "local:1",
                          "--out", str(out), "--json"], capture_output=True, text=True, cwd=ROOT, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert '"runner": "dask"' in run.stdout and '"flights": 2' in run.stdout
    assert len(out.read_text().splitlines()) == 3


def test_an_unreachable_scheduler_is_one_clear_error(cf, monkeypatch):
    flown = []
    monkeypatch.setattr(nc.sweeps.chunks, "fly", lambda *a, **k: flown.append(a))
    with (dask.config.set({"distributed.comm.timeouts.connect": "1s"}),
          pytest.raises(SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:9'")):  # fmt: skip
        sweep(cf, {"vehicle.mass": [0.03]}, client="tcp://127.0.0.1:9")
    assert flown == []
