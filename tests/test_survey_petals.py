"""The bundled survey scenario (issue 22): survey_petals needs several batteries.

Every tag is one sortie of a 480 s battery (out, localized, home with the
30 s reserve), one endless flight needs at least 2.5 batteries, and a
survey with the planner's sortie choice finishes with every landing above
the reserve and within 3 m of the single flight's error (docs/planner.md
"Endurance", examples/bench_mission.py --survey). Seed 0, 2000 particles,
the default tracker: the farthest tags alone 76-282 s to localize (a sortie
of up to 464 s with the flight home and the reserve); the survey 6 flights,
1933 s airborne, 8.2 m, least reserve on landing 34.3 s; the single flight
1500 s (3.1 batteries), 9.3 m; 1.29 x airborne (the bench's seeds 0-2:
1.16-1.36 x, 1.27 x on the mean).
"""
import math

import pytest

from gnuradio.gyrocopter.core.scenario import load_scenario
from gnuradio.gyrocopter.mission.pulse_engine import run_mission
from gnuradio.gyrocopter.mission.survey import run_survey
from gnuradio.gyrocopter.sim.vehicle import Battery

FLIGHT_TIME_S, RESERVE_S, SWAP_S = 480.0, 30.0, 60.0
OVERRIDES = {"n_particles": 2000}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("survey_petals")


def test_every_tag_is_one_sortie_of_a_battery(scenario):
    """Each petal's farthest tag alone: the time to localize it from the launch point,
    then the flight home, at the drain of cruise with the gyration, leave the reserve."""
    home = (scenario.vehicle.x, scenario.vehicle.y)
    drain = Battery(capacity_s=FLIGHT_TIME_S).drain_rate(
        scenario.vehicle.speed_m_s, math.radians(scenario.vehicle.yaw_rate_deg_s))
    farthest = [t for t in scenario.tags
                if math.hypot(t.x - home[0], t.y - home[1]) > 600.0]
    assert len(farthest) == 8
    for tag in farthest:
        one = run_mission(scenario.replace(tags=[tag]), seed=0, tracker_overrides=OVERRIDES)
        assert one.all_localized, tag.name
        home_s = math.hypot(tag.x - home[0], tag.y - home[1]) / scenario.vehicle.speed_m_s
        needed = drain * (one.mission_time_s + home_s) + RESERVE_S
        print(f"{tag.name}: localized in {one.mission_time_s:.0f} s, sortie {needed:.0f} s "
              f"of the {FLIGHT_TIME_S:g} s battery")
        assert needed <= FLIGHT_TIME_S, (tag.name, one.mission_time_s, needed)


def test_a_survey_of_several_batteries_finishes_as_well_as_one_endless_flight(scenario):
    single = run_mission(scenario, seed=0, max_time_s=20000.0, tracker_overrides=OVERRIDES)
    assert single.all_localized
    assert single.mission_time_s >= 2.5 * FLIGHT_TIME_S       # measured 1500 s, 3.1 x
    result, s = run_survey(scenario, FLIGHT_TIME_S, reserve_s=RESERVE_S, swap_s=SWAP_S, seed=0,
                           tracker_overrides=OVERRIDES, planner_kwargs={"sortie_choice": True})
    print(f"survey_petals seed 0: {s['n_flights']} flights, {s['airborne_s']:.0f} s airborne, "
          f"{result.mean_error_m:.1f} m, landings "
          f"{[round(f['reserve_left_s'], 1) for f in s['flights'][:-1]]}; "
          f"single {single.mission_time_s:.0f} s, {single.mean_error_m:.1f} m")
    assert s["all_localized"] and result.all_localized
    assert s["n_flights"] >= 3                                # measured 6
    assert all(f["reserve_left_s"] >= RESERVE_S for f in s["flights"][:-1]), s["flights"]
    assert s["airborne_s"] <= 1.5 * single.mission_time_s     # measured 1.29 x
    assert result.mean_error_m <= single.mean_error_m + 3.0
