"""Fly from a site file: the pre-flight check (--check), or the live flowgraph.

    gyrocopter fly SITE.yaml --check                 # radio + autopilot + site: pass / warn / fail
    gyrocopter fly SITE.yaml --check --radio sim     # a simulated radio (the project's RF simulator)
    gyrocopter fly SITE.yaml                         # gyrocopter_b200mini.grc with the site's options

SITE is a site file (docs/site.md) or a bundled name (`example`). The check
scans the tags' channels for a few seconds (noise floor and interference
per channel, with a picture), reads the autopilot's heartbeat, mode, GPS
fix, battery and the parameters docs/field.md requires (PARAM_REQUEST_READ),
and compares the site with the autopilot's fence and home. It prints one
line per item and the verdict, writes check.json, check.txt and scan.png to
the output folder, and exits 0 on pass or warn, 1 on fail. It never
commands the vehicle. Without --check, the check runs first into the
flight's folder (which is the flight record, docs/field.md "The flight
record"): a failing check stops there (exit 1); otherwise the flowgraph is
compiled (grcc) into the folder and run with the site's options until
Ctrl-C, its flight_record block copying check.json into the record.
--check-file uses an earlier check instead, --skip-check none (the record
says so); --dry-run runs no check.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

from . import options
from ..core.polygon import format_polygons_enu

EXIT_CHECK_FAILED = 1
SIM_PULSE_DBM = -95.0          # a collar on the bench, a few metres away
RADIO_CHOICES = "uhd, sim or sigmf:PATH"


def add_arguments(parser):
    parser.add_argument("site", metavar="SITE", help="site file (docs/site.md) or a bundled name "
                                                     "(example)")
    parser.add_argument("--check", action="store_true",
                        help="run the pre-flight check instead of the flowgraph")
    parser.add_argument("--radio", default="uhd", type=radio_source,
                        help=f"radio for the check: {RADIO_CHOICES} (default uhd: the B200mini)")
    parser.add_argument("--link", type=options.mavlink_connection, default=None,
                        help="MAVLink connection for the check (default: the site's "
                             "mavlink.telemetry_link)")
    parser.add_argument("--scan-seconds", type=options.number(0.5, 20.0), default=2.0,
                        help="length of the channel scan (s, default 2)")
    parser.add_argument("--heartbeat-wait", type=options.number(0.5, 60.0), default=5.0,
                        help="how long to wait for the autopilot's heartbeat (s, default 5)")
    parser.add_argument("--sim-cw-hz", type=options.number(30e6, 6e9), default=None,
                        help="--radio sim: add a CW carrier at this frequency (Hz)")
    parser.add_argument("--sim-cw-dbm", type=options.number(-200.0, 0.0), default=-110.0,
                        help="--radio sim: its power at the antenna port (dBm, default -110)")
    parser.add_argument("--seed", type=options.seed, default=0, help="--radio sim: noise seed")
    parser.add_argument("--allow-remote", action="store_true",
                        help="allow a MAVLink link beyond 127.0.0.1")
    parser.add_argument("--web-port", type=options.integer(1, 65535), default=8080,
                        help="the flight's operator page (docs/web_map.md): TCP port "
                             "(default 8080)")
    parser.add_argument("--web-bind", default="127.0.0.1", type=web_bind,
                        help="the page's address (default 127.0.0.1, this computer only; a "
                             "tablet needs the field network's address)")
    parser.add_argument("--web-token-file", type=web_token_file, default="",
                        help="the operator token's file (first line, >= 16 characters): turns "
                             "the page's actions on")
    parser.add_argument("--web-actions", action="store_true",
                        help="turn the page's actions on with a new token printed at start")
    options.add_output(parser, "out/check-<UTC time>/ (the check), out/fly-<UTC time>/ (a flight)")
    parser.add_argument("--force", action="store_true", help="write into an existing folder")
    parser.add_argument("--check-file", type=options.existing_file, default=None, metavar="JSON",
                        help="without --check: fly on this earlier check.json (of fly --check) "
                             "instead of running the check first")
    parser.add_argument("--skip-check", action="store_true",
                        help="without --check: fly without a pre-flight check (the flight "
                             "record says check: null)")
    parser.add_argument("--dry-run", action="store_true",
                        help="without --check: compile the flowgraph and print its command line, "
                             "do not run it")
    options.add_quiet_json(parser, "print the checklist as JSON (last line of stdout)")


def web_bind(text):
    import argparse
    if not text.strip() or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f"must be an address such as 127.0.0.1, got {text!r}")
    return text


def web_token_file(text):
    """argparse type: a readable token file (web/actions.py read_token's rule)."""
    import argparse
    from ..web.actions import read_token
    if text == "":
        return ""             # (argparse also parses the default: no file, no actions)
    try:
        read_token(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("token_file ", "", 1)) from None
    return os.path.abspath(text)


def radio_source(text):
    import argparse
    if text in ("uhd", "sim") or (text.startswith("sigmf:") and len(text) > 6):
        if text.startswith("sigmf:") and not os.path.exists(text[6:]):
            raise argparse.ArgumentTypeError(f"{text[6:]}: no such file")
        return text
    raise argparse.ArgumentTypeError(f"expected {RADIO_CHOICES}, got {text!r}")


def resolve_site(text):
    from ..core.paths import data_path
    if os.path.exists(text):
        return text
    bundled = data_path("sites", f"{options.safe_name(text)}.yaml")
    if os.path.exists(bundled):
        return bundled
    raise ValueError(f"{text}: no such site file (bundled: example)")


# -- the radio ---------------------------------------------------------------------
def sim_scenario(site, cw_hz=None, cw_dbm=-110.0):
    """The site as an RF-simulator scenario (tags at the origin: only the channels matter)."""
    from ..core.scenario import scenario_from_dict
    xmin, xmax, ymin, ymax = site.area
    data = {"name": site.name, "area": {"xmin": xmin, "xmax": xmax, "ymin": ymin, "ymax": ymax},
            "origin": {"lat_deg": site.origin[0], "lon_deg": site.origin[1],
                       "alt_m": site.origin[2]},
            "tags": [{"freq_hz": t.freq_hz, "x": 0.0, "y": 0.0, "name": t.name,
                      "pulse_width_s": t.pulse_width_s, "period_s": t.period_s}
                     for t in site.tags],
            "receiver": {"samp_rate": site.radio["samp_rate"],
                         "center_freq": site.radio["center_freq_hz"]}}
    if cw_hz is not None:
        data["impairments"] = {"cw_interferer": {"freq_hz": cw_hz, "power_dbm": cw_dbm}}
    return scenario_from_dict(data, source=f"{site.source} (simulated radio)")


def capture_sim(site, seconds, cw_hz=None, cw_dbm=-110.0, seed=0):
    """``seconds`` of the simulated radio: each tag's pulses at SIM_PULSE_DBM, noise, the CW."""
    import numpy as np
    from ..sim.iq_level import IQSynthesizer
    scenario = sim_scenario(site, cw_hz, cw_dbm)
    synth = IQSynthesizer(scenario, rng=seed)
    rng = np.random.default_rng(seed + 1)
    for t in site.tags:
        first = rng.uniform(0.0, t.period_s)
        times = np.arange(first, seconds, t.period_s)
        synth.add_pulses(times, np.full(times.size, SIM_PULSE_DBM), t.pulse_width_s, t.freq_hz)
    n = int(round(seconds * site.radio["samp_rate"]))
    return synth.render(0, n), site.radio["samp_rate"], site.radio["center_freq_hz"], "simulated radio"


def capture_sigmf(path, seconds):
    from ..recordings.sigmf_io import read_sigmf_meta, read_sigmf_samples
    meta = read_sigmf_meta(path)
    rate = float(meta["global"]["core:sample_rate"])
    centre = float(meta["captures"][0]["core:frequency"])
    iq = read_sigmf_samples(path, 0, int(round(seconds * rate)))
    return iq, rate, centre, f"SigMF {os.path.basename(path)}"


def capture_uhd(site, seconds):
    """``seconds`` from the B200mini at the site's rate, centre, gain and port (GNU Radio)."""
    from gnuradio import blocks, gr, uhd
    import numpy as np
    rate, centre = site.radio["samp_rate"], site.radio["center_freq_hz"]
    top = gr.top_block("pre-flight scan")
    src = uhd.usrp_source("type=b200", uhd.stream_args(cpu_format="fc32", channels=[0]))
    src.set_samp_rate(rate)
    src.set_center_freq(centre, 0)
    src.set_gain(site.radio["gain_db"], 0)
    src.set_antenna(site.radio["antenna"], 0)
    n = int(round(seconds * rate))
    head = blocks.head(gr.sizeof_gr_complex, n)
    sink = blocks.vector_sink_c()
    top.connect(src, head, sink)
    top.run()
    return np.asarray(sink.data(), dtype=np.complex64), rate, centre, "B200mini"


def capture(args, site):
    """(radio observation, scan) for the check; a radio that fails is a failed item."""
    from ..analysis.channel_scan import scan_channels
    seconds = args.scan_seconds
    try:
        if args.radio == "sim":
            iq, rate, centre, source = capture_sim(site, seconds, args.sim_cw_hz, args.sim_cw_dbm,
                                                   args.seed)
        elif args.radio.startswith("sigmf:"):
            iq, rate, centre, source = capture_sigmf(args.radio[6:], seconds)
        else:
            iq, rate, centre, source = capture_uhd(site, seconds)
    except (RuntimeError, OSError, ImportError, ValueError, KeyError) as exc:
        return {"error": f"radio ({args.radio}): {options.one_line(exc)}"}, None
    radio = {"source": source, "samples": int(len(iq)), "seconds": seconds, "samp_rate": rate}
    if len(iq) < 8 * 1024:
        radio["error"] = f"{source}: only {len(iq)} samples"
        return radio, None
    scan = scan_channels(iq, rate, centre, site.tag_freqs, site.tag_names)
    return radio, scan


# -- the check --------------------------------------------------------------------
def write_atomically(path, text):
    from ..core.files import write_text_atomic   # all or nothing, the write error named
    write_text_atomic(path, text)


def prepare_output(args, command):
    from ..core.files import refuse_overwrite
    out = args.output or options.default_output_dir(command)
    if os.path.isdir(out) and os.listdir(out):
        refuse_overwrite(out, args.force, allow="--force", what="a non-empty folder")
    os.makedirs(out, exist_ok=True)
    return out


def run_check(args, site, out=None):
    """The pre-flight check into ``out`` (default: a new check folder); returns
    (exit status, check.json's path)."""
    from ..analysis.channel_scan import plot_scan
    from ..analysis.preflight import checklist, format_checklist
    from ..mavlink.params import requirements
    from ..mavlink.preflight import read_autopilot
    started = time.monotonic()
    out = out or prepare_output(args, "check")
    radio, scan = capture(args, site)
    names = [r.name for r in requirements(site.mavlink["autopilot"])]
    obs = read_autopilot(args.link or site.mavlink["telemetry_link"], names,
                         target_system=site.mavlink["target_system"],
                         autopilot=site.mavlink["autopilot"], timeout_s=args.heartbeat_wait,
                         allow_remote=args.allow_remote,
                         signing_key_file=site.mavlink["signing_key_file"])
    result = checklist(site, radio, scan, obs)
    result["site"] = site.name
    result["site_file"] = site.source
    result["utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    result["seconds"] = round(time.monotonic() - started, 2)
    files = []
    if scan is not None:
        png = os.path.join(out, "scan.png")
        plot_scan(scan, png + ".tmp.png", title=f"{site.name}: pre-flight scan ({radio['source']})")
        os.replace(png + ".tmp.png", png)
        files.append(png)
        result["scan"] = {k: v for k, v in scan.items() if k not in ("spectrum_db", "freqs_hz")}
    text = format_checklist(result)
    write_atomically(os.path.join(out, "check.txt"), text + "\n")
    write_atomically(os.path.join(out, "check.json"), json.dumps(result, indent=1) + "\n")
    files += [os.path.join(out, "check.txt"), os.path.join(out, "check.json")]
    result["files"] = files
    print(text)
    print("wrote " + ", ".join(files))
    if args.json:
        print(json.dumps(result))
    return (EXIT_CHECK_FAILED if result["status"] == "fail" else 0), files[-1]


# -- the flight -------------------------------------------------------------------
def flowgraph_options(site, record_base, web=None, check_file=""):
    """The site as gyrocopter_b200mini.py's options (its GRC Parameter blocks), each
    ``--name=value`` so a negative latitude or an empty value stays one argument;
    ``web``: the operator page's {bind, port, token_file, actions} (fly's --web-*);
    ``check_file``: the pre-flight check's check.json for the flight record."""
    r, m, p = site.radio, site.mavlink, site.planner
    values = {
        "samp-rate": f"{r['samp_rate']:g}", "center-freq": f"{r['center_freq_hz']:.1f}",
        "carriers": ",".join(f"{f:.1f}" for f in site.tag_freqs),
        "gain-db": f"{r['gain_db']:g}", "antenna": r["antenna"],
        "mount-offset-deg": f"{r['mount_offset_deg']:g}",
        "rssi-offset-db": f"{r['rssi_offset_db']:g}",
        "telemetry-link": m["telemetry_link"], "command-link": m["command_link"],
        "enable-commander": "1" if m["enable_commander"] else "0",
        "autopilot": m["autopilot"], "area-enu": ",".join(f"{v:.3f}" for v in site.area),
        "area-polygon-enu": format_polygons_enu([site.area_polygon]),
        "no-fly-enu": format_polygons_enu(site.no_fly),
        "origin-lla": ",".join(f"{v:.7f}" for v in site.origin),
        "speed": f"{p['speed']:g}", "yaw-rate-deg": f"{p['yaw_rate_deg']:g}",
        "altitude": f"{site.altitude_m:g}", "signing-key-file": m["signing_key_file"],
        "record-to": record_base, "flight-time-s": f"{p['flight_time_s']:g}",
        "check-file": check_file, "guided-limits": guided_limits_option(site)}
    web = web or {}
    values.update({"web-bind": web.get("bind", "127.0.0.1"), "web-port": str(web.get("port", 8080)),
                   "web-token-file": web.get("token_file", ""),
                   "web-actions": "1" if web.get("actions") else "0"})
    return [f"--{k}={v}" for k, v in values.items()]


def guided_limits_option(site):
    """The site's ``limits`` as the commander's ArduPilot DO_GUIDED_LIMITS
    ("timeout_s,alt_min_m,alt_max_m,horiz_max_m", horiz "auto" = from the area at the
    hand-over; docs/field.md "Autopilot backstops"); "" for PX4, which has no such command."""
    if site.mavlink["autopilot"] != "ardupilot":
        return ""
    lim = site.limits
    horiz = "auto" if lim["horiz_max_m"] is None else f"{lim['horiz_max_m']:g}"
    return f"{lim['timeout_s']:g},{lim['alt_min_m']:g},{lim['alt_max_m']:g},{horiz}"


def installed_flowgraph():
    """gyrocopter_b200mini.grc: the source tree's, else the installed example."""
    from ..core.paths import DATA_DIR
    # realpath: under GYRO_DEV the package is a symlink, and abspath would fold
    # its '..' textually into build/devpy/examples
    here = os.path.dirname(os.path.realpath(__file__))
    candidates = [os.path.join(here, *[os.pardir] * 3, "examples", "gyrocopter_b200mini.grc")]
    prefix = os.path.abspath(os.path.join(DATA_DIR, *[os.pardir] * 6))
    candidates.append(os.path.join(prefix, "share", "gr-gyrocopter", "examples",
                                   "gyrocopter_b200mini.grc"))
    for path in candidates:
        if os.path.isfile(path):
            return os.path.realpath(path)
    raise OSError(f"gyrocopter_b200mini.grc not found (looked in {', '.join(candidates)})")


def compile_flowgraph(grc, out):
    grcc = shutil.which("grcc")
    if grcc is None:
        raise OSError("grcc not found (Debian package gnuradio)")
    proc = subprocess.run([grcc, "-o", out, grc], capture_output=True, text=True, timeout=300)
    script = os.path.join(out, "gyrocopter_b200mini.py")
    if proc.returncode != 0 or not os.path.isfile(script):
        raise OSError(f"grcc {grc}: {options.one_line(proc.stderr or proc.stdout)}")
    return script


def preflight_for_flight(args, site, out):
    """The check a flight starts from: (exit status, check.json or ''). Runs it into
    the flight's folder unless --check-file (an earlier one, checked here so a bad
    file stops before the flowgraph), --skip-check or --dry-run."""
    from ..recordings.flight_record import read_check_file
    if args.check_file:
        result, _ = read_check_file(args.check_file)
        if result["status"] == "fail":
            print(f"{args.check_file}: the pre-flight check failed; not flying", flush=True)
            return EXIT_CHECK_FAILED, ""
        return 0, os.path.abspath(args.check_file)
    if args.skip_check or args.dry_run:
        if args.skip_check:
            print("WARNING: flying without a pre-flight check (--skip-check)", flush=True)
        return 0, ""
    rc, check_json = run_check(args, site, out)
    if rc != 0:
        print("the pre-flight check failed; not flying (fix the failing items, or "
              "--skip-check)", flush=True)
    return rc, check_json


def run_flight(args, site):
    out = prepare_output(args, "fly")
    rc, check_json = preflight_for_flight(args, site, out)
    if rc != 0:
        return rc
    script = compile_flowgraph(installed_flowgraph(), out)
    web = {"bind": args.web_bind, "port": args.web_port, "token_file": args.web_token_file,
           "actions": args.web_actions}
    argv = [sys.executable, "-u", script] + flowgraph_options(
        site, os.path.join(out, "recording"), web, check_json)
    print(f"site {site.name}: {len(site.tags)} tags, area {site.area[1] - site.area[0]:.0f} x "
          f"{site.area[3] - site.area[2]:.0f} m, commander "
          f"{'ENABLED' if site.mavlink['enable_commander'] else 'disabled'}; operator page "
          f"http://{args.web_bind}:{args.web_port}/ (actions "
          f"{'on' if args.web_actions or args.web_token_file else 'off'})", flush=True)
    if not args.dry_run:
        print("running " + " ".join(argv[2:3]) + " (Ctrl-C to stop)", flush=True)
    import shlex
    write_atomically(os.path.join(out, "command.txt"), shlex.join(argv) + "\n")
    if args.dry_run:
        print(shlex.join(argv))
        return 0
    return subprocess.call(argv)


def run(args) -> int:
    from ..core.site import load_site
    site = load_site(resolve_site(args.site))
    if args.check:
        return run_check(args, site)[0]
    return run_flight(args, site)
