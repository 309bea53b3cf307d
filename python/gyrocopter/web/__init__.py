"""Live map in the browser (docs/web_map.md): feed state, read-only HTTP/SSE server, page.

Used by ``gyrocopter monitor --web`` and the ``web_map`` GRC block. No GNU
Radio here.
"""
from __future__ import annotations

from .feed import Feed, check_origin, tag_status
from .server import DEFAULT_BIND, DEFAULT_PORT, WebMapServer

__all__ = ["Feed", "WebMapServer", "check_origin", "tag_status", "DEFAULT_BIND",
           "DEFAULT_PORT", "parse_origin", "serve_monitor"]


def parse_origin(text, option="--origin"):
    """'LAT,LON[,ALT]' (deg, deg, m) -> checked tuple; ValueError naming the option."""
    if not text:
        raise ValueError(f"{option}: the web map needs the geodetic origin of the ENU frame "
                         f"as LAT,LON[,ALT] (deg, deg, m), e.g. -35.47,138.47,150")
    try:
        return check_origin(str(text).split(","))
    except ValueError:
        raise ValueError(f"{option} must be LAT,LON[,ALT] with finite degrees in range, "
                         f"got {text!r}") from None


class _MonitorLink:
    """Hands what the monitor decodes to a web map; ``close()`` ends it."""

    def __init__(self, server):
        self.server = server

    @property
    def url(self):
        return self.server.url

    def close(self):
        self.server.close()


def serve_monitor(state, origin, bind=DEFAULT_BIND, port=DEFAULT_PORT, utc_offset_s=0.0):
    """Start a web map fed by a monitor's ``MonitorState``.

    ``state.add(d)`` (the monitor's one entry point for a decoded message,
    which returns the message kind) is wrapped so that every message it
    records also reaches the page; the monitor's own decoding, counting and
    table are untouched. ``utc_offset_s``: flight UTC minus the feed's
    receiver time (a replay's recording start; 0 live), for "last heard".
    The page's confirmation clips (Listen) come from the channel_iq messages
    of the feed (``state.clip_history``): a flowgraph that publishes its
    detector's ``channel_iq`` on ZMQ (docs/web_map.md "Confirmation clip").
    """
    feed = Feed(parse_origin(origin) if origin is None or isinstance(origin, str)
                else check_origin(origin), utc_offset_s=utc_offset_s)
    from ..analysis.channel_clips import clip_bytes

    def clips(tag, kind):
        # the feed's channel_iq (the detector's, over ZMQ) that the monitor keeps
        return clip_bytes(state.clip_history, tag, kind, feed.tag_name(tag))

    server = WebMapServer(feed, bind=bind, port=port, clips=clips).start()
    record = state.add

    def add_and_publish(d):
        kind = record(d)
        if kind != "channel_iq":         # kept by the state for the clips, not a feed event
            feed.publish(kind, d)
        return kind

    state.add = add_and_publish
    return _MonitorLink(server)
