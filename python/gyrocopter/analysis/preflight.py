"""The pre-flight checklist: what the radio scan and the autopilot said, judged.

``checklist(site, radio, scan, autopilot)`` turns the observations of
``gyrocopter fly SITE --check`` (docs/site.md, "The pre-flight check") into
items ``{"group", "item", "status", "detail"}`` with status pass / warn /
fail, in a fixed order so two runs compare line by line:

* radio: samples streamed at the expected rate; per tag channel the noise
  floor and interference (analysis.channel_scan);
* autopilot: heartbeat, mode (not already in the hand-over mode), GPS fix,
  battery, each parameter of ``mavlink.params.requirements`` read back,
  home against the site's origin, the uploaded polygon fence against the
  site's polygon vertex by vertex;
* site: the polygon against the planner's rectangle, no-fly zones inside
  the area and clear of home, the flight-time budget.

Pure Python: observations in, judgments out.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.frames import geodetic_to_enu
from ..core.site import point_in_polygon
from ..mavlink.params import FAIL, PASS, WARN, requirements

GPS_3D_FIX = 3
BATTERY_FULL_PCT = 90.0          # a charged pack reads 90-100 %
BATTERY_FAIL_PCT = 50.0          # below this, do not take off
HOME_WARN_M = 30.0               # home this far from the site's origin: the frames differ
STREAM_RATE_FAIL = 0.9           # fewer samples than this fraction of the rate: not streaming
CONTROL_MODES = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}
FENCE_VERTEX_INCLUSION = 5001    # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
# A fence vertex may be this far from the site polygon's own: docs/field.md grows the
# polygon by geofence_margin + 20 m (70 m at the defaults), which moves a right-angled
# corner by 99 m, a 60-degree one by 140 m.
FENCE_MATCH_M = 150.0
ON_FENCE_M = 1.0                 # a site vertex this close to the fence's edge is on it


def item(group, name, status, detail):
    return {"group": group, "item": name, "status": status, "detail": detail}


def radio_items(radio, scan):
    """radio: {"source", "samples", "seconds", "samp_rate"} or {"error": text}."""
    if radio.get("error"):
        return [item("radio", "streaming", FAIL, radio["error"])]
    expected = radio["seconds"] * radio["samp_rate"]
    rate_ok = radio["samples"] >= STREAM_RATE_FAIL * expected
    out = [item("radio", "streaming", PASS if rate_ok else FAIL,
                f"{radio['source']}: {radio['samples']} samples in {radio['seconds']:.1f} s "
                f"({radio['samples'] / max(expected, 1):.0%} of {radio['samp_rate'] / 1e3:g} kS/s)")]
    for ch in scan["channels"]:
        out.append(item("radio", f"channel {ch['name']} {ch['freq_hz'] / 1e6:.4f} MHz",
                        ch["status"], ch["detail"]))
    return out


def _param_items(site, obs, autopilot):
    rules = requirements(autopilot, yaw_rate_deg=site.planner["yaw_rate_deg"],
                         altitude_m=site.altitude_m, reach_m=site.reach_m())
    return [item("autopilot", r.name, *r.check(obs["params"].get(r.name))) for r in rules]


def autopilot_obs_link(site, obs):
    return obs.get("connection") or site.mavlink["telemetry_link"]


def autopilot_items(site, obs):
    autopilot = site.mavlink["autopilot"]
    hb = obs.get("heartbeat")
    if hb is None:
        return [item("autopilot", "heartbeat", FAIL,
                     f"no heartbeat from system {site.mavlink['target_system']} on "
                     f"{autopilot_obs_link(site, obs)}")]
    out = [item("autopilot", "heartbeat", PASS if hb["autopilot"] == autopilot else FAIL,
                f"{hb['autopilot']}, system {site.mavlink['target_system']}"
                + ("" if hb["autopilot"] == autopilot else f" (the site says {autopilot})"))]
    control = CONTROL_MODES[autopilot]
    out.append(item("autopilot", "mode", WARN if hb["mode"] == control else PASS,
                    f"{hb['mode']}, {'armed' if hb['armed'] else 'disarmed'}"
                    + (f": already in {control}, the commander waits for a new hand-over"
                       if hb["mode"] == control else "")))
    gps = obs.get("gps")
    if gps is None:
        out.append(item("autopilot", "GPS", FAIL, "no GPS_RAW_INT"))
    else:
        fix = gps["fix_type"]
        status = PASS if fix >= GPS_3D_FIX else (WARN if fix == 2 else FAIL)
        out.append(item("autopilot", "GPS", status,
                        f"fix type {fix} ({'3D or better' if fix >= 3 else '2D' if fix == 2 else 'no fix'}),"
                        f" {gps['satellites']} satellites"))
    pct = obs.get("battery_pct")
    if pct is None:
        out.append(item("autopilot", "battery", WARN, "no battery level (SYS_STATUS)"))
    else:
        status = PASS if pct >= BATTERY_FULL_PCT else (WARN if pct >= BATTERY_FAIL_PCT else FAIL)
        out.append(item("autopilot", "battery", status,
                        f"{pct:.0f} % (charged: >= {BATTERY_FULL_PCT:.0f} %, do not fly below "
                        f"{BATTERY_FAIL_PCT:.0f} %)"))
    out += _param_items(site, obs, autopilot)
    home = obs.get("home")
    if home is None:
        out.append(item("autopilot", "home", WARN, "no HOME_POSITION"))
    else:
        e, n, _ = geodetic_to_enu(home[0], home[1], site.origin[2], *site.origin)
        d = math.hypot(float(e), float(n))
        out.append(item("autopilot", "home", PASS if d <= HOME_WARN_M else WARN,
                        f"{d:.0f} m from the site's origin"
                        + ("" if d <= HOME_WARN_M else ": ENU positions would be offset; "
                           "take off from the origin or correct it")))
    out.append(item("autopilot", "polygon fence",
                    *fence_check(site, obs.get("fence_items"), obs.get("fence") or {})))
    return out


def inclusion_polygons(items):
    """The inclusion polygons of a fence download ({seq: item}): runs of
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION items whose param1 is the run's
    vertex count, each as [(lat, lon), ...]; a broken run is left out."""
    ordered = [items[k] for k in sorted(items)]
    out, k = [], 0
    while k < len(ordered):
        it = ordered[k]
        n = int(it["param1"]) if it["command"] == FENCE_VERTEX_INCLUSION else 0
        run = ordered[k:k + n] if n >= 3 else []
        if n >= 3 and len(run) == n and all(r["command"] == FENCE_VERTEX_INCLUSION
                                 and int(r["param1"]) == n for r in run):
            out.append([(r["lat"], r["lon"]) for r in run])
            k += n
        else:
            k += 1
    return out


def distance_to_boundary(x, y, polygon):
    """Distance (m) from (x, y) to the nearest edge of ``polygon`` (ENU (x, y) list)."""
    best = math.inf
    for (ax, ay), (bx, by) in zip(polygon, polygon[1:] + polygon[:1]):
        dx, dy = bx - ax, by - ay
        t = 0.0 if dx == dy == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy)
                                                   / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - ax - t * dx, y - ay - t * dy))
    return best


def vertex_offsets(a, b):
    """Offsets (m) between the vertices of two polygons (ENU (x, y) lists of one
    length), matched in order around them at the best start and direction: the
    list of distances whose largest is smallest."""
    best = None
    n = len(a)
    for ring in (list(b), list(b)[::-1]):
        for shift in range(n):
            d = [math.hypot(a[i][0] - ring[(i + shift) % n][0], a[i][1] - ring[(i + shift) % n][1])
                 for i in range(n)]
            if best is None or max(d) < max(best):
                best = d
    return best


def fence_check(site, count, items, tolerance_m=None):
    """(status, detail) of the autopilot's polygon fence against the site's polygon,
    vertex by vertex (docs/site.md "The pre-flight check"): no fence, or one not read
    whole: warn; a site vertex outside the fence (the autopilot would end the survey
    there): fail; as many vertices as the site's, each within ``tolerance_m``
    (FENCE_MATCH_M) of its own: pass; otherwise warn, naming the worst vertex."""
    tol = FENCE_MATCH_M if tolerance_m is None else float(tolerance_m)
    if not count:
        return WARN, ("no polygon fence on the autopilot: upload the site's polygon grown by "
                      "the margin (docs/field.md, \"Autopilot backstops\")")
    if len(items) < count:
        return WARN, f"{count} fence items announced, {len(items)} read: not compared"
    polygons = inclusion_polygons(items)
    if not polygons:
        return WARN, f"{count} fence items, no inclusion polygon among them"
    origin = site.origin
    fences = []
    for poly in polygons:
        e, n, _ = geodetic_to_enu(np.array([p[0] for p in poly]), np.array([p[1] for p in poly]),
                                  np.full(len(poly), origin[2]), *origin)
        fences.append([(float(x), float(y)) for x, y in zip(e, n)])
    area = site.area_polygon
    # the fence that holds the most of the area is the one meant for it
    fence = max(fences, key=lambda f: sum(point_in_polygon(x, y, f) for x, y in area))
    outside = [i for i, (x, y) in enumerate(area) if not point_in_polygon(x, y, fence)
               and distance_to_boundary(x, y, fence) > ON_FENCE_M]
    if outside:
        i = outside[0]
        lat, lon = site.area_latlon[i] if i < len(site.area_latlon) else (math.nan, math.nan)
        return FAIL, (f"the fence cuts the survey area: site vertex {i} ({lat:.6f}, {lon:.6f}) is "
                      f"outside it ({len(outside)} of {len(area)}); the autopilot would end the "
                      "survey there")
    if len(fence) != len(area):
        return WARN, (f"the fence has {len(fence)} vertices, the site's polygon {len(area)}: "
                      "upload the site's polygon (grown by the margin)")
    d = vertex_offsets(area, fence)
    worst = max(range(len(d)), key=lambda i: d[i])
    if d[worst] > tol:
        return WARN, (f"the fence holds the area but differs from the site's polygon: vertex "
                      f"{worst} is {d[worst]:.0f} m from the site's (tolerance {tol:.0f} m)")
    return PASS, (f"{len(fence)} vertices, each within {d[worst]:.0f} m of the site's polygon's "
                  f"(tolerance {tol:.0f} m), the area inside it")


def site_items(site):
    out = []
    fill = site.polygon_fill()
    out.append(item("site", "area", PASS,
                    f"{abs(site.area[1] - site.area[0]):.0f} x {abs(site.area[3] - site.area[2]):.0f}"
                    f" m; the polygon fills {fill:.0%} of its bounding rectangle (the "
                    f"commander's geofence); the planner flies the polygon itself"))
    for i, zone in enumerate(site.no_fly):
        inside = any(point_in_polygon(x, y, site.area_polygon) for x, y in zone)
        home_in = point_in_polygon(0.0, 0.0, zone)
        status = FAIL if home_in else PASS
        out.append(item("site", f"no-fly {i}", status,
                        "covers home" if home_in else
                        ("inside the area: the planner keeps out of it; fence it on the "
                         "autopilot too (an exclusion polygon)" if inside else "outside the area")))
    out.append(item("site", "flight time", PASS,
                    f"budget {site.planner['flight_time_s']:.0f} s"))
    return out


def checklist(site, radio, scan, autopilot_obs):
    """All items, then the verdict: {"status", "items", "counts"}."""
    items = radio_items(radio, scan) + autopilot_items(site, autopilot_obs) + site_items(site)
    counts = {s: sum(1 for it in items if it["status"] == s) for s in (PASS, WARN, FAIL)}
    status = FAIL if counts[FAIL] else (WARN if counts[WARN] else PASS)
    return {"status": status, "items": items, "counts": counts}


def format_checklist(result):
    """Text: one line per item, then the verdict."""
    lines = []
    for it in result["items"]:
        lines.append(f"{it['status'].upper():4}  {it['group']:9} {it['item']}: {it['detail']}")
    c = result["counts"]
    lines.append(f"pre-flight check: {result['status'].upper()} "
                 f"({c[PASS]} pass, {c[WARN]} warn, {c[FAIL]} fail)")
    return "\n".join(lines)
