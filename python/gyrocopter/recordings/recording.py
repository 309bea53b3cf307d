"""Open a recording for replay: SigMF IQ, its MAVLink tlog, optional context.

``open_recording(path, tlog=None)`` accepts a recording directory (as
``gyrocopter simulate`` writes it, or any directory holding exactly one
``.sigmf-meta``), a SigMF base path, or either SigMF file. It reads the
metadata, checks it against the data file and gathers what the replay needs
without running anything:

* ``core:sample_rate`` (required), ``core:datatype`` (``ci16_le`` or
  ``cf32_le``), the first capture's ``core:frequency`` (required) and
  ``core:datetime`` (UTC of that capture's first sample: receiver time 0 is
  the first sample of the file, so telemetry is aligned on it);
* the tag carriers (``gyrocopter:tag_freqs`` in the metadata, else the
  directory's ``scenario.yaml``), RSSI calibration
  (``gyrocopter:rssi_offset_db``), ENU origin, search area and antenna
  mounting offset (``truth.json`` / ``scenario.yaml`` beside the recording);
* the telemetry log: ``--tlog``, else the one ``*.tlog`` beside the data.

Real files are imperfect, so defects are reported (``Recording.issues``,
one sentence each naming the file) instead of failing when the data can
still be used: a data file that ends inside a sample (truncated copy), a
metadata file that describes more (or fewer) samples than the data holds
(annotations or captures past the end, ``core:sample_count`` of the last
capture), several captures (only the first one's frequency is used). What
cannot be used raises ``RecordingError`` naming the file: missing files,
unparsable JSON, a missing required key, an unsupported datatype, no
samples.
"""
from __future__ import annotations

import glob
import json
import os
from dataclasses import dataclass, field

from ..core.timebase import parse_iso_utc
from ..core.validate import finite
from .sigmf_io import sigmf_paths

ITEM_BYTES = {"ci16_le": 4, "cf32_le": 8}


class RecordingError(ValueError):
    """A recording that cannot be replayed; the message names the file."""


@dataclass
class Recording:
    """Everything the replay flowgraph needs about one recording."""

    meta_path: str
    data_path: str
    datatype: str
    samp_rate: float
    center_freq: float
    n_samples: int
    start_epoch: float | None           # UNIX s of sample 0 (None: no core:datetime)
    tag_freqs: list | None = None       # absolute carriers, Hz
    tag_names: list | None = None
    rssi_offset_db: float = 0.0
    mount_offset_deg: float = 0.0
    origin: tuple | None = None         # (lat_deg, lon_deg, alt_m) of ENU (0, 0, 0)
    area: tuple | None = None           # (xmin, xmax, ymin, ymax), ENU m
    tlog_path: str | None = None
    truth_path: str | None = None
    scenario_path: str | None = None
    estimator: dict = field(default_factory=dict)   # scenario estimator settings, if any
    issues: list = field(default_factory=list)      # defects found, one sentence each

    @property
    def duration_s(self):
        return self.n_samples / self.samp_rate

    @property
    def directory(self):
        return os.path.dirname(os.path.abspath(self.meta_path))

    def summary(self):
        """JSON-serialisable description (for the replay summary)."""
        return {"meta": self.meta_path, "data": self.data_path, "datatype": self.datatype,
                "samp_rate": self.samp_rate, "center_freq": self.center_freq,
                "n_samples": self.n_samples, "duration_s": self.duration_s,
                "start_epoch": self.start_epoch, "tag_freqs": self.tag_freqs,
                "rssi_offset_db": self.rssi_offset_db, "origin": self.origin, "area": self.area,
                "tlog": self.tlog_path, "issues": list(self.issues)}


def _find_meta(path):
    """The .sigmf-meta named by a directory, base path or either SigMF file."""
    if os.path.isdir(path):
        metas = sorted(glob.glob(os.path.join(path, "*.sigmf-meta")))
        if not metas:
            raise RecordingError(f"{path}: no .sigmf-meta file in this directory")
        if len(metas) > 1:
            names = ", ".join(os.path.basename(m) for m in metas)
            raise RecordingError(f"{path}: several recordings ({names}); name one of them")
        return metas[0]
    meta, _ = sigmf_paths(path)
    if not os.path.isfile(meta):
        raise RecordingError(f"SigMF metadata not found: {meta}")
    return meta


def _load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{path}: not valid JSON ({exc})") from None


def _number(meta_path, obj, key, where):
    if key not in obj:
        raise RecordingError(f"{meta_path}: required key '{key}' missing from {where}")
    try:
        return finite(f"{meta_path}: {where} '{key}'", obj[key])
    except ValueError as exc:
        raise RecordingError(str(exc)) from None


def _context(rec, meta_dir):
    """Tag list, origin, area, calibration from truth.json / scenario.yaml beside the data."""
    truth = os.path.join(meta_dir, "truth.json")
    if os.path.isfile(truth):
        rec.truth_path = truth
        info = _load_json(truth)
        if rec.tag_freqs is None and info.get("tag_freqs"):
            rec.tag_freqs = [float(f) for f in info["tag_freqs"]]
        rec.tag_names = info.get("tag_names") or rec.tag_names
        o = info.get("origin")
        if o and rec.origin is None:
            rec.origin = (float(o["lat_deg"]), float(o["lon_deg"]), float(o.get("alt_m", 0.0)))
        if info.get("area") and rec.area is None:
            rec.area = tuple(float(v) for v in info["area"])
        if "mount_offset_deg" in info:
            rec.mount_offset_deg = float(info["mount_offset_deg"])
    scen = os.path.join(meta_dir, "scenario.yaml")
    if os.path.isfile(scen):
        from ..core.scenario import load_scenario
        rec.scenario_path = scen
        sc = load_scenario(scen)   # ScenarioError names key and file
        if rec.tag_freqs is None:
            rec.tag_freqs = list(sc.tag_freqs)
        if rec.tag_names is None:
            rec.tag_names = [t.name for t in sc.tags]
        if rec.origin is None:
            rec.origin = (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
        if rec.area is None:
            rec.area = tuple(sc.area.as_tuple())
        rec.mount_offset_deg = float(sc.antenna.mount_offset_deg)
        est = sc.estimator
        rec.estimator = {"sigma_db": est.sigma_db, "sigma_q": est.sigma_q_m,
                         "localized_det": est.localized_det}


def open_recording(path, tlog=None, require_tlog=False):
    """Read and check a recording; returns a ``Recording`` (see the module docstring)."""
    path = str(path)
    if not os.path.exists(path) and not os.path.exists(sigmf_paths(path)[0]):
        raise RecordingError(f"recording not found: {path}")
    meta_path = _find_meta(path)
    meta = _load_json(meta_path)
    _, data_path = sigmf_paths(meta_path)
    if not isinstance(meta, dict) or not isinstance(meta.get("global"), dict):
        raise RecordingError(f"{meta_path}: no 'global' object (not SigMF metadata)")
    g = meta["global"]
    datatype = g.get("core:datatype")
    if datatype not in ITEM_BYTES:
        raise RecordingError(f"{meta_path}: core:datatype {datatype!r} is not supported "
                             f"(use ci16_le or cf32_le)")
    fs = _number(meta_path, g, "core:sample_rate", "global")
    if fs <= 0:
        raise RecordingError(f"{meta_path}: core:sample_rate must be > 0, got {fs:g}")
    captures = meta.get("captures") or []
    if not captures or not isinstance(captures[0], dict):
        raise RecordingError(f"{meta_path}: no captures (core:frequency is needed)")
    cap = captures[0]
    fc = _number(meta_path, cap, "core:frequency", "captures[0]")
    if not os.path.isfile(data_path):
        raise RecordingError(f"SigMF data file not found: {data_path}")
    issues = []
    item = ITEM_BYTES[datatype]
    size = os.path.getsize(data_path)
    n = size // item
    if size % item:
        issues.append(f"{data_path}: ends inside a sample ({size % item} of {item} bytes): the "
                      f"file is truncated; the last partial sample is ignored")
    if n == 0:
        raise RecordingError(f"{data_path}: holds no complete sample ({size} bytes)")

    start_epoch = None
    if "core:datetime" in cap:
        try:
            start_epoch = parse_iso_utc(str(cap["core:datetime"]))
        except ValueError:
            issues.append(f"{meta_path}: captures[0] core:datetime {cap['core:datetime']!r} is "
                          f"not ISO 8601; telemetry is aligned on its first record instead")
        else:
            # the datetime is that of the capture's first sample
            start_epoch -= float(cap.get("core:sample_start", 0)) / fs
    else:
        issues.append(f"{meta_path}: captures[0] has no core:datetime; telemetry is aligned "
                      f"on its first record instead")
    if len(captures) > 1:
        issues.append(f"{meta_path}: {len(captures)} captures; only the first one's "
                      f"core:frequency ({fc:g} Hz) is used")

    # how many samples the metadata describes, to catch a data file of another length
    described = 0
    for c in captures:
        if isinstance(c, dict):
            start = int(c.get("core:sample_start", 0))
            described = max(described, start + int(c.get("core:sample_count", 0) or 0))
            if start >= n:
                issues.append(f"{meta_path}: a capture starts at sample {start}, past the end "
                              f"of the data ({n} samples)")
    for a in meta.get("annotations") or []:
        if isinstance(a, dict) and "core:sample_start" in a:
            described = max(described, int(a["core:sample_start"])
                            + int(a.get("core:sample_count", 0) or 0))
    if described > n:
        issues.append(f"{data_path}: the metadata describes at least {described} samples "
                      f"({described / fs:.2f} s) but the data holds {n} ({n / fs:.2f} s); "
                      f"the data file is short (truncated copy?), replaying what is there")

    rec = Recording(meta_path=meta_path, data_path=data_path, datatype=datatype, samp_rate=fs,
                    center_freq=fc, n_samples=n, start_epoch=start_epoch, issues=issues)
    if g.get("gyrocopter:tag_freqs"):
        rec.tag_freqs = [float(f) for f in g["gyrocopter:tag_freqs"]]
    jumps = g.get("gyrocopter:time_jumps") or []
    if jumps:
        lost = sum(float(j[1]) for j in jumps)
        issues.append(f"{meta_path}: the receiver clock jumps {len(jumps)} time(s) (first at "
                      f"sample {int(jumps[0][0])}, {lost:+.3f} s in all: samples lost in "
                      f"overflows); pulses after a jump are {lost:+.3f} s or less off the "
                      f"telemetry")
    if "gyrocopter:rssi_offset_db" in g:
        rec.rssi_offset_db = _number(meta_path, g, "gyrocopter:rssi_offset_db", "global")
    meta_dir = os.path.dirname(os.path.abspath(meta_path))
    _context(rec, meta_dir)

    if tlog is not None:
        if not os.path.isfile(tlog):
            raise RecordingError(f"telemetry log not found: {tlog}")
        rec.tlog_path = str(tlog)
    else:
        base = os.path.splitext(meta_path)[0] + ".tlog"
        found = [base] if os.path.isfile(base) else sorted(glob.glob(os.path.join(meta_dir, "*.tlog")))
        if len(found) == 1:
            rec.tlog_path = found[0]
        elif len(found) > 1:
            raise RecordingError(f"{meta_dir}: several .tlog files; choose one with --tlog")
    if rec.tlog_path is None and require_tlog:
        raise RecordingError(f"{meta_dir}: no .tlog telemetry beside the recording (give --tlog)")
    return rec


class RecordingInfo:
    """What a GRC replay flowgraph reads from a recording when it is built.

    GRC evaluates variables when it validates and compiles a flowgraph, long
    before the recording it will replay exists. ``recording_info(path)``
    therefore gives the recording's values when it can be opened and the
    bundled default scenario's receiver otherwise (``exists`` False, ``error``
    says why); the SigMF source then names the missing file when the
    flowgraph runs.
    """

    def __init__(self, path):
        self.path = str(path)
        self.error = None
        try:
            rec = open_recording(self.path)
        except (RecordingError, OSError, ValueError) as exc:
            self.exists = False
            self.error = str(exc)
            from ..core.scenario import default_scenario
            sc = default_scenario()
            self.samp_rate = float(sc.receiver.samp_rate)
            self.center_freq = float(sc.receiver.center_freq)
            self.tag_freqs = list(sc.tag_freqs)
            self.rssi_offset_db = float(sc.receiver.full_scale_dbm)
            self.start_epoch = None
            self.tlog = sigmf_paths(self.path)[0][: -len(".sigmf-meta")] + ".tlog"
            self.origin = (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m)
            self.area = tuple(sc.area.as_tuple())
            self.mount_offset_deg = float(sc.antenna.mount_offset_deg)
            self.duration_s = 0.0
            return
        self.exists = True
        self.samp_rate = rec.samp_rate
        self.center_freq = rec.center_freq
        self.tag_freqs = list(rec.tag_freqs or [])
        self.rssi_offset_db = rec.rssi_offset_db
        self.start_epoch = rec.start_epoch
        self.tlog = rec.tlog_path or ""
        self.origin = rec.origin
        self.area = tuple(rec.area) if rec.area else (-1000.0, 1000.0, -1000.0, 1000.0)
        self.mount_offset_deg = rec.mount_offset_deg
        self.duration_s = rec.duration_s

    @property
    def origin_lat(self):
        return None if self.origin is None else self.origin[0]

    @property
    def origin_lon(self):
        return None if self.origin is None else self.origin[1]

    @property
    def origin_alt(self):
        return 0.0 if self.origin is None else self.origin[2]


def recording_info(path):
    """RecordingInfo of ``path`` (for GRC variables; see RecordingInfo)."""
    return RecordingInfo(path)
