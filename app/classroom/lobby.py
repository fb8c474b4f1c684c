"""The classroom's front door: a small HTTP server that sends each student to their own session.

``GET /`` asks for a name; ``GET /?name=alice`` opens (or finds) alice's session
(:class:`~app.classroom.sessions.SessionPool`) and redirects the browser to it, at the host the
browser used; the same name later returns to the same session. A name that is not valid, a
full class or a session that failed to start each get a short page saying so. ``GET
/instructor?token=...`` compares the token in constant time and redirects a holder to the
instructor's page with a fresh ticket (:class:`~app.classroom.instructor.Tickets`); without it,
403. Request lines are never logged (the token travels in one).
"""

from __future__ import annotations

import contextlib
import hmac
import html
import logging
import re
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

import nrotor_core as nc

log = logging.getLogger("nrotor-lab")

#: a Host header we echo into a redirect: a name, IPv4 or [IPv6] address, and a port
_HOST = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.\-]+)(:\d{1,5})?$")

_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>nrotor-lab classroom</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{{font-family:sans-serif;max-width:36em;margin:3em auto;padding:0 1em;color:#222}}
input{{font-size:1.1em;padding:.3em}} .err{{color:#a00}}</style></head>
<body><h1>nrotor-lab classroom</h1>
{body}
</body></html>
"""

_FORM = """<form method="get" action="/">
<p><label for="name">Your name</label> (letters, digits, space, _ . - ; at most 64)</p>
<p><input id="name" name="name" required maxlength="64" pattern="[A-Za-z0-9 _.\\-]{{1,64}}" value="{value}" autofocus>
<button type="submit">Start</button></p>
</form>
<p>You get your own simulation: nobody else's changes reach it. Open the same name again
(or reload) to come back to it.</p>"""


def page(body: str) -> bytes:
    return _PAGE.format(body=body).encode("utf-8")


def form(message: str = "", value: str = "") -> bytes:
    note = f'<p class="err">{html.escape(message)}</p>' if message else ""
    return page(note + _FORM.format(value=html.escape(value, quote=True)))


def request_host(header: str | None, fallback: str) -> str:
    """The host part of a Host header (no port), if it is a plain host; else ``fallback``."""
    m = _HOST.match(header or "")
    if not m:
        return fallback
    return m.group(1).strip("[]")


class Lobby:
    """The lobby's HTTP server on ``host:port`` for ``pool``; ``instructor`` issues tickets."""

    def __init__(self, pool, instructor, token: str, host: str = "127.0.0.1", port: int = 8080):
        self.pool = pool
        self.instructor = instructor
        self._token = token.encode("utf-8")
        self.refused = 0  # instructor requests refused (tests)
        lobby = self

        class Handler(BaseHTTPRequestHandler):
            server_version = "nrotor-lab"
            sys_version = ""

            def log_message(self, format, *args):
                pass

            def do_GET(self):
                try:
                    lobby._get(self)
                except Exception:
                    log.exception("the lobby failed to answer")
                    with contextlib.suppress(OSError):  # the browser may have gone
                        lobby._send(self, HTTPStatus.INTERNAL_SERVER_ERROR,
                                    page("<p class='err'>The lobby failed to answer; try again.</p>"))  # fmt: skip

        self.httpd = ThreadingHTTPServer((host, port), Handler)
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="nrotor-lab-lobby", daemon=True)

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    # ------------------------------------------------------------ answers
    @staticmethod
    def _send(req, status, body: bytes, location: str | None = None) -> None:
        req.send_response(status)
        if location is not None:
            req.send_header("Location", location)
        req.send_header("Content-Type", "text/html; charset=utf-8")
        req.send_header("Content-Length", str(len(body)))
        req.send_header("Cache-Control", "no-store")
        req.send_header("Referrer-Policy", "no-referrer")
        req.end_headers()
        req.wfile.write(body)

    def _get(self, req) -> None:
        url = urlsplit(req.path)
        query = parse_qs(url.query, keep_blank_values=True)
        host = request_host(req.headers.get("Host"), self.pool.host)
        if url.path == "/instructor":
            return self._instructor(req, query, host)
        if url.path not in ("/", "/index.html"):
            return self._send(req, HTTPStatus.NOT_FOUND, page("<p>No such page. <a href='/'>The lobby</a>.</p>"))
        names = query.get("name")
        if not names:
            return self._send(req, HTTPStatus.OK, form())
        try:
            opened = self.pool.open(names[0])
        except nc.PresetError as err:
            return self._send(req, HTTPStatus.BAD_REQUEST, form(str(err), names[0][:64]))
        if opened.session is None:
            body = (f"<p class='err'><b>No session was started.</b> {html.escape(opened.refused)}.</p>"
                    "<p>The students already working are not affected. Try again later or ask your instructor.</p>")  # fmt: skip
            return self._send(req, HTTPStatus.SERVICE_UNAVAILABLE, page(body))
        target = opened.session.url(host)
        body = page(f"<p>Your session: <a href='{html.escape(target, quote=True)}'>open it</a>.</p>")
        return self._send(req, HTTPStatus.SEE_OTHER, body, location=target)

    def _instructor(self, req, query, host) -> None:
        given = (query.get("token") or [""])[0].encode("utf-8")
        if not hmac.compare_digest(given, self._token):
            self.refused += 1
            return self._send(req, HTTPStatus.FORBIDDEN,
                              page("<p class='err'>The instructor page needs the instructor token the server printed "
                                   "at start.</p>"))  # fmt: skip
        target = self.instructor.url(host, self.instructor.tickets.issue())
        return self._send(
            req, HTTPStatus.SEE_OTHER, page("<p>Redirecting to the instructor page.</p>"), location=target
        )
