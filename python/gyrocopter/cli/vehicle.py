"""Run a simulated multirotor that speaks MAVLink over UDP (real time).

A kinematic vehicle (sim/vehicle.py) behind ArduCopter- or PX4-like MAVLink
(mavlink/simulated_vehicle.py): it follows SET_POSITION_TARGET_LOCAL_NED
velocity + yaw-rate setpoints in GUIDED / OFFBOARD from its own system or
the ground station only, validates every field, stops 3 s after setpoints
stop, and sends HEARTBEAT, ATTITUDE, LOCAL_POSITION_NED and
GLOBAL_POSITION_INT to every endpoint. An ``udpin`` endpoint answers every
peer that has sent it something (e.g. `mavlink_commander` on
udpout:127.0.0.1:14550); an ``udpout`` endpoint pushes telemetry to a
listener (e.g. `mavlink_telemetry` on udpin:127.0.0.1:14551). A scripted
pilot (``--pilot``) switches modes or drops heartbeats or the link. For a
rehearsal with a ground station it answers parameter requests, reports an
empty mission, refuses FTP cleanly and sends GPS and battery status;
answers ArduPilot's MAV_CMD_DO_GUIDED_LIMITS (``--refuse-guided-limits``: UNSUPPORTED, as
ArduCopter in GUIDED); ``--param``, ``--gps-fix``, ``--battery-pct`` and ``--no-heartbeat`` make
the pre-flight check fail on purpose (docs/site.md):

    gyrocopter vehicle --listen udpin:127.0.0.1:14550 --listen udpout:127.0.0.1:14551 \\
        --pilot 5:GUIDED --pilot 30:LOITER --pilot 40:heartbeat-loss:3

It writes no files (so it has no -o/--output; docs/cli.md).
"""
from __future__ import annotations

import json
import math
import signal
import sys

from . import options

DEFAULT_LISTEN = "udpin:127.0.0.1:14550"


def add_arguments(parser):
    parser.add_argument("--listen", action="append", metavar="CONN",
                        type=options.mavlink_connection,
                        help=f"pymavlink connection string to serve (repeatable; default "
                             f"{DEFAULT_LISTEN}; 127.0.0.1 only unless --allow-remote)")
    parser.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                        help="mode numbers and setpoint-loss behaviour to imitate")
    parser.add_argument("--x", type=options.finite, default=0.0, help="initial east position (m)")
    parser.add_argument("--y", type=options.finite, default=0.0, help="initial north position (m)")
    parser.add_argument("--z", type=options.finite, default=30.0, help="initial height (m, up)")
    parser.add_argument("--yaw-deg", type=options.number(-360.0, 360.0), default=0.0,
                        help="initial heading (deg clockwise from north)")
    parser.add_argument("--origin", type=options.geodetic, default="-34.44,148.72,450",
                        help="lat,lon,alt of the local origin (deg, deg, m); with a negative "
                             "latitude write --origin=-34.44,148.72,450")
    parser.add_argument("--mode", default="",
                        help="start mode (default LOITER / POSCTL; GUIDED / OFFBOARD to imitate "
                             "a vehicle already handed over)")
    parser.add_argument("--disarmed", action="store_true",
                        help="start disarmed (needs MAV_CMD_COMPONENT_ARM_DISARM)")
    parser.add_argument("--pilot", action="append", default=[], metavar="EVENT",
                        help="scripted pilot, repeatable: T:MODE (switch at T s), "
                             "T:heartbeat-loss:SECONDS, T:link-loss:SECONDS[:LINK+LINK]")
    parser.add_argument("--system-id", type=options.integer(1, 255), default=1, help="MAVLink system id (default 1)")
    parser.add_argument("--max-speed", type=options.number(0.0, 100.0, lo_open=True), default=15.0,
                        help="airframe horizontal speed limit (m/s)")
    parser.add_argument("--max-accel", type=options.number(0.0, 100.0, lo_open=True), default=4.0,
                        help="airframe acceleration limit (m/s^2)")
    parser.add_argument("--max-yaw-rate-deg", type=options.number(0.0, 2000.0, lo_open=True), default=200.0,
                        help="airframe yaw-rate limit (deg/s)")
    parser.add_argument("--signing-key-file", default="",
                        help="MAVLink 2 signing: file with the passphrase (unsigned frames refused)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="allow --listen beyond 127.0.0.1 (anyone who can reach it can "
                             "command the simulated vehicle)")
    parser.add_argument("--telemetry-hz", type=options.number(0.0, 200.0, lo_open=True), default=10.0,
                        help="ATTITUDE / LOCAL_POSITION_NED / GLOBAL_POSITION_INT rate (Hz)")
    parser.add_argument("--step-hz", type=options.number(1.0, 1000.0), default=50.0, help="model integration rate (Hz)")
    rehearsal = parser.add_argument_group(
        "rehearsal (docs/site.md): what the pre-flight check reads, and how to make it fail")
    rehearsal.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                           help="set an autopilot parameter the vehicle reports (repeatable; "
                                "e.g. GUID_TIMEOUT=10 to fail the check)")
    rehearsal.add_argument("--gps-fix", type=options.integer(0, 8), default=3,
                           help="GPS_RAW_INT fix type (default 3: 3D; 0 or 1: no fix)")
    rehearsal.add_argument("--battery-pct", type=options.number(0.0, 100.0), default=100.0,
                           help="battery level in SYS_STATUS (%%, default 100)")
    rehearsal.add_argument("--no-heartbeat", action="store_true",
                           help="send no HEARTBEAT at all (an autopilot that is not there)")
    rehearsal.add_argument("--refuse-guided-limits", action="store_true",
                           help="answer MAV_CMD_DO_GUIDED_LIMITS with UNSUPPORTED, as ArduCopter "
                                "does in GUIDED outside a mission (default: accept them)")
    parser.add_argument("--duration", type=options.positive, default=None,
                        help="stop after this many wall-clock seconds (default: until Ctrl-C)")
    options.add_quiet_json(
        parser, "print a JSON summary (final pose, message counts) as the last line")


def run(args) -> int:
    from ..mavlink.simulated_vehicle import MavlinkVehicle, PilotEvent
    listen = args.listen or [DEFAULT_LISTEN]
    try:
        pilot = [PilotEvent.parse(p) for p in args.pilot]
    except ValueError as exc:
        raise ValueError(f"--pilot: {exc}") from None
    from ..mavlink.params import parse_assignment
    params = dict(parse_assignment(p) for p in args.param)
    quiet = getattr(args, "quiet", False)
    try:
        vehicle = MavlinkVehicle(
            connections=listen, autopilot=args.autopilot, x=args.x, y=args.y, z=args.z,
            yaw=math.radians(args.yaw_deg), armed=not args.disarmed, mode=args.mode,
            origin=args.origin, step_hz=args.step_hz, telemetry_hz=args.telemetry_hz,
            system_id=args.system_id, max_speed=args.max_speed, max_accel=args.max_accel,
            max_yaw_rate_deg=args.max_yaw_rate_deg, pilot=pilot,
            allow_remote=args.allow_remote, signing_key_file=args.signing_key_file,
            params=params, gps_fix=args.gps_fix, battery_pct=args.battery_pct,
            heartbeat=not args.no_heartbeat, refuse_guided_limits=args.refuse_guided_limits,
            log=(lambda level, text: None) if quiet else
                (lambda level, text: print(f"vehicle: {text}", file=sys.stderr, flush=True)))
        vehicle.open()                 # a port in use fails here, before "serving"
    except OSError as exc:             # a port in use, an address not on this computer
        raise ValueError(f"--listen {' '.join(listen)}: cannot open: "
                         f"{exc.strerror or exc}") from None
    if not quiet:
        print(f"vehicle ({args.autopilot}, system {args.system_id}, {vehicle.mode}) serving "
              f"{', '.join(listen)}", file=sys.stderr, flush=True)
    # SIGTERM (how tests and service managers stop it) ends the loop cleanly
    signal.signal(signal.SIGTERM, lambda *_: vehicle.stop())
    try:
        vehicle.run(duration_s=args.duration)
    except KeyboardInterrupt:
        vehicle.close()
    summary = vehicle.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        pose = summary["pose"]
        print(f"final pose x={pose['x']:.1f} y={pose['y']:.1f} z={pose['z']:.1f} m, "
              f"{vehicle.stats['setpoints']} setpoints, {vehicle.stats['strangers']} from "
              f"strangers ignored, mode {vehicle.mode}")
    return 0
