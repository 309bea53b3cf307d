"""GNU Radio block: serve the live web map (docs/web_map.md) from inside a flowgraph.

Message inputs ``pulses``, ``estimates``, ``pose`` and ``setpoints`` (PMT
dicts, docs/architecture.md "Messages"): the port says what a message is.
Each is converted to a dict (pmtdict.from_pmt) and handed to the web map's
feed, which validates it, converts ENU to lat/lon about the configured
origin and pushes it to every open page over server-sent events. The page
is read-only. The server binds when the block is made (a port in use is an
error naming it), serves from ``start()`` and stops in ``stop()``.
A malformed message is dropped with a warning and counted
(``n_dropped``); no exception leaves a message handler.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .pmtdict import from_pmt
from .web import Feed, WebMapServer
from .web.server import DEFAULT_BIND, DEFAULT_PORT

class web_map(gr.basic_block):
    """Live map in the browser (see module docstring).

    Parameters
    ----------
    origin_lat, origin_lon, origin_alt : geodetic origin (deg, deg, m) of the
        ENU frame of the messages.
    bind : address to listen on; 127.0.0.1 (this computer only) unless the
        page must reach a tablet on the network (then the network's address
        or 0.0.0.0: anyone on that network can read the positions).
    port : TCP port (0 = any free port, see ``url``).
    tag_names : optional names by tag index for the table.
    """

    def __init__(self, origin_lat, origin_lon, origin_alt=0.0, bind=DEFAULT_BIND,
                 port=DEFAULT_PORT, tag_names=None):
        gr.basic_block.__init__(self, name="web_map", in_sig=None, out_sig=None)
        self.feed = Feed((origin_lat, origin_lon, origin_alt), tag_names=tag_names)
        self.server = WebMapServer(self.feed, bind=bind, port=port)
        self.n_undecodable = 0
        # (GNU Radio calls a Python handler by its method name: one method per port)
        for port_name, handler in (("pulses", self._on_pulse), ("estimates", self._on_estimate),
                                   ("pose", self._on_pose), ("setpoints", self._on_setpoint)):
            p = pmt.intern(port_name)
            self.message_port_register_in(p)
            self.set_msg_handler(p, handler)
        self.logger.info(f"web map on {self.server.url}")

    @property
    def n_dropped(self):
        """Messages dropped: not a PMT dict, or refused by the feed (by reason in feed.dropped)."""
        return self.n_undecodable + self.feed.n_dropped

    @property
    def url(self):
        return self.server.url

    def handle(self, kind, msg):
        """One message of ``kind`` (pulse, estimate, pose, setpoint) as a PMT; never raises."""
        try:
            d = from_pmt(msg)
        except Exception as exc:  # noqa: BLE001  (no exception leaves a handler)
            self.n_undecodable += 1
            self.logger.warn(f"dropping {kind} message: {exc}")
            return
        self.feed.publish(kind, d)              # validates, logs and counts its own drops

    def _on_pulse(self, msg):
        self.handle("pulse", msg)

    def _on_estimate(self, msg):
        self.handle("estimate", msg)

    def _on_pose(self, msg):
        self.handle("pose", msg)

    def _on_setpoint(self, msg):
        self.handle("setpoint", msg)

    def start(self):
        self.server.start()
        return True

    def stop(self):
        self.server.stop()
        return True

    def close(self):
        """Free the port (the flowgraph can no longer serve the page)."""
        self.server.close()
