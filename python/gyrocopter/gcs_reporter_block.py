"""GNU Radio block: tag reports for the ground station (STATUSTEXT, NAMED_VALUE_FLOAT).

A thin adapter over ``mavlink.gcs_reports.TagReporter`` (what is reported
and why: docs/field.md, "Ground-station messages"). Ports:

* ``pulses`` in: the detector's pulses (a tag first heard; its RSSI);
* ``estimates`` in: the tracker's estimates (a tag localized, with its
  latitude, longitude and 95 % radius; the radius as a value);
* ``gcs`` out: ``{"text", "severity"}`` / ``{"name", "value"}`` messages for
  ``mavlink_commander``'s ``gcs`` port, which rate-limits and sends them
  over the autopilot link to the ground station.

Either input alone is enough (a tag is "heard" at its first pulse or first
estimate, whichever comes first). Malformed or implausible messages are
dropped with a warning and counted (``stats``); nothing escapes a handler.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .mavlink.gcs_reports import TagReporter
from .pmtdict import from_pmt, to_pmt

PORT_PULSES = pmt.intern("pulses")
PORT_ESTIMATES = pmt.intern("estimates")
PORT_GCS = pmt.intern("gcs")


class gcs_reporter(gr.basic_block):
    """Tag reports for the ground station (see the module docstring).

    Parameters
    ----------
    origin : (lat_deg, lon_deg[, alt_m]) of the ENU frame the estimates are
        in, or None (reports in ENU metres)
    tag_names : a name per tag index ([] = tag0, tag1, ...)
    n_tags : tags expected (0 = not known)
    value_interval_s : seconds between two values of one name (receiver time)
    update_interval_s : seconds between two location reports of one tag
    """

    def __init__(self, origin=None, tag_names=(), n_tags=0, value_interval_s=5.0,
                 update_interval_s=60.0):
        gr.basic_block.__init__(self, name="gcs_reporter", in_sig=None, out_sig=None)
        self.reporter = TagReporter(origin=origin, tag_names=tag_names, n_tags=int(n_tags),
                                    value_interval_s=value_interval_s,
                                    update_interval_s=update_interval_s, log=self._log)
        self.n_errors = 0
        self.message_port_register_out(PORT_GCS)
        for port, handler in ((PORT_PULSES, self._on_pulse), (PORT_ESTIMATES, self._on_estimate)):
            self.message_port_register_in(port)
            self.set_msg_handler(port, handler)

    def _log(self, level, text):
        getattr(self.logger, level if level in ("info", "warn", "error") else "info")(text)

    def _handle(self, report, msg):
        try:
            d = from_pmt(msg)
        except Exception as exc:  # noqa: BLE001  (not a PMT dict: malformed)
            self.reporter.drop("malformed", f"a message that is no PMT dict ({exc})")
            return
        try:
            out = report(d)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            self.n_errors += 1
            self.logger.error(f"gcs_reporter: {type(exc).__name__}: {exc}")
            return
        for item in out:
            self.message_port_pub(PORT_GCS, to_pmt(item))

    def _on_pulse(self, msg):
        self._handle(self.reporter.on_pulse, msg)

    def _on_estimate(self, msg):
        self._handle(self.reporter.on_estimate, msg)

    @property
    def stats(self):
        """pulses, estimates, texts, values, dropped (and by reason), errors."""
        return dict(self.reporter.stats, dropped_by_reason=dict(self.reporter.dropped),
                    errors=self.n_errors)
