"""GNU Radio block: record the IQ of a flight as SigMF, ready for `gyrocopter replay`.

A sink beside the pulse_detector on the UHD source. It writes
``<base>.sigmf-data`` as it goes (``ci16_le`` by default: half the disk of
cf32, and a B200mini's ADC has 12 bits) and ``<base>.sigmf-meta`` from the
first samples on, rewritten atomically every second and when the flowgraph
stops, through ``recordings.sigmf_io.SigMFWriter`` (the simulator's writer,
so real and simulated recordings look the same). The recording is valid at
every instant: one cut short by a kill or a power cut replays to its last
complete sample and says it was cut (docs/sigmf.md). The recording
stands alone (docs/sigmf.md): ``core:sample_rate``, ``core:recorder``
(module and version), ``core:hw`` (what the flowgraph passes: the B200mini
flowgraph hands over the UHD source's device information), the capture's
``core:frequency`` and ``core:datetime`` (UTC of the first sample),
``core:geolocation`` (the first pose on the ``pose`` port, in
latitude/longitude about ``origin``) and the ``gyrocopter`` extension: tag
carriers and names, RSSI calibration, gain, antenna mounting offset and
pattern, the ENU origin. ``base`` may hold ``{utc}``, replaced by the UTC
start time (``20261215T071546Z``), so a restarted flowgraph never collides
with its last recording.

The datetime comes from the first ``rx_time`` tag (UHD's clock; with Sync =
PC Clock that is UNIX time), else from the host clock when the first samples
arrive. Later ``rx_time`` tags that disagree with the sample count (UHD
restarts the clock tag after an overflow, i.e. samples were dropped) are
logged and listed in ``gyrocopter:time_jumps`` ([sample, seconds], seconds
> 0 = samples lost), which the replay reports. Nothing existing is
overwritten unless ``force``. A write error (a full disk) is logged naming
the file; the recording then stops, valid up to its last checkpoint and
marked cut short, and the block goes on consuming samples so the rest of
the flowgraph keeps running.

The ``clock_offset`` port takes ``mavlink_telemetry``'s clock reports: the
first whose UTC comes from the autopilot's GPS gives
``gyrocopter:clock_offset_s`` (autopilot UTC minus the receiver clock, s:
the UTC of receiver time t is t + offset; docs/field.md, "One clock").
Reports whose UTC is the host clock's are not recorded (the offset is then
unknown, and the key absent); a later report more than 50 ms away is logged.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
import pmt
from gnuradio import gr

from .core.frames import enu_to_geodetic
from .core.validate import finite, positive
from .pmtdict import from_pmt
from .recordings.sigmf_io import SigMFWriter

RX_TIME = pmt.intern("rx_time")
MAX_CLOCK_OFFSET_S = 5e9      # a host clock at 1970 against a GPS time before 2100


def _tag_time(value):
    """rx_time tag value (uint64 secs, double frac) -> seconds, or None."""
    if pmt.is_tuple(value) and pmt.length(value) == 2:
        s, f = pmt.tuple_ref(value, 0), pmt.tuple_ref(value, 1)
        if pmt.is_number(s) and pmt.is_number(f):
            secs = pmt.to_uint64(s) if pmt.is_uint64(s) else pmt.to_double(s)
            return float(secs) + pmt.to_double(f)
    return None


def utc_stamp(epoch=None):
    """UTC time for file names: 20261215T071546Z."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if epoch is None else epoch))


def hw_description(info):
    """``core:hw`` text from a UHD ``get_usrp_info()`` mapping (or any text)."""
    if isinstance(info, str):
        return info
    try:
        d = dict(info)
    except (TypeError, ValueError):
        return str(info)
    parts = [str(d.get("mboard_id") or "USRP")]
    if d.get("mboard_serial"):
        parts.append(f"serial {d['mboard_serial']}")
    if d.get("rx_subdev_name"):
        parts.append(f"{d['rx_subdev_name']}")
    if d.get("rx_antenna"):
        parts.append(f"port {d['rx_antenna']}")
    return ", ".join(parts)


class sigmf_sink(gr.sync_block):
    """Write the complex stream to a SigMF recording (see module docstring).

    Parameters
    ----------
    base : output path without extension (``flight`` -> flight.sigmf-meta/-data);
        ``{utc}`` in it is replaced by the UTC start time.
    samp_rate : Hz. center_freq : Hz (the capture's core:frequency).
    tag_freqs : tag carriers (Hz), stored for the replay. tag_names : their names.
    datatype : 'ci16_le' (32767 = full scale, clipped) or 'cf32_le'.
    rssi_offset_db : the detector's calibration, stored for the replay.
    enable : False = record nothing (the block only consumes samples).
    force : overwrite an existing recording.
    description : free text for core:description.
    hw : core:hw: a text, a UHD ``get_usrp_info()`` mapping, or a callable
        returning either, called when the flowgraph starts (so it may name a
        block made after this one).
    gain_db : receiver gain (dB). mount_offset_deg : antenna boresight minus
        vehicle nose (deg, clockwise). antenna_pattern : the gain table's name.
    origin : (lat_deg, lon_deg, alt_m) of the ENU frame, or None; with it the
        first pose becomes core:geolocation.
    start_epoch : UNIX time of sample 0 for a stream without rx_time tags
        (a simulated radio); None: the host clock when the first samples arrive.
    """

    BLOCK_NAME = "sigmf_sink"

    def __init__(self, base, samp_rate, center_freq, tag_freqs=(), datatype="ci16_le",
                 rssi_offset_db=0.0, enable=True, force=False, description="", hw="",
                 tag_names=(), gain_db=None, mount_offset_deg=0.0, antenna_pattern="default",
                 origin=None, start_epoch=None):
        gr.sync_block.__init__(self, name=self.BLOCK_NAME, in_sig=[np.complex64], out_sig=None)
        self.samp_rate = positive("samp_rate (Hz)", samp_rate)
        center_freq = positive("center_freq (Hz)", center_freq)
        tag_freqs = [positive("tag_freqs (Hz)", f) for f in tag_freqs]
        tag_names = [str(n) for n in tag_names]
        if tag_names and len(tag_names) != len(tag_freqs):
            raise ValueError(f"tag_names: {len(tag_names)} names for {len(tag_freqs)} tag_freqs")
        self.origin = None
        if origin is not None and len(tuple(origin)) > 0:
            o = tuple(origin)
            if len(o) not in (2, 3):
                raise ValueError(f"origin must be (lat_deg, lon_deg[, alt_m]), got {origin!r}")
            lat, lon = finite("origin lat_deg", o[0]), finite("origin lon_deg", o[1])
            alt = finite("origin alt_m", o[2]) if len(o) == 3 else 0.0
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                raise ValueError(f"origin must be a latitude in [-90, 90] and longitude in "
                                 f"[-180, 180], got {origin!r}")
            self.origin = (lat, lon, alt)
        self.enable = bool(enable)
        self.hw = hw
        self.writer = None
        self.write_error = None
        self.n_bad_poses = 0
        if self.enable:
            if not base:
                raise ValueError("base: give the recording's path (without extension)")
            base = str(base).replace("{utc}", utc_stamp())
            os.makedirs(os.path.dirname(os.path.abspath(base)), exist_ok=True)
            extra = {"gyrocopter:tag_freqs": tag_freqs,
                     "gyrocopter:rssi_offset_db": finite("rssi_offset_db", rssi_offset_db),
                     "gyrocopter:mount_offset_deg": finite("mount_offset_deg", mount_offset_deg),
                     "gyrocopter:antenna_pattern": str(antenna_pattern)}
            if tag_names:
                extra["gyrocopter:tag_names"] = tag_names
            if gain_db is not None:
                extra["gyrocopter:gain_db"] = finite("gain_db", gain_db)
            if self.origin is not None:
                extra["gyrocopter:origin"] = dict(zip(("lat_deg", "lon_deg", "alt_m"), self.origin))
            self.writer = SigMFWriter(
                base, samp_rate, center_freq, time.time(), datatype=datatype, force=force,
                allow="the Overwrite parameter",
                description=description or "gr-gyrocopter flight recording",
                hw=hw if isinstance(hw, str) else "", extra_global=extra)
        self.meta_path = self.writer.meta_path if self.writer else None
        self.data_path = self.writer.data_path if self.writer else None
        self.samples = 0
        self.start_epoch = None
        self.default_start_epoch = None if start_epoch is None else finite("start_epoch", start_epoch)
        self.time_jumps = []
        self.clock_offset_s = None
        self.n_bad_clock = 0
        self._clock_warned = False
        self.message_port_register_in(pmt.intern("pose"))
        self.set_msg_handler(pmt.intern("pose"), self._handle_pose)
        self.message_port_register_in(pmt.intern("clock_offset"))
        self.set_msg_handler(pmt.intern("clock_offset"), self._handle_clock_offset)

    def start(self):
        if self.writer is not None and not isinstance(self.hw, str) and self.hw is not None:
            try:
                info = self.hw() if callable(self.hw) else self.hw
                self.writer.hw = hw_description(info)
            except Exception as exc:   # a missing device info must not stop the recording
                self.logger.warn(f"hw: could not read the device information ({exc}); "
                                 f"core:hw left empty")
        return True

    def _handle_pose(self, msg):
        """First valid pose -> core:geolocation (the first GPS fix): its own
        ``lat_deg``/``lon_deg`` when it carries them, else ENU about ``origin``."""
        try:
            if self.writer is None or self.writer.geolocation is not None:
                return
            d = from_pmt(msg)
            if "lat_deg" in d and "lon_deg" in d:      # a pose that carries its GPS fix
                lat, lon = finite("pose lat_deg", d["lat_deg"]), finite("pose lon_deg", d["lon_deg"])
                alt = finite("pose alt_m", d.get("alt_m", 0.0))
                if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                    raise ValueError(f"pose lat/lon out of range: {lat}, {lon}")
                self.writer.geolocation = (lat, lon, alt)
                return
            if self.origin is None:
                return
            x, y, z = (float(d.get(k, 0.0 if k == "z" else math.nan)) for k in ("x", "y", "z"))
            if not all(math.isfinite(v) and abs(v) < 1e6 for v in (x, y, z)):
                raise ValueError(f"pose x, y, z must be finite and within 1000 km, got {x, y, z}")
            lat, lon, alt = enu_to_geodetic(x, y, z, *self.origin)
            self.writer.geolocation = (float(lat), float(lon), float(alt))
        except Exception as exc:   # a bad message is dropped, never fatal
            self.n_bad_poses += 1
            self.logger.warn(f"dropping a pose that gives no fix: {exc}")

    def _handle_clock_offset(self, msg):
        """A clock report from mavlink_telemetry -> gyrocopter:clock_offset_s."""
        try:
            d = from_pmt(msg)
            if not isinstance(d, dict):
                raise ValueError(f"expected a dict, got {type(d).__name__}")
            if d.get("utc_source") != "autopilot":
                return                      # UTC is the host clock's: offset unknown
            offset = finite("clock_offset_s", d.get("clock_offset_s"))
            if abs(offset) > MAX_CLOCK_OFFSET_S:
                raise ValueError(f"clock_offset_s {offset!r} beyond +-{MAX_CLOCK_OFFSET_S:g} s")
            if self.clock_offset_s is None:
                self.clock_offset_s = offset
                self.logger.info(f"autopilot UTC - receiver clock = {offset:+.3f} s "
                                 f"(gyrocopter:clock_offset_s)")
            elif abs(offset - self.clock_offset_s) > 0.05 and not self._clock_warned:
                self._clock_warned = True
                self.logger.warn(f"clock offset now {offset:+.3f} s, {offset - self.clock_offset_s:+.3f} s "
                                 f"from the recorded one (a clock stepped?); the start value is kept")
        except Exception as exc:   # a bad message is dropped, never fatal
            self.n_bad_clock += 1
            self.logger.warn(f"dropping a malformed clock_offset message: {exc}")

    def work(self, input_items, output_items):
        x = input_items[0]
        n = len(x)
        n0 = self.nitems_read(0)
        for tag in self.get_tags_in_window(0, 0, n, RX_TIME):
            t = _tag_time(tag.value)
            if t is None:
                continue
            t0 = t - tag.offset / self.samp_rate      # what this tag says sample 0 was
            if self.start_epoch is None:
                self.start_epoch = t0
            elif abs(t0 - self.start_epoch) * self.samp_rate > 1.0:
                jump = t0 - self.start_epoch - sum(j for _, j in self.time_jumps)
                if abs(jump) * self.samp_rate > 1.0:
                    self.time_jumps.append((int(tag.offset), float(jump)))
                    self.logger.warn(f"rx_time jumps by {jump:+.6f} s at sample {tag.offset} "
                                     f"(overflow: samples lost); recorded in gyrocopter:time_jumps")
        if self.start_epoch is None and n0 == 0 and n:
            # no rx_time: the given epoch, else the host clock, now
            self.start_epoch = self.default_start_epoch or time.time()
        if self.writer is not None:
            self._record(x)
        self.samples += n
        return n

    def _sync_metadata(self):
        """What the block learnt since the start, into the writer's next checkpoint."""
        if self.start_epoch is not None:
            self.writer.start_epoch = self.start_epoch
        if self.time_jumps:
            self.writer.extra_global["gyrocopter:time_jumps"] = [list(j) for j in self.time_jumps]
        if self.clock_offset_s is not None:
            self.writer.extra_global["gyrocopter:clock_offset_s"] = float(self.clock_offset_s)

    def _record(self, x):
        """Append samples; a write error stops the recording (logged, never fatal)."""
        try:
            first = self.writer.n_written == 0
            self._sync_metadata()
            self.writer.write(x)
            if first:                     # the metadata with the real start time at once
                self.writer.checkpoint()
        except OSError as exc:
            self.write_error = f"{exc.filename}: {exc.strerror or exc}"
            self.logger.error(f"recording stopped: {self.write_error}; the recording is valid "
                              f"up to its last checkpoint and marked cut short")
            self.writer.abort()
            self.writer = None

    def stop(self):
        if self.writer is not None:
            self._sync_metadata()
            try:
                self.writer.close()
            except OSError as exc:
                self.write_error = f"{exc.filename}: {exc.strerror or exc}"
                self.logger.error(f"closing the recording: {self.write_error}")
            self.writer = None
        return True
