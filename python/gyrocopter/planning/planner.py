"""Task-based planner: the paper's Algorithm 1 plus the safety layer a real
vehicle needs.

Algorithm 1 (paper, "Path Planning"):

1. pick the nearest tag not yet localized, by the distance from the vehicle
   to the mean of its belief;
2. predict that belief ahead with the motion model (eq. bayesian_predict);
3. choose the action that minimises the distance between the predicted mean
   and the vehicle after the action (eq. planner_reward):

   * discretized: 8 headings 45 deg apart, each flown at speed v for
     Delta T (``step_s``, default 8 s); the argmin is held for Delta T and
     replanned at the end of the action;
   * continuous: the exact minimiser, a velocity of magnitude v pointing at
     the predicted mean, replanned every ``replan_s`` (default 1 s).

The yaw rate is constant (``yaw_rate_deg``, default 40 deg/s) while
searching and tracking, whatever the travel direction: the gyration is what
makes the pseudo-bearing measurement work, the planner only chooses where
the vehicle goes.

Option (off by default): ``orbit_radius_m`` > 0 turns the continuous
action right of the line of sight by asin(r / d), so the vehicle passes the
predicted mean at radius r and then circles it. Flying straight at a tag
observes it from one direction, so the belief at localization is long along
the line of sight (median axis ratio ~6 measured); circling sees it from
all sides. docs/planner.md has the measured effect on error and time.

Around the paper's algorithm:

* before any tag has been heard (no estimate with ``n_updates > 0``) the
  vehicle flies a search pattern (``planning.search``);
* geofence: no commanded velocity may carry the vehicle outside the search
  area plus ``geofence_margin`` within the look-ahead time
  ``max(speed / max_accel, replan_s)`` (per axis: the velocity is clipped so
  that ``p + v T`` stays inside; outside the fence this forces it back in);
* a polygon area and no-fly zones (``polygon``, ``no_fly``; planning/region.py):
  the search lanes are clipped to the polygon less the zones, every goal (a
  tag's predicted mean, a waypoint, home) is projected into it and reached by
  a route around concave corners and zones, and the setpoint guard turns or
  slows any velocity whose flight over the look-ahead time would come within
  ``region_inset_m / 2`` of the boundary;
* speed limit ``speed``, acceleration limit ``max_accel`` on the commanded
  horizontal velocity, altitude hold at ``altitude`` (proportional climb
  rate, limited to ``max_climb``);
* all tags localized (``n_tags`` of them when given, else every tag heard):
  hold for ``hold_s``, then return to launch when ``return_home`` (the first
  pose seen), then hold there;
* no pose for longer than ``pose_timeout_s``: hold (zero velocity, zero yaw
  rate), since the planner no longer knows where the vehicle is.
* bad numbers (docs/planner.md): an estimate or a pose more than
  ``estimate_margin_m`` (default ``DEFAULT_ESTIMATE_MARGIN_M``) outside the
  area is implausible: the estimate is rejected (MessageError naming the key),
  the pose gives a hold; and a setpoint is never non-finite: if any of its
  numbers is (e.g. from a schema-valid estimate at x = y = 1e308), the planner
  holds instead and counts it (``n_nonfinite_holds``).

Everything is in the ENU frame (x east, y north, z up, metres, seconds,
headings clockwise from north); setpoints follow the docs/architecture.md schema.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.messages import MessageError, validate_estimate, validate_pose
from ..core.validate import check_area, finite, non_negative, positive
from .region import SurveyRegion
from .search import SEARCH_PATTERNS, search_waypoints
from .sortie import sortie_flight_s

ALGORITHM1_MODES = ("continuous", "discretized")
# every mode a mission or the planner block can ask for; "informative" is
# planning/informative.py's InformativePlanner (built by informative.make_planner)
PLANNER_MODES = ALGORITHM1_MODES + ("informative",)
# modes whose setpoints gyrate at the constant yaw rate (hold and return do not)
GYRATING_MODES = ("search",) + PLANNER_MODES

# Estimates and poses farther than this outside the area are not of this mission
# (the tracker's pose gate uses the same margin, estimation/gates.py).
DEFAULT_ESTIMATE_MARGIN_M = 10000.0

# The operator's commands (docs/planner.md "Operator commands"): the web page's
# actions, through the planner block's ``command`` port.
OPERATOR_COMMANDS = ("set_aside", "bring_back", "pause", "resume", "choose", "forget")
TAG_COMMANDS = ("set_aside", "bring_back", "choose", "forget")
MAX_TAG_INDEX = 63          # tags are 0..63 (the web feed's limit)

# The 8 headings of the discretized action space (paper: {up, NE, right, ...}),
# clockwise from north.
DISCRETE_HEADINGS = np.radians(np.arange(8) * 45.0)


def predict_gaussian(mean, cov, horizon_s, sigma_q):
    """Moments of eq. bayesian_predict for the random walk F = I, Q = sigma_q^2 I.

    The paper's motion model (sigma_q per 1 s step) leaves the mean where it
    is and adds ``sigma_q^2`` per second to each horizontal variance.
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float).reshape(2, 2)
    steps = max(0.0, float(horizon_s))
    return mean.copy(), cov + (sigma_q ** 2) * steps * np.eye(2)


def discretized_action(vehicle_xy, target_xy, speed, step_s, allowed=None):
    """Index of the heading minimising eq. planner_reward after Delta T.

    f_uav(u, a) = u + v Delta T (sin h, cos h) for heading h (clockwise from
    north); ``allowed`` (bool per heading) removes actions the geofence
    forbids, unless it forbids them all.
    """
    u = np.asarray(vehicle_xy, dtype=float)
    reach = speed * step_s
    ends = u + reach * np.column_stack((np.sin(DISCRETE_HEADINGS), np.cos(DISCRETE_HEADINGS)))
    dist = np.hypot(*(ends - np.asarray(target_xy, dtype=float)).T)
    if allowed is not None and np.any(allowed):
        dist = np.where(allowed, dist, np.inf)
    return int(np.argmin(dist))


def continuous_action(vehicle_xy, target_xy, speed):
    """Exact minimiser of eq. planner_reward: v (x* - u) / ||x* - u||."""
    d = np.asarray(target_xy, dtype=float) - np.asarray(vehicle_xy, dtype=float)
    norm = float(np.hypot(*d))
    if norm < 1e-9:
        return np.zeros(2)
    return speed * d / norm


def orbit_action(vehicle_xy, target_xy, speed, radius_m):
    """Velocity of magnitude v that passes the target at ``radius_m``, then circles it.

    The heading is turned clockwise (to the right, seen from above) from the
    line of sight by alpha = asin(r / d): the tangent to the circle of
    radius r about the target. The vehicle flies nearly straight at long
    range (alpha ~ r / d) and settles on the circle near the target, which it
    then circles anticlockwise with the target on its left; inside the
    circle it also steers outward. With r = 0 this is continuous_action.
    """
    u = np.asarray(vehicle_xy, dtype=float)
    d_vec = np.asarray(target_xy, dtype=float) - u
    d = float(np.hypot(*d_vec))
    if radius_m <= 0.0 or d < 1e-9:
        return continuous_action(u, target_xy, speed)
    los = d_vec / d
    if d >= radius_m:
        alpha = math.asin(radius_m / d)
    else:
        alpha = 0.5 * math.pi + 0.25 * math.pi * (1.0 - d / radius_m)
    # rotate the line of sight by -alpha in the x-y (east-north) plane
    c, s_ = math.cos(alpha), math.sin(alpha)
    direction = np.array([c * los[0] + s_ * los[1], -s_ * los[0] + c * los[1]])
    return speed * direction


def clip_to_geofence(velocity, position, fence, lookahead_s):
    """Per-axis clip so that ``position + velocity * lookahead_s`` stays in ``fence``.

    Outside the fence the allowed interval excludes zero, so the command
    points back inside.
    """
    xmin, xmax, ymin, ymax = fence
    vx = min(max(velocity[0], (xmin - position[0]) / lookahead_s), (xmax - position[0]) / lookahead_s)
    vy = min(max(velocity[1], (ymin - position[1]) / lookahead_s), (ymax - position[1]) / lookahead_s)
    return np.array([vx, vy])


def survey_region(area, polygon=None, no_fly=None, inset_m=10.0):
    """The SurveyRegion of a polygon (default: the rectangle ``area``) less ``no_fly``,
    or None when neither is given (the rectangle and its geofence alone)."""
    if polygon is None and not no_fly:
        return None
    if polygon is None:
        xmin, xmax, ymin, ymax = area
        polygon = [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]
    return SurveyRegion(polygon, no_fly or (), inset_m=inset_m)


def limit_norm(vector, limit):
    """Scale ``vector`` down (direction kept) so that its norm is at most ``limit``."""
    n = float(np.hypot(*vector))
    return vector * (limit / n) if n > limit else vector


DEFAULT_SORTIE_WORK_S = 30.0   # s of localization per tag once reached (docs/planner.md)
DEFAULT_SORTIE_MARGIN_S = 30.0  # s a sortie's tags must fit with to be taken up
DEFAULT_SORTIE_REACH_M = 100.0  # m from a tag's mean a sortie must come to localize it


class _Belief:
    __slots__ = ("tag", "mean", "cov", "time", "localized", "n_updates")

    def __init__(self, est):
        self.tag = int(est["tag"])
        self.mean = np.array([float(est["x"]), float(est["y"])])
        self.cov = np.asarray(est["cov"], dtype=float).reshape(2, 2)
        self.time = float(est["time"])
        self.localized = bool(est["localized"])
        self.n_updates = int(est["n_updates"])


class Planner:
    """Paper Algorithm 1 with search, geofence, limits and mission end.

    Parameters (units in the name or below)
    ----------
    mode : "continuous" | "discretized"
    speed : cruise and maximum horizontal speed v (m/s)
    yaw_rate_deg : constant gyration rate (deg/s, clockwise positive)
    step_s : Delta T, duration of a discretized action (s)
    replan_s : replanning period of the continuous planner and search (s)
    area : (xmin, xmax, ymin, ymax) search area, ENU metres
    altitude : altitude to hold (m, ENU z); None holds the first pose's z
    geofence_margin : metres the vehicle may go beyond ``area``
    max_accel : limit on the change of commanded horizontal velocity (m/s^2)
    max_climb : limit on the altitude-hold climb rate (m/s)
    search : "lawnmower" | "expanding_square"
    search_spacing_m : lane spacing / leg unit of the search pattern (m)
    pose_timeout_s : hold when the latest pose is older than this (s)
    return_home : after all tags are localized and ``hold_s`` has passed,
        return to the first pose seen
    hold_s : hover time after the last tag is localized (s)
    sigma_q : random-walk standard deviation per second of the tags (m),
        for the prediction step
    n_tags : number of tags to localize; None = every tag heard
    orbit_radius_m : continuous mode: pass the target at this radius and
        circle it (``orbit_action``); 0 = the paper's straight approach
    estimate_margin_m : estimates and poses farther than this outside ``area``
        are implausible (estimate rejected, pose -> hold)
    silent_timeout_s : a tag whose predicted mean the vehicle has been within
        ``silent_radius_m`` of for this long without the tag's estimate being
        updated is set aside (no longer a target) until its next update: its
        belief is wrong (a weak tag's first pulses from afar can put it
        kilometres off, and then nothing corrects it, docs/planner.md
        "Silent targets"); None (default) = never (the paper's Algorithm 1)
    silent_radius_m : see ``silent_timeout_s``
    target_max_sd_m : a heard tag is a target only once its belief's larger
        standard deviation is under this (m): a belief broader than what the
        search itself covers (half its lane spacing) says no more about where
        to fly than the search does (docs/planner.md "Silent targets"); None
        (default) = any heard tag (the paper's Algorithm 1)
    flight_time_s : the sortie's flight-time budget (s; None = endless): with
        ``reserve_s`` it sends the vehicle home in time (``_plan_reserve``);
        ``update_battery`` refines it with the autopilot's own time remaining
    reserve_s : flight time to land with (s), over the flight home at cruise
    sortie_choice : with a budget, a sortie works only on the tags it can reach,
        localize and come back from with the reserve (``_choose_sortie``,
        planning/sortie.py), and when none fits on the one it does quickest.
        Off by default: measured to finish surveys with short batteries that
        otherwise never finish, and to cost airborne time with longer ones
        (docs/planner.md "Endurance")
    sortie_work_s : with ``sortie_choice``, the seconds of localization one tag
        is expected to need once reached
    sortie_margin_s : with ``sortie_choice``, the seconds to spare a sortie's tags must fit
        with to be taken up (once taken, kept while they fit without)
    sortie_reach_m : with ``sortie_choice``, how near a tag's mean (m) a sortie must come
        to localize it (its ``sortie_work_s`` counts from there)
    polygon : [[x, y], ...] the survey polygon (ENU m; ``area`` is then its bounding
        box or larger); None = the rectangle ``area`` alone
    no_fly : list of polygons the vehicle must not enter (with or without ``polygon``)
    region_inset_m : how far inside the polygon / outside the zones goals, lanes and
        routes are kept (m); the setpoint guard keeps half of it
    """

    MODES = ALGORITHM1_MODES   # what this class implements (subclasses add theirs)

    def __init__(self, mode="continuous", speed=10.0, yaw_rate_deg=40.0, step_s=8.0,
                 replan_s=1.0, area=(0.0, 1000.0, 0.0, 1000.0), altitude=None,
                 geofence_margin=50.0, max_accel=4.0, max_climb=2.5, search="lawnmower",
                 search_spacing_m=200.0, pose_timeout_s=2.0, return_home=True, hold_s=5.0,
                 sigma_q=2.0, n_tags=None, orbit_radius_m=0.0,
                 estimate_margin_m=DEFAULT_ESTIMATE_MARGIN_M, silent_timeout_s=None,
                 silent_radius_m=100.0, target_max_sd_m=None, flight_time_s=None,
                 reserve_s=60.0, polygon=None, no_fly=None, region_inset_m=10.0,
                 sortie_choice=False, sortie_work_s=DEFAULT_SORTIE_WORK_S,
                 sortie_margin_s=DEFAULT_SORTIE_MARGIN_S, sortie_reach_m=DEFAULT_SORTIE_REACH_M):
        if mode not in self.MODES:
            raise ValueError(f"mode must be one of {self.MODES}, got {mode!r}")
        if search not in SEARCH_PATTERNS:
            raise ValueError(f"search must be one of {SEARCH_PATTERNS}, got {search!r}")
        self.mode = mode
        self.speed = positive("speed", speed)
        self.yaw_rate = math.radians(finite("yaw_rate_deg", yaw_rate_deg))
        self.step_s = positive("step_s", step_s)
        self.replan_s = positive("replan_s", replan_s)
        self.area = check_area(area)
        xmin, xmax, ymin, ymax = self.area
        self.altitude = None if altitude is None else float(altitude)
        self.geofence_margin = non_negative("geofence_margin", geofence_margin)
        m = self.geofence_margin
        self.fence = (xmin - m, xmax + m, ymin - m, ymax + m)
        self.max_accel = positive("max_accel", max_accel)
        self.max_climb = positive("max_climb", max_climb)
        self.search = search
        self.search_spacing_m = positive("search_spacing_m", search_spacing_m)
        self.pose_timeout_s = positive("pose_timeout_s", pose_timeout_s)
        self.return_home = bool(return_home)
        self.hold_s = non_negative("hold_s", hold_s)
        self.sigma_q = non_negative("sigma_q", sigma_q)
        if n_tags is not None and (not isinstance(n_tags, int) or n_tags < 1):
            raise ValueError(f"n_tags must be a positive integer or None, got {n_tags!r}")
        self.n_tags = n_tags
        self.orbit_radius_m = non_negative("orbit_radius_m", orbit_radius_m)
        self.silent_timeout_s = (None if silent_timeout_s is None
                                 else positive("silent_timeout_s", silent_timeout_s))
        self.silent_radius_m = positive("silent_radius_m", silent_radius_m)
        self.target_max_sd_m = (None if target_max_sd_m is None
                                else positive("target_max_sd_m", target_max_sd_m))
        margin = non_negative("estimate_margin_m", estimate_margin_m)
        self.plausible_box = (xmin - margin, xmax + margin, ymin - margin, ymax + margin)
        self.n_nonfinite_holds = 0   # setpoints replaced by a hold because a number was not finite
        self.n_implausible_poses = 0  # poses outside the plausible box (a hold each)
        # Look-ahead of the geofence: long enough to stop from full speed at
        # max_accel, and at least one replanning period.
        self.fence_lookahead_s = max(self.speed / self.max_accel, self.replan_s)
        self.altitude_gain = 0.5  # 1/s: climb rate per metre of altitude error
        self.home_radius_m = 3.0
        self.plausible_z_m = 10000.0  # |z| beyond this is not a multirotor's altitude
        self.flight_time_s = None if flight_time_s is None else positive("flight_time_s",
                                                                         flight_time_s)
        self.reserve_s = non_negative("reserve_s", reserve_s)
        if not isinstance(sortie_choice, bool):
            raise ValueError(f"sortie_choice must be true or false, got {sortie_choice!r}")
        self.sortie_choice = sortie_choice
        self.sortie_work_s = non_negative("sortie_work_s", sortie_work_s)
        self.sortie_margin_s = non_negative("sortie_margin_s", sortie_margin_s)
        self.sortie_reach_m = non_negative("sortie_reach_m", sortie_reach_m)
        self.region = survey_region(self.area, polygon, no_fly, region_inset_m)
        self.reset()

    # -- state ---------------------------------------------------------
    def reset(self):
        self._beliefs = {}
        self._home = None
        self._hold_altitude = self.altitude
        self._action = None          # (mode, target, velocity ndarray, replan_at)
        self._last_cmd = None        # (time, velocity ndarray)
        self._done_since = None
        self._waypoints = None
        self._waypoint_index = 0
        self._plan_held = False
        self._near_since = {}        # tag -> time the vehicle came within silent_radius_m
        self._silent = {}            # tag -> belief time when it was set aside
        self.n_silent = 0            # targets set aside (silent_timeout_s)
        self._sortie_start = None    # endurance: time of the sortie's first pose
        self._battery = None         # (time, flight seconds left) from the autopilot
        self.reserve_since = None    # time the reserve was reached (flying home since)
        self._at_home = False
        self._reset_sortie_choice()
        self._reset_operator()

    # -- checkpoints (resume across a reboot or a battery swap, docs/planner.md) ---------
    def checkpoint_state(self):
        """What the planner knows beyond the tracker's beliefs, JSON-ready: home,
        the beliefs it plans on, the tags set aside, the search pattern and how
        far it got (the searched ground), the last pose time and position."""
        return {"home": None if self._home is None else [float(v) for v in self._home],
                "beliefs": {str(t): {"tag": b.tag, "x": float(b.mean[0]), "y": float(b.mean[1]),
                                     "cov": [float(v) for v in b.cov.ravel()],
                                     "time": b.time, "localized": b.localized,
                                     "n_updates": b.n_updates}
                            for t, b in self._beliefs.items()},
                "silent": {str(t): float(v) for t, v in self._silent.items()},
                "n_silent": int(self.n_silent),
                "waypoints": None if self._waypoints is None
                else [[float(v) for v in w] for w in self._waypoints],
                "waypoint_index": int(self._waypoint_index),
                "last_cmd": None if self._last_cmd is None else
                [float(self._last_cmd[0]), float(self._last_cmd[1][0]), float(self._last_cmd[1][1])]}

    def restore_state(self, state, time_shift_s=0.0):
        """Continue from a ``checkpoint_state``, its times moved by ``time_shift_s``
        (new receiver clock minus old, from their UTC)."""
        shift = float(time_shift_s)
        self.reset()
        if state.get("home") is not None:
            self._home = tuple(float(v) for v in state["home"])
        for b in (state.get("beliefs") or {}).values():
            cov = np.asarray(b["cov"], dtype=float)
            self.update_estimate(dict(b, time=float(b["time"]) + shift, cov=cov,
                                      det_cov=float(np.linalg.det(cov.reshape(2, 2))),
                                      n_eff=0.0))
        self._silent = {int(t): float(v) + shift for t, v in (state.get("silent") or {}).items()}
        self.n_silent = int(state.get("n_silent", 0))
        if state.get("waypoints"):
            self._waypoints = [np.array(w, dtype=float) for w in state["waypoints"]]
            self._waypoint_index = int(state.get("waypoint_index", 0)) % len(self._waypoints)

    def hold_plan(self, held=True):
        """Hold the plan while the companion computer is not in control (the
        commander's status: pilot takeover, autopilot lost; docs/field.md,
        "Flight safety"): ``setpoint`` returns holds, beliefs and search
        progress are kept, and on release the next action is planned afresh
        with the acceleration limit starting from zero velocity."""
        if held and not self._plan_held:
            self._action = None
        self._plan_held = bool(held)

    @property
    def plan_held(self):
        return self._plan_held

    @property
    def home(self):
        return self._home

    def _plausible_xy(self, x, y):
        xmin, xmax, ymin, ymax = self.plausible_box
        return xmin <= x <= xmax and ymin <= y <= ymax

    def update_estimate(self, estimate):
        """Take a tracker estimate dict (schema ``estimate``); MessageError if malformed or
        if its mean lies more than ``estimate_margin_m`` outside the area."""
        validate_estimate(estimate)
        if not self._plausible_xy(estimate["x"], estimate["y"]):
            raise MessageError(f"estimate: keys 'x', 'y' = ({estimate['x']!r}, {estimate['y']!r}) "
                               f"lie outside the area plus estimate_margin_m {self.plausible_box}")
        self._beliefs[int(estimate["tag"])] = _Belief(estimate)

    def localized_tags(self):
        return sorted(t for t, b in self._beliefs.items() if b.localized)

    def mission_complete(self):
        """All tags localized: ``n_tags`` of them if given, else every tag heard (>= 1)."""
        n_loc = sum(b.localized for b in self._beliefs.values())
        if self.n_tags is not None:
            return n_loc >= self.n_tags
        heard = [b for b in self._beliefs.values() if b.n_updates > 0 or b.localized]
        return bool(heard) and all(b.localized for b in heard)

    def _candidates(self, sortie=True):
        """Tags heard but not localized: the set X of Algorithm 1, less those set
        aside as silent (``silent_timeout_s``) and not updated since, or by the
        operator, and those whose belief is broader than ``target_max_sd_m``;
        only the operator's chosen tag while there is one (``command``). With
        ``sortie_choice`` and a flight-time budget (and ``sortie``) only the
        sortie's tags (``_choose_sortie``)."""
        chosen = self._chosen_target()
        if chosen is not None:
            return [chosen]
        keep = self._sortie_tags if sortie else None
        return [b for b in self._beliefs.values() if not b.localized and b.n_updates > 0
                and not b.time <= self._silent.get(b.tag, -math.inf)
                and (keep is None or b.tag in keep)
                and (self.target_max_sd_m is None
                     or float(np.linalg.eigvalsh(b.cov)[-1]) < self.target_max_sd_m ** 2)]

    def _set_aside_silent(self, position, now):
        """Set aside the candidates whose predicted mean the vehicle has been near
        for ``silent_timeout_s`` without an update of their estimate."""
        if self.silent_timeout_s is None:
            return
        for b in self._candidates():
            mean, _ = predict_gaussian(b.mean, b.cov, now - b.time, self.sigma_q)
            if float(np.hypot(*(mean - position))) > self.silent_radius_m:
                self._near_since.pop(b.tag, None)
                continue
            since = max(self._near_since.setdefault(b.tag, now), b.time)
            if now - since >= self.silent_timeout_s:
                self._silent[b.tag] = b.time
                self._near_since.pop(b.tag, None)
                self.n_silent += 1

    # -- decisions -----------------------------------------------------
    def nearest_target(self, position, now):
        """Algorithm 1 line 1: the nearest unlocalized tag by predicted mean, or None."""
        best, best_d = None, math.inf
        for b in self._candidates():
            mean, _ = predict_gaussian(b.mean, b.cov, now - b.time, self.sigma_q)
            d = float(np.hypot(*(mean - position)))
            if d < best_d or (d == best_d and best is not None and b.tag < best.tag):
                best, best_d = b, d
        return best

    def predicted_target(self, belief, now, horizon_s):
        """Algorithm 1 line 2: belief predicted to ``now + horizon_s`` (mean, cov)."""
        return predict_gaussian(belief.mean, belief.cov, now + horizon_s - belief.time, self.sigma_q)

    def _heading_allowed(self, position):
        ends = position + self.speed * self.step_s * np.column_stack(
            (np.sin(DISCRETE_HEADINGS), np.cos(DISCRETE_HEADINGS)))
        xmin, xmax, ymin, ymax = self.fence
        ok = (ends[:, 0] >= xmin) & (ends[:, 0] <= xmax) & (ends[:, 1] >= ymin) & (ends[:, 1] <= ymax)
        if self.region is not None:
            ok &= self.region.segment_clearance(np.repeat(position[None], len(ends), 0),
                                                ends) >= self.region.hard_m
        return ok

    def _plan_tracking(self, position, now, target):
        if self.mode == "discretized":
            mean, _ = self.predicted_target(target, now, self.step_s)
            mean = self.via(position, mean)
            k = discretized_action(position, mean, self.speed, self.step_s,
                                   self._heading_allowed(position))
            h = DISCRETE_HEADINGS[k]
            velocity = self.speed * np.array([math.sin(h), math.cos(h)])
            return ("discretized", target.tag, velocity, now + self.step_s)
        mean, _ = self.predicted_target(target, now, self.replan_s)
        goal = self.via(position, mean)
        velocity = (orbit_action(position, mean, self.speed, self.orbit_radius_m)
                    if goal is mean else continuous_action(position, goal, self.speed))
        return ("continuous", target.tag, velocity, now + self.replan_s)

    def _plan_search(self, position, now):
        if self._waypoints is None:
            self._waypoints = self.search_pattern(tuple(position))
            self._waypoint_index = 0
        capture = max(self.speed * self.replan_s, 5.0)
        for _ in range(len(self._waypoints)):
            wp = np.asarray(self._waypoints[self._waypoint_index])
            if np.hypot(*(wp - position)) > capture:
                break
            self._waypoint_index = (self._waypoint_index + 1) % len(self._waypoints)
        wp = self.via(position, np.asarray(self._waypoints[self._waypoint_index]))
        return ("search", -1, continuous_action(position, wp, self.speed), now + self.replan_s)

    # -- the polygon and its no-fly zones (planning/region.py) -----------------------
    def search_pattern(self, start):
        """The search's waypoints from ``start``: the pattern over the rectangle, or with
        a region its lanes clipped to it (lawnmower) / its waypoints projected into it."""
        if self.region is None:
            return search_waypoints(self.search, self.area, start, self.search_spacing_m)
        if self.search == "lawnmower":
            return self.region.lawnmower(self.search_spacing_m, start)
        return [tuple(float(v) for v in self.region.project(w))
                for w in search_waypoints(self.search, self.region.box, start,
                                          self.search_spacing_m)]

    def reachable(self, goal):
        """``goal`` moved into the region (``SurveyRegion.project``); itself without one."""
        return goal if self.region is None else self.region.project(goal)

    def via(self, position, goal):
        """Where to fly now to reach ``goal``: itself without a region (the same object,
        so callers can tell), else the next waypoint of the route to its projection."""
        if self.region is None:
            return goal
        capture = max(self.speed * self.replan_s, 5.0)
        return self.region.route(position, self.region.project(goal), capture)

    def _plan_mission_end(self, position, now):
        if self._done_since is None:
            self._done_since = now
        home = None if self._home is None else self.reachable(np.asarray(self._home[:2]))
        if (not self.return_home or home is None or now - self._done_since < self.hold_s
                or np.hypot(*(home - position)) <= self.home_radius_m):
            return ("hold", -1, np.zeros(2), now + self.replan_s)
        # Slow down on the final approach so the vehicle stops at launch.
        dist = float(np.hypot(*(home - position)))
        speed = min(self.speed, dist / self.fence_lookahead_s)
        return ("return", -1, continuous_action(position, self.via(position, home), speed),
                now + self.replan_s)

    def _decide(self, position, now):
        """Desired (mode, target, velocity, replan_at), replanning only when due:
        the mission end, else the tracking action of the mode (``_track``), else
        the search. Every mode shares this order and the silent-target rule."""
        reserve = self._plan_reserve(position, now)
        if reserve is not None:
            return reserve
        self._choose_sortie(position, now)
        if self.mission_complete() or self._only_set_aside_left():
            return self._plan_mission_end(position, now)
        self._done_since = None
        self._set_aside_silent(position, now)
        action = self._track(position, now)
        if action is not None:
            return action
        current = self._action
        if current is not None and current[0] == "search" and now < current[3]:
            return current
        return self._plan_search(position, now)

    # -- endurance: the flight-time budget and its reserve (issue 22) ---------------
    def new_sortie(self, now=None):
        """A new battery: the budget starts again (at the next pose, or ``now``)."""
        self._sortie_start = None if now is None else float(now)
        self._battery = None
        self.reserve_since = None
        self._at_home = False
        self._reset_sortie_choice()

    def update_battery(self, now, time_left_s):
        """The autopilot's flight time remaining (BATTERY_STATUS time_remaining, s) at ``now``."""
        self._battery = (finite("now", now), non_negative("time_left_s", time_left_s))

    def flight_time_left_s(self, now):
        """Seconds of flight left: the budget less the sortie's flight time, or the
        battery's own figure when lower; None without either."""
        left = []
        if self.flight_time_s is not None and self._sortie_start is not None:
            left.append(self.flight_time_s - (now - self._sortie_start))
        if self._battery is not None:
            left.append(self._battery[1] - (now - self._battery[0]))
        return min(left) if left else None

    def reserve_left_s(self, position, now):
        """Flight time left once home at cruise speed, minus nothing: what the
        reserve is compared with (None without a budget or a home)."""
        left = self.flight_time_left_s(now)
        if left is None or self._home is None:
            return None
        return left - float(np.hypot(*(np.asarray(self._home[:2]) - position))) / self.speed

    @property
    def sortie_over(self):
        """Home again after the reserve was reached: time to land and swap the battery."""
        return self.reserve_since is not None and self._at_home

    def _plan_reserve(self, position, now):
        """Fly home when the flight time left would leave less than ``reserve_s``
        after the flight home (latched until ``new_sortie``); hold at home."""
        if self._sortie_start is None:
            self._sortie_start = float(now)
        if self.reserve_since is None:
            reserve = self.reserve_left_s(position, now)
            if reserve is None or reserve > self.reserve_s:
                return None
            self.reserve_since = float(now)
        home = self.reachable(np.asarray(self._home[:2]))
        dist = float(np.hypot(*(home - position)))
        self._at_home = dist <= self.home_radius_m
        if self._at_home:
            return ("hold", -1, np.zeros(2), now + self.replan_s)
        speed = min(self.speed, dist / self.fence_lookahead_s)
        return ("return", -1, continuous_action(position, self.via(position, home), speed),
                now + self.replan_s)

    def _reset_sortie_choice(self):
        self._sortie_tags = None     # tags this sortie works on (None: no budget, any)
        self._sortie_choice_at = -math.inf   # when the choice is due again
        self._sortie_heard = None    # the candidates it was made from
        self._arrived = {}           # tag -> when the vehicle came within sortie_reach_m

    @property
    def sortie_tags(self):
        """The tags this sortie works on (sorted), or None: any (no budget or no
        ``sortie_choice``)."""
        return None if self._sortie_tags is None else sorted(self._sortie_tags)

    def sortie_work_left_s(self, tag, distance_m, now):
        """Localization seconds a tag still needs: ``sortie_work_s`` less the time
        the vehicle has spent within ``sortie_reach_m`` of it this sortie."""
        if distance_m > self.sortie_reach_m:
            self._arrived.pop(tag, None)
            return self.sortie_work_s
        return max(0.0, self.sortie_work_s - (now - self._arrived.setdefault(tag, now)))

    def _choose_sortie(self, position, now):
        """Which heard tags this sortie works on (``_sortie_tags``), chosen again
        every ``replan_s`` and when the candidates change: each tag whose sortie
        from here fits the flight time left (planning/sortie.py
        ``sortie_flight_s``: to within ``sortie_reach_m`` of its predicted mean,
        ``sortie_work_s`` there less the time already spent that near it, then
        home at cruise speed with ``reserve_s`` left) with ``sortie_margin_s`` to
        spare; a tag already taken up is kept while it fits without the margin
        (the model's errors, e.g. the hover drain at take-off or a curved
        approach, must not make the sortie drop a tag half done); when none fits
        with the margin, those that fit without it. When none fits at all, the
        one tag this flight does quickest (all the work on one: a belief spreads
        between sorties, sigma_q, so work spread over several tags that no
        battery can finish finishes none; the reserve brings the vehicle home).
        Without ``sortie_choice`` or a budget: any tag (None). docs/planner.md
        "Endurance"."""
        left = self.flight_time_left_s(now)
        if not self.sortie_choice or left is None or self._home is None:
            self._sortie_tags = None
            return
        heard = self._candidates(sortie=False)
        key = tuple(sorted(b.tag for b in heard))
        if now < self._sortie_choice_at and key == self._sortie_heard:
            return
        self._sortie_choice_at, self._sortie_heard = now + self.replan_s, key
        if not heard or self._chosen_target() is not None:
            self._sortie_tags = None
            return
        home = np.asarray(self._home[:2])
        seconds = np.empty(len(heard))
        for i, b in enumerate(heard):
            mean, _ = predict_gaussian(b.mean, b.cov, now - b.time, self.sigma_q)
            work = self.sortie_work_left_s(b.tag, float(np.hypot(*(mean - position))), now)
            seconds[i] = sortie_flight_s(position, home, mean, work, self.speed,
                                         self.sortie_reach_m)
        budget = left - self.reserve_s
        begun = np.array([self._sortie_tags is not None and b.tag in self._sortie_tags
                          for b in heard])
        take = (seconds <= budget - self.sortie_margin_s) | (begun & (seconds <= budget))
        if not take.any():
            take = seconds <= budget
        if not take.any():
            take = np.arange(len(heard)) == int(np.argmin(seconds))
        self._sortie_tags = {b.tag for b, t in zip(heard, take) if t}

    def _track(self, position, now):
        """Algorithm 1's action toward the nearest target, or None without one.
        Replanned when the action has run its course, or at once when the task
        changed (new nearest tag, first tag heard, a tag just localized)."""
        target = self.nearest_target(position, now)
        if target is None:
            return None
        current = self._action
        if (current is not None and current[0] == self.mode and current[1] == target.tag
                and now < current[3]):
            return current
        return self._plan_tracking(position, now, target)

    # -- the setpoint --------------------------------------------------
    def override_command(self, now, vx, vy):
        """Tell the planner that (vx, vy) was flown instead of its command at ``now``
        (e.g. a rotation-for-bearing stop), so the acceleration limit starts from it."""
        self._last_cmd = (float(now), np.array([float(vx), float(vy)]))

    def hold_setpoint(self, now, target_tag=-1):
        """Zero velocity, zero yaw rate: what to fly when nothing else is safe."""
        self._last_cmd = (now, np.zeros(2))
        return {"time": float(now), "vx": 0.0, "vy": 0.0, "vz": 0.0, "yaw_rate": 0.0,
                "mode": "hold", "target_tag": int(target_tag)}

    def setpoint(self, pose, now):
        """Setpoint dict for time ``now`` given the latest pose dict (or None).

        Raises MessageError for a malformed pose (ValueError for a non-finite
        ``now``); returns a hold setpoint when there is no pose, it is older than
        ``pose_timeout_s`` or implausibly far from the area, or when any number
        of the setpoint would not be finite (module docstring).
        """
        now = float(now)
        if not math.isfinite(now):
            raise ValueError(f"now must be a finite time (s), got {now!r}")
        if pose is None:
            return self.hold_setpoint(now)
        validate_pose(pose)
        if now - float(pose["time"]) > self.pose_timeout_s:
            return self.hold_setpoint(now)
        if not self._plausible_xy(pose["x"], pose["y"]) or not abs(pose["z"]) <= self.plausible_z_m:
            self.n_implausible_poses += 1
            return self.hold_setpoint(now)
        try:
            with np.errstate(all="ignore"):
                sp = self._setpoint(pose, now)
        except ArithmeticError:
            sp = None
        if sp is None or not all(math.isfinite(sp[k]) for k in ("vx", "vy", "vz", "yaw_rate")):
            self.n_nonfinite_holds += 1
            self._action = None  # replan from scratch next time
            return self.hold_setpoint(now, -1 if sp is None else sp["target_tag"])
        return sp

    def _setpoint(self, pose, now):
        position = np.array([float(pose["x"]), float(pose["y"])])
        z = float(pose["z"])
        if self._home is None:
            self._home = (position[0], position[1], z)
        if self._hold_altitude is None:
            self._hold_altitude = z
        if self._plan_held or self._paused:
            return self.hold_setpoint(now)

        self._action = self._decide(position, now)
        mode, target, desired, _ = self._action
        velocity = self._limit(desired, position, now, pose)
        vz = min(max(self.altitude_gain * (self._hold_altitude - z), -self.max_climb), self.max_climb)
        gyrating = mode in GYRATING_MODES
        return {"time": now, "vx": float(velocity[0]), "vy": float(velocity[1]), "vz": float(vz),
                "yaw_rate": self.yaw_rate if gyrating else 0.0, "mode": mode,
                "target_tag": int(target)}

    def _limit(self, desired, position, now, pose):
        """Speed, acceleration and geofence limits, geofence last so it always holds."""
        velocity = limit_norm(np.asarray(desired, dtype=float), self.speed)
        if self._last_cmd is None:
            # first command: start from the vehicle's own velocity, allow one
            # 0.1 s step of acceleration
            previous = np.array([float(pose.get("vx", 0.0)), float(pose.get("vy", 0.0))])
            dt = 0.1
        else:
            previous = self._last_cmd[1]
            dt = max(0.0, now - self._last_cmd[0])
        velocity = previous + limit_norm(velocity - previous, self.max_accel * dt)
        velocity = clip_to_geofence(velocity, position, self.fence, self.fence_lookahead_s)
        if self.region is not None:
            velocity = self.region.limit_velocity(position, velocity, self.fence_lookahead_s)
        velocity = limit_norm(velocity, self.speed)
        self._last_cmd = (now, velocity)
        return velocity

    # -- the operator's commands (docs/planner.md "Operator commands") ----------
    def _reset_operator(self):
        self._paused = False         # the operator's pause: hold in place until resume
        self._chosen = None          # the operator's chosen target, or None
        self.choice_ended = None     # why the last choice ended (text), or None
        self.n_commands = 0          # commands carried out
        self.n_refused = 0           # valid commands that could not be carried out

    @property
    def paused(self):
        return self._paused

    @property
    def chosen(self):
        """The operator's chosen tag while it is the target, else None."""
        return None if self._chosen_target() is None else self._chosen

    def set_aside_tags(self):
        """Tags the operator set aside (until brought back)."""
        return sorted(t for t, v in self._silent.items() if v == math.inf)

    def silent_tags(self):
        """Tags set aside as silent (``silent_timeout_s``) and not updated since."""
        return sorted(t for t, v in self._silent.items() if v != math.inf
                      and t in self._beliefs and self._beliefs[t].time <= v)

    def _chosen_target(self):
        """The chosen tag's belief while it can be the target; the choice ends (for
        good) once the tag is localized or set aside (by the operator or as silent)."""
        tag = self._chosen
        if tag is None:
            return None
        b = self._beliefs.get(tag)
        ended = ("its estimate was dropped" if b is None else "it is localized" if b.localized
                 else "it was set aside" if b.time <= self._silent.get(tag, -math.inf) else None)
        if ended is not None:
            self._chosen = None
            self.choice_ended = f"tag{tag}: {ended}"
            return None
        return b

    def _only_set_aside_left(self):
        """Every heard tag is localized or set aside by the operator, at least one of
        them set aside, and with ``n_tags`` that many are localized or set aside: the
        mission ends (the operator gave up on those tags) instead of searching on."""
        aside = set(self.set_aside_tags())
        if not aside:
            return False
        heard = [b for b in self._beliefs.values() if b.n_updates > 0 or b.localized]
        if not all(b.localized or b.tag in aside for b in heard):
            return False
        n_loc = sum(b.localized for b in self._beliefs.values())
        done = n_loc + sum(1 for t in aside
                           if t not in self._beliefs or not self._beliefs[t].localized)
        return self.n_tags is None or done >= self.n_tags

    @staticmethod
    def check_command(command):
        """(cmd, tag) of a command dict ``{cmd: ..., tag: N}`` (tag only for the tag
        commands); MessageError naming the key if malformed."""
        if not isinstance(command, dict):
            raise MessageError(f"command: expected a dict, got {type(command).__name__}")
        cmd = command.get("cmd")
        if cmd not in OPERATOR_COMMANDS:
            raise MessageError(f"command: key 'cmd' must be one of {', '.join(OPERATOR_COMMANDS)}, "
                               f"got {cmd!r}")
        if cmd not in TAG_COMMANDS:
            return cmd, None
        tag = command.get("tag")
        if isinstance(tag, float) and tag.is_integer():
            tag = int(tag)          # (a PMT vector or a JSON reader may make it a float)
        if isinstance(tag, bool) or not isinstance(tag, int) or not 0 <= tag <= MAX_TAG_INDEX:
            raise MessageError(f"command {cmd}: key 'tag' must be a tag index "
                               f"0..{MAX_TAG_INDEX}, got {tag!r}")
        return cmd, tag

    def command(self, command):
        """Carry out one operator command (``check_command``); returns (ok, text):
        ok False when it cannot be done (e.g. choose a tag not heard yet), with why.
        MessageError if malformed. Never takes control from the pilot: pause holds
        the plan, resume only lifts the pause (the commander's hold stays)."""
        cmd, tag = self.check_command(command)
        if tag is not None and self.n_tags is not None and tag >= self.n_tags:
            raise MessageError(f"command {cmd}: key 'tag' = {tag} is not one of the "
                               f"{self.n_tags} tags")
        ok, text = getattr(self, "_cmd_" + cmd)(tag)
        if ok:
            self.n_commands += 1
        else:
            self.n_refused += 1
        return ok, text

    def _cmd_pause(self, _tag):
        if not self._paused:
            self._action = None
        self._paused = True
        return True, "planner paused: holding in place"

    def _cmd_resume(self, _tag):
        was = self._paused
        self._paused = False
        if self._plan_held:
            return True, "pause lifted; the plan stays held: the companion is not in control"
        return True, "planner resumed" if was else "planner was not paused"

    def _cmd_set_aside(self, tag):
        self._silent[tag] = math.inf
        self._near_since.pop(tag, None)
        self._action = None
        return True, f"tag{tag} set aside: not a target until brought back"

    def _cmd_bring_back(self, tag):
        if tag not in self._silent:
            return False, f"tag{tag} was not set aside"
        del self._silent[tag]
        self._action = None
        return True, f"tag{tag} brought back"

    def _cmd_choose(self, tag):
        b = self._beliefs.get(tag)
        if b is None or b.n_updates <= 0:
            return False, f"tag{tag} not heard yet: no belief to fly to"
        if b.localized:
            return False, f"tag{tag} is already localized"
        self._silent.pop(tag, None)          # choosing a set-aside tag brings it back
        self._chosen = tag
        self.choice_ended = None
        self._action = None
        return True, f"tag{tag} chosen: the target until localized or set aside"

    def _cmd_forget(self, tag):
        """The tracker forgot or reset the tag: its last belief is no longer the
        tracker's, so it is dropped here too (a new estimate brings the tag back)."""
        self._beliefs.pop(tag, None)
        self._near_since.pop(tag, None)
        self._action = None
        return True, f"tag{tag} forgotten by the planner"

    def operator_state(self):
        """The planner's state for the operator's page: paused, held (by the
        commander), the chosen tag (-1 none), the tags set aside by the operator and
        as silent, and why the last choice ended."""
        chosen = self.chosen
        return {"paused": self._paused, "held": self._plan_held,
                "chosen": -1 if chosen is None else int(chosen),
                "set_aside": [int(t) for t in self.set_aside_tags()],
                "silent": [int(t) for t in self.silent_tags()],
                "choice_ended": self.choice_ended or ""}
