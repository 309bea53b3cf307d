"""JSON-lines files that a kill at any instant leaves readable.

``JsonLinesWriter`` appends one JSON object per line under the file's final
name (the file grows while the flight goes on, so it can be followed and a
power cut keeps what was written); every line is flushed to the operating
system at once and the file is fsync'ed at least every ``sync_s`` seconds,
so a kill of the process loses nothing written and a power cut at most the
last ``sync_s``. A kill in the middle of a line leaves a torn last line;
``read_json_lines`` skips it (and only it) and says so.
"""
from __future__ import annotations

import json
import os
import time

from .files import OutputWriteError, flush_to_disk, refuse_overwrite
from .jsonutil import to_jsonable

SYNC_S = 1.0


class JsonLinesWriter:
    """Append JSON objects as lines to ``path`` (see the module docstring).

    Refuses an existing file unless ``force`` (``allow`` names the caller's
    way to permit it). A write error raises ``OutputWriteError`` naming the
    file; the writer is then closed (``failed`` says why) and later writes
    are dropped, so a full disk never stops the flowgraph that feeds it.
    """

    def __init__(self, path, force=False, allow="force=True", sync_s=SYNC_S, clock=time.monotonic):
        self.path = str(path)
        refuse_overwrite(self.path, force, allow, what="a JSON-lines file")
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        self.sync_s = float(sync_s)
        self._clock = clock
        self._f = open(self.path, "w", encoding="utf-8")
        self._last_sync = clock()
        self.n_written = 0
        self.failed = None

    def write(self, obj):
        """Append one object (made JSON-ready by ``to_jsonable``); returns True if written."""
        if self._f is None:
            return False
        line = json.dumps(to_jsonable(obj), default=str, allow_nan=False) + "\n"
        try:
            self._f.write(line)
            self._f.flush()
            now = self._clock()
            if now - self._last_sync >= self.sync_s:
                os.fsync(self._f.fileno())
                self._last_sync = now
        except OSError as exc:
            self._fail(exc)
        self.n_written += 1
        return True

    def _fail(self, exc):
        self.failed = f"{self.path}: {exc.strerror or exc}"
        f, self._f = self._f, None
        try:
            f.close()
        except OSError:
            pass
        raise OutputWriteError(exc.errno, f"{exc.strerror or exc} while appending to it; the "
                                          f"lines before are kept", self.path) from exc

    def sync(self):
        """Flush and fsync what was written (a flowgraph's stop); the file stays open."""
        if self._f is None:
            return
        try:
            flush_to_disk(self._f)
            self._last_sync = self._clock()
        except OSError as exc:
            self._fail(exc)

    def close(self):
        """Sync and close; a failure is kept in ``failed`` (closing never raises)."""
        try:
            self.sync()
        except OSError:
            pass
        if self._f is not None:
            f, self._f = self._f, None
            f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def read_json_lines(path, issues=None):
    """The objects of a JSON-lines file, in order.

    A last line without its newline that does not parse is a write cut
    short by a kill: it is skipped, and a sentence naming the file is added
    to ``issues`` (a list) when given. Any other line that does not parse is
    an error naming the file and the line number (ValueError).
    """
    with open(path, "rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    torn = lines.pop() if lines else b""   # text after the last newline: a line cut short
    out = []
    for i, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        try:
            out.append(json.loads(raw))
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: line {i} is not JSON ({exc})") from None
    if torn.strip():
        try:
            out.append(json.loads(torn))
        except (ValueError, UnicodeDecodeError):
            if issues is not None:
                issues.append(f"{path}: the last line ({len(torn)} bytes) was cut short (the "
                              f"writer was killed mid-line); skipped")
    return out
