"""GNU Radio block: a QT panel with the pulse/estimate table and a live map.

For the QT GUI variants of the example flowgraphs: connect pulses,
estimates, setpoints and poses to its one message input (messages are told
apart by their keys, ``core.messages.classify``, in the ``MonitorState`` it
shares with `gyrocopter monitor`). The widget shows a table (per tag:
pulses, pulses with a pose, last RSSI and SNR, estimate, sqrt det(cov),
localized), the last setpoint, and a matplotlib map (``analysis.maps``:
vehicle path, pulses at the vehicle position, estimates with 2-sigma
ellipses), redrawn every ``refresh_s`` by a QT timer
in the GUI thread; messages are only recorded in the block's thread.
"""
from __future__ import annotations

import math
import threading

import pmt
from gnuradio import gr

from .core.validate import positive
from .monitor_state import MonitorState
from .pmtdict import from_pmt

COLUMNS = ("tag", "pulses", "w/ pose", "RSSI (dB)", "SNR (dB)", "x (m)", "y (m)",
           "sqrt det (m^2)", "localized")


class qt_monitor(gr.basic_block):
    """Table + map of the messages it receives (see module docstring).

    Parameters
    ----------
    area : (xmin, xmax, ymin, ymax) ENU m drawn as the search area (None: none).
    refresh_s : redraw period, s.
    show_map : False = table only (cheaper).
    """

    def __init__(self, area=None, refresh_s=1.0, show_map=True):
        gr.basic_block.__init__(self, name="qt_monitor", in_sig=None, out_sig=None)
        positive("refresh_s (s)", refresh_s)
        self.state = MonitorState()
        self.lock = threading.Lock()
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self._on_msg)
        self.widget = _MonitorWidget(self, area, refresh_s, show_map)

    def _on_msg(self, msg):
        try:
            d = from_pmt(msg)
        except ValueError as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping message: {exc}")
            return
        with self.lock:
            self.state.add(d)


def _MonitorWidget(block, area, refresh_s, show_map):
    """Build the QWidget (imports PyQt5 and matplotlib only when a GUI is made)."""
    from PyQt5 import QtCore, QtWidgets

    class MonitorWidget(QtWidgets.QWidget):
        def __init__(self):
            super().__init__()
            layout = QtWidgets.QVBoxLayout(self)
            self.status = QtWidgets.QLabel("waiting for messages")
            layout.addWidget(self.status)
            self.table = QtWidgets.QTableWidget(0, len(COLUMNS))
            self.table.setHorizontalHeaderLabels(COLUMNS)
            self.table.verticalHeader().setVisible(False)
            layout.addWidget(self.table)
            self.canvas = None
            if show_map:
                from matplotlib.backends.backend_qt5agg import FigureCanvasQTAgg
                from matplotlib.figure import Figure
                self.figure = Figure(figsize=(5, 5))
                self.ax = self.figure.add_subplot(111)
                self.canvas = FigureCanvasQTAgg(self.figure)
                self.canvas.setMinimumSize(300, 300)
                layout.addWidget(self.canvas, stretch=2)
            self.timer = QtCore.QTimer(self)
            self.timer.timeout.connect(self.refresh)
            self.timer.start(int(1000 * refresh_s))

        def refresh(self):
            with block.lock:
                st = block.state
                rows = []
                for k in sorted(st.tags):
                    r = st.tags[k]
                    lp, e = r["last_pulse"], r["estimate"]
                    rows.append([str(k), str(r["pulses"]), str(r["with_pose"]),
                                 f"{lp['rssi_db']:.1f}" if lp else "-",
                                 f"{lp['snr_db']:.1f}" if lp else "-",
                                 f"{e['x']:.1f}" if e else "-", f"{e['y']:.1f}" if e else "-",
                                 f"{math.sqrt(max(e['det_cov'], 0.0)):.0f}" if e else "-",
                                 ("yes" if e["localized"] else "no") if e else "-"])
                status = st.table().splitlines()[:3]
                snapshot = None
                if self.canvas is not None:
                    snapshot = (list(st.path), list(st.pulses),
                                {k: r["estimate"] for k, r in st.tags.items() if r["estimate"]},
                                st.t_last)
            self.status.setText("\n".join(s for s in status if not s.lstrip().startswith("tag")))
            self.table.setRowCount(len(rows))
            for i, row in enumerate(rows):
                for j, text in enumerate(row):
                    self.table.setItem(i, j, QtWidgets.QTableWidgetItem(text))
            # a canvas not laid out yet (hidden tab, offscreen) has no size to draw into
            if snapshot is not None and self.canvas.width() > 10 and self.canvas.height() > 10:
                self._draw(*snapshot)

        def _draw(self, path, pulses, estimates, t_last):
            from .analysis.maps import draw_feed
            draw_feed(self.ax, path, pulses, estimates, area=area, labels=False,
                      title="" if t_last is None else f"t = {t_last:.1f} s")
            self.canvas.draw_idle()

    return MonitorWidget()
