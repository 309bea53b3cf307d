"""What a live monitor has seen of a message feed: counts per kind, per-tag
pulses and latest estimate, the vehicle path and the last setpoint.

Shared by `gyrocopter monitor` (cli/monitor.py) and the QT panel
(qt_monitor_block.py); messages are told apart by ``core.messages.classify``.
No GNU Radio.
"""
from __future__ import annotations

import math
from collections import deque

from .core.messages import MESSAGE_KINDS, classify


class MonitorState:
    """What the monitor has seen: per-tag pulses and estimate, vehicle path, setpoint."""

    def __init__(self, path_len=5000, pulses_len=5000):
        self.counts = {k: 0 for k in MESSAGE_KINDS}
        self.bad_frames = 0
        self.tags = {}                      # tag -> dict(pulses, last_pulse, estimate)
        self.pose = None
        self.path = deque(maxlen=path_len)  # (x, y)
        self.pulses = deque(maxlen=pulses_len)
        self.setpoint = None
        self.t_first = None
        self.t_last = None

    def _tag(self, k):
        return self.tags.setdefault(int(k), {"pulses": 0, "with_pose": 0, "last_pulse": None,
                                             "estimate": None})

    def add(self, d):
        kind = classify(d)
        self.counts[kind] += 1
        t = d.get("time")
        if isinstance(t, (int, float)) and math.isfinite(t):
            self.t_first = t if self.t_first is None else min(self.t_first, t)
            self.t_last = t if self.t_last is None else max(self.t_last, t)
        if kind == "pulse":
            row = self._tag(d["tag"])
            row["pulses"] += 1
            row["last_pulse"] = d
            if d.get("pose_valid"):
                row["with_pose"] += 1
                self.pulses.append((d["tag"], d["x"], d["y"]))
        elif kind == "estimate":
            self._tag(d["tag"])["estimate"] = d
        elif kind == "setpoint":
            self.setpoint = d
        elif kind == "pose":
            self.pose = d
            self.path.append((d["x"], d["y"]))
        return kind

    def table(self):
        lines = [f"messages: " + ", ".join(f"{k} {v}" for k, v in self.counts.items() if v)
                 + (f", undecodable {self.bad_frames}" if self.bad_frames else "")]
        if self.pose is not None:
            p = self.pose
            lines.append(f"vehicle t={p['time']:.1f} s  x={p['x']:.1f} y={p['y']:.1f} "
                         f"z={p['z']:.1f} m  heading={math.degrees(p['yaw']) % 360:.0f} deg")
        if self.setpoint is not None:
            s = self.setpoint
            lines.append(f"setpoint {s['mode']} target={s['target_tag']} v=({s['vx']:.1f}, "
                         f"{s['vy']:.1f}, {s['vz']:.1f}) m/s yaw_rate="
                         f"{math.degrees(s['yaw_rate']):.0f} deg/s")
        lines.append(f"{'tag':>3} {'pulses':>6} {'w/pose':>6} {'RSSI dB':>8} {'SNR dB':>6} "
                     f"{'x (m)':>8} {'y (m)':>8} {'sqrt det':>9} {'updates':>7} localized")
        for k in sorted(self.tags):
            r = self.tags[k]
            lp, e = r["last_pulse"], r["estimate"]
            rssi = f"{lp['rssi_db']:8.1f} {lp['snr_db']:6.1f}" if lp else f"{'-':>8} {'-':>6}"
            if e:
                est = (f"{e['x']:8.1f} {e['y']:8.1f} {math.sqrt(max(e['det_cov'], 0)):9.1f} "
                       f"{e['n_updates']:7d} {'yes' if e['localized'] else 'no'}")
            else:
                est = f"{'-':>8} {'-':>8} {'-':>9} {'-':>7} -"
            lines.append(f"{k:3d} {r['pulses']:6d} {r['with_pose']:6d} {rssi} {est}")
        return "\n".join(lines)

    def to_dict(self):
        return {"counts": dict(self.counts), "bad_frames": self.bad_frames,
                "time_span": [self.t_first, self.t_last], "pose": self.pose,
                "setpoint": self.setpoint,
                "tags": {str(k): {"pulses": r["pulses"], "pulses_with_pose": r["with_pose"],
                                  "estimate": r["estimate"]} for k, r in sorted(self.tags.items())}}
