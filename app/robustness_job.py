"""The Robustness tab's work, in a child process at low priority: sweeps and cell previews.

A sweep of a hundred flights holds the GIL for its set-ups (validation, trim, designs)
and keeps both cores busy with its kernels. In the dashboard's process it would delay the
engine's thread; in :class:`SweepProcess` (``spawn``: a fresh interpreter, no viser, no
inherited threads) niced to :data:`NICE`, the live engine (priority 0) gets a core whenever
it asks and the sweep takes what is left. The child flies with
:func:`nrotor_core.sweep` on its own threads (``processes=False``: no further processes).

Jobs and answers are plain data over one pipe:

* ``("sweep", preset_data, vary, test)`` -> ``("progress", done, total)`` ... then
  ``("table", columns, complete)`` or ``("error", text)``. Any message the parent sends
  while a sweep runs stops it after its running flights (:meth:`SweepProcess.stop` sends
  ``("stop",)``), and the flights done come back with ``complete`` False.
* ``("preview", preset_data, change, channel)`` -> ``("preview", current, candidate)``: the
  standard step response of ``channel`` (:func:`nrotor_core.prediction.predict_step`)
  before and after ``change``, each ``(t, y)`` lists or None (crashed), or ``("error", text)``.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import threading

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


def _serve(conn) -> None:  # pragma: no cover - runs in the child process
    with contextlib.suppress(OSError):
        os.nice(NICE)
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
            # ("stop",) after a sweep ended: nothing to stop
        except Exception as err:  # noqa: BLE001 - report, keep serving
            conn.send(("error", f"{type(err).__name__}: {err}"))


class SweepProcess:
    """The child process of the Robustness tab (module notes): one job at a time.

    :meth:`sweep` and :meth:`preview` block the calling thread (the tab's worker thread)
    until the answer; :meth:`stop` may be called from any other thread meanwhile.
    """

    def __init__(self):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child,), name="nrotor-lab-robustness", daemon=True)
        self._proc.start()
        child.close()
        self._send_lock = threading.Lock()

    @property
    def pid(self) -> int:
        return self._proc.pid

    def _send(self, message) -> None:
        with self._send_lock:
            self._conn.send(message)

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def _recv(self):
        try:
            while not self._conn.poll(0.5):
                if not self._proc.is_alive():
                    raise EOFError
            return self._conn.recv()
        except (EOFError, OSError):
            raise EOFError(f"the sweep process ended (exit status {self._proc.exitcode})") from None

    def sweep(self, preset_data: dict, vary: dict, test: str, progress=None):
        """``(columns, complete)`` of the sweep; ``progress(done, total)`` as it goes.
        Raises ValueError with the child's message when the sweep was refused."""
        self._send(("sweep", preset_data, vary, test))
        while True:
            answer = self._recv()
            if answer[0] == "progress":
                if progress is not None:
                    progress(answer[1], answer[2])
            elif answer[0] == "table":
                return answer[1], answer[2]
            else:
                raise ValueError(answer[1])

    def preview(self, preset_data: dict, change: dict, channel: str):
        """``(current, candidate)`` step responses of ``channel``, each ``(t, y)`` or None."""
        self._send(("preview", preset_data, change, channel))
        answer = self._recv()
        if answer[0] != "preview":
            raise ValueError(answer[1])
        return answer[1], answer[2]

    def stop(self) -> None:
        """Stop the running sweep after its running flights (nothing if none runs)."""
        self._send(("stop",))

    def close(self) -> None:
        self._proc.terminate()
        self._proc.join(2.0)
        self._conn.close()
