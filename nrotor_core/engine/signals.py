"""Process-level shutdown: every started engine is stopped at interpreter exit and on SIGINT/SIGTERM."""

from __future__ import annotations

import atexit
import logging
import signal
import threading
import weakref

__all__ = ["install_signal_handlers", "register", "stop_all"]

log = logging.getLogger("nrotor_core.engine")

_ENGINES: weakref.WeakSet = weakref.WeakSet()


def register(engine) -> None:
    """Remember a started engine (weakly) for :func:`stop_all`."""
    _ENGINES.add(engine)


def stop_all(timeout: float = 2.0) -> None:
    """Stop every started engine of this process."""
    for eng in list(_ENGINES):
        try:
            eng.stop(timeout)
        except Exception:  # stopping the others matters more than this one
            log.exception("stopping engine %r failed", getattr(eng, "name", "?"))


atexit.register(stop_all, 1.0)


def install_signal_handlers(signals=(signal.SIGINT, signal.SIGTERM)) -> dict:
    """Stop every engine on SIGINT/SIGTERM, then carry on as the previous handler would.

    SIGINT then raises ``KeyboardInterrupt``; SIGTERM calls the previous
    Python handler if there was one, else raises ``SystemExit(128 + 15)`` (so
    ``finally`` blocks and ``atexit`` run). Must be called from the main
    thread. Returns the previous handlers, ``{signum: handler}``.
    """
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("install_signal_handlers must be called from the main thread")
    previous = {}

    def handler(signum, frame):
        stop_all()
        prev = previous.get(signum)
        if callable(prev) and prev is not signal.default_int_handler:
            return prev(signum, frame)
        if prev == signal.SIG_IGN:
            return None
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    for s in signals:
        previous[s] = signal.signal(s, handler)
    return previous
