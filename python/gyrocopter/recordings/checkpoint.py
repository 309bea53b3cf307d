"""Mission checkpoints: resume after a reboot or on the next battery (docs/field.md "Resume").

Two files in a flight's record, each written atomically (write, flush,
fsync, rename) every few seconds by a worker thread, so a message handler
only hands over references:

* ``checkpoint_tracker.npz``: each tag's belief, its particles (x, y) and
  log-weights, its time, localized time and update counts
  (``MultiTagTracker.checkpoint_state``);
* ``checkpoint_planner.json``: the planner's home, the beliefs it plans on,
  the tags set aside, the search pattern and how far it got, the last pose
  (``Planner.checkpoint_state``).

Each holds ``clock_epoch``: the UNIX time (UTC) of its flight's receiver
time 0 (0 when the receiver clock is UNIX time, as UHD's with PC-clock
sync). A resumed flight has its own receiver clock; ``time_shift_s(old,
new_epoch)`` moves the saved times onto it, so the next update predicts
the beliefs across the gap with the motion model.
"""
from __future__ import annotations

import io
import json
import logging
import os
import threading
import time

import numpy as np

from ..core.files import atomic_write
from ..core.jsonutil import to_jsonable
from ..core.timebase import iso_utc

TRACKER_FILE = "checkpoint_tracker.npz"
PLANNER_FILE = "checkpoint_planner.json"
FORMAT = "gr-gyrocopter checkpoint 1"
DEFAULT_PERIOD_S = 5.0
_log = logging.getLogger("gnuradio.gyrocopter.checkpoint")


def _header(kind, clock_epoch, state_time):
    return {"format": FORMAT, "kind": kind, "clock_epoch": float(clock_epoch),
            "written_utc": iso_utc(time.time()), "state_time": state_time}


def newest_time(tracker_state):
    """The latest belief time of a tracker checkpoint state (None: no tag)."""
    times = [t["time"] for t in tracker_state["tags"].values() if t["time"] is not None]
    return max(times) if times else None


# per-particle arrays of a tag's checkpoint -> their .npz name prefix (the static
# states only where the tracker has them: the boresight error with boresight_sd_deg
# > 0, docs/tracker.md "Boresight error"; the tag's height once a pulse carried the
# attitude, "Attitude")
_PARTICLE_ARRAYS = {"xy": "xy", "log_weights": "lw", "boresight": "bs", "tag_z": "tz"}


def write_tracker_checkpoint(path, state, clock_epoch):
    """The tracker's ``checkpoint_state`` as one .npz (arrays + a JSON header)."""
    header = _header("tracker", clock_epoch, newest_time(state))
    header.update(model=state["model"], n_particles=state["n_particles"], area=state["area"],
                  boresight=state.get("boresight"),
                  tags={str(k): {kk: v for kk, v in t.items() if kk not in _PARTICLE_ARRAYS}
                        for k, t in state["tags"].items()})
    arrays = {}
    for k, t in state["tags"].items():
        for key, prefix in _PARTICLE_ARRAYS.items():
            if t.get(key) is not None:
                arrays[f"{prefix}_{k}"] = np.asarray(t[key], dtype=np.float64)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, header=np.frombuffer(json.dumps(to_jsonable(header)).encode(), dtype=np.uint8),
             **arrays)
    with atomic_write(path, "wb") as f:
        f.write(buf.getbuffer())


def read_tracker_checkpoint(path):
    """(state for ``MultiTagTracker.restore_state``, header) of a tracker checkpoint."""
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["header"]).decode())
            tags = {}
            for k, t in header["tags"].items():
                tags[int(k)] = dict(t, **{key: np.array(z[f"{prefix}_{k}"])
                                          for key, prefix in _PARTICLE_ARRAYS.items()
                                          if f"{prefix}_{k}" in z.files})
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a tracker checkpoint ({exc})") from None
    if header.get("format") != FORMAT or header.get("kind") != "tracker":
        raise ValueError(f"{path}: not a {FORMAT} tracker checkpoint")
    state = {"model": header["model"], "n_particles": header["n_particles"],
             "area": header["area"], "tags": tags, "boresight": header.get("boresight")}
    return state, header


def write_planner_checkpoint(path, state, clock_epoch, state_time=None):
    """The planner's ``checkpoint_state`` as JSON (``state_time``: default the
    time of its last pose)."""
    if state_time is None:
        state_time = (state.get("last_pose") or {}).get("time")
    doc = _header("planner", clock_epoch, state_time)
    doc["state"] = state
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with atomic_write(path, "w") as f:
        json.dump(to_jsonable(doc), f)


def read_planner_checkpoint(path):
    """(state for ``Planner.restore_state``, header) of a planner checkpoint."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a planner checkpoint ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("kind") != "planner":
        raise ValueError(f"{path}: not a {FORMAT} planner checkpoint")
    return doc["state"], doc


def checkpoint_file(resume_from, name):
    """The checkpoint ``name`` in a folder (a flight record), or the file itself."""
    path = os.path.expanduser(str(resume_from))
    if os.path.isdir(path):
        path = os.path.join(path, name)
    if not os.path.isfile(path):
        raise FileNotFoundError(2, f"no checkpoint ({name}) to resume from", path)
    return path


def time_shift_s(header, clock_epoch):
    """New receiver time minus old for the same UTC instant."""
    return float(header["clock_epoch"]) - float(clock_epoch)


def block_checkpoints(kind, checkpoint_path, checkpoint_s, clock_epoch, resume_from, restore):
    """What a tracker or planner block needs: restores from ``resume_from`` (a
    checkpoint file or a folder holding one) through ``restore(state, shift_s)``
    and returns (the file resumed from or None, a CheckpointWriter for
    ``checkpoint_path`` or None). ``kind``: "tracker" or "planner"."""
    from ..core.validate import finite, positive
    name, read, write = {"tracker": (TRACKER_FILE, read_tracker_checkpoint,
                                     write_tracker_checkpoint),
                         "planner": (PLANNER_FILE, read_planner_checkpoint,
                                     write_planner_checkpoint)}[kind]
    epoch = finite("clock_epoch", clock_epoch)
    resumed = None
    if resume_from:
        resumed = checkpoint_file(resume_from, name)
        state, header = read(resumed)
        restore(state, time_shift_s(header, epoch))
    writer = None
    if checkpoint_path:
        writer = CheckpointWriter(checkpoint_path, lambda p, s: write(p, s, epoch),
                                  positive("checkpoint_s", checkpoint_s))
    return resumed, writer


class CheckpointWriter:
    """Write the newest state submitted, on a worker thread, at most every ``period_s``.

    ``write(path, state)`` serialises a state; ``submit(state)`` only stores a
    reference (a handler's cost) and wakes the worker; a state submitted while
    one is being written replaces the waiting one. Errors are logged and
    counted (``n_errors``, ``last_error``), never raised into the caller.
    ``write_ms`` holds the wall time of each write.
    """

    def __init__(self, path, write, period_s=DEFAULT_PERIOD_S, clock=time.monotonic):
        self.path = str(path)
        self._write = write
        self.period_s = float(period_s)
        if not self.period_s > 0:
            raise ValueError(f"checkpoint period must be > 0 s, got {period_s!r}")
        self._clock = clock
        self._last_submit = -float("inf")
        self._pending = None
        self._cond = threading.Condition()
        self._busy = False
        self._closed = False
        self.n_written = 0
        self.n_errors = 0
        self.last_error = None
        self.write_ms = []
        self._thread = threading.Thread(target=self._run, name="checkpoint", daemon=True)
        self._thread.start()

    def due(self):
        return self._clock() - self._last_submit >= self.period_s

    def use_clock(self, clock):
        """Count ``period_s`` on ``clock`` from now on (a simulated mission's time, so
        that where its checkpoints fall does not depend on the machine's load)."""
        with self._cond:
            self._clock = clock
            self._last_submit = -float("inf")

    def submit(self, state):
        with self._cond:
            self._pending = state
            self._last_submit = self._clock()
            self._cond.notify()

    def _run(self):
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._pending is None and self._closed:
                    return
                state, self._pending = self._pending, None
                self._busy = True
            self._write_now(state)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def _write_now(self, state):
        t0 = time.perf_counter()
        try:
            self._write(self.path, state)
            self.n_written += 1
            self.write_ms.append((time.perf_counter() - t0) * 1e3)
        except Exception as exc:  # noqa: BLE001  (a worker thread never dies)
            self.n_errors += 1
            self.last_error = f"{self.path}: {exc}"
            _log.error(f"checkpoint not written: {self.last_error}")

    def flush(self, timeout=30.0):
        """Wait until every submitted state is written."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while (self._pending is not None or self._busy) and time.monotonic() < deadline:
                self._cond.wait(0.1)

    def close(self, final_state=None):
        """Write ``final_state`` (if given) and stop the worker."""
        if final_state is not None:
            self.submit(final_state)
        self.flush()
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(30.0)
