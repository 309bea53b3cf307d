"""Read-only HTTP server of the live web map: the page, Leaflet, and the SSE feed.

Routes (GET only; every other method gets 405 and changes nothing):

* ``/`` (``/index.html``), ``/app.js``, ``/style.css``: the page, installed
  with the module beside this file (static/).
* ``/leaflet/...``: Debian's libjs-leaflet from /usr/share/javascript/leaflet
  (no CDN: the companion computer is offline in the field). When it is
  absent the page says so and still shows the tag table.
* ``/events``: server-sent events, one JSON object per event (docs/web_map.md):
  first a full ``state``, then every message as it arrives, and a ``state``
  snapshot at least every ``state_period_s``.
* ``/state``: the full state as one JSON document, for scripts.

It binds 127.0.0.1 unless told otherwise: the page carries the position of
the vehicle and of the tags, so exposing it on a network is the operator's
explicit choice (``bind``). Requests must name the server by an IP address,
localhost or this computer's name (403 otherwise), so a web page elsewhere
cannot read the feed through the browser by DNS rebinding. No exception leaves a handler thread; a client
that goes away only ends its own stream.
"""
from __future__ import annotations

import ipaddress
import json
import logging
import os
import queue
import re
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

from ..core import validate

log = logging.getLogger("gyrocopter.web")

LEAFLET_DIR = "/usr/share/javascript/leaflet"
STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
DEFAULT_BIND = "127.0.0.1"
DEFAULT_PORT = 8080
MAX_CLIENTS = 16

_STATIC = {"/": ("index.html", "text/html; charset=utf-8"),
           "/index.html": ("index.html", "text/html; charset=utf-8"),
           "/app.js": ("app.js", "text/javascript; charset=utf-8"),
           "/style.css": ("style.css", "text/css; charset=utf-8"),
           "/actions.js": ("actions.js", "text/javascript; charset=utf-8")}
MAX_ACTION_BODY = 4096
_TYPES = {".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
          ".png": "image/png", ".svg": "image/svg+xml"}
# the confirmation clip of a tag (docs/web_map.md "Confirmation clip")
_CLIP_NAME = re.compile(r"^/clip/([0-9]{1,2})\.(wav|png)$")
_CLIP_TYPES = {"wav": "audio/wav", "png": "image/png"}
_LEAFLET_NAME = re.compile(r"^/leaflet/((?:images/)?[A-Za-z0-9_-]+(?:\.[A-Za-z0-9]+)+)$")
_HEADERS = {"Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
                                       "style-src 'self'; connect-src 'self'",
            "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}
# ordinary disconnects of a browser (tab closed, tablet asleep, network gone)
_GONE = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, socket.timeout, TimeoutError)


class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False
    allow_reuse_address = True

    def handle_error(self, request, client_address):
        # socketserver would print a traceback to stderr; the handler already
        # catches everything, so this only logs what slipped through setup.
        self.app.handler_errors += 1
        log.warning("web map: error serving %s", client_address[0], exc_info=True)


class _Handler(BaseHTTPRequestHandler):
    server_version = "gyrocopter-web"
    sys_version = ""
    timeout = 30.0          # a client that stops reading is cut off after this (s)

    @property
    def app(self):
        return self.server.app

    def handle(self):
        try:
            super().handle()
        except _GONE:
            pass
        except Exception:  # noqa: BLE001  (nothing escapes a handler thread)
            self.app.handler_errors += 1
            log.warning("web map: error in request handler", exc_info=True)

    def log_message(self, fmt, *args):      # not to stderr: the monitor's table is there
        log.debug("web map: %s " + fmt, self.address_string(), *args)

    def _refuse(self):
        self.app.refused += 1
        self.send_response(405)
        self.send_header("Allow", "GET")
        self.send_header("Content-Length", "0")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True

    do_PUT = do_DELETE = do_PATCH = do_OPTIONS = do_HEAD = _refuse

    def do_POST(self):
        """Operator actions (web/actions.py); without them the page is read-only (405)."""
        actions = self.app.actions
        if actions is None or urlsplit(self.path).path != "/action":
            return self._refuse()
        host = self.headers.get("Host", "")
        if not self.app.host_allowed(host):
            return self._send(403, b"host not allowed\n", "text/plain; charset=utf-8")
        refused = actions.authorise(self.headers, host.strip().lower())
        if refused is None:
            length = self.headers.get("Content-Length", "")
            if not length.isdigit() or int(length) > MAX_ACTION_BODY:
                refused = actions._refuse(413, f"body over {MAX_ACTION_BODY} bytes or unsized")
        if refused is not None:
            status, reply = refused
        else:
            status, reply = actions.perform(self.rfile.read(int(length)))
            if status == 200:
                event = self.app.feed.note_action(reply)
                reply = {k: v for k, v in event.items() if k not in ("kind", "seq")}
                self.app.action_taken(reply)
        self.close_connection = True
        self._send(status, json.dumps(reply).encode(), "application/json")
    do_CONNECT = do_TRACE = do_PROPFIND = _refuse

    def _send(self, status, body, ctype, extra=None):
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in {**_HEADERS, **(extra or {})}.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _not_found(self, text="not found"):
        self._send(404, (text + "\n").encode(), "text/plain; charset=utf-8")

    def do_GET(self):
        if not self.app.host_allowed(self.headers.get("Host", "")):
            return self._send(403, b"host not allowed\n", "text/plain; charset=utf-8")
        path = urlsplit(self.path).path
        if path in _STATIC:
            name, ctype = _STATIC[path]
            body = self.app.static_file(name)
            if body is None:
                return self._not_found(f"{name} is not installed with the module")
            return self._send(200, body, ctype)
        if path == "/events":
            return self._events()
        if path == "/state":
            return self._send(200, self.app.feed.snapshot_json(full=True).encode(),
                              "application/json")
        if path == "/status":               # the state without track and pulses (the panel)
            return self._send(200, self.app.feed.snapshot_json(full=False).encode(),
                              "application/json")
        m = _CLIP_NAME.match(path)
        if m:
            return self._clip(int(m.group(1)), m.group(2))
        m = _LEAFLET_NAME.match(path)
        if m:
            body = self.app.leaflet_file(m.group(1))
            if body is None:
                return self._not_found(f"Leaflet not found in {self.app.leaflet_dir} "
                                       "(install Debian's libjs-leaflet)")
            return self._send(200, body, _TYPES.get(os.path.splitext(path)[1],
                                                    "application/octet-stream"))
        return self._not_found()

    def _clip(self, tag, kind):
        if self.app.clips is None:
            return self._not_found("this flowgraph has no channel audio (connect the pulse "
                                   "detector's channel_iq to the web map)")
        try:
            body = self.app.clips(tag, kind)
        except Exception:  # noqa: BLE001  (a clip that cannot be made is a 500, never a crash)
            self.app.handler_errors += 1
            log.warning("web map: the clip of tag %d failed", tag, exc_info=True)
            return self._send(500, b"the clip could not be made\n", "text/plain; charset=utf-8")
        if body is None:
            return self._not_found(f"no channel audio of tag {tag} yet")
        return self._send(200, body, _CLIP_TYPES[kind])

    def _events(self):
        app = self.app
        if app.feed.n_subscribers >= MAX_CLIENTS:
            return self._send(503, b"too many clients\n", "text/plain; charset=utf-8")
        sub = app.feed.subscribe()
        try:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Accel-Buffering", "no")
            for k, v in _HEADERS.items():
                self.send_header(k, v)
            self.end_headers()
            self.close_connection = True
            write = self.wfile.write
            write(b"retry: 2000\n\n")
            write(b"data: " + app.feed.snapshot_json(full=True).encode() + b"\n\n")
            next_state = time.monotonic() + app.state_period_s
            while not app.closing.is_set() and not sub.overflowed:
                wait = min(0.25, max(0.0, next_state - time.monotonic()))
                lines = []
                try:
                    lines.append(sub.queue.get(timeout=wait))
                    while len(lines) < 200:           # whatever else is waiting, in one write
                        lines.append(sub.queue.get_nowait())
                except queue.Empty:
                    pass
                if lines:
                    write(b"".join(b"data: " + s.encode() + b"\n\n" for s in lines))
                if time.monotonic() >= next_state:
                    write(b"data: " + app.feed.snapshot_json(full=False).encode() + b"\n\n")
                    next_state = time.monotonic() + app.state_period_s
        finally:
            app.feed.unsubscribe(sub)


class WebMapServer:
    """The web map's HTTP server over a ``Feed`` (see module docstring).

    ``clips``: callable(tag, "wav" | "png") -> the bytes of the tag's
    confirmation clip (the last seconds of its channel) or None (not heard
    yet), served at ``/clip/<tag>.wav`` and ``.png``; None: no clips (404).
    ``on_action``: called with each accepted action as the feed noted it
    (action, tag, text, unix_s, flight_time, flight_utc; web_map's ``actions``
    port to the flight record). Binding happens here (a port in use is a
    ValueError naming it);
    ``start()`` serves in a daemon thread, ``close()`` ends every stream and
    frees the port. ``port`` 0 picks a free one (read it back from ``port``).
    """

    def __init__(self, feed, bind=DEFAULT_BIND, port=DEFAULT_PORT, state_period_s=1.0,
                 leaflet_dir=LEAFLET_DIR, static_dir=STATIC_DIR, actions=None, on_action=None,
                 clips=None):
        port_f = validate.in_range("port", port, 0, 65535)
        if port_f != int(port_f):
            raise ValueError(f"port must be an integer in [0, 65535], got {port!r}")
        if not isinstance(bind, str) or not bind:
            raise ValueError(f"bind must be a host address such as 127.0.0.1, got {bind!r}")
        self.state_period_s = validate.in_range("state_period_s", state_period_s, 0.05, 1.0)
        self.feed = feed
        self.actions = actions              # web.actions.Actions, or None: read-only
        self.on_action = on_action          # callable(record) per accepted action (the record)
        # callable(tag, "wav" | "png") -> bytes or None: the tag's confirmation clip
        self.clips = clips
        feed.clips_enabled = clips is not None
        feed.actions_enabled = actions is not None
        self.leaflet_dir = leaflet_dir
        self.static_dir = static_dir
        self.closing = threading.Event()
        self.handler_errors = 0
        self.refused = 0
        self._static_cache = {}
        name = socket.gethostname().lower()
        self._names = {"localhost", name, name + ".local", socket.getfqdn().lower()}
        try:
            self.httpd = _HTTPServer((bind, int(port_f)), _Handler)
        except (OSError, OverflowError) as exc:
            raise ValueError(f"web map: cannot listen on {bind}:{int(port_f)} ({exc})") from None
        self.httpd.app = self
        self.bind, self.port = self.httpd.server_address[:2]
        self._thread = None
        if not os.path.isfile(os.path.join(leaflet_dir, "leaflet.js")):
            log.warning("web map: Leaflet not found in %s (install Debian's libjs-leaflet); "
                        "the page will show the tag table without the map", leaflet_dir)

    @property
    def url(self):
        host = "127.0.0.1" if self.bind in ("0.0.0.0", "") else self.bind
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    def start(self):
        if self._thread is None or not self._thread.is_alive():
            self.closing.clear()
            self._thread = threading.Thread(target=self.httpd.serve_forever,
                                            kwargs={"poll_interval": 0.2},
                                            name="gyrocopter-web", daemon=True)
            self._thread.start()
        return self

    def stop(self):
        """Stop serving (streams end); the port stays bound, ``start()`` serves again."""
        self.closing.set()
        if self._thread is not None and self._thread.is_alive():
            self.httpd.shutdown()
            self._thread.join(5.0)

    def close(self):
        self.stop()
        self.httpd.server_close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def host_allowed(self, host):
        """The request's Host is an IP address, localhost or this computer's name (or absent).

        A web page elsewhere could otherwise point a name of its own at
        127.0.0.1 (DNS rebinding) and read the feed through the browser.
        """
        host = host.strip().lower()
        if not host:                                   # HTTP/1.0 without Host: not a browser
            return True
        if host.startswith("["):                       # [IPv6]:port
            host = host[1:host.find("]")] if "]" in host else host
        elif host.count(":") == 1:
            host = host.split(":", 1)[0]
        try:
            ipaddress.ip_address(host)
            return True
        except ValueError:
            pass
        return host in self._names

    def action_taken(self, record):
        """Hand an accepted action (with its flight time) to ``on_action``; never raises."""
        if self.on_action is None:
            return
        try:
            self.on_action(record)
        except Exception:  # noqa: BLE001  (nothing escapes a handler thread)
            self.handler_errors += 1
            log.warning("web map: recording an action failed", exc_info=True)

    def static_file(self, name):
        if name not in self._static_cache:
            try:
                with open(os.path.join(self.static_dir, name), "rb") as f:
                    self._static_cache[name] = f.read()
            except OSError:
                return None
        return self._static_cache[name]

    def leaflet_file(self, rel):
        root = os.path.realpath(self.leaflet_dir)
        path = os.path.realpath(os.path.join(root, rel))
        if not path.startswith(root + os.sep):
            return None
        try:
            with open(path, "rb") as f:
                return f.read()
        except OSError:
            return None
