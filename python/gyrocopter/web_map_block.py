"""GNU Radio block: serve the live web map (docs/web_map.md) from inside a flowgraph.

Message inputs ``pulses``, ``estimates``, ``pose`` and ``setpoints`` (PMT
dicts, docs/architecture.md "Messages"): the port says what a message is.
Each is converted to a dict (pmtdict.from_pmt) and handed to the web map's
feed, which validates it, converts ENU to lat/lon about the configured
origin and pushes it to every open page over server-sent events. The
``status`` input takes the commander's status (who is in control, mode,
armed) and vehicle status (battery_pct, gps_fix) for the page's vehicle line.
The ``channel_iq`` input takes the pulse detector's channel samples
(``channel_iq`` port): the page plays the last CLIP_S seconds of a
selected tag's channel as a receiver would sound them and shows their
spectrogram (``/clip/<tag>.wav``, ``.png``; analysis.channel_clips).
The ``channel_state`` input takes the pulse detector's channel states
(once a second per tag channel: noise floor, CW mask, pulses, false-alarm
budget), shown per channel beside the detector's settings (``detector``).
The page is read-only unless ``actions`` is set: then the operator may
forget or reset a tag (published on ``commands``, for the tracker's
``command`` port, and as ``forget`` on ``planner_commands``, so the planner
drops its copy of the belief), set a tag aside or bring it back, pause or
resume the planner and choose the next tag (published on
``planner_commands``, for the planner's ``command`` port, with an ``id``;
refused with 501 while that port is not connected); the planner's answer
and state come back on ``planner_state`` and are shown on the page. Each
action is announced on ``gcs`` (for the commander's ``gcs`` port:
STATUSTEXT), published on ``actions`` with the flight's UTC (for the
flight_record block's ``actions`` port: actions.jsonl) and logged; the token the page needs is printed
at start (or read from ``token_file``; web/actions.py). The server binds
when the block is made (a port in use is an error naming it), serves from
``start()`` and stops in ``stop()``.
A malformed message is dropped with a warning and counted
(``n_dropped``); no exception leaves a message handler.
"""
from __future__ import annotations

import itertools

import pmt
from gnuradio import gr

from .analysis.channel_clips import ChannelHistory, clip_bytes
from .pmtdict import from_pmt, to_pmt
from .web import Feed, WebMapServer
from .web.actions import PLANNER_ACTIONS, Actions, token_notice
from .web.server import DEFAULT_BIND, DEFAULT_PORT

PORT_STATUS = pmt.intern("status")
PORT_COMMANDS = pmt.intern("commands")
PORT_GCS = pmt.intern("gcs")
PORT_PLANNER_COMMANDS = pmt.intern("planner_commands")
PORT_PLANNER_STATE = pmt.intern("planner_state")
PORT_ACTIONS = pmt.intern("actions")
PORT_CHANNEL_IQ = pmt.intern("channel_iq")
CLIP_S = 5.0                # the page's clip: the last seconds of the channel
CLIP_HISTORY_S = 10.0

class web_map(gr.basic_block):
    """Live map in the browser (see module docstring).

    Parameters
    ----------
    origin_lat, origin_lon, origin_alt : geodetic origin (deg, deg, m) of the
        ENU frame of the messages; origin_lat or origin_lon None: the map is off
        (no server; a warning says why), as when a flight uses the EKF origin.
    bind : address to listen on; 127.0.0.1 (this computer only) unless the
        page must reach a tablet on the network (then the network's address
        or 0.0.0.0: anyone on that network can read the positions).
    port : TCP port (0 = any free port, see ``url``).
    tag_names : optional names by tag index for the table.
    tag_freqs : optional carriers (Hz) by tag index.
    actions : accept the operator's actions (token-protected POST).
    token_file : read the token from this file ("" = make one and print it).
    utc_offset_s : flight UTC minus receiver time (0: the receiver clock is UNIX time).
    detector : the pulse detector's settings for the page (web.feed.DETECTOR_SETTINGS
        keys: pulse_width_s, freq_tolerance_hz, threshold_db, ...), or None.
    """

    def __init__(self, origin_lat, origin_lon, origin_alt=0.0, bind=DEFAULT_BIND,
                 port=DEFAULT_PORT, tag_names=None, tag_freqs=None, actions=False,
                 token_file="", utc_offset_s=0.0, detector=None):
        gr.basic_block.__init__(self, name="web_map", in_sig=None, out_sig=None)
        self.n_undecodable = 0
        # no origin (a flowgraph flying about the autopilot's EKF origin, whose
        # lat/lon it does not know): no page rather than a page of wrong positions
        self.off = origin_lat is None or origin_lon is None
        self.feed = None if self.off else Feed((origin_lat, origin_lon, origin_alt),
                                               tag_names=tag_names, tag_freqs=tag_freqs,
                                               utc_offset_s=utc_offset_s,
                                               detector=detector)
        self.actions = (self._make_actions(token_file, tag_freqs, tag_names)
                        if actions and not self.off else None)
        # the last seconds of each tag's channel (the detector's channel_iq), for
        # the page's confirmation clip (analysis.channel_clips)
        self.clip_history = None if self.off else ChannelHistory(CLIP_HISTORY_S)
        self.n_bad_channel_iq = 0
        self.server = None if self.off else WebMapServer(self.feed, bind=bind, port=port,
                                                         actions=self.actions,
                                                         on_action=self._record_action,
                                                         clips=self._clip)
        # (GNU Radio calls a Python handler by its method name: one method per port)
        for port_name, handler in (("pulses", self._on_pulse), ("estimates", self._on_estimate),
                                   ("pose", self._on_pose), ("setpoints", self._on_setpoint),
                                   ("channel_state", self._on_channel_state)):
            p = pmt.intern(port_name)
            self.message_port_register_in(p)
            self.set_msg_handler(p, handler)
        self.message_port_register_in(PORT_STATUS)
        self.set_msg_handler(PORT_STATUS, self._on_status)
        self.message_port_register_in(PORT_CHANNEL_IQ)
        self.set_msg_handler(PORT_CHANNEL_IQ, self._on_channel_iq)
        self.message_port_register_out(PORT_COMMANDS)
        self.message_port_register_out(PORT_GCS)
        self.message_port_register_in(PORT_PLANNER_STATE)
        self.set_msg_handler(PORT_PLANNER_STATE, self._on_planner_state)
        self.message_port_register_out(PORT_PLANNER_COMMANDS)
        self.message_port_register_out(PORT_ACTIONS)
        if self.off:
            self.logger.warn("web map off: no origin (give the ENU origin's latitude and "
                             "longitude, e.g. origin_lla, to serve the page)")
            return
        self.logger.info(f"web map on {self.server.url}")
        if self.actions is not None:
            self.logger.info(token_notice(self.actions, self.server.url))

    @property
    def n_dropped(self):
        """Messages dropped: not a PMT dict, or refused by the feed (by reason in feed.dropped)."""
        return self.n_undecodable + (0 if self.off else self.feed.n_dropped)

    @property
    def url(self):
        """The page's address, None when the map is off (no origin)."""
        return None if self.off else self.server.url

    def handle(self, kind, msg):
        """One message of ``kind`` (pulse, estimate, pose, setpoint, channel_state) as a
        PMT; never raises."""
        if self.off:
            return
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

    def _on_channel_state(self, msg):
        self.handle("channel_state", msg)

    def _on_status(self, msg):
        self._to_feed("status", self.feed.update_vehicle if not self.off else None, msg)

    def _on_planner_state(self, msg):
        self._to_feed("planner state", self.feed.update_planner if not self.off else None, msg)

    def _on_channel_iq(self, msg):
        if self.off:
            return
        try:
            self.clip_history.add(from_pmt(msg))
        except Exception as exc:  # noqa: BLE001  (no exception leaves a handler)
            self.n_bad_channel_iq += 1
            if self.n_bad_channel_iq <= 10 or self.n_bad_channel_iq % 100 == 0:
                self.logger.warn(f"dropping channel_iq message ({self.n_bad_channel_iq} so far): "
                                 f"{exc}")

    def _clip(self, tag, kind):
        """The page's confirmation clip of ``tag``: the last CLIP_S of its channel as
        WAV or as a spectrogram PNG (bytes), None before the channel has any."""
        return clip_bytes(self.clip_history, tag, kind, self.feed.tag_name(tag), CLIP_S)

    def _to_feed(self, what, update, msg):
        """Hand a status-like message to the feed's ``update``; never raises."""
        if update is None:          # the map is off
            return
        try:
            update(from_pmt(msg))
        except Exception as exc:  # noqa: BLE001  (no exception leaves a handler)
            self.n_undecodable += 1
            self.logger.warn(f"dropping {what} message: {exc}")

    # -- operator actions: the tracker's and the planner's command ports, STATUSTEXT
    # through the commander
    def _make_actions(self, token_file, tag_freqs, tag_names):
        n = len(tag_freqs or []) or len(tag_names or []) or None
        self._command_ids = itertools.count(1)     # (next() is atomic: HTTP threads)
        handlers = {"forget": lambda tag: self._command("forget", tag),
                    "reset": lambda tag: self._command("reset", tag)}
        for name in PLANNER_ACTIONS:
            handlers[name] = (lambda name: lambda tag: self._planner_command(name, tag))(name)
        return Actions(handlers, token_file=token_file, announce=self._announce, n_tags=n,
                       can=self._can)

    def _connected(self, port):
        return pmt.length(self.message_subscribers(port)) > 0

    def _can(self, name):
        """A planner action needs the planner's command port connected (else 501)."""
        return name not in PLANNER_ACTIONS or self._connected(PORT_PLANNER_COMMANDS)

    def _command(self, cmd, tag):
        self.message_port_pub(PORT_COMMANDS, to_pmt({"cmd": cmd, "tag": int(tag)}))
        if self._connected(PORT_PLANNER_COMMANDS):
            # the tracker drops (forget) or restarts (reset) the filter: the planner's
            # copy of the belief goes too, until the tracker's next estimate
            self._planner_command("forget", tag)

    def _planner_command(self, cmd, tag):
        cid = next(self._command_ids)
        d = {"cmd": cmd, "id": cid}
        if tag is not None:
            d["tag"] = int(tag)
        self.message_port_pub(PORT_PLANNER_COMMANDS, to_pmt(d))
        return {"id": cid}

    def _record_action(self, record):
        """An accepted action, stamped with the flight clock, for the flight record
        (PMT has no null: unknown values are left out)."""
        self.message_port_pub(PORT_ACTIONS, to_pmt({k: v for k, v in record.items()
                                                    if v is not None}))

    def _announce(self, text):
        self.message_port_pub(PORT_GCS, to_pmt({"text": "gyrocopter: " + text,
                                                "severity": "notice"}))

    def start(self):
        if not self.off:
            self.server.start()
        return True

    def stop(self):
        if not self.off:
            self.server.stop()
        return True

    def close(self):
        """Free the port (the flowgraph can no longer serve the page)."""
        if not self.off:
            self.server.close()
