"""The canvas of .grc files as GNU Radio Companion draws it.

    xvfb-run -a python3 scripts/grc_canvas.py FILE.grc ...         # JSON rectangles
    xvfb-run -a python3 scripts/grc_canvas.py --overlaps FILE.grc  # list overlaps, exit 1 if any
    xvfb-run -a python3 scripts/grc_canvas.py --fix FILE.grc ...   # move blocks apart, in place

Rectangles are every enabled block's, ports included, and its comment's
(GRC's default view: variables and comments shown), as
{file: [[label, x0, y0, x1, y1], ...]}. They come from GRC's own GUI
classes (gnuradio.grc.gui), so sizes are GRC's, not guessed; a display is
needed (the tests use xvfb-run). ``--fix`` keeps the flowgraph's reading
order: options, imports and variables in rows at the top, the other blocks
below in their original order, each pushed down until nothing overlaps.
"""
import argparse
import json
import re
import sys

import gi

gi.require_version("Gtk", "3.0")
gi.require_version("PangoCairo", "1.0")
from gi.repository import Gtk  # noqa: E402

from gnuradio import gr  # noqa: E402
from gnuradio.grc.gui.Platform import Platform  # noqa: E402

GRID = 8          # GRC's canvas grid (px)
GAP = 16          # free space kept between two footprints (px)
ROW_WIDTH = 1800  # where the rows of variables wrap (px)


def _drawn_blocks(platform, path):
    fg = platform.make_flow_graph(path)
    fg.rewrite()
    fg.validate()
    # GRC's default view draws every enabled block, variables included.
    blocks = [b for b in fg.blocks if b.enabled]
    for b in blocks:
        b.create_labels()
        b.create_shapes()
        b.create_comment_layout()
    return blocks


def _label(b):
    return "options" if b.key == "options" else b.name


def _footprint(b):
    """Block, ports and comment, relative to the block's coordinate."""
    x, y = b.coordinate
    x0, y0, x1, y1 = b.get_extents()
    if b.comment and b.comment.strip():
        c0, c1, c2, c3 = b.get_extents_comment()
        x0, y0, x1, y1 = min(x0, c0), min(y0, c1), max(x1, c2), max(y1, c3)
    return x0 - x, y0 - y, x1 - x, y1 - y


def block_rectangles(platform, path):
    rects = []
    for b in _drawn_blocks(platform, path):
        rects.append([_label(b)] + [float(v) for v in b.get_extents()])
        if b.comment and b.comment.strip():
            rects.append([_label(b) + " (comment)"] + [float(v) for v in b.get_extents_comment()])
    return rects


def overlaps(rects):
    """Pairs of labels whose rectangles intersect (touching edges do not count)."""
    found = []
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            if a[1] < b[3] and b[1] < a[3] and a[2] < b[4] and b[2] < a[4]:
                found.append((a[0], b[0]))
    return found


def _snap(v):
    return int(GRID * round(v / GRID))


def fixed_layout(platform, path):
    """New coordinates {label: (x, y)} with no two footprints overlapping."""
    blocks = _drawn_blocks(platform, path)
    header = [b for b in blocks if b.is_variable or b.is_import or b.key == "options"]
    header.sort(key=lambda b: (b.key != "options", b.is_variable, b.coordinate[1], b.coordinate[0]))
    body = sorted((b for b in blocks if b not in header), key=lambda b: (b.coordinate[1], b.coordinate[0]))
    placed, coords = [], {}

    def collides(r):
        return any(r[0] < p[2] + GAP and p[0] < r[2] + GAP and r[1] < p[3] + GAP and p[1] < r[3] + GAP
                   for p in placed)

    def place(b, cx, cy):
        fx0, fy0, fx1, fy1 = _footprint(b)
        cx, cy = _snap(max(cx, GRID - fx0)), _snap(cy)
        while collides((cx + fx0, cy + fy0, cx + fx1, cy + fy1)):
            cy += GRID
        coords[_label(b)] = (cx, cy)
        placed.append((cx + fx0, cy + fy0, cx + fx1, cy + fy1))
        return cx + fx1, cy + fy1

    x, y, row_bottom = GRID, GRID, GRID
    for b in header:
        fx0, fy0, fx1, fy1 = _footprint(b)
        if x > GRID and x + (fx1 - fx0) > ROW_WIDTH:
            x, y = GRID, row_bottom + GAP + GRID
        right, bottom = place(b, x - fx0, y - fy0)
        x, row_bottom = right + GAP + GRID, max(row_bottom, bottom)
    top = row_bottom + 3 * GAP
    old_top = min((b.coordinate[1] + _footprint(b)[1] for b in body), default=0)
    for b in body:
        place(b, b.coordinate[0], b.coordinate[1] - old_top + top)
    return coords


def write_coordinates(path, coords):
    """Rewrite each block's ``coordinate: [x, y]`` line in the .grc text."""
    lines = open(path).read().split("\n")
    label = None
    for i, line in enumerate(lines):
        m = re.match(r"^- name: (\S+)", line)
        if m:
            label = m.group(1)
        elif line.startswith("options:"):
            label = "options"
        elif line and not line.startswith((" ", "-")):
            label = None
        elif label in coords and re.match(r"^    coordinate: \[", line):
            lines[i] = "    coordinate: [%d, %d]" % coords[label]
    open(path, "w").write("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--overlaps", action="store_true", help="list overlapping pairs; exit 1 if any")
    ap.add_argument("--fix", action="store_true", help="move blocks so that nothing overlaps (in place)")
    args = ap.parse_args(argv)
    # GRC's canvas looks for the running Gtk.Application's main window; there
    # is none here, so its context menu has nothing to attach to.
    app = Gtk.Application(application_id="org.gyrocopter.grccanvas")
    app.register(None)
    Gtk.Menu.attach_to_widget = lambda menu, widget, *a: None
    platform = Platform(version=gr.version(),
                        version_parts=(gr.major_version(), gr.api_version(), gr.minor_version()),
                        prefs=gr.prefs(), install_prefix=gr.prefix())
    platform.build_library()
    if args.fix:
        for p in args.paths:
            write_coordinates(p, fixed_layout(platform, p))
    rects = {p: block_rectangles(platform, p) for p in args.paths}
    if args.overlaps:
        bad = {p: overlaps(r) for p, r in rects.items()}
        for p, pairs in bad.items():
            for a, b in pairs:
                print(f"{p}: {a} overlaps {b}")
        return 1 if any(bad.values()) else 0
    print(json.dumps(rects))
    return 0


if __name__ == "__main__":
    sys.exit(main())
