"""Calling viser from any thread, safe by construction (issue 11).

What viser 1.1 guarantees for calls from threads other than its event loop (read from
``viser/infra/_async_message_buffer.py``, ``_gui_handles.py``, ``_viser.py``):

* every handle method and property setter ends in ``AsyncMessageBuffer.push`` (one buffer
  shared by every tab, one per tab for ``client.gui`` / ``client.scene`` / ``client.camera``),
  which updates the buffer's dicts under ``buffer_lock`` ("to prevent race conditions when
  pushing messages from different threads") and wakes the sender with
  ``loop.call_soon_threadsafe``;
* coroutine callbacks started from a user thread go through ``run_coroutine_threadsafe``;
  ``ViserServer.get_event_loop()`` is offered "for safe concurrent operations".

One line breaks that promise: ``push`` *also* calls ``message_event.set()`` directly in the
calling thread. ``asyncio.Event`` is not thread-safe: ``set`` iterates the event's waiter
deque and resolves futures while viser's event loop adds and removes waiters on its own
thread, which is the ``RuntimeError: deque mutated during iteration`` the soak test found in
the render thread (and resolving a future off the loop can corrupt the loop's ready queue).

The mechanism here closes it at that lowest layer, for every caller at once:
:func:`make_thread_safe` gives every message buffer of a server (the broadcast one now, each
tab's when it connects, before any code can see that tab) a :class:`LoopBoundEvent`, whose
``set`` runs directly on viser's loop and is handed over with ``call_soon_threadsafe`` from
any other thread. The push itself stays synchronous (so ordering and viser's coalescing of
unsent messages are unchanged); only the wake-up moves to the loop, where viser already
sends one. ``app.server.make_server`` installs it, so *every* thread of nrotor-lab (the
render loop, the Submitter worker, background workers, timers, engine callbacks, viser's
callback pool) may call any viser handle without further care. What stays the caller's
business is ordinary Python: assigning ``handle.value`` runs that handle's synchronous
callbacks in the assigning thread, and our own shared state needs our own locks.

One more thing viser cannot promise from another thread: an edit from a browser is viser
setting the handle's value on its loop and then running the handle's callbacks, which read
``handle.value``. A thread that assigns the value in between (showing the engine's
configuration) makes the callbacks send the old value, and the edit is lost. Whoever writes
the values of controls a browser edits does it on viser's loop, with :func:`call_on_loop`:
there it runs before or after an edit, never inside one.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging

log = logging.getLogger("nrotor-lab")

#: how long installing on the broadcast buffer may wait for viser's loop [s]
INSTALL_TIMEOUT_S = 5.0


def on_loop(loop) -> bool:
    """Whether the calling thread is the one running ``loop``."""
    try:
        return asyncio.get_running_loop() is loop
    except RuntimeError:  # no loop runs in this thread
        return False


class LoopBoundEvent(asyncio.Event):
    """An ``asyncio.Event`` bound to one loop whose :meth:`set` is safe from any thread.

    On the loop's thread it sets at once; from any other thread the set is scheduled on the
    loop with ``call_soon_threadsafe`` (which also wakes the loop), once: while a set is
    scheduled and has not run, further sets add nothing (the render loop pushes a handful of
    messages per frame, and the one wake-up sends all of them, as viser's sender sends every
    message queued when it wakes). After the loop has closed there is nobody left to wake, and
    the set is dropped.
    """

    def __init__(self, loop):
        super().__init__()
        self.owner_loop = loop
        self._scheduled = False  # a set from another thread is on its way to the loop

    def _set_on_loop(self) -> None:
        self._scheduled = False  # (before setting: a push after this line schedules its own)
        asyncio.Event.set(self)

    def set(self) -> None:
        if on_loop(self.owner_loop):
            asyncio.Event.set(self)
            return
        if self._scheduled:  # the scheduled set has not run: it wakes the sender for this message too
            return
        self._scheduled = True
        try:
            self.owner_loop.call_soon_threadsafe(self._set_on_loop)
        except RuntimeError:  # a closed loop (server stopped) has no waiter left
            self._scheduled = False


def call_on_loop(loop, fn, timeout: float):
    """``fn()`` run on ``loop``'s thread, waiting up to ``timeout`` s for it; its result.

    Runs ``fn`` directly where that is the calling thread, where there is no loop (``None``:
    controls without a server, in unit tests) or where the loop does not run (not started,
    stopped). Raises ``TimeoutError`` if the loop did not run it in time; it is then not run
    at all, unless it had already started.
    """
    if loop is None or on_loop(loop) or not loop.is_running():
        return fn()
    future: concurrent.futures.Future = concurrent.futures.Future()

    def run() -> None:
        if not future.set_running_or_notify_cancel():  # the caller gave up waiting
            return
        try:
            future.set_result(fn())
        except BaseException as err:  # noqa: BLE001 - re-raised in the waiting thread
            future.set_exception(err)

    try:
        loop.call_soon_threadsafe(run)
    except RuntimeError:  # closed meanwhile: no browser is left to race with
        return fn()
    try:
        return future.result(timeout)
    except concurrent.futures.TimeoutError:
        future.cancel()
        raise TimeoutError(
            f"viser's event loop did not run {getattr(fn, '__name__', fn)!r} within {timeout} s"
        ) from None


def is_thread_safe(buffer) -> bool:
    """Whether ``buffer`` (a viser ``AsyncMessageBuffer``) wakes its sender safely from any thread."""
    return isinstance(getattr(buffer, "message_event", None), LoopBoundEvent)


def connection_closed(client) -> bool:
    """Whether ``client`` (a viser ``ClientHandle``) has disconnected: its buffer takes no more
    messages (viser warns about each one), though ``on_client_disconnect`` may not have run yet."""
    try:
        return bool(client._websock_connection.get_message_buffer().done)
    except AttributeError:
        return False


def _swap(buffer) -> None:
    """Give ``buffer`` a :class:`LoopBoundEvent`; on viser's loop only (no waiter can be added meanwhile)."""
    if is_thread_safe(buffer):
        return
    old = buffer.message_event
    new = LoopBoundEvent(buffer.event_loop)
    if old.is_set():
        asyncio.Event.set(new)  # no waiter on the new event yet
    buffer.message_event = new
    old.set()  # a sender already waiting on the old event wakes, and waits on the new one from then on


def make_thread_safe(server) -> bool:
    """Make every message buffer of ``server`` (a ``viser.ViserServer``) safe to push to from any thread.

    Idempotent. The broadcast buffer is converted now (on viser's loop, waiting for it); each
    tab's buffer is converted by a connection callback that viser runs on its loop right after
    making the buffer, before the tab is announced to ``on_client_connect`` callbacks or listed
    by ``get_clients()``. Returns False (and logs a warning) if this viser has another structure:
    the dashboard then runs as before, with the race.
    """
    try:
        ws = server._websock_server
        loop = server.get_event_loop()
        broadcast = ws.get_message_buffer()
        broadcast.message_event  # noqa: B018 - present in viser 1.x
    except AttributeError:
        log.warning("this viser version has no message buffer where nrotor-lab expects one: pushes from the "
                    "render thread are not made thread-safe")  # fmt: skip
        return False
    if getattr(ws, "_nrotor_thread_safe", False):
        return True

    def on_connection(conn) -> None:  # viser's loop, before the tab is visible to anyone
        _swap(conn.get_message_buffer())

    ws.on_client_connect(on_connection)
    ws._nrotor_thread_safe = True
    if on_loop(loop):
        _swap(broadcast)
    else:
        future: concurrent.futures.Future = concurrent.futures.Future()

        def swap_there() -> None:
            try:
                _swap(broadcast)
                future.set_result(True)
            except BaseException as err:  # noqa: BLE001 - reported to the waiting thread
                future.set_exception(err)

        loop.call_soon_threadsafe(swap_there)
        future.result(INSTALL_TIMEOUT_S)
    # tabs that connected before the callback was registered: convert their buffers on the loop too
    for conn_state in list(getattr(ws, "_client_state_from_id", {}).values()):
        buf = getattr(conn_state, "message_buffer", None)
        if buf is not None and not is_thread_safe(buf):
            loop.call_soon_threadsafe(_swap, buf)
    return True
