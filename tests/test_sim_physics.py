"""Propagation, terrain, antenna and frame physics against hand-computed values."""
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.core import frames
from gnuradio.gyrocopter.core.antenna import AntennaPattern
from gnuradio.gyrocopter.core.propagation import (fresnel_radius_m, knife_edge_loss_db,
                                                  log_distance_db, profile_terrain_loss_db,
                                                  thermal_noise_dbm)
from gnuradio.gyrocopter.core.terrain import Terrain, load_terrain


# --- path loss (paper eq. rssi_meas) ---------------------------------------------

def test_path_loss_at_d0_and_ten_d0():
    # at d0 the received power is P; every decade costs 10 n dB
    assert log_distance_db(20.0, 3.0, 1.0, 1.0) == pytest.approx(20.0)
    assert log_distance_db(20.0, 3.0, 10.0, 1.0) == pytest.approx(-10.0)
    assert log_distance_db(10.0, 2.0, 50.0, 5.0) == pytest.approx(-10.0)
    # inside d0 the model is clamped to P (no gain above the reference)
    assert log_distance_db(20.0, 3.0, 0.1, 1.0) == pytest.approx(20.0)


def test_thermal_noise_ktb():
    # -174 dBm/Hz + NF + 10 log10(B): 1 MHz, NF 0 -> -114 dBm
    assert thermal_noise_dbm(0.0, 1e6) == pytest.approx(-113.98, abs=0.01)


# --- knife-edge (paper eq. terrainloss) -------------------------------------------

def test_fresnel_radius_hand_value():
    # d1 = d2 = 0.5 km, f = 0.15 GHz, L = 1 km: 17.3 sqrt(0.25 / 0.15) = 22.33 m
    assert fresnel_radius_m(500.0, 500.0, 150e6) == pytest.approx(17.3 * math.sqrt(0.25 / 0.15))


def test_knife_edge_loss_formula_and_floor():
    f1 = 20.0
    assert knife_edge_loss_db(0.0, f1) == pytest.approx(10.0)       # grazing
    assert knife_edge_loss_db(-20.0, f1) == pytest.approx(30.0)     # blocked by one F1
    assert knife_edge_loss_db(10.0, f1) == pytest.approx(0.0)       # 0.5 F1 clearance
    assert knife_edge_loss_db(50.0, f1) == pytest.approx(0.0)       # floored at 0


def test_single_ridge_profile_loss():
    # A ridge 40 m high at 300 m from the tag on a 1 km path; tag at 1 m,
    # receiver at 31 m: line of sight at the ridge is 1 + 30 * 0.3 = 10 m, so
    # h = -30 m; F1 = 17.3 sqrt(0.3 * 0.7 / (0.15 * 1)) = 20.47 m;
    # A_d = -20 h / F1 + 10 = 39.31 dB.
    k = 99                       # interior points at 10, 20, ..., 990 m
    ground = np.zeros(k)
    ground[29] = 40.0            # the point at 300 m
    loss = profile_terrain_loss_db(ground, 1.0, 31.0, 1000.0, 150e6)
    f1 = 17.3 * math.sqrt(0.3 * 0.7 / (0.15 * 1.0))
    assert loss == pytest.approx(-20.0 * (-30.0) / f1 + 10.0, rel=1e-9)


def test_most_significant_obstruction_is_used():
    k = 99
    ground = np.zeros(k)
    ground[29] = 40.0
    ground[79] = 15.0            # a lower second ridge must not change the answer
    both = profile_terrain_loss_db(ground, 1.0, 31.0, 1000.0, 150e6)
    ground[79] = 0.0
    one = profile_terrain_loss_db(ground, 1.0, 31.0, 1000.0, 150e6)
    assert both == pytest.approx(one)
    # flat ground far below the path costs nothing
    assert profile_terrain_loss_db(np.zeros(k), 50.0, 80.0, 1000.0, 150e6) == 0.0


def test_profile_loss_vectorised_matches_loop():
    rng = np.random.default_rng(3)
    ground = rng.uniform(0, 30, (7, 20))
    tx, rx, length = rng.uniform(0, 10, 7), rng.uniform(20, 60, 7), rng.uniform(100, 900, 7)
    vec = profile_terrain_loss_db(ground, tx, rx, length, 150e6)
    loop = [profile_terrain_loss_db(ground[i], tx[i], rx[i], length[i], 150e6) for i in range(7)]
    np.testing.assert_allclose(vec, loop)


# --- terrain -------------------------------------------------------------------

def test_synthetic_terrain_seeded_and_scaled():
    area = (0.0, 500.0, 0.0, 500.0)
    a = Terrain.synthetic(area, seed=5, relief_m=70.0)
    b = Terrain.synthetic(area, seed=5, relief_m=70.0)
    c = Terrain.synthetic(area, seed=6, relief_m=70.0)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.allclose(a.heights, c.heights)
    assert a.relief_m == pytest.approx(70.0)
    assert a.height(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)   # datum: origin ground = 0


def test_terrain_bilinear_and_profile():
    # a plane h = 0.1 x + 0.2 y is reproduced exactly by bilinear lookup
    xs = np.arange(0, 101, 10.0)
    heights = 0.1 * xs[None, :] + 0.2 * xs[:, None]
    t = Terrain(heights, 0.0, 0.0, 10.0)
    assert t.height(33.0, 57.0) == pytest.approx(0.1 * 33 + 0.2 * 57)
    prof = t.profile(0.0, 0.0, 100.0, 0.0, n_points=4)
    np.testing.assert_allclose(prof, 0.1 * np.array([20.0, 40.0, 60.0, 80.0]))


def test_jacksboro_real_dem_loads():
    t = load_terrain({"type": "jacksboro", "row": 280, "col": 200}, (0, 600, 0, 600))
    assert t.resolution_m == pytest.approx(83.6, abs=1.0)
    assert t.relief_m > 10.0
    assert t.height(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="row"):
        load_terrain({"type": "jacksboro", "row": 10_000, "col": 0}, (0, 600, 0, 600))


def test_geotiff_without_rasterio_names_the_package(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "rasterio", None)   # as on a machine without it
    with pytest.raises(ImportError, match="rasterio"):
        Terrain.from_geotiff("/nonexistent.tif", (0, 100, 0, 100), (45.0, 7.0, 0.0))


# A tilted bowl h = 100 + 0.02 E + 0.05 N + 1e-4 (E^2 + N^2) (metres east /
# north of the site) written as a GeoTIFF in a projected (UTM 32N) and a
# geographic (WGS-84) CRS: read back onto the scenario's ENU grid it must be
# the same surface, zeroed at the origin, to bilinear accuracy. The curvature
# makes a misplaced grid visible: half a 30 m pixel off costs ~1.5 m at the
# area's edge, while bilinear steps cost h'' dx^2 / 8 = 0.02 m per axis.
SITE = (45.0, 9.0, 0.0)   # lat, lon, alt: UTM zone 32 (central meridian 9 E)


def _plane(e, n):
    return 100.0 + 0.02 * e + 0.05 * n + 1e-4 * (e * e + n * n)


def _write_plane_geotiff(path, crs):
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin
    from rasterio.warp import transform as warp_transform
    from gnuradio.gyrocopter.core.frames import geodetic_to_enu
    if crs == "EPSG:32632":
        cx, cy = warp_transform("EPSG:4326", crs, [SITE[1]], [SITE[0]])
        res, half = 30.0, 1500.0
        tr = from_origin(cx[0] - half, cy[0] + half, res, res)
    else:
        res, half = 0.0003, 0.02        # degrees: ~33 m x 23 m pixels
        tr = from_origin(SITE[1] - half, SITE[0] + half, res, res)
    n = int(round(2 * half / res))
    cols, rows = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    px, py = tr * (cols, rows)
    lon, lat = warp_transform(crs, "EPSG:4326", px.ravel(), py.ravel())
    e, nn, _ = geodetic_to_enu(np.array(lat), np.array(lon), np.zeros(len(lat)), *SITE)
    heights = _plane(np.asarray(e), np.asarray(nn)).reshape(n, n).astype("float32")
    with rasterio.open(path, "w", driver="GTiff", height=n, width=n, count=1, dtype="float32",
                       crs=crs, transform=tr, nodata=-9999.0) as dst:
        dst.write(heights, 1)


@pytest.mark.parametrize("crs", ["EPSG:32632", "EPSG:4326"], ids=["projected_utm", "geographic"])
def test_geotiff_dem_is_reprojected_to_enu(tmp_path, crs):
    path = str(tmp_path / "site.tif")
    _write_plane_geotiff(path, crs)
    area = (-500.0, 500.0, -400.0, 600.0)
    t = load_terrain({"type": "geotiff", "path": path, "resolution_m": 10.0}, area, origin=SITE)
    e = np.linspace(area[0], area[1], 17)
    n = np.linspace(area[2], area[3], 13)
    ge, gn = np.meshgrid(e, n)
    expected = _plane(ge, gn) - _plane(0.0, 0.0)       # zeroed at the origin
    got = t.height(ge.ravel(), gn.ravel()).reshape(ge.shape)
    # two bilinear steps (raster, then ENU grid) of the curvature: < 0.1 m
    np.testing.assert_allclose(got, expected, atol=0.1)
    assert t.height(0.0, 0.0) == pytest.approx(0.0, abs=1e-6)


def test_geotiff_that_misses_the_area_is_refused_naming_the_file(tmp_path):
    path = str(tmp_path / "site.tif")
    _write_plane_geotiff(path, "EPSG:32632")
    with pytest.raises(ValueError, match="site.tif.*does not cover"):
        load_terrain({"type": "geotiff", "path": path}, (0.0, 5000.0, 0.0, 5000.0), origin=SITE)


def test_scenario_names_a_geotiff_relative_to_its_file(tmp_path):
    from gnuradio.gyrocopter.core.scenario import ScenarioError, load_scenario
    from gnuradio.gyrocopter.sim.pulse_level import PulseLevelSimulator
    _write_plane_geotiff(str(tmp_path / "dem.tif"), "EPSG:4326")
    text = (f"name: site\norigin: {{lat_deg: {SITE[0]}, lon_deg: {SITE[1]}}}\n"
            "area: {xmin: -300, xmax: 300, ymin: -300, ymax: 300}\n"
            "terrain: {type: geotiff, path: dem.tif}\n"
            "tags: [{freq_hz: 150.1e6, x: 100, y: 100}]\n")
    (tmp_path / "site.yaml").write_text(text)
    sc = load_scenario(str(tmp_path / "site.yaml"))
    sim = PulseLevelSimulator(sc)
    assert sim.terrain.height(200.0, 0.0) == pytest.approx(0.02 * 200.0 + 1e-4 * 200.0**2, abs=0.1)
    (tmp_path / "bad.yaml").write_text(text.replace("dem.tif", "missing.tif"))
    with pytest.raises(ScenarioError, match="terrain.path"):
        load_scenario(str(tmp_path / "bad.yaml"))


# --- antenna ---------------------------------------------------------------------

def test_h_antenna_front_to_back():
    # the H antenna of the paper: 10 dB front-to-back (data/antenna/README.md)
    p = AntennaPattern.load("default")
    front, back = p.gain_db(np.array([0.0, math.pi]))
    assert front - back == pytest.approx(10.0, abs=0.3)
    assert front == pytest.approx(p.max_gain_db, abs=0.01)


# --- frames ----------------------------------------------------------------------

def test_geodetic_enu_round_trip_and_scale():
    lat0, lon0, alt0 = -34.44, 148.72, 480.0
    e, n, u = np.array([0.0, 1000.0, -250.0]), np.array([0.0, 500.0, 800.0]), np.array([0.0, 80.0, 10.0])
    lat, lon, alt = frames.enu_to_geodetic(e, n, u, lat0, lon0, alt0)
    e2, n2, u2 = frames.geodetic_to_enu(lat, lon, alt, lat0, lon0, alt0)
    np.testing.assert_allclose(e2, e, atol=1e-3)
    np.testing.assert_allclose(n2, n, atol=1e-3)
    np.testing.assert_allclose(u2, u, atol=1e-3)
    # 1 km north is about 1/111 deg of latitude (meridian radius at -34.4 deg)
    lat1, _, _ = frames.enu_to_geodetic(0.0, 1000.0, 0.0, lat0, lon0, alt0)
    assert float(lat1) - lat0 == pytest.approx(1000.0 / 110_930.0, rel=2e-3)


def test_ned_enu_round_trip():
    x, y, z = frames.ned_to_enu(10.0, 20.0, -30.0)      # north 10, east 20, up 30
    assert (x, y, float(z)) == (20.0, 10.0, 30.0)
    n, e, d = frames.enu_to_ned(x, y, z)
    assert (n, e, float(d)) == (10.0, 20.0, -30.0)


def test_heading_convention():
    # vehicle at origin heading north; a tag due east is at Phi = +90 deg
    # (clockwise), due west at -90 deg; heading east puts the east tag ahead
    assert frames.relative_bearing(100.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(math.pi / 2)
    assert frames.relative_bearing(-100.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(-math.pi / 2)
    assert frames.relative_bearing(100.0, 0.0, 0.0, 0.0, math.pi / 2) == pytest.approx(0.0)
