"""Run a grcc-generated QT GUI flowgraph as an operator would, then look at it.

    python3 gui_flowgraph_probe.py FLOWGRAPH.py RESULT.json SHOT.png WAIT_S -- [flowgraph options]

The flowgraph's own ``main()`` runs (its options, its window-size snippet,
its QApplication), with its top block subclassed only to add a timer: after
WAIT_S seconds the probe takes a screenshot of the whole (virtual) screen
with ImageMagick's ``import -window root``, measures the window with
``xwininfo -name TITLE`` (what the X server says, not what QT thinks),
grabs each QT widget of interest into a PNG of its own (the waterfall and
the map, for the test to inspect), reads every qt_monitor panel's table
cells (the QTableWidget itself), writes it all to RESULT.json and ends the
flowgraph. Used by tests/test_gui_flowgraphs.py under xvfb-run.
"""
import importlib.util
import json
import os
import re
import subprocess
import sys


def load(path):
    spec = importlib.util.spec_from_file_location("flowgraph_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def xwininfo(title):
    out = subprocess.run(["xwininfo", "-name", title], capture_output=True, text=True).stdout
    vals = dict(re.findall(r"^\s*(Width|Height|Absolute upper-left X|Absolute upper-left Y):\s*(-?\d+)",
                           out, re.M))
    return {k: int(v) for k, v in vals.items()}, out


def main(argv):
    sep = argv.index("--")
    script, result_path, shot, wait_s = argv[:sep]
    fg_args = argv[sep + 1:]
    mod = load(script)
    from PyQt5 import Qt, QtCore

    from gnuradio.gyrocopter.qt_monitor_block import qt_monitor

    base = mod.main.__defaults__[0]            # main(top_block_cls=<the flowgraph>, options=None)
    out_dir = os.path.dirname(os.path.abspath(result_path))

    class Probe(base):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            QtCore.QTimer.singleShot(int(1000 * float(wait_s)), self._probe)

        def _probe(self):
            res = {"title": self.windowTitle(), "qt_size": [self.width(), self.height()],
                   "panels": {}, "widgets": {}}
            try:
                Qt.QApplication.processEvents()
                geom, raw = xwininfo(self.windowTitle())
                res["xwininfo"], res["xwininfo_text"] = geom, raw
                proc = subprocess.run(["import", "-window", "root", shot], capture_output=True,
                                      text=True, timeout=60)
                res["import_rc"], res["import_err"] = proc.returncode, proc.stderr[-2000:]
                for name, blk in vars(self).items():
                    if isinstance(blk, qt_monitor):
                        w = blk.widget
                        t = w.table
                        res["panels"][name] = {
                            "columns": [t.horizontalHeaderItem(j).text()
                                        for j in range(t.columnCount())],
                            "rows": [[t.item(i, j).text() if t.item(i, j) else ""
                                      for j in range(t.columnCount())]
                                     for i in range(t.rowCount())],
                            "table_visible_height": t.height(),
                            "table_rows_height": t.horizontalHeader().height()
                            + sum(t.rowHeight(i) for i in range(t.rowCount())),
                            "state_rows": blk.table_rows()}
                        if blk.map_widget is not None:
                            res["widgets"][name + "_map"] = self._grab(blk.map_widget, name + "_map")
                for name in ("_waterfall_win", "_freq_win"):
                    w = getattr(self, name, None)
                    if w is not None:
                        res["widgets"][name.strip("_")] = self._grab(w, name.strip("_"))
            except Exception as exc:  # noqa: BLE001  (reported to the test, not swallowed)
                res["error"] = f"{type(exc).__name__}: {exc}"
            with open(result_path, "w") as f:
                json.dump(res, f, indent=1)
            self.stop()
            self.wait()
            Qt.QApplication.quit()

        def _grab(self, widget, name):
            """The widget as a PNG, where it is in the window, and where its plot
            canvas (Qwt's or matplotlib's, the largest one) is in the PNG."""
            from PyQt5 import QtWidgets

            path = os.path.join(out_dir, name + ".png")
            widget.grab().save(path)
            pos = widget.mapTo(self, QtCore.QPoint(0, 0))
            out = {"png": path, "x": pos.x(), "y": pos.y(), "width": widget.width(),
                   "height": widget.height()}
            canvases = [c for c in widget.findChildren(QtWidgets.QWidget)
                        if c.isVisible() and "Canvas" in (type(c).__name__
                                                          + c.metaObject().className())]
            if canvases:
                c = max(canvases, key=lambda w: w.width() * w.height())
                p = c.mapTo(widget, QtCore.QPoint(0, 0))
                out["canvas"] = [p.x(), p.y(), c.width(), c.height()]
            return out

    options = mod.argument_parser().parse_args(fg_args)
    mod.main(top_block_cls=Probe, options=options)


if __name__ == "__main__":
    main(sys.argv[1:])
