"""Watch a flowgraph's ZMQ feed: live table of tags, vehicle and setpoints; --map.

Subscribes (pyzmq SUB) to one or more endpoints where a flowgraph publishes
messages with GNU Radio's zeromq.pub_msg_sink (the replay, simulator and
B200mini examples, `gyrocopter replay --zmq`): each ZMQ frame is one
serialized PMT dict, decoded with pmt.deserialize_str and pmtdict.from_pmt.
Pulses, estimates, setpoints, poses and windows are told apart by their keys
(docs/architecture.md "Messages"). The table is redrawn every --interval
seconds; --map opens a live matplotlib map (vehicle path, pulses, estimates
with 2-sigma ellipses), --save-map writes it as PNG (works without a
display). Stops on Ctrl-C or after --duration seconds.

  gyrocopter monitor tcp://127.0.0.1:5555 --map
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import deque

KINDS = ("pulse", "estimate", "setpoint", "pose", "window", "unknown")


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

    def __init__(self, path_len=5000, pulses_len=5000):
        self.counts = {k: 0 for k in KINDS}
        self.bad_frames = 0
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

    def add(self, d):
        kind = classify(d)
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
                 + (f", undecodable {self.bad_frames}" if self.bad_frames else "")]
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
                "time_span": [self.t_first, self.t_last], "pose": self.pose,
                "setpoint": self.setpoint,
                "tags": {str(k): {"pulses": r["pulses"], "pulses_with_pose": r["with_pose"],
                                  "estimate": r["estimate"]} for k, r in sorted(self.tags.items())}}


def decode(frame):
    """One ZMQ frame (serialized PMT dict) -> dict; ValueError if it is not one."""
    import pmt

    from ..pmtdict import from_pmt
    try:
        msg = pmt.deserialize_str(frame)
    except Exception as exc:  # noqa: BLE001  (pmt raises RuntimeError and others)
        raise ValueError(f"not a serialized PMT ({exc})") from None
    return from_pmt(msg)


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

    from ..core.jsonutil import to_jsonable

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
    next_draw = t0 + args.interval
    poller = zmq.Poller()
    poller.register(sock, zmq.POLLIN)
    try:
        while args.duration is None or time.monotonic() - t0 < args.duration:
            for s, _ in poller.poll(timeout=100):
                while True:
                    try:
                        frame = s.recv(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    try:
                        state.add(decode(frame))
                    except ValueError:
                        state.bad_frames += 1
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
        sock.close()
    if live_map is not None:
        live_map.update(state)
        if args.save_map:
            live_map.save(args.save_map)
    print(state.table())
    if args.json:
        print(json.dumps(to_jsonable(state.to_dict())))
    return 0
