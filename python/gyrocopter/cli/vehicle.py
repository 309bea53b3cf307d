"""Run a simulated multirotor that speaks MAVLink over UDP (real time).

A kinematic vehicle (sim/vehicle.py) behind ArduCopter- or PX4-like MAVLink:
it follows SET_POSITION_TARGET_LOCAL_NED velocity + yaw-rate setpoints in
GUIDED / OFFBOARD and sends HEARTBEAT, ATTITUDE, LOCAL_POSITION_NED and
GLOBAL_POSITION_INT to every endpoint. An ``udpin`` endpoint answers every
peer that has sent it something (e.g. `mavlink_commander` on
udpout:127.0.0.1:14550); an ``udpout`` endpoint pushes telemetry to a
listener (e.g. `mavlink_telemetry` on udpin:127.0.0.1:14551):

    gyrocopter vehicle --listen udpin:127.0.0.1:14550 --listen udpout:127.0.0.1:14551

It writes no files (so it has no -o/--output; docs/cli.md).
"""
from __future__ import annotations

import json
import signal
import sys

from . import options


def add_arguments(parser):
    parser.add_argument("--listen", action="append", metavar="CONN",
                        type=options.mavlink_connection,
                        help="pymavlink connection string to serve (repeatable; "
                             "default udpin:127.0.0.1:14550)")
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                        help="mode numbers and setpoint-loss behaviour to imitate")
    parser.add_argument("--x", type=options.finite, default=0.0,
                        help="initial east position (m)")
    parser.add_argument("--y", type=options.finite, default=0.0,
                        help="initial north position (m)")
    parser.add_argument("--z", type=options.finite, default=30.0, help="initial height (m, up)")
    parser.add_argument("--yaw-deg", type=options.number(-360.0, 360.0), default=0.0,
                        help="initial heading (deg clockwise from north)")
    parser.add_argument("--origin", type=options.geodetic, default="-34.44,148.72,450",
                        help="lat,lon,alt of the local origin (deg, deg, m); with a negative "
                             "latitude write --origin=-34.44,148.72,450")
    parser.add_argument("--disarmed", action="store_true",
                        help="start disarmed (needs MAV_CMD_COMPONENT_ARM_DISARM)")
    parser.add_argument("--telemetry-hz", type=options.number(0.0, 200.0, lo_open=True),
                        default=10.0,
                        help="ATTITUDE / LOCAL_POSITION_NED / GLOBAL_POSITION_INT rate (Hz)")
    parser.add_argument("--step-hz", type=options.number(1.0, 1000.0), default=50.0,
                        help="model integration rate (Hz)")
    parser.add_argument("--duration", type=options.positive, default=None,
                        help="stop after this many wall-clock seconds (default: until Ctrl-C)")
    options.add_quiet_json(
        parser, "print a JSON summary (final pose, message counts) as the last line")


def run(args) -> int:
    from ..mavlink.simulated_vehicle import MavlinkVehicle
    import math
    listen = args.listen or ["udpin:127.0.0.1:14550"]
    try:
        vehicle = MavlinkVehicle(connections=listen,
                                 autopilot=args.autopilot, x=args.x, y=args.y, z=args.z,
                                 yaw=math.radians(args.yaw_deg), armed=not args.disarmed,
                                 origin=args.origin, step_hz=args.step_hz,
                                 telemetry_hz=args.telemetry_hz)
    except OSError as exc:             # a port in use, an address not on this computer
        raise ValueError(f"--listen {' '.join(listen)}: cannot open: "
                         f"{exc.strerror or exc}") from None
    if not args.quiet:
        print(f"vehicle ({args.autopilot}) serving {', '.join(listen)}",
              file=sys.stderr, flush=True)
    # SIGTERM (how tests and service managers stop it) ends the loop cleanly
    signal.signal(signal.SIGTERM, lambda *_: vehicle.stop())
    try:
        vehicle.run(duration_s=args.duration)
    except KeyboardInterrupt:
        vehicle.close()
    pose = vehicle.model.pose()
    summary = {"pose": {k: float(v) for k, v in pose.items()}, "stats": vehicle.stats,
               "custom_mode": vehicle.custom_mode, "armed": vehicle.armed}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"final pose x={pose['x']:.1f} y={pose['y']:.1f} z={pose['z']:.1f} m, "
              f"{vehicle.stats['setpoints']} setpoints followed")
    return 0
