"""GNU Radio block: write every message (PMT dict) as one JSON line to a file.

For headless flowgraphs (the GRC replay and simulator examples): pulses,
estimates or setpoints end up in a file that any tool reads
(``json.loads`` per line, pandas ``read_json(lines=True)``). f64vectors
become lists. A message that is not a PMT dict is dropped with a warning.
The file is flushed after every line, so it can be followed while the
flowgraph runs; an existing file is refused unless ``overwrite``.
"""
from __future__ import annotations

import json
import os

import pmt
from gnuradio import gr

from .core.files import refuse_overwrite
from .core.jsonutil import to_jsonable
from .pmtdict import from_pmt


class jsonl_sink(gr.basic_block):
    """Message sink writing JSON lines to ``path`` (see module docstring)."""

    def __init__(self, path, overwrite=False):
        gr.basic_block.__init__(self, name="jsonl_sink", in_sig=None, out_sig=None)
        path = str(path)
        if not path:
            raise ValueError("path: give the JSON-lines file to write")
        refuse_overwrite(path, overwrite, allow="the Overwrite parameter")
        parent = os.path.dirname(os.path.abspath(path))
        os.makedirs(parent, exist_ok=True)
        self.path = path
        self._f = open(path, "w")
        self.n_written = 0
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self._on_msg)

    def _on_msg(self, msg):
        try:
            d = from_pmt(msg)
        except ValueError as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping message: {exc}")
            return
        self._f.write(json.dumps(to_jsonable(d), default=str) + "\n")
        self._f.flush()
        self.n_written += 1

    def stop(self):
        if not self._f.closed:
            self._f.flush()
        return True

    def __del__(self):
        try:
            self._f.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
