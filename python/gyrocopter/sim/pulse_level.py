"""Pulse-level simulator: one RSSI value per tag pulse, fast.

For every pulse a tag emits, the received power at the directional antenna
(dBm at the antenna port, which is also the detector's ``rssi_db`` when it
runs with ``rssi_offset_db = receiver.full_scale_dbm``) is

    z = P - 10 n log10(d / d0) + G_r(Phi) - A_d + w,   w ~ N(0, sigma^2)

paper eq. (rssi_meas)/(full_rssi_meas) with ``A_d`` the ITU knife-edge loss of
the most significant terrain obstruction (paper eq. (terrainloss),
core.propagation) and sigma = ``rssi_noise_db``. A pulse whose measured
power is below ``the receiver's sensitivity
(``receiver.sensitivity_dbm``, or the power at which the pulse's E/N0 reaches
``receiver.detection_snr_db``) is lost (terrain shadowing and
antenna nulls cost detections, as on real flights); a pulse the tag did not
send (``impairments.missed_pulse_prob``) is lost too.

Tags random-walk (paper: F = I, Q = sigma_Q^2 diag(1, 1, 0), sigma_Q per
1 s step), reflected at the area's edges. Tracks and pulse times are drawn
lazily from seeds derived from the scenario's seed, so they do not depend on
how the caller slices time or flies, and measurement noise has its own stream
(``rng``): 30 ground truths x 35 noise runs as in the paper are
``track_seed`` x ``rng``.

Everything is vectorised over the pulses of a call; a call for one second of
a 5-tag scenario costs 0.1-0.3 ms (examples/bench_simulate.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.antenna import AntennaPattern
from ..core.frames import bearing_to, relative_bearing, wrap_pi
from ..core.propagation import log_distance_db, terrain_loss_db
from ..core.scenario import ScenarioError
from ..core.terrain import load_terrain
from . import conditions
from .trajectory import as_pose_function, pose_velocity

# pulse-message keys (docs/architecture.md) and the ground-truth keys added beside them
PULSE_KEYS = ("tag", "freq_hz", "time", "rssi_db", "snr_db", "noise_db", "width_s",
              "pose_valid", "x", "y", "z", "yaw")
TRUTH_KEYS = ("detected", "emitted", "true_x", "true_y", "true_z", "true_rssi_db",
              "true_bearing", "true_azimuth", "distance_m", "terrain_loss_db", "gain_db",
              "rssi_omni_db", "true_rssi_omni_db", "detected_omni", "vehicle_yaw",
              "true_x_rx", "true_y_rx", "true_yaw")

_BLOCK_PULSES = 512  # tracks are extended this many pulses at a time
SHADOWING_SEED_KEY = 0x5AD0  # SeedSequence([scenario seed, key]) of the shadowing fields


def _rng(seed_or_rng):
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    return np.random.default_rng(seed_or_rng)


class TagTracks:
    """Lazily generated pulse schedule and random-walk track of every tag.

    For tag i: ``times[i]`` (pulse centres, s), ``xs[i]``, ``ys[i]`` (position
    at each pulse, ENU m) and ``sent[i]`` (False where the tag skipped the
    pulse). Extended on demand up to any time.
    """

    def __init__(self, scenario, seed, start_positions=None):
        self.tags = scenario.tags
        # where tags may be: the area grown by area.tag_margin_m (a polygon area:
        # inside it or near its edge, sim.conditions.TagRegion)
        self.area = scenario.area.tag_bounds()
        self.region = conditions.TagRegion(scenario.area)
        self.missed_prob = scenario.impairments.missed_pulse_prob
        self.start_positions = start_positions
        n = len(self.tags)
        base = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        seqs = base.spawn(n + 2)
        self._rngs = [np.random.default_rng(s) for s in seqs[:n]]
        place = np.random.default_rng(seqs[n])
        motion_rngs = [np.random.default_rng(s) for s in seqs[n + 1].spawn(n)]
        xmin, xmax, ymin, ymax = self.area
        self.times, self.xs, self.ys, self.sent = [], [], [], []
        self._nominal_last = {}  # tags that switch rate: the last nominal pulse time
        for i, tag in enumerate(self.tags):
            if start_positions is not None:
                x0, y0 = (float(v) for v in start_positions[i])
            else:
                x0 = tag.x if tag.x is not None else place.uniform(xmin, xmax)
                y0 = tag.y if tag.y is not None else place.uniform(ymin, ymax)
            # first pulses staggered over the period (tag i in the i-th n-th of
            # it, at a random point of the first half of that slot): tags of
            # equal period would otherwise keep colliding in time for ever
            t_first = tag.period_s * (i + self._rngs[i].uniform(0.0, 0.5)) / n
            self.times.append(np.array([t_first]))
            self.xs.append(np.array([x0]))
            self.ys.append(np.array([y0]))
            self.sent.append(np.array([self._rngs[i].random() >= self.missed_prob]))
        # the paper's random walk in a rectangle keeps its vectorised reflection;
        # other motion models and polygon areas step in sim.conditions
        self._motion = [None if (tag.motion.model == "random_walk"
                                 and scenario.area.polygon is None)
                        else conditions.MotionState(tag, self.xs[i][0], self.ys[i][0],
                                                    motion_rngs[i])
                        for i, tag in enumerate(self.tags)]

    def extend_to(self, t):
        """Make sure every tag's schedule covers times up to ``t``."""
        for i in range(len(self.tags)):
            while self.times[i][-1] < t:
                self._extend(i)

    def _extend(self, i):
        tag, rng = self.tags[i], self._rngs[i]
        k0 = self.times[i].size
        k = np.arange(k0, k0 + _BLOCK_PULSES)
        if tag.period_changes:
            t_nominal = self._switching_schedule(i, k.size)
        else:
            t_nominal = self.times[i][0] + k * tag.period_s
        times = t_nominal + rng.uniform(-tag.period_jitter_s, tag.period_jitter_s, k.size)
        dt = np.diff(np.concatenate([self.times[i][-1:], times]))
        nx, ny = rng.standard_normal(k.size), rng.standard_normal(k.size)
        if self._motion[i] is None:
            step = tag.sigma_q_m * np.sqrt(dt)
            xmin, xmax, ymin, ymax = self.area
            x = _reflect(self.xs[i][-1] + np.cumsum(step * nx), xmin, xmax)
            y = _reflect(self.ys[i][-1] + np.cumsum(step * ny), ymin, ymax)
        else:
            x, y = conditions.walk_track(self._motion[i], self.region, self.xs[i][-1],
                                         self.ys[i][-1], dt, nx, ny)
        self.times[i] = np.concatenate([self.times[i], times])
        self.xs[i] = np.concatenate([self.xs[i], x])
        self.ys[i] = np.concatenate([self.ys[i], y])
        self.sent[i] = np.concatenate([self.sent[i], rng.random(k.size) >= self.missed_prob])

    def _switching_schedule(self, i, count):
        """The next ``count`` nominal pulse times of a collar that switches rate:
        each pulse one period (``TagSpec.period_at`` the pulse before) after the
        previous nominal time."""
        tag = self.tags[i]
        t = self._nominal_last.get(i, self.times[i][0])
        out = np.empty(count)
        for j in range(count):
            t += tag.period_at(t)
            out[j] = t
        self._nominal_last[i] = t
        return out

    def positions(self, t):
        """Tag positions (n_tags, 2) at time t (linear between pulses)."""
        self.extend_to(float(np.max(t)) + 1.0)
        return np.array([[np.interp(t, self.times[i], self.xs[i]),
                          np.interp(t, self.times[i], self.ys[i])]
                         for i in range(len(self.tags))])

    def between(self, t0, t1):
        """Pulses with t0 < time <= t1: (tag index, time, x, y, sent) arrays, time-sorted."""
        self.extend_to(t1)
        parts = []
        for i in range(len(self.tags)):
            a = np.searchsorted(self.times[i], t0, side="right")
            b = np.searchsorted(self.times[i], t1, side="right")
            if b > a:
                parts.append((np.full(b - a, i), self.times[i][a:b], self.xs[i][a:b],
                              self.ys[i][a:b], self.sent[i][a:b]))
        if not parts:
            e = np.empty(0)
            return np.empty(0, dtype=int), e, e, e, np.empty(0, dtype=bool)
        tag, t, x, y, s = (np.concatenate(c) for c in zip(*parts))
        order = np.argsort(t, kind="stable")
        return tag[order], t[order], x[order], y[order], s[order]


def _reflect(v, lo, hi):
    """Fold values back into [lo, hi] (a random walk reflected at the edges)."""
    span = hi - lo
    u = np.mod(v - lo, 2.0 * span)
    return lo + np.where(u > span, 2.0 * span - u, u)


class PulseLevelSimulator:
    """Pulse-level RSSI simulator for a scenario.

    Parameters
    ----------
    scenario : core.scenario.Scenario
    rng : seed or numpy Generator of the measurement noise (RSSI noise, carrier
        estimate); default: derived from scenario.seed.
    track_seed : seed of the tag tracks and pulse times; default derived from
        scenario.seed.
    start_positions : optional (n_tags, 2) start positions overriding the
        scenario's (for randomised Monte Carlo ground truths).
    terrain, pattern : optional prebuilt core.terrain.Terrain /
        core.antenna.AntennaPattern (to share them between many simulators).
    """

    def _check_above_ground(self, sc):
        """The vehicle's start must be above the ground there (a negative or low
        altitude flew underground, hearing nothing, without a word)."""
        v = sc.vehicle
        ground = float(self.terrain.height(v.x, v.y))
        if v.altitude_m <= ground + 0.5:
            raise ScenarioError(f"{sc.source}: key 'vehicle.altitude_m': {v.altitude_m:g} m is "
                                f"not above the terrain at the start ({ground:.1f} m above the "
                                f"origin's ground at x={v.x:g}, y={v.y:g})")

    def __init__(self, scenario, rng=None, track_seed=None, start_positions=None,
                 terrain=None, pattern=None):
        self.scenario = sc = scenario
        base = np.random.SeedSequence(sc.seed)
        terrain_seq, track_seq, noise_seq = base.spawn(3)
        if sc.terrain.seed is not None:
            terrain_seq = sc.terrain.seed
        self.terrain = terrain if terrain is not None else load_terrain(
            sc.terrain.terrain_kwargs(), sc.area.as_tuple(),
            seed=int(np.random.default_rng(terrain_seq).integers(2**31)),
            origin=(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m))
        self._check_above_ground(sc)
        self.pattern = pattern if pattern is not None else AntennaPattern.load(sc.antenna.pattern)
        self.profile_points = sc.terrain.profile_points
        self.rng = _rng(noise_seq if rng is None else rng)
        self.tracks = TagTracks(sc, track_seq if track_seed is None else track_seed,
                                start_positions)
        tags = sc.tags
        self.n_tags = len(tags)
        self._power = np.array([t.power_dbm for t in tags])
        self._n = np.array([t.pathloss_n for t in tags])
        self._d0 = np.array([t.ref_distance_m for t in tags])
        self._height = np.array([t.height_m for t in tags])
        self._width = np.array([t.pulse_width_s for t in tags])
        self._freq = np.array([t.freq_hz for t in tags])
        self._freq_offset = np.array([t.freq_offset_hz for t in tags])
        self._drift = np.array([t.drift_hz_per_s for t in tags])
        self._curved = np.array([bool(t.drift_hz_per_s2 or t.drift_curve) for t in tags])
        rx = sc.receiver
        self.noise_dbm = rx.noise_dbm()
        self._sensitivity = np.array([rx.sensitivity_for(t.pulse_width_s) for t in tags])
        self.samp_rate = rx.samp_rate
        self.freq_error_hz = rx.freq_error_hz
        self.sigma_db = sc.rssi_noise_db
        self.detector_model = rx.detector_model
        self.mount_offset = math.radians(sc.antenna.mount_offset_deg)
        self.omni_gain_db = sc.antenna.omni_gain_db
        # matched-filter processing gain of each tag's pulse: E/N0 = P * w * fs / N
        self._proc_gain_db = 10.0 * np.log10(self._width * self.samp_rate)
        # survey conditions (sim.conditions; docs/simulator.md "Survey conditions"):
        # the shadowing fields are fixed by the scenario's seed, like the terrain
        self.attitude = sc.vehicle.attitude
        self.shadowing = conditions.shadowing_fields(
            sc.propagation, sc.area.as_tuple(), self.n_tags,
            np.random.SeedSequence([sc.seed, SHADOWING_SEED_KEY]))
        self.telemetry_errors = conditions.telemetry_active(sc)

    # -- truth ---------------------------------------------------------------
    def tag_positions(self, t):
        """True tag positions (n_tags, 3) at time t: x, y and z (ground + tag height)."""
        xy = self.tracks.positions(float(t))
        z = self.terrain.height(xy[:, 0], xy[:, 1]) + self._height
        return np.column_stack([xy, z])

    def carrier_hz(self, tag, t):
        """True carrier of tag(s) at time(s) t: nominal + offset + drift * t, and
        for a collar that drifts non-linearly its curve (TagSpec.carrier_offset_hz)."""
        tag = np.asarray(tag)
        if not self._curved.any():
            return self._freq[tag] + self._freq_offset[tag] + self._drift[tag] * np.asarray(t)
        tag, t = np.broadcast_arrays(tag, np.asarray(t, dtype=float))
        out = self._freq[tag] + self._freq_offset[tag] + self._drift[tag] * t
        for i in np.flatnonzero(self._curved):
            sel = tag == i
            if np.any(sel):
                out = np.where(sel, self._freq[i] + self.scenario.tags[i].carrier_offset_hz(t), out)
        return out

    def received_power_dbm(self, tag, tx, ty, tz, ux, uy, uz, antenna_heading, freq_hz=None,
                           gain_db=None):
        """Noise-free received power (dBm), vectorised; also returns its parts.

        Returns (power_dbm, gain_db, terrain_loss_db, distance_m, phi,
        isotropic_dbm): ``isotropic_dbm`` is the power with a 0 dBi antenna.
        ``gain_db`` replaces the level pattern's gain (the tilted airframe's,
        sim.conditions.tilted_gain_db).
        """
        tag = np.asarray(tag)
        dx, dy = ux - tx, uy - ty
        horizontal = np.hypot(dx, dy)
        distance = np.sqrt(horizontal ** 2 + (uz - tz) ** 2)
        isotropic = log_distance_db(self._power[tag], self._n[tag], distance, self._d0[tag])
        phi = relative_bearing(tx, ty, ux, uy, antenna_heading)
        gain = self.pattern.gain_db(phi) if gain_db is None else gain_db
        f = self._freq[tag] if freq_hz is None else freq_hz
        loss = terrain_loss_db(self.terrain, tx, ty, tz, ux, uy, uz, f, self.profile_points)
        isotropic = isotropic - loss
        return isotropic + gain, gain, loss, distance, phi, isotropic

    def mean_rssi_dbm(self, tag, px, py, x, y, z, antenna_heading):
        """Noise-free RSSI (dBm) of tag ``tag`` if it were at (px, py), vectorised over px, py.

        The simulator's own model of a pulse received at the pose (x, y, z,
        antenna_heading): the tag's true P, n, d0 and carrier, its height
        above the DEM at (px, py), the antenna pattern and the knife-edge
        terrain loss over the same DEM profile (``received_power_dbm``, the
        same code and profile points, not an approximation). About 9 ms for
        10,000 positions (docs/tracker.md).
        """
        tag = int(tag)
        px = np.asarray(px, dtype=float)
        py = np.asarray(py, dtype=float)
        tz = self.terrain.height(px, py) + self._height[tag]
        return self.received_power_dbm(tag, px, py, tz, x, y, z, antenna_heading)[0]

    def rssi_mean_function(self):
        """f(px, py, pulse) -> ``mean_rssi_dbm`` at the pulse's tag and pose.

        For ``MultiTagTracker(model="rssi", rssi_mean_fn=...)``: the "RSSI-only
        with the exact model" (ideal) baseline, whose likelihood mean is the
        simulator's truth minus the noise. ``pulse["yaw"]`` is the antenna
        heading (as in the pulses this simulator and the pulse_detector
        emit). Uses only the model (terrain, antenna, tag constants), never
        the tag tracks.
        """
        def mean_rssi(px, py, pulse):
            return self.mean_rssi_dbm(pulse["tag"], px, py, pulse["x"], pulse["y"], pulse["z"],
                                      pulse["yaw"])
        return mean_rssi

    # -- simulation ------------------------------------------------------------
    def simulate(self, t0, t1, pose):
        """All pulses emitted in (t0, t1] as a dict of arrays (PULSE_KEYS + TRUTH_KEYS).

        ``pose``: PoseTrack, pose dict (extrapolated with its velocities) or
        callable f(times) -> (x, y, z, yaw) giving the *vehicle* pose; the
        antenna heading is vehicle yaw + antenna.mount_offset_deg.
        """
        tag, t, tx, ty, sent = self.tracks.between(t0, t1)
        pose_fn = as_pose_function(pose)
        ux, uy, uz, vehicle_yaw = (np.asarray(a, dtype=float) * np.ones_like(t)
                                   for a in pose_fn(t))
        heading = wrap_pi(vehicle_yaw + self.mount_offset)
        tz = self.terrain.height(tx, ty) + self._height[tag]
        tilted = None
        if self.attitude is not None:
            vx, vy = pose_velocity(pose, t)
            tilted = conditions.tilted_gain_db(
                self.pattern, self.attitude, self.scenario.vehicle.speed_m_s,
                tx, ty, tz, ux, uy, uz, vehicle_yaw, self.mount_offset, vx, vy)
        true_rssi, gain, loss, distance, phi, iso = self.received_power_dbm(
            tag, tx, ty, tz, ux, uy, uz, heading, gain_db=tilted)
        n = t.size
        noise = self.rng.standard_normal((2, n)) * self.sigma_db
        channel = self._channel_db(tag, ux, uy, n)
        if channel is not None:             # shadowing and fading reach both antennas
            true_rssi, iso = true_rssi + channel, iso + channel
        rssi = true_rssi + noise[0]
        true_omni = iso + self.omni_gain_db
        rssi_omni = true_omni + noise[1]
        sensitivity = self._sensitivity[tag]
        if self.detector_model == "ideal":
            detected, rssi = self._ideal_detector(rssi, self._proc_gain_db[tag], sent)
        else:
            detected = sent & (rssi >= sensitivity)
        freq_est = self.carrier_hz(tag, t) + self.freq_error_hz * self.rng.standard_normal(n)
        px, py, pz, pyaw = ux, uy, uz, heading          # the pose each pulse is stamped with
        if self.telemetry_errors:
            px, py, pz, pyaw = conditions.reported_pose(self.scenario, pose_fn, t, self.rng)
        attitude = {}
        if self.attitude is not None:
            # the autopilot reports the tilted airframe's Euler angles; the stamp is the
            # antenna frame's (docs/architecture.md "Attitude")
            pyaw, roll, pitch = conditions.reported_attitude(
                self.attitude, self.scenario.vehicle.speed_m_s, pyaw,
                math.radians(conditions.believed_mount_offset_deg(self.scenario)), vx, vy)
            attitude = {"roll": roll, "pitch": pitch}
        return {
            "tag": tag, "freq_hz": freq_est, "time": t, "rssi_db": rssi,
            "snr_db": rssi - self.noise_dbm + self._proc_gain_db[tag],
            "noise_db": np.full(n, self.noise_dbm), "width_s": self._width[tag],
            "pose_valid": np.ones(n, dtype=bool), "x": px, "y": py, "z": pz, "yaw": pyaw,
            **attitude,
            "detected": detected, "emitted": sent, "true_x": tx, "true_y": ty, "true_z": tz,
            "true_rssi_db": true_rssi, "true_bearing": phi,
            "true_azimuth": bearing_to(tx, ty, ux, uy), "distance_m": distance,
            "terrain_loss_db": loss, "gain_db": gain, "rssi_omni_db": rssi_omni,
            "true_rssi_omni_db": true_omni,
            "detected_omni": sent & (rssi_omni >= sensitivity),
            "vehicle_yaw": vehicle_yaw, "true_x_rx": ux, "true_y_rx": uy, "true_yaw": heading,
        }

    def _channel_db(self, tag, ux, uy, n):
        """Shadowing plus fading (dB) of each pulse (sim.conditions), None without them."""
        prop = self.scenario.propagation
        if self.shadowing is None and prop.fading == "none":
            return None
        out = conditions.fading_db(self.rng, n, prop.fading, prop.rician_k_db)
        if self.shadowing is not None:
            out = out + conditions.shadowing_db(self.shadowing, prop.shadowing_sigma_db,
                                                tag, ux, uy)
        return out

    def _ideal_detector(self, rssi, proc_gain_db, sent):
        """Detection and measured RSSI of the ideal noncoherent detector.

        |Y|^2 / N of the matched filter is noncentral chi-square (2 degrees
        of freedom, noncentrality 2 E/N0) over 2, so P_d = Q(2 gamma; 2,
        2 E/N0) with gamma = detection_snr_db as a threshold over the noise
        mean (analysis/detection_theory.py; the pulse_detector's automatic threshold
        is 12.6 dB). The amplitude estimate has the Cramer-Rao sd
        (10 / ln 10) / sqrt(2 E/N0) dB.
        """
        from scipy import stats
        en0 = 10.0 ** ((rssi - self.noise_dbm + proc_gain_db) / 10.0)
        gamma = 10.0 ** (self.scenario.receiver.detection_snr_db / 10.0)
        pd = stats.ncx2.sf(2.0 * gamma, df=2, nc=2.0 * en0)
        u, z = self.rng.random(rssi.size), self.rng.standard_normal(rssi.size)
        measured = rssi + z * (10.0 / math.log(10.0)) / np.sqrt(2.0 * en0)
        return sent & (u < pd), measured

    def pulses(self, t0, t1, pose, include_lost=False):
        """Pulses emitted in (t0, t1] as pulse-message dicts with truth keys.

        By default only detected pulses (what the pulse_detector would emit);
        ``include_lost=True`` also returns the lost ones (``detected`` False).
        Each dict has the docs/architecture.md pulse keys plus TRUTH_KEYS.
        """
        batch = self.simulate(t0, t1, pose)
        return batch_to_dicts(batch, None if include_lost else batch["detected"])


def batch_to_dicts(batch, mask=None):
    """Dict of arrays -> list of per-pulse dicts with Python scalars."""
    idx = np.flatnonzero(mask) if mask is not None else np.arange(batch["time"].size)
    cols = {k: np.asarray(v)[idx].tolist() for k, v in batch.items()}
    return [dict(zip(cols, row)) for row in zip(*cols.values())]


def mission_detection_rate(scenario, duration_s=None, rng=None, track=None):
    """Fraction of emitted pulses detected on the scenario's scripted mission."""
    from .vehicle import scripted_track
    sim = PulseLevelSimulator(scenario, rng=rng)
    duration = scenario.duration_s if duration_s is None else duration_s
    track = scripted_track(scenario, duration) if track is None else track
    batch = sim.simulate(0.0, duration, track)
    sent = batch["emitted"]
    return float(np.count_nonzero(batch["detected"]) / max(1, np.count_nonzero(sent)))
