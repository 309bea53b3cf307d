"""Watch a flowgraph's ZMQ feed: live table of tags, vehicle and setpoints; --map.

Subscribes (pyzmq SUB) to one or more endpoints where a flowgraph publishes
messages with GNU Radio's zeromq.pub_msg_sink (the replay, simulator and
B200mini examples, `gyrocopter replay --zmq`): each ZMQ frame is one
serialized PMT dict, decoded with pmt.deserialize_str and pmtdict.from_pmt.
Pulses, estimates, setpoints, poses and windows are told apart by their keys
(``core.messages.classify``) and gathered in a ``monitor_state.MonitorState``
(shared with the QT panel). The table is redrawn every --interval
seconds; --map opens a live matplotlib map (vehicle path, pulses, estimates
with 2-sigma ellipses, drawn by ``analysis.maps``), --save-map writes it as PNG (works without a
display). Stops on Ctrl-C or after --duration seconds.

  gyrocopter monitor tcp://127.0.0.1:5555 --map
"""
from __future__ import annotations

import json
import os
import sys
import time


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
        from ..analysis.maps import draw_feed
        t = "" if state.t_last is None else f" t = {state.t_last:.1f} s"
        draw_feed(self.ax, state.path, state.pulses,
                  {k: r["estimate"] for k, r in state.tags.items() if r["estimate"]},
                  title=f"gyrocopter monitor{t}")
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
    from ..monitor_state import MonitorState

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
