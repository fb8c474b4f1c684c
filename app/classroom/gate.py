"""A viser server that only a holder of its key can open, with each tab's traffic rate-limited.

viser's page connects its websocket to the URL given by the page's ``?websocket=`` query (else
to the page's own address without the query), and viser 1.1 accepts a websocket on any path.
So a classroom page is ``http://HOST:PORT/?websocket=ws://HOST:PORT/<key>``: the key travels
in the websocket's request path, which the server reads before the tab gets a single message.

:func:`install_gate` puts a callback first in the list viser's low-level websocket server runs
for a new connection, before viser registers the tab (read from ``viser/infra/_infra.py`` and
``viser/_viser.py``, 1.1.1: the low-level callbacks run after the handshake and before the
connection's senders and receiver start; viser counts a tab as a client only after its first
camera message). A connection whose path ``check`` refuses is closed there (code 1008): it
never receives the page's state, no ``on_client_connect`` runs for it, and nothing it sends is
read. An accepted connection's receiver is throttled (:class:`Throttle`): a tab sending more
than its share waits (its messages stay in order), a single message larger than
``max_message_bytes`` closes it, and an upload declaring more than ``max_upload_bytes`` (a
preset file's limit) is dropped at its start message, so viser never buffers its parts.

These are viser internals (``_websock_server``, ``_client_connect_cb``, ``_live_connections``);
``tests/test_classroom.py`` checks them against the installed viser.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from urllib.parse import unquote

import msgspec

from nrotor_core.yamlio import MAX_PRESET_BYTES

log = logging.getLogger("nrotor-lab")

#: websocket close code for a refused key (RFC 6455: policy violation)
REFUSED = 1008


class Throttle:
    """A token bucket: ``rate`` units per second, at most ``burst`` saved up."""

    def __init__(self, rate: float, burst: float, clock=time.monotonic):
        self.rate, self.burst, self._clock = float(rate), float(burst), clock
        self._tokens, self._t = float(burst), clock()

    def delay(self, amount: float) -> float:
        """Take ``amount``; the seconds to wait before it may go (0 while within the budget)."""
        now = self._clock()
        self._tokens = min(self.burst, self._tokens + (now - self._t) * self.rate)
        self._t = now
        self._tokens -= amount
        return 0.0 if self._tokens >= 0 else -self._tokens / self.rate


class Limits:
    """What one tab may send: messages and bytes per second (with bursts), one message's size, and the
    declared size of one upload (a preset file: :data:`nrotor_core.yamlio.MAX_PRESET_BYTES`)."""

    def __init__(self, messages_per_s: float = 120.0, message_burst: float = 600.0,
                 bytes_per_s: float = 512 * 1024, byte_burst: float = 3 * 1024 * 1024,
                 max_message_bytes: int = 2 * 1024 * 1024, max_upload_bytes: int = MAX_PRESET_BYTES):  # fmt: skip
        self.messages_per_s, self.message_burst = messages_per_s, message_burst
        self.bytes_per_s, self.byte_burst = bytes_per_s, byte_burst
        self.max_message_bytes = max_message_bytes
        self.max_upload_bytes = max_upload_bytes


def websocket_path(server, client_id: int) -> str | None:
    """The request path (URL-decoded, query included) of tab ``client_id``'s websocket."""
    conn = server._websock_server._live_connections.get(client_id)
    return None if conn is None else unquote(conn.request.path)


def install_gate(server, check: Callable[[str], bool], limits: Limits | None = None, on_refused=None,
                 on_upload_refused=None) -> None:  # fmt: skip
    """Refuse every websocket of ``server`` whose request path ``check(path)`` rejects; throttle the rest.

    ``on_refused(path)`` is told of each refusal (the path is not logged here: it may hold a key);
    ``on_upload_refused(client_id, filename, size)`` of each upload dropped for its size (viser
    never sees its start, so it ignores its parts).
    """
    ws = server._websock_server
    limits = limits or Limits()

    async def gate(conn) -> None:
        connection = ws._live_connections.get(conn.client_id)
        if connection is None:
            return
        path = unquote(connection.request.path)
        try:
            ok = bool(check(path))
        except Exception:
            log.exception("the classroom gate's check failed")
            ok = False
        if not ok:
            if on_refused is not None:
                on_refused(path)
            await connection.close(REFUSED, "this page needs its classroom link")
            return
        _throttle(
            connection, limits, lambda name, size: on_upload_refused and on_upload_refused(conn.client_id, name, size)
        )

    ws._client_connect_cb.insert(0, gate)


#: the one message type whose content the gate reads (an upload's start, with its declared size)
_UPLOAD_START = b"FileTransferStartUpload"


def _oversized_upload(raw: bytes, limit: int) -> tuple[str, int] | None:
    """``(filename, size)`` if ``raw`` starts an upload larger than ``limit`` bytes, else None."""
    if _UPLOAD_START not in raw:
        return None
    try:
        msg = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return None
    if not isinstance(msg, dict) or msg.get("type") != "FileTransferStartUpload":
        return None
    size = msg.get("size_bytes")
    return (str(msg.get("filename", "")), int(size)) if isinstance(size, int) and size > limit else None


def _throttle(connection, limits: Limits, refused_upload) -> None:
    """Wrap ``connection.recv`` so that the tab's messages are paced by ``limits``."""
    messages = Throttle(limits.messages_per_s, limits.message_burst)
    data = Throttle(limits.bytes_per_s, limits.byte_burst)
    recv = connection.recv
    if hasattr(connection, "protocol"):  # websockets >= 13 reads this before the message is buffered
        connection.protocol.max_message_size = limits.max_message_bytes

    async def paced_recv(*args, **kwargs):
        while True:
            raw = await recv(*args, **kwargs)
            size = len(raw)
            if size > limits.max_message_bytes:  # (the protocol refuses it first where it reads the limit)
                await connection.close(1009, "message too big")
                return await recv(*args, **kwargs)  # raises ConnectionClosed: viser's teardown runs
            wait = max(messages.delay(1.0), data.delay(size))
            if wait > 0:
                await asyncio.sleep(wait)
            big = _oversized_upload(raw, limits.max_upload_bytes)
            if big is None:
                return raw
            refused_upload(*big)  # dropped: viser ignores the parts of a transfer it never saw start

    connection.recv = paced_recv
