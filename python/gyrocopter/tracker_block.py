"""GNU Radio block: one particle filter per tag; windows/pulses in, estimates out.

A thin adapter over ``estimation.tracker.MultiTagTracker`` (docs/tracker.md).
Ports:

* ``windows`` in: docs/architecture.md windows (from ``rssi_differencer``);
* ``pulses`` in: docs/architecture.md pulses (every model but ``bearing``;
  ``dual_antenna`` needs ``rssi_omni_db``) or bearing measurements
  ``{tag, time, x, y, bearing_rad, sigma_rad}`` for the ``bearing`` model;
* ``command`` in: ``{cmd: "reset" | "forget", tag: N}`` (tag -1 = every tag);
* ``estimates`` out: the tag's estimate dict after each update.

A malformed message is dropped with a warning and leaves every filter unchanged.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .estimation.tracker import MultiTagTracker
from .pmtdict import from_pmt, to_pmt

PORT_WINDOWS = pmt.intern("windows")
PORT_PULSES = pmt.intern("pulses")
PORT_COMMAND = pmt.intern("command")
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

    def __init__(self, config=None, **options):
        gr.basic_block.__init__(self, name="tracker", in_sig=None, out_sig=None)
        self.tracker = MultiTagTracker(config, **options)
        self.options = self.tracker.options
        self.n_dropped = 0
        self.n_estimates = 0
        for port in (PORT_WINDOWS, PORT_PULSES, PORT_COMMAND):
            self.message_port_register_in(port)
        self.message_port_register_out(PORT_ESTIMATES)
        self.set_msg_handler(PORT_WINDOWS, self._on_window)
        self.set_msg_handler(PORT_PULSES, self._on_pulse)
        self.set_msg_handler(PORT_COMMAND, self._on_command)

    def _drop(self, what, exc):
        self.n_dropped += 1
        self.logger.warn(f"dropping malformed {what}: {exc}")

    def _publish(self, estimate):
        if estimate is not None:
            self.n_estimates += 1
            self.message_port_pub(PORT_ESTIMATES, to_pmt(estimate))

    def _on_window(self, msg):
        try:
            self._publish(self.tracker.process_window(from_pmt(msg)))
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("window", exc)

    def _on_pulse(self, msg):
        try:
            d = from_pmt(msg)
            if "bearing_rad" in d:
                self._publish(self.tracker.process_bearing(d))
            else:
                self._publish(self.tracker.process_pulse(d))
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("pulse", exc)

    def _on_command(self, msg):
        try:
            d = from_pmt(msg)
            cmd, tag = d.get("cmd"), d.get("tag", -1)
            if cmd not in COMMANDS:
                raise MessageError(f"command: key 'cmd' must be one of {COMMANDS}, got {cmd!r}")
            if isinstance(tag, bool) or not isinstance(tag, int):
                raise MessageError(f"command: key 'tag' must be an integer, got {tag!r}")
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("command", exc)
            return
        tags = self.tracker.tags if tag < 0 else [tag]
        for t in tags:
            getattr(self.tracker, cmd)(t)

    def estimates(self):
        """Current estimate dicts of every tracked tag (for scripts and tests)."""
        return self.tracker.estimates()
