"""A site file: everything a flight needs that is not the flowgraph (docs/site.md).

A YAML file names the tags (carrier and timing, or a bundled collar model),
the survey area as a latitude/longitude polygon (inline, or from a KML,
GeoJSON or QGroundControl ``.plan`` file) with no-fly zones, the flight
altitude, the radio, the MAVLink links, the planner and its flight-time
budget, and the origin the local frame is taken about. ``load_site`` reads
and validates it (one-line errors that name the file and the key,
``SiteError``) and converts every geodetic coordinate to ENU metres about
the origin once, here at the boundary (core.frames); the rest of the
module sees metres only (docs/architecture.md, "Conventions").

Pure Python: no GNU Radio, no pymavlink.
"""
from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np
import yaml

from .frames import geodetic_to_enu
from .paths import data_path

COLLAR_FILE = data_path("collars", "collars.yaml")
COLLAR_MODES = ("active", "resting", "mortality")
AUTOPILOTS = ("ardupilot", "px4")
PLANNER_MODES = ("continuous", "discretized", "informative")
ANTENNA_PORTS = ("RX2", "TX/RX")
MAX_SITE_EXTENT_M = 20_000.0      # a site wider than this is a typo (degrees swapped?)
MAX_ORIGIN_DISTANCE_M = 10_000.0  # the origin (home) is near the area
MIN_CARRIER_SPACING_HZ = 2_000.0  # the detector's carrier tolerance (docs/detector.md)
USABLE_BANDWIDTH = 0.4            # every tag within centre +- 0.4 x samp_rate (docs/field.md)


class SiteError(ValueError):
    """A site file that is not valid; the message names the file and the key."""


@dataclass
class SiteTag:
    """One collar: carrier, pulse width, the period flown with and every rate it may switch to."""
    name: str
    freq_hz: float
    pulse_width_s: float
    period_s: float
    rates: dict = field(default_factory=dict)     # mode -> period (s)
    collar: Optional[str] = None


@dataclass
class Site:
    """A validated site; positions in ENU metres about ``origin``."""
    name: str
    origin: Tuple[float, float, float]            # lat_deg, lon_deg, alt_m (home)
    tags: List[SiteTag]
    area_polygon: List[Tuple[float, float]]        # ENU (x, y) vertices, counter-clockwise
    area_latlon: List[Tuple[float, float]]         # the same as given (lat, lon)
    no_fly: List[List[Tuple[float, float]]]        # ENU polygons
    altitude_m: float
    radio: dict
    mavlink: dict
    planner: dict
    limits: dict
    source: str = "<memory>"

    @property
    def area(self):
        """(xmin, xmax, ymin, ymax): the rectangle the planner and commander take."""
        xs = [p[0] for p in self.area_polygon]
        ys = [p[1] for p in self.area_polygon]
        return (min(xs), max(xs), min(ys), max(ys))

    @property
    def tag_freqs(self):
        return [t.freq_hz for t in self.tags]

    @property
    def tag_names(self):
        return [t.name for t in self.tags]

    def reach_m(self):
        """Largest distance from the origin (home) to a vertex of the area (m)."""
        return max(math.hypot(x, y) for x, y in self.area_polygon)

    def polygon_fill(self):
        """The polygon's area over its bounding rectangle's (1: a rectangle)."""
        xmin, xmax, ymin, ymax = self.area
        return polygon_area(self.area_polygon) / max((xmax - xmin) * (ymax - ymin), 1e-9)


# -- geometry -----------------------------------------------------------------
def polygon_area(points):
    """Signed shoelace area (m^2; > 0 counter-clockwise)."""
    a = 0.0
    for (x0, y0), (x1, y1) in zip(points, points[1:] + points[:1]):
        a += x0 * y1 - x1 * y0
    return 0.5 * a


def _segments_cross(p, q, r, s):
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return 0 if abs(v) < 1e-9 else (1 if v > 0 else -1)
    return (orient(p, q, r) * orient(p, q, s) < 0) and (orient(r, s, p) * orient(r, s, q) < 0)


def is_simple_polygon(points):
    """True if no two non-adjacent edges cross."""
    n = len(points)
    edges = [(points[i], points[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(*edges[i], *edges[j]):
                return False
    return True


def point_in_polygon(x, y, points):
    """Even-odd rule."""
    inside = False
    n = len(points)
    for i in range(n):
        (x0, y0), (x1, y1) = points[i], points[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


# -- reading ----------------------------------------------------------------
def _fail(source, key, message):
    raise SiteError(f"{source}: key '{key}': {message}")


def _number(source, key, value, lo=None, hi=None, lo_open=False):
    if isinstance(value, str):
        # YAML 1.1 reads 150.02e6 (no sign in the exponent) as text: take it as a number
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, key, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        _fail(source, key, f"must be finite, got {value!r}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        _fail(source, key, f"must be {'>' if lo_open else '>='} {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        _fail(source, key, f"must be <= {hi:g}, got {value:g}")
    return value


def _text(source, key, value, choices=None):
    if not isinstance(value, str) or not value.strip():
        _fail(source, key, f"expected a text, got {value!r}")
    if choices is not None and value not in choices:
        _fail(source, key, f"must be one of {', '.join(choices)}, got {value!r}")
    return value


def _mapping(source, key, value, allowed):
    if value is None:
        return {}
    if not isinstance(value, dict):
        _fail(source, key, f"expected a mapping, got {type(value).__name__}")
    for k in value:
        if k not in allowed:
            _fail(source, f"{key}.{k}" if key else k,
                  f"unknown key (known: {', '.join(sorted(allowed))})")
    return value


def _latlon_list(source, key, value):
    if not isinstance(value, list) or len(value) < 3:
        _fail(source, key, "expected a list of at least 3 [lat, lon] points")
    points = []
    for i, p in enumerate(value):
        if not (isinstance(p, (list, tuple)) and len(p) in (2, 3)):
            _fail(source, f"{key}[{i}]", f"expected [lat, lon], got {p!r}")
        lat = _number(source, f"{key}[{i}]", p[0], -90.0, 90.0)
        lon = _number(source, f"{key}[{i}]", p[1], -180.0, 180.0)
        points.append((lat, lon))
    if points[0] == points[-1]:               # a closed ring: drop the repeated vertex
        points = points[:-1]
    if len(points) < 3:
        _fail(source, key, "a polygon needs at least 3 distinct points")
    return points


def load_collars(path=COLLAR_FILE):
    """The collar database: {model: {"pulse_width_s": s, "rates": {mode: period_s}}}."""
    with open(path) as f:
        return yaml.safe_load(f)["models"]


# polygon files: each returns (area [(lat, lon)], no-fly [[(lat, lon)]])
def _kml_polygons(path):
    root = ET.parse(path).getroot()
    found = []
    for mark in root.iter():
        if not mark.tag.endswith("Placemark"):
            continue
        name = next((c.text or "" for c in mark if c.tag.endswith("name")), "")
        for poly in mark.iter():
            if not poly.tag.endswith("Polygon"):
                continue
            outer = next((c for c in poly.iter() if c.tag.endswith("outerBoundaryIs")), poly)
            coords = next((c.text for c in outer.iter() if c.tag.endswith("coordinates")), "")
            ring = []
            for item in (coords or "").split():
                parts = item.split(",")
                ring.append([float(parts[1]), float(parts[0])])     # KML: lon,lat[,alt]
            found.append((name, ring))
    return found


def _geojson_polygons(path):
    with open(path) as f:
        data = json.load(f)
    features = data.get("features", [data]) if isinstance(data, dict) else []
    found = []
    for feat in features:
        geom = feat.get("geometry", feat) if isinstance(feat, dict) else {}
        props = feat.get("properties") or {} if isinstance(feat, dict) else {}
        name = "no-fly" if props.get("no_fly") else str(props.get("name", ""))
        kind = geom.get("type")
        polys = ([geom.get("coordinates")] if kind == "Polygon"
                 else geom.get("coordinates", []) if kind == "MultiPolygon" else [])
        for poly in polys:
            found.append((name, [[p[1], p[0]] for p in poly[0]]))   # GeoJSON: [lon, lat]
    return found


def _plan_polygons(path):
    with open(path) as f:
        data = json.load(f)
    found = []
    for poly in (data.get("geoFence") or {}).get("polygons", []):
        name = "" if poly.get("inclusion", True) else "no-fly"
        found.append((name, [list(p) for p in poly.get("polygon", [])]))   # QGC: [lat, lon]
    return found


def _is_no_fly(name):
    return name.lower().replace("_", "-").replace(" ", "-") in ("no-fly", "nofly", "exclusion") \
        or name.lower().startswith("no-fly")


def polygons_from_file(path, source, key):
    """(area, no_fly) in lat/lon from a .kml, .geojson/.json or QGroundControl .plan file:
    the first polygon that is not named no-fly is the area; the no-fly ones
    (KML/GeoJSON name "no-fly" or property no_fly: true, .plan exclusion
    polygons) are no-fly zones."""
    ext = os.path.splitext(path)[1].lower()
    readers = {".kml": _kml_polygons, ".geojson": _geojson_polygons, ".json": _geojson_polygons,
               ".plan": _plan_polygons}
    if ext not in readers:
        _fail(source, key, f"{path}: expected a .kml, .geojson or .plan file")
    try:
        found = readers[ext](path)
    except OSError as exc:
        _fail(source, key, f"{path}: {exc.strerror or exc}")
    except (ET.ParseError, ValueError, IndexError, TypeError, AttributeError) as exc:
        _fail(source, key, f"{path}: not a readable {ext} polygon file ({exc})")
    areas = [ring for name, ring in found if not _is_no_fly(name)]
    if not areas:
        _fail(source, key, f"{path}: no polygon found")
    return (_latlon_list(source, f"{key} ({os.path.basename(path)})", areas[0]),
            [_latlon_list(source, f"{key} ({os.path.basename(path)} no-fly)", r)
             for name, r in found if _is_no_fly(name)])


def _to_enu(points, origin):
    lat = np.array([p[0] for p in points])
    lon = np.array([p[1] for p in points])
    e, n, _ = geodetic_to_enu(lat, lon, np.full_like(lat, origin[2]), *origin)
    return [(float(x), float(y)) for x, y in zip(e, n)]


def _check_polygon(source, key, enu):
    if not is_simple_polygon(enu):
        _fail(source, key, "the polygon's edges cross (give the vertices in order around it)")
    if abs(polygon_area(enu)) < 1.0:
        _fail(source, key, "the polygon has no area")
    xs, ys = [p[0] for p in enu], [p[1] for p in enu]
    extent = max(max(xs) - min(xs), max(ys) - min(ys))
    if extent > MAX_SITE_EXTENT_M:
        _fail(source, key, f"{extent / 1000:.0f} km across, more than "
                           f"{MAX_SITE_EXTENT_M / 1000:.0f} km (latitude and longitude swapped?)")
    return enu if polygon_area(enu) > 0 else enu[::-1]


def _tags(source, raw, collars):
    if not isinstance(raw, list) or not raw:
        _fail(source, "tags", "expected a list of at least one tag")
    tags = []
    for i, t in enumerate(raw):
        key = f"tags[{i}]"
        t = _mapping(source, key, t, {"name", "carrier_hz", "collar", "mode", "pulse_width_s",
                                      "period_s", "rates"})
        if "carrier_hz" not in t:
            _fail(source, f"{key}.carrier_hz", "missing (the collar's carrier, Hz)")
        freq = _number(source, f"{key}.carrier_hz", t["carrier_hz"], 30e6, 1e9)
        name = _text(source, f"{key}.name", t.get("name", f"tag{i}"))
        rates, width = {}, None
        if "collar" in t:
            model = _text(source, f"{key}.collar", t["collar"])
            if model not in collars:
                _fail(source, f"{key}.collar", f"unknown collar model {model!r} (bundled: "
                                               f"{', '.join(sorted(collars))})")
            rates = dict(collars[model]["rates"])
            width = float(collars[model]["pulse_width_s"])
        if "rates" in t:
            given = _mapping(source, f"{key}.rates", t["rates"], set(COLLAR_MODES))
            rates = {m: _number(source, f"{key}.rates.{m}", v, 0.05, 60.0) for m, v in given.items()}
        if "pulse_width_s" in t:
            width = _number(source, f"{key}.pulse_width_s", t["pulse_width_s"], 1e-3, 0.5)
        if "period_s" in t:
            period = _number(source, f"{key}.period_s", t["period_s"], 0.05, 60.0)
            rates.setdefault("active", period)
        mode = _text(source, f"{key}.mode", t.get("mode", "active"), COLLAR_MODES)
        if width is None or not rates:
            _fail(source, key, "give a collar model, or pulse_width_s and period_s (or rates)")
        if mode not in rates:
            _fail(source, f"{key}.mode", f"the collar has no {mode!r} rate "
                                         f"(it has {', '.join(sorted(rates))})")
        period = rates[mode]
        if width >= period:
            _fail(source, f"{key}.pulse_width_s", f"{width:g} s is not shorter than the "
                                                  f"period {period:g} s")
        tags.append(SiteTag(name=name, freq_hz=freq, pulse_width_s=width, period_s=period,
                            rates=rates, collar=t.get("collar")))
    names = [t.name for t in tags]
    for i, name in enumerate(names):
        if name in names[:i]:
            _fail(source, f"tags[{i}].name", f"{name!r} is used twice")
    freqs = sorted((t.freq_hz, i) for i, t in enumerate(tags))
    for (f0, _), (f1, i1) in zip(freqs, freqs[1:]):
        if f1 - f0 < MIN_CARRIER_SPACING_HZ:
            _fail(source, f"tags[{i1}].carrier_hz", f"{f1 - f0:.0f} Hz from another tag's "
                  f"carrier; the detector needs {MIN_CARRIER_SPACING_HZ:.0f} Hz apart")
    return tags


def _radio(source, raw, tags):
    raw = _mapping(source, "radio", raw, {"gain_db", "antenna", "mount_offset_deg",
                                          "rssi_offset_db", "samp_rate", "center_freq_hz"})
    freqs = [t.freq_hz for t in tags]
    radio = {
        "gain_db": _number(source, "radio.gain_db", raw.get("gain_db", 40.0), 0.0, 76.0),
        "antenna": _text(source, "radio.antenna", raw.get("antenna", "RX2"), ANTENNA_PORTS),
        "mount_offset_deg": _number(source, "radio.mount_offset_deg",
                                    raw.get("mount_offset_deg", 0.0), -360.0, 360.0),
        "rssi_offset_db": _number(source, "radio.rssi_offset_db", raw.get("rssi_offset_db", 0.0),
                                  -200.0, 200.0),
        "samp_rate": _number(source, "radio.samp_rate", raw.get("samp_rate", 250e3), 50e3, 61.44e6),
        "center_freq_hz": _number(source, "radio.center_freq_hz",
                                  raw.get("center_freq_hz", 0.5 * (min(freqs) + max(freqs))),
                                  30e6, 6e9),
    }
    half = USABLE_BANDWIDTH * radio["samp_rate"]
    for i, t in enumerate(tags):
        if abs(t.freq_hz - radio["center_freq_hz"]) > half:
            _fail(source, f"tags[{i}].carrier_hz",
                  f"{t.freq_hz / 1e6:.4f} MHz is outside centre {radio['center_freq_hz'] / 1e6:.4f}"
                  f" MHz +- {half / 1e3:.0f} kHz (raise radio.samp_rate or move the centre)")
    return radio


def _mavlink(source, raw, base_dir):
    raw = _mapping(source, "mavlink", raw, {"autopilot", "telemetry_link", "command_link",
                                            "signing_key_file", "target_system",
                                            "enable_commander"})
    out = {
        "autopilot": _text(source, "mavlink.autopilot", raw.get("autopilot", "ardupilot"),
                           AUTOPILOTS),
        "telemetry_link": _text(source, "mavlink.telemetry_link",
                                raw.get("telemetry_link", "udpin:127.0.0.1:14550")),
        "command_link": _text(source, "mavlink.command_link",
                              raw.get("command_link", "udpout:127.0.0.1:14551")),
        "target_system": int(_number(source, "mavlink.target_system",
                                     raw.get("target_system", 1), 1, 255)),
        "signing_key_file": "",
        "enable_commander": raw.get("enable_commander", False),
    }
    if not isinstance(out["enable_commander"], bool):
        _fail(source, "mavlink.enable_commander", "expected true or false")
    key_file = raw.get("signing_key_file")
    if key_file:
        path = _text(source, "mavlink.signing_key_file", key_file)
        path = path if os.path.isabs(path) else os.path.join(base_dir, path)
        if not os.path.isfile(path):
            _fail(source, "mavlink.signing_key_file", f"{path}: no such file")
        out["signing_key_file"] = path
    return out


def _planner(source, raw):
    raw = _mapping(source, "planner", raw, {"mode", "speed", "yaw_rate_deg", "flight_time_s",
                                            "geofence_margin_m"})
    return {
        "mode": _text(source, "planner.mode", raw.get("mode", "continuous"), PLANNER_MODES),
        "speed": _number(source, "planner.speed", raw.get("speed", 5.5), 0.0, 30.0, lo_open=True),
        "yaw_rate_deg": _number(source, "planner.yaw_rate_deg", raw.get("yaw_rate_deg", 40.0),
                                0.0, 200.0, lo_open=True),
        "flight_time_s": _number(source, "planner.flight_time_s",
                                 raw.get("flight_time_s", 1200.0), 0.0, 7200.0, lo_open=True),
        "geofence_margin_m": _number(source, "planner.geofence_margin_m",
                                     raw.get("geofence_margin_m", 50.0), 0.0, 1000.0),
    }


def _limits(source, raw, altitude_m, flight_time_s):
    raw = _mapping(source, "limits", raw, {"timeout_s", "alt_min_m", "alt_max_m", "horiz_max_m"})
    out = {
        "timeout_s": _number(source, "limits.timeout_s", raw.get("timeout_s", flight_time_s),
                             0.0, 86400.0),
        "alt_min_m": _number(source, "limits.alt_min_m", raw.get("alt_min_m", 0.0), 0.0, 10000.0),
        "alt_max_m": _number(source, "limits.alt_max_m", raw.get("alt_max_m", altitude_m + 20.0),
                             0.0, 10000.0),
        # None ("auto", the default): the commander takes it from the area at the hand-over
        "horiz_max_m": (None if raw.get("horiz_max_m", "auto") in (None, "auto") else
                        _number(source, "limits.horiz_max_m", raw["horiz_max_m"], 0.0, 100000.0)),
    }
    if out["alt_max_m"] and out["alt_min_m"] >= out["alt_max_m"]:
        _fail(source, "limits.alt_min_m", f"{out['alt_min_m']:g} m is not below alt_max_m "
                                          f"{out['alt_max_m']:g} m")
    if out["alt_max_m"] and out["alt_max_m"] <= altitude_m:
        _fail(source, "limits.alt_max_m", f"{out['alt_max_m']:g} m is not above the flight "
                                          f"altitude {altitude_m:g} m")
    return out


TOP_KEYS = {"name", "origin", "tags", "area", "no_fly", "altitude_m", "radio", "mavlink",
            "planner", "limits"}


def site_from_dict(data, source="<memory>", base_dir="."):
    """Validate a parsed site file and convert it to ENU about its origin."""
    data = _mapping(source, "", data, TOP_KEYS)
    if "origin" not in data:
        _fail(source, "origin", "missing: the take-off point (home), {lat_deg, lon_deg, alt_m}")
    o = _mapping(source, "origin", data["origin"], {"lat_deg", "lon_deg", "alt_m"})
    for k in ("lat_deg", "lon_deg"):
        if k not in o:
            _fail(source, f"origin.{k}", "missing")
    origin = (_number(source, "origin.lat_deg", o["lat_deg"], -90.0, 90.0),
              _number(source, "origin.lon_deg", o["lon_deg"], -180.0, 180.0),
              _number(source, "origin.alt_m", o.get("alt_m", 0.0), -500.0, 9000.0))
    tags = _tags(source, data.get("tags"), load_collars())
    if "area" not in data:
        _fail(source, "area", "missing: {polygon: [[lat, lon], ...]} or {file: PATH}")
    area = _mapping(source, "area", data["area"], {"polygon", "file"})
    no_fly_ll = []
    if "file" in area:
        path = _text(source, "area.file", area["file"])
        path = path if os.path.isabs(path) else os.path.join(base_dir, path)
        area_ll, no_fly_ll = polygons_from_file(path, source, "area.file")
    elif "polygon" in area:
        area_ll = _latlon_list(source, "area.polygon", area["polygon"])
    else:
        _fail(source, "area", "give polygon: [[lat, lon], ...] or file: PATH")
    polygon = _check_polygon(source, "area", _to_enu(area_ll, origin))
    raw_no_fly = data.get("no_fly") or []
    if not isinstance(raw_no_fly, list):
        _fail(source, "no_fly", "expected a list of polygons")
    for i, ring in enumerate(raw_no_fly):
        no_fly_ll.append(_latlon_list(source, f"no_fly[{i}]", ring))
    no_fly = [_check_polygon(source, f"no_fly[{i}]", _to_enu(r, origin))
              for i, r in enumerate(no_fly_ll)]
    reach = min(math.hypot(x, y) for x, y in polygon)
    if reach > MAX_ORIGIN_DISTANCE_M and not point_in_polygon(0.0, 0.0, polygon):
        _fail(source, "origin", f"{reach / 1000:.1f} km from the area; the origin is home, "
                                "the take-off point near the area")
    altitude = _number(source, "altitude_m", data.get("altitude_m", 40.0), 2.0, 120.0)
    planner = _planner(source, data.get("planner"))
    return Site(
        name=str(data.get("name") or os.path.splitext(os.path.basename(source))[0]),
        origin=origin, tags=tags, area_polygon=polygon, area_latlon=area_ll, no_fly=no_fly,
        altitude_m=altitude, radio=_radio(source, data.get("radio"), tags),
        mavlink=_mavlink(source, data.get("mavlink"), base_dir), planner=planner,
        limits=_limits(source, data.get("limits"), altitude, planner["flight_time_s"]),
        source=source)


def load_site(path):
    """Read and validate a site file (SiteError on anything wrong, naming file and key)."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise SiteError(f"{path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise SiteError(f"{path}:{where} not valid YAML ({getattr(exc, 'problem', exc)})") from None
    return site_from_dict(data, source=path, base_dir=os.path.dirname(os.path.abspath(path)))
