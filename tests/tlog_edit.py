"""Test helper: rewrite a .tlog record by record (bad-data tests, tests/test_bad_data.py).

``rewrite_tlog(src, dst, edit)`` reads ``src`` with the project's reader and
calls ``edit(stamp, msg)`` for each record; it returns a list of
``(stamp, msg, src_system, src_component)`` to write in its place (empty:
drop the record). Messages are packed again as MAVLink 2 with the given
sender ids, so tests can add another system's messages, shift fields or cut
the log without hand-made bytes.
"""
import copy
import struct

from gnuradio.gyrocopter.mavlink.link import dialect
from gnuradio.gyrocopter.recordings.tlog_io import read_tlog


def rewrite_tlog(src, dst, edit):
    mavlink = dialect()
    senders = {}
    n = 0
    with open(dst, "wb") as f:
        for stamp, msg in read_tlog(src):
            for out in edit(stamp, msg):
                t, m, sysid, compid = out
                mav = senders.get((sysid, compid))
                if mav is None:
                    mav = senders[(sysid, compid)] = mavlink.MAVLink(None, srcSystem=sysid,
                                                                     srcComponent=compid)
                m = copy.copy(m)
                m.pack(mav, force_mavlink1=False)
                f.write(struct.pack(">Q", int(round(t * 1e6))) + m.get_msgbuf())
                n += 1
    return n


def keep(stamp, msg):
    """The identity edit: the record as it was, from its own sender."""
    return [(stamp, msg, msg.get_srcSystem(), msg.get_srcComponent())]
