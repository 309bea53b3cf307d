"""Final tag estimates as GeoJSON and KML, in geodetic coordinates.

Estimates are in the local ENU frame of the recording; they are converted
about the recording's origin with ``core.frames.enu_to_geodetic`` (the only
place, with the tlog, where the project touches geodetic coordinates). Each
tag becomes a point at its estimate and a polygon: the ``n_sigma`` (default
2, 86 % for two degrees of freedom, as the maps) covariance ellipse of x-y
(``core.ellipse``). GeoJSON follows RFC 7946 (WGS 84, [lon, lat] order, counter-
clockwise exterior rings); KML 2.2 (lon,lat,alt tuples) opens in Google
Earth and QGIS. No GNU Radio, no third-party packages.
"""
from __future__ import annotations

import json
from xml.sax.saxutils import escape

import numpy as np

from .core.ellipse import DEFAULT_N_SIGMA, covariance_ellipse, ellipse_semi_axes
from .core.files import refuse_overwrite
from .core.frames import enu_to_geodetic
from .core.validate import finite, in_range

def _check_origin(origin):
    if origin is None:
        raise ValueError("export needs the recording's ENU origin (lat, lon, alt)")
    try:
        lat, lon, alt = origin
    except (TypeError, ValueError):
        raise ValueError(f"origin {origin!r} is not (lat_deg, lon_deg, alt_m)") from None
    return (in_range("origin lat_deg", lat, -90.0, 90.0),
            in_range("origin lon_deg", lon, -180.0, 180.0), finite("origin alt_m", alt))


def estimate_features(estimates, origin, n_sigma=DEFAULT_N_SIGMA, tag_names=None, n_points=72):
    """Per estimate: dict with tag, name, lat, lon, alt, ring [(lon, lat), ...] (closed),
    semi-axes (m) and the estimate's own fields."""
    lat0, lon0, alt0 = _check_origin(origin)
    out = []
    for e in sorted(estimates, key=lambda e: e["tag"]):
        tag = int(e["tag"])
        name = tag_names[tag] if tag_names and tag < len(tag_names) else f"tag{tag}"
        ell = covariance_ellipse(e["cov"], n_sigma, n_points, closed=True)
        xs = e["x"] + ell[0]
        ys = e["y"] + ell[1]
        lat, lon, _ = enu_to_geodetic(np.array([e["x"]]), np.array([e["y"]]), np.zeros(1),
                                      lat0, lon0, alt0)
        rlat, rlon, _ = enu_to_geodetic(xs, ys, np.zeros_like(xs), lat0, lon0, alt0)
        semi_major, semi_minor = ellipse_semi_axes(e["cov"], n_sigma)
        out.append({
            "tag": tag, "name": name, "lat": float(lat[0]), "lon": float(lon[0]), "alt": alt0,
            "ring": [(float(a), float(b)) for a, b in zip(rlon, rlat)],
            "semi_major_m": semi_major, "semi_minor_m": semi_minor,
            "estimate": e,
        })
    return out


def _properties(f, n_sigma):
    e = f["estimate"]
    props = {"tag": f["tag"], "name": f["name"], "x_m": float(e["x"]), "y_m": float(e["y"]),
             "time_s": float(e["time"]), "det_cov_m4": float(e["det_cov"]),
             "localized": bool(e["localized"]), "n_updates": int(e.get("n_updates", 0)),
             "ellipse_n_sigma": n_sigma, "semi_major_m": round(f["semi_major_m"], 2),
             "semi_minor_m": round(f["semi_minor_m"], 2)}
    for k in ("error_m", "freq_hz"):
        if k in e and e[k] is not None:
            props[k] = float(e[k])
    return props


def to_geojson(estimates, origin, n_sigma=DEFAULT_N_SIGMA, tag_names=None, vehicle_path=None):
    """GeoJSON FeatureCollection (dict): per tag a Point and an ellipse Polygon;
    optionally the vehicle path (x, y arrays, ENU m) as a LineString."""
    feats = []
    for f in estimate_features(estimates, origin, n_sigma, tag_names):
        props = _properties(f, n_sigma)
        feats.append({"type": "Feature", "geometry": {"type": "Point",
                                                       "coordinates": [f["lon"], f["lat"]]},
                      "properties": dict(props, kind="estimate")})
        feats.append({"type": "Feature",
                      "geometry": {"type": "Polygon", "coordinates": [[list(p) for p in f["ring"]]]},
                      "properties": dict(props, kind="covariance_ellipse")})
    if vehicle_path is not None and len(vehicle_path[0]) > 1:
        lat0, lon0, alt0 = _check_origin(origin)
        x, y = (np.asarray(v, dtype=float) for v in vehicle_path)
        la, lo, _ = enu_to_geodetic(x, y, np.zeros_like(x), lat0, lon0, alt0)
        feats.append({"type": "Feature",
                      "geometry": {"type": "LineString",
                                   "coordinates": [[float(a), float(b)] for a, b in zip(lo, la)]},
                      "properties": {"kind": "vehicle_path"}})
    lat0, lon0, alt0 = _check_origin(origin)
    return {"type": "FeatureCollection", "features": feats,
            "properties": {"origin": {"lat_deg": lat0, "lon_deg": lon0, "alt_m": alt0},
                           "generator": "gr-gyrocopter replay"}}


def to_kml(estimates, origin, n_sigma=DEFAULT_N_SIGMA, tag_names=None, vehicle_path=None,
           name="gr-gyrocopter estimates"):
    """KML 2.2 document (str): per tag a point Placemark and an ellipse Polygon Placemark."""
    lat0, lon0, alt0 = _check_origin(origin)
    parts = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
             f"<name>{escape(name)}</name>",
             '<Style id="localized"><LineStyle><color>ff00aa00</color><width>2</width></LineStyle>'
             '<PolyStyle><color>4000aa00</color></PolyStyle></Style>',
             '<Style id="tracking"><LineStyle><color>ff0080ff</color><width>2</width></LineStyle>'
             '<PolyStyle><color>400080ff</color></PolyStyle></Style>']
    for f in estimate_features(estimates, origin, n_sigma, tag_names):
        p = _properties(f, n_sigma)
        style = "localized" if p["localized"] else "tracking"
        desc = escape(", ".join(f"{k} = {v}" for k, v in p.items()))
        parts.append(f"<Placemark><name>{escape(f['name'])}</name><description>{desc}</description>"
                     f"<styleUrl>#{style}</styleUrl><Point><coordinates>{f['lon']:.8f},"
                     f"{f['lat']:.8f},0</coordinates></Point></Placemark>")
        ring = " ".join(f"{lo:.8f},{la:.8f},0" for lo, la in f["ring"])
        parts.append(f"<Placemark><name>{escape(f['name'])} {n_sigma:g}-sigma</name>"
                     f"<styleUrl>#{style}</styleUrl><Polygon><tessellate>1</tessellate>"
                     f"<outerBoundaryIs><LinearRing><coordinates>{ring}</coordinates>"
                     f"</LinearRing></outerBoundaryIs></Polygon></Placemark>")
    if vehicle_path is not None and len(vehicle_path[0]) > 1:
        x, y = (np.asarray(v, dtype=float) for v in vehicle_path)
        la, lo, _ = enu_to_geodetic(x, y, np.zeros_like(x), lat0, lon0, alt0)
        coords = " ".join(f"{b:.8f},{a:.8f},0" for a, b in zip(la, lo))
        parts.append("<Placemark><name>vehicle path</name><LineString><tessellate>1</tessellate>"
                     f"<coordinates>{coords}</coordinates></LineString></Placemark>")
    parts += ["</Document>", "</kml>"]
    return "\n".join(parts) + "\n"


def write_geojson(path, estimates, origin, force=False, allow="force=True", **kwargs):
    """Write ``to_geojson``; an existing file is refused unless ``force``
    (the error quotes ``allow``, the caller's way to permit it)."""
    refuse_overwrite(path, force, allow)
    with open(path, "w") as f:
        json.dump(to_geojson(estimates, origin, **kwargs), f, indent=1)
    return path


def write_kml(path, estimates, origin, force=False, allow="force=True", **kwargs):
    """Write ``to_kml``; an existing file is refused unless ``force``."""
    refuse_overwrite(path, force, allow)
    with open(path, "w") as f:
        f.write(to_kml(estimates, origin, **kwargs))
    return path
