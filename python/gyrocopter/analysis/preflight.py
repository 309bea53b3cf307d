"""The pre-flight checklist: what the radio scan and the autopilot said, judged.

``checklist(site, radio, scan, autopilot)`` turns the observations of
``gyrocopter fly SITE --check`` (docs/site.md, "The pre-flight check") into
items ``{"group", "item", "status", "detail"}`` with status pass / warn /
fail, in a fixed order so two runs compare line by line:

* radio: samples streamed at the expected rate; per tag channel the noise
  floor and interference (analysis.channel_scan);
* autopilot: heartbeat, mode (not already in the hand-over mode), GPS fix,
  battery, each parameter of ``mavlink.params.requirements`` read back,
  home against the site's origin, a polygon fence uploaded;
* site: the polygon against the planner's rectangle, no-fly zones inside
  the area and clear of home, the flight-time budget.

Pure Python: observations in, judgments out.
"""
from __future__ import annotations

import math

from ..core.frames import geodetic_to_enu
from ..core.site import point_in_polygon
from ..mavlink.params import FAIL, PASS, WARN, requirements

GPS_3D_FIX = 3
BATTERY_FULL_PCT = 90.0          # a charged pack reads 90-100 %
BATTERY_FAIL_PCT = 50.0          # below this, do not take off
HOME_WARN_M = 30.0               # home this far from the site's origin: the frames differ
POLYGON_FILL_WARN = 0.9          # the planner's rectangle this much larger than the polygon
STREAM_RATE_FAIL = 0.9           # fewer samples than this fraction of the rate: not streaming
CONTROL_MODES = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}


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
    count = obs.get("fence_items")
    out.append(item("autopilot", "polygon fence",
                    PASS if count else WARN,
                    f"{count} fence items uploaded (not compared point by point)" if count
                    else "no polygon fence on the autopilot: upload the site's polygon grown by "
                         "the margin (docs/field.md, \"Autopilot backstops\")"))
    return out


def site_items(site):
    out = []
    fill = site.polygon_fill()
    out.append(item("site", "area", PASS if fill >= POLYGON_FILL_WARN else WARN,
                    f"{abs(site.area[1] - site.area[0]):.0f} x {abs(site.area[3] - site.area[2]):.0f}"
                    f" m; the polygon fills {fill:.0%} of the planner's rectangle"
                    + ("" if fill >= POLYGON_FILL_WARN else
                       ": the planner may search outside the polygon")))
    for i, zone in enumerate(site.no_fly):
        inside = any(point_in_polygon(x, y, site.area_polygon) for x, y in zone)
        home_in = point_in_polygon(0.0, 0.0, zone)
        status = FAIL if home_in else (WARN if inside else PASS)
        out.append(item("site", f"no-fly {i}", status,
                        "covers home" if home_in else
                        ("inside the area: the planner does not avoid it, fence it on the "
                         "autopilot" if inside else "outside the area")))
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
