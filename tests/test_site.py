"""Site files (core/site.py, docs/site.md): the bundled example, polygons from
KML / GeoJSON / QGroundControl .plan, the collar database, ENU about the
stated origin, and one-line errors that name the key."""
import copy
import json
import math

import pytest
import yaml

from gnuradio.gyrocopter.core.frames import enu_to_geodetic
from gnuradio.gyrocopter.core.paths import data_path
from gnuradio.gyrocopter.core.site import (SiteError, load_collars, load_site, point_in_polygon,
                                           site_from_dict)

EXAMPLE = data_path("sites", "example.yaml")


@pytest.fixture
def example():
    with open(EXAMPLE) as f:
        return yaml.safe_load(f)


def test_example_site_converts_to_enu_about_its_origin():
    site = load_site(EXAMPLE)
    xmin, xmax, ymin, ymax = site.area
    # the polygon's first vertex is the origin; 0.0109 deg east and 0.009 deg north
    # at 34.44 S are about 1 km each
    assert (xmin, ymin) == pytest.approx((0.0, 0.0), abs=0.1)
    assert xmax == pytest.approx(1002.0, abs=2.0) and ymax == pytest.approx(998.4, abs=2.0)
    # the conversion is invertible: ENU back to the given lat/lon
    for (x, y), (lat, lon) in zip(site.area_polygon, [site.area_latlon[i] for i in range(4)]):
        lat2, lon2, _ = enu_to_geodetic(x, y, 0.0, *site.origin)
        assert (float(lat2), float(lon2)) == pytest.approx((lat, lon), abs=1e-7)
    assert len(site.no_fly) == 1 and point_in_polygon(800.0, 850.0, site.no_fly[0])
    assert site.polygon_fill() == pytest.approx(1.0, abs=1e-3)
    assert site.planner["flight_time_s"] == 1200.0


def test_collar_models_give_timing_and_the_rates_they_switch_between():
    site = load_site(EXAMPLE)
    collars = load_collars()
    tag0, tag1, tag2, tag3 = site.tags[:4]
    assert tag0.period_s == collars["mammal_mortality_40ppm"]["rates"]["active"] == 1.5
    assert tag2.period_s == 0.75 and tag2.rates["mortality"] == 0.75      # mode: mortality
    assert set(tag1.rates) == {"active", "resting", "mortality"}
    assert tag3.collar is None and tag3.period_s == 1.0 and tag3.pulse_width_s == 0.018
    for name, model in collars.items():
        assert 0 < model["pulse_width_s"] < min(model["rates"].values()), name


def ring(site_dict):
    return site_dict["area"]["polygon"]


def test_polygon_files_give_the_same_area(example, tmp_path):
    pts = ring(example)
    nofly = example["no_fly"][0]
    kml = tmp_path / "survey.kml"
    coords = " ".join(f"{lon},{lat},0" for lat, lon in pts + pts[:1])
    nf = " ".join(f"{lon},{lat},0" for lat, lon in nofly + nofly[:1])
    kml.write_text(
        '<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f'<Placemark><name>survey</name><Polygon><outerBoundaryIs><LinearRing><coordinates>{coords}'
        '</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>'
        f'<Placemark><name>no-fly</name><Polygon><outerBoundaryIs><LinearRing><coordinates>{nf}'
        '</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></Document></kml>')
    geo = tmp_path / "survey.geojson"
    geo.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "survey"},
         "geometry": {"type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in pts]]}},
        {"type": "Feature", "properties": {"no_fly": True},
         "geometry": {"type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in nofly]]}}]}))
    plan = tmp_path / "survey.plan"
    plan.write_text(json.dumps({"fileType": "Plan", "geoFence": {"version": 2, "polygons": [
        {"inclusion": True, "polygon": pts, "version": 1},
        {"inclusion": False, "polygon": nofly, "version": 1}]}}))
    reference = site_from_dict(example, "inline")
    for path in (kml, geo, plan):
        d = copy.deepcopy(example)
        d["area"] = {"file": str(path)}
        d["no_fly"] = []
        site = site_from_dict(d, str(path))
        assert site.area == pytest.approx(reference.area, abs=1e-6), path
        assert len(site.no_fly) == 1, path
        assert site.no_fly[0] == pytest.approx(reference.no_fly[0], abs=1e-6), path


def edit(example, path, value):
    d = copy.deepcopy(example)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, key, words", [
    (("tags", 1, "carrier_hz"), KeyError, "tags[1].carrier_hz", "missing"),
    (("tags", 0, "collar"), "acme_9000", "tags[0].collar", "unknown collar model"),
    (("tags", 3, "mode"), "mortality", "tags[3].mode", "no 'mortality' rate"),
    (("tags", 1, "carrier_hz"), 150.0205e6, "tags[1].carrier_hz", "Hz apart"),
    (("radio", "center_freq_hz"), 150.2e6, "tags[0].carrier_hz", "outside centre"),
    (("tags", 4, "name"), "tag0", "tags[4].name", "used twice"),
    (("radio", "gain_db"), 90, "radio.gain_db", "<= 76"),
    (("radio", "antenna"), "RX1", "radio.antenna", "one of"),
    (("mavlink", "autopilot"), "inav", "mavlink.autopilot", "one of"),
    (("mavlink", "signing_key_file"), "nowhere.key", "mavlink.signing_key_file", "no such file"),
    (("mavlink", "enable_commander"), "yes", "mavlink.enable_commander", "true or false"),
    (("planner", "flight_time_s"), -5, "planner.flight_time_s", "> 0"),
    (("planner", "budget"), 5, "planner.budget", "unknown key"),
    (("altitude_m", ), float("nan"), "altitude_m", "finite"),
    (("origin", ), KeyError, "origin", "missing"),
    (("area", "polygon", 1), [-34.44, 1148.73], "area.polygon[1]", "<= 180"),
    (("limits", "alt_max_m"), 30, "limits.alt_max_m", "not above the flight altitude"),
    (("limits", "alt_min_m"), 60, "limits.alt_min_m", "not below alt_max_m"),
    (("limits", "horiz_max_m"), "far", "limits.horiz_max_m", "number"),
])
def test_bad_values_are_one_line_errors_naming_the_key(example, path, value, key, words):
    with pytest.raises(SiteError) as err:
        site_from_dict(edit(example, path, value), "site.yaml")
    text = str(err.value)
    assert f"key '{key}'" in text and words in text and "\n" not in text, text
    assert text.startswith("site.yaml: ")


def test_crossing_or_swapped_polygons_are_refused(example):
    crossing = edit(example, ("area", "polygon"), [ring(example)[i] for i in (0, 2, 1, 3)])
    with pytest.raises(SiteError, match="edges cross"):
        site_from_dict(crossing, "site.yaml")
    swapped = edit(example, ("area", "polygon"), [[lon, lat] for lat, lon in ring(example)])
    with pytest.raises(SiteError, match=r"key 'area.polygon\[\d\]'|latitude and longitude"):
        site_from_dict(swapped, "site.yaml")
    far = edit(example, ("origin",), {"lat_deg": -35.0, "lon_deg": 148.72})
    with pytest.raises(SiteError, match="key 'origin'.*km from the area"):
        site_from_dict(far, "site.yaml")


def test_file_errors_name_the_file(tmp_path, example):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tags: [\n")
    with pytest.raises(SiteError, match="bad.yaml: line .* not valid YAML"):
        load_site(str(bad))
    with pytest.raises(SiteError, match="missing.yaml"):
        load_site(str(tmp_path / "missing.yaml"))
    d = edit(example, ("area",), {"file": str(tmp_path / "none.kml")})
    with pytest.raises(SiteError, match="key 'area.file'.*none.kml"):
        site_from_dict(d, "site.yaml")
    txt = tmp_path / "survey.txt"
    txt.write_text("x")
    with pytest.raises(SiteError, match="expected a .kml, .geojson or .plan"):
        site_from_dict(edit(example, ("area",), {"file": str(txt)}), "site.yaml")


def test_reach_is_the_farthest_vertex_from_home():
    site = load_site(EXAMPLE)
    assert site.reach_m() == pytest.approx(math.hypot(1002.0, 998.4), abs=3.0)


def test_the_planner_of_the_example_site_searches_its_polygon_and_keeps_out_of_its_zone():
    """What `gyrocopter fly` hands the planner block (planner_block.region_options of the
    options cli/fly.py writes): the search flies the polygon and around the no-fly zone;
    the check says so (site items pass)."""
    import numpy as np
    from gnuradio.gyrocopter.analysis.preflight import site_items
    from gnuradio.gyrocopter.cli.fly import flowgraph_options
    from gnuradio.gyrocopter.planner_block import region_options
    from gnuradio.gyrocopter.core.polygon import point_in_polygon as inside
    from gnuradio.gyrocopter.planning.informative import make_planner
    from gnuradio.gyrocopter.sim.vehicle import MultirotorModel
    site = load_site(EXAMPLE)
    opts = dict(o[2:].split("=", 1) for o in flowgraph_options(site, "rec"))
    planner = make_planner(mode="informative", speed=10.0, area=site.area,
                           altitude=40.0, **region_options(opts["area-polygon-enu"],
                                                           opts["no-fly-enu"]))
    zone = planner.region.zones[0]
    v = MultirotorModel(x=0.0, y=0.0, z=40.0)          # take-off at home, the polygon's corner
    xy = []
    for k in range(7000):                              # 700 s of search
        t = 0.1 * k
        sp = planner.setpoint(dict(v.pose(), time=t), t)
        v.command(sp["vx"], sp["vy"], sp["vz"], sp["yaw_rate"])
        v.step(0.1)
        xy.append((v.x, v.y))
    xy = np.array(xy)
    assert not np.any(inside(xy[:, 0], xy[:, 1], zone))
    assert planner.region.clearance(xy[30:]).min() > 0.0       # inside once off the corner
    # the lane through the zone (x = 900 m) was flown on both sides of it
    lane = np.abs(xy[:, 0] - 900.0) < 5.0
    assert np.any(lane & (xy[:, 1] > 950.0)) and np.any(lane & (xy[:, 1] < 770.0))
    items = {i["item"]: i for i in site_items(site)}
    assert items["area"]["status"] == "pass" and items["no-fly 0"]["status"] == "pass"
    assert "keeps out" in items["no-fly 0"]["detail"]


def test_guided_limits_horizontal_is_auto_unless_given(example):
    # ArduPilot's DO_GUIDED_LIMITS (docs/field.md "Autopilot backstops"): the example
    # gives 1500 m; without it the commander takes it from the area at the hand-over
    assert site_from_dict(example, "site.yaml").limits["horiz_max_m"] == 1500.0
    for value in (KeyError, "auto"):
        site = site_from_dict(edit(example, ("limits", "horiz_max_m"), value), "site.yaml")
        assert site.limits["horiz_max_m"] is None
    from gnuradio.gyrocopter.cli.fly import guided_limits_option
    assert guided_limits_option(site) == "1200,10,60,auto"
    px4 = site_from_dict(edit(example, ("mavlink", "autopilot"), "px4"), "site.yaml")
    assert guided_limits_option(px4) == ""
