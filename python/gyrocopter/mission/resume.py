"""Resume an IQ-level mission from its flight record (``gyrocopter mission --resume DIR``).

A killed (or landed) mission's record holds its configuration
(flight.json) and its newest checkpoints (recordings/checkpoint.py). The
resumed flight continues the same survey, as a companion computer
restarted in the air or the next battery's flight would:

* the vehicle starts at the last pose the planner saw (the planner keeps
  its home: it still returns to the launch point);
* the simulated world continues: the tags start where the killed mission's
  truth had them at that instant (the same truth seed gives the same
  tracks), their carriers drifted as far, and the scenario's start time
  is that instant, so the new flight's receiver clock starts there in UTC;
* the tracker and the planner start from the checkpoints, their times
  moved onto the new clock (``clock_epoch``), so each belief is propagated
  by the motion model across the gap at its next update;
* the remaining time budget is the original ``max_time_s`` less the time
  already flown;
* the new flight draws fresh random streams: its ``seed`` and ``truth_seed``
  are derived from the killed flight's and the survey time it resumes at
  (``resumed_seeds``). With the killed flight's own seeds every flight of a
  chain replayed the same receiver noise, pulse jitter and particle-filter
  draws over its first seconds, so the errors of the short flights before a
  kill were one error repeated rather than independent ones
  (tests/test_kill_resume.py, docs/field.md "Resume after a reboot").
"""
from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np

from ..core.scenario import scenario_from_dict
from ..core.timebase import iso_utc
from ..core.validate import non_negative
from ..recordings import checkpoint as ckpt
from ..recordings.flight_record import record_paths

MIN_REMAINING_S = 10.0
# SeedSequence([seed, KEY, survey ms]) of a resumed flight's seed and truth_seed
RESUME_SEED_KEY = 0x2E5E
RESUME_TRUTH_SEED_KEY = 0x2E57


def resumed_seeds(seed, truth_seed, flown_before_s):
    """(seed, truth_seed) of the flight resumed ``flown_before_s`` into a survey whose
    killed flight had ``seed`` and ``truth_seed``: independent streams, the same for the
    same instant (a resumed mission is as reproducible as the first)."""
    ms = int(round(float(flown_before_s) * 1000.0))
    return tuple(int(np.random.SeedSequence([int(s), key, ms]).generate_state(1)[0])
                 for s, key in ((seed, RESUME_SEED_KEY), (truth_seed, RESUME_TRUTH_SEED_KEY)))


def resume_point(record_dir):
    """(time on the killed flight's receiver clock to resume at, its planner
    checkpoint state, its flight.json) of a mission's record."""
    paths = record_paths(record_dir)
    if not os.path.isfile(paths["meta"]):
        raise FileNotFoundError(2, "not a flight record (no flight.json)", paths["meta"])
    with open(paths["meta"], encoding="utf-8") as f:
        meta = json.load(f)
    if "mission" not in (meta.get("config") or {}):
        raise ValueError(f"{paths['meta']}: not the record of a mission (no config.mission); "
                         f"only IQ-level missions can be resumed")
    state, header = ckpt.read_planner_checkpoint(
        ckpt.checkpoint_file(record_dir, ckpt.PLANNER_FILE))
    pose = state.get("last_pose")
    if not pose or pose.get("time") is None:
        raise ValueError(f"{record_dir}: the planner checkpoint holds no pose yet (the mission "
                         f"was stopped before its first checkpoint)")
    # the saved pose's time on the saved flight's clock (its own epoch, the record's)
    return float(pose["time"]), state, meta


def resumed_scenario(scenario, simulator, t, pose):
    """The scenario continued from time ``t`` of a mission flown over ``simulator``'s
    truth: tags where the truth had them (carriers drifted), the vehicle at ``pose``,
    start_time ``t`` later."""
    pos = simulator.tag_positions(t)
    tags = [dataclasses.replace(tag, x=float(pos[i, 0]), y=float(pos[i, 1]),
                                freq_offset_hz=float(tag.freq_offset_hz
                                                     + tag.drift_hz_per_s * t))
            for i, tag in enumerate(scenario.tags)]
    vehicle = dataclasses.replace(scenario.vehicle, x=float(pose["x"]), y=float(pose["y"]),
                                  yaw_deg=math.degrees(float(pose.get("yaw") or 0.0)) % 360.0)
    return scenario.replace(tags=tags, vehicle=vehicle,
                            start_time=iso_utc(scenario.start_epoch + t))


def resume_arguments(record_dir, max_time_s=None, gap_s=0.0):
    """(scenario, build_mission keyword arguments, description) that resume the
    mission of ``record_dir`` for ``max_time_s`` (None: the time it had left),
    ``gap_s`` seconds after its newest checkpoint (a battery swap: the tags go on
    moving, the new flight's clock starts that much later in UTC); raises
    ValueError naming the file when it cannot."""
    from .setup import MissionSetup
    t, state, meta = resume_point(record_dir)
    m = meta["config"]["mission"]
    original = scenario_from_dict(m["scenario"], source=record_paths(record_dir)["meta"])
    opts = m["options"]
    setup = MissionSetup.from_scenario(
        original, method=m["method"], planner_mode=m["planner_mode"], fidelity="iq",
        seed=m["seed"], truth_seed=m["truth_seed"], max_time_s=opts["max_time_s"],
        random_start=opts["random_start"])
    gap_s = non_negative("gap_s", gap_s)
    scenario = resumed_scenario(original, setup.simulator, t + gap_s, state["last_pose"])
    remaining = float(opts["max_time_s"]) - t if max_time_s is None else float(max_time_s)
    if remaining < MIN_REMAINING_S:
        raise ValueError(f"{record_dir}: the mission had flown {t:.0f} of its "
                         f"{opts['max_time_s']:g} s; nothing left to resume (give --max-time)")
    flown_before = float(opts.get("flown_before_s", 0.0)) + t + gap_s
    seed, truth_seed = resumed_seeds(m["seed"], m["truth_seed"], flown_before)
    kwargs = dict(method=m["method"], planner_mode=m["planner_mode"], seed=seed,
                  truth_seed=truth_seed, max_time_s=remaining,
                  yaw_rate_deg=opts["yaw_rate_deg"], speed=opts["speed"], m=opts["m"],
                  tracker_overrides={"n_particles": opts["n_particles"]},
                  planner_kwargs=opts.get("planner_kwargs"),
                  track_after_localized=opts["track_after_localized"],
                  fold_pulses=opts["fold_pulses"], fold_period_s=opts["fold_period_s"])
    return scenario, kwargs, {"resumed_from": os.path.abspath(str(record_dir)),
                              "resumed_at_s": t, "gap_s": gap_s,
                              "flown_before_s": flown_before,
                              "seeds_of_resumed": [int(m["seed"]), int(m["truth_seed"])]}
