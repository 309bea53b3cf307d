"""Option types and output folders shared by every `gyrocopter` subcommand.

Every number from the command line is checked where it enters (finite, in
range) by an argparse ``type`` below, so a bad value fails before any work
with one line that names the option, e.g.::

    gyrocopter simulate: error: argument --duration: must be a finite number > 0, got 'inf'

Output folders follow one rule (docs/cli.md "Where outputs go"):
``-o/--output DIR`` is always a folder; without it, a command that makes
new data writes to ``out/<command>-<UTC time>/`` under the working folder
(``default_output_dir``) and a command that reads a recording writes to
``<recording folder>/<command>/`` (``beside_recording``). No default path
holds user data (scenario or tag names), so nothing can point outside.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
import time

OUT_ROOT = "out"
UTC_STAMP = "%Y%m%dT%H%M%SZ"


# -- numbers -------------------------------------------------------------------
def _fmt(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


def _describe(lo, hi, lo_open, hi_open):
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_fmt(hi)}"
    return ""


def _in_range(v, lo, hi, lo_open, hi_open):
    if lo is not None and (v < lo or (lo_open and v == lo)):
        return False
    if hi is not None and (v > hi or (hi_open and v == hi)):
        return False
    return True


def number(lo=None, hi=None, lo_open=False, hi_open=False):
    """argparse type: a finite float, optionally in a range (argparse names the option)."""
    what = " ".join(w for w in ("a finite number", _describe(lo, hi, lo_open, hi_open)) if w)

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or not _in_range(v, lo, hi, lo_open, hi_open):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v
    parse.__name__ = "number"
    return parse


def integer(lo=None, hi=None):
    """argparse type: an integer, optionally in [lo, hi]."""
    what = " ".join(w for w in ("an integer", _describe(lo, hi, False, False)) if w)

    def parse(text):
        try:
            v = int(text, 10)
        except ValueError:
            v = None
        if v is None or not _in_range(v, lo, hi, False, False):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v
    parse.__name__ = "integer"
    return parse


finite = number()
positive = number(0.0, lo_open=True)
non_negative = number(0.0)
seed = integer(0)
count = integer(1)
particles = integer(2, 10_000_000)      # TrackerConfig needs >= 2


def numbers(n=None, lo=None, hi=None, lo_open=False, hi_open=False, min_n=1):
    """argparse type: comma-separated finite numbers (exactly ``n`` of them if given)."""
    one = number(lo, hi, lo_open, hi_open)

    def parse(text):
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if n is not None and len(parts) != n:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
        if n is None and len(parts) < min_n:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
        try:
            return [one(p) for p in parts]
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{exc} in {text!r}") from None
    parse.__name__ = "numbers"
    return parse


def optional_numbers(lo=None, hi=None):
    """Like ``numbers`` but '' (an empty list: skip a sweep) is allowed."""
    many = numbers(lo=lo, hi=hi)

    def parse(text):
        return [] if not text.strip() else many(text)
    parse.__name__ = "numbers"
    return parse


def geodetic(text):
    """argparse type: LAT,LON[,ALT] in degrees and metres -> (lat, lon, alt)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"must be LAT,LON[,ALT] (deg, deg, m), got {text!r}")
    lat = number(-90.0, 90.0)
    lon = number(-180.0, 180.0)
    try:
        vals = (lat(parts[0]), lon(parts[1]), finite(parts[2]) if len(parts) == 3 else 0.0)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"must be LAT,LON[,ALT] with latitude in [-90, 90], longitude in [-180, 180] and a "
            f"finite altitude, got {text!r}") from None
    return vals


def area(text):
    """argparse type: xmin,xmax,ymin,ymax in ENU metres, xmin < xmax, ymin < ymax."""
    vals = numbers(4)(text)
    if not (vals[0] < vals[1] and vals[2] < vals[3]):
        raise argparse.ArgumentTypeError(f"must be xmin,xmax,ymin,ymax with xmin < xmax and "
                                         f"ymin < ymax, got {text!r}")
    return vals


# -- the detector's K-pulse mode ---------------------------------------------------
# The pulse_detector block's fold parameters (docs/detector.md "K-pulse mode"),
# as `gyrocopter detect` and `gyrocopter replay` give them: option -> (block
# parameter, the block's default). tests/test_cli_fold.py checks the defaults
# against the GRC block and the bounds against the block's constructor.
FOLD_OPTIONS = {
    "--fold-pulses": ("fold_pulses", 1),
    "--fold-period": ("fold_period_s", 1.0),
    "--fold-tolerance": ("fold_period_tolerance_s", 0.002),
    "--fold-jitter": ("fold_jitter_s", 0.002),
    "--fold-drift": ("fold_drift_hz", 5.0),
}
FOLD_MAX_PULSES = 16        # the block's largest K
FOLD_MAX_PERIOD_S = 60.0    # the block's longest fold period


def _dest(option):
    return option[2:].replace("-", "_")


def add_fold(parser):
    """The K-pulse mode options (docs/cli.md "K-pulse mode"), one argument group."""
    d = {opt: default for opt, (_, default) in FOLD_OPTIONS.items()}
    g = parser.add_argument_group(
        "K-pulse mode (weak tags; docs/detector.md \"K-pulse mode\")")
    g.add_argument("--fold-pulses", type=integer(1, FOLD_MAX_PULSES), default=d["--fold-pulses"],
                   metavar="K", help=f"sum K pulses of a tag before deciding, 1 to "
                                     f"{FOLD_MAX_PULSES} (default 1: off)")
    g.add_argument("--fold-period", type=number(0.0, FOLD_MAX_PERIOD_S, lo_open=True),
                   default=d["--fold-period"], metavar="S",
                   help="the tags' pulse period, or a whole number of them equal to the "
                        "gyration period 360 / yaw rate to fold pulses that meet the antenna "
                        f"at one angle (s, default {_fmt(d['--fold-period'])})")
    g.add_argument("--fold-tolerance", type=non_negative, default=d["--fold-tolerance"],
                   metavar="S", help="the true period within +- this of --fold-period "
                                     f"(s, default {_fmt(d['--fold-tolerance'])})")
    g.add_argument("--fold-jitter", type=non_negative, default=d["--fold-jitter"], metavar="S",
                   help="each pulse within +- this of a regular train "
                        f"(s, default {_fmt(d['--fold-jitter'])})")
    g.add_argument("--fold-drift", type=non_negative, default=d["--fold-drift"], metavar="HZ",
                   help="carrier change allowed across the K pulses "
                        f"(Hz, default {_fmt(d['--fold-drift'])})")


def fold_detector_kwargs(args):
    """The pulse_detector keyword arguments of the --fold-* options: {} when K = 1
    (the block's defaults, folding off)."""
    if args.fold_pulses <= 1:
        return {}
    return {param: getattr(args, _dest(opt)) for opt, (param, _) in FOLD_OPTIONS.items()}


def warn_unused_fold_options(args, command):
    """A warning on stderr, from ``command``, for each --fold-* option set away from
    its default while K = 1 (it does nothing)."""
    if args.fold_pulses > 1:
        return
    for option, (_, default) in FOLD_OPTIONS.items():
        if option != "--fold-pulses" and getattr(args, _dest(option)) != default:
            print(f"{command}: warning: {option} does nothing without --fold-pulses K > 1",
                  file=sys.stderr)


@contextlib.contextmanager
def naming_detector_options(args, options=None):
    """Turn the pulse_detector's ``parameter 'fold_period_s' ...`` ValueError (the
    block's own checks, which depend on several values at once) into one that
    names the command-line option and its value. ``options``: more
    {option: block parameter} pairs of the command (e.g. --pulse-width)."""
    names = {param: opt for opt, (param, _) in FOLD_OPTIONS.items()}
    names.update({param: opt for opt, param in (options or {}).items()})
    try:
        yield
    except ValueError as exc:
        m = re.match(r"pulse_detector: parameter '(\w+)' (.*)", str(exc), re.S)
        if not m or m.group(1) not in names:
            raise
        option = names[m.group(1)]
        why = re.sub(r"\b(\w+)\b", lambda w: names.get(w.group(1), w.group(1)), m.group(2))
        raise ValueError(f"argument {option}: {why}, got "
                         f"{_fmt(getattr(args, _dest(option)))}") from None


# -- endpoints and paths ---------------------------------------------------------
_HOST = r"(\*|[A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:.]+\])"


def _port(text, whole):
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 1..65535, got {whole!r}")
    return int(text)


def zmq_endpoint(text):
    """argparse type: a ZMQ endpoint to bind, tcp://HOST:PORT or ipc://PATH."""
    m = re.fullmatch(rf"tcp://{_HOST}:(\w+)", text)
    if m:
        _port(m.group(2), text)
        return text
    if re.fullmatch(r"ipc://.+", text):
        return text
    raise argparse.ArgumentTypeError(f"must be a ZMQ endpoint such as tcp://127.0.0.1:5555 or "
                                     f"ipc:///tmp/gyrocopter, got {text!r}")


def scheduler_address(text):
    """argparse type: a Dask scheduler address, [SCHEME://]HOST:PORT."""
    m = re.fullmatch(rf"(?:(tcp|tls|inproc|ucx)://)?{_HOST}:(\w+)", text)
    if not m:
        raise argparse.ArgumentTypeError(f"must be a scheduler address such as "
                                         f"tcp://10.0.0.5:8786, got {text!r}")
    _port(m.group(3), text)
    return text


MAVLINK_NET = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")


def mavlink_connection(text):
    """argparse type: a pymavlink connection string: udpin:HOST:PORT, udpout:HOST:PORT,
    tcp:HOST:PORT, tcpin:HOST:PORT, or a serial device (/dev/ttyACM0[,BAUD])."""
    scheme, sep, rest = text.partition(":")
    if sep and scheme in MAVLINK_NET:
        host, sep2, port = rest.rpartition(":")
        if not sep2 or not host:
            raise argparse.ArgumentTypeError(f"must be {scheme}:HOST:PORT, got {text!r}")
        _port(port, text)
        return text
    if text.startswith("/dev/") or re.fullmatch(r"COM\d+(,\d+)?", text):
        device, _, baud = text.partition(",")
        if baud and not (baud.isdigit() and int(baud) > 0):
            raise argparse.ArgumentTypeError(f"baud rate must be a positive integer, got {text!r}")
        return text
    raise argparse.ArgumentTypeError(
        f"must be a MAVLink connection such as udpin:127.0.0.1:14550, udpout:127.0.0.1:14551, "
        f"tcp:127.0.0.1:5760 or /dev/ttyACM0,57600, got {text!r}")


def existing_file(text):
    """argparse type: a file that exists."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    return text


def output_dir(text):
    """argparse type: the -o/--output folder (missing or a folder, never a file)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got ''")
    if os.path.exists(text) and not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is an existing file, not a folder")
    return text


def add_output(parser, default_help):
    """The one output option: ``-o/--output DIR``."""
    parser.add_argument("-o", "--output", type=output_dir, default=None, metavar="DIR",
                        help=f"output folder (default {default_help}; docs/cli.md)")


def add_quiet_json(parser, json_help="print a JSON summary as the last line of stdout"):
    """``--quiet`` and ``--json``, the same on every command (docs/cli.md)."""
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars or running status on stderr (results, warnings "
                             "and errors are still printed)")
    parser.add_argument("--json", action="store_true", help=json_help)


# -- output folders -----------------------------------------------------------------
def default_output_dir(command, now=None, root=OUT_ROOT):
    """``out/<command>-<UTC time>/`` (a new name: ``-2``, ``-3`` ... if taken)."""
    stamp = time.strftime(UTC_STAMP, time.gmtime(now))
    base = os.path.join(root, f"{safe_name(command)}-{stamp}")
    path, k = base, 1
    while os.path.exists(path):
        k += 1
        path = f"{base}-{k}"
    return path


def beside_recording(recording_dir, command):
    """``<recording folder>/<command>/``: where a command that reads a recording writes."""
    return os.path.join(recording_dir, safe_name(command))


def safe_name(text, fallback="unnamed"):
    """One path component made from user data: letters, digits, '.', '_', '-' only, no
    leading dot, so a name such as ``../../x`` stays inside its folder."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).strip("._")
    return name[:80] or fallback


def one_line(text):
    """A message on one line (multi-line YAML or library messages joined with '; ')."""
    return "; ".join(s.strip() for s in str(text).splitlines() if s.strip())
