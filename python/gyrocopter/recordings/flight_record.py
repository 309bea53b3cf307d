"""One folder per flight, valid at every instant (docs/field.md "The flight record").

A ``FlightRecord`` is the writer every flight shares: the live flowgraph
(through the ``flight_record`` block), the IQ-level mission and the replay
(their output folder, docs/cli.md). The folder holds

* ``flight.json``: the record's format, the module version, the UTC start
  (and end), the full configuration, the files, ``complete`` (false until
  the record is closed: a record cut short keeps false) and write errors;
  rewritten atomically when something in it changes;
* ``recording.sigmf-meta`` / ``.sigmf-data``: the IQ (``sigmf_sink``'s
  SigMF writer, valid at every instant; docs/sigmf.md), when IQ is recorded;
* ``recording.tlog``: the poses as MAVLink telemetry the replay reads. In
  the field MAVProxy writes the autopilot's tlog (start it with
  ``--logfile`` into the flight folder, or give the replay ``--tlog``); in
  simulation the record writes the simulated vehicle's poses itself, pose
  by pose (``pose``), so an IQ-level mission's record replays like a flight;
* ``pulses.jsonl``, ``estimates.jsonl``, ``setpoints.jsonl``,
  ``commander.jsonl`` (the commander's states and mode changes),
  ``tag_states.jsonl`` (each tag's carrier, period and collar rate, the
  tag_state block's; docs/detector.md "Tags characterized in flight") and
  ``actions.jsonl`` (the operator's actions on the page, each with the
  flight's UTC; ``action``): one JSON object per message (core.jsonlines:
  flushed per line, fsync'ed every second, a torn last line skipped on
  reading);
* ``clips/`` and ``clips.jsonl``: the confirmation clip of each tag's first
  detection (``write_clip``; analysis.channel_clips), a WAV and a
  spectrogram PNG each, listed one JSON line per clip;
* ``check.json``: the pre-flight check this flight started from
  (``write_check``; analysis.preflight's checklist), written atomically, its
  verdict in flight.json's ``check``;
* ``flight.log``: the record's log, one line per event, UTC first.

A write error (a full disk) never stops the flight: it is logged, noted in
``errors`` and ``flight.json`` (``complete`` stays false), and the stream
it hit stops. Nothing existing is overwritten unless ``force``.
"""
from __future__ import annotations

import logging
import math
import os
import threading
import time

from ..core.files import OutputWriteError, atomic_write, flush_to_disk, refuse_overwrite
from ..core.jsonlines import JsonLinesWriter
from ..core.jsonutil import to_jsonable
from ..core.timebase import iso_utc
from ..core.version import __version__

FORMAT = "gr-gyrocopter flight record 1"
META = "flight.json"
LOG = "flight.log"
RECORDING = "recording"            # SigMF base name inside the folder
TLOG = "recording.tlog"
STREAMS = ("pulses", "estimates", "setpoints", "commander", "tag_states", "actions", "clips")
# the streams a message port writes (clips.jsonl is written by write_clip)
MESSAGE_STREAMS = STREAMS[:-1]
CLIP_DIR = "clips"
CHECK = "check.json"
CHECK_STATUSES = ("pass", "warn", "fail")
# the live flowgraph's flights: <base>/flights/<UTC>/ (docs/field.md)
DEFAULT_BASE = "~/gyrocopter"
SYNC_S = 1.0
_log = logging.getLogger("gnuradio.gyrocopter.flight_record")


def utc_folder_name(epoch=None):
    """UTC time for a flight's folder: 20261215T071546Z."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if epoch is None else epoch))


def new_flight_dir(base, epoch=None):
    """A new, empty ``<base>/flights/<UTC>/`` (``-2``, ``-3``, ... if taken).

    ``base`` must be absolute (``~`` expanded): a flowgraph's working folder
    is anything, and the record of a flight must be where the crew looks.
    """
    base = os.path.expanduser(str(base))
    if not os.path.isabs(base):
        raise ValueError(f"base_dir: give an absolute folder for the flight records "
                         f"(e.g. {DEFAULT_BASE}), got {base!r}")
    root = os.path.join(base, "flights")
    name = utc_folder_name(epoch)
    for k in range(1, 1000):
        path = os.path.join(root, name if k == 1 else f"{name}-{k}")
        try:
            os.makedirs(path)
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"{root}: no free folder name for {name}")


def record_paths(directory):
    """{kind: path} of a flight record's files."""
    d = str(directory)
    out = {"meta": os.path.join(d, META), "log": os.path.join(d, LOG),
           "recording": os.path.join(d, RECORDING), "tlog": os.path.join(d, TLOG)}
    out.update({k: os.path.join(d, f"{k}.jsonl") for k in STREAMS})
    out["check"] = os.path.join(d, CHECK)
    out["clip_dir"] = os.path.join(d, CLIP_DIR)
    return out


def check_result(result, source="check"):
    """A pre-flight check's result (analysis.preflight.checklist: status, items,
    counts) checked before it enters a record: ``status`` pass / warn / fail, every
    item a dict with a text ``item`` and a ``status``, and the verdict the items
    give (fail if one fails, else warn if one warns). ValueError naming ``source``
    and the key; returns the counts recomputed from the items."""
    if not isinstance(result, dict):
        raise ValueError(f"{source}: a pre-flight check must be a JSON object, "
                         f"got {type(result).__name__}")
    status = result.get("status")
    if status not in CHECK_STATUSES:
        raise ValueError(f"{source}: key 'status' must be one of {', '.join(CHECK_STATUSES)}, "
                         f"got {status!r}")
    items = result.get("items")
    if not isinstance(items, list) or not items:
        raise ValueError(f"{source}: key 'items' must be a non-empty list of check items")
    for k, it in enumerate(items):
        if not isinstance(it, dict) or not isinstance(it.get("item"), str) \
                or it.get("status") not in CHECK_STATUSES:
            raise ValueError(f"{source}: key 'items[{k}]' must have a text 'item' and a "
                             f"'status' of {', '.join(CHECK_STATUSES)}")
    counts = {s: sum(1 for it in items if it["status"] == s) for s in CHECK_STATUSES}
    verdict = "fail" if counts["fail"] else ("warn" if counts["warn"] else "pass")
    if verdict != status:
        raise ValueError(f"{source}: key 'status' is {status!r} but its items say {verdict!r}")
    return counts


def read_check_file(path):
    """A check.json of ``gyrocopter fly --check`` -> (result, counts); ValueError naming the file."""
    import json
    try:
        with open(path, encoding="utf-8") as f:
            result = json.load(f)
    except OSError as exc:
        raise ValueError(f"{path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    return result, check_result(result, source=path)


def action_entry(record):
    """An operator action (web.actions.Actions' reply as the page's feed notes it:
    action, tag, text, unix_s, flight_time, flight_utc, and a planner command's id)
    checked for the record; ValueError naming the key."""
    from ..web.actions import ACTIONS
    if not isinstance(record, dict):
        raise ValueError(f"action: expected a dict, got {type(record).__name__}")
    name = record.get("action")
    if name not in ACTIONS:
        raise ValueError(f"action: key 'action' must be one of {', '.join(ACTIONS)}, got {name!r}")
    out = {"action": name}
    tag = record.get("tag")
    if isinstance(tag, float) and tag.is_integer():
        tag = int(tag)
    if tag is not None and (isinstance(tag, bool) or not isinstance(tag, int) or tag < 0):
        raise ValueError(f"action: key 'tag' must be a tag index or null, got {tag!r}")
    out["tag"] = tag
    for key in ("unix_s", "flight_time"):
        v = record.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not math.isfinite(v)):
            raise ValueError(f"action: key '{key}' must be a finite number or null, got {v!r}")
        out[key] = None if v is None else float(v)
    for key in ("flight_utc", "text"):
        v = record.get(key)
        if v is not None and not isinstance(v, str):
            raise ValueError(f"action: key '{key}' must be a text or null, got {v!r}")
        out[key] = None if v is None else v[:160]
    if "id" in record:
        cid = record["id"]
        if isinstance(cid, float) and cid.is_integer():
            cid = int(cid)
        if isinstance(cid, bool) or not isinstance(cid, int) or cid < 0:
            raise ValueError(f"action: key 'id' must be an integer >= 0, got {cid!r}")
        out["id"] = cid
    return out


class FlightRecord:
    """Write one flight's folder (see the module docstring).

    Parameters
    ----------
    directory : the flight's folder (created if missing).
    config : the flight's full configuration (a JSON-ready mapping).
    streams : which JSON-lines files to keep (STREAMS by default).
    tlog : (origin (lat, lon, alt), start_epoch) to write the poses as a tlog
        (simulation), or None (the field: MAVProxy writes it).
    iq : the IQ is recorded in the folder (by ``sigmf_sink``), for flight.json.
    force, allow : overwrite existing files (``allow``: the caller's way to say it).
    """

    def __init__(self, directory, config=None, streams=STREAMS, tlog=None, iq=False,
                 force=False, allow="force=True", sync_s=SYNC_S, clock=time.monotonic):
        self.directory = str(directory)
        self.paths = record_paths(self.directory)
        self.streams = tuple(streams)
        unknown = set(self.streams) - set(STREAMS)
        if unknown:
            raise ValueError(f"streams: unknown {sorted(unknown)}; choose from {STREAMS}")
        mine = ["meta", "log", *self.streams] + (["tlog"] if tlog is not None else [])
        for k in mine:
            refuse_overwrite(self.paths[k], force, allow, what="a flight record")
        os.makedirs(self.directory, exist_ok=True)
        self._lock = threading.Lock()
        self._clock = clock
        self.sync_s = float(sync_s)
        self.errors = []
        self.counts = {k: 0 for k in self.streams}
        self.n_poses = 0
        self.complete = False
        self.started = time.time()
        self.ended = None
        self.config = to_jsonable(dict(config or {}))
        self.iq = bool(iq)
        self.notes = {}
        self.check = None                  # the pre-flight check's verdict (write_check)
        self._write_meta()
        self._log = open(self.paths["log"], "w", encoding="utf-8")
        self._jsonl = {k: JsonLinesWriter(self.paths[k], force=True, sync_s=sync_s, clock=clock)
                       for k in self.streams}
        self._tlog = self._tlog_file = None
        if tlog is not None:
            from .tlog_io import TlogWriter
            origin, start_epoch = tlog
            self._tlog_file = open(self.paths["tlog"], "wb")
            self._tlog = TlogWriter(self._tlog_file, origin, start_epoch)
            self._tlog_synced = clock()
        self.log(f"flight record opened: gr-gyrocopter {__version__}, {self.directory}")

    # -- flight.json -------------------------------------------------------------
    def metadata(self):
        return {"format": FORMAT, "version": __version__, "recorder": f"gr-gyrocopter {__version__}",
                "started_utc": iso_utc(self.started),
                "ended_utc": None if self.ended is None else iso_utc(self.ended),
                "complete": self.complete, "iq": self.iq,
                "files": {k: os.path.basename(p) for k, p in self.paths.items()
                          if k in ("meta", "log", *self.streams)
                          or (k == "tlog" and self._has_tlog) or (k == "recording" and self.iq)
                          or (k == "check" and getattr(self, "check", None) is not None)},
                "check": getattr(self, "check", None),
                "counts": dict(self.counts, poses=self.n_poses), "errors": list(self.errors),
                "notes": to_jsonable(self.notes), "config": self.config}

    @property
    def _has_tlog(self):
        return getattr(self, "_tlog", None) is not None or os.path.isfile(self.paths["tlog"])

    def _write_meta(self):
        import json
        try:
            with atomic_write(self.paths["meta"], "w") as f:
                json.dump(self.metadata(), f, indent=1)
        except OSError as exc:
            self._error(exc, log=False)

    def note(self, **items):
        """Add items to flight.json's ``notes`` (e.g. the scenario, a summary) and rewrite it."""
        with self._lock:
            self.notes.update(items)
            self._write_meta()

    # -- the pre-flight check ------------------------------------------------------
    def write_check(self, result, source="check"):
        """The pre-flight check this flight starts from -> ``check.json`` (atomic) and
        its verdict in flight.json's ``check`` ({status, counts, utc, source}) and the
        log. ValueError (check_result) for a malformed one, written nowhere."""
        import json
        counts = check_result(result, source)
        text = json.dumps(to_jsonable(result), indent=1, allow_nan=False) + "\n"
        with self._lock:
            try:
                with atomic_write(self.paths["check"], "w") as f:
                    f.write(text)
            except OSError as exc:
                self._error(exc)
                self._write_meta()
                return False
            self.check = {"status": result["status"], "counts": counts,
                          "utc": result.get("utc") if isinstance(result.get("utc"), str)
                          else None, "source": str(source)}
            self._write_meta()
        self.log(f"pre-flight check: {result['status']} ({counts['pass']} pass, "
                 f"{counts['warn']} warn, {counts['fail']} fail) from {source}",
                 level="warn" if result["status"] != "pass" else "info")
        return True

    def action(self, record):
        """One operator action (``action_entry``) -> ``actions.jsonl`` and the log;
        ValueError for a malformed one (nothing written)."""
        entry = action_entry(record)
        written = self.write("actions", entry)
        if written:
            self.log(f"operator action: {entry['text'] or entry['action']} "
                     f"(flight {entry['flight_utc'] or 'time unknown'})")
        return written

    # -- confirmation clips --------------------------------------------------------
    def write_clip(self, clip, name, first_pulse_time):
        """The clip of a tag's first detection (an analysis.channel_clips.Clip) ->
        ``clips/tag<N>_<start>s.wav`` and ``.png`` (each written under a temporary
        name and renamed) and a line of ``clips.jsonl``: tag, name, first_pulse_time,
        start_time, seconds, rate, carrier_offset_hz, wav, png (paths in the
        record). False when not written (a write error, logged and noted)."""
        if "clips" not in self.streams:
            return False
        base = f"tag{clip.tag}_{max(0.0, clip.start_s):.1f}s"
        rel = {ext: os.path.join(CLIP_DIR, base + "." + ext) for ext in ("wav", "png")}
        try:
            wav = clip.wav_bytes()
            png = clip.png_bytes(f"{name} first heard at {first_pulse_time:.2f} s")
        except ValueError as exc:       # a channel too narrow for the audio band
            self.log(f"clip of {name}: not made: {exc}", level="warn")
            return False
        try:
            os.makedirs(self.paths["clip_dir"], exist_ok=True)
            for ext, body in (("wav", wav), ("png", png)):
                with atomic_write(os.path.join(self.directory, rel[ext]), "wb") as f:
                    f.write(body)
        except OSError as exc:
            with self._lock:
                self._error(exc)
                self._write_meta()
            return False
        entry = {"tag": int(clip.tag), "name": str(name), "first_pulse_time": float(first_pulse_time),
                 "start_time": float(clip.start_s), "seconds": float(clip.seconds),
                 "rate": float(clip.rate), "carrier_offset_hz": float(clip.carrier_offset_hz),
                 "wav": rel["wav"], "png": rel["png"]}
        written = self.write("clips", entry)
        if written:
            self.log(f"clip of {name}'s first detection: {rel['wav']} ({clip.seconds:.1f} s "
                     f"from {clip.start_s:.1f} s)")
        return written

    # -- errors and the log ------------------------------------------------------
    def _error(self, exc, log=True):
        text = f"{getattr(exc, 'filename', None) or self.directory}: {exc.strerror or exc}" \
            if isinstance(exc, OSError) else str(exc)
        if text not in self.errors:
            self.errors.append(text)
            _log.error(f"flight record: {text}")
            if log:
                self.log(f"write error: {text}", level="error")

    def log(self, text, level="info"):
        """One line in flight.log: UTC, level, text (flushed at once)."""
        f = getattr(self, "_log", None)
        if f is None:
            return
        try:
            f.write(f"{iso_utc(time.time())} {level.upper():5s} {text}\n")
            f.flush()
        except OSError as exc:
            self._log = None
            self._error(OutputWriteError(exc.errno, exc.strerror, self.paths["log"]), log=False)

    # -- the streams -------------------------------------------------------------
    def write(self, kind, message):
        """Append one message to ``<kind>.jsonl``; False if not written (a write error)."""
        with self._lock:
            w = self._jsonl.get(kind)
            if w is None:
                if kind not in STREAMS:
                    raise ValueError(f"unknown stream {kind!r}; choose from {STREAMS}")
                return False
            try:
                written = w.write(message)
            except OSError as exc:
                self._error(exc)
                self._write_meta()
                return False
            if written:
                self.counts[kind] += 1
            return written

    def pose(self, pose):
        """Append one pose (docs/architecture.md pose keys) to the tlog, when the
        record writes one. Roll and pitch are the pose's (level without them: the
        tlog reports the attitude the simulated radio saw)."""
        if self._tlog is None:
            return False
        with self._lock:
            t = float(pose["time"])
            vx, vy = float(pose.get("vx", 0.0)), float(pose.get("vy", 0.0))
            roll, pitch = float(pose.get("roll", 0.0)), float(pose.get("pitch", 0.0))
            try:
                self._tlog.write(t, float(pose["x"]), float(pose["y"]), float(pose.get("z", 0.0)),
                                 float(pose.get("yaw", 0.0)), vx, vy, float(pose.get("vz", 0.0)),
                                 float(pose.get("yaw_rate", 0.0)), roll, pitch)
                self._tlog_file.flush()
                now = self._clock()
                if now - self._tlog_synced >= self.sync_s:
                    os.fsync(self._tlog_file.fileno())
                    self._tlog_synced = now
            except OSError as exc:
                self._close_tlog()
                self._error(OutputWriteError(exc.errno, exc.strerror, self.paths["tlog"]))
                self._write_meta()
                return False
            self.n_poses += 1
            return True

    def _close_tlog(self):
        f, self._tlog, self._tlog_file = self._tlog_file, None, None
        if f is not None:
            try:
                flush_to_disk(f)
            except OSError as exc:
                self._error(OutputWriteError(exc.errno, exc.strerror, self.paths["tlog"]))
            finally:
                f.close()

    # -- the end -------------------------------------------------------------------
    def close(self, complete=True, **notes):
        """Close every file; flight.json says ``complete`` (False: stopped early) unless
        a write error happened, and holds ``notes``."""
        with self._lock:
            if self.ended is not None:
                return
            for w in self._jsonl.values():
                w.close()
                if w.failed:
                    self._error(OSError(0, w.failed))
            self._close_tlog()
            self.ended = time.time()
            self.notes.update(notes)
            self.complete = bool(complete) and not self.errors
            self.log(f"flight record closed ({'complete' if self.complete else 'incomplete'}"
                     f"{': ' + '; '.join(self.errors) if self.errors else ''})")
            if self._log is not None:
                try:
                    flush_to_disk(self._log)
                except OSError:
                    pass
                self._log.close()
                self._log = None
            self._write_meta()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(complete=exc_type is None)
        return False


# a survey's flight records under its folder (mission/survey.py run_iq_survey), in order
SORTIE_FOLDER = "flight-{}"


def sortie_folders(directory):
    """The flight records of a survey folder, in flight order (``flight-1``, ...)."""
    out = []
    k = 1
    while os.path.isdir(os.path.join(str(directory), SORTIE_FOLDER.format(k))):
        out.append(os.path.join(str(directory), SORTIE_FOLDER.format(k)))
        k += 1
    return out


def read_flight_record(directory):
    """flight.json of a record (a dict), and its JSON-lines streams read with
    torn last lines skipped: returns (meta, {kind: [messages]}, issues)."""
    import json

    from ..core.jsonlines import read_json_lines
    paths = record_paths(directory)
    with open(paths["meta"], encoding="utf-8") as f:
        meta = json.load(f)
    issues = []
    if not meta.get("complete"):
        issues.append(f"{paths['meta']}: the flight record is incomplete (cut short or a "
                      f"write error: {'; '.join(meta.get('errors') or []) or 'no error noted'})")
    streams = {k: read_json_lines(paths[k], issues) for k in STREAMS if os.path.isfile(paths[k])}
    return meta, streams, issues

