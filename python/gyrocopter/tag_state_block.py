"""GNU Radio block: pulses -> each tag's characterization (``tag_state``).

A thin adapter over ``estimation.tag_state.TagCharacterizer`` (docs/detector.md
"Tags characterized in flight"): pulses arrive on ``pulses``; for each pulse a
tag's tracker uses, its ``tag_state`` (docs/architecture.md "Messages") is
published on ``tag_state``: carrier offset and drift, period and jitter, the
collar rate it runs at, a switch between rates when one is announced, and
``off_nominal`` when the carrier runs more than half the detector's tolerance
off its nominal (logged once per excursion). Connect ``tag_state`` back to the
pulse_detector's ``tag_state`` input so that its channel follows the carrier
and its folds the period. A malformed pulse is dropped with a warning and
counted (``n_dropped``); no exception leaves the handler.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError, validate_pulse
from .estimation.tag_state import DEFAULT_TOLERANCE_HZ, TagCharacterizer, models_for
from .handler_log import drop_malformed, drop_on_error
from .pmtdict import from_pmt, to_pmt

PORT_IN = pmt.intern("pulses")
PORT_OUT = pmt.intern("tag_state")


class tag_state(gr.basic_block):
    """Per tag: carrier, drift, period, jitter and collar rate from its pulses.

    Parameters
    ----------
    tag_freqs : nominal carriers (Hz), the pulse_detector's.
    rates : the periods (s) the collars may pulse at: one list for every tag,
        or one list per tag; the first of each is assumed until the pulses
        tell (a site file's collar rates).
    freq_tolerance : the pulse_detector's carrier tolerance (Hz).
    """

    def __init__(self, tag_freqs=(150.1e6,), rates=(1.0,), freq_tolerance=DEFAULT_TOLERANCE_HZ):
        gr.basic_block.__init__(self, name="tag_state", in_sig=None, out_sig=None)
        self.characterizer = TagCharacterizer(models_for(tag_freqs, rates, freq_tolerance))
        self.n_pulses = 0          # pulses handled (used or not)
        self.n_states = 0
        self.n_switches = 0
        self.n_dropped = 0
        self.n_errors = 0
        self._off = set()          # tags now off their nominal (warned)
        self.message_port_register_in(PORT_IN)
        self.message_port_register_out(PORT_OUT)
        self.set_msg_handler(PORT_IN, self._on_pulse)

    def _on_pulse(self, msg):
        self.n_pulses += 1
        try:
            state = self.characterizer.update(validate_pulse(from_pmt(msg)))
            if state is None:
                return
            self._announce(state)
            self.n_states += 1
            self.message_port_pub(PORT_OUT, to_pmt(state))
        except (MessageError, ValueError, TypeError, KeyError) as exc:
            drop_malformed(self, "pulse", exc)
        except Exception as exc:  # noqa: BLE001  (a handler must never die)
            drop_on_error(self, "pulse", exc)

    def _announce(self, state):
        tag = state["tag"]
        if state["switched"]:
            self.n_switches += 1
            self.logger.info(f"tag {tag}: pulse rate switched from {state['switch_from_s']:g} s "
                             f"to {state['rate_period_s']:g} s (measured {state['period_s']:.4f} s)")
        if state["off_nominal"] and tag not in self._off:
            self._off.add(tag)
            tol = self.characterizer.models[tag].tolerance_hz
            self.logger.warn(f"tag {tag}: carrier {state['carrier_offset_hz']:+.0f} Hz off its "
                             f"nominal, more than half the detector's +-{tol:g} Hz tolerance")
        elif not state["off_nominal"]:
            self._off.discard(tag)
