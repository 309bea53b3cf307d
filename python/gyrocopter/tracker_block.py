"""GNU Radio block: one particle filter per tag; windows/pulses in, estimates out.

A thin adapter over ``estimation.tracker.MultiTagTracker`` (docs/tracker.md).
Ports:

* ``windows`` in: docs/architecture.md windows (from ``rssi_differencer``);
* ``pulses`` in: docs/architecture.md pulses (every model but ``bearing``;
  ``dual_antenna`` needs ``rssi_omni_db``) or bearing measurements
  ``{tag, time, x, y, bearing_rad, sigma_rad}`` for the ``bearing`` model;
* ``pose`` in: docs/architecture.md poses of the vehicle, for the missed-detection
  likelihood (``silence_range_m``; estimation/silence.py): a tag not heard where
  its belief says it would be is moved away; ignored without the model;
* ``command`` in: ``{cmd: "reset" | "forget", tag: N}`` (tag -1 = every tag);
* ``estimates`` out: the tag's estimate dict after each update.

Checkpoints (docs/field.md "Resume"): with ``checkpoint_path`` the beliefs
are written there (``recordings.checkpoint``) at most every
``checkpoint_s`` seconds and when the flowgraph stops, by a worker thread
(the handler only takes references, well under a millisecond);
``resume_from`` (a checkpoint file or a flight record's folder) starts every
tag from its saved belief, the times moved from the saved flight's receiver
clock to this one's through ``clock_epoch`` (UNIX time of receiver time 0;
0 when the receiver clock is UNIX time).

A malformed or implausible message (estimation/gates.py: a time far from the
tracker's clock, an RSSI or pose outside physical bounds, a tag past the cap) is
dropped with a warning and leaves every filter unchanged; ``drop_counts()``
gives the drops per reason. Any other exception inside a handler is caught,
logged with its traceback and counted ("handler_error"): a handler never dies.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .estimation.tracker import MultiTagTracker
from .handler_log import traceback_text, warn_now
from .pmtdict import from_pmt, to_pmt

PORT_WINDOWS = pmt.intern("windows")
PORT_PULSES = pmt.intern("pulses")
PORT_COMMAND = pmt.intern("command")
PORT_POSE = pmt.intern("pose")
PORT_ESTIMATES = pmt.intern("estimates")
COMMANDS = ("reset", "forget")


class tracker(gr.basic_block):
    """Per-tag particle filters: ``tracker(config)`` with an
    ``estimation.tracker.TrackerConfig``, or ``tracker(**options)`` with its
    fields (or both: the options change the config).

    Every option, its unit and its "unset" value (None) is documented on
    TrackerConfig; the GRC block's -1 seed, 0 tags and "default" pattern are
    turned into None by its template. ``rssi_mean_fn`` (Python only, not a
    GRC parameter): e.g. ``PulseLevelSimulator.rssi_mean_function()`` for the
    exact model with terrain (the ideal baseline of ``gyrocopter mission``).
    """

    def __init__(self, config=None, checkpoint_path="", checkpoint_s=5.0, clock_epoch=0.0,
                 resume_from="", **options):
        gr.basic_block.__init__(self, name="tracker", in_sig=None, out_sig=None)
        self.tracker = MultiTagTracker(config, **options)
        self.options = self.tracker.options
        self.n_dropped = 0
        self.n_estimates = 0
        self._init_checkpoints(checkpoint_path, checkpoint_s, clock_epoch, resume_from)
        for port in (PORT_WINDOWS, PORT_PULSES, PORT_COMMAND, PORT_POSE):
            self.message_port_register_in(port)
        self.message_port_register_out(PORT_ESTIMATES)
        self.set_msg_handler(PORT_WINDOWS, self._on_window)
        self.set_msg_handler(PORT_PULSES, self._on_pulse)
        self.set_msg_handler(PORT_COMMAND, self._on_command)
        self.set_msg_handler(PORT_POSE, self._on_pose)
        self.n_poses = 0

    def _drop(self, what, exc, counted=False):
        """Count (unless the tracker did: it counts every MessageError it raises) and warn."""
        self.n_dropped += 1
        reason = getattr(exc, "reason", "malformed")
        if not counted:
            self.tracker.rejections[reason] += 1
        n = self.tracker.rejections[reason]
        if warn_now(n):    # per drop reason (handler_log)
            kind = "malformed" if reason == "malformed" else f"implausible ({reason}, {n} so far)"
            self.logger.warn(f"dropping {kind} {what}: {exc}")

    def _fail(self, what, exc):
        """An unexpected exception in a handler: log it with its traceback, keep running."""
        self.n_dropped += 1
        self.tracker.rejections["handler_error"] += 1
        self.logger.error(f"error handling a {what} (dropped, handler continues): {exc!r}\n"
                          f"{traceback_text(exc)}")

    def drop_counts(self):
        """Dropped messages per reason (estimation.gates.REASONS), for scripts and tests."""
        return dict(self.tracker.rejections)

    def _init_checkpoints(self, checkpoint_path, checkpoint_s, clock_epoch, resume_from):
        from .recordings.checkpoint import block_checkpoints
        self.resumed, self.checkpointer = block_checkpoints(
            "tracker", checkpoint_path, checkpoint_s, clock_epoch, resume_from,
            self.tracker.restore_state)

    def _checkpoint(self):
        """Hand the beliefs to the checkpoint worker when one is due (references only)."""
        c = self.checkpointer
        if c is not None and c.due():
            c.submit(self.tracker.checkpoint_state())

    def stop(self):
        if self.checkpointer is not None:
            self.checkpointer.close(self.tracker.checkpoint_state())
        return True

    def _publish(self, estimate):
        if self.tracker.clock.n_reanchored != getattr(self, "_reanchors_logged", 0):
            self._reanchors_logged = self.tracker.clock.n_reanchored
            self.logger.warn(f"tracker clock re-anchored on {self.tracker.clock.corroboration} "
                             f"agreeing messages (another time base?), which were then used; "
                             f"{self.tracker.n_recovered} recovered so far")
        if estimate is not None:
            self.n_estimates += 1
            self.message_port_pub(PORT_ESTIMATES, to_pmt(estimate))
            self._checkpoint()

    def _decode(self, what, msg):
        try:
            return from_pmt(msg)
        except Exception as exc:  # noqa: BLE001  (not a PMT dict, or an unknown PMT type)
            self._drop(what, exc)
            return None

    def _on_window(self, msg):
        self._update("window", msg, self.tracker.process_window)

    def _on_pulse(self, msg):
        # the pulses port also carries bearing measurements (docs/tracker.md)
        self._update("pulse", msg, lambda d: (self.tracker.process_bearing(d) if "bearing_rad" in d
                                              else self.tracker.process_pulse(d)))

    def _on_pose(self, msg):
        d = self._decode("pose", msg)
        if d is not None:
            try:
                for estimate in self.tracker.note_pose(d):
                    self._publish(estimate)
            except MessageError as exc:
                self._drop("pose", exc, counted=True)
            except Exception as exc:  # noqa: BLE001  (a handler must never die)
                self._fail("pose", exc)
        self.n_poses += 1

    def _update(self, kind, msg, process):
        """Decode, update the tracker, publish; a bad message is dropped and counted."""
        d = self._decode(kind, msg)
        if d is None:
            return
        try:
            self._publish(process(d))
        except MessageError as exc:
            self._drop(kind, exc, counted=True)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._fail(kind, exc)

    def _on_command(self, msg):
        d = self._decode("command", msg)
        if d is None:
            return
        try:
            cmd, tag = d.get("cmd"), d.get("tag", -1)
            if cmd not in COMMANDS:
                raise MessageError(f"command: key 'cmd' must be one of {COMMANDS}, got {cmd!r}")
            if isinstance(tag, bool) or not isinstance(tag, int):
                raise MessageError(f"command: key 'tag' must be an integer, got {tag!r}")
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("command", exc)
            return
        try:
            tags = self.tracker.tags if tag < 0 else [tag]
            for t in tags:
                getattr(self.tracker, cmd)(t)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._fail("command", exc)

    def estimates(self):
        """Current estimate dicts of every tracked tag (for scripts and tests)."""
        return self.tracker.estimates()
