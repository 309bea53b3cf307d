"""Per-tag particle filters and the multi-tag tracker (paper section "Object State Estimation").

``MultiTagTracker`` keeps one ``TagFilter`` per tag, created on the tag's
first message. Each tag filter is a ``ParticleFilter`` plus a *formulation*:
how the tag's pulses become likelihoods. Formulations (``model=``):

==========================  ===============================================
``pseudo_bearing``          the project default: ``pseudo_bearing_offset``
                            (chosen on NEES and error, docs/tracker.md)
``pseudo_bearing_rolling``  the paper as written: a window of the last m
                            pulses after every pulse, differenced likelihood
                            eq. (norm_likelihood); overlapping windows reuse
                            each pulse up to m-1 times
``pseudo_bearing_disjoint`` the same likelihood on windows that do not
                            overlap: every pulse used once
``pseudo_bearing_offset``   every pulse once, exact innovation form: a
                            per-particle Kalman filter over the drifting
                            offset (Rao-Blackwellised; zero drift = the exact
                            MA(1) conditional likelihood of each difference)
``rssi``                    RSSI-only, log-distance with given P and n
``bearing``                 rotation-for-bearing: bearing measurements
``dual_antenna``            directional minus omni RSSI at one instant
==========================  ===============================================

Inputs (plain dicts, schemas in core.messages and docs/tracker.md):
pulses (every model but ``bearing``; ``dual_antenna`` needs ``rssi_omni_db``),
windows (the pseudo-bearing and rssi models), bearing measurements
``{tag, time, x, y, bearing_rad, sigma_rad}`` (``bearing`` model).
Malformed input raises ``MessageError`` before any state changes. Schema-valid
but absurd input (a time from another clock, an RSSI of 1e308 dB, a pose far
outside the area, a tag past the filter cap) raises ``gates.ImplausibleMessage``
(a ``MessageError`` with a ``reason``), counted per reason in
``MultiTagTracker.rejections``; an update that would make a filter non-finite is
reverted and rejected the same way, so no estimate is ever non-finite
(estimation/gates.py, docs/tracker.md "Bad input").
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections import Counter, deque
from dataclasses import dataclass, field, fields
from typing import Callable, Optional

import numpy as np

from ..core import validate as checks
from ..core.messages import (MessageError, validate, validate_pose, validate_pulse,
                             validate_window)
from .boresight import BoresightBelief, gaussian_log_ratio, weighted_mean_var
from .consistency import ConsistencyTest, NoiseScale, predictive_normal_score
from .measurement_models import (GainTable, OffsetInnovations, OffsetTrendInnovations, bearing_loglik,
                                 differenced_window_loglik, dual_antenna_loglik,
                                 log_distance_rssi, pulse_gain_function, pulse_is_tilted,
                                 rssi_loglik, window_gains)
from .gates import (DEFAULT_MAX_AHEAD_S, DEFAULT_MAX_LATE_S, DEFAULT_MAX_TAGS,
                    DEFAULT_POSITION_MARGIN_M, DEFAULT_RSSI_LIMITS_DB, FOLD_LATENESS_KEYS,
                    ImplausibleMessage, TrackerClock, ValueGates, max_late_for_fold_s)
from .particle_filter import ParticleFilter
from .silence import SilenceModel, draw_outside_heard
from .windows import DEFAULT_M, DEFAULT_MAX_GAP_S, RssiWindower, check_window_policy

DEFAULT_MODEL = "pseudo_bearing_offset"
MODELS = ("pseudo_bearing", "pseudo_bearing_rolling", "pseudo_bearing_disjoint",
          "pseudo_bearing_offset", "rssi", "bearing", "dual_antenna")
BEARING = {"tag": "int", "time": "float", "x": "float", "y": "float",
           "bearing_rad": "float", "sigma_rad": "float"}
DEFAULT_OFFSET_DRIFT = 1.3  # dB per sqrt(s): NEES-consistent on the default scenario, docs/tracker.md
# the offset's rate (docs/tracker.md "Offset trend"): prior sd 1 dB/s (the path-loss
# trend closing in at 10 m/s from 100-300 m, n = 3, is 0.4-1.3 dB/s) and a drift of
# 0.3 dB/s per sqrt(s); 0 = the random walk alone
DEFAULT_OFFSET_RATE_SD = 1.0
DEFAULT_OFFSET_RATE_DRIFT = 0.3
DEFAULT_OUTLIER_PROB = 0.01  # robust innovations, docs/tracker.md
DEFAULT_LOCALIZED_DET = 2e4  # m^4, the paper's N_th
# Consistency and not hearing (docs/tracker.md "Honest in rough terrain"), chosen on
# rough-terrain, fast-tag and paper_sim missions: the noise scale over the last 30
# pulses, the chi-square test over the last 20, the missed-detection likelihood with
# a 200 m half-detection range (estimation/consistency.py, estimation/silence.py)
DEFAULT_NOISE_SCALE_WINDOW = 30
DEFAULT_CONSISTENCY_WINDOW = 20
DEFAULT_CONSISTENCY_ALPHA = 0.01
DEFAULT_SILENCE_RANGE_M = 200.0
# one pulse may not leave fewer than 2 % of the particles effective (ParticleFilter._tempered)
DEFAULT_MIN_ESS_FRACTION = 0.02
# prior sd (deg) of the boresight error of pseudo_bearing_offset (docs/tracker.md
# "Boresight error"): an antenna heading error common to all of a tag's pulses, each
# tag its own. With the offset's rate (below) measured on the scenario suite to remove
# a heading error's confident misses without making them in rough terrain (alone, or
# shared between tags, it made them there)
DEFAULT_BORESIGHT_SD_DEG = 5.0
DEFAULT_BORESIGHT_TAG_SD_DEG = 2.0  # tau: the part of it that differs between tags
# the per-particle static states a checkpoint carries (ParticleFilter.add_state)
STATIC_STATES = ("boresight", "tag_z")
# prior sd (m) of a tag's height about tag_z, in the tilted airframe's bearing
# (docs/tracker.md "Attitude"): the ground's relief under the survey
DEFAULT_TAG_HEIGHT_SD_M = 40.0
# Localization decision (docs/tracker.md "Localization"): det(cov) < N_th must hold on this
# many consecutive updates of a cloud that is not bimodal along its major axis (bimodality
# coefficient at most that of a uniform distribution, 5/9), so neither a transient dip of
# det(cov) nor a cloud split over two lobes declares a tag localized.
DEFAULT_LOCALIZE_UPDATES = 3
# ... except for rotation-for-bearing, whose every update is a whole 10 s turn's bearing
# (no per-pulse dip to guard against; three of them would cost some 40 s per tag)
BEARING_LOCALIZE_UPDATES = 1
DEFAULT_LOCALIZE_MAX_BIMODALITY = 5.0 / 9.0
BEARING_DISTRIBUTIONS = ("von_mises", "wrapped_normal")
# poses held for the missed-detection likelihood while the pulses of their time may
# still come (note_pose): 10 minutes at 25 Hz; older ones are dropped unjudged
MAX_POSES_HELD = 15000


def validate_bearing(msg):
    validate(msg, BEARING, "bearing")
    if msg["sigma_rad"] <= 0:
        raise MessageError(f"bearing: key 'sigma_rad' must be > 0, got {msg['sigma_rad']!r}")
    return msg


def validate_dual_pulse(msg):
    validate_pulse(msg)
    validate(msg, {"rssi_omni_db": "float"}, "pulse")
    return msg


def pulses_of_window(window):
    """The m pulses (dicts with tag, time, rssi_db, x, y, z, yaw and, when the
    window carries them, rssi_sigma_db, roll and pitch) a window was built from."""
    sig = window.get("rssi_sigma_db")
    out = [{"tag": window["tag"], "time": float(window["time_s"][k]),
            "rssi_db": float(window["rssi_db"][k]), "pose_valid": True,
            "x": float(window["x"][k]), "y": float(window["y"][k]),
            "z": float(window["z"][k]), "yaw": float(window["yaw"][k])}
           for k in range(int(window["m"]))]
    if sig is not None and len(sig) == len(out):
        for p, s in zip(out, sig):
            p["rssi_sigma_db"] = float(s)
    if "roll" in window and "pitch" in window:
        for p, r, q in zip(out, window["roll"], window["pitch"]):
            p["roll"], p["pitch"] = float(r), float(q)
    return out


def nees(estimate, truth_xy):
    """Normalised estimation error squared (x - x_true)^T P^-1 (x - x_true), 2 dof."""
    err = np.array([estimate["x"] - truth_xy[0], estimate["y"] - truth_xy[1]])
    cov = np.reshape(np.asarray(estimate["cov"], dtype=float), (2, 2))
    return float(err @ np.linalg.solve(cov, err))


class TagFilter:
    """One tag: a particle filter and the formulation that turns pulses into likelihoods."""

    def __init__(self, tag, config, gain_table, rng):
        self.tag = int(tag)
        self.config = config
        self.gain = gain_table
        self.pf = ParticleFilter(config["n_particles"], config["area"], config["sigma_q"], rng,
                                 prior=config.get("prior"),
                                 resample_threshold=config["resample_threshold"],
                                 regularization=config["regularization"],
                                 min_ess_fraction=config.get("min_ess_fraction", 0.0))
        self.localized_time = None
        self.last_time = None  # time of the last accepted message with a pose (tracker's gates)
        self._n_below = 0      # consecutive updates meeting the localization criterion
        self.suspect = False   # meets the localization criterion, but the model does not explain the data
        self.n_silences = 0    # silent periods weighed (process_silence)
        self.silence_time = None  # the last one's time
        self._setup()

    # -- formulation hooks (overridden) --------------------------------------
    def _setup(self):
        pass

    def _formulation_state(self):
        """The formulation's own state beside the particle filter's (for snapshots)."""
        return ()

    def _restore_formulation(self, state):
        pass

    def _forget_formulation_time(self):
        pass

    def explains_data(self):
        """Whether the model explains the tag's recent data: True, False, or None while
        too few pulses have been tested to say (estimation/consistency.py);
        formulations without a consistency test always do."""
        return True

    def consistency(self):
        """{noise_scale, consistency_nis}: the formulation's consistency figures, or {}."""
        return {}

    def judgement_state(self):
        """What a checkpoint keeps of the tag's judgement beside its particles (JSON-able):
        suspect, the last silence update, and the formulation's scores."""
        return {"suspect": bool(self.suspect), "silence_time": self.silence_time,
                "n_silences": int(self.n_silences), **self._scores_state()}

    def restore_judgement(self, state, time_shift_s=0.0):
        self.suspect = bool(state.get("suspect", False))
        t = state.get("silence_time")
        self.silence_time = None if t is None else float(t) + time_shift_s
        self.n_silences = int(state.get("n_silences", 0))
        self._restore_scores(state)

    def _scores_state(self):
        return {}

    def _restore_scores(self, state):
        pass

    def process_pulse(self, pulse):
        raise MessageError(f"model '{self.config['model']}' does not take pulses")

    def _restart_segment(self):
        """The formulation's per-particle state is unknown again (new particles)."""

    def process_silence(self, time, x, y, model):
        """No pulse of the tag during one period while the vehicle was at (x, y)
        (estimation/silence.py): weigh each particle by 1 - P_d, then re-draw the
        share of the cloud the silence says is elsewhere. True if the belief changed."""
        pf = self.pf
        pf.predict_to(time)
        p_d = model.detection_probability(np.hypot(pf.px - x, pf.py - y))
        p_belief = float(np.dot(pf.weights, p_d))
        if p_belief < 1e-6:
            return False
        pf.update(np.log1p(-p_d))
        share = model.wrong_share(p_belief, model.uniform_detection_probability(pf.area))
        k = int(round(share * pf.n))
        if k >= 1:
            pf.mix_in(draw_outside_heard(min(k, pf.n - 1), pf.area, model, x, y, pf.rng))
            self._restart_segment()
        self.n_silences += 1
        self._n_below = 0
        return True

    def process_window(self, window):
        raise MessageError(f"model '{self.config['model']}' does not take windows")

    def process_bearing(self, meas):
        raise MessageError(f"model '{self.config['model']}' does not take bearing measurements")

    # -- shared ------------------------------------------------------------------
    @property
    def particles(self):
        return self.pf.particles

    @property
    def weights(self):
        return self.pf.weights

    def _apply(self, time, loglik_fn):
        """Predict to ``time``, then update with loglik_fn(px, py) (paper eqs. (bayesian_predict/update))."""
        self.pf.predict_to(time)
        ok = self.pf.update(loglik_fn(self.pf.px, self.pf.py))
        if ok and self.localized_time is None:
            self._judge_localized()
        return ok

    def _judge_localized(self):
        """Localized once det(cov) < N_th on ``localize_updates`` consecutive updates of a
        unimodal cloud (DEFAULT_LOCALIZE_UPDATES; the paper's test is one update), while
        the model explains the data (else the tag is ``suspect``)."""
        c = self.config
        if (self.pf.det_cov() < c["localized_det"]
                and self.pf.bimodality() <= c["localize_max_bimodality"]):
            # a tight, unimodal cloud the model cannot explain is suspect, never
            # localized; one it has not been tested on a full window yet waits
            verdict = self.explains_data()
            self.suspect = verdict is False
            self._n_below = self._n_below + 1 if verdict else 0
        else:
            self._n_below = 0
            self.suspect = False
        if self._n_below >= c["localize_updates"]:
            self.localized_time = self.pf.time

    def reset(self):
        self.pf.reset(self.config.get("prior"))
        self.localized_time = None
        self.last_time = None
        self._n_below = 0
        self.suspect = False
        self.n_silences = 0
        self.silence_time = None
        self._setup()

    # -- snapshots (the tracker reverts an update that leaves the filter non-finite) --
    def snapshot(self):
        return (self.pf.snapshot(), self.localized_time, self.last_time,
                self._formulation_state(), self._n_below, self.suspect)

    def restore(self, state):
        (pf_state, self.localized_time, self.last_time, formulation, self._n_below,
         self.suspect) = state
        self.pf.restore(pf_state)
        self._restore_formulation(formulation)

    def changed_since(self, state):
        return self.pf.changed_since(state[0])

    def is_finite(self):
        return self.pf.is_finite()

    def forget_time(self):
        """Keep the belief, forget every time stamp (the tracker's clock was re-anchored):
        the next message starts a new segment without a prediction over the jump."""
        self.pf.time = None
        self.last_time = None
        self._forget_formulation_time()

    def estimate(self):
        """Estimate-schema dict (docs/architecture.md): mean, covariance, det, localized flag."""
        mean = self.pf.mean()
        cov = self.pf.covariance()
        det = self.pf.det_cov()
        return {"tag": self.tag, "time": float(self.pf.time if self.pf.time is not None else 0.0),
                "x": float(mean[0]), "y": float(mean[1]),
                "cov": np.array([cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]]),
                "det_cov": det, "localized": self.localized_time is not None,
                "n_eff": float(self.pf.last_ess), "n_updates": int(self.pf.n_updates),
                "suspect": bool(self.suspect and self.localized_time is None),
                "sigma_q": float(self.config["sigma_q"]),
                **self.consistency()}


class WindowTagFilter(TagFilter):
    """Differenced windows, paper eq. (norm_likelihood): rolling (hop 1) or disjoint (hop m)."""

    def _setup(self):
        c = self.config
        self.hop = 1 if c["model"] == "pseudo_bearing_rolling" else c["m"]
        self.windower = RssiWindower(c["m"], c["max_gap"], self.hop)
        self._last_used_time = -math.inf

    def _formulation_state(self):
        w = self.windower
        return (self._last_used_time, {k: list(v) for k, v in w._buffers.items()},
                dict(w._pending))

    def _restore_formulation(self, state):
        self._last_used_time, buffers, pending = state
        w = self.windower
        w.reset()
        for k, pulses in buffers.items():
            w._buffers[k] = deque(pulses, maxlen=w.m)
        w._pending.update(pending)

    def _forget_formulation_time(self):
        self.windower.reset()
        self._last_used_time = -math.inf

    def process_pulse(self, pulse):
        validate_pulse(pulse)
        updated = False
        for window in self.windower.push(pulse):
            updated |= self._update_window(window)
        return updated

    def process_window(self, window):
        validate_window(window)
        return self._update_window(window)

    def _update_window(self, window):
        times = window["time_s"]
        if times[-1] <= self._last_used_time:
            return False  # already used (the same window via pulses and via windows)
        if self.hop > 1 and times[0] <= self._last_used_time:
            return False  # overlaps a window already used: skip, each pulse once
        self._last_used_time = float(times[-1])
        sigma = self.config["sigma_db"]
        diff = np.asarray(window["diff_db"], dtype=float)
        x, y, yaw = (np.asarray(window[k], dtype=float) for k in ("x", "y", "yaw"))
        pulse_var = window_rssi_var(window)
        return self._apply(window["time"], lambda px, py: differenced_window_loglik(
            diff, window_gains(self.gain, px, py, x, y, yaw), sigma, pulse_var))


def pulse_rssi_var(pulse):
    """The pulse's own RSSI variance (dB^2): its rssi_sigma_db squared when the
    detector provides it (from the SNR, docs/detector.md "RSSI at low SNR"),
    else 0. The tracker's sigma_db stays the rest of the measurement noise
    (fading, the antenna model); the per-pulse part adds to it."""
    s = pulse.get("rssi_sigma_db")
    if s is None:
        return 0.0
    if isinstance(s, bool) or not isinstance(s, numbers.Real) or not (math.isfinite(s) and s >= 0.0):
        raise MessageError(f"pulse: key 'rssi_sigma_db' must be a finite number >= 0, got {s!r}")
    return float(s) ** 2


def window_rssi_var(window):
    """The window's pulses' own RSSI variances (dB^2, shape (m,)) from its
    ``rssi_sigma_db`` when it carries them (estimation/windows.py), else None."""
    s = window.get("rssi_sigma_db")
    if s is None:
        return None
    v = np.asarray(s, dtype=float)
    if v.shape != (int(window["m"]),) or not np.all(np.isfinite(v) & (v >= 0.0)):
        raise MessageError(f"window: key 'rssi_sigma_db' must be m={window['m']} finite "
                           f"numbers >= 0, got {s!r}")
    return v ** 2


class PulseTagFilter(TagFilter):
    """Base for per-pulse formulations; windows are unpacked into their new pulses."""

    def _setup(self):
        self._last_pulse_time = -math.inf

    def _formulation_state(self):
        return (self._last_pulse_time,)

    def _restore_formulation(self, state):
        (self._last_pulse_time,) = state

    def _forget_formulation_time(self):
        self._last_pulse_time = -math.inf

    def process_window(self, window):
        validate_window(window)
        updated = False
        for pulse in pulses_of_window(window):
            if pulse["time"] > self._last_pulse_time:
                updated |= self._update_pulse(pulse)
        return updated

    def process_pulse(self, pulse):
        validate_pulse(pulse)
        if not pulse["pose_valid"] or pulse["time"] <= self._last_pulse_time:
            return False
        return self._update_pulse(pulse)

    def _update_pulse(self, pulse):
        raise NotImplementedError


class OffsetTagFilter(PulseTagFilter):
    """Every pulse once: per-particle Kalman filter over the RSSI offset (measurement_models.OffsetInnovations)."""

    def _setup(self):
        super()._setup()
        c = self.config
        self.offset = (OffsetTrendInnovations(c["sigma_db"], c["offset_drift_db"],
                                              c["offset_rate_sd_db_s"], c["offset_rate_drift"],
                                              c["outlier_prob"])
                       if c.get("offset_rate_sd_db_s", 0.0) > 0.0 else
                       OffsetInnovations(c["sigma_db"], c["offset_drift_db"], c["outlier_prob"]))
        self.pf.aux.pop("offset", None)
        self.noise_scale = (NoiseScale(c["noise_scale_window"], c["noise_scale_max"])
                            if c["noise_scale_window"] else None)
        self.test = (ConsistencyTest(c["consistency_window"], c["consistency_alpha"])
                     if c["consistency_window"] else None)
        sd = math.radians(c["boresight_sd_deg"])
        self.boresight_prior = (0.0, sd)
        if sd > 0.0:
            # the antenna's true heading is the pose's yaw plus an unknown error b
            # common to the tag's pulses, each particle carrying its own b
            # (estimation/boresight.py, docs/tracker.md "Boresight error")
            self.pf.add_state("boresight", lambda k, rng: rng.normal(*self.boresight_prior, k),
                              drift=math.radians(c.get("boresight_drift_deg", 0.0)))

    def ensure_height_state(self):
        """The tag's height, a static state of N(tag_z, tag_height_sd_m^2) per particle
        (docs/tracker.md "Attitude"), drawn when the first pulse with an attitude
        comes (a level pulse does not depend on it: the level filter's random
        numbers stay as they were). None when the option is off."""
        c = self.config
        if "tag_z" not in self.pf.aux and c.get("tag_height_sd_m", 0.0) > 0.0:
            mean, sd = c["tag_z"], c["tag_height_sd_m"]
            self.pf.add_state("tag_z", lambda k, rng: rng.normal(mean, sd, k))
        return self.pf.aux.get("tag_z")

    def set_boresight_prior(self, mean, sd, fresh=False):
        """Replace the prior of the tag's boresight error b by N(mean, sd^2): the
        weights are multiplied by the ratio of the new prior to the old one under
        the data seen (estimation/boresight.py); ``fresh``: a filter that has seen
        nothing draws its b anew instead."""
        if "boresight" not in self.pf.aux or not sd > 0.0:
            return
        new = (float(mean), float(sd))
        old, self.boresight_prior = self.boresight_prior, new
        if fresh:
            self.pf.aux["boresight"] = self.pf.rng.normal(*new, self.pf.n)
        elif new != old:
            self.pf.update(gaussian_log_ratio(self.pf.aux["boresight"], new, old))

    def boresight_summary(self):
        """(mean, sd) rad of the tag's b under its particles, or None without the state."""
        b = self.pf.aux.get("boresight")
        if b is None:
            return None
        mean, var = weighted_mean_var(b, self.pf.weights)
        return mean, math.sqrt(var)

    def _formulation_state(self):
        return (self._last_pulse_time, self.offset.state(),
                None if self.noise_scale is None else self.noise_scale.state(),
                None if self.test is None else self.test.state())

    def _restore_formulation(self, state):
        (self._last_pulse_time, offset, scale, test) = state
        self.offset.restore(offset)
        if self.noise_scale is not None:
            self.noise_scale.restore(scale)
        if self.test is not None:
            self.test.restore(test)

    def explains_data(self):
        return True if self.test is None else self.test.verdict

    def _scores_state(self):
        return {"noise_scores2": [] if self.noise_scale is None else list(self.noise_scale.state()),
                "test_scores2": [] if self.test is None else list(self.test.state())}

    def _restore_scores(self, state):
        if self.noise_scale is not None:
            self.noise_scale.restore([float(v) for v in state.get("noise_scores2", [])])
        if self.test is not None:
            self.test.restore([float(v) for v in state.get("test_scores2", [])])

    def _restart_segment(self):
        """A new segment: the offset is unknown again (flat prior; no per-particle means)."""
        self.offset.restart()
        self.pf.aux.pop("offset", None)

    def consistency(self):
        out = {}
        if self.noise_scale is not None:
            out["noise_scale"] = self.noise_scale.value
        if self.test is not None:
            total, n = self.test.statistic
            out["consistency_nis"] = total / n if n else 1.0
        return out

    def _score(self, lam):
        """on_innovation hook: the pulse's predictive normal scores, before the update
        (estimation/consistency.py): at lambda = 1 for the noise scale, at the
        lambda in use for the test."""
        if self.noise_scale is None and self.test is None:
            return None
        eps, k = self.config["outlier_prob"], OffsetInnovations.OUTLIER_SCALE

        def push(innovation, s):
            w = self.pf.weights
            q1 = predictive_normal_score(innovation, s, w, eps, k)
            if self.noise_scale is not None:
                self.noise_scale.push(q1)
            if self.test is not None:
                self.test.push(q1 if lam == 1.0 else
                               predictive_normal_score(innovation, lam * s, w, eps, k))
        return push

    def _forget_formulation_time(self):
        super()._forget_formulation_time()
        self._restart_segment()

    def _update_pulse(self, pulse):
        t = pulse["time"]
        pulse_var = pulse_rssi_var(pulse)  # (checked before any state changes)
        if t - self._last_pulse_time > self.config["max_gap"]:
            self._restart_segment()   # the offset is unknown again after a long gap
        self._last_pulse_time = t
        z = pulse["rssi_db"]


        lam = 1.0 if self.noise_scale is None else self.noise_scale.value

        tilted = pulse_is_tilted(pulse, self.config)
        gain_of = pulse_gain_function(self.gain, pulse, self.config,
                                      self.ensure_height_state() if tilted else None)

        def loglik(px, py):
            yaw = pulse["yaw"]
            if "boresight" in self.pf.aux:
                yaw = yaw + self.pf.aux["boresight"]
            residual = z - gain_of(px, py, yaw)
            ll, self.pf.aux["offset"] = self.offset.update(
                residual, self.pf.aux.get("offset"), t, pulse_var, lam, self._score(lam))
            return ll

        if "offset" not in self.pf.aux:
            # first pulse of a segment: sets the offset, carries no position information
            self.pf.predict_to(t)
            loglik(self.pf.px, self.pf.py)
            return False
        return self._apply(t, loglik)


class RssiTagFilter(PulseTagFilter):
    """RSSI-only baseline: z ~ N(P - 10 n log10(d/d0) + G_r(Phi), sigma^2), paper eq. (rssi_meas)."""

    def _update_pulse(self, pulse):
        c = self.config
        sigma = math.sqrt(c["sigma_db"] ** 2 + pulse_rssi_var(pulse))  # (checked first)
        self._last_pulse_time = pulse["time"]
        z = pulse["rssi_db"]
        ux, uy, uz, yaw = pulse["x"], pulse["y"], pulse["z"], pulse["yaw"]
        gain_of = pulse_gain_function(self.gain, pulse, c)

        def loglik(px, py):
            if c["rssi_mean_fn"] is not None:  # a caller-supplied exact model (e.g. with terrain)
                h = c["rssi_mean_fn"](px, py, pulse)
            else:
                h = log_distance_rssi(px, py, ux, uy, uz, c["rssi_power_dbm"], c["rssi_pathloss_n"],
                                      c["rssi_d0"], c["tag_z"]) + gain_of(px, py, yaw)
            return rssi_loglik(z, h, sigma)

        return self._apply(pulse["time"], loglik)


class DualAntennaTagFilter(PulseTagFilter):
    """Dual-antenna pseudo-bearing: z_dir - z_omni ~ N(G_r(Phi) - G_omni, 2 sigma^2)."""

    def process_window(self, window):
        raise MessageError("model 'dual_antenna' needs pulses with 'rssi_omni_db', not windows")

    def process_pulse(self, pulse):
        validate_dual_pulse(pulse)
        return super().process_pulse(pulse)

    def _update_pulse(self, pulse):
        c = self.config
        self._last_pulse_time = pulse["time"]
        diff = pulse["rssi_db"] - pulse["rssi_omni_db"]
        sigma_diff = math.sqrt(2.0) * c["sigma_db"]  # both receivers add sigma^2
        return self._apply(pulse["time"], lambda px, py: dual_antenna_loglik(
            diff, self.gain.gain_from(px, py, pulse["x"], pulse["y"], pulse["yaw"]),
            c["omni_gain_db"], sigma_diff))


class BearingTagFilter(TagFilter):
    """Rotation-for-bearing baseline: compass bearing with von Mises / wrapped-normal noise."""

    def process_bearing(self, meas):
        validate_bearing(meas)
        return self._apply(meas["time"], lambda px, py: bearing_loglik(
            meas["bearing_rad"], px, py, meas["x"], meas["y"], meas["sigma_rad"],
            self.config["bearing_distribution"]))


FORMULATIONS = {
    "pseudo_bearing_rolling": WindowTagFilter,
    "pseudo_bearing_disjoint": WindowTagFilter,
    "pseudo_bearing_offset": OffsetTagFilter,
    "rssi": RssiTagFilter,
    "bearing": BearingTagFilter,
    "dual_antenna": DualAntennaTagFilter,
}


@dataclass(frozen=True)
class TrackerConfig:
    """Every option of ``MultiTagTracker``, typed and checked once (docs/tracker.md).

    The tracker block, ``gyrocopter mission``/``replay``, the mission set-up
    (mission/setup.py) and the benchmarks all build one of these. ``None``
    is the one meaning of "unset": ``seed`` None draws fresh entropy,
    ``n_tags`` None accepts any tag index >= 0, ``pattern`` None is the
    bundled H antenna, ``prior`` None is uniform over ``area`` and
    ``rssi_mean_fn`` None is the log-distance model.

    Fields (units)
    --------------
    model : one of MODELS; "pseudo_bearing" means the default formulation.
    n_particles : particles per tag.
    area : (xmin, xmax, ymin, ymax) m, the search area of the uniform prior.
    sigma_db : RSSI noise standard deviation sigma (dB) of one pulse.
    sigma_q : random-walk sigma_Q (m per sqrt(s); the paper's 2 m per 1 s step).
    pattern : AntennaPattern or a spec for AntennaPattern.load ("default" and ""
        are the same as None: the bundled H antenna).
    localized_det : det(cov_xy) threshold (m^4) below which a tag is localized
        (sticky until reset), once it has held on ``localize_updates`` consecutive
        updates (None: 3, or 1 for "bearing") of a cloud whose bimodality coefficient
        along its major axis is at most ``localize_max_bimodality`` (docs/tracker.md
        "Localization").
    seed : int >= 0 or None; tag k's filter uses np.random.default_rng([seed, k]).
    n_tags : if given, tags outside [0, n_tags) are rejected as unknown.
    m, max_gap : window policy (pulses, seconds) of the pseudo-bearing models;
        max_gap also restarts the offset of ``pseudo_bearing_offset``.
    offset_drift_db : drift of the RSSI offset, dB per sqrt(s) (pseudo_bearing_offset).
    boresight_sd_deg, boresight_tag_sd_deg, boresight_shared : pseudo_bearing_offset:
        prior sd (deg) of the antenna heading error each particle carries, the part
        of it that differs between tags, and whether a localized tag passes what it
        learnt to the others (docs/tracker.md "Boresight error"; 0 = no such state).
    boresight_drift_deg : pseudo_bearing_offset with boresight_sd_deg > 0: the heading
        error as a random walk of this sd (deg per sqrt(s)) instead of a constant
        (0, the default; docs/tracker.md "Boresight drift").
    offset_rate_sd_db_s, offset_rate_drift : pseudo_bearing_offset: prior sd (dB/s) of
        the offset's rate at the start of a segment and its drift (dB/s per sqrt(s)),
        a local linear trend (measurement_models.OffsetTrendInnovations; docs/tracker.md
        "Offset trend"); 0 = no rate state, the offset a random walk.
    outlier_prob : pseudo_bearing_offset: prior probability that an innovation is an
        outlier from a 5x wider Gaussian (robust likelihood; 0 = plain Gaussian).
    rssi_power_dbm, rssi_pathloss_n, rssi_d0 : the rssi model's P (dB at d0), n, d0 (m).
    tag_z : tag height (m) used in distances, and in the tag's elevation when a
        pulse carries the attitude.
    use_attitude : pulses with ``roll`` and ``pitch`` (the antenna frame's attitude)
        are read with the bearing in the airframe's tilted plane
        (core.frames.body_relative_bearing; docs/tracker.md "Attitude") by the
        pseudo_bearing_offset and rssi models; False: the level bearing, always.
    rssi_mean_fn : optional f(px, py, pulse) -> predicted RSSI (dB) per particle,
        replacing the log-distance model of ``rssi`` (e.g. the simulator's own
        propagation with terrain, the paper's "exact model" baseline).
    omni_gain_db : omni antenna gain (dB) of the dual_antenna model.
    bearing_distribution : "von_mises" or "wrapped_normal".
    resample_threshold, regularization : see ParticleFilter.
    prior : optional (n_particles, 2) initial particles for every tag.
    max_tags : with ``n_tags`` unset, at most this many filters; a message for
        a further tag is rejected ("tag_cap").
    max_late_s, max_ahead_s : time window (s) around the tracker's clock (the
        latest accepted time) outside which a message is rejected ("time_late",
        "time_ahead"); late pulses of a folded K-pulse detection must fit.
    rssi_limits_db : (low, high) dB outside which an RSSI is rejected ("rssi_range").
    position_margin_m : a pose farther than this outside ``area`` is rejected
        ("position_range"). The gates, their fixed bounds and the clock's
        re-anchoring are described in estimation/gates.py.
    """

    model: str = "pseudo_bearing"
    n_particles: int = 10000
    area: tuple = (0.0, 1000.0, 0.0, 1000.0)
    sigma_db: float = 2.0
    sigma_q: float = 2.0
    pattern: object = None
    localized_det: float = DEFAULT_LOCALIZED_DET
    localize_updates: Optional[int] = None
    localize_max_bimodality: float = DEFAULT_LOCALIZE_MAX_BIMODALITY
    seed: Optional[int] = None
    n_tags: Optional[int] = None
    m: int = DEFAULT_M
    max_gap: float = DEFAULT_MAX_GAP_S
    offset_drift_db: float = DEFAULT_OFFSET_DRIFT
    offset_rate_sd_db_s: float = DEFAULT_OFFSET_RATE_SD
    offset_rate_drift: float = DEFAULT_OFFSET_RATE_DRIFT
    outlier_prob: float = DEFAULT_OUTLIER_PROB
    rssi_power_dbm: float = 10.0
    rssi_pathloss_n: float = 2.0
    rssi_d0: float = 1.0
    tag_z: float = 0.0
    rssi_mean_fn: Optional[Callable] = field(default=None, compare=False)
    omni_gain_db: float = 0.0
    bearing_distribution: str = "von_mises"
    resample_threshold: float = 0.5
    regularization: float = 0.5
    prior: Optional[object] = field(default=None, compare=False, repr=False)
    max_tags: int = DEFAULT_MAX_TAGS
    max_late_s: float = DEFAULT_MAX_LATE_S
    max_ahead_s: float = DEFAULT_MAX_AHEAD_S
    rssi_limits_db: tuple = DEFAULT_RSSI_LIMITS_DB
    position_margin_m: float = DEFAULT_POSITION_MARGIN_M
    noise_scale_window: int = DEFAULT_NOISE_SCALE_WINDOW
    noise_scale_max: float = 25.0
    consistency_window: int = DEFAULT_CONSISTENCY_WINDOW
    consistency_alpha: float = DEFAULT_CONSISTENCY_ALPHA
    silence_range_m: Optional[float] = DEFAULT_SILENCE_RANGE_M
    silence_pd: float = 0.7
    silence_width_m: float = 30.0
    silence_period_s: float = 1.0
    silence_delay_s: float = 2.0
    silence_wrong_prior: float = 0.01
    min_ess_fraction: float = DEFAULT_MIN_ESS_FRACTION
    boresight_sd_deg: float = DEFAULT_BORESIGHT_SD_DEG
    boresight_tag_sd_deg: float = DEFAULT_BORESIGHT_TAG_SD_DEG
    boresight_shared: bool = False
    boresight_drift_deg: float = 0.0
    use_attitude: bool = True
    tag_height_sd_m: float = DEFAULT_TAG_HEIGHT_SD_M

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")
        put("n_particles", checks.integer("n_particles", self.n_particles, 2))
        put("area", checks.check_area(self.area))
        put("sigma_db", checks.positive("sigma_db", self.sigma_db))
        put("sigma_q", checks.non_negative("sigma_q", self.sigma_q))
        if isinstance(self.pattern, str) and self.pattern in ("", "default"):
            put("pattern", None)
        put("localized_det", checks.positive("localized_det", self.localized_det))
        put("localize_updates", checks.integer("localize_updates", self.localize_updates, 1,
                                         optional=True))
        put("localize_max_bimodality", checks.positive("localize_max_bimodality",
                                                       self.localize_max_bimodality))
        put("seed", checks.integer("seed", self.seed, 0, optional=True))
        put("n_tags", checks.integer("n_tags", self.n_tags, 1, optional=True))
        check_window_policy(self.m, self.max_gap)
        put("m", int(self.m))
        put("max_gap", float(self.max_gap))
        put("offset_drift_db", checks.non_negative("offset_drift_db (dB per sqrt(s))",
                                                     self.offset_drift_db))
        put("offset_rate_sd_db_s", checks.non_negative("offset_rate_sd_db_s (dB/s)",
                                                         self.offset_rate_sd_db_s))
        put("offset_rate_drift", checks.non_negative("offset_rate_drift (dB/s per sqrt(s))",
                                                       self.offset_rate_drift))
        outlier = checks.finite("outlier_prob", self.outlier_prob)
        if not 0.0 <= outlier < 1.0:
            raise ValueError(f"outlier_prob must be in [0, 1), got {self.outlier_prob!r}")
        put("outlier_prob", outlier)
        for name in ("rssi_power_dbm", "rssi_pathloss_n", "tag_z", "omni_gain_db",
                     "resample_threshold", "regularization"):
            put(name, checks.finite(name, getattr(self, name)))
        put("rssi_d0", checks.positive("rssi_d0", self.rssi_d0))
        if self.rssi_mean_fn is not None and not callable(self.rssi_mean_fn):
            raise ValueError("rssi_mean_fn must be None or a callable f(px, py, pulse)")
        if self.bearing_distribution not in BEARING_DISTRIBUTIONS:
            raise ValueError(f"bearing_distribution must be one of {BEARING_DISTRIBUTIONS}, "
                             f"got {self.bearing_distribution!r}")
        for name in ("noise_scale_window", "consistency_window"):
            n = checks.integer(name, getattr(self, name), 0)
            if n == 1:
                raise ValueError(f"{name} must be 0 (off) or >= 2, got 1")
            put(name, n)
        for name in ("boresight_sd_deg", "boresight_tag_sd_deg"):
            put(name, checks.non_negative(name, getattr(self, name)))
            if getattr(self, name) > 45.0:
                raise ValueError(f"{name} must be in [0, 45] deg, got {getattr(self, name)!r}")
        put("boresight_drift_deg", checks.non_negative("boresight_drift_deg (deg per sqrt(s))",
                                                       self.boresight_drift_deg))
        if self.boresight_drift_deg > 10.0:
            raise ValueError(f"boresight_drift_deg must be in [0, 10] deg per sqrt(s), "
                             f"got {self.boresight_drift_deg!r}")
        if not isinstance(self.boresight_shared, (bool, np.bool_)):
            raise ValueError(f"boresight_shared must be true or false, got {self.boresight_shared!r}")
        put("boresight_shared", bool(self.boresight_shared))
        if not isinstance(self.use_attitude, (bool, np.bool_)):
            raise ValueError(f"use_attitude must be true or false, got {self.use_attitude!r}")
        put("use_attitude", bool(self.use_attitude))
        put("tag_height_sd_m", checks.non_negative("tag_height_sd_m", self.tag_height_sd_m))
        put("noise_scale_max", checks.finite("noise_scale_max", self.noise_scale_max))
        if self.noise_scale_max < 1.0:
            raise ValueError(f"noise_scale_max must be >= 1, got {self.noise_scale_max!r}")
        alpha = checks.finite("consistency_alpha", self.consistency_alpha)
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"consistency_alpha must be in (0, 1), got {self.consistency_alpha!r}")
        put("consistency_alpha", alpha)
        if self.silence_range_m is not None:
            # the model checks its own bounds; say which option broke one
            names = {"p_max": "silence_pd", "range_m": "silence_range_m",
                     "width_m": "silence_width_m", "period_s": "silence_period_s",
                     "delay_s": "silence_delay_s", "wrong_prior": "silence_wrong_prior"}
            try:
                self.silence_model()
            except ValueError as exc:
                text = str(exc)
                for field_name, option in names.items():
                    text = text.replace(f"silence {field_name} ", f"{option} ")
                raise ValueError(text) from None

    def silence_model(self):
        """The missed-detection model (estimation/silence.py), or None when
        ``silence_range_m`` is None (off)."""
        if self.silence_range_m is None:
            return None
        return SilenceModel(p_max=self.silence_pd, range_m=self.silence_range_m,
                            width_m=self.silence_width_m, period_s=self.silence_period_s,
                            delay_s=self.silence_delay_s, wrong_prior=self.silence_wrong_prior)

    @classmethod
    def option_names(cls):
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_options(cls, **options):
        """TrackerConfig(**options), refusing unknown names with a ValueError naming them."""
        return cls().replace(**options)

    def replace(self, **changes):
        """A copy with some options changed (checked like the constructor)."""
        unknown = sorted(set(changes) - set(self.option_names()))
        if unknown:
            raise ValueError(f"{unknown} are not tracker options (TrackerConfig fields: "
                             f"{', '.join(self.option_names())})")
        return dataclasses.replace(self, **changes)

    def admitting_folds(self, detector_kwargs):
        """This config, its ``max_late_s`` raised to what a pulse detector built with
        ``detector_kwargs`` (its keyword arguments: ``fold_pulses``, ``fold_period_s``,
        ``fold_period_tolerance_s``, ``fold_jitter_s``, the block's defaults where
        missing; the rest ignored) emits late (estimation.gates.max_late_for_fold_s),
        unless it admits more already."""
        if int(detector_kwargs.get("fold_pulses", 1)) <= 1:
            return self
        late = max_late_for_fold_s(**{k: detector_kwargs[k] for k in FOLD_LATENESS_KEYS
                                      if k in detector_kwargs})
        out = self if self.max_late_s >= late else self.replace(max_late_s=late)
        # a fold's pulse is heard that late: silence is judged only after it
        if out.silence_range_m is not None and out.silence_delay_s < late:
            out = out.replace(silence_delay_s=late)
        return out

    @property
    def resolved_localize_updates(self):
        """``localize_updates``, or when unset 1 for "bearing" and DEFAULT_LOCALIZE_UPDATES
        for every other model."""
        if self.localize_updates is not None:
            return self.localize_updates
        return BEARING_LOCALIZE_UPDATES if self.model == "bearing" else DEFAULT_LOCALIZE_UPDATES

    @property
    def resolved_model(self):
        """The formulation that runs: "pseudo_bearing" is DEFAULT_MODEL."""
        return DEFAULT_MODEL if self.model == "pseudo_bearing" else self.model

    def to_record(self):
        """JSON-able dict of every option, for result files: the pattern by its
        spec or name, a prior and an rssi_mean_fn by a description."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["area"] = list(self.area)
        p = self.pattern
        out["pattern"] = "default" if p is None else (p if isinstance(p, str)
                                                      else getattr(p, "name", repr(p)))
        out["prior"] = None if self.prior is None else \
            f"custom ({np.shape(self.prior)[0]} particles)"
        fn = self.rssi_mean_fn
        out["rssi_mean_fn"] = None if fn is None else getattr(fn, "__qualname__", repr(fn))
        return out


class MultiTagTracker:
    """One particle filter per tag, created on the tag's first message.

    ``MultiTagTracker(config)`` with a TrackerConfig (every option and its
    unit is documented there); ``MultiTagTracker(**options)`` is the same as
    ``MultiTagTracker(TrackerConfig(**options))`` and ``MultiTagTracker(config,
    **options)`` as ``MultiTagTracker(config.replace(**options))``.
    ``options`` is that TrackerConfig; ``config`` the resolved settings
    the tag filters read. Messages pass the plausibility gates of
    estimation/gates.py first; rejections are counted in ``rejections``.
    """

    def __init__(self, config=None, **options):
        if config is None:
            config = TrackerConfig.from_options(**options)
        elif not isinstance(config, TrackerConfig):
            raise TypeError(f"MultiTagTracker: config must be a TrackerConfig, got {config!r}")
        elif options:
            config = config.replace(**options)
        self.options = config
        resolved = config.resolved_model
        self.config = {
            "model": resolved, "requested_model": config.model, "n_particles": config.n_particles,
            "area": config.area, "sigma_db": config.sigma_db, "sigma_q": config.sigma_q,
            "localized_det": config.localized_det, "m": config.m, "max_gap": config.max_gap,
            "localize_updates": config.resolved_localize_updates,
            "localize_max_bimodality": config.localize_max_bimodality,
            "offset_drift_db": config.offset_drift_db,
            "offset_rate_sd_db_s": config.offset_rate_sd_db_s,
            "offset_rate_drift": config.offset_rate_drift, "rssi_power_dbm": config.rssi_power_dbm,
            "rssi_pathloss_n": config.rssi_pathloss_n, "rssi_d0": config.rssi_d0,
            "tag_z": config.tag_z, "omni_gain_db": config.omni_gain_db,
            "bearing_distribution": config.bearing_distribution,
            "resample_threshold": config.resample_threshold,
            "regularization": config.regularization, "prior": config.prior,
            "outlier_prob": config.outlier_prob, "rssi_mean_fn": config.rssi_mean_fn,
            "noise_scale_window": config.noise_scale_window,
            "noise_scale_max": config.noise_scale_max,
            "consistency_window": config.consistency_window,
            "consistency_alpha": config.consistency_alpha,
            "min_ess_fraction": config.min_ess_fraction,
            "boresight_sd_deg": config.boresight_sd_deg,
            "boresight_drift_deg": config.boresight_drift_deg,
            "use_attitude": config.use_attitude,
            "tag_height_sd_m": config.tag_height_sd_m,
        }
        # the vehicle's boresight error, shared between tags (estimation/boresight.py)
        self.boresight = (BoresightBelief(math.radians(config.boresight_sd_deg),
                                          math.radians(config.boresight_tag_sd_deg))
                          if config.boresight_sd_deg > 0.0 and config.boresight_shared
                          and resolved == "pseudo_bearing_offset" else None)
        self.model = resolved
        self.n_tags = config.n_tags
        self.seed = config.seed
        self.gain = GainTable(config.pattern)
        self.pattern = self.gain.pattern
        self._filters = {}
        # build one filter now so bad particle-filter parameters fail here, not on the first pulse
        FORMULATIONS[resolved](0, self.config, self.gain, np.random.default_rng(0))
        self._init_gates(config.max_tags, config.max_late_s, config.max_ahead_s,
                         config.rssi_limits_db, config.position_margin_m)
        self.silence = config.silence_model()
        self._poses = deque()  # (time, x, y) of the last silence_delay_s + a margin
        self._track = None     # a whole flight's pose track (set_pose_track), and
        self._track_next = 0   # the index of its first pose not judged yet

    def _init_gates(self, max_tags, max_late_s, max_ahead_s, rssi_limits_db, position_margin_m):
        """Plausibility gates (estimation/gates.py); each bad bound raises ValueError naming it."""
        if isinstance(max_tags, bool) or not isinstance(max_tags, (int, np.integer)) or max_tags < 1:
            raise ValueError(f"max_tags must be an integer >= 1, got {max_tags!r}")
        self.max_tags = int(max_tags)
        self.clock = TrackerClock(max_late_s, max_ahead_s)
        self.value_gates = ValueGates(self.config["area"], rssi_limits_db, position_margin_m)
        self.rejections = Counter()  # reason (gates.REASONS) -> messages dropped
        self.n_recovered = 0         # rejected messages used after the clock was re-anchored

    # -- filters -------------------------------------------------------------
    def _check_tag(self, msg):
        tag = msg.get("tag") if isinstance(msg, dict) else None
        if isinstance(tag, bool) or not isinstance(tag, (int, np.integer)):
            raise MessageError(f"key 'tag' must be an integer, got {tag!r}")
        if tag < 0 or (self.n_tags is not None and tag >= self.n_tags):
            raise ImplausibleMessage("unknown_tag", f"unknown tag {tag} (n_tags={self.n_tags})")
        if self.n_tags is None and tag not in self._filters and len(self._filters) >= self.max_tags:
            raise ImplausibleMessage("tag_cap", f"tag {tag}: already {len(self._filters)} tags "
                                     f"tracked, the cap (max_tags={self.max_tags}; set n_tags "
                                     "to the number of tags)")
        return int(tag)

    def filter(self, tag, create=True):
        """The TagFilter of a tag (``.particles``, ``.weights``, ``.pf``)."""
        f = self._filters.get(tag)
        if f is None and create:
            rng = np.random.default_rng(None if self.seed is None else [self.seed, tag])
            f = self._filters[tag] = FORMULATIONS[self.model](tag, self.config, self.gain, rng)
            if self.boresight is not None:
                f.set_boresight_prior(*self.boresight.tag_prior(), fresh=True)
        return f

    def _share_boresight(self, tag, f):
        """A tag just localized: its boresight error informs the vehicle's, and every
        tag not localized yet takes the new prior (estimation/boresight.py)."""
        if self.boresight is None or tag in self.boresight.contributions:
            return
        b = f.pf.aux.get("boresight")
        if b is None or not self.boresight.contribute(tag, b, f.pf.weights, f.boresight_prior):
            return
        self._spread_boresight()

    def _spread_boresight(self):
        prior = self.boresight.tag_prior()
        for other, g in self._filters.items():
            if g.localized_time is None and other not in self.boresight.contributions:
                g.set_boresight_prior(*prior)

    @property
    def tags(self):
        return sorted(self._filters)

    # -- inputs ----------------------------------------------------------------
    def _validated_kind(self, msg, method):
        """Schema check (MessageError naming the key); returns "pulse", "window" or "bearing"."""
        if method == "process_pulse":
            (validate_dual_pulse if self.model == "dual_antenna" else validate_pulse)(msg)
            return "pulse"
        if method == "process_window":
            validate_window(msg)
            return "window"
        validate_bearing(msg)
        return "bearing"

    def _process(self, msg, method):
        try:
            tag = self._check_tag(msg)
            kind = self._validated_kind(msg, method)
            self.value_gates.check(msg, kind, dual=self.model == "dual_antenna")
            t = float(msg["time"])
            if kind == "window" and not np.all(np.abs(np.asarray(msg["time_s"]) - t)
                                               <= self.clock.max_ahead_s):
                raise ImplausibleMessage("time_absurd", f"window of tag {tag}: key 'time_s' "
                                         f"spans more than {self.clock.max_ahead_s:g} s")
        except MessageError as exc:
            self._count_rejection(exc)
            raise
        if kind == "pulse" and not msg["pose_valid"]:
            return self._update(tag, msg, method, None)  # no pose: the filters skip it
        reason = self.clock.judge(t)
        if reason is None:
            if self._track is not None and self.silence is not None:
                self._judge_track(t)
            return self._update(tag, msg, method, t)
        replay = None if reason == "time_absurd" else self.clock.dissent(t, (msg, method))
        if replay is None:
            self.rejections[reason] += 1
            clock = "unset" if self.clock.time is None else f"{self.clock.time:.3f} s"
            raise ImplausibleMessage(reason, f"{kind} of tag {tag}: time {t!r} s is implausible "
                                     f"(tracker clock {clock}, window -{self.clock.max_late_s:g} "
                                     f"/ +{self.clock.max_ahead_s:g} s)")
        return self._reanchor(replay)

    def _count_rejection(self, exc):
        """Count a refused message: by its gate's reason (ImplausibleMessage), else as
        malformed."""
        self.rejections[exc.reason if isinstance(exc, ImplausibleMessage) else "malformed"] += 1

    def _reanchor(self, replay):
        """The last ``len(replay)`` messages agree with each other, not with the clock: the
        clock was wrong (another time base). Filters whose last message is implausible
        against the new clock forget their time; the messages are then used in order."""
        anchor = float(replay[0][0]["time"])
        for f in self._filters.values():
            if f.last_time is not None and not self.clock.plausible_against(anchor, f.last_time):
                f.forget_time()
        estimate = None
        for msg, method in replay:
            try:
                tag = self._check_tag(msg)  # the cap may have been reached since
            except MessageError as exc:
                self.rejections[getattr(exc, "reason", "malformed")] += 1
                continue
            try:
                estimate = self._update(tag, msg, method, float(msg["time"]))
            except MessageError:
                continue  # counted by _update
            self.n_recovered += 1
        # the first len(replay) - 1 were counted as rejected when they arrived
        return estimate

    def _update(self, tag, msg, method, t):
        """Feed one checked message to its tag's filter; revert an update that leaves the
        filter non-finite (ImplausibleMessage "non_finite_update"). ``t``: the message's
        time for the clock, None for messages without a pose."""
        existing = self._filters.get(tag)
        f = existing if existing is not None else self.filter(tag)
        before = f.snapshot()
        try:
            updated = getattr(f, method)(msg)
        except MessageError:
            if existing is None:
                del self._filters[tag]  # a rejected first message leaves no trace
            else:
                f.restore(before)
            self.rejections["malformed"] += 1
            raise
        except Exception:
            if existing is None:
                del self._filters[tag]
            else:
                f.restore(before)
            raise
        if f.changed_since(before):
            with np.errstate(all="ignore"):
                finite = f.is_finite()
            if not finite:
                if existing is None:
                    del self._filters[tag]
                else:
                    f.restore(before)
                self.rejections["non_finite_update"] += 1
                raise ImplausibleMessage("non_finite_update", f"tag {tag}: the update at time "
                                         f"{msg['time']!r} s made the filter non-finite; reverted")
        if t is not None:
            self.clock.accept(t)
            f.last_time = t if f.last_time is None else max(f.last_time, t)
        if updated and f.localized_time is not None:
            self._share_boresight(tag, f)
        return f.estimate() if updated else None

    def process_pulse(self, pulse):
        """Feed one pulse (docs/architecture.md schema). Returns the new estimate, or None if no update."""
        return self._process(pulse, "process_pulse")

    def process_window(self, window):
        """Feed one window (docs/architecture.md schema). Returns the new estimate, or None if no update."""
        return self._process(window, "process_window")

    def process_bearing(self, meas):
        """Feed one bearing measurement {tag, time, x, y, bearing_rad, sigma_rad}."""
        return self._process(meas, "process_bearing")

    def note_pose(self, pose):
        """The vehicle's pose (docs/architecture.md schema), for the missed-detection
        likelihood (estimation/silence.py). Poses wait until the pulses of their
        time have had the chance to arrive: a pose is judged once it is
        ``silence_delay_s`` older than the newest pose, which must cover the
        detector's latency, so it does not read as silence. (A replay, whose
        telemetry runs ahead of the IQ by a varying amount, gives the tracker the
        whole track instead: ``set_pose_track``.)
        Then every tag not localized that has not been heard for
        ``window_periods`` periods gets one silence update per period there.
        Returns the estimates that changed. A malformed pose raises MessageError
        and an implausible one ImplausibleMessage (counted), before any change;
        without a silence model (``silence_range_m`` None) the pose is ignored."""
        if self.silence is None:
            return []
        try:
            self.value_gates.check(validate_pose(pose), "pose")
        except MessageError as exc:
            self._count_rejection(exc)
            raise
        t = float(pose["time"])
        if self.clock.time is None or self.clock.judge(t) is not None:
            return []  # nothing heard yet, or a time from another clock: nothing to weigh
        if self._poses and t < self._poses[-1][0]:
            return []  # out of order: the pose history runs forward
        self._poses.append((t, float(pose["x"]), float(pose["y"])))
        while len(self._poses) > MAX_POSES_HELD:
            self._poses.popleft()
        horizon = t - self.silence.delay_s
        out = {}
        while self._poses and self._poses[0][0] <= horizon:
            for est in self._weigh_silences(*self._poses.popleft()):
                out[est["tag"]] = est
        return [out[k] for k in sorted(out)]

    def set_pose_track(self, times, x, y):
        """The whole flight's vehicle track (s, m, m; a replay reads it from the tlog
        first), for the missed-detection likelihood instead of ``note_pose``: the
        poses are then judged in the order of the messages, at each message's time
        minus ``silence_delay_s``, so a replay gives the same result whatever its
        threads do (docs/tracker.md "Not hearing"). ValueError on a track that is
        not finite, of unequal lengths or not in time order."""
        t, px, py = (np.asarray(v, dtype=float).ravel() for v in (times, x, y))
        if not (t.shape == px.shape == py.shape):
            raise ValueError("pose track: times, x and y must have the same length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(px)) and np.all(np.isfinite(py))):
            raise ValueError("pose track: times, x and y must be finite")
        if t.size > 1 and np.any(np.diff(t) < 0):
            raise ValueError("pose track: times must not decrease")
        self._track = (t, px, py)
        self._track_next = 0

    def _judge_track(self, now):
        """Silence updates at the track's poses up to ``now - silence_delay_s``."""
        t, px, py = self._track
        end = int(np.searchsorted(t, now - self.silence.delay_s, side="right"))
        for k in range(self._track_next, end):
            self._weigh_silences(float(t[k]), float(px[k]), float(py[k]))
        self._track_next = max(self._track_next, end)

    def _weigh_silences(self, t, x, y):
        """One silence update at the vehicle's (x, y) at time ``t`` for every tag not
        localized and not heard for ``window_periods`` periods (note_pose)."""
        model = self.silence
        out = []
        for tag in self.tags:
            f = self._filters[tag]
            if (f.localized_time is not None or f.last_time is None
                    or t - f.last_time < model.window_periods * model.period_s
                    or (f.silence_time is not None and t - f.silence_time < model.period_s)):
                continue
            before = f.snapshot()
            f.silence_time = t
            with np.errstate(all="ignore"):
                changed = f.process_silence(t, x, y, model)
                finite = f.is_finite()
            if not finite:
                f.restore(before)
                self.rejections["non_finite_update"] += 1
                continue
            if changed:
                out.append(f.estimate())
        return out

    # -- outputs and commands ----------------------------------------------------
    def estimate(self, tag):
        f = self._filters.get(tag)
        return None if f is None else f.estimate()

    def estimates(self):
        return [self._filters[t].estimate() for t in self.tags]

    def predict_to(self, time):
        """Propagate every filter to an absolute time (random walk only); ValueError if the
        time is implausible against the tracker's clock (estimation/gates.py)."""
        reason = self.clock.judge(time) if isinstance(time, (int, float)) and math.isfinite(time) \
            else "time_absurd"
        if reason is not None:
            raise ValueError(f"predict_to: time {time!r} s is implausible ({reason})")
        for f in self._filters.values():
            f.pf.predict_to(time)

    def reset(self, tag):
        """Restart a tag's filter from the prior (it keeps its place)."""
        f = self._filters.get(tag)
        if f is not None:
            f.reset()
            self._unshare_boresight(tag)
            if self.boresight is not None:
                f.set_boresight_prior(*self.boresight.tag_prior(), fresh=True)

    def forget(self, tag):
        """Drop a tag's filter entirely."""
        self._filters.pop(tag, None)
        self._unshare_boresight(tag)

    def _unshare_boresight(self, tag):
        """An operator's reset or forget: what the tag said of the boresight goes too."""
        if self.boresight is not None and tag in self.boresight.contributions:
            self.boresight.forget(tag)
            self._spread_boresight()

    # -- checkpoints (resume across a reboot or a battery swap, docs/tracker.md) --------
    def checkpoint_state(self):
        """Each tag's belief, cheap enough for a message handler: the particle
        arrays are taken by reference (the filter replaces them, never writes
        into them, so a worker thread may serialise them later). Returns
        {"model", "n_particles", "area", "tags": {tag: {"xy" (2, N), "log_weights"
        (N,), "time", "last_time", "localized_time", "n_updates", "n_below"}},
        "boresight"}; with a boresight state (docs/tracker.md "Boresight error")
        each tag also has "boresight" (N,) and "boresight_prior" [mean, sd], and
        "boresight" is the vehicle's belief (``BoresightBelief.state``); with a
        height state ("Attitude") "tag_z" (N,)."""
        tags = {}
        for tag, f in self._filters.items():
            pf = f.pf
            tags[int(tag)] = {"xy": pf._xy, "log_weights": pf.log_weights, "time": pf.time,
                              "last_time": f.last_time, "localized_time": f.localized_time,
                              "n_updates": int(pf.n_updates), "n_below": int(f._n_below),
                              "judgement": f.judgement_state()}
            for name in STATIC_STATES:
                if name in pf.aux:
                    tags[int(tag)][name] = pf.aux[name]
            if "boresight" in pf.aux:
                tags[int(tag)]["boresight_prior"] = list(f.boresight_prior)
        return {"model": self.model, "n_particles": int(self.config["n_particles"]),
                "area": list(self.config["area"]), "tags": tags,
                "boresight": None if self.boresight is None else self.boresight.state()}

    def restore_state(self, state, time_shift_s=0.0):
        """Start each tag of a ``checkpoint_state`` from its saved belief, its times
        moved by ``time_shift_s`` (the new receiver clock minus the old one, from
        their UTC). The next message predicts the belief over the gap with the
        motion model. A checkpoint of another particle count is resampled."""
        shift = float(time_shift_s)
        for tag, t in state["tags"].items():
            tag = int(tag)
            if self.n_tags is not None and not 0 <= tag < self.n_tags:
                raise ValueError(f"checkpoint: tag {tag} is not one of this tracker's "
                                 f"{self.n_tags} tags")
            f = self.filter(tag)
            xy = np.asarray(t["xy"], dtype=float)
            lw = np.asarray(t["log_weights"], dtype=float)
            if xy.ndim != 2 or xy.shape[0] != 2 or lw.shape != (xy.shape[1],) \
                    or not (np.all(np.isfinite(xy)) and not np.any(np.isnan(lw))):
                raise ValueError(f"checkpoint: tag {tag}: particles must be 2 x N finite "
                                 f"numbers with N log-weights")
            pf = f.pf
            states = {}
            for name in STATIC_STATES:
                if t.get(name) is not None:
                    v = np.asarray(t[name], dtype=float)
                    if v.shape != lw.shape or not np.all(np.isfinite(v)):
                        raise ValueError(f"checkpoint: tag {tag}: {name} must be N finite "
                                         f"numbers, one per particle")
                    states[name] = v
            if xy.shape[1] != pf.n:      # another particle count: resample to this one
                from .particle_filter import systematic_resample_indices
                w = np.exp(lw - lw.max())
                idx = systematic_resample_indices(w / w.sum(), pf.rng) if pf.n <= w.size \
                    else pf.rng.choice(w.size, pf.n, p=w / w.sum())
                idx = idx[:pf.n]
                xy, lw = xy[:, idx], np.full(pf.n, -math.log(pf.n))
                states = {name: v[idx] for name, v in states.items()}
            pf.particles = xy.T
            pf.log_weights = lw
            if "boresight" in pf.aux and "boresight" in states:
                # a checkpoint without the state (boresight off when it was written)
                # keeps the b this filter drew from its prior
                pf.aux["boresight"] = states["boresight"]
                prior = t.get("boresight_prior")
                if prior is not None:
                    f.boresight_prior = (float(prior[0]), float(prior[1]))
            if "tag_z" in states and f.ensure_height_state() is not None:
                pf.aux["tag_z"] = states["tag_z"]
            moved = (lambda v: None if v is None else float(v) + shift)
            pf.time = moved(t["time"])
            pf.n_updates = int(t["n_updates"])
            f.last_time = moved(t["last_time"])
            f.localized_time = moved(t["localized_time"])
            f._n_below = int(t["n_below"])
            f.restore_judgement(t.get("judgement") or {}, shift)
        if self.boresight is not None:
            self.boresight.restore(state.get("boresight"))
