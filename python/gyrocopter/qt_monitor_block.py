"""GNU Radio block: a QT panel with the tag table and a live map.

For the QT GUI variants of the example flowgraphs: connect pulses,
estimates, setpoints and poses to its one message input (messages are told
apart by their keys, ``core.messages.classify``, in the ``MonitorState`` it
shares with `gyrocopter monitor`). The widget shows the vehicle and the last
setpoint on a status line and the tag table, one row per tag, with the
columns of the one tag record (mission.result.tag_result): status,
latitude/longitude (ENU metres without an ``origin``), the 95 % ellipse's
semi-axes and major-axis direction, last heard (UTC with a ``start_epoch``)
and its RSSI, pulses used. The map (``analysis.maps``: vehicle path, pulses
at the vehicle position, estimates with 95 % ellipses, latitude/longitude
ticks and a scale bar with an origin) sits under the table, or, with
``separate_map``, in a widget of its own (``map_widget``) that the flowgraph
places with a second GUI hint. Both are redrawn every ``refresh_s`` by a QT
timer in the GUI thread; messages are only recorded in the block's thread.
"""
from __future__ import annotations

import threading

import pmt
from gnuradio import gr

from .core.validate import positive
from .mission.result import table_cells
from .monitor_state import MonitorState
from .pmtdict import from_pmt

# the tag table's columns (mission.result.table_cells); the position columns
# are east/north (m) when the panel has no geodetic origin
COLUMNS = ("tag", "name", "carrier (MHz)", "status", "latitude", "longitude", "95% axes (m)",
           "axis (deg)", "estimate (UTC)", "last heard (UTC)", "RSSI (dB)", "pulses used")
ENU_COLUMNS = {"latitude": "east (m)", "longitude": "north (m)"}
MAX_VISIBLE_ROWS = 12          # the table grows to show this many tags, then scrolls


def columns(geodetic):
    return tuple(c if geodetic else ENU_COLUMNS.get(c, c) for c in COLUMNS)


class qt_monitor(gr.basic_block):
    """Tag table + map of the messages it receives (see module docstring).

    Parameters
    ----------
    area : (xmin, xmax, ymin, ymax) ENU m drawn as the search area (None: none).
    refresh_s : redraw period, s.
    show_map : False = table only (cheaper).
    origin : (lat, lon[, alt]) of the ENU frame of the messages, or None.
    start_epoch : UNIX seconds of receiver time 0 (a recording's first
        sample; 0.0 when the receiver clock is UNIX time, as UHD's rx_time
        from the PC clock), or None: the table then shows receiver seconds.
    tag_names : names by tag index (default tag<k>).
    tag_freqs : the expected tags' carriers (Hz): each is listed from the start
        (searching) with its nominal carrier; None: tags appear once heard.
    separate_map : the map in its own widget ``map_widget`` (GRC: Map GUI Hint).
    """

    def __init__(self, area=None, refresh_s=1.0, show_map=True, origin=None, start_epoch=None,
                 tag_names=None, separate_map=False, tag_freqs=None):
        gr.basic_block.__init__(self, name="qt_monitor", in_sig=None, out_sig=None)
        positive("refresh_s (s)", refresh_s)
        self.state = MonitorState(origin=origin, start_epoch=start_epoch, tag_names=tag_names,
                                  tag_freqs=tag_freqs)
        self.lock = threading.Lock()
        self.n_dropped = 0
        self.message_port_register_in(pmt.intern("in"))
        self.set_msg_handler(pmt.intern("in"), self._on_msg)
        self.widget, self.map_widget = _MonitorWidgets(self, area, refresh_s, show_map,
                                                       separate_map)

    def _on_msg(self, msg):
        try:
            d = from_pmt(msg)
        except ValueError as exc:
            self.n_dropped += 1
            self.logger.warn(f"dropping message: {exc}")
            return
        with self.lock:
            self.state.add(d)

    def table_rows(self):
        """The rows the table shows now ({column: text} per tag); for tests and tools."""
        with self.lock:
            records = self.state.records()
        geo = self.state.origin is not None
        return [{c: table_cells(r).get(c, "-") for c in columns(geo)} for r in records]


def _MonitorWidgets(block, area, refresh_s, show_map, separate_map):
    """Build the QWidgets (imports PyQt5 and matplotlib only when a GUI is made):
    (table widget, map widget or None)."""
    from PyQt5 import QtCore, QtWidgets

    origin = block.state.origin
    cols = columns(origin is not None)

    class MapWidget(QtWidgets.QWidget):
        def __init__(self):
            super().__init__()
            from matplotlib.backends.backend_qt5agg import FigureCanvasQTAgg
            from matplotlib.figure import Figure
            layout = QtWidgets.QVBoxLayout(self)
            layout.setContentsMargins(0, 0, 0, 0)
            self.figure = Figure(figsize=(5, 5), layout="constrained")
            self.ax = self.figure.add_subplot(111)
            self.canvas = FigureCanvasQTAgg(self.figure)
            self.canvas.setMinimumSize(300, 300)
            layout.addWidget(self.canvas)

        def draw(self, path, pulses, estimates, t_last):
            from .analysis.maps import draw_feed
            draw_feed(self.ax, path, pulses, estimates, area=area, labels=False, origin=origin,
                      title="" if t_last is None else f"t = {t_last:.1f} s")
            self.canvas.draw_idle()

    class MonitorWidget(QtWidgets.QWidget):
        def __init__(self, map_widget):
            super().__init__()
            layout = QtWidgets.QVBoxLayout(self)
            self.status = QtWidgets.QLabel("waiting for messages")
            layout.addWidget(self.status)
            self.table = QtWidgets.QTableWidget(0, len(cols))
            self.table.setHorizontalHeaderLabels(cols)
            self.table.verticalHeader().setVisible(False)
            self.table.setEditTriggers(QtWidgets.QAbstractItemView.NoEditTriggers)
            self.table.setSizePolicy(QtWidgets.QSizePolicy.Expanding,
                                     QtWidgets.QSizePolicy.Fixed)
            layout.addWidget(self.table)
            self.map = map_widget
            self.embedded_map = map_widget is not None and not separate_map
            if self.embedded_map:
                layout.addWidget(map_widget, stretch=2)
            else:
                layout.addStretch(0)
            self._fit_rows(3)
            self.timer = QtCore.QTimer(self)
            self.timer.timeout.connect(self.refresh)
            self.timer.start(int(1000 * refresh_s))

        @property
        def canvas(self):
            return None if self.map is None else self.map.canvas

        @property
        def ax(self):
            return None if self.map is None else self.map.ax

        def _fit_columns(self):
            """Columns as wide as their text; spread over the width when there is room."""
            t = self.table
            hdr = t.horizontalHeader()
            t.resizeColumnsToContents()
            n = hdr.count()
            spare = t.viewport().width() - sum(hdr.sectionSize(j) for j in range(n))
            if n and spare > 0:
                for j in range(n):
                    hdr.resizeSection(j, hdr.sectionSize(j) + spare // n)

        def _fit_rows(self, n):
            """Height for ``n`` rows (at most MAX_VISIBLE_ROWS, then it scrolls)."""
            t = self.table
            rows = max(3, min(n, MAX_VISIBLE_ROWS))
            h = (t.horizontalHeader().sizeHint().height() + 2 * t.frameWidth()
                 + rows * t.verticalHeader().defaultSectionSize())
            if t.horizontalScrollBar().isVisible():
                h += t.horizontalScrollBar().sizeHint().height()
            t.setFixedHeight(h)

        def refresh(self):
            with block.lock:
                st = block.state
                records = st.records()
                status = st.status_lines()
                snapshot = None
                if self.map is not None:
                    snapshot = (list(st.path), list(st.pulses),
                                {k: r["estimate"] for k, r in st.tags.items() if r["estimate"]},
                                st.t_last)
            self.status.setText("\n".join(status))
            self.table.setRowCount(len(records))
            for i, rec in enumerate(records):
                cells = table_cells(rec)
                for j, col in enumerate(cols):
                    item = QtWidgets.QTableWidgetItem(cells.get(col, "-"))
                    if col != "status":
                        item.setTextAlignment(QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter)
                    self.table.setItem(i, j, item)
            self._fit_columns()
            self._fit_rows(len(records))
            # a canvas not laid out yet (hidden tab, offscreen) has no size to draw into
            if snapshot is not None and self.canvas.width() > 10 and self.canvas.height() > 10:
                self.map.draw(*snapshot)

    map_widget = MapWidget() if show_map else None
    table = MonitorWidget(map_widget)
    return table, (map_widget if separate_map else None)
