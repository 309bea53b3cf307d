"""GNU Radio block: planner setpoints -> MAVLink velocity + yaw-rate commands.

A thin adapter over ``mavlink.commander.SetpointCommander`` (which holds the
MAVLink logic and its reasons): setpoint messages arrive on the ``setpoints``
port, the commander's own thread streams them at ``rate_hz`` between
``start()`` and ``stop()`` of the flowgraph.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.messages import MessageError
from .mavlink.commander import SetpointCommander
from .pmtdict import from_pmt


class mavlink_commander(gr.basic_block):
    """Stream setpoints to an ArduCopter (GUIDED) or PX4 (OFFBOARD) autopilot.

    Does nothing at all unless ``enable=True``. See SetpointCommander for
    every parameter.
    """

    def __init__(self, connection="udpout:127.0.0.1:14550", enable=False, autopilot="ardupilot",
                 rate_hz=10.0, setpoint_timeout_s=0.5, set_mode=True, arm=False,
                 mode_delay_s=1.2, target_system=1, target_component=1, source_system=1,
                 source_component=191, baud=57600):
        gr.basic_block.__init__(self, name="mavlink_commander", in_sig=None, out_sig=None)
        self.commander = SetpointCommander(
            connection, enable=enable, autopilot=autopilot, rate_hz=rate_hz,
            setpoint_timeout_s=setpoint_timeout_s, set_mode=set_mode, arm=arm,
            mode_delay_s=mode_delay_s, target_system=target_system,
            target_component=target_component, source_system=source_system,
            source_component=source_component, baud=baud,
            log=self._log)
        self.message_port_register_in(pmt.intern("setpoints"))
        self.set_msg_handler(pmt.intern("setpoints"), self._on_setpoint)

    def _log(self, level, text):
        getattr(self.logger, level if level in ("info", "warn", "error") else "info")(text)

    def _on_setpoint(self, msg):
        try:
            self.commander.submit(from_pmt(msg))
        except (MessageError, ValueError) as exc:
            self.logger.warn(f"dropping malformed setpoint: {exc}")

    def start(self):
        self.commander.start()
        return True

    def stop(self):
        self.commander.stop()
        return True

    @property
    def stats(self):
        return dict(self.commander.stats)
