"""The tag results as GeoJSON, KML and CSV, in geodetic coordinates (docs/replay.md "Exports").

What is exported is the one record per tag of ``mission.result.tag_result``
(status, latitude/longitude, the 95 % ellipse, the UTC of the estimate and
of the last pulse heard, pulses used), the same for a mission and a replay;
plain estimate dicts (docs/architecture.md) are turned into such records
about the given origin. ENU positions are converted with
``core.frames.enu_to_geodetic`` about the scenario's or recording's origin.

* GeoJSON (RFC 7946): a FeatureCollection in WGS 84 with [lon, lat]
  positions; per tag a Point at the estimate and its 95 % ellipse
  (``core.ellipse`` at ``core.confidence.N_SIGMA_95``) as a Polygon with a
  counter-clockwise exterior ring; the vehicle track as a LineString. The
  collection has no ``properties`` or ``geometry`` member (section 7.1);
  what describes the whole file is the foreign member ``gyrocopter``.
* KML 2.2 (Google Earth, QGIS): one Style per status (IconStyle colours that
  differ: localized green, tracking orange, searching grey), per tag a
  Placemark with a TimeStamp and a readable description, its ellipse as a
  Polygon, the vehicle track as a LineString with its TimeSpan.
* CSV: the result table (``RESULT_KEYS`` plus, in simulation, the error),
  with the time base of every CSV of the project: ``*_utc`` ISO 8601 UTC and
  ``*_time_s`` seconds from the start (the recording's first sample, the
  mission's start), both named in the header.

No GNU Radio, no third-party packages.
"""
from __future__ import annotations

import csv
import json
import os
from xml.sax.saxutils import escape

import numpy as np

from .core.confidence import CONFIDENCE_LEVEL, N_SIGMA_95
from .core.ellipse import covariance_ellipse, ellipse_semi_axes  # noqa: F401 (re-exported)
from .core.files import atomic_write, refuse_overwrite
from .core.frames import enu_to_geodetic
from .core.text import csv_cell, xml_text
from .mission.result import (RESULT_KEYS, SIMULATION_KEYS, TAG_STATUSES, check_origin,
                             tag_result, utc_of)

EXPORT_FILES = {"geojson": "estimates.geojson", "kml": "estimates.kml", "csv": "tags.csv"}
# KML colours are aabbggrr
STATUS_COLORS_KML = {"localized": "ff00b400", "tracking": "ff0090ff", "searching": "ffa0a0a0",
                     "suspect": "ff2b39c0"}
ELLIPSE_POINTS = 72
COORD_DIGITS = 7            # 1e-7 deg = 1 cm: more digits carry no information


def _check_origin(origin):
    if origin is None:
        raise ValueError("export needs the ENU origin (lat_deg, lon_deg, alt_m) of the "
                         "scenario or recording")
    return check_origin(origin)


def as_records(items, origin, tag_names=None, start_epoch=None):
    """Result records (``mission.result.tag_result``) from records or estimate dicts."""
    out = []
    for it in items:
        if "status" in it and "lat_deg" in it:
            out.append(it)
            continue
        tag = int(it["tag"])
        name = tag_names[tag] if tag_names and tag < len(tag_names) else None
        out.append(tag_result(tag, name=name, freq_hz=it.get("freq_hz"), estimate=it,
                              origin=origin, start_epoch=start_epoch, pulses_used=None))
    return sorted(out, key=lambda r: r["tag"])


def _ring(rec, origin, n_sigma=N_SIGMA_95, n_points=ELLIPSE_POINTS):
    """Closed counter-clockwise [(lon, lat), ...] of a record's ellipse, or None."""
    if rec.get("cov_m2") is None:
        return None
    ell = covariance_ellipse(rec["cov_m2"], n_sigma, n_points, closed=True)
    xs, ys = rec["x_m"] + ell[0], rec["y_m"] + ell[1]
    la, lo, _ = enu_to_geodetic(xs, ys, np.zeros_like(xs), *origin)
    return [(round(float(a), COORD_DIGITS), round(float(b), COORD_DIGITS)) for a, b in zip(lo, la)]


def _track(vehicle_path, origin):
    if vehicle_path is None or len(vehicle_path[0]) < 2:
        return None
    x, y = (np.asarray(v, dtype=float) for v in vehicle_path[:2])
    la, lo, _ = enu_to_geodetic(x, y, np.zeros_like(x), *origin)
    return [(round(float(b), COORD_DIGITS), round(float(a), COORD_DIGITS)) for a, b in zip(la, lo)]


def _properties(rec):
    """A record's operator keys (no ENU internals) for GeoJSON properties."""
    keys = RESULT_KEYS + tuple(k for k in SIMULATION_KEYS if k in rec)
    return dict({k: rec[k] for k in keys}, confidence=CONFIDENCE_LEVEL)


def _span(vehicle_times, start_epoch):
    if vehicle_times is None or len(vehicle_times) == 0 or start_epoch is None:
        return None, None
    return utc_of(vehicle_times[0], start_epoch), utc_of(vehicle_times[-1], start_epoch)


def to_geojson(items, origin, tag_names=None, vehicle_path=None, vehicle_times=None,
               start_epoch=None, name="gr-gyrocopter tags"):
    """RFC 7946 FeatureCollection (dict) of result records or estimates (module docstring).

    ``vehicle_path``: (x, y) arrays in ENU m; ``vehicle_times`` their receiver
    times (s), for the track's first/last UTC.
    """
    origin = _check_origin(origin)
    feats = []
    for rec in as_records(items, origin, tag_names, start_epoch):
        props = _properties(rec)
        if rec["lat_deg"] is None:
            continue                                # searching: nothing to place
        # ids by tag index: names may repeat (RFC 7946 ids should be unique)
        feats.append({"type": "Feature", "id": f"tag{rec['tag']}-estimate",
                      "geometry": {"type": "Point", "coordinates": [rec["lon_deg"], rec["lat_deg"]]},
                      "properties": dict(props, kind="estimate")})
        ring = _ring(rec, origin)
        if ring is not None:
            feats.append({"type": "Feature", "id": f"tag{rec['tag']}-ellipse",
                          "geometry": {"type": "Polygon", "coordinates": [[list(p) for p in ring]]},
                          "properties": dict(props, kind="covariance_ellipse")})
    track = _track(vehicle_path, origin)
    if track is not None:
        first, last = _span(vehicle_times, start_epoch)
        feats.append({"type": "Feature", "id": "vehicle-track",
                      "geometry": {"type": "LineString", "coordinates": [list(p) for p in track]},
                      "properties": {"kind": "vehicle_path", "start_utc": first, "end_utc": last}})
    lat0, lon0, alt0 = origin
    # RFC 7946 7.1: no "properties"/"geometry" on a FeatureCollection; a foreign member instead
    return {"type": "FeatureCollection", "features": feats,
            "gyrocopter": {"name": name, "origin": {"lat_deg": lat0, "lon_deg": lon0, "alt_m": alt0},
                           "confidence": CONFIDENCE_LEVEL, "statuses": list(TAG_STATUSES),
                           "start_utc": utc_of(0.0, start_epoch)}}


def _fmt(v, unit="", digits=1):
    return "-" if v is None else f"{v:.{digits}f}{unit}"


def describe(rec):
    """A record as short readable lines (the KML balloon): no 17-digit floats."""
    lines = [f"{rec['name']}: {rec['status']}"]
    if rec["freq_hz"] is not None:
        lines.append(f"carrier {rec['freq_hz'] / 1e6:.5f} MHz")
    if rec["lat_deg"] is not None:
        lines.append(f"position {rec['lat_deg']:.6f}, {rec['lon_deg']:.6f} (lat, lon)")
    if rec["semi_major_m"] is not None:
        at = rec.get("ellipse_utc") or (None if rec.get("ellipse_time_s") is None
                                        else f"t = {rec['ellipse_time_s']:.1f} s")
        lines.append(f"{100 * CONFIDENCE_LEVEL:.0f} % ellipse {rec['semi_major_m']:.1f} m x "
                     f"{rec['semi_minor_m']:.1f} m, major axis {rec['orientation_deg']:.0f} deg "
                     f"from north" + (f", grown to {at.replace('T', ' ').replace('Z', ' UTC')}"
                                      if at else ""))
    if rec["estimate_time_s"] is not None:
        when = rec["estimate_utc"].replace("T", " ").replace("Z", " UTC") if rec["estimate_utc"] \
            else f"t = {rec['estimate_time_s']:.1f} s"
        lines.append(f"estimate at {when}")
    if rec["last_heard_time_s"] is not None:
        when = rec["last_heard_utc"].replace("T", " ").replace("Z", " UTC") if rec["last_heard_utc"] \
            else f"t = {rec['last_heard_time_s']:.1f} s"
        lines.append(f"last heard {when}, RSSI {_fmt(rec['last_rssi_db'], ' dB')}")
    if rec["pulses_used"] is not None:
        lines.append(f"pulses used {rec['pulses_used']}")
    if rec.get("error_m") is not None:
        lines.append(f"error against the truth {rec['error_m']:.1f} m (simulation)")
    return lines


def _kml_style(status):
    c = STATUS_COLORS_KML[status]
    fill = "40" + c[2:]
    return (f'<Style id="{status}"><IconStyle><color>{c}</color><scale>1.1</scale><Icon><href>'
            f'http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png</href></Icon>'
            f'</IconStyle><LabelStyle><color>{c}</color></LabelStyle>'
            f'<LineStyle><color>{c}</color><width>2</width></LineStyle>'
            f'<PolyStyle><color>{fill}</color></PolyStyle></Style>')


def to_kml(items, origin, tag_names=None, vehicle_path=None, vehicle_times=None,
           start_epoch=None, name="gr-gyrocopter tags"):
    """KML 2.2 document (str) of result records or estimates (module docstring)."""
    origin = _check_origin(origin)
    parts = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
             f"<name>{escape(xml_text(name))}</name>",
             f"<description>{escape(f'Tag estimates with {100 * CONFIDENCE_LEVEL:.0f} % ellipses; ')}"
             f"{escape('green: localized, orange: tracking, red: suspect (the model does not explain the pulses), grey: searching')}</description>"]
    parts += [_kml_style(s) for s in TAG_STATUSES]
    parts.append('<Style id="vehicle"><LineStyle><color>ffff7f00</color><width>2</width>'
                 '</LineStyle></Style>')
    for rec in as_records(items, origin, tag_names, start_epoch):
        if rec["lat_deg"] is None:
            continue
        desc = "<br/>".join(escape(xml_text(line)) for line in describe(rec))
        when = (f"<TimeStamp><when>{rec['estimate_utc']}</when></TimeStamp>"
                if rec["estimate_utc"] else "")
        parts.append(f"<Placemark><name>{escape(xml_text(rec['name']))}</name>{when}"
                     f"<description><![CDATA[{desc}]]></description>"
                     f"<styleUrl>#{rec['status']}</styleUrl><Point><coordinates>"
                     f"{rec['lon_deg']:.7f},{rec['lat_deg']:.7f},0</coordinates></Point></Placemark>")
        ring = _ring(rec, origin)
        if ring is not None:
            coords = " ".join(f"{lo:.7f},{la:.7f},0" for lo, la in ring)
            parts.append(f"<Placemark><name>{escape(xml_text(rec['name']))} "
                         f"{100 * CONFIDENCE_LEVEL:.0f} % ellipse</name>{when}"
                         f"<styleUrl>#{rec['status']}</styleUrl><Polygon><tessellate>1</tessellate>"
                         f"<outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates>"
                         f"</LinearRing></outerBoundaryIs></Polygon></Placemark>")
    track = _track(vehicle_path, origin)
    if track is not None:
        first, last = _span(vehicle_times, start_epoch)
        span = f"<TimeSpan><begin>{first}</begin><end>{last}</end></TimeSpan>" if first else ""
        coords = " ".join(f"{lo:.7f},{la:.7f},0" for lo, la in track)
        parts.append(f"<Placemark><name>vehicle track</name>{span}<styleUrl>#vehicle</styleUrl>"
                     f"<LineString><tessellate>1</tessellate><coordinates>{coords}</coordinates>"
                     f"</LineString></Placemark>")
    parts += ["</Document>", "</kml>"]
    return "\n".join(parts) + "\n"


def csv_columns(records):
    """The result table's CSV columns: RESULT_KEYS, plus the simulation keys when present."""
    sim = tuple(k for k in SIMULATION_KEYS if any(k in r for r in records))
    return RESULT_KEYS + sim


def write_csv(path, records, force=False, allow="force=True"):
    """The result table as CSV (``csv_columns``; empty cells for None)."""
    refuse_overwrite(path, force, allow)
    cols = csv_columns(records)
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in records:
            w.writerow(["" if r.get(k) is None else csv_cell(r.get(k)) for k in cols])
    return path


def write_geojson(path, items, origin, force=False, allow="force=True", **kwargs):
    """Write ``to_geojson``; an existing file is refused unless ``force``
    (the error quotes ``allow``, the caller's way to permit it)."""
    refuse_overwrite(path, force, allow)
    with atomic_write(path, "w") as f:
        json.dump(to_geojson(items, origin, **kwargs), f, indent=1, allow_nan=False)
    return path


def write_kml(path, items, origin, force=False, allow="force=True", **kwargs):
    """Write ``to_kml``; an existing file is refused unless ``force``."""
    refuse_overwrite(path, force, allow)
    with atomic_write(path, "w") as f:
        f.write(to_kml(items, origin, **kwargs))
    return path


def export_paths(directory):
    return {k: os.path.join(directory, v) for k, v in EXPORT_FILES.items()}


def write_exports(directory, records, origin, vehicle_path=None, vehicle_times=None,
                  start_epoch=None, name="gr-gyrocopter tags", force=False, allow="force=True"):
    """GeoJSON, KML (when the origin is known) and CSV of the result records in
    ``directory`` (``EXPORT_FILES``); returns {kind: path}. Every file is
    checked before any is written."""
    paths = export_paths(directory)
    kinds = ("geojson", "kml", "csv") if origin is not None else ("csv",)
    for k in kinds:
        refuse_overwrite(paths[k], force, allow)
    out = {}
    if origin is not None:
        kw = dict(vehicle_path=vehicle_path, vehicle_times=vehicle_times,
                  start_epoch=start_epoch, name=name)
        out["geojson"] = write_geojson(paths["geojson"], records, origin, force=True, **kw)
        out["kml"] = write_kml(paths["kml"], records, origin, force=True, **kw)
    out["csv"] = write_csv(paths["csv"], records, force=True)
    return out
