"""GNU Radio block: publish every message (PMT dict) as one JSON object per ZMQ frame.

The JSON publication beside GNU Radio's zeromq.pub_msg_sink (which sends
serialized PMT, readable only with GNU Radio or ``pmtwire``): any client with a
ZMQ library and a JSON parser can follow a flowgraph's pulses, estimates,
setpoints and poses, and ``gyrocopter monitor`` reads these frames as well.
Each frame is a UTF-8 JSON object with the message's own keys
(docs/architecture.md "Messages"); f64vectors become arrays, non-finite numbers
null (core.jsonutil.to_jsonable). A message that is not a PMT dict, or whose
JSON would exceed ``pmtwire.MAX_FRAME_BYTES`` (subscribers refuse larger
frames), is dropped with a warning and counted (``n_dropped``).

The PUB socket binds ``endpoint`` when the block is made (an endpoint in use or
malformed raises ValueError naming it). The default listens on 127.0.0.1 only;
binding another address exposes the feed (tag positions, the vehicle's path)
to anyone who can reach that port.
"""
from __future__ import annotations

import json
import threading

import pmt
from gnuradio import gr

from .core.jsonutil import to_jsonable
from .pmtdict import from_pmt
from .pmtwire import MAX_FRAME_BYTES

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5557"


def encode_json_frame(message):
    """A message dict -> the JSON frame (bytes) this block sends."""
    return json.dumps(to_jsonable(message), allow_nan=False, separators=(",", ":")).encode()


class json_pub_sink(gr.basic_block):
    """Message sink: each message as one JSON object on a ZMQ PUB socket (module docstring)."""

    def __init__(self, endpoint=DEFAULT_ENDPOINT, hwm=1000):
        gr.basic_block.__init__(self, name="json_pub_sink", in_sig=None, out_sig=None)
        import zmq
        if not isinstance(endpoint, str) or "://" not in endpoint:
            raise ValueError(f"endpoint must be a ZMQ endpoint such as {DEFAULT_ENDPOINT}, "
                             f"got {endpoint!r}")
        if isinstance(hwm, bool) or int(hwm) != hwm or hwm < 0:
            raise ValueError(f"hwm must be an integer >= 0 (frames queued per subscriber), got {hwm!r}")
        self.endpoint = endpoint
        self._lock = threading.Lock()
        self._sock = zmq.Context.instance().socket(zmq.PUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SNDHWM, int(hwm))
        try:
            self._sock.bind(endpoint)
        except zmq.ZMQError as exc:
            self._sock.close()
            raise ValueError(f"endpoint {endpoint}: cannot bind ({exc})") from None
        self.n_sent = 0
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self._on_msg)

    def _drop(self, why):
        self.n_dropped += 1
        if self.n_dropped <= 20 or self.n_dropped % 100 == 0:
            self.logger.warn(f"dropping message ({self.n_dropped} so far): {why}")

    def _on_msg(self, msg):
        try:
            frame = encode_json_frame(from_pmt(msg))
        except Exception as exc:  # noqa: BLE001  (not a dict, or a value JSON cannot hold)
            self._drop(exc)
            return
        if len(frame) > MAX_FRAME_BYTES:
            self._drop(f"JSON frame of {len(frame)} bytes exceeds {MAX_FRAME_BYTES}")
            return
        import zmq
        with self._lock:
            if self._sock is None:
                return
            try:
                self._sock.send(frame, zmq.NOBLOCK)
                self.n_sent += 1
            except zmq.ZMQError as exc:  # e.g. the high-water mark: PUB drops, so do we
                self._drop(exc)

    def close(self):
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
