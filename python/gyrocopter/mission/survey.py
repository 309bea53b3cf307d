"""A survey in simulation: sorties with battery swaps until every tag is localized.

``run_survey`` flies the pulse-level closed loop (mission/pulse_engine.py)
with a battery on the vehicle (sim.vehicle.Battery, ``flight_time_s`` of
hover) and the planner's flight-time budget and reserve
(planning.planner.Planner ``flight_time_s``, ``reserve_s``; the battery's
time remaining at the drain of the flight home reaches the planner each
step, as BATTERY_STATUS would):
when the reserve is reached the planner flies home and holds; the sortie
ends there, the battery is swapped during ``swap_s`` (the vehicle waits at
home with the plan held; that time is not airborne), and the next sortie
starts with everything the tracker and the planner knew. The survey ends
when every tag is localized, after ``max_flights`` sorties or at
``max_time_s``. The result is the mission's, plus ``survey``: the flights
(airborne time, reserve left on landing, tags localized in it:
``n_localized``), and each tag's flight.

``run_iq_survey`` flies the same survey at IQ level: each sortie is one
IQ-level mission (mission/iq_engine.py) with its own flight record
(``flight-1/``, ``flight-2/``, ... under the survey's folder: SigMF, the
simulated vehicle's tlog, pulses, estimates, checkpoints; docs/field.md), a
Battery on the simulated vehicle reported to the planner block as the
commander's BATTERY_STATUS would be, and ends when the planner is home
after its reserve was reached. The next sortie is the resume of that record
(mission/resume.py, as ``gyrocopter mission --resume``) ``swap_s`` later:
it starts from the record's last checkpoint (written when the flowgraph
stopped), the tags where the truth had them after the swap, its receiver
clock that much later in UTC, so each belief is propagated across the swap
by the motion model at its next update.
"""
from __future__ import annotations

import os
import time as _time

from ..core.validate import non_negative, positive
from ..recordings.flight_record import SORTIE_FOLDER
from ..sim.vehicle import Battery
from .pulse_engine import ClosedLoopMission

DEFAULT_RESERVE_S = 60.0
DEFAULT_SWAP_S = 120.0


def checked_survey_times(flight_time_s, reserve_s, swap_s, max_flights):
    """(flight_time_s, reserve_s, swap_s) checked, or ValueError naming the argument:
    one battery's flight time > 0, the reserve below it, the swap >= 0, at least one flight."""
    flight_time_s = positive("flight_time_s", flight_time_s)
    reserve_s = non_negative("reserve_s", reserve_s)
    swap_s = non_negative("swap_s", swap_s)
    if reserve_s >= flight_time_s:
        raise ValueError(f"reserve_s ({reserve_s:g} s) must be below flight_time_s "
                         f"({flight_time_s:g} s)")
    if int(max_flights) < 1:
        raise ValueError(f"max_flights must be >= 1, got {max_flights!r}")
    return flight_time_s, reserve_s, swap_s


def run_survey(scenario, flight_time_s, reserve_s=DEFAULT_RESERVE_S, swap_s=DEFAULT_SWAP_S,
               max_flights=10, max_time_s=20000.0, progress=None, planner_kwargs=None,
               **mission_kwargs):
    """Fly the survey; returns (MissionResult, survey dict). ``mission_kwargs``:
    ClosedLoopMission's (method, seed, truth_seed, tracker_overrides, ...)."""
    flight_time_s, reserve_s, swap_s = checked_survey_times(flight_time_s, reserve_s, swap_s,
                                                            max_flights)
    planner_kwargs = dict(planner_kwargs or {}, flight_time_s=flight_time_s, reserve_s=reserve_s)
    mission = ClosedLoopMission(scenario, max_time_s=max_time_s, planner_kwargs=planner_kwargs,
                                **mission_kwargs)
    battery = mission.vehicle.battery = Battery(capacity_s=flight_time_s)
    planner, vehicle = mission.planner, mission.vehicle
    flights = [{"flight": 1, "start_s": 0.0}]
    tag_flight = {}
    wall0 = _time.perf_counter()
    airborne = 0.0
    next_report = 1.0
    while not mission.done:
        # the time left at the drain of the flight home (cruise speed, gyrating), not at
        # this instant's: a battery read while hovering near a tag overstated it, and the
        # landings came in up to 2.2 s under the reserve (docs/planner.md "Endurance")
        planner.update_battery(mission.t, battery.time_left_s(planner.speed, planner.yaw_rate))
        mission.step()
        airborne += mission.dt
        for i, loc in enumerate(mission.localized):
            if loc is not None and i not in tag_flight:
                tag_flight[i] = len(flights)
        if progress is not None and mission.t >= next_report:
            next_report += 1.0
            progress(mission.t, max_time_s, mission.log.n_localized)
        if planner.sortie_over and not mission.done:
            f = flights[-1]
            f.update(end_s=mission.t, airborne_s=airborne, reserve_left_s=battery.remaining_s,
                     reserve_reached_s=planner.reserve_since)
            if len(flights) >= int(max_flights):
                break
            _swap(mission, swap_s)
            battery.swap()
            planner.new_sortie(mission.t)
            airborne = 0.0
            flights.append({"flight": len(flights) + 1, "start_s": mission.t})
    last = flights[-1]
    last.setdefault("end_s", mission.t)
    last.setdefault("airborne_s", airborne)
    last.setdefault("reserve_left_s", battery.remaining_s)
    last.setdefault("reserve_reached_s", planner.reserve_since)
    for f in flights:
        f["n_localized"] = sum(1 for fl in tag_flight.values() if fl == f["flight"])
    result = mission.result(_time.perf_counter() - wall0)
    survey = {"flight_time_s": flight_time_s, "reserve_s": reserve_s, "swap_s": swap_s,
              "flights": flights, "n_flights": len(flights),
              "airborne_s": sum(f["airborne_s"] for f in flights),
              "min_reserve_left_s": min(f["reserve_left_s"] for f in flights),
              "tag_flight": [tag_flight.get(i) for i in range(mission.n_tags)],
              "all_localized": mission.log.all_localized}
    return result, survey


def _swap(mission, swap_s):
    """The battery swap: ``swap_s`` at home with the plan held (the tags go on moving)."""
    planner = mission.planner
    planner.hold_plan(True)
    end = mission.t + swap_s
    while mission.t < end - 1e-9 and mission.t < mission.max_time_s - 1e-9:
        mission.step()
    planner.hold_plan(False)


def run_iq_survey(scenario, flight_time_s, directory, reserve_s=DEFAULT_RESERVE_S,
                  swap_s=DEFAULT_SWAP_S, max_flights=10, max_time_s=20000.0, progress=None,
                  planner_kwargs=None, record_options=None, **mission_kwargs):
    """Fly the survey at IQ level (module docstring), one flight record per sortie
    under ``directory``; returns (list of the sorties' MissionResults, survey dict:
    the pulse-level survey's keys, plus each flight's ``record``). ``mission_kwargs``:
    build_mission's (method, seed, truth_seed, tracker_overrides, ...) for the
    first sortie; the later ones take the record's own (mission/resume.py)."""
    from .iq_engine import build_mission
    from .resume import MIN_REMAINING_S, resume_arguments

    flight_time_s, reserve_s, swap_s = checked_survey_times(flight_time_s, reserve_s, swap_s,
                                                            max_flights)
    planner_kwargs = dict(planner_kwargs or {}, flight_time_s=flight_time_s, reserve_s=reserve_s)
    results, flights = [], []
    tag_flight = {}
    survey_t = 0.0                  # survey time at the start of the sortie (swaps included)
    record = None
    while True:
        k = len(flights) + 1
        folder = os.path.join(str(directory), SORTIE_FOLDER.format(k))
        battery = Battery(capacity_s=flight_time_s)
        left_s = max_time_s - survey_t
        if record is None:
            mission = build_mission(scenario, max_time_s=left_s, planner_kwargs=planner_kwargs,
                                    record_dir=folder, record_options=record_options,
                                    battery=battery, **mission_kwargs)
        else:
            sc, kwargs, resume = resume_arguments(record, max_time_s=left_s, gap_s=swap_s)
            kwargs.update((key, mission_kwargs[key]) for key in ("track_after_localized",)
                          if key in mission_kwargs)
            mission = build_mission(sc, record_dir=folder, record_options=record_options,
                                    resume_from=record, resume=resume, battery=battery,
                                    **kwargs)
        if progress is not None:
            mission.progress = (lambda t, total, n, t0=survey_t:
                                progress(t0 + t, max_time_s, n))
        result = mission.run()
        results.append(result)
        for i, tag in enumerate(result.tags):
            if tag["localized"] and i not in tag_flight:
                tag_flight[i] = k
        planner = mission.parts["planner"].planner
        flights.append({"flight": k, "start_s": survey_t, "end_s": survey_t + result.mission_time_s,
                        "airborne_s": result.mission_time_s,
                        "reserve_left_s": battery.remaining_s,
                        "reserve_reached_s": (None if planner.reserve_since is None
                                              else survey_t + planner.reserve_since),
                        "record": folder})
        survey_t += result.mission_time_s
        record = folder
        if (result.all_localized or not mission.sortie_over or k >= int(max_flights)
                or max_time_s - survey_t - swap_s < MIN_REMAINING_S):
            break
        survey_t += swap_s
    for f in flights:
        f["n_localized"] = sum(1 for fl in tag_flight.values() if fl == f["flight"])
    n_tags = len(results[-1].tags)
    survey = {"fidelity": "iq", "flight_time_s": flight_time_s, "reserve_s": reserve_s,
              "swap_s": swap_s, "flights": flights, "n_flights": len(flights),
              "airborne_s": sum(f["airborne_s"] for f in flights),
              "min_reserve_left_s": min(f["reserve_left_s"] for f in flights),
              "tag_flight": [tag_flight.get(i) for i in range(n_tags)],
              "all_localized": results[-1].all_localized}
    return results, survey


def survey_tag_records(results, tag_flight, flights):
    """One tag table for the survey: each tag's operator record (mission.result
    tag_result) from the last flight (its estimate at the survey's end, in UTC)
    with ``flight`` (the flight that localized it, None: none), ``error_m``, its
    error at localization in that flight (the mission's figure), and
    ``localized_time_s`` on the survey's clock (swaps included; ``flights``:
    the survey's, for their start times)."""
    out = []
    for i, rec in enumerate(results[-1].results):
        flight = tag_flight[i]
        rec = dict(rec, flight=flight)
        if flight is not None:
            first = results[flight - 1].results[i]
            rec["error_m"] = results[flight - 1].tags[i]["error_m"]
            if first.get("localized_time_s") is not None:
                rec["localized_time_s"] = round(flights[flight - 1]["start_s"]
                                                + first["localized_time_s"], 3)
        out.append(rec)
    return out


def survey_mean_error_m(results, tag_flight):
    """Mean over the localized tags of their error at localization, each in its flight."""
    errors = [results[f - 1].tags[i]["error_m"] for i, f in enumerate(tag_flight)
              if f is not None]
    return sum(errors) / len(errors) if errors else None
