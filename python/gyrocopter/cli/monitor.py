"""Watch a flowgraph's ZMQ feed: live table of tags, vehicle and setpoints; --map.

Subscribes (pyzmq SUB) to one or more endpoints where a flowgraph publishes
messages with GNU Radio's zeromq.pub_msg_sink (the replay, simulator and
B200mini examples, `gyrocopter replay --zmq`): each ZMQ frame is one
serialized PMT dict, or one JSON object with the same keys (a JSON
publication for clients without GNU Radio). Pulses, estimates, setpoints,
poses and windows are told apart by their keys (docs/architecture.md
"Messages", ``core.messages.classify``) and gathered in a
``monitor_state.MonitorState`` (shared with the QT panel). The table is
redrawn every --interval seconds; --map opens a live matplotlib map (vehicle
path, pulses, estimates with 2-sigma ellipses, drawn by ``analysis.maps``);
-o DIR writes it as DIR/monitor_map.png at every refresh (works without a
display) and the final state as DIR/monitor.json (docs/cli.md). Stops on Ctrl-C or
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
import os
import sys
import time

from ..core.jsonutil import to_jsonable
from . import options
from ..monitor_state import (BAD_FRAME_REASONS, MAX_TAGS, MonitorState, TagCapError,  # noqa: F401
                             decode)
from ..pmtwire import MAX_FRAME_BYTES

OUTPUT_FILES = ("monitor_map.png", "monitor.json")   # in -o DIR
ZMQ_MAX_MSG_BYTES = 2 * MAX_FRAME_BYTES  # larger: ZMQ drops the connection (not counted)
ZMQ_RCV_HWM = 1000                       # frames queued at most (ZMQ drops beyond)
MAX_FRAMES_PER_BATCH = 500               # then the clock is checked again: --duration holds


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
    p.add_argument("endpoints", nargs="+", metavar="ENDPOINT", type=options.zmq_endpoint,
                   help="ZMQ endpoint(s) a zeromq.pub_msg_sink publishes on, "
                        "e.g. tcp://127.0.0.1:5555")
    p.add_argument("--map", action="store_true", help="live matplotlib map (needs a display)")
    options.add_output(p, "none: nothing is written; DIR gets monitor_map.png at every "
                          "refresh, no display needed, and monitor.json at the end")
    p.add_argument("--duration", type=options.positive, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--interval", type=options.positive, default=1.0, metavar="S",
                   help="table / map refresh period (s, default 1)")
    p.add_argument("--force", action="store_true", help="overwrite the files in DIR")
    p.add_argument("--quiet", action="store_true",
                   help="no table while running (only at the end), no status on stderr")
    p.add_argument("--json", action="store_true",
                   help="print the final state as one JSON object on the last line")
    # live web map (docs/web_map.md): read-only page fed by what the monitor decodes
    p.add_argument("--web", action="store_true",
                   help="serve a live map and tag table to a browser (read-only, docs/web_map.md)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address the --web page listens on (default 127.0.0.1, this computer "
                        "only; 0.0.0.0 lets anyone on the network read the positions)")
    p.add_argument("--port", type=int, default=8080, help="--web TCP port (default 8080)")
    p.add_argument("--utc-offset", type=options.finite, default=0.0, metavar="S",
                   help="--web: flight UTC minus the feed's receiver time (s); 0 live, a "
                        "replay's recording start (UNIX s) so last heard is the flight's UTC")
    p.add_argument("--origin", metavar="LAT,LON[,ALT]", type=options.geodetic,
                   help="geodetic origin of the feed's ENU frame (deg, deg, m): the table "
                        "shows latitude/longitude, and --web needs it; with a negative "
                        "latitude write --origin=-35.47,138.47,150")


def run(args) -> int:
    import zmq

    from ..core.files import refuse_overwrite

    save_map = state_json = None
    if args.output:                    # nothing is written without -o (docs/cli.md)
        save_map, state_json = (os.path.join(args.output, f) for f in OUTPUT_FILES)
        for path in (save_map, state_json):
            refuse_overwrite(path, args.force, "--force", what="monitor output")
    interactive = bool(args.map)
    if interactive and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
                            or sys.platform == "darwin" or os.name == "nt"):
        raise ValueError("--map needs a display (none found: DISPLAY unset); use -o DIR for "
                         "a PNG map")
    if args.output:
        os.makedirs(args.output, exist_ok=True)
    live_map = LiveMap(interactive) if (args.map or save_map) else None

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
    state = MonitorState(origin=args.origin)
    web = None
    if getattr(args, "web", False):           # every message state.add records reaches the page
        from ..web import serve_monitor
        try:
            web = serve_monitor(state, args.origin, bind=args.bind, port=args.port,
                                utc_offset_s=args.utc_offset)
        except ValueError:
            sock.close()
            raise
        print(f"monitor: web map on {web.url}", file=sys.stderr)
    tty = sys.stdout.isatty()
    if not args.quiet:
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
                    if save_map:
                        live_map.save(save_map)
    except KeyboardInterrupt:
        pass
    finally:
        sock.disable_monitor()
        links.close()
        sock.close()
    if web is not None:
        web.close()
    if live_map is not None:
        live_map.update(state)
        if save_map:
            live_map.save(save_map)
    if state_json:
        with open(state_json, "w") as f:
            json.dump(to_jsonable(state.to_dict()), f, indent=1)
    print(state.table())
    if args.json:
        print(json.dumps(to_jsonable(state.to_dict())))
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
