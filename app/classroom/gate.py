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
preset file's limit) is dropped at its start message, so viser never buffers its parts. The
declared size is not trusted beyond that (:class:`UploadGuard`): the gate counts the bytes each
upload really sends, drops parts of uploads it never saw start (or saw twice), lets at most
:data:`MAX_OPEN_UPLOADS` be unfinished at once, and closes a tab whose upload sends more than it
declared (viser then drops that tab's buffers). So viser holds at most ``MAX_OPEN_UPLOADS x
max_upload_bytes`` of one tab's uploads, whatever the tab sends.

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


#: the message types whose content the gate reads: an upload's start and its parts
_UPLOAD = b"FileTransfer"
#: uploads one tab may have unfinished at once (a browser sends one file at a time)
MAX_OPEN_UPLOADS = 2
#: close code for an upload that sends more than it declared (RFC 6455: message too big)
TOO_BIG = 1009


class UploadGuard:
    """One tab's uploads as the gate sees them: the bytes really sent, not the sizes declared.

    :meth:`check` judges each message the tab sends: ``None`` lets it through; ``("refuse",
    filename, bytes)`` drops it (an upload too large or one too many at once: the tab is told);
    ``("close", filename, bytes)``: the upload sends more than it declared, the tab is closed;
    ``("drop", "", 0)`` drops it silently (a part of an upload that never started, or a part
    sent twice)."""

    def __init__(self, limit: int, max_open: int = MAX_OPEN_UPLOADS):
        self.limit = int(limit)
        self.max_open = int(max_open)
        #: transfer uuid -> [filename, declared bytes, part count, bytes received, part indices seen]
        self.open: dict[str, list] = {}

    def check(self, raw: bytes):
        if _UPLOAD not in raw:
            return None
        try:
            msg = msgspec.msgpack.decode(raw)
        except msgspec.DecodeError:
            return None  # (viser refuses it too)
        if not isinstance(msg, dict):
            return None
        kind = msg.get("type")
        if kind == "FileTransferStartUpload":
            return self._start(msg)
        if kind == "FileTransferPart":
            return self._part(msg)
        return None

    def _start(self, msg: dict):
        name, size, parts = str(msg.get("filename", ""))[:200], msg.get("size_bytes"), msg.get("part_count")
        if not (isinstance(size, int) and isinstance(parts, int)) or size < 0 or parts < 0:
            return ("drop", "", 0)
        if size > self.limit:
            return ("refuse", name, size)
        if len(self.open) >= self.max_open:
            return ("refuse", name, size)
        uid = msg.get("transfer_uuid")
        if not isinstance(uid, str) or uid in self.open:
            return ("drop", "", 0)
        if parts > 0:  # (an empty file has no parts: viser finishes it at its start)
            self.open[uid] = [name, size, parts, 0, set()]
        return None

    def _part(self, msg: dict):
        entry = self.open.get(msg.get("transfer_uuid"))
        index, content = msg.get("part_index"), msg.get("content")
        if entry is None or not isinstance(index, int) or not isinstance(content, bytes):
            return ("drop", "", 0)
        name, size, parts, got, seen = entry
        if index in seen or not 0 <= index < parts:
            return ("drop", "", 0)
        got += len(content)
        if got > size:
            del self.open[msg["transfer_uuid"]]
            return ("close", name, got)
        seen.add(index)
        entry[3] = got
        if len(seen) == parts:
            del self.open[msg["transfer_uuid"]]  # complete: viser hands it over and frees it
        return None


def _throttle(connection, limits: Limits, refused_upload) -> None:
    """Wrap ``connection.recv`` so that the tab's messages are paced by ``limits``."""
    messages = Throttle(limits.messages_per_s, limits.message_burst)
    data = Throttle(limits.bytes_per_s, limits.byte_burst)
    recv = connection.recv
    if hasattr(connection, "protocol"):  # websockets >= 13 reads this before the message is buffered
        connection.protocol.max_message_size = limits.max_message_bytes

    uploads = UploadGuard(limits.max_upload_bytes)

    async def paced_recv(*args, **kwargs):
        while True:
            raw = await recv(*args, **kwargs)
            size = len(raw)
            if size > limits.max_message_bytes:  # (the protocol refuses it first where it reads the limit)
                await connection.close(TOO_BIG, "message too big")
                return await recv(*args, **kwargs)  # raises ConnectionClosed: viser's teardown runs
            wait = max(messages.delay(1.0), data.delay(size))
            if wait > 0:
                await asyncio.sleep(wait)
            verdict = uploads.check(raw)
            if verdict is None:
                return raw
            action, name, amount = verdict
            if action == "refuse":
                refused_upload(name, amount)  # dropped: viser ignores the parts of a transfer it never saw start
            elif action == "close":
                log.warning("classroom: a tab's upload %r sent more than it declared: the tab is closed", name)
                await connection.close(TOO_BIG, "upload larger than declared")
                return await recv(*args, **kwargs)

    connection.recv = paced_recv
