"""GNU Radio block: write every message (PMT dict) as one JSON line to a file.

For headless flowgraphs (the GRC replay and simulator examples): pulses,
estimates or setpoints end up in a file that any tool reads
(``json.loads`` per line, pandas ``read_json(lines=True)``). f64vectors
become lists. A message that is not a PMT dict is dropped with a warning.
The file grows under its final name through ``core.jsonlines.
JsonLinesWriter``: every line is flushed at once and the file fsync'ed at
least once a second, so it can be followed while the flowgraph runs and a
kill leaves every line written (a torn last line at worst, which
``core.jsonlines.read_json_lines`` skips). A write error (a full disk) is
logged naming the file, and later messages are dropped and counted; the
flowgraph keeps running. An existing file is refused unless ``overwrite``.
"""
from __future__ import annotations

import pmt
from gnuradio import gr

from .core.jsonlines import JsonLinesWriter
from .pmtdict import from_pmt


class jsonl_sink(gr.basic_block):
    """Message sink writing JSON lines to ``path`` (see module docstring)."""

    def __init__(self, path, overwrite=False):
        gr.basic_block.__init__(self, name="jsonl_sink", in_sig=None, out_sig=None)
        path = str(path)
        if not path:
            raise ValueError("path: give the JSON-lines file to write")
        self.path = path
        self._writer = JsonLinesWriter(path, force=overwrite, allow="the Overwrite parameter")
        self.n_written = 0
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self._on_msg)

    def _on_msg(self, msg):
        try:
            d = from_pmt(msg)
            if self._writer.write(d):
                self.n_written += 1
            else:
                self.n_dropped += 1
        except OSError as exc:      # a full disk: logged once, the flowgraph goes on
            self.n_dropped += 1
            self.logger.error(f"stopped writing: {exc.filename}: {exc.strerror}")
        except ValueError as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping message: {exc}")

    def stop(self):
        try:
            self._writer.sync()
        except OSError as exc:
            self.logger.error(f"stopped writing: {exc.filename}: {exc.strerror}")
        return True

    def __del__(self):
        try:
            self._writer.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
