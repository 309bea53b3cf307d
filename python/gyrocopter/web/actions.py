"""Operator actions from the web page, behind a token (docs/web_map.md, "Actions").

The page is read-only unless the flowgraph was started with actions on;
then it may ask, by POST to ``/action`` with a JSON body
``{"action": NAME, "tag": N}``, for:

* ``forget`` / ``reset`` a tag: the tracker's ``command`` port (drop its
  filter / restart it from the prior);
* ``set_aside`` / ``bring_back`` a tag, ``pause`` / ``resume`` the planner,
  ``choose`` the next tag: the planner's ``command`` port, where the flowgraph
  provides it (a handler registered for the name, and ``can`` says yes: the
  web_map block asks whether its ``planner_commands`` port is connected);
  otherwise refused with 501, so the page says what this flowgraph cannot do.

Every request must carry the token in the ``X-Gyrocopter-Token`` header
(never in a URL: it would be logged and leak through Referer), as
``application/json`` (a cross-site form cannot send that type without a
CORS preflight, which the server refuses), and, when the browser says where
it comes from (``Origin``, ``Sec-Fetch-Site``), from this same server; the
Host check of the server applies as for GET. The token is made at start
(``secrets``) and printed by the flowgraph, or read from a file. Each
accepted action is logged (``log``), kept in the feed's action log shown on
the page, and passed to ``announce`` (e.g. a STATUSTEXT to the ground
station).

No GNU Radio here: ``web_map_block`` registers handlers that publish on
its message ports.
"""
from __future__ import annotations

import hmac
import json
import logging
import secrets
import time

log = logging.getLogger("gyrocopter.web")

TOKEN_HEADER = "X-Gyrocopter-Token"
TRACKER_ACTIONS = ("forget", "reset")
PLANNER_ACTIONS = ("set_aside", "bring_back", "pause", "resume", "choose")
ACTIONS = TRACKER_ACTIONS + PLANNER_ACTIONS
TAG_ACTIONS = ("forget", "reset", "set_aside", "bring_back", "choose")
MAX_BODY = 4096
MIN_TOKEN_LEN = 16


def read_token(path):
    """The token on the first line of ``path`` (at least 16 characters); ValueError naming it."""
    try:
        with open(path) as f:
            token = f.readline().strip()
    except OSError as exc:
        raise ValueError(f"token_file {path}: {exc.strerror or exc}") from None
    if len(token) < MIN_TOKEN_LEN:
        raise ValueError(f"token_file {path}: the token must be at least {MIN_TOKEN_LEN} "
                         "characters on the first line")
    return token


class Actions:
    """Token check and dispatch of the page's actions (module docstring).

    handlers : {action name: callable(tag) -> None}; a name without one is refused (501)
    token : the secret (default: a new random one); token_file : read it from there
    announce : callable(text) for each accepted action (e.g. STATUSTEXT)
    n_tags : tag indices accepted are 0 .. n_tags - 1 (None: any >= 0 below 64)
    can : callable(name) -> bool, asked at each request: False refuses it (501)
        as though it had no handler (e.g. the planner's port is not connected)
    """

    def __init__(self, handlers, token=None, token_file="", announce=None, n_tags=None,
                 clock=time.time, can=None):
        self.handlers = dict(handlers)
        self.can = can
        for name in self.handlers:
            if name not in ACTIONS:
                raise ValueError(f"unknown action {name!r} (known: {', '.join(ACTIONS)})")
        if token_file:
            token = read_token(token_file)
        self.token = token or secrets.token_urlsafe(24)
        if len(self.token) < MIN_TOKEN_LEN:
            raise ValueError(f"token must be at least {MIN_TOKEN_LEN} characters")
        self.announce = announce
        self.n_tags = n_tags
        self.clock = clock
        self.counts = {"accepted": 0, "refused": 0}

    @property
    def available(self):
        return sorted(self.handlers)

    def _refuse(self, status, text):
        self.counts["refused"] += 1
        log.warning("web map: action refused (%d): %s", status, text)
        return status, {"ok": False, "error": text}

    def authorise(self, headers, host):
        """None if the request may act, else (status, body)."""
        origin = headers.get("Origin")
        if origin is not None and origin not in (f"http://{host}", f"https://{host}"):
            return self._refuse(403, "cross-origin request")
        site = headers.get("Sec-Fetch-Site")
        if site is not None and site not in ("same-origin", "none"):
            return self._refuse(403, f"cross-site request ({site})")
        ctype = (headers.get("Content-Type") or "").split(";", 1)[0].strip().lower()
        if ctype != "application/json":
            return self._refuse(415, "the body must be application/json")
        given = headers.get(TOKEN_HEADER)
        if not given:
            return self._refuse(401, f"no {TOKEN_HEADER} header")
        if not hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode()):
            return self._refuse(403, "wrong token")
        return None

    def perform(self, body):
        """Parse and run one action; (status, reply dict). Never raises."""
        try:
            req = json.loads(body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return self._refuse(400, "the body is not JSON")
        if not isinstance(req, dict):
            return self._refuse(400, "the body must be a JSON object")
        name = req.get("action")
        if name not in ACTIONS:
            return self._refuse(400, f"key 'action' must be one of {', '.join(ACTIONS)}")
        tag = req.get("tag")
        if name in TAG_ACTIONS:
            limit = self.n_tags if self.n_tags is not None else 64
            if isinstance(tag, bool) or not isinstance(tag, int) or not 0 <= tag < limit:
                return self._refuse(400, f"key 'tag' must be a tag index 0..{limit - 1}")
        else:
            tag = None
        handler = self.handlers.get(name)
        if handler is not None and self.can is not None and not self._can(name):
            handler = None
        if handler is None:
            return self._refuse(501, f"this flowgraph cannot {name.replace('_', ' ')}")
        try:
            extra = handler(tag)
        except Exception as exc:  # noqa: BLE001  (nothing escapes a handler thread)
            log.warning("web map: action %s failed: %s", name, exc)
            return self._refuse(500, f"{name} failed: {type(exc).__name__}")
        self.counts["accepted"] += 1
        text = f"operator: {name.replace('_', ' ')}" + ("" if tag is None else f" tag{tag}")
        log.info("web map: %s", text)
        if self.announce is not None:
            try:
                self.announce(text)
            except Exception as exc:  # noqa: BLE001
                log.warning("web map: announcing %r failed: %s", text, exc)
        record = {"action": name, "tag": tag, "unix_s": self.clock(), "text": text}
        if isinstance(extra, dict):         # e.g. the id the planner's answer will carry
            record.update(extra)
        return 200, {"ok": True, **record}

    def _can(self, name):
        try:
            return bool(self.can(name))
        except Exception as exc:  # noqa: BLE001
            log.warning("web map: cannot tell whether %s is available: %s", name, exc)
            return False


def token_notice(actions, url):
    """The line the flowgraph prints at start."""
    return (f"web map actions: token {actions.token} (paste it into the page at {url}; "
            f"actions: {', '.join(actions.available) or 'none'})")
