"""Tags characterized in flight: each tag's carrier, drift, period and rate.

From the pulses the detector reports, per tag (docs/detector.md "Tags
characterized in flight"):

* the carrier offset from the nominal and its drift: a two-state Kalman
  filter (offset, drift rate; white drift acceleration) on each pulse's
  measured ``freq_hz``, its measurement sd the tone's Cramer-Rao bound from
  ``snr_db`` with a floor; a pulse more than GATE_SIGMAS from the prediction
  (another tag's, a false alarm) is not used;
* the pulse period and jitter: pulse times are integer multiples of the
  period apart (missed pulses), so each interval is assigned its count of
  periods and a regular train t_k = t0 + m_k P is fitted by least squares
  over the pulses since the rate began; the jitter is the rms residual;
* a switch between the rates the collar model allows (active / resting /
  mortality): a CUSUM per other rate of the log-likelihood ratio of each
  interval (its best count of periods, Gaussian timing error, a missed-pulse
  prior), each interval's ratio clipped to +-LLR_CLIP so that one stray
  pulse cannot switch; over SWITCH_THRESHOLD the switch is announced;
* a pulse that noise alone explains too often (its ``noise_p`` over the
  windower's DEFAULT_MAX_NOISE_P, 1e-3: a K-pulse fold's weak constituent,
  placed where the fold's period hypothesis puts it) is not used: its time
  is the fold's assumption, not a measurement, and would hold the rate
  against a switch (measured: at 12 dB E/N0, K = 4, every constituent that
  was noise had noise_p > 5e-3, 7 % of the real ones over 1e-3);
* ``off_nominal``: the carrier runs more than half the detector's tolerance
  off its nominal (logged once by the block, flagged in every message).

``TagCharacterizer.update(pulse)`` returns the tag's ``tag_state`` message
(docs/architecture.md "Messages", ``core.messages.validate_tag_state``) or
None. Pure Python, no GNU Radio.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from .windows import DEFAULT_MAX_NOISE_P

DEFAULT_TOLERANCE_HZ = 2000.0   # the pulse_detector's freq_tolerance
MEAS_FLOOR_HZ = 5.0             # the carrier measurement's sd never below this (Hz)
DRIFT_ACCEL_HZ = 0.05           # white drift acceleration, Hz/s per sqrt(s)
INITIAL_DRIFT_SD = 20.0         # Hz/s, the drift before two pulses tell
GATE_SIGMAS = 5.0               # a carrier further off the prediction is not this tag's
TIMING_FLOOR_S = 0.002          # a pulse time's error beside the collar's jitter (s)
MISSED_PRIOR = 0.3              # chance a pulse is missed, for the count of periods
LLR_CLIP = 4.0                  # one interval moves a CUSUM at most this (nats)
SWITCH_THRESHOLD = 10.0         # nats: a rate switch announced (3 intervals at the clip)
MAX_TRAIN = 40                  # pulses of the period fit (the newest)
LOCK_PULSES = 4                 # pulses before the state is fed back (locked)
MAX_OUTLIERS = 3                # consecutive untimely pulses restart the train on the newest


@dataclass
class TagModel:
    """What a tag is supposed to be: nominal carrier (Hz), the periods its
    collar may pulse at (s; the first is assumed until the pulses tell),
    the detector's carrier tolerance (Hz)."""
    nominal_hz: float
    periods: Sequence[float]
    tolerance_hz: float = DEFAULT_TOLERANCE_HZ
    period_s: Optional[float] = None

    def __post_init__(self):
        given = [float(p) for p in self.periods]
        self.periods = sorted(given)
        if self.period_s is None and given:
            self.period_s = given[0]
        if not self.periods or any(not (p > 0.0 and math.isfinite(p)) for p in self.periods):
            raise ValueError(f"periods: must be positive seconds, got {self.periods!r}")
        if not (self.tolerance_hz > 0.0 and math.isfinite(self.tolerance_hz)):
            raise ValueError(f"tolerance_hz: must be a positive number, got {self.tolerance_hz!r}")
        self.period_s = min(self.periods, key=lambda p: abs(p - float(self.period_s)))


def carrier_sd_hz(snr_db, pulse_width_s):
    """Measurement sd of a pulse's carrier (Hz): the Cramer-Rao bound of a
    tone's frequency over a pulse of width T at E/N0, sqrt(6) / (2 pi T
    sqrt(E/N0)), with the floor MEAS_FLOOR_HZ (the detector's interpolation)."""
    rho = 10.0 ** (float(snr_db) / 10.0) if snr_db is not None and math.isfinite(snr_db) else 10.0
    crlb = math.sqrt(6.0) / (2.0 * math.pi * max(pulse_width_s, 1e-4) * math.sqrt(max(rho, 1.0)))
    return math.hypot(crlb, MEAS_FLOOR_HZ)


class CarrierFilter:
    """Kalman filter of (offset Hz, drift Hz/s) from carrier measurements."""

    def __init__(self, accel=DRIFT_ACCEL_HZ):
        self.accel = accel
        self.x = None          # [offset, drift]
        self.P = None
        self.time = None
        self.rejected = 0
        self._run = 0           # consecutive measurements gated out

    def predict_at(self, t):
        """Offset and its variance predicted at time t (Hz, Hz^2)."""
        dt = t - self.time
        F = np.array([[1.0, dt], [0.0, 1.0]])
        q = self.accel ** 2
        Q = q * np.array([[abs(dt) ** 3 / 3.0, dt * abs(dt) / 2.0], [dt * abs(dt) / 2.0, abs(dt)]])
        return F @ self.x, F @ self.P @ F.T + Q

    def update(self, t, offset_hz, sd_hz):
        """Fold one measurement in; False when it is gated out (not used)."""
        r = sd_hz * sd_hz
        if self.x is None or self._run >= MAX_OUTLIERS:
            # the first measurement, or the track was lost (its first one was
            # another tag's): start again on this one
            self._run = 0
            self.x = np.array([offset_hz, 0.0])
            self.P = np.diag([r, INITIAL_DRIFT_SD ** 2])
            self.time = t
            return True
        x, P = self.predict_at(t)
        s = P[0, 0] + r
        innov = offset_hz - x[0]
        if innov * innov > GATE_SIGMAS ** 2 * s:
            self.rejected += 1
            self._run += 1
            return False
        self._run = 0
        k = P[:, 0] / s
        self.x = x + k * innov
        self.P = P - np.outer(k, P[0, :])
        self.P = 0.5 * (self.P + self.P.T)
        self.time = t
        return True


def _count_llr(dt, period, sigma):
    """Log-likelihood of an interval dt under a period at its nearest count
    n >= 1 of periods (n - 1 pulses missed, each with MISSED_PRIOR), the
    residual Gaussian of sd sigma sqrt(2) (both ends jitter); (ll, n, residual)."""
    n = max(1, int(round(dt / period)))
    resid = dt - n * period
    s = sigma * math.sqrt(2.0)          # both ends of the interval jitter
    ll = (-0.5 * (resid / s) ** 2 - math.log(s) + math.log(1.0 - MISSED_PRIOR)
          + (n - 1) * math.log(MISSED_PRIOR))
    return ll, n, resid


@dataclass
class _Train:
    """Pulses of the current rate: times and their period counts from the first."""
    times: List[float] = field(default_factory=list)
    counts: List[int] = field(default_factory=list)

    def add(self, t, n):
        self.counts.append(self.counts[-1] + n if self.counts else 0)
        self.times.append(t)
        if len(self.times) > MAX_TRAIN:
            base = self.counts[1]
            self.times.pop(0)
            self.counts.pop(0)
            self.counts = [c - base for c in self.counts]

    def fit(self):
        """(period, its sd, rms residual) of a least-squares train, or None."""
        if len(self.times) < 2 or self.counts[-1] == self.counts[0]:
            return None
        m = np.asarray(self.counts, dtype=float)
        t = np.asarray(self.times)
        mc = m - m.mean()
        sxx = float(mc @ mc)
        period = float(mc @ (t - t.mean())) / sxx
        resid = t - t.mean() - period * mc
        dof = len(t) - 2
        rms = float(math.sqrt(resid @ resid / dof)) if dof > 0 else 0.0
        sd = math.sqrt(max(rms, TIMING_FLOOR_S) ** 2 / sxx)
        return period, sd, rms


class TagTracker:
    """One tag's carrier, period and rate (module docstring)."""

    def __init__(self, tag, model):
        self.tag = int(tag)
        self.model = model
        self.carrier = CarrierFilter()
        self.rate = float(model.period_s)
        self.train = _Train()
        self.cusum = {p: 0.0 for p in model.periods}
        self.cusum_start = {p: None for p in model.periods}
        self.last_time = None
        self.pulses = 0
        self.missed = 0
        self.outliers = 0
        self.weak = 0            # pulses noise explains too often (noise_p), not used
        self._outlier_run = []
        self.interval_lls = []   # (start, ll of the rate, {other rate: ll}) per interval
        self.recent = []         # the newest pulse times (a switch's train is rebuilt from them)
        self.switches = []       # (time announced, from period, to period, since time)
        self.jitter = 0.0

    # -- timing ------------------------------------------------------------------
    def _sigma_t(self):
        return math.hypot(self.jitter, TIMING_FLOOR_S)

    def _timely(self, dt):
        """Does an interval fit some allowed rate (a count of periods within
        the gate)? Else the pulse is untimely (not this train's)."""
        gate = GATE_SIGMAS * self._sigma_t() * math.sqrt(2.0)
        return any(abs(_count_llr(dt, self._period_of(p), self._sigma_t())[2]) <= gate
                   for p in self.model.periods)

    def _period_of(self, rate):
        """The period to count intervals with: the fitted one for the current
        rate (a collar's crystal is not exactly its nominal), else the rate."""
        if rate == self.rate:
            fit = self.train.fit()
            if fit is not None and len(self.train.times) >= 3 and abs(fit[0] - rate) < 0.05 * rate:
                return fit[0]
        return rate

    def _time_update(self, t):
        """Fold a pulse time in; returns the switch announced (or None)."""
        if self.last_time is None:
            self.train.add(t, 0)
            self.recent.append(t)
            self.last_time = t
            return None
        dt = t - self.last_time
        if dt <= 0.5 * self.model.periods[0]:
            return None                     # the same pulse twice, or a stray one
        if not self._timely(dt):
            self.outliers += 1
            self._outlier_run.append(t)
            if len(self._outlier_run) >= MAX_OUTLIERS:
                # the train was lost: restart on the newest pulse
                self._restart_train([t], self.rate)
                self.last_time = t
                self._outlier_run = []
            return None
        self._outlier_run = []
        sigma = self._sigma_t()
        ll_cur, n_cur, _ = _count_llr(dt, self._period_of(self.rate), sigma)
        lls = {p: _count_llr(dt, p, sigma)[0] for p in self.model.periods if p != self.rate}
        self.interval_lls.append((self.last_time, ll_cur, lls))
        del self.interval_lls[:-MAX_TRAIN]
        for p, ll in lls.items():
            step = max(-LLR_CLIP, min(LLR_CLIP, ll - ll_cur))
            if self.cusum[p] == 0.0 and step > 0.0:
                self.cusum_start[p] = self.last_time
            self.cusum[p] = max(0.0, self.cusum[p] + step)
            if self.cusum[p] <= 0.0:
                self.cusum_start[p] = None
        self.recent.append(t)
        del self.recent[:-MAX_TRAIN]
        self.last_time = t
        ready = [p for p in lls if self.cusum[p] > SWITCH_THRESHOLD]
        if ready:
            # rates that explain the same intervals (0.75 s and 1.5 s, a pulse
            # missed in between) both climb; the one whose likelihood is the
            # larger over the intervals since the earliest climb wins
            since = min(self.cusum_start[p] for p in ready)
            best = max(ready, key=lambda p: sum(
                max(-LLR_CLIP, d[p] - max(d.values())) for t0, _, d in self.interval_lls
                if t0 >= since))
            since = self.cusum_start[best]
            announced = {"from_s": self.rate, "to_s": best, "since": since, "time": t}
            self.switches.append(announced)
            self.rate = best
            for p in self.cusum:
                self.cusum[p] = 0.0
                self.cusum_start[p] = None
            self.interval_lls = []
            # the train of the new rate: its pulses since the CUSUM began to climb
            self._restart_train([tt for tt in self.recent if tt >= since], best)
            return announced
        self._train_add(t)
        return None

    def _restart_train(self, times, period):
        self.train = _Train()
        self.missed_since = 0
        for tt in times:
            if not self.train.times:
                self.train.add(tt, 0)
            else:
                self._train_add(tt, period)

    def _train_add(self, t, period=None):
        """Add a pulse to the train when it sits a whole number of periods
        after the train's last one (within the timing gate): an interval of
        another rate, before its switch is announced, stays out of the fit."""
        p = self._period_of(self.rate) if period is None else period
        n = max(1, int(round((t - self.train.times[-1]) / p)))
        resid = t - self.train.times[-1] - n * p
        if abs(resid) > GATE_SIGMAS * self._sigma_t() * math.sqrt(2.0) * math.sqrt(n):
            return
        self.missed += n - 1
        self.train.add(t, n)
        fit = self.train.fit()
        if fit is not None and len(self.train.times) >= 3:
            self.jitter = fit[2]

    # -- one pulse -----------------------------------------------------------------
    def update(self, pulse):
        """Fold one pulse in; the tag_state message, or None when the pulse is
        not used (noise explains it too often, out of the carrier gate, the
        same pulse twice)."""
        t = float(pulse["time"])
        if self.last_time is not None and t <= self.last_time:
            return None                     # out of order or repeated
        noise_p = pulse.get("noise_p")
        if noise_p is not None and not 0.0 <= float(noise_p) <= 1.0:
            raise ValueError(f"pulse: key 'noise_p' must be a probability in [0, 1], "
                             f"got {noise_p!r}")
        if noise_p is not None and float(noise_p) > DEFAULT_MAX_NOISE_P:
            self.weak += 1
            return None
        offset = float(pulse["freq_hz"]) - self.model.nominal_hz
        width = float(pulse.get("width_s", 0.018) or 0.018)
        sd = carrier_sd_hz(pulse.get("snr_db"), width)
        if not self.carrier.update(t, offset, sd):
            self.outliers += 1
            return None
        self.pulses += 1
        switch = self._time_update(t)
        return self.state(switch)

    def state(self, switch=None):
        x, P = self.carrier.x, self.carrier.P
        fit = self.train.fit()
        period, period_sd = (fit[0], fit[1]) if fit is not None else (self.rate, self.rate)
        # a fit of few pulses far from the rate is not yet a measurement
        if fit is None or len(self.train.times) < 3:
            period, period_sd = self.rate, max(0.05 * self.rate, self._sigma_t())
        offset = float(x[0])
        msg = {
            "tag": self.tag,
            "time": float(self.carrier.time),
            "carrier_hz": self.model.nominal_hz + offset,
            "carrier_offset_hz": offset,
            "carrier_sd_hz": float(math.sqrt(max(P[0, 0], 0.0))),
            "drift_hz_per_s": float(x[1]),
            "drift_sd_hz_per_s": float(math.sqrt(max(P[1, 1], 0.0))),
            "period_s": float(period),
            "period_sd_s": float(period_sd),
            "jitter_s": float(self.jitter),
            "rate_period_s": float(self.rate),
            "pulses": int(self.pulses),
            "missed_pulses": int(self.missed),
            "outliers": int(self.outliers),
            "locked": bool(len(self.train.times) >= LOCK_PULSES),
            "off_nominal": bool(abs(offset) > 0.5 * self.model.tolerance_hz),
            "switched": switch is not None,
        }
        if switch is not None:
            msg["switch_from_s"] = float(switch["from_s"])
            if switch["since"] is not None:
                msg["switch_since"] = float(switch["since"])
        return msg


class TagCharacterizer:
    """Every tag's TagTracker; ``update(pulse)`` -> tag_state or None."""

    def __init__(self, models):
        self.models = list(models)
        self.trackers = [TagTracker(i, m) for i, m in enumerate(self.models)]

    def update(self, pulse):
        tag = int(pulse["tag"])
        if not 0 <= tag < len(self.trackers):
            raise ValueError(f"pulse: key 'tag' {tag} is not one of the {len(self.trackers)} tags")
        return self.trackers[tag].update(pulse)


def models_for(tag_freqs, rates, tolerance_hz=DEFAULT_TOLERANCE_HZ):
    """TagModels for carriers ``tag_freqs`` (Hz) and ``rates``: one list of
    periods for every tag, or one list per tag (the first period assumed)."""
    freqs = [float(f) for f in tag_freqs]
    rates = list(rates)
    if rates and not isinstance(rates[0], (list, tuple)):
        rates = [rates] * len(freqs)
    if len(rates) != len(freqs):
        raise ValueError(f"rates: {len(rates)} lists of periods for {len(freqs)} tags")
    return [TagModel(f, r, tolerance_hz) for f, r in zip(freqs, rates)]


def collar_rates(tags):
    """Per tag, the periods it may pulse at with the one it starts at first,
    from scenario tags (core.scenario.TagSpec: period_s and allowed_periods())."""
    return [[float(t.period_s)] + [p for p in t.allowed_periods() if p != float(t.period_s)]
            for t in tags]
