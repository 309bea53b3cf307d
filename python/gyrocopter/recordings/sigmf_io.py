"""SigMF recordings (.sigmf-meta + .sigmf-data), written in chunks.

Metadata follows SigMF 1.x: ``core:datatype`` (``ci16_le`` or ``cf32_le``),
``core:sample_rate``, ``core:version``, ``core:recorder`` (module and
version), ``core:hw``, ``core:geolocation`` (the first GPS fix, a GeoJSON
point); one capture with ``core:frequency`` (centre, Hz) and
``core:datetime`` (UTC of sample 0, the receiver clock's zero); one
annotation per simulated pulse (``core:sample_start/count``,
``core:freq_lower/upper_edge``, ``core:label`` = tag name). Everything a
replay needs beyond SigMF's core is in the ``gyrocopter`` extension
(``EXTENSION_FIELDS``, described in docs/sigmf.md). ci16 samples are scaled
so that 32767 is full scale (1.0); cf32 samples are in full-scale units
directly.

The writer uses only the standard library and numpy; the ``sigmf`` package
(pip) validates the result in the tests.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from ..core.files import OutputWriteError, atomic_write, flush_to_disk, not_a_file, \
    refuse_overwrite
from ..core.jsonutil import load_json_file
from ..core.timebase import iso_utc, parse_iso_utc
from ..core.version import __version__

SIGMF_VERSION = "1.2.0"
RECORDER = f"gr-gyrocopter {__version__}"
EXTENSION = {"name": "gyrocopter", "version": "1.0.0", "optional": True}
# The gyrocopter SigMF extension (docs/sigmf.md): key -> (JSON type, unit,
# where, description). All optional for SigMF readers; a replay needs the
# tag carriers (here or in a scenario beside the recording).
EXTENSION_FIELDS = {
    "gyrocopter:tag_freqs": ("array of number", "Hz", "global",
                             "absolute carrier of each tag; a pulse's tag is its index"),
    "gyrocopter:tag_names": ("array of string", "-", "global", "a name per tag, same order"),
    "gyrocopter:rssi_offset_db": ("number", "dB", "global",
                                  "pulse_detector calibration: RSSI = dBFS + offset"),
    "gyrocopter:gain_db": ("number", "dB", "global", "receiver RF gain"),
    "gyrocopter:mount_offset_deg": ("number", "deg", "global",
                                    "antenna boresight minus vehicle nose, clockwise"),
    "gyrocopter:antenna_pattern": ("string", "-", "global",
                                   "gain table of the antenna (bundled name or path)"),
    "gyrocopter:origin": ("object {lat_deg, lon_deg, alt_m}", "deg, deg, m", "global",
                          "geodetic origin of the local ENU frame (WGS-84)"),
    "gyrocopter:time_jumps": ("array of [integer, number]", "sample, s", "global",
                              "rx_time jumps (overflows): sample index, seconds lost"),
    "gyrocopter:clock_offset_s": ("number", "s", "global",
                                  "autopilot UTC minus receiver clock at the start"),
    "gyrocopter:recording_complete": ("boolean", "-", "global",
                                      "false while recording (a recording cut short keeps "
                                      "false), true once closed"),
    "gyrocopter:tag": ("integer", "-", "annotation", "tag index of a simulated pulse"),
    "gyrocopter:rssi_db": ("number", "dB", "annotation", "true RSSI of a simulated pulse"),
    "gyrocopter:true_bearing": ("number", "rad", "annotation",
                                "true relative bearing of a simulated pulse"),
    "gyrocopter:detectable": ("boolean", "-", "annotation",
                              "the pulse-level model expects the pulse detected"),
}
DATATYPES = ("ci16_le", "cf32_le")
# ci16_le: 32767 is full scale 1.0 (the pulse detector's amplitude convention).
FULL_SCALE_CI16 = 32767.0


def to_ci16(samples):
    """complex64 full-scale units -> interleaved int16 (ci16_le), clipping at
    full scale like an ADC (the ci16 impairment)."""
    flat = samples.view(np.float32) * np.float32(FULL_SCALE_CI16)
    np.clip(flat, -32768.0, 32767.0, out=flat)
    return np.rint(flat).astype("<i2")


def from_ci16(raw):
    """Interleaved int16 -> complex64 full-scale units."""
    return (np.asarray(raw, dtype=np.float32) / np.float32(FULL_SCALE_CI16)).view(np.complex64)



def sigmf_paths(base):
    """(meta, data) paths for a base path with or without a SigMF extension."""
    for ext in (".sigmf-meta", ".sigmf-data", ".sigmf"):
        if base.endswith(ext):
            base = base[: -len(ext)]
    return base + ".sigmf-meta", base + ".sigmf-data"


# the metadata is rewritten at most this often while a recording grows
CHECKPOINT_S = 1.0
# gyrocopter:recording_complete: False while recording, True once closed
COMPLETE_KEY = "gyrocopter:recording_complete"


class SigMFWriter:
    """Stream samples into a SigMF recording that is valid at every instant.

    The metadata is written (atomically: write, flush, fsync, rename) when
    the recording opens, again at least every ``checkpoint_s`` seconds of
    wall time while samples arrive (after the data written so far has been
    flushed and fsync'ed, so the metadata never describes samples the disk
    lacks) and on close. The data file grows under its final name. Until
    ``close`` the metadata holds ``gyrocopter:recording_complete: false``:
    a recording cut short (a kill, a power cut) replays to its last
    complete sample and the replay says it was cut (docs/sigmf.md).

    Refuses to overwrite an existing recording unless ``force`` (the error
    names the file and ``allow``, the caller's own way to permit it). A
    write error raises ``core.files.OutputWriteError`` naming the file; the
    recording stays valid up to its last checkpoint.
    """

    def __init__(self, base, samp_rate, center_freq, start_epoch, datatype="ci16_le",
                 description="", force=False, hw="", extra_global=None, geolocation=None,
                 allow="force=True", recorder=RECORDER, checkpoint_s=CHECKPOINT_S,
                 clock=time.monotonic):
        if datatype not in DATATYPES:
            raise ValueError(f"datatype must be one of {DATATYPES}, got {datatype!r}")
        self.meta_path, self.data_path = sigmf_paths(base)
        for p in (self.meta_path, self.data_path):
            refuse_overwrite(p, force, allow, what="a recording")
        self.samp_rate = float(samp_rate)
        self.center_freq = float(center_freq)
        self.start_epoch = float(start_epoch)
        self.datatype = datatype
        self.description = description
        self.hw = hw
        self.recorder = recorder
        self.extra_global = dict(extra_global or {})
        self.geolocation = geolocation   # (lat_deg, lon_deg, alt_m) of the recording site
        self.annotations = []
        self.n_written = 0
        self.n_clipped = 0
        self.complete = False
        self.checkpoint_s = float(checkpoint_s)
        self._clock = clock
        try:
            self._f = open(self.data_path, "wb")
        except OSError as exc:
            raise OutputWriteError(exc.errno, exc.strerror, self.data_path) from exc
        self.checkpoint()

    def write(self, samples):
        """Append complex64 samples (full-scale units); checkpoints the metadata
        when ``checkpoint_s`` has passed since the last one."""
        samples = np.asarray(samples, dtype=np.complex64)
        if self.datatype == "ci16_le":
            flat = samples.view(np.float32)
            self.n_clipped += int(np.count_nonzero(np.abs(flat) > 1.0))
            raw = to_ci16(samples)
        else:
            raw = samples.astype("<c8")
        try:
            raw.tofile(self._f)
        except OSError as exc:
            raise OutputWriteError(exc.errno, f"{exc.strerror or exc} while recording; the "
                                              f"recording is valid up to its last checkpoint",
                                   self.data_path) from exc
        self.n_written += samples.size
        if self._clock() - self._last_checkpoint >= self.checkpoint_s:
            self.checkpoint()

    def annotate(self, sample_start, sample_count, freq_lower, freq_upper, label, **extra):
        ann = {"core:sample_start": int(sample_start), "core:sample_count": int(sample_count),
               "core:freq_lower_edge": float(freq_lower), "core:freq_upper_edge": float(freq_upper),
               "core:label": str(label)[:20], "core:generator": f"{RECORDER} simulate"}
        for k, v in extra.items():
            ann[f"gyrocopter:{k}"] = v
        self.annotations.append(ann)

    def metadata(self):
        glob = {
            "core:datatype": self.datatype,
            "core:sample_rate": self.samp_rate,
            "core:version": SIGMF_VERSION,
            "core:num_channels": 1,
            "core:recorder": self.recorder,
            "core:description": self.description,
            "core:extensions": [dict(EXTENSION)],
        }
        if self.hw:
            glob["core:hw"] = self.hw
        if self.geolocation is not None:
            lat, lon, alt = self.geolocation
            # SigMF core:geolocation is a GeoJSON point: longitude, latitude, altitude
            glob["core:geolocation"] = {"type": "Point",
                                        "coordinates": [float(lon), float(lat), float(alt)]}
        glob.update(self.extra_global)
        glob[COMPLETE_KEY] = bool(self.complete)
        capture = {"core:sample_start": 0, "core:frequency": self.center_freq,
                   "core:datetime": iso_utc(self.start_epoch)}
        return {
            "global": glob,
            "captures": [capture],
            "annotations": sorted(self.annotations, key=lambda a: a["core:sample_start"]),
        }

    def checkpoint(self):
        """Flush and fsync the data written so far, then rewrite the metadata
        atomically (only annotations inside the data on disk)."""
        self._last_checkpoint = self._clock()
        if self._f is not None:
            try:
                flush_to_disk(self._f)
            except OSError as exc:
                raise OutputWriteError(exc.errno, f"{exc.strerror or exc} while recording",
                                       self.data_path) from exc
        meta = self.metadata()
        if not self.complete:    # annotations of samples not yet on disk wait for the next one
            meta["annotations"] = [a for a in meta["annotations"]
                                   if a["core:sample_start"] + a["core:sample_count"]
                                   <= self.n_written]
        with atomic_write(self.meta_path, "w") as f:
            json.dump(meta, f, indent=1)

    def close(self):
        if self._f is None:
            return
        self.checkpoint()        # the data on disk, the metadata of all of it
        self._f.close()
        self._f = None
        self.complete = True
        self.checkpoint()

    def abort(self):
        """Stop after an error: close the data file and leave the recording as
        its last checkpoint describes it (marked incomplete)."""
        if self._f is not None:
            f, self._f = self._f, None
            try:
                f.close()
            except OSError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_sigmf_meta(path):
    """Parsed .sigmf-meta of a recording (base path or either file)."""
    meta_path, _ = sigmf_paths(path)
    why = not_a_file(meta_path)
    if why:
        raise FileNotFoundError(f"SigMF metadata {meta_path}: {why}")
    return load_json_file(meta_path)     # ValueError naming it: no JSON, too deep


def sigmf_start_epoch(meta):
    """UNIX time of sample 0 from the first capture's core:datetime (None if absent)."""
    caps = meta.get("captures") or []
    if caps and "core:datetime" in caps[0]:
        return parse_iso_utc(caps[0]["core:datetime"])
    return None


def read_sigmf_samples(path, start=0, count=None):
    """complex64 samples [start, start + count) of a recording (memory-mapped)."""
    meta = read_sigmf_meta(path)
    _, data_path = sigmf_paths(path)
    datatype = meta["global"]["core:datatype"]
    if datatype == "ci16_le":
        raw = np.memmap(data_path, dtype="<i2", mode="r")
        n = raw.size // 2
        stop = n if count is None else min(n, start + count)
        return from_ci16(np.array(raw[2 * start:2 * stop]))
    if datatype == "cf32_le":
        raw = np.memmap(data_path, dtype="<c8", mode="r")
        stop = raw.size if count is None else min(raw.size, start + count)
        return np.array(raw[start:stop], dtype=np.complex64)
    raise ValueError(f"{data_path}: unsupported core:datatype {datatype!r}")
