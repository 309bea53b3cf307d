"""GNU Radio block: the planner; estimates + pose in, setpoints out.

A thin adapter over ``planning.planner.Planner`` (paper Algorithm 1, modes
``continuous`` and ``discretized``) and ``planning.informative.InformativePlanner``
(mode ``informative``: information-driven, docs/planner.md "Informative planner"),
built by ``planning.informative.make_planner``. Ports:

* ``estimates`` in: tracker estimates (docs/architecture.md schema);
* ``pose`` in: vehicle poses (docs/architecture.md schema); each pose produces a
  setpoint, at most ``output_rate_hz`` per second of pose time (the pose's
  ``time`` is the planner's clock, so a flowgraph on sample time plans on
  sample time);
* ``status`` in (optional): the mavlink_commander's status; while its
  ``state`` is anything but "engaged" (or "disabled": nothing is sent, the
  plan is only shown) the planner holds its plan (``Planner.hold_plan``):
  the pilot, not the planner, flies the vehicle;
* ``command`` in (optional): the operator's commands (``{cmd: "set_aside" |
  "bring_back" | "choose" | "forget", tag: N}`` or ``{cmd: "pause" | "resume"}``,
  optional ``id``; ``Planner.command``, docs/planner.md "Operator commands"),
  e.g. from the web_map block's ``planner_commands``; a malformed one is dropped
  with a warning and counted (``n_dropped``), one that cannot be done (choose a
  tag not heard yet) is refused with a warning (``n_refused``);
* ``state`` out: after each command, the planner's operator state
  (``Planner.operator_state``: paused, held, chosen, set_aside, silent) with the
  command's answer (``command``: id, cmd, tag, ok, text), for the web_map block's
  ``planner_state`` input; when the planner has a flight-time budget or battery
  reports, also every BUDGET_PERIOD_S of pose time with ``flight_time_left_s``
  and the pose time it holds at (``budget_time``);
* ``polygon_enu`` / ``no_fly_enu`` (optional): the survey polygon and the no-fly
  zones, ENU m, as ``x,y;x,y;...`` (zones separated by ``|``; core.polygon): the
  planner's lanes, goals and setpoints stay inside the polygon and out of the
  zones (planning/region.py); ``area`` stays the geofence rectangle;
* ``setpoints`` out: docs/architecture.md setpoints (ENU velocity, yaw rate in rad/s);
* ``gcs`` out (optional): "flight-time reserve reached, flying home", once per
  sortie, for the commander's ``gcs`` port (a STATUSTEXT). With
  ``flight_time_s`` > 0 the planner keeps ``reserve_s`` of flight after the
  flight home (docs/planner.md "Endurance"); battery reports of the commander
  (``{"battery": {"time_left_s", ...}}`` on the ``status`` port, from the
  autopilot's BATTERY_STATUS) refine the budget; ``sortie_choice`` makes each
  sortie work only on the tags it can finish with the budget left (Planner).

Checkpoints (docs/field.md "Resume"): ``checkpoint_path``, ``checkpoint_s``,
``clock_epoch`` and ``resume_from`` as the tracker block's: the planner's
home, beliefs, set-aside tags, search progress and last pose, written by a
worker thread at most every ``checkpoint_s`` seconds and when the flowgraph
stops (``recordings.checkpoint``).

Pose timeout: the planner holds when the pose it plans from is older than
``pose_timeout_s``; and when no pose message arrives for ``pose_timeout_s``
of wall-clock time, a watchdog thread publishes hold setpoints every
``replan_s`` until poses return (set ``watchdog=False`` for flowgraphs that
run slower than real time on purpose).

A malformed message (or an estimate implausibly far from the area) is dropped
with a warning and changes nothing; any other exception in a handler or in the
watchdog thread is logged with its traceback and counted (``n_errors``), and
they go on. A setpoint is never non-finite: the planner holds instead
(planning/planner.py). Setpoints are published under the block's lock, so the
watchdog's holds and the pose handler's setpoints leave in the order they
were decided.
"""
from __future__ import annotations

import math
import threading
import time

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .core.polygon import parse_polygons_enu
from .handler_log import drop_malformed, traceback_text
from .planning.informative import INFORMATIVE_MODE, make_planner
from .pmtdict import from_pmt, to_pmt

PORT_ESTIMATES = pmt.intern("estimates")
PORT_POSE = pmt.intern("pose")
PORT_SETPOINTS = pmt.intern("setpoints")
PORT_STATUS = pmt.intern("status")
PORT_GCS = pmt.intern("gcs")
PORT_COMMAND = pmt.intern("command")
PORT_STATE = pmt.intern("state")
BUDGET_PERIOD_S = 5.0       # pose s between two reports of the flight time left
PLANNING_STATES = ("engaged", "disabled")


def region_options(polygon_enu, no_fly_enu):
    """Planner keywords of the survey polygon and no-fly zones given as option strings
    (core.polygon.parse_polygons_enu; '' = none): the planner keeps inside the polygon
    and out of the zones (planning/region.py)."""
    polygons = parse_polygons_enu(polygon_enu, "polygon_enu")
    if len(polygons) > 1:
        raise ValueError(f"polygon_enu: one polygon, got {len(polygons)}")
    return {"polygon": polygons[0] if polygons else None,
            "no_fly": parse_polygons_enu(no_fly_enu, "no_fly_enu") or None}


class planner(gr.basic_block):
    """Paper Algorithm 1 or the informative planner, with search, geofence, limits and
    mission end (see Planner, InformativePlanner).

    ``altitude`` < 0 holds the first pose's altitude; ``n_tags`` 0 means
    "every tag heard". ``localized_det``, ``sigma_db``, ``offset_drift_db``,
    ``pattern`` and ``horizon_s`` are the informative planner's (the tracker's
    threshold, RSSI noise, offset drift and antenna; the candidates' look-ahead) and
    are ignored by Algorithm 1.
    """

    def __init__(self, mode="informative", speed=10.0, yaw_rate_deg=40.0, step_s=8.0,
                 replan_s=1.0, area=(0.0, 1000.0, 0.0, 1000.0), altitude=-1.0,
                 geofence_margin=50.0, max_accel=4.0, max_climb=2.5, search="lawnmower",
                 search_spacing_m=200.0, pose_timeout_s=2.0, return_home=True, hold_s=5.0,
                 sigma_q=2.0, n_tags=0, output_rate_hz=10.0, watchdog=True, orbit_radius_m=0.0,
                 localized_det=2e4, sigma_db=2.0, offset_drift_db=1.3, pattern="default",
                 horizon_s=20.0, silent_timeout_s=0.0, silent_radius_m=100.0, target_max_sd_m=0.0,
                 checkpoint_path="", checkpoint_s=5.0, clock_epoch=0.0, resume_from="",
                 flight_time_s=0.0, reserve_s=60.0, polygon_enu="", no_fly_enu="",
                 sortie_choice=False):
        gr.basic_block.__init__(self, name="planner", in_sig=None, out_sig=None)
        if not (output_rate_hz > 0):
            raise ValueError(f"output_rate_hz must be > 0, got {output_rate_hz!r}")
        options = dict(
            mode=mode, speed=speed, yaw_rate_deg=yaw_rate_deg, step_s=step_s, replan_s=replan_s,
            area=area, altitude=None if altitude is None or altitude < 0 else altitude,
            geofence_margin=geofence_margin, max_accel=max_accel, max_climb=max_climb,
            search=search, search_spacing_m=search_spacing_m, pose_timeout_s=pose_timeout_s,
            return_home=return_home, hold_s=hold_s, sigma_q=sigma_q,
            n_tags=None if not n_tags else int(n_tags), orbit_radius_m=orbit_radius_m,
            silent_timeout_s=None if not silent_timeout_s else silent_timeout_s,
            silent_radius_m=silent_radius_m,
            target_max_sd_m=None if not target_max_sd_m else target_max_sd_m,
            flight_time_s=None if not flight_time_s else flight_time_s, reserve_s=reserve_s,
            sortie_choice=bool(sortie_choice), **region_options(polygon_enu, no_fly_enu))
        if mode == INFORMATIVE_MODE:
            options.update(localized_det=localized_det, sigma_db=sigma_db,
                           offset_drift_db=offset_drift_db,
                           pattern=pattern,    # AntennaPattern.load reads "default"
                           horizon_s=horizon_s)
        self.planner = make_planner(**options)
        self.output_period_s = 1.0 / float(output_rate_hz)
        self.watchdog = bool(watchdog)
        self._lock = threading.Lock()
        self._last_output_time = None
        self._last_pose = None
        self._last_pose_wall = None
        self._stop = threading.Event()
        self._thread = None
        self.n_dropped = 0
        self.n_errors = 0  # unexpected exceptions caught in a handler or the watchdog
        self.n_setpoints = 0
        self.message_port_register_in(PORT_ESTIMATES)
        self.message_port_register_in(PORT_POSE)
        self.message_port_register_in(PORT_STATUS)
        self.message_port_register_out(PORT_SETPOINTS)
        self.message_port_register_out(PORT_GCS)
        self._reserve_announced = None
        self.set_msg_handler(PORT_ESTIMATES, self._on_estimate)
        self.set_msg_handler(PORT_POSE, self._on_pose)
        self.set_msg_handler(PORT_STATUS, self._on_status)
        self.n_status = 0
        self.message_port_register_in(PORT_COMMAND)
        self.message_port_register_out(PORT_STATE)
        self.set_msg_handler(PORT_COMMAND, self._on_command)
        self.n_refused = 0      # valid operator commands that could not be carried out
        self._last_state = self.planner.operator_state()
        self._budget_sent = None        # pose time the flight time left was last sent at
        self._init_checkpoints(checkpoint_path, checkpoint_s, clock_epoch, resume_from)

    def _init_checkpoints(self, checkpoint_path, checkpoint_s, clock_epoch, resume_from):
        """resume_from / checkpoint_path: as the tracker block's (docs/field.md "Resume")."""
        from .recordings.checkpoint import block_checkpoints
        self.resumed, self.checkpointer = block_checkpoints(
            "planner", checkpoint_path, checkpoint_s, clock_epoch, resume_from,
            self.planner.restore_state)

    def _checkpoint(self):
        """Hand the planner's state to the checkpoint worker when one is due (under the lock)."""
        c = self.checkpointer
        if c is not None and c.due():
            state = self.planner.checkpoint_state()
            if self._last_pose is not None:
                state["last_pose"] = {k: self._last_pose.get(k) for k in
                                      ("time", "x", "y", "z", "yaw")}
            c.submit(state)

    def _drop(self, what, exc):
        drop_malformed(self, what, exc)

    def _fail(self, what, exc):
        """An unexpected exception: log it with its traceback, count it, keep running."""
        self.n_errors += 1
        self.logger.error(f"error in the {what} (handler continues): {exc!r}\n"
                          f"{traceback_text(exc)}")

    def _publish(self, setpoint):
        self.n_setpoints += 1
        self.message_port_pub(PORT_SETPOINTS, to_pmt(setpoint))

    def _on_estimate(self, msg):
        try:
            estimate = from_pmt(msg)
            with self._lock:
                self.planner.update_estimate(estimate)
                self._state_changed()
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("estimate", exc)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._fail("estimate handler", exc)

    def _on_status(self, msg):
        try:
            status = from_pmt(msg)
            if isinstance(status, dict) and isinstance(status.get("battery"), dict):
                self._on_battery(status["battery"])
            state = status.get("state")
            if not isinstance(state, str):
                raise MessageError("status: missing key 'state'")
            held = state not in PLANNING_STATES
            with self._lock:
                changed = held != self.planner.plan_held
                self.planner.hold_plan(held)
                self.n_status += 1
                self._state_changed()
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("status", exc)
            return
        if changed:
            self.logger.info(f"{'holding the plan' if held else 'planning again'}: commander "
                             f"says {status.get('text', state)}")

    def _on_command(self, msg):
        """One operator command (module docstring); never raises."""
        try:
            command = from_pmt(msg)
            cid = command.get("id", 0)
            if isinstance(cid, float) and cid.is_integer():
                cid = int(cid)
            if isinstance(cid, bool) or not isinstance(cid, int):
                raise MessageError(f"command: key 'id' must be an integer, got {cid!r}")
            with self._lock:
                ok, text = self.planner.command(command)
                state = dict(self.planner.operator_state(), **self._budget())
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("command", exc)
            return
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._fail("command handler", exc)
            return
        if ok:
            self.logger.info(f"operator command {command['cmd']}: {text}")
        else:
            self.n_refused += 1
            self.logger.warn(f"operator command {command['cmd']} refused: {text}")
        tag = command.get("tag", -1)
        state["command"] = {"id": cid, "cmd": command["cmd"],
                            "tag": int(tag) if isinstance(tag, (int, float)) else -1,
                            "ok": bool(ok), "text": text}
        with self._lock:
            self._last_state = {k: v for k, v in state.items()
                                if k not in ("command", "flight_time_left_s", "budget_time")}
            self.message_port_pub(PORT_STATE, to_pmt(state))

    def _state_changed(self):
        """Under the lock: publish the operator state when it changed without a
        command (a chosen tag localized, a tag set aside as silent, the commander's
        hold), so the page never shows a stale choice; and every BUDGET_PERIOD_S of
        pose time with the flight time left (``_budget``), which the page counts
        down in between."""
        state = self.planner.operator_state()
        budget = self._budget()
        due = bool(budget) and (self._budget_sent is None
                                or abs(budget["budget_time"] - self._budget_sent) >= BUDGET_PERIOD_S)
        if state != self._last_state or due:
            self._last_state = state
            if budget:
                self._budget_sent = budget["budget_time"]
            self.message_port_pub(PORT_STATE, to_pmt(dict(state, **budget)))

    def _budget(self):
        """Under the lock: ``{flight_time_left_s, budget_time}``, the planner's flight
        time left (its budget or the battery's figure, docs/planner.md "Endurance")
        at the last pose's time, or {} without a pose or a budget."""
        if self._last_pose is None:
            return {}
        now = float(self._last_pose["time"])
        left = self.planner.flight_time_left_s(now)
        if left is None or not math.isfinite(left):
            return {}
        return {"flight_time_left_s": max(0.0, float(left)), "budget_time": now}

    def _on_pose(self, msg):
        try:
            pose = from_pmt(msg)
            t = pose.get("time")
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
                raise MessageError(f"pose: key 'time' must be a finite number, got {t!r}")
            now = float(t)
            with self._lock:
                due = (self._last_output_time is None
                       or now - self._last_output_time >= self.output_period_s - 1e-9
                       or now < self._last_output_time)
                setpoint = self.planner.setpoint(pose, now) if due else None
                self._last_pose = pose
                self._last_pose_wall = time.monotonic()
                if due:
                    self._last_output_time = now
                if setpoint is not None:
                    self._publish(setpoint)
                    self._checkpoint()
                    self._announce_reserve()
                    self._state_changed()
        except (MessageError, ValueError, TypeError) as exc:
            self._drop("pose", exc)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self._fail("pose handler", exc)

    # -- endurance (docs/planner.md "Endurance") ---------------------------------
    def _on_battery(self, battery):
        """A battery report of the commander: its time remaining refines the budget."""
        left = battery.get("time_left_s")
        if left is None or self._last_pose is None:
            return
        with self._lock:
            self.planner.update_battery(float(self._last_pose["time"]), float(left))

    def _announce_reserve(self):
        """Once per sortie, when the reserve sends the vehicle home: a STATUSTEXT (through
        the commander's ``gcs`` port) and the log."""
        since = self.planner.reserve_since
        if since is None or since == self._reserve_announced:
            return
        self._reserve_announced = since
        text = "gyrocopter: flight-time reserve reached, flying home"
        self.logger.warn(text)
        self.message_port_pub(PORT_GCS, to_pmt({"text": text, "severity": "warning"}))

    # -- pose watchdog (wall clock) --------------------------------------------
    def _watchdog_tick(self, wall_now):
        """One watchdog check at monotonic time ``wall_now``: publish a hold (the planner's
        setpoint for a stale pose) when no pose arrived for ``pose_timeout_s``. Returns the
        setpoint published, or None."""
        with self._lock:
            if self._last_pose_wall is None:
                return None
            silent = wall_now - self._last_pose_wall
            if silent <= self.planner.pose_timeout_s:
                return None
            now = float(self._last_pose["time"]) + silent
            setpoint = self.planner.setpoint(self._last_pose, now)
            self._publish(setpoint)
            return setpoint

    def _watch(self):
        period = self.planner.replan_s
        while not self._stop.wait(period):
            try:
                self._watchdog_tick(time.monotonic())
            except Exception as exc:  # noqa: BLE001  (the watchdog thread must never die)
                self._fail("pose watchdog", exc)

    def start(self):
        if self.watchdog:
            self._stop.clear()
            self._thread = threading.Thread(target=self._watch, name="planner-watchdog",
                                            daemon=True)
            self._thread.start()
        return True

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self.checkpointer is not None:
            with self._lock:
                self.checkpointer._last_submit = -float("inf")   # the last state, whatever the period
                self._checkpoint()
            self.checkpointer.close()
        return True
