"""CRLB rotation-speed study (analysis/crlb.py, `gyrocopter crlb`).

The bound is checked against an independent computation of the Fisher
information: a numerical (central-difference) Jacobian of the full
differenced measurement function built here from the geometry of the
paper's scenario, core.frames.relative_bearing and the pattern's gain table
(no analytic derivative), combined with the window covariances of paper
eq. (norm_likelihood).
"""
import json
import os

import numpy as np
import pytest

from gnuradio.gyrocopter.analysis import crlb
from gnuradio.gyrocopter.cli.main import main
from gnuradio.gyrocopter.core.antenna import AntennaPattern
from gnuradio.gyrocopter.core.frames import relative_bearing

SIGMA = 4.0
R = 50.0
VR_DEG = 3.6


def scenario_poses(n, rotation_deg, phi0_deg=0.0):
    """Vehicle circling the origin clockwise from north; heading chosen so the
    relative bearing starts at phi0 and falls by rotation_deg per sample."""
    k = np.arange(n)
    alpha = np.radians(VR_DEG) * k
    ux, uy = R * np.sin(alpha), R * np.cos(alpha)
    heading = np.arctan2(-ux, -uy) - np.radians(phi0_deg) + np.radians(rotation_deg) * k
    return ux, uy, heading


def gains(pattern, p, poses):
    ux, uy, heading = poses
    return pattern.gain_db(relative_bearing(p[0], p[1], ux, uy, heading))


def numerical_jacobian(fun, p0, step=0.2):
    cols = []
    for i in range(2):
        dp = np.zeros(2)
        dp[i] = step
        cols.append((fun(p0 + dp) - fun(p0 - dp)) / (2 * step))
    return np.stack(cols, axis=1)


def difference_matrix(n):
    return np.eye(n - 1, n, k=1) - np.eye(n - 1, n)


def smooth_h_like_pattern(n=3600):
    """Analytic two-lobe pattern with a 10 dB front-to-back ratio and
    ~-27 dB side nulls: as directional as the H antenna, but smooth at the
    table's grid scale, so a central-difference Jacobian of gain_db is
    accurate (the bundled table has 0.1-deg steps from rounded angles)."""
    phi = np.arange(n) * 2 * np.pi / n
    amp2 = (np.cos(phi) * (1.0 + 0.52 * np.cos(phi))) ** 2 + 0.005
    g = 10 * np.log10(amp2)
    return AntennaPattern(g - g.max() + 6.15, name="smooth_h_like")


@pytest.fixture(scope="module", params=["smooth_h_like", "cardioid"])
def h_antenna(request):
    if request.param == "cardioid":
        return AntennaPattern.cardioid(front_to_back_db=10.0)
    return smooth_h_like_pattern()


@pytest.mark.parametrize("rotation", [17.0, 40.0, 75.0, 200.0])
def test_paper_fim_matches_finite_difference_m2(h_antenna, rotation):
    n = 150
    poses = scenario_poses(n, rotation)
    diffs = lambda p: np.diff(gains(h_antenna, p, poses))
    jac = numerical_jacobian(diffs, np.zeros(2))                 # (n-1, 2)
    fim_ref = jac.T @ jac / (2 * SIGMA ** 2)                     # independent windows, 2 sigma^2
    setup = crlb.CrlbSetup(n_phases=1, sigma_db=SIGMA)
    fim = crlb.cumulative_information(h_antenna, setup, rotation, n)[-1]
    np.testing.assert_allclose(fim, fim_ref, rtol=0.01, atol=1e-3 * np.abs(fim_ref).max())


def test_paper_fim_m3_uses_tridiagonal_window_covariance(h_antenna):
    n, m, rotation = 120, 3, 50.0
    poses = scenario_poses(n, rotation)
    jac = numerical_jacobian(lambda p: np.diff(gains(h_antenna, p, poses)), np.zeros(2))
    sigma_w = SIGMA ** 2 * np.array([[2.0, -1.0], [-1.0, 2.0]])
    inv = np.linalg.inv(sigma_w)
    fim_ref = sum(jac[t:t + 2].T @ inv @ jac[t:t + 2] for t in range(n - 2))
    setup = crlb.CrlbSetup(n_phases=1, m=m)
    fim = crlb.cumulative_information(h_antenna, setup, rotation, n)[-1]
    np.testing.assert_allclose(fim, fim_ref, rtol=0.01, atol=1e-3 * np.abs(fim_ref).max())


def test_exact_fim_matches_correlated_likelihood(h_antenna):
    n, rotation = 80, 40.0
    poses = scenario_poses(n, rotation)
    jac = numerical_jacobian(lambda p: np.diff(gains(h_antenna, p, poses)), np.zeros(2))
    d = difference_matrix(n)
    cov = SIGMA ** 2 * d @ d.T                                   # tridiagonal, all windows
    fim_ref = jac.T @ np.linalg.solve(cov, jac)
    setup = crlb.CrlbSetup(n_phases=1, differencing="exact")
    fim = crlb.cumulative_information(h_antenna, setup, rotation, n)[-1]
    np.testing.assert_allclose(fim, fim_ref, rtol=0.01, atol=1e-3 * np.abs(fim_ref).max())


def test_dual_antenna_matches_finite_difference(h_antenna):
    n = 100
    setup = crlb.CrlbSetup(n_phases=1)
    # heading fixed against north: relative bearing drifts with the orbit
    k = np.arange(n)
    alpha = np.radians(VR_DEG) * k
    ux, uy = R * np.sin(alpha), R * np.cos(alpha)
    heading = np.full(n, np.pi)
    omni = AntennaPattern.omni()
    meas = lambda p: (h_antenna.gain_db(relative_bearing(p[0], p[1], ux, uy, heading))
                      - omni.gain_db(relative_bearing(p[0], p[1], ux, uy, heading)))
    jac = numerical_jacobian(meas, np.zeros(2))
    fim_ref = jac.T @ jac / (2 * SIGMA ** 2)
    fim = crlb.dual_antenna_information_per_sample(h_antenna, setup, n) * n
    np.testing.assert_allclose(fim, fim_ref, rtol=0.01, atol=1e-3 * np.abs(fim_ref).max())


def test_no_rotation_gives_no_information(h_antenna):
    # hovering (no orbit) without rotating: every difference is pure noise
    still = crlb.CrlbSetup(orbit_rate_deg_s=0.0, n_phases=1)
    fim = crlb.cumulative_information(h_antenna, still, 0.0, 200)[-1]
    assert np.allclose(fim, 0.0)
    assert np.isinf(crlb.det_crlb(fim))
    # orbiting: only the slow turn of the line of sight informs, orders of
    # magnitude less than rotating
    setup = crlb.CrlbSetup(n_phases=36)
    at_zero = crlb.steady_state_det_crlb(h_antenna, setup, 0.0)
    at_40 = crlb.steady_state_det_crlb(h_antenna, setup, 40.0)
    assert at_zero > 1e3 * at_40


def test_full_turn_per_sample_equals_no_rotation(h_antenna):
    setup = crlb.CrlbSetup(n_phases=36)
    a = crlb.steady_state_det_crlb(h_antenna, setup, 0.0)
    b = crlb.steady_state_det_crlb(h_antenna, setup, 360.0)
    assert b == pytest.approx(a, rel=1e-6)
    c = crlb.steady_state_det_crlb(h_antenna, setup, 75.0)
    d = crlb.steady_state_det_crlb(h_antenna, setup, 435.0)
    assert d == pytest.approx(c, rel=1e-6)


def test_rotation_beats_dual_antenna_above_a_crossing():
    h_antenna = AntennaPattern.load(None)          # the bundled H antenna
    setup = crlb.CrlbSetup(n_phases=72)
    degrees = np.arange(0.0, 181.0, 5.0)
    curve = crlb.rotation_sweep(h_antenna, setup, degrees)
    dual = crlb.dual_antenna_det_crlb(h_antenna, setup)
    cross = crlb.dual_crossing(degrees, curve, dual)
    assert cross is not None and 0.0 < cross < 60.0
    # below the crossing dual is better, somewhat above it gyration is
    assert curve[degrees == 0.0][0] > dual
    assert np.all(curve[(degrees > cross + 5) & (degrees < 150)] < dual)
    opt_deg, opt_det = crlb.optimum(degrees, curve)
    assert opt_det <= curve.min() * (1 + 1e-9) and cross < opt_deg < 180.0


def test_deep_nulls_are_handled_explicitly():
    ideal = AntennaPattern.load("h_antenna_ideal")
    raw = crlb.CrlbSetup(n_phases=36, null_handling="none")
    floored = crlb.CrlbSetup(n_phases=36, null_handling="missing", null_floor_db=25.0)
    clipped = crlb.CrlbSetup(n_phases=36, null_handling="clip", null_floor_db=25.0)
    stats = crlb.null_statistics(ideal, floored)
    assert stats["pattern_min_db_below_peak"] > 100.0
    assert stats["fraction_of_bearings_below_floor"] > 0.0
    d_raw = crlb.steady_state_det_crlb(ideal, raw, 60.0)
    d_missing = crlb.steady_state_det_crlb(ideal, floored, 60.0)
    d_clip = crlb.steady_state_det_crlb(ideal, clipped, 60.0)
    # unfloored, the -120 dB nulls' dB slope dominates: a far smaller bound
    assert d_raw < d_missing / 10.0
    assert np.isfinite(d_missing) and np.isfinite(d_clip)
    # samples in the floor carry no information: the bound is not below the raw one
    assert d_clip >= d_raw


def test_bad_setup_names_the_parameter():
    with pytest.raises(ValueError, match="sigma_db"):
        crlb.CrlbSetup(sigma_db=0.0).validate()
    with pytest.raises(ValueError, match="null_handling"):
        crlb.CrlbSetup(null_handling="ignore").validate()
    with pytest.raises(FileNotFoundError, match="no_such_pattern.csv"):
        AntennaPattern.load("/tmp/no_such_pattern.csv")


def test_cli_json_plots_and_no_silent_overwrite(tmp_path, capsys):
    out = tmp_path / "crlb"
    argv = ["crlb", "-o", str(out), "--step-deg", "10", "--phases", "24",
            "--time-samples", "60", "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("pattern", "optimum_deg_per_sample", "dual_crossing_deg_per_sample",
                "curve", "dual_det_crlb"):
        assert key in result
    assert os.path.basename(result["pattern"]) == "h_antenna.csv"
    assert len(result["curve"]) == 37 and result["curve"][0][0] == 0.0
    assert result["null_handling"]["mode"] == "missing"
    assert 0.0 < result["optimum_deg_per_sample"] < 360.0
    for name in ("crlb_steady.png", "crlb_time.png", "crlb_curve.csv", "crlb.md", "crlb.json"):
        assert (out / name).stat().st_size > 0
    # a second run must refuse the non-empty folder, and --force allows it
    assert main(argv) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(argv + ["--force", "--no-plots"]) == 0


def test_cli_rejects_missing_pattern_file(tmp_path, capsys):
    rc = main(["crlb", "-o", str(tmp_path / "x"), "--pattern", str(tmp_path / "nope.csv")])
    assert rc == 2
    assert "nope.csv" in capsys.readouterr().err


@pytest.mark.parametrize("drift", [0.0, 0.5, 3.0])
def test_offset_walk_fim_matches_dense_covariance(h_antenna, drift):
    n, rotation = 90, 60.0
    poses = scenario_poses(n, rotation)
    jac = numerical_jacobian(lambda p: np.diff(gains(h_antenna, p, poses)), np.zeros(2))
    d = difference_matrix(n)
    cov = SIGMA ** 2 * d @ d.T + drift ** 2 * np.eye(n - 1)      # offset random walk, dt = 1 s
    fim_ref = jac.T @ np.linalg.solve(cov, jac)
    setup = crlb.CrlbSetup(n_phases=1, differencing="offset_walk", offset_drift_db=drift)
    fim = crlb.cumulative_information(h_antenna, setup, rotation, n)
    np.testing.assert_allclose(fim[-1], fim_ref, rtol=0.01, atol=1e-3 * np.abs(fim_ref).max())
    # every prefix is the FIM of the first samples
    k = 40
    jk = jac[:k - 1]
    cov_k = cov[:k - 1, :k - 1]
    np.testing.assert_allclose(fim[k - 1], jk.T @ np.linalg.solve(cov_k, jk), rtol=0.01,
                               atol=1e-3 * np.abs(fim_ref).max())


def test_offset_drift_interpolates_between_exact_and_nothing():
    pattern = AntennaPattern.load(None)
    dets = [crlb.steady_state_det_crlb(pattern, crlb.CrlbSetup(
        n_phases=36, differencing="offset_walk", offset_drift_db=q), 60.0)
        for q in (0.0, 0.5, 2.0, 8.0)]
    exact = crlb.steady_state_det_crlb(pattern, crlb.CrlbSetup(n_phases=36, differencing="exact"), 60.0)
    assert dets[0] == pytest.approx(exact, rel=1e-6)
    assert all(a < b for a, b in zip(dets, dets[1:]))       # more drift, less information
