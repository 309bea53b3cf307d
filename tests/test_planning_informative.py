"""The information-driven planner (planning/informative.py, mode "informative";
docs/planner.md "Informative planner"): exact subset tours against brute force, the
orbit and circle geometry, the stand-off Fisher information of analysis/crlb.py,
parameter checks, and closed-loop missions at pulse level (fence, speed, yaw rate,
determinism, the search before any tag is heard)."""
import dataclasses
import itertools
import math

import numpy as np
import pytest

from gnuradio.gyrocopter.analysis import crlb
from gnuradio.gyrocopter.core.scenario import default_scenario
from gnuradio.gyrocopter.mission.pulse_engine import ClosedLoopMission, run_mission
from gnuradio.gyrocopter.planning.informative import (EXACT_TOUR_MAX, InformativePlanner,
                                                      SubsetTours, circle_distance,
                                                      heuristic_order, make_planner,
                                                      orbit_directions)
from gnuradio.gyrocopter.planning.planner import GYRATING_MODES, Planner

AREA = (0.0, 1000.0, 0.0, 1000.0)
FAST = {"n_particles": 1000}


# --- subset tours (Held-Karp) ---------------------------------------------------------

def tour_length(start, between, order):
    return start[order[0]] + sum(between[a, b] for a, b in zip(order, order[1:]))


def brute_force(start, between, members):
    """(length, order) of the shortest open tour from a point over ``members``."""
    best = min(itertools.permutations(members), key=lambda o: tour_length(start, between, o))
    return tour_length(start, between, best), best


def random_instance(rng, n, n_starts=4):
    """Circles as the planner builds them (circle_distance between their centres, so
    asymmetric: the distance from centre i to circle j), plus a few start points."""
    centres = rng.uniform(0.0, 1000.0, (n, 2))
    radii = rng.uniform(0.0, 120.0, n)
    between = circle_distance(centres, centres, radii)
    starts = circle_distance(rng.uniform(-100.0, 1100.0, (n_starts, 2)), centres, radii)
    return between, starts


def members_of(mask, n):
    return [k for k in range(n) if (mask >> k) & 1]


@pytest.mark.parametrize("n", range(2, EXACT_TOUR_MAX + 1))
def test_subset_tours_equal_brute_force(n):
    rng = np.random.default_rng(100 + n)
    between, starts = random_instance(rng, n)
    tours = SubsetTours(between)
    assert tours.exact
    masks = rng.integers(1, 1 << n, size=len(starts))
    masks[0] = (1 << n) - 1                                    # the full set once
    costs = tours.cost(starts, masks)
    orders = tours.orders(starts, masks)
    for i, mask in enumerate(masks):
        members = members_of(int(mask), n)
        best, _ = brute_force(starts[i], between, members)
        assert costs[i] == pytest.approx(best, rel=1e-12, abs=1e-9)
        order = [int(j) for j in orders[i] if j >= 0]
        assert sorted(order) == members and np.all(orders[i, len(order):] == -1)
        assert tour_length(starts[i], between, order) == pytest.approx(best, rel=1e-12, abs=1e-9)
        # the first circle of a shortest tour: a tour that begins there is optimal
        first = tours.first(starts[i], int(mask))
        assert first in members
        rest = [k for k in members if k != first]
        begun = min((tour_length(starts[i], between, (first,) + o)
                     for o in itertools.permutations(rest)), default=starts[i][first])
        assert begun == pytest.approx(best, rel=1e-12, abs=1e-9)


def test_subset_tours_empty_mask_costs_nothing():
    rng = np.random.default_rng(7)
    for n in (3, EXACT_TOUR_MAX + 2):                          # exact and heuristic
        between, starts = random_instance(rng, n, n_starts=2)
        tours = SubsetTours(between)
        assert np.array_equal(tours.cost(starts, [0, 0]), [0.0, 0.0])
        assert np.all(tours.orders(starts, [0, 0]) == -1)


def nearest_neighbour_length(start, between):
    n = len(start)
    order = [int(np.argmin(start))]
    while len(order) < n:
        left = [j for j in range(n) if j not in order]
        order.append(min(left, key=lambda j: between[order[-1], j]))
    return tour_length(start, between, order)


@pytest.mark.parametrize("n", [8, 9, 10])
def test_heuristic_order_is_a_permutation_no_longer_than_nearest_neighbour(n):
    rng = np.random.default_rng(200 + n)
    for _ in range(3):
        between, starts = random_instance(rng, n, n_starts=1)
        order = heuristic_order(starts[0], between)
        assert sorted(order.tolist()) == list(range(n))
        assert tour_length(starts[0], between, order) <= \
            nearest_neighbour_length(starts[0], between) + 1e-9
        tours = SubsetTours(between)
        assert not tours.exact
        full = (1 << n) - 1
        row = tours.orders(starts, [full])[0]
        assert sorted(row.tolist()) == list(range(n))          # every circle, once
        assert tours.first(starts[0], full) == row[0]
        # cost() is the length of the tour orders() gives, for any subset
        _, many = random_instance(rng, n, n_starts=6)
        masks = rng.integers(1, 1 << n, size=6)
        for start, mask, order in zip(many, masks, tours.orders(many, masks)):
            order = [int(j) for j in order if j >= 0]
            assert sorted(order) == members_of(int(mask), n)
            assert tours.cost(start[None, :], [mask])[0] == \
                pytest.approx(tour_length(start, between, order), rel=1e-12)
            assert tours.first(start, int(mask)) == order[0]


# --- geometry ------------------------------------------------------------------------

def test_orbit_directions_are_unit_tangents_turned_by_asin_r_over_d():
    rng = np.random.default_rng(3)
    positions = rng.uniform(0.0, 1000.0, (200, 2))
    centres = rng.uniform(0.0, 1000.0, (200, 2))
    radii = rng.uniform(0.0, 300.0, 200)
    for sides in (1.0, -1.0):
        u = orbit_directions(positions, centres, radii, sides)
        assert np.allclose(np.hypot(u[:, 0], u[:, 1]), 1.0)
        los = centres - positions
        d = np.hypot(los[:, 0], los[:, 1])
        outside = d > radii
        # signed angle from the line of sight to the direction, clockwise positive
        # (heading convention: x east, y north)
        cross = los[:, 0] * u[:, 1] - los[:, 1] * u[:, 0]        # > 0: u left of los
        angle = np.arctan2(-cross, np.einsum("ij,ij->i", los, u))
        expected = sides * np.arcsin(radii[outside] / d[outside])
        assert np.allclose(angle[outside], expected, atol=1e-9)
        # inside the circle it turns more than a right angle: away from the centre
        inside = ~outside
        assert inside.sum() > 10
        assert np.all(np.einsum("ij,ij->i", los[inside], u[inside]) < 1e-9)


def test_circle_distance_is_zero_inside_and_gap_outside():
    centres = np.array([[0.0, 0.0], [100.0, 0.0]])
    radii = np.array([10.0, 50.0])
    points = np.array([[0.0, 0.0], [5.0, 5.0], [30.0, 40.0], [100.0, 49.0]])
    d = circle_distance(points, centres, radii)
    assert d.shape == (4, 2)
    assert d[0, 0] == d[1, 0] == 0.0 and d[3, 1] == 0.0
    assert d[2, 0] == pytest.approx(50.0 - 10.0)
    assert d[0, 1] == pytest.approx(100.0 - 50.0)


# --- stand-off information (analysis/crlb.py) ----------------------------------------

def test_standoff_information_is_across_the_line_of_sight_only():
    rng = np.random.default_rng(5)
    dx, dy = rng.uniform(-500.0, 500.0, (2, 50))
    spread = rng.uniform(0.0, 100.0, 50)
    kappa = 80.0
    j = crlb.standoff_bearing_information(kappa, dx, dy, spread)
    assert j.shape == (50, 2, 2) and np.allclose(j, np.swapaxes(j, 1, 2))
    los = np.stack((dx, dy), axis=1)
    assert np.allclose(np.einsum("nij,nj->ni", j, los), 0.0, atol=1e-12)
    rho2 = dx * dx + dy * dy
    trace = j[:, 0, 0] + j[:, 1, 1]
    assert np.allclose(trace, kappa * rho2 / (rho2 + spread ** 2) ** 2, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(j)[:, 0] > -1e-15)       # positive semi-definite


def test_standoff_information_without_spread_is_kappa_grad_bearing_squared():
    """s = 0: J = kappa grad(phi) grad(phi)^T with phi the bearing (clockwise from north) of
    the source seen from the vehicle; the gradient taken numerically here."""
    kappa, src = 50.0, np.array([130.0, -70.0])
    bearing = lambda p: math.atan2(p[0], p[1])
    h = 1e-4
    grad = np.array([(bearing(src + e) - bearing(src - e)) / (2 * h)
                     for e in (np.array([h, 0.0]), np.array([0.0, h]))])
    j = crlb.standoff_bearing_information(kappa, src[0], src[1], 0.0)
    assert np.allclose(j, kappa * np.outer(grad, grad), rtol=1e-6)


def test_information_per_pulse_peaks_at_the_belief_spread():
    for s in (15.0, 60.0, 240.0):
        rho = np.linspace(0.05 * s, 5.0 * s, 20001)
        j = crlb.standoff_bearing_information(1.0, rho, np.zeros_like(rho), s)
        best = rho[np.argmax(j[:, 0, 0] + j[:, 1, 1])]
        assert best == pytest.approx(s, rel=1e-3)
        assert crlb.most_informative_standoff_m(s) == s
        assert crlb.most_informative_standoff_m(s, min_radius_m=2 * s) == 2 * s


def test_boresight_information_has_the_position_block_of_the_standoff_information():
    rng = np.random.default_rng(11)
    dx, dy = rng.uniform(-400.0, 400.0, (2, 30))
    spread = rng.uniform(0.0, 80.0, 30)
    j3 = crlb.standoff_bearing_boresight_information(60.0, dx, dy, spread)
    assert j3.shape == (30, 3, 3) and np.allclose(j3, np.swapaxes(j3, 1, 2))
    assert np.allclose(j3[:, :2, :2], crlb.standoff_bearing_information(60.0, dx, dy, spread))
    # a boresight error b looks like a shift of rho b across the line of sight, so the
    # direction (d_perp, -1) of (position, b) is unobserved by each view
    blind = np.stack((dy, -dx, -np.ones_like(dx)), axis=1)
    assert np.allclose(np.einsum("nij,nj->ni", j3, blind), 0.0, atol=1e-12)


def test_marginal_information_without_boresight_doubt_is_todays():
    """sd -> 0: the Schur complement is the position information alone (the planner's
    information before the boresight state), and the planner scores the same."""
    rng = np.random.default_rng(12)
    dx, dy = rng.uniform(-300.0, 300.0, (2, 20))
    j3 = crlb.standoff_bearing_boresight_information(60.0, dx, dy, 40.0).sum(axis=0)
    j2 = crlb.standoff_bearing_information(60.0, dx, dy, 40.0).sum(axis=0)
    assert np.allclose(crlb.marginal_position_information(j3, 0.0), j2, rtol=1e-12, atol=0)
    assert np.allclose(crlb.marginal_position_information(j3, 1e-7), j2, rtol=1e-6)
    # a prior on b can only lose position information, never add it
    for sd_deg in (1.0, 5.0, 30.0):
        lost = j2 - crlb.marginal_position_information(j3, math.radians(sd_deg))
        assert np.linalg.eigvalsh(lost)[0] > -1e-12
    here = np.array([500.0, 100.0])
    means = np.array([[500.0, 800.0], [200.0, 300.0]])
    covs = np.array([np.diag([3600.0, 900.0]), np.diag([400.0, 2500.0])])
    velocities = np.array([[0.0, 10.0], [0.0, -10.0], [10.0, 0.0], [-7.0, 7.0]])
    plain = InformativePlanner(area=AREA, altitude=30.0)
    tiny = InformativePlanner(area=AREA, altitude=30.0, boresight_sd_deg=1e-6)
    for pl in (plain, tiny):
        pl.override_command(0.0, 0.0, 0.0)
    sit = plain.situation(here, means, covs)
    assert np.allclose(tiny.rollout(here, velocities, sit), plain.rollout(here, velocities, sit),
                       rtol=1e-6)
    assert np.allclose(tiny.score(here, velocities, sit), plain.score(here, velocities, sit),
                       rtol=1e-6, atol=1e-9)


def test_with_a_boresight_doubt_views_from_one_side_say_less_than_from_two():
    """A source at the origin seen from 100 m: ten pulses from the south only, or five
    from the south and five from the north. Without b both carry the same information
    about x (across both lines of sight); with b 20 deg uncertain, the one-sided views
    cannot tell a shift in x from b, the two-sided ones can (b turns them opposite ways)."""
    south = crlb.standoff_bearing_boresight_information(50.0, 0.0, 100.0, 0.0)
    north = crlb.standoff_bearing_boresight_information(50.0, 0.0, -100.0, 0.0)
    one_side, two_sides = 10 * south, 5 * south + 5 * north
    sd = math.radians(20.0)
    assert one_side[0, 0] == pytest.approx(two_sides[0, 0])
    one = crlb.marginal_position_information(one_side, sd)[0, 0]
    two = crlb.marginal_position_information(two_sides, sd)[0, 0]
    assert two == pytest.approx(two_sides[0, 0], rel=1e-9)      # b cancels out
    assert one < 0.1 * two
    # closer range separates them too: half the pulses from 50 m, half from 100 m
    near = crlb.standoff_bearing_boresight_information(50.0, 0.0, 50.0, 0.0)
    mixed = crlb.marginal_position_information(5 * south + 5 * near, sd)[0, 0]
    assert one < mixed


def test_rollout_with_a_boresight_doubt_predicts_a_later_localization():
    """The same beliefs and candidates: marginalising b removes information, so the
    predicted completion (in whole rollout steps) can only come later and the
    one-horizon information gain is smaller."""
    here = np.array([500.0, 100.0])
    means = np.array([[500.0, 600.0]])
    covs = np.array([np.diag([3600.0, 3600.0])])
    velocities = np.array([[0.0, 10.0], [10.0, 0.0], [0.0, -10.0]])
    plain = InformativePlanner(area=AREA, altitude=30.0)
    doubt = InformativePlanner(area=AREA, altitude=30.0, boresight_sd_deg=5.0)
    sit = plain.situation(here, means, covs)
    t_plain, t_doubt = plain.rollout(here, velocities, sit), doubt.rollout(here, velocities, sit)
    assert np.all(np.isfinite(t_doubt)) and np.all(t_doubt >= t_plain - 1e-9)
    s_plain, s_doubt = plain.score(here, velocities, sit), doubt.score(here, velocities, sit)
    assert np.all(s_doubt <= s_plain + 1e-12) and s_doubt[1] < s_plain[1]


def test_bearing_information_per_sample_of_the_bundled_antenna():
    kappa = crlb.bearing_information_per_sample(None)
    assert math.isfinite(kappa) and kappa > 0.0
    # every noise source in dB scales with sigma: information goes as 1 / sigma^2
    assert crlb.bearing_information_per_sample(None, 4.0, 40.0, 2.6) == \
        pytest.approx(kappa / 4.0, rel=1e-9)
    # no rotation (or a whole turn per sample) leaves only the slow turn of the line of
    # sight on the reference orbit: far less than gyrating
    still = crlb.bearing_information_per_sample(None, rotation_deg_per_sample=0.0)
    assert 0.0 <= still < 0.05 * kappa
    assert crlb.bearing_information_per_sample(None, rotation_deg_per_sample=360.0) == \
        pytest.approx(still, rel=1e-6)


def test_most_informative_rotation_stays_within_its_bounds():
    best, kappa = crlb.most_informative_rotation(None, 90.0, min_deg_per_sample=20.0,
                                                 step_deg=10.0)
    assert 20.0 <= best <= 90.0
    assert kappa == pytest.approx(crlb.bearing_information_per_sample(None, 2.0, best))
    for d in (20.0, 50.0, 90.0):
        assert kappa >= crlb.bearing_information_per_sample(None, 2.0, d) - 1e-12
    assert crlb.most_informative_rotation(None, 30.0, min_deg_per_sample=30.0)[0] == 30.0
    with pytest.raises(ValueError, match="max_deg_per_sample"):
        crlb.most_informative_rotation(None, 5.0, min_deg_per_sample=10.0)


# --- construction --------------------------------------------------------------------

@pytest.mark.parametrize("kw, name", [
    ({"objective": "entropy"}, "objective"), ({"rollout_done": "x"}, "rollout_done"),
    ({"n_headings": 3}, "n_headings"), ({"n_headings": 8.5}, "n_headings"),
    ({"n_headings": True}, "n_headings"), ({"n_headings": float("nan")}, "n_headings"),
    ({"n_headings": None}, "n_headings"),
    ({"tour_discount": 0.0}, "tour_discount"), ({"tour_discount": 1.5}, "tour_discount"),
    ({"tour_discount": float("nan")}, "tour_discount"),
    ({"localized_det": 0.0}, "localized_det"), ({"localized_det": -1.0}, "localized_det"),
    ({"horizon_s": 0.0}, "horizon_s"), ({"horizon_s": float("inf")}, "horizon_s"),
    ({"sample_period_s": 0.0}, "sample_period_s"), ({"time_value": -1.0}, "time_value"),
    ({"standoff_min_m": -5.0}, "standoff_min_m"), ({"rollout_s": -1.0}, "rollout_s"),
    ({"rollout_step_s": 0.0}, "rollout_step_s"), ({"bearing_kappa": 0.0}, "bearing_kappa"),
    ({"choose_yaw_rate": True, "max_yaw_rate_deg": 0.0}, "max_yaw_rate_deg"),
    ({"done_nats": -0.1}, "done_nats"), ({"speed": 0.0}, "speed"),
    ({"boresight_sd_deg": -1.0}, "boresight_sd_deg"),
    ({"boresight_sd_deg": float("nan")}, "boresight_sd_deg"),
    ({"mode": "continuous"}, "mode")])
def test_bad_parameters_name_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        InformativePlanner(**kw)


def test_make_planner_builds_the_planner_of_each_mode():
    informative = make_planner("informative", area=AREA)
    assert type(informative) is InformativePlanner and informative.mode == "informative"
    assert informative.standoff_min_m == pytest.approx(10.0 ** 2 / 4.0)   # v^2 / a_max
    for mode in ("continuous", "discretized"):
        pl = make_planner(mode, area=AREA)
        assert type(pl) is Planner and pl.mode == mode
    with pytest.raises(ValueError, match="mode"):
        make_planner("greedy")
    # Algorithm 1 takes none of the informative planner's options
    with pytest.raises(TypeError, match="localized_det"):
        make_planner("continuous", localized_det=2e4)
    with pytest.raises(TypeError, match="horizon_s"):
        Planner(mode="discretized", horizon_s=20.0)
    assert "informative" in GYRATING_MODES


def test_choose_yaw_rate_takes_the_crlb_rate_and_keeps_the_sense():
    pl = InformativePlanner(choose_yaw_rate=True, max_yaw_rate_deg=60.0, yaw_rate_deg=-40.0)
    best, kappa = crlb.most_informative_rotation(None, 60.0)
    assert pl.yaw_rate == pytest.approx(-math.radians(best))
    assert pl.kappa == pytest.approx(kappa)
    assert InformativePlanner(bearing_kappa=12.5).kappa == 12.5


# --- decisions on crafted beliefs --------------------------------------------------

def estimate(tag, x, y, t=0.0, var=400.0, localized=False, n_updates=10):
    return {"tag": tag, "time": t, "x": x, "y": y, "cov": [var, 0.0, 0.0, var],
            "det_cov": var * var, "localized": localized, "n_eff": 100.0, "n_updates": n_updates}


def pose(x, y, t, z=30.0):
    return {"time": t, "x": x, "y": y, "z": z, "yaw": 0.0}


def test_one_far_tag_is_approached_at_speed_and_every_decision_is_timed():
    pl = InformativePlanner(area=AREA, altitude=30.0)
    pl.update_estimate(estimate(0, 500.0, 900.0, var=2500.0))
    sp = None
    for k in range(60):
        sp = pl.setpoint(pose(500.0, 200.0, 0.1 * k), 0.1 * k)
        assert math.hypot(sp["vx"], sp["vy"]) <= pl.speed + 1e-9
    assert sp["mode"] == "informative" and sp["target_tag"] == 0
    # 700 m north: whatever the stand-off, the best first move closes on it
    assert sp["vy"] > 0.8 * pl.speed
    assert sp["yaw_rate"] == pytest.approx(math.radians(40.0))
    # one decision per replan_s (1 s) over 6 s, each a wall time in ms
    assert 5 <= len(pl.decision_ms) <= 7 and all(ms > 0 for ms in pl.decision_ms)


def test_beliefs_too_wide_to_score_fly_algorithm_1s_action_not_candidate_0():
    # a schema-valid covariance of 1e308 makes every candidate's score NaN; np.argmax
    # would then pick the first heading (north) whatever the tag's bearing
    pl = InformativePlanner(area=AREA, altitude=30.0)
    wide = estimate(0, 900.0, 200.0, var=1e308)
    wide["det_cov"] = 1e300                        # finite, as the schema asks
    pl.update_estimate(wide)
    for k in range(30):
        sp = pl.setpoint(pose(200.0, 200.0, 0.1 * k), 0.1 * k)
        assert all(math.isfinite(sp[key]) for key in ("vx", "vy", "vz", "yaw_rate"))
    assert pl.n_unscored >= 1
    # the tag is due east: Algorithm 1's heading, not north
    assert sp["mode"] == "informative" and sp["vx"] > 0.8 * pl.speed and abs(sp["vy"]) < 1.0


def test_a_new_tag_replans_at_once():
    pl = InformativePlanner(area=AREA, altitude=30.0, replan_s=5.0)
    pl.update_estimate(estimate(0, 500.0, 900.0))
    pl.setpoint(pose(500.0, 500.0, 0.0), 0.0)
    assert len(pl.decision_ms) == 1
    pl.setpoint(pose(500.0, 500.0, 0.1), 0.1)
    assert len(pl.decision_ms) == 1                     # held until replan_s
    pl.update_estimate(estimate(1, 500.0, 100.0, t=0.2))
    pl.setpoint(pose(500.0, 500.0, 0.2), 0.2)
    assert len(pl.decision_ms) == 2                     # the task changed


def test_candidate_velocities_headings_direct_and_tangents():
    pl = InformativePlanner(area=AREA, n_headings=8, speed=10.0)
    here, tag, r = np.array([100.0, 100.0]), np.array([100.0, 600.0]), 100.0
    c = pl.candidate_velocities(here, tag, r)
    assert c.shape == (8 + 1 + 2, 2) and np.allclose(np.hypot(c[:, 0], c[:, 1]), 10.0)
    headings = np.degrees(np.arctan2(c[:, 0], c[:, 1])) % 360.0
    assert np.allclose(headings[:8], np.arange(8) * 45.0)
    assert headings[8] == pytest.approx(0.0)                      # straight at it (north)
    alpha = math.degrees(math.asin(r / 500.0))
    assert sorted(np.round(((headings[9:] + 180.0) % 360.0) - 180.0, 9)) == \
        pytest.approx([-alpha, alpha])                            # the two tangents
    # inside the circle (or no radius) there is no tangent
    assert len(pl.candidate_velocities(here, tag, 600.0)) == 9
    assert len(pl.candidate_velocities(here, tag, 0.0)) == 9


def test_predicted_paths_ramp_at_max_accel_and_stay_in_the_fence():
    pl = InformativePlanner(area=AREA, speed=10.0, max_accel=4.0, horizon_s=10.0)
    here = np.array([500.0, 500.0])
    v = np.array([[0.0, 10.0], [10.0, 0.0]])
    paths = pl.predicted_paths(here, v)                           # from rest (no command yet)
    t = np.arange(1, 11, dtype=float)
    ramp = 10.0 / 4.0
    along = np.where(t >= ramp, 10.0 * (t - ramp / 2.0), 0.5 * 4.0 * t * t)
    assert paths.shape == (2, 10, 2)
    assert np.allclose(paths[0, :, 1] - 500.0, along) and np.allclose(paths[0, :, 0], 500.0)
    assert np.allclose(paths[1, :, 0] - 500.0, along)
    # already flying the velocity: a straight line; and the fence clips the rest
    pl.override_command(0.0, 10.0, 0.0)
    near_edge = pl.predicted_paths(np.array([1000.0, 500.0]), v[1:])
    assert np.allclose(near_edge[0, :, 0], np.minimum(1000.0 + 10.0 * t, pl.fence[1]))


def test_rollout_prefers_flying_to_the_tag():
    pl = InformativePlanner(area=AREA, altitude=30.0)
    here = np.array([500.0, 100.0])
    means = np.array([[500.0, 800.0]])
    covs = np.array([np.diag([3600.0, 3600.0])])
    sit = pl.situation(here, means, covs)
    finish = pl.rollout(here, np.array([[0.0, 10.0], [0.0, -10.0], [10.0, 0.0]]), sit)
    assert np.all(np.isfinite(finish)) and finish[0] < finish[2] < finish[1]
    spreads, radii = pl.standoff(covs)
    assert spreads[0] == pytest.approx(60.0) and radii[0] == pytest.approx(60.0)
    assert pl.standoff(np.array([np.eye(2)]))[1][0] == pl.standoff_min_m
    # a belief already below N_th has no deficit left
    assert pl.deficit(np.array([np.eye(2) * 10.0]))[0] == 0.0
    assert pl.deficit(covs, "logdet")[0] == pytest.approx(math.log(3600.0 ** 2 / 2e4))


def test_more_tags_than_the_exact_tours_take_still_plan():
    """Beyond EXACT_TOUR_MAX tags the heuristic tour is used throughout (situation, score,
    rollout): the decisions stay finite and go for a tag."""
    pl = InformativePlanner(area=AREA, altitude=30.0)
    rng = np.random.default_rng(11)
    for tag, (x, y) in enumerate(rng.uniform(100.0, 900.0, (EXACT_TOUR_MAX + 3, 2))):
        pl.update_estimate(estimate(tag, float(x), float(y), var=900.0))
    for k in range(25):
        sp = pl.setpoint(pose(500.0, 500.0, 0.1 * k), 0.1 * k)
        assert all(math.isfinite(sp[key]) for key in ("vx", "vy", "vz", "yaw_rate"))
    assert sp["mode"] == "informative" and 0 <= sp["target_tag"] < EXACT_TOUR_MAX + 3
    assert math.hypot(sp["vx"], sp["vy"]) > 0.5 * pl.speed and pl.n_nonfinite_holds == 0


# --- closed loop at pulse level ----------------------------------------------------------

@pytest.fixture(scope="module")
def edge_scenario():
    """Two tags at the east edge of the area and a launch near it: the stand-off circles
    reach outside the area, so the geofence has work to do."""
    sc = default_scenario()
    tags = [dataclasses.replace(sc.tags[0], x=990.0, y=60.0),
            dataclasses.replace(sc.tags[1], x=985.0, y=960.0)]
    return sc.replace(tags=tags, vehicle=dataclasses.replace(sc.vehicle, x=900.0, y=500.0),
                      name="edge")


def fly(mission, trace=None):
    """Step a mission to its end; (poses after each step, setpoints). ``trace`` (a list)
    gets per step (pose before it, {tag: (estimate before, n_updates after, localized
    before)})."""
    poses, setpoints = [], []
    while not mission.done:
        before = mission.vehicle.pose()
        ests = {k: mission.tracker.estimate(k) for k in range(mission.n_tags)}
        localized = [mission.localized[k] is not None for k in range(mission.n_tags)]
        mission.step()
        poses.append(mission.vehicle.pose())
        setpoints.append(mission.setpoint)
        if trace is not None:
            trace.append((before, {k: (ests[k], (mission.tracker.estimate(k) or {})
                                       .get("n_updates", 0), localized[k])
                                   for k in ests}))
    return poses, setpoints


@pytest.fixture(scope="module")
def edge_flight(edge_scenario):
    ms = ClosedLoopMission(edge_scenario, planner_mode="informative", seed=0, max_time_s=250.0,
                           tracker_overrides=FAST)
    trace = []
    poses, setpoints = fly(ms, trace)
    return ms, poses, setpoints, trace


def test_closed_loop_stays_inside_the_fence_below_the_speed_limit(edge_flight):
    ms, poses, setpoints, _ = edge_flight
    xmin, xmax, ymin, ymax = ms.planner.fence
    area = ms.scenario.area
    assert (xmin, xmax) == (area.xmin - 50.0, area.xmax + 50.0)
    x = np.array([p["x"] for p in poses])
    y = np.array([p["y"] for p in poses])
    assert x.max() > area.xmax                    # it did leave the area ...
    assert xmin <= x.min() and x.max() <= xmax and ymin <= y.min() and y.max() <= ymax
    v = ms.planner.speed
    assert max(math.hypot(s["vx"], s["vy"]) for s in setpoints) <= v + 1e-9
    assert max(math.hypot(p["vx"], p["vy"]) for p in poses) <= v + 1e-9
    assert ms.log.n_localized == 2                # ... and found both tags


def test_closed_loop_gyrates_at_the_scenario_rate(edge_flight):
    ms, poses, setpoints, _ = edge_flight
    rate = math.radians(ms.scenario.vehicle.yaw_rate_deg_s)
    modes = {s["mode"] for s in setpoints}
    assert "informative" in modes
    for s in setpoints:
        assert s["yaw_rate"] == (rate if s["mode"] in GYRATING_MODES else 0.0)
    # the vehicle follows (first-order lag, 0.3 s): after 2 s it turns at that rate
    gyrating = [p["yaw_rate"] for p, s in zip(poses[20:], setpoints[20:])
                if s["mode"] in GYRATING_MODES]
    assert np.allclose(gyrating, rate, rtol=1e-3)


def test_closed_loop_records_decision_times(edge_flight):
    ms, _, setpoints, _ = edge_flight
    r = ms.result(0.0)
    decisions = r.settings["planner_decision_ms"]
    assert decisions == ms.planner.decision_ms and len(decisions) >= 10
    assert all(d > 0.0 and math.isfinite(d) for d in decisions)
    assert all(math.isfinite(t["error_end_m"]) for t in r.tags)


def test_localized_tags_are_refined_only_near_their_estimate(edge_flight, edge_scenario):
    ms, _, _, trace = edge_flight
    limit = ms.refine_localized_m
    assert limit == 150.0
    refined = 0
    for step, (pose_before, tags) in enumerate(trace[1:], start=1):
        for tag, (est, n_after, was_localized) in tags.items():
            n_before = trace[step - 1][1][tag][1]
            if not was_localized or n_after == n_before:
                continue
            refined += 1
            # pulses of this step were heard within 1 m (one 0.1 s step at 10 m/s) of here
            gap = math.hypot(est["x"] - pose_before["x"], est["y"] - pose_before["y"])
            assert gap <= limit + 1.0
    assert refined > 0
    # without refinement a localized tag's estimate is frozen at localization
    frozen = ClosedLoopMission(edge_scenario, planner_mode="informative", seed=0,
                               max_time_s=250.0, tracker_overrides=FAST, refine_localized_m=0.0)
    frozen_trace = []
    fly(frozen, frozen_trace)
    for step in range(1, len(frozen_trace)):
        for tag, (_, n_after, was_localized) in frozen_trace[step][1].items():
            if was_localized:
                assert n_after == frozen_trace[step - 1][1][tag][1]
    r = frozen.result(0.0)
    for tag in r.tags:             # error_end_m: the final estimate against the final truth
        est = tag["final_estimate"]
        assert tag["error_end_m"] == pytest.approx(math.hypot(
            est["x"] - tag["true_final"][0], est["y"] - tag["true_final"][1]))
    with pytest.raises(ValueError, match="refine_localized_m"):
        ClosedLoopMission(edge_scenario, refine_localized_m=-1.0)


WALL_KEYS = ("wall_time_s", "realtime_factor", "planner_decision_ms")


def without_wall_time(d):
    if isinstance(d, dict):
        return {k: without_wall_time(v) for k, v in d.items() if k not in WALL_KEYS}
    if isinstance(d, list):
        return [without_wall_time(v) for v in d]
    return d


def test_closed_loop_is_deterministic():
    sc = default_scenario()
    two = sc.replace(tags=sc.tags[2:4], name="two_tags")
    a, b = (run_mission(two, planner_mode="informative", seed=5, max_time_s=60.0,
                        tracker_overrides=FAST).to_dict() for _ in range(2))
    assert len(a["settings"]["planner_decision_ms"]) > 0
    assert without_wall_time(a) == without_wall_time(b)


def test_before_any_tag_is_heard_it_searches_like_algorithm_1():
    """Quiet tags (heard only within a few hundred metres): both planners fly the same
    search pattern, setpoint for setpoint, until the first tag is heard."""
    sc = default_scenario()
    quiet = [dataclasses.replace(t, power_dbm=-10.0) for t in (sc.tags[1], sc.tags[2])]
    sc = sc.replace(tags=quiet, name="quiet")
    missions = [ClosedLoopMission(sc, planner_mode=mode, seed=2, max_time_s=120.0,
                                  tracker_overrides=FAST)
                for mode in ("continuous", "informative")]
    n_search = 0
    while not any(m.planner._candidates() for m in missions):
        for m in missions:
            m.step()
        alg1, info = (m.setpoint for m in missions)
        assert info == alg1 and info["mode"] == "search"
        n_search += 1
        assert n_search < 1200, "never heard a tag"
    assert n_search > 100                          # > 10 s of search compared
    assert missions[1].planner.decision_ms == []   # no informative decision yet
    for m in missions:
        m.step()
    assert missions[1].setpoint["mode"] == "informative"


# --- the planner block and its GRC description ---------------------------------------------

def test_planner_block_in_informative_mode():
    from gnuradio import gyrocopter
    from gnuradio.gyrocopter.core.messages import validate_setpoint
    from gnuradio.gyrocopter.pmtdict import to_pmt

    pl = gyrocopter.planner(mode="informative", area=AREA, altitude=30.0, watchdog=False,
                            localized_det=1e4, sigma_db=3.0, offset_drift_db=1.0,
                            horizon_s=10.0, pattern="default")
    inner = pl.planner
    assert type(inner) is InformativePlanner
    assert inner.localized_det == 1e4 and inner.horizon_s == 10.0
    assert inner.kappa == pytest.approx(crlb.bearing_information_per_sample(None, 3.0, 40.0, 1.0))
    published = []
    pl._publish = published.append          # the handlers, called directly: no threads
    pl._on_estimate(to_pmt(estimate(0, 500.0, 900.0, var=2500.0)))
    for k in range(30):
        pl._on_pose(to_pmt(pose(500.0, 200.0, 0.1 * k)))
    assert len(published) == 30 and pl.n_dropped == 0 and pl.n_errors == 0
    sp = validate_setpoint(published[-1])
    assert sp["mode"] == "informative" and sp["target_tag"] == 0 and sp["vy"] > 0.0
    assert len(inner.decision_ms) >= 3
    # Algorithm 1 modes ignore the informative options; a bad mode or option is named
    a1 = gyrocopter.planner(mode="discretized", localized_det=1e4, horizon_s=0.5, watchdog=False)
    assert type(a1.planner) is Planner and a1.planner.mode == "discretized"
    with pytest.raises(ValueError, match="mode"):
        gyrocopter.planner(mode="greedy", watchdog=False)
    with pytest.raises(ValueError, match="horizon_s"):
        gyrocopter.planner(mode="informative", horizon_s=0.0, watchdog=False)
    with pytest.raises(ValueError, match="localized_det"):
        gyrocopter.planner(mode="informative", localized_det=-1.0, watchdog=False)


def test_grc_planner_block_offers_every_mode_and_builds_it():
    """The .block.yml's mode options are the planner's modes, every parameter reaches the
    block's constructor, and its make template (rendered as GRC does, with Mako) builds an
    informative planner."""
    import inspect
    import os

    import yaml
    from mako.template import Template
    from gnuradio import gyrocopter
    from gnuradio.gyrocopter.planning.planner import PLANNER_MODES

    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    with open(os.path.join(root, "grc", "gyrocopter_planner.block.yml")) as fh:
        desc = yaml.safe_load(fh)
    params = {p["id"]: p for p in desc["parameters"]}
    assert tuple(params["mode"]["options"]) == PLANNER_MODES
    signature = inspect.signature(gyrocopter.planner.__init__).parameters
    make = desc["templates"]["make"]
    for pid in params:
        assert pid in signature, f"GRC parameter {pid} is not a planner() argument"
        assert f"{pid}=" in make, f"GRC parameter {pid} is not passed by the make template"
    # GRC substitutes each parameter's expression: enums as their text, strings as
    # Python code (a quoted literal, or a flowgraph variable such as planner_mode)
    values = {pid: repr(str(p["default"])) if p["dtype"] == "string" else str(p["default"])
              for pid, p in params.items()}
    values.update(mode=repr("informative"), watchdog="False", horizon_s="12.0")
    code = Template(make).render(**values)
    block = eval(code, {"gyrocopter": gyrocopter})
    assert type(block.planner) is InformativePlanner and block.planner.horizon_s == 12.0
    assert block.planner.localized_det == float(params["localized_det"]["default"])


def test_tour_lower_bound_is_the_shortest_tour_less_the_radius_per_leg_end():
    from gnuradio.gyrocopter.planning.informative import tour_lower_bound_m
    rng = np.random.default_rng(5)
    centres = rng.uniform(0.0, 3000.0, (5, 2))
    start = np.array([250.0, 250.0])
    lengths = [sum(np.hypot(*(b - a)) for a, b in zip([start] + [centres[i] for i in o[:-1]],
                                                      [centres[i] for i in o]))
               for o in itertools.permutations(range(5))]
    assert tour_lower_bound_m(start, centres, 0.0) == pytest.approx(min(lengths))
    # legs far apart: each loses the radius at both ends, the first at one
    r = 50.0
    assert tour_lower_bound_m(start, centres, r) == pytest.approx(min(lengths) - 9 * r, rel=1e-3)
    # collinear points on a line from the start: the last is all that counts
    line = np.array([[1000.0, 0.0], [2000.0, 0.0], [3000.0, 0.0]])
    assert tour_lower_bound_m((0.0, 0.0), line, 100.0) == pytest.approx(3000.0 - 5 * 100.0)
    assert tour_lower_bound_m((0.0, 0.0), line, 2000.0) == 0.0
    with pytest.raises(ValueError, match="centres"):
        tour_lower_bound_m(start, rng.uniform(0.0, 1.0, (EXACT_TOUR_MAX + 1, 2)), 1.0)
