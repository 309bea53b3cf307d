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
import math
import os
import re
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
