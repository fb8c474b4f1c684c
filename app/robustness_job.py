"""Work kept off the dashboard's process, in a child at low priority: the Robustness tab's
sweeps and cell previews, and the Tuning tab's gain suggestion.

A sweep of a hundred flights holds the GIL for its set-ups (validation, trim, designs)
and keeps both cores busy with its kernels. In the dashboard's process it would delay the
engine's thread; in :class:`SweepProcess` (a fresh interpreter, no viser, no inherited
threads, its own session) niced to :data:`NICE`, the live engine gets the CPU whenever it
asks and the sweep takes what is left. The child flies with
:func:`nrotor_core.sweep` on its own threads (``processes=False``: no further processes).

Jobs and answers are plain data over one pipe:

* ``("sweep", preset_data, vary, test)`` -> ``("progress", done, total)`` ... then
  ``("table", columns, complete)`` or ``("error", text)``. Any message the parent sends
  while a sweep runs stops it after its running flights (:meth:`SweepProcess.stop` sends
  ``("stop",)``), and the flights done come back with ``complete`` False.
* ``("preview", preset_data, change, channel)`` -> ``("preview", current, candidate)``: the
  standard step response of ``channel`` (:func:`nrotor_core.prediction.predict_step`)
  before and after ``change``, each ``(t, y)`` lists or None (crashed), or ``("error", text)``.
* ``("suggest", preset_data, channel, budget)`` -> ``("progress", flights, best)`` ... then
  ``("suggestion", Suggestion)`` (:func:`nrotor_core.tuning.suggest_gains`; its batches fly on
  this process's threads, ``processes=False``) or ``("error", text)``.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from pathlib import Path

#: niceness of the child: the engine's thread (0) wins every core it asks for
NICE = 19


def _response(r):
    return None if r is None else ([float(v) for v in r.t], [float(v) for v in r.y])


def _sweep(conn, preset_data, vary, test) -> None:  # pragma: no cover - runs in the child process
    import nrotor_core as nc

    def progress(done, total):
        conn.send(("progress", done, total))

    stop = conn.poll  # whatever the parent sends during a sweep stops it
    try:
        table = nc.sweep(nc.preset_from_dict(preset_data), vary, test=test, progress=progress, cancel=stop,
                         processes=False)  # fmt: skip
    except nc.NRotorError as err:
        conn.send(("error", str(err)))
        return
    conn.send(("table", table.columns, table.complete))


def _preview(conn, preset_data, change, channel) -> None:  # pragma: no cover - runs in the child process
    import nrotor_core as nc
    from nrotor_core.prediction import predict_step

    preset = nc.preset_from_dict(preset_data)
    try:
        conn.send(("preview", _response(predict_step(preset, channel)), _response(predict_step(preset, channel,
                                                                                               change))))  # fmt: skip
    except nc.NRotorError as err:
        conn.send(("error", str(err)))


def _suggest(conn, preset_data, channel, budget) -> None:  # pragma: no cover - runs in the child process
    import nrotor_core as nc
    from nrotor_core.tuning import suggest_gains

    try:
        s = suggest_gains(nc.preset_from_dict(preset_data), channel, time_budget=budget, processes=False,
                          progress=lambda flights, best: conn.send(("progress", flights, best)))  # fmt: skip
    except nc.NRotorError as err:
        conn.send(("error", str(err)))
        return
    conn.send(("suggestion", s))


def _lowest_priority() -> None:  # pragma: no cover - runs in the child process
    with contextlib.suppress(OSError):  # (the parent has set it already, before the imports)
        os.setpriority(os.PRIO_PROCESS, 0, NICE)


def _lowest_autogroup() -> None:  # pragma: no cover - runs in the child process
    """Its session's autogroup (Linux, where the kernel groups by session) to :data:`NICE`: the
    CPU is shared between autogroups before nice values count, so a niced child in a session of
    its own would still take its group's share of the cores from the dashboard's (measured: the
    engine's p99 lateness 97 ms while a suggestion searched, 9 ms with the group niced)."""
    with contextlib.suppress(OSError):
        Path("/proc/self/autogroup").write_text(str(NICE))


def serve(fd: int) -> None:  # pragma: no cover - runs in the child process
    """The child's loop on the socket ``fd`` (module notes), until the parent closes it."""
    _lowest_priority()
    # what the jobs use, imported while the group still has its own share of the CPU
    import nrotor_core.prediction
    import nrotor_core.sweeps
    import nrotor_core.tuning  # noqa: F401

    _lowest_autogroup()
    conn = Connection(fd)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        try:
            if job[0] == "sweep":
                _sweep(conn, *job[1:])
            elif job[0] == "preview":
                _preview(conn, *job[1:])
            elif job[0] == "suggest":
                _suggest(conn, *job[1:])
            # ("stop",) after a sweep ended: nothing to stop
        except (EOFError, OSError):
            return  # the parent has gone
        except Exception as err:  # noqa: BLE001 - report, keep serving
            conn.send(("error", f"{type(err).__name__}: {err}"))


_CHILD_CODE = "import sys; from app.robustness_job import serve; serve(int(sys.argv[1]))"


class SweepProcess:
    """The child process of the Robustness tab (module notes): one job at a time.

    A fresh ``python -c`` interpreter (:data:`sys.executable`, this process's ``sys.path``;
    never forked, and the parent's main module is not imported again), niced to :data:`NICE`
    as soon as it exists, in a session of its own: with autogroups (Linux's default on
    desktops and many servers) the CPU is shared between sessions before nice values count,
    so in the dashboard's session the child's CPU time would count against that session,
    engine included, however niced the child is; in its own it is a session like any other,
    and the dashboard's keeps its share. :meth:`sweep` and :meth:`preview` block
    the calling thread (the tab's worker thread) until the answer; :meth:`stop` may be called
    from any other thread meanwhile.
    """

    def __init__(self):
        mine, theirs = socket.socketpair()
        path = os.pathsep.join(p for p in sys.path if p)  # this process's app and nrotor_core, installed or not
        env = dict(os.environ, PYTHONPATH=path, NROTOR_QUIET="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", _CHILD_CODE, str(theirs.fileno())],
                                          pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL,
                                          start_new_session=True)  # fmt: skip
        finally:
            theirs.close()
        with contextlib.suppress(OSError):  # at once, before its imports
            os.setpriority(os.PRIO_PROCESS, self._proc.pid, NICE)
        self._conn = Connection(mine.detach())
        self._send_lock = threading.Lock()

    @property
    def pid(self) -> int:
        return self._proc.pid

    def _send(self, message) -> None:
        with self._send_lock:
            self._conn.send(message)

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def _recv(self):
        try:
            while not self._conn.poll(0.5):
                if not self.alive:
                    raise EOFError
            return self._conn.recv()
        except (EOFError, OSError):
            raise EOFError(f"the sweep process ended (exit status {self._proc.poll()})") from None

    def sweep(self, preset_data: dict, vary: dict, test: str, progress=None):
        """``(columns, complete)`` of the sweep; ``progress(done, total)`` as it goes.
        Raises ValueError with the child's message when the sweep was refused."""
        self._send(("sweep", preset_data, vary, test))
        answer = self._answer("table", progress)
        return answer[1], answer[2]

    def _answer(self, kind: str, progress=None) -> tuple:
        """The child's next answer of ``kind``, handing each ``("progress", a, b)`` before it to
        ``progress(a, b)``; ValueError with the child's message when it refused."""
        while True:
            answer = self._recv()
            if answer[0] == "progress":
                if progress is not None:
                    progress(answer[1], answer[2])
            elif answer[0] == kind:
                return answer
            else:
                raise ValueError(answer[1])

    def preview(self, preset_data: dict, change: dict, channel: str):
        """``(current, candidate)`` step responses of ``channel``, each ``(t, y)`` or None."""
        self._send(("preview", preset_data, change, channel))
        answer = self._answer("preview")
        return answer[1], answer[2]

    def suggest(self, preset_data: dict, channel: str, budget: float, progress=None):
        """The :class:`nrotor_core.tuning.Suggestion` for ``channel``; ``progress(flights, best)``
        after each generation. Raises ValueError with the child's message when it was refused."""
        self._send(("suggest", preset_data, channel, float(budget)))
        return self._answer("suggestion", progress)[1]

    def stop(self) -> None:
        """Stop the running sweep after its running flights (nothing if none runs)."""
        with contextlib.suppress(OSError):
            self._send(("stop",))

    def close(self) -> None:
        """End the child now (a sweep it was flying is dropped) without waiting for it."""
        with contextlib.suppress(OSError):
            self._conn.close()
        with contextlib.suppress(OSError):
            self._proc.kill()
        threading.Thread(target=self._proc.wait, name="nrotor-lab-robustness-reap", daemon=True).start()
