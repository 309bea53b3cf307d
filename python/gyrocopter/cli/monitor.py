"""Watch a flowgraph's ZMQ feed: live table of tags, vehicle and setpoints; --map.

Subscribes (pyzmq SUB) to one or more endpoints where a flowgraph publishes
messages with GNU Radio's zeromq.pub_msg_sink (the replay, simulator and
B200mini examples, `gyrocopter replay --zmq`): each ZMQ frame is one
serialized PMT dict, or one JSON object with the same keys (a JSON
publication for clients without GNU Radio). Pulses, estimates, setpoints,
poses and windows are told apart by their keys (docs/architecture.md
"Messages"). The table is redrawn every --interval seconds; --map opens a
live matplotlib map (vehicle path, pulses, estimates with 2-sigma ellipses),
--save-map writes it as PNG (works without a display). Stops on Ctrl-C or
after --duration seconds, whatever arrives.

Frames are untrusted (anyone who can reach the endpoint can send them): a
frame longer than MAX_FRAME_BYTES is skipped before decoding, PMT frames are
decoded by pmtwire (bounded, pure Python; GNU Radio's own decoder crashes or
allocates gigabytes on hostile bytes), JSON by the json module, and every
message is checked against its schema (core.messages) before it is used.
Bad frames are counted per reason (oversize, undecodable, invalid, tag_cap)
and skipped. ZMQ itself drops a connection that sends a frame above
ZMQ_MAX_MSG_BYTES (so memory stays bounded) and would not reconnect after
that protocol error: the monitor reconnects it and counts it (links_dropped).

  gyrocopter monitor tcp://127.0.0.1:5555 --map
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import deque

from ..core.messages import (MessageError, validate_estimate, validate_pose, validate_pulse,
                             validate_setpoint, validate_window)
from ..pmtwire import MAX_FRAME_BYTES, FrameError, decode_dict

KINDS = ("pulse", "estimate", "setpoint", "pose", "window", "unknown")
BAD_FRAME_REASONS = ("oversize", "undecodable", "invalid", "tag_cap")
ZMQ_MAX_MSG_BYTES = 2 * MAX_FRAME_BYTES  # larger: ZMQ drops the connection (not counted)
ZMQ_RCV_HWM = 1000                       # frames queued at most (ZMQ drops beyond)
MAX_TAGS = 256                           # tags shown; a frame for a further tag is bad
MAX_FRAMES_PER_BATCH = 500               # then the clock is checked again: --duration holds
VALIDATORS = {"pulse": validate_pulse, "estimate": validate_estimate,
              "setpoint": validate_setpoint, "pose": validate_pose, "window": validate_window}


def classify(d):
    """Message kind from its keys (schemas in core/messages.py)."""
    keys = set(d)
    if {"mode", "yaw_rate", "target_tag"} <= keys:
        return "setpoint"
    if {"det_cov", "cov", "localized"} <= keys:
        return "estimate"
    if "diff_db" in keys:
        return "window"
    if {"rssi_db", "pose_valid", "tag"} <= keys:
        return "pulse"
    if {"time", "x", "y", "yaw"} <= keys:
        return "pose"
    return "unknown"


class MonitorState:
    """What the monitor has seen: per-tag pulses and estimate, vehicle path, setpoint."""

    def __init__(self, path_len=5000, pulses_len=5000, max_tags=MAX_TAGS):
        self.counts = {k: 0 for k in KINDS}
        self.bad_frames = 0
        self.bad_reasons = {k: 0 for k in BAD_FRAME_REASONS}
        self.links_dropped = 0   # connections ZMQ closed (e.g. a frame above ZMQ_MAX_MSG_BYTES)
        self.max_tags = int(max_tags)
        self.tags = {}                      # tag -> dict(pulses, last_pulse, estimate)
        self.pose = None
        self.path = deque(maxlen=path_len)  # (x, y)
        self.pulses = deque(maxlen=pulses_len)
        self.setpoint = None
        self.t_first = None
        self.t_last = None

    def _tag(self, k):
        return self.tags.setdefault(int(k), {"pulses": 0, "with_pose": 0, "last_pulse": None,
                                             "estimate": None})

    def ingest(self, frame, max_bytes=MAX_FRAME_BYTES):
        """One untrusted frame: decode, check, add. Returns its kind, or None if it was bad
        (counted in ``bad_frames`` and ``bad_reasons``)."""
        if len(frame) > max_bytes:
            return self._bad("oversize")
        try:
            d = decode(frame, max_bytes)
        except ValueError:
            return self._bad("undecodable")
        try:
            return self.add(d)
        except TagCapError:
            return self._bad("tag_cap")
        except (MessageError, TypeError, ValueError):
            return self._bad("invalid")

    def _bad(self, reason):
        self.bad_frames += 1
        self.bad_reasons[reason] += 1
        return None

    def add(self, d):
        """Add one decoded message; MessageError (nothing changed) unless it follows the
        schema of its kind."""
        kind = classify(d)
        validator = VALIDATORS.get(kind)
        if validator is not None:
            validator(d)
        if kind in ("pulse", "estimate") and d["tag"] < 0:
            raise MessageError(f"{kind}: key 'tag' must be >= 0, got {d['tag']!r}")
        if kind in ("pulse", "estimate") and int(d["tag"]) not in self.tags \
                and len(self.tags) >= self.max_tags:
            raise TagCapError(f"tag {d['tag']}: already {len(self.tags)} tags shown (max {self.max_tags})")
        self.counts[kind] += 1
        t = d.get("time")
        if isinstance(t, (int, float)) and math.isfinite(t):
            self.t_first = t if self.t_first is None else min(self.t_first, t)
            self.t_last = t if self.t_last is None else max(self.t_last, t)
        if kind == "pulse":
            row = self._tag(d["tag"])
            row["pulses"] += 1
            row["last_pulse"] = d
            if d.get("pose_valid"):
                row["with_pose"] += 1
                self.pulses.append((d["tag"], d["x"], d["y"]))
        elif kind == "estimate":
            self._tag(d["tag"])["estimate"] = d
        elif kind == "setpoint":
            self.setpoint = d
        elif kind == "pose":
            self.pose = d
            self.path.append((d["x"], d["y"]))
        return kind

    def table(self):
        lines = [f"messages: " + ", ".join(f"{k} {v}" for k, v in self.counts.items() if v)
                 + (f", bad frames {self.bad_frames} ("
                    + ", ".join(f"{k} {v}" for k, v in self.bad_reasons.items() if v) + ")"
                    if self.bad_frames else "")]
        if self.pose is not None:
            p = self.pose
            lines.append(f"vehicle t={p['time']:.1f} s  x={p['x']:.1f} y={p['y']:.1f} "
                         f"z={p['z']:.1f} m  heading={math.degrees(p['yaw']) % 360:.0f} deg")
        if self.setpoint is not None:
            s = self.setpoint
            lines.append(f"setpoint {s['mode']} target={s['target_tag']} v=({s['vx']:.1f}, "
                         f"{s['vy']:.1f}, {s['vz']:.1f}) m/s yaw_rate="
                         f"{math.degrees(s['yaw_rate']):.0f} deg/s")
        lines.append(f"{'tag':>3} {'pulses':>6} {'w/pose':>6} {'RSSI dB':>8} {'SNR dB':>6} "
                     f"{'x (m)':>8} {'y (m)':>8} {'sqrt det':>9} {'updates':>7} localized")
        for k in sorted(self.tags):
            r = self.tags[k]
            lp, e = r["last_pulse"], r["estimate"]
            rssi = f"{lp['rssi_db']:8.1f} {lp['snr_db']:6.1f}" if lp else f"{'-':>8} {'-':>6}"
            if e:
                est = (f"{e['x']:8.1f} {e['y']:8.1f} {math.sqrt(max(e['det_cov'], 0)):9.1f} "
                       f"{e['n_updates']:7d} {'yes' if e['localized'] else 'no'}")
            else:
                est = f"{'-':>8} {'-':>8} {'-':>9} {'-':>7} -"
            lines.append(f"{k:3d} {r['pulses']:6d} {r['with_pose']:6d} {rssi} {est}")
        return "\n".join(lines)

    def to_dict(self):
        return {"counts": dict(self.counts), "bad_frames": self.bad_frames,
                "bad_frame_reasons": dict(self.bad_reasons), "links_dropped": self.links_dropped,
                "time_span": [self.t_first, self.t_last], "pose": self.pose,
                "setpoint": self.setpoint,
                "tags": {str(k): {"pulses": r["pulses"], "pulses_with_pose": r["with_pose"],
                                  "estimate": r["estimate"]} for k, r in sorted(self.tags.items())}}


class TagCapError(MessageError):
    """A message for one tag too many."""


def _refuse_constant(name):
    raise FrameError(f"JSON constant {name} is not a finite number")


def decode(frame, max_bytes=MAX_FRAME_BYTES):
    """One ZMQ frame -> dict: a JSON object (first byte '{'; a serialized PMT dict starts
    with 0x09) or a serialized PMT dict (pmtwire, bounded). ValueError (FrameError) if it is
    neither, or too long."""
    if len(frame) > max_bytes:
        raise FrameError(f"frame of {len(frame)} bytes exceeds the {max_bytes}-byte limit")
    if bytes(frame[:1]) == b"{":
        try:
            d = json.loads(bytes(frame).decode("utf-8"), parse_constant=_refuse_constant)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise FrameError(f"not a JSON object ({exc.__class__.__name__})") from None
        if not isinstance(d, dict):
            raise FrameError(f"the JSON frame is a {type(d).__name__}, not an object")
        return d
    return decode_dict(frame, max_bytes)


class LiveMap:
    """matplotlib map of a MonitorState, redrawn on update()."""

    def __init__(self, interactive):
        import matplotlib
        if not interactive:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.plt = plt
        self.interactive = interactive
        if interactive:
            plt.ion()
        self.fig, self.ax = plt.subplots(figsize=(7, 7))

    def update(self, state):
        import numpy as np

        from ..export import covariance_ellipse
        ax = self.ax
        ax.clear()
        colors = self.plt.rcParams["axes.prop_cycle"].by_key()["color"]
        if state.path:
            xy = np.array(state.path)
            ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=0.8, label="vehicle")
            ax.plot(xy[-1, 0], xy[-1, 1], "k^", ms=8)
        if state.pulses:
            p = np.array(state.pulses, dtype=float)
            ax.scatter(p[:, 1], p[:, 2], s=4, c=[colors[int(t) % len(colors)] for t in p[:, 0]],
                       alpha=0.5)
        for k, r in sorted(state.tags.items()):
            e = r["estimate"]
            if e is None:
                continue
            c = colors[k % len(colors)]
            ell = covariance_ellipse(e["cov"])
            ell = np.hstack([ell, ell[:, :1]])            # closed outline
            ax.plot(e["x"] + ell[0], e["y"] + ell[1], color=c, lw=2 if e["localized"] else 1)
            ax.plot(e["x"], e["y"], "o", color=c, label=f"tag {k}"
                    + (" localized" if e["localized"] else ""))
        if state.path or state.pulses or any(r["estimate"] for r in state.tags.values()):
            # (an equal aspect on empty axes makes matplotlib fail on NaN limits)
            ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        t = "" if state.t_last is None else f" t = {state.t_last:.1f} s"
        ax.set_title(f"gyrocopter monitor{t}")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
        if self.interactive:
            self.plt.pause(0.001)

    def save(self, path):
        self.fig.savefig(path, dpi=100)


def add_arguments(p):
    p.add_argument("endpoints", nargs="+", metavar="ENDPOINT",
                   help="ZMQ endpoint(s) a zeromq.pub_msg_sink publishes on, "
                        "e.g. tcp://127.0.0.1:5555")
    p.add_argument("--map", action="store_true", help="live matplotlib map (needs a display)")
    p.add_argument("--save-map", metavar="PNG",
                   help="write the map to this PNG at every refresh (no display needed)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--interval", type=float, default=1.0, metavar="S",
                   help="table / map refresh period (s, default 1)")
    p.add_argument("--quiet", action="store_true", help="no table while running (only at the end)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --save-map file")
    p.add_argument("--json", action="store_true",
                   help="print the final state as one JSON object on the last line")


def run(args) -> int:
    import zmq

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    if not args.interval > 0:
        raise ValueError(f"--interval must be > 0 s, got {args.interval}")
    if args.save_map and os.path.exists(args.save_map) and not args.force:
        raise FileExistsError(f"{args.save_map} exists; refusing to overwrite it (use --force)")
    interactive = bool(args.map)
    if interactive and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
                            or sys.platform == "darwin" or os.name == "nt"):
        raise ValueError("--map needs a display (none found: DISPLAY unset); use --save-map PNG")
    live_map = LiveMap(interactive) if (args.map or args.save_map) else None

    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.SUBSCRIBE, b"")
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.MAXMSGSIZE, ZMQ_MAX_MSG_BYTES)  # bounded memory per frame
    sock.setsockopt(zmq.RCVHWM, ZMQ_RCV_HWM)
    for ep in args.endpoints:
        try:
            sock.connect(ep)
        except zmq.ZMQError as exc:
            sock.close()
            raise ValueError(f"cannot connect to {ep}: {exc}") from None
    state = MonitorState()
    tty = sys.stdout.isatty()
    print(f"monitor: subscribed to {', '.join(args.endpoints)}", file=sys.stderr)
    t0 = time.monotonic()
    end = None if args.duration is None else t0 + args.duration
    next_draw = t0 + args.interval
    # ZMQ closes a link whose peer sent a frame above MAXMSGSIZE and does not reconnect it
    links = sock.get_monitor_socket(zmq.EVENT_DISCONNECTED)
    poller = zmq.Poller()
    poller.register(sock, zmq.POLLIN)
    poller.register(links, zmq.POLLIN)
    warned = 0
    try:
        while end is None or time.monotonic() < end:
            wait_ms = 100 if end is None else max(0, min(100, int((end - time.monotonic()) * 1e3)))
            for s, _ in poller.poll(timeout=wait_ms):
                if s is links:
                    _reconnect(sock, links, args.endpoints, state)
                    continue
                # a bounded batch, so a flood of frames cannot keep --duration from ending it
                for _ in range(MAX_FRAMES_PER_BATCH):
                    try:
                        frame = s.recv(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    if state.ingest(frame) is None and warned < 10:
                        warned += 1
                        print(f"monitor: skipped a bad frame ({len(frame)} bytes; "
                              f"{state.bad_frames} so far)", file=sys.stderr)
            now = time.monotonic()
            if now >= next_draw:
                next_draw = now + args.interval
                if not args.quiet:
                    if tty:
                        sys.stdout.write("\x1b[H\x1b[2J")
                    print(state.table(), flush=True)
                    if not tty:
                        print(flush=True)
                if live_map is not None:
                    live_map.update(state)
                    if args.save_map:
                        live_map.save(args.save_map)
    except KeyboardInterrupt:
        pass
    finally:
        sock.disable_monitor()
        links.close()
        sock.close()
    if live_map is not None:
        live_map.update(state)
        if args.save_map:
            live_map.save(args.save_map)
    print(state.table())
    if args.json:
        print(json.dumps(_plain(state.to_dict())))
    return 0


def _reconnect(sock, links, endpoints, state):
    """Reconnect the endpoints whose link ZMQ dropped (monitor events on ``links``)."""
    import zmq
    from zmq.utils.monitor import recv_monitor_message
    while links.poll(0):
        try:
            event = recv_monitor_message(links, zmq.NOBLOCK)
        except zmq.Again:
            return
        ep = event.get("endpoint", b"")
        ep = ep.decode(errors="replace") if isinstance(ep, bytes) else str(ep)
        if ep not in endpoints:
            continue
        state.links_dropped += 1
        print(f"monitor: {ep} dropped the link (a frame above {ZMQ_MAX_MSG_BYTES} bytes?); "
              "reconnecting", file=sys.stderr)
        try:
            sock.disconnect(ep)
        except zmq.ZMQError:
            pass
        sock.connect(ep)


def _plain(v):
    import numpy as np
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
