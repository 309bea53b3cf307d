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
* the ``gyrocopter`` extension (docs/sigmf.md): tag carriers and names,
  RSSI calibration, antenna mounting offset and pattern, ENU origin; what
  the metadata lacks comes from ``truth.json`` / ``scenario.yaml`` beside
  the recording (the simulator's), and the replay's options override both;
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
import os
from dataclasses import dataclass, field

from ..core.timebase import parse_iso_utc
from ..core.carriers import (DEFAULT_PULSE_WIDTH_S, DEFAULT_TOLERANCE_HZ, MAX_MOUNT_OFFSET_DEG,
                             MAX_RSSI_OFFSET_DB, MAX_SAMP_RATE, CarrierError, check_carriers)
from ..core.files import not_a_file
from ..core.jsonutil import load_json_file
from ..core.text import check_name
from ..core.validate import finite
from .sigmf_io import COMPLETE_KEY, sigmf_paths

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
    mount_offset_deg: float | None = None   # None: not recorded anywhere (replay assumes 0)
    antenna_pattern: str | None = None  # checked spec (antenna_pattern_spec); None: default
    clock_offset_s: float | None = None  # gyrocopter:clock_offset_s (UTC - receiver), if recorded
    geolocation: tuple | None = None     # core:geolocation (lon, lat[, alt]), if recorded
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
                "rssi_offset_db": self.rssi_offset_db, "mount_offset_deg": self.mount_offset_deg,
                "antenna_pattern": self.antenna_pattern, "tag_names": self.tag_names,
                "origin": self.origin, "area": self.area,
                "tlog": self.tlog_path, "issues": list(self.issues)}


def _find_meta(path):
    """The .sigmf-meta named by a directory, base path or either SigMF file."""
    if os.path.isdir(path):
        metas = sorted(glob.glob(os.path.join(path, "*.sigmf-meta")))
        if not metas:
            partials = sorted(glob.glob(os.path.join(path, "*.sigmf-data.partial")))
            raise RecordingError(f"{path}: no .sigmf-meta file in this directory"
                                 + (legacy_partial_hint(partials[0]) if partials else ""))
        if len(metas) > 1:
            names = ", ".join(os.path.basename(m) for m in metas)
            raise RecordingError(f"{path}: several recordings ({names}); name one of them")
        return metas[0]
    meta, data = sigmf_paths(path)
    if not os.path.isfile(meta):
        raise RecordingError(f"SigMF metadata not found: {meta}"
                             + legacy_partial_hint(data + ".partial"))
    return meta


def legacy_partial_hint(partial):
    """What to do with a ``.sigmf-data.partial`` (the IQ of a recording that
    versions before the always-valid writer left when killed), or ''."""
    if not os.path.isfile(partial):
        return ""
    return (f"; {partial} is the IQ of an interrupted recording of an older version: "
            f"recover it with `gyrocopter recover {partial} --samp-rate HZ --center-freq HZ "
            f"--tags F1,F2,...` (docs/sigmf.md)")


def _load_json(path):
    why = not_a_file(path)
    if why:
        raise RecordingError(f"{path}: {why}")
    try:
        return load_json_file(path)
    except ValueError as exc:
        raise RecordingError(str(exc)) from None


def _number(meta_path, obj, key, where):
    if key not in obj:
        raise RecordingError(f"{meta_path}: required key '{key}' missing from {where}")
    try:
        return finite(f"{meta_path}: {where} '{key}'", obj[key])
    except ValueError as exc:
        raise RecordingError(str(exc)) from None


def _bounded(meta_path, obj, key, where, lo, hi):
    """_number within [lo, hi], or RecordingError naming file, key and range."""
    v = _number(meta_path, obj, key, where)
    if not lo <= v <= hi:
        raise RecordingError(f"{meta_path}: {where} '{key}' must be in [{lo:g}, {hi:g}], "
                             f"got {v:g}")
    return v


def _count(meta_path, obj, key, where):
    """A sample index/count (integer >= 0; absent = 0), or RecordingError naming file and key."""
    v = obj.get(key, 0) or 0
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or v < 0 \
            or v > 2**62 or v != int(v):          # (range first: int(inf) raises)
        raise RecordingError(f"{meta_path}: {where} '{key}' must be a whole number >= 0, got {v!r}")
    return int(v)


def _numbers(path, key, value, length=None):
    """A list of finite numbers from a file's key, or RecordingError naming both."""
    if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
        want = f"a list of {length} numbers" if length else "a list of numbers"
        raise RecordingError(f"{path}: {key} must be {want}, got {value!r}")
    try:
        return [finite(f"{path}: {key}[{i}]", v) for i, v in enumerate(value)]
    except ValueError as exc:
        raise RecordingError(str(exc)) from None


def _origin(path, key, value):
    """(lat_deg, lon_deg, alt_m) from a mapping, or RecordingError naming file and key."""
    if not isinstance(value, dict):
        raise RecordingError(f"{path}: {key} must be an object with lat_deg, lon_deg[, alt_m]")
    for k in ("lat_deg", "lon_deg"):
        if k not in value:
            raise RecordingError(f"{path}: {key}.{k} is missing")
    try:
        lat = finite(f"{path}: {key}.lat_deg", value["lat_deg"])
        lon = finite(f"{path}: {key}.lon_deg", value["lon_deg"])
        alt = finite(f"{path}: {key}.alt_m", value.get("alt_m", 0.0))
    except ValueError as exc:
        raise RecordingError(str(exc)) from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise RecordingError(f"{path}: {key} latitude/longitude out of range ({lat}, {lon})")
    if abs(alt) > MAX_ALT_M:
        raise RecordingError(f"{path}: {key}.alt_m must be within +-{MAX_ALT_M:g} m, got {alt:g}")
    return (lat, lon, alt)


MAX_CLOCK_OFFSET_S = 4102444800.0   # |UTC - receiver|: at most the receiver's UNIX seconds to 2100
MAX_ALT_M = 1e5                     # |alt_m| of an origin: 100 km (no tag flies higher)
MAX_PATTERN_BYTES = 16 << 20        # an antenna table is kilobytes


def antenna_pattern_spec(key, value, base_dir):
    """The antenna pattern a recording names, checked and loaded once: a
    bundled name ('default', 'omni', 'cardioid', 'h_antenna_ideal', ...) or
    a CSV table (a relative path is relative to ``base_dir``). Returns the
    spec the tracker loads (the name, or the table's absolute path);
    RecordingError naming ``key`` if it is not a string, not found, not a
    regular file, or not a gain table. Never a silent fall-back to the
    default pattern."""
    from ..core.antenna import AntennaPattern
    from ..core.paths import data_path
    if not isinstance(value, str) or not value.strip():
        raise RecordingError(f"{key} must be a string (a bundled pattern name or a CSV file), "
                             f"got {value!r}")
    spec = value.strip()
    if spec in ("default", "omni", "cardioid") or os.path.isfile(data_path("antenna",
                                                                            f"{spec}.csv")):
        return spec
    path = spec if os.path.isabs(spec) else os.path.join(base_dir, spec)
    why = not_a_file(path)
    if why is None and os.path.getsize(path) > MAX_PATTERN_BYTES:
        why = f"is {os.path.getsize(path)} bytes, not an antenna table"
    if why:
        raise RecordingError(f"{key}: {spec!r} is no bundled pattern and the file {path} {why}")
    try:
        AntennaPattern.load(path)
    except (ValueError, OSError, KeyError, TypeError) as exc:
        raise RecordingError(f"{key}: {path} is not an antenna gain table ({exc})") from None
    return os.path.abspath(path)


def _geolocation(path, value):
    """core:geolocation, a GeoJSON Point [lon, lat(, alt)], checked (docs/sigmf.md)."""
    key = "core:geolocation"
    if not isinstance(value, dict) or value.get("type") != "Point" or not isinstance(
            value.get("coordinates"), list) or len(value["coordinates"]) not in (2, 3):
        raise RecordingError(f"{path}: {key} must be a GeoJSON Point "
                             f"{{type: Point, coordinates: [lon, lat(, alt)]}}, got {value!r}")
    c = _numbers(path, f"{key}.coordinates", value["coordinates"])
    if not (-180.0 <= c[0] <= 180.0 and -90.0 <= c[1] <= 90.0) or (
            len(c) == 3 and abs(c[2]) > MAX_ALT_M):
        raise RecordingError(f"{path}: {key}.coordinates out of range: {c}")
    return tuple(c)


CAPTURE_GAP_S = 1e-3      # a later capture dated this far off the sample clock is a gap


def _capture_gaps(meta_path, captures, start_epoch, fs):
    """Issues for later captures whose core:datetime is not where the continuous
    sample clock puts them (samples lost between captures: a gap; the replay's
    receiver time counts samples, so pulses after it are off the telemetry)."""
    out = []
    if start_epoch is None:
        return out
    for i, c in enumerate(captures[1:], 1):
        if not isinstance(c, dict) or "core:datetime" not in c:
            continue
        start = _count(meta_path, c, "core:sample_start", f"captures[{i}]")
        try:
            dated = parse_iso_utc(str(c["core:datetime"]))
        except ValueError:
            out.append(f"{meta_path}: captures[{i}] core:datetime {c['core:datetime']!r} is not "
                       f"ISO 8601; ignored")
            continue
        gap = dated - (start_epoch + start / fs)
        if abs(gap) > max(CAPTURE_GAP_S, 2.0 / fs):
            out.append(f"{meta_path}: captures[{i}] (sample {start}) is dated {gap:+.3f} s off "
                       f"the continuous sample clock: a capture gap; pulses after it are "
                       f"{gap:+.3f} s off the telemetry (receiver time counts samples)")
    return out


def _names(key, names):
    """Tag names checked by core.text.check_name (no control characters), or RecordingError."""
    try:
        return [check_name(f"{key}[{i}]", n) for i, n in enumerate(names)]
    except ValueError as exc:
        raise RecordingError(str(exc)) from None


def _extension(rec, meta_path, g):
    """The gyrocopter extension's fields (docs/sigmf.md), each checked."""
    if "gyrocopter:tag_freqs" in g and g["gyrocopter:tag_freqs"]:
        rec.tag_freqs = _numbers(meta_path, "gyrocopter:tag_freqs", g["gyrocopter:tag_freqs"])
        if any(f <= 0 for f in rec.tag_freqs):
            raise RecordingError(f"{meta_path}: gyrocopter:tag_freqs must be positive (Hz)")
    names = g.get("gyrocopter:tag_names")
    if names:
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise RecordingError(f"{meta_path}: gyrocopter:tag_names must be a list of strings")
        rec.tag_names = _names(f"{meta_path}: gyrocopter:tag_names", names)
    if "gyrocopter:rssi_offset_db" in g:
        rec.rssi_offset_db = _bounded(meta_path, g, "gyrocopter:rssi_offset_db", "global",
                                      -MAX_RSSI_OFFSET_DB, MAX_RSSI_OFFSET_DB)
    if "gyrocopter:mount_offset_deg" in g:
        rec.mount_offset_deg = _bounded(meta_path, g, "gyrocopter:mount_offset_deg", "global",
                                        -MAX_MOUNT_OFFSET_DEG, MAX_MOUNT_OFFSET_DEG)
    if "gyrocopter:antenna_pattern" in g:
        rec.antenna_pattern = antenna_pattern_spec(
            f"{meta_path}: gyrocopter:antenna_pattern", g["gyrocopter:antenna_pattern"],
            os.path.dirname(os.path.abspath(meta_path)))
    if "gyrocopter:clock_offset_s" in g:
        rec.clock_offset_s = _bounded(meta_path, g, "gyrocopter:clock_offset_s", "global",
                                      -MAX_CLOCK_OFFSET_S, MAX_CLOCK_OFFSET_S)
    if "core:geolocation" in g:
        rec.geolocation = _geolocation(meta_path, g["core:geolocation"])
    if "gyrocopter:origin" in g:
        rec.origin = _origin(meta_path, "gyrocopter:origin", g["gyrocopter:origin"])


def _context(rec, meta_dir):
    """What the metadata lacks, from truth.json / scenario.yaml beside the data."""
    truth = os.path.join(meta_dir, "truth.json")
    if os.path.isfile(truth):
        rec.truth_path = truth
        info = _load_json(truth)
        if not isinstance(info, dict):
            raise RecordingError(f"{truth}: must hold a JSON object")
        if rec.tag_freqs is None and info.get("tag_freqs"):
            rec.tag_freqs = _numbers(truth, "tag_freqs", info["tag_freqs"])
        if rec.tag_names is None and isinstance(info.get("tag_names"), list):
            rec.tag_names = _names(f"{truth}: tag_names", [str(n) for n in info["tag_names"]])
        if "origin" in info:
            truth_origin = _origin(truth, "origin", info["origin"])    # checked even if unused
            if rec.origin is None:
                rec.origin = truth_origin
        if info.get("area") and rec.area is None:
            rec.area = tuple(_numbers(truth, "area", info["area"], length=4))
        if "mount_offset_deg" in info and rec.mount_offset_deg is None:
            rec.mount_offset_deg = _number(truth, info, "mount_offset_deg", "the top level")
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
        if rec.mount_offset_deg is None:
            rec.mount_offset_deg = float(sc.antenna.mount_offset_deg)
        if rec.antenna_pattern is None:
            rec.antenna_pattern = antenna_pattern_spec(f"{scen}: antenna.pattern",
                                                       sc.antenna.pattern, meta_dir)
        est = sc.estimator
        rec.estimator = {"sigma_db": est.sigma_db, "sigma_q": est.sigma_q_m,
                         "localized_det": est.localized_det}


def _apply_overrides(rec, tag_freqs, mount_offset_deg, origin):
    """The caller's values win; an offset recorded nowhere is assumed 0 and said so."""
    if tag_freqs is not None:
        rec.tag_freqs = _numbers("--tags", "tag_freqs", list(tag_freqs))
        if not rec.tag_freqs or any(f <= 0 for f in rec.tag_freqs):
            raise RecordingError(f"--tags: give positive carrier frequencies in Hz, got {tag_freqs!r}")
        if rec.tag_names is not None and len(rec.tag_names) != len(rec.tag_freqs):
            rec.tag_names = None
    if mount_offset_deg is not None:
        rec.mount_offset_deg = _numbers("--mount-offset", "mount_offset_deg", [mount_offset_deg])[0]
    if origin is not None:
        o = list(origin)
        if len(o) not in (2, 3):
            raise RecordingError(f"--origin: give lat_deg,lon_deg[,alt_m], got {origin!r}")
        rec.origin = _origin("--origin", "origin", dict(zip(("lat_deg", "lon_deg", "alt_m"), o)))
    if rec.mount_offset_deg is None:
        rec.mount_offset_deg = 0.0
        rec.issues.append(f"{rec.meta_path}: no antenna mounting offset recorded "
                          f"(gyrocopter:mount_offset_deg); 0 deg assumed: give --mount-offset if "
                          f"the antenna is not aligned with the nose")


def open_recording(path, tlog=None, require_tlog=False, tag_freqs=None, mount_offset_deg=None,
                   origin=None, freq_tolerance=DEFAULT_TOLERANCE_HZ,
                   pulse_width=DEFAULT_PULSE_WIDTH_S):
    """Read and check a recording; returns a ``Recording`` (see the module docstring).

    ``tag_freqs`` (Hz), ``mount_offset_deg`` and ``origin`` (lat_deg,
    lon_deg[, alt_m]) override what the recording says (the replay's
    ``--tags``, ``--mount-offset``, ``--origin``). The carriers, wherever
    they come from, must satisfy the carrier rule (core.carriers) for the
    detector's ``freq_tolerance`` and ``pulse_width``.
    """
    path = str(path)
    if not os.path.exists(path) and not os.path.exists(sigmf_paths(path)[0]):
        raise RecordingError(f"recording not found: {path}"
                             + legacy_partial_hint(sigmf_paths(path)[1] + ".partial"))
    meta_path = _find_meta(path)
    meta = _load_json(meta_path)
    _, data_path = sigmf_paths(meta_path)
    if not isinstance(meta, dict) or not isinstance(meta.get("global"), dict):
        raise RecordingError(f"{meta_path}: no 'global' object (not SigMF metadata)")
    g = meta["global"]
    datatype = g.get("core:datatype")
    if not isinstance(datatype, str) or datatype not in ITEM_BYTES:
        raise RecordingError(f"{meta_path}: core:datatype {datatype!r} is not supported "
                             f"(use ci16_le or cf32_le)")
    fs = _number(meta_path, g, "core:sample_rate", "global")
    if not 0 < fs <= MAX_SAMP_RATE:
        raise RecordingError(f"{meta_path}: core:sample_rate must be in (0, {MAX_SAMP_RATE:g}] "
                             f"samples/s (the pulse_detector's bound), got {fs:g}")
    captures = meta.get("captures") or []
    if not isinstance(captures, list):
        raise RecordingError(f"{meta_path}: captures must be a list of objects, got "
                             f"{type(captures).__name__}")
    if not captures or not isinstance(captures[0], dict):
        raise RecordingError(f"{meta_path}: no captures (core:frequency is needed)")
    cap = captures[0]
    fc = _bounded(meta_path, cap, "core:frequency", "captures[0]", 0.0, 1e11)
    why = not_a_file(data_path)
    if why:
        raise RecordingError(f"SigMF data file {data_path}: {why}")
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
            if not 0.0 <= start_epoch < MAX_CLOCK_OFFSET_S:
                raise RecordingError(f"{meta_path}: captures[0] core:datetime "
                                     f"{cap['core:datetime']!r} must lie in 1970..2100 (the "
                                     f"receiver clock's UNIX time)")
            # the datetime is that of the capture's first sample
            start_epoch -= _count(meta_path, cap, "core:sample_start", "captures[0]") / fs
    else:
        issues.append(f"{meta_path}: captures[0] has no core:datetime; telemetry is aligned "
                      f"on its first record instead")
    if len(captures) > 1:
        issues.append(f"{meta_path}: {len(captures)} captures; only the first one's "
                      f"core:frequency ({fc:g} Hz) is used")
        issues += _capture_gaps(meta_path, captures, start_epoch, fs)

    # how many samples the metadata describes, to catch a data file of another length
    described = 0
    for i, c in enumerate(captures):
        if isinstance(c, dict):
            start = _count(meta_path, c, "core:sample_start", f"captures[{i}]")
            described = max(described, start + _count(meta_path, c, "core:sample_count",
                                                       f"captures[{i}]"))
            if start >= n:
                issues.append(f"{meta_path}: a capture starts at sample {start}, past the end "
                              f"of the data ({n} samples)")
    annotations = meta.get("annotations") or []
    if not isinstance(annotations, list):
        raise RecordingError(f"{meta_path}: annotations must be a list of objects")
    for i, a in enumerate(annotations):
        if isinstance(a, dict) and "core:sample_start" in a:
            described = max(described, _count(meta_path, a, "core:sample_start", f"annotations[{i}]")
                            + _count(meta_path, a, "core:sample_count", f"annotations[{i}]"))
    last = captures[-1] if isinstance(captures[-1], dict) else {}
    if "core:sample_count" in last:
        by_captures = (_count(meta_path, last, "core:sample_start", f"captures[{len(captures) - 1}]")
                       + _count(meta_path, last, "core:sample_count",
                                f"captures[{len(captures) - 1}]"))
        if by_captures < n:
            issues.append(f"{meta_path}: the captures describe {by_captures} samples "
                          f"({by_captures / fs:.3g} s) but the data holds {n} ({n / fs:.3g} s): "
                          f"metadata of another recording, or a longer data file? replaying "
                          f"all {n}")
    if described > n:
        issues.append(f"{data_path}: the metadata describes at least {described} samples "
                      f"({described / fs:.2f} s) but the data holds {n} ({n / fs:.2f} s); "
                      f"the data file is short (truncated copy?), replaying what is there")

    rec = Recording(meta_path=meta_path, data_path=data_path, datatype=datatype, samp_rate=fs,
                    center_freq=fc, n_samples=n, start_epoch=start_epoch, issues=issues)
    _extension(rec, meta_path, g)
    if g.get(COMPLETE_KEY) is False:
        issues.append(f"{meta_path}: the recording was cut short (the recorder stopped without "
                      f"closing it: a kill or a power cut); replaying its {n} complete samples "
                      f"({n / fs:.2f} s)")
    jumps = g.get("gyrocopter:time_jumps") or []
    if not isinstance(jumps, list) or not all(isinstance(j, (list, tuple)) and len(j) == 2
                                              for j in jumps):
        raise RecordingError(f"{meta_path}: gyrocopter:time_jumps must be a list of "
                             f"[sample, seconds] pairs, got {jumps!r}")
    jumps = [_numbers(meta_path, f"gyrocopter:time_jumps[{i}]", j, length=2)
             for i, j in enumerate(jumps)]
    if jumps:
        lost = sum(float(j[1]) for j in jumps)
        issues.append(f"{meta_path}: the receiver clock jumps {len(jumps)} time(s) (first at "
                      f"sample {int(jumps[0][0])}, {lost:+.3f} s in all: samples lost in "
                      f"overflows); pulses after a jump are {lost:+.3f} s or less off the "
                      f"telemetry")
    meta_dir = os.path.dirname(os.path.abspath(meta_path))
    _context(rec, meta_dir)
    _apply_overrides(rec, tag_freqs, mount_offset_deg, origin)
    if rec.tag_freqs:
        key = ("--tags" if tag_freqs is not None else
               f"{meta_path}: gyrocopter:tag_freqs" if g.get("gyrocopter:tag_freqs") else
               f"{meta_dir}: tag_freqs (truth.json / scenario.yaml)")
        try:
            check_carriers(rec.tag_freqs, rec.center_freq, rec.samp_rate, freq_tolerance,
                           pulse_width, key=key)
        except CarrierError as exc:
            raise RecordingError(str(exc)) from None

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
