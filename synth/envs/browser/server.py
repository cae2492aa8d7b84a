"""The per-instance local HTTP server that serves a generated
:class:`~synth.envs.browser.sites.Web`.

One server per env instance, bound to a random free port on 127.0.0.1, running in a daemon
thread of the env's process. Chromium reaches it as its HTTP proxy, so page URLs carry no
port (``http://news.synth.test/p/x``) and any request for a host outside the local web that
gets past the env's request filter is refused here too (and recorded). It picks the site from
the ``Host`` header, serves a user's folder of HTML under
:data:`~synth.envs.browser.sites.LOCAL_HOST`, and records form submissions so tasks check
success on the server side, from the data the browser actually posted.
"""

from __future__ import annotations

import logging
import mimetypes
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

from synth.envs.browser.sites import LOCAL_HOST, TLD, Web

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Submission:
    """One completed form: every page's fields merged.

    Attributes:
        form_id: Which form.
        values: Submitted value per field name (``""`` for an unticked checkbox).
        time: ``time.monotonic()`` when the last page arrived.
    """

    form_id: str
    values: dict[str, str]
    time: float


@dataclass
class _State:
    web: Web
    folder: Path | None = None
    submissions: list[Submission] = field(default_factory=list)
    partial: dict[str, dict[str, str]] = field(default_factory=dict)
    requests: int = 0
    blocked: list[str] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)


class _Handler(BaseHTTPRequestHandler):
    server_version = "synth-web/1"
    protocol_version = "HTTP/1.1"
    state: _State  # set on the subclass made per server

    def log_message(self, format, *args):  # noqa: A002 (http.server's signature)
        log.debug("%s %s", self.address_string(), format % args)

    def _target(self) -> tuple[str, str]:
        # Chromium uses this server as its HTTP proxy, so request lines are absolute
        # ("GET http://news.synth.test/p/x HTTP/1.1"); a direct request has a Host header.
        parts = urlsplit(self.path)
        host = parts.hostname or (self.headers.get("Host") or "").split(":")[0]
        return host.lower(), parts.path or "/"

    def _foreign(self, host: str) -> bool:
        if host == LOCAL_HOST or host.endswith("." + TLD):
            return False
        with self.state.lock:
            self.state.blocked.append(f"{self.command} {self.path}")
        self._send(403, b"blocked by synth: only the local web is reachable")
        return True

    def _send(self, code: int, body: bytes, ctype: str = "text/html; charset=utf-8", extra=None):
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _not_found(self):
        self._send(404, b"<!doctype html><title>Not found</title><h1>Not found</h1>")

    def do_CONNECT(self):  # noqa: N802 (TLS tunnels through the proxy: never)
        with self.state.lock:
            self.state.blocked.append(f"CONNECT {self.path}")
        self._send(403, b"blocked by synth")
        self.close_connection = True

    def do_HEAD(self):  # noqa: N802
        self.do_GET()

    def do_GET(self):  # noqa: N802
        st = self.state
        with st.lock:
            st.requests += 1
        host, path = self._target()
        if self._foreign(host):
            return
        if host == LOCAL_HOST and st.folder is not None:
            return self._static(st.folder, path)
        page = st.web.render(host, path)
        if page is None:
            return self._not_found()
        self._send(200, page.encode())

    def _static(self, folder: Path, path: str):
        rel = path.lstrip("/")
        target = (folder / rel).resolve()
        # Nothing outside the served folder, however the path is spelt.
        if target != folder and folder not in target.parents:
            return self._send(403, b"forbidden")
        if target.is_dir():
            target = target / "index.html"
        if not target.is_file():
            return self._not_found()
        ctype = mimetypes.guess_type(target.name)[0] or "application/octet-stream"
        self._send(200, target.read_bytes(), ctype)

    def do_POST(self):  # noqa: N802
        st = self.state
        with st.lock:
            st.requests += 1
        length = int(self.headers.get("Content-Length") or 0)
        raw = self.rfile.read(min(length, 1 << 20)).decode("utf-8", "replace")
        host, path = self._target()
        if self._foreign(host):
            return
        parts = path.strip("/").split("/")
        form = st.web.forms.get(parts[1]) if len(parts) == 3 and parts[0] == "submit" else None
        if form is None or not parts[2].isdigit() or int(parts[2]) >= len(form.pages):
            return self._not_found()
        page = int(parts[2])
        posted = {k: v[-1] for k, v in parse_qs(raw, keep_blank_values=True).items()}
        with st.lock:
            values = st.partial.setdefault(form.form_id, {}) if page else {}
            if page == 0:
                st.partial[form.form_id] = values
            for f in form.pages[page]:
                values[f.name] = posted.get(f.name, "")
            if page == len(form.pages) - 1:
                st.submissions.append(Submission(form.form_id, dict(values), time.monotonic()))
                st.partial.pop(form.form_id, None)
                location = f"/done/{form.form_id}"
            else:
                location = f"/form/{form.form_id}/{page + 1}"
        self._send(303, b"", extra={"Location": location})


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request, client_address):
        # A browser killed mid-request resets its connections; that is not our error.
        log.debug("request from %s failed", client_address, exc_info=True)


class LocalWebServer:
    """Serves one :class:`Web` (swappable between episodes) on ``127.0.0.1:<free port>``.

    >>> from synth.envs.browser.sites import generate_web
    >>> srv = LocalWebServer(generate_web(0))
    >>> srv.port > 0
    True
    >>> srv.close()
    """

    def __init__(self, web: Web, folder: str | Path | None = None):
        state = _State(web=web, folder=Path(folder).resolve() if folder else None)
        handler = type("Handler", (_Handler,), {"state": state})
        self._state = state
        self._httpd = _Server(("127.0.0.1", 0), handler)
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        self._thread.start()
        self._closed = False

    @property
    def port(self) -> int:
        """The TCP port on 127.0.0.1."""
        return self._httpd.server_address[1]

    @property
    def web(self) -> Web:
        """The web being served."""
        return self._state.web

    @web.setter
    def web(self, web: Web) -> None:
        with self._state.lock:
            self._state.web = web
            self._state.partial.clear()

    @property
    def requests(self) -> int:
        """Requests served so far."""
        return self._state.requests

    @property
    def blocked(self) -> list[str]:
        """Requests refused because they were for a host outside the local web."""
        with self._state.lock:
            return list(self._state.blocked)

    def submissions(self) -> list[Submission]:
        """A copy of the completed submissions since the last :meth:`clear_submissions`."""
        with self._state.lock:
            return list(self._state.submissions)

    def clear_submissions(self) -> None:
        """Forget submissions and partly filled multi-page forms (at every reset)."""
        with self._state.lock:
            self._state.submissions.clear()
            self._state.partial.clear()

    def close(self) -> None:
        """Stop serving and free the port; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=2)
