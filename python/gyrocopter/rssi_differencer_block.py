"""GNU Radio block: pulses -> differenced RSSI windows, per tag (paper eq. (diff_norm)).

A thin adapter over ``estimation.windows.RssiWindower``. Pulses arrive on the
``pulses`` message port (docs/architecture.md pulse schema); a pulse with ``pose_valid``
false is skipped, a gap longer than ``max_gap`` restarts the tag's window, and
each completed window is published on ``windows`` (docs/architecture.md window schema).
A malformed pulse, or one with an RSSI or time outside physical bounds
(estimation/gates.py), is dropped with a warning and counted (``n_dropped``);
any other exception in the handler is logged and counted, and the handler
goes on with the next pulse.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .estimation.windows import DEFAULT_M, DEFAULT_MAX_GAP_S, RssiWindower
from .handler_log import drop_malformed, drop_on_error
from .pmtdict import from_pmt, to_pmt

PORT_IN = pmt.intern("pulses")
PORT_OUT = pmt.intern("windows")


class rssi_differencer(gr.basic_block):
    """Windows of m successive pulses of one tag, with their RSSI differences.

    Parameters
    ----------
    m : pulses per window (>= 2).
    max_gap : seconds; a longer gap between two pulses of a tag restarts its window.
    hop : pulses between the starts of successive windows: 1 = the paper's
        rolling window (default), m = disjoint windows.
    """

    def __init__(self, m=DEFAULT_M, max_gap=DEFAULT_MAX_GAP_S, hop=1):
        gr.basic_block.__init__(self, name="rssi_differencer", in_sig=None, out_sig=None)
        self.windower = RssiWindower(m, max_gap, hop)  # raises ValueError naming the parameter
        self.n_windows = 0
        self.n_dropped = 0
        self.n_errors = 0  # unexpected exceptions caught in the handler (also in n_dropped)
        self.message_port_register_in(PORT_IN)
        self.message_port_register_out(PORT_OUT)
        self.set_msg_handler(PORT_IN, self._on_pulse)

    def _on_pulse(self, msg):
        try:
            windows = self.windower.push(from_pmt(msg))
            for window in windows:
                self.n_windows += 1
                self.message_port_pub(PORT_OUT, to_pmt(window))
        except (MessageError, ValueError, TypeError) as exc:
            drop_malformed(self, "pulse", exc)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            drop_on_error(self, "pulse", exc)
