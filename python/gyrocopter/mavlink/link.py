"""The MAVLink link: pymavlink set-up, connections, the boot clock, the streaming thread.

Everything in the project that touches pymavlink goes through here
(docs/architecture.md, "Packages"; the facts relied on are in docs/field.md,
"MAVLink facts"):

* ``import_mavutil`` / ``dialect``: pymavlink reads ``MAVLINK20`` and
  ``MAVLINK_DIALECT`` when it is first imported; without them it sends
  MAVLink 1 until it first receives a MAVLink 2 packet, so they are set
  here, once, before the import (MAVLink 2, common dialect);
* ``open_connection``: a pymavlink connection that listens on or sends from
  127.0.0.1 unless ``allow_remote`` says otherwise; ``udpout`` sockets,
  which pymavlink leaves unbound (the kernel would bind them to every
  interface on the first send and accept datagrams from any host), are
  bound to loopback and connected to their destination, so only that peer
  can answer; optional MAVLink 2 signing (``SigningPolicy``);
* ``PeerFilter``: take messages only from the configured system/component;
* ``BootClock``: the ``time_boot_ms`` an autopilot or companion sends, on an
  injectable clock;
* ``StreamingThread``: the worker behind the commander, the telemetry
  source and the simulated vehicle: ``step(now)`` every period from its own
  thread, no exception ever escapes it (docs/architecture.md,
  "Conventions"), and tests call ``step`` with explicit times instead of
  starting the thread.
"""
from __future__ import annotations

import hashlib
import ipaddress
import os
import socket
import stat
import struct
import threading
import time

MAVLINK_DIALECT = "common"
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191     # the commander
MAV_COMP_ID_ONBOARD_COMPUTER2 = 192    # the telemetry source
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4


def _configure_environment():
    os.environ.setdefault("MAVLINK20", "1")
    os.environ.setdefault("MAVLINK_DIALECT", MAVLINK_DIALECT)


def import_mavutil():
    """pymavlink's mavutil, with MAVLink 2 and the common dialect selected first."""
    _configure_environment()
    from pymavlink import mavutil
    return mavutil


def dialect():
    """pymavlink's generated MAVLink 2 common dialect (message classes and enums)."""
    _configure_environment()
    from pymavlink.dialects.v20 import common
    return common


# --- clocks ---------------------------------------------------------------------

class BootClock:
    """Milliseconds since ``boot`` (MAVLink ``time_boot_ms``, uint32, wraps after 49.7 days)."""

    def __init__(self, clock=None):
        self.clock = clock or time.monotonic
        self.boot = self.clock()

    def seconds(self, now=None):
        return (self.clock() if now is None else now) - self.boot

    def ms(self, now=None):
        return int(self.seconds(now) * 1000.0) & 0xFFFFFFFF


# --- connection strings ----------------------------------------------------------

NETWORK_KINDS = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin", "mcast")


def parse_connection(connection):
    """(kind, host, port) of a network connection string, or ("serial"|"file", path, None)."""
    text = str(connection)
    kind, sep, rest = text.partition(":")
    if sep and kind in NETWORK_KINDS:
        host, _, port = rest.rpartition(":")
        try:
            port = int(port)
        except ValueError:
            raise ValueError(f"connection {text!r}: expected {kind}:HOST:PORT") from None
        if not (0 < port < 65536):
            raise ValueError(f"connection {text!r}: port must be 1..65535")
        return kind, host, port
    return ("serial" if text.startswith(("/dev/", "COM")) else "file"), text, None


def is_loopback_host(host):
    if host in ("localhost", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
        except OSError:
            return False


def check_loopback(connection, allow_remote, name="connection"):
    """ValueError unless a network connection stays on this computer (or ``allow_remote``)."""
    kind, host, _ = parse_connection(connection)
    if kind in ("serial", "file") or allow_remote:
        return
    if kind in ("udpbcast", "mcast") or not is_loopback_host(host):
        raise ValueError(
            f"{name}: {connection!r} reaches beyond this computer ({host or 'every interface'}); "
            f"MAVLink ports listen on / send from 127.0.0.1 unless allow_remote=True (anyone "
            f"who can reach an exposed port can inject poses or read the link: use a router "
            f"such as MAVProxy on this computer, or signing; docs/field.md, 'Know your peer')")


def open_connection(connection, source_system, source_component, baud=57600,
                    allow_remote=False, signing=None, name="connection"):
    """A pymavlink connection, loopback-only unless ``allow_remote``; see the module docstring.

    ``signing``: a SigningPolicy (or None) installed on the connection.
    """
    check_loopback(connection, allow_remote, name)
    mavutil = import_mavutil()
    conn = mavutil.mavlink_connection(connection, baud=baud, source_system=int(source_system),
                                      source_component=int(source_component),
                                      robust_parsing=True)
    kind, host, port = parse_connection(connection)
    if kind == "udpout":
        try:
            dest = (socket.gethostbyname(host), port)
            bind_host = "127.0.0.1" if is_loopback_host(dest[0]) else "0.0.0.0"
            conn.port.bind((bind_host, 0))
            conn.port.connect(dest)        # only the destination's datagrams are received
        except OSError:
            conn.close()
            raise
    if signing is not None:
        signing.install(conn)
    return conn


# --- knowing the peer ----------------------------------------------------------

class PeerFilter:
    """Accept messages from one system/component only; count the others by sender."""

    def __init__(self, system, component):
        for label, value in (("target_system", system), ("target_component", component)):
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                raise ValueError(f"{label} must be an integer 1..255, got {value!r}")
        self.system = int(system)
        self.component = int(component)
        self.strangers = 0
        self.stranger_ids = {}

    def accept(self, msg):
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (self.system, self.component):
            return True
        self.strangers += 1
        self.stranger_ids[src] = self.stranger_ids.get(src, 0) + 1
        return False


def bad_data_kind(msg):
    """'signature' for a frame refused by signing, else 'garbled' (a BAD_DATA message)."""
    return "signature" if "signature" in str(getattr(msg, "reason", "")).lower() else "garbled"


# --- MAVLink 2 signing ---------------------------------------------------------

def load_signing_key(path, log=None):
    """The 32-byte signing key for the passphrase in the file ``path``.

    The key is SHA-256 of the passphrase, as MAVProxy's ``signing setup``
    and QGroundControl derive it, so the same passphrase gives the same key
    on the autopilot (docs/field.md, "MAVLink 2 signing"). The file holds
    the passphrase on its first line (ASCII); keep it readable by its owner
    only (a warning otherwise). Never put the key in a flowgraph.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"signing_key_file: {path} not found")
    mode = os.stat(path).st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO) and log is not None:
        log("warn", f"signing_key_file: {path} is readable by other users; chmod 600 it")
    with open(path, "rb") as f:
        data = f.read(4096)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise ValueError(f"signing_key_file: {path}: the passphrase must be ASCII text") from None
    passphrase = text.splitlines()[0].strip() if text.strip() else ""
    if not passphrase:
        raise ValueError(f"signing_key_file: {path} is empty (write the passphrase on its first line)")
    return hashlib.sha256(passphrase.encode("ascii")).digest()


class SigningPolicy:
    """MAVLink 2 signing on a connection: sign what we send, accept only good signatures.

    Unsigned frames (including every MAVLink 1 frame) and frames whose
    signature or time stamp is wrong are refused (pymavlink turns them into
    BAD_DATA) and counted in ``counts``. The signature check replaces
    pymavlink's, which records a stream's time stamp before it checks the
    signature, so one forged frame with a far-future time stamp would make it
    refuse every later genuine frame of that stream.
    """

    def __init__(self, key):
        if not isinstance(key, (bytes, bytearray)) or len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self.key = bytes(key)
        self.counts = {"signed": 0, "unsigned": 0, "bad_signature": 0}
        self._last_bad = False

    @classmethod
    def from_file(cls, path, log=None):
        return None if not path else cls(load_signing_key(path, log))

    def install(self, conn):
        conn.setup_signing(self.key, sign_outgoing=True, allow_unsigned_callback=self._refuse)
        mav = conn.mav
        mav.check_signature = lambda buf, system, component: self._check(mav, buf, system, component)

    def _refuse(self, mav, msg_id):
        # called by pymavlink for an unsigned frame, and after _check refused one
        if self._last_bad:
            self._last_bad = False
        else:
            self.counts["unsigned"] += 1
        return False

    def _check(self, mav, msgbuf, system, component):
        digest = hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6]
        low, high = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        stamp = low + (high << 32)
        stream = (msgbuf[-13], system, component)
        last = mav.signing.stream_timestamps.get(stream)
        ok = digest == bytes(msgbuf[-6:])
        if ok and last is not None and stamp <= last:
            ok = False                       # replayed or reordered frame
        if ok and last is None and stamp + 6_000_000 < mav.signing.timestamp:
            ok = False                       # a new stream more than a minute old
        if not ok:
            self.counts["bad_signature"] += 1
            self._last_bad = True
            return False
        mav.signing.stream_timestamps[stream] = stamp
        mav.signing.timestamp = max(mav.signing.timestamp, stamp)
        self.counts["signed"] += 1
        return True


# --- the streaming thread --------------------------------------------------------

class StreamingThread:
    """Call ``step(now)`` every ``period_s`` from a daemon thread; nothing escapes it.

    Subclasses implement ``tick(now)`` (time-driven work: send, supervise)
    and may implement ``poll(now)`` (read what has arrived, without
    blocking), ``idle(timeout)`` (wait for the next step; the default
    sleeps, a reader may block on its link instead), ``open()``/``close()``
    and ``on_fault(where, exc, now)`` (what to do after an exception, e.g.
    send a hold). An exception in any of them is logged (the first three,
    then every 100th), counted in ``faults``, and the loop goes on.

    Tests drive an instance without its thread: ``open()``, then
    ``step(t)`` with explicit times (the ``clock`` passed to the
    constructor is only read by the thread), then ``close()``.
    """

    def __init__(self, name, period_s, clock=None, log=None):
        if not (period_s > 0):
            raise ValueError(f"{name}: period must be > 0, got {period_s!r}")
        self.thread_name = name
        self.period_s = float(period_s)
        self.clock = clock or time.monotonic
        self._log = log or (lambda level, text: None)
        self._stop_event = threading.Event()
        self._thread = None
        self.faults = 0

    # -- overridables ---------------------------------------------------------------
    def open(self):
        pass

    def close(self):
        pass

    def poll(self, now):
        pass

    def tick(self, now):
        raise NotImplementedError

    def idle(self, timeout):
        self._stop_event.wait(timeout)

    def on_fault(self, where, exc, now):
        pass

    # -- the loop ------------------------------------------------------------------
    def log(self, level, text):
        try:
            self._log(level, text)
        except Exception:  # noqa: BLE001  (a broken logger must not stop the link)
            pass

    def fault(self, where, exc, now):
        """Record an exception caught at ``where``; calls on_fault (itself guarded)."""
        self.faults += 1
        if self.faults <= 3 or self.faults % 100 == 0:
            self.log("error", f"{self.thread_name}: {where} failed ({type(exc).__name__}: {exc}); "
                              f"{self.faults} fault(s) so far, still running")
        try:
            self.on_fault(where, exc, now)
        except Exception as exc2:  # noqa: BLE001
            self.faults += 1
            if self.faults <= 3:
                self.log("error", f"{self.thread_name}: recovery after {where} failed too "
                                  f"({type(exc2).__name__}: {exc2})")

    def guarded(self, where, fn, *args):
        """Run fn(*args); an exception is a fault, never raised. Returns fn's result or None."""
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001
            self.fault(where, exc, args[0] if args else None)
            return None

    def step(self, now):
        """One cycle at time ``now``: poll, then tick; never raises."""
        self.guarded("receive", self.poll, now)
        self.guarded("tick", self.tick, now)

    def start(self):
        """Open and run the loop in a daemon thread; returns self."""
        if self._thread is not None:
            return self
        self.open()
        self._stop_event.clear()
        self._thread = threading.Thread(target=self._loop, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def serve(self, duration_s=None):
        """Open, run the loop in the calling thread until ``stop()`` or ``duration_s``, close."""
        self.open()
        self._stop_event.clear()
        try:
            self._loop(None if duration_s is None else self.clock() + float(duration_s))
        finally:
            self.guarded("close", lambda _: self.close(), None)

    def stop(self, timeout=2.0):
        """Stop the loop (thread or ``serve``); a thread is joined and its links closed."""
        self._stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
            self.guarded("close", lambda _: self.close(), None)

    @property
    def running(self):
        return self._thread is not None and self._thread.is_alive()

    def _loop(self, until=None):
        next_step = self.clock()
        while not self._stop_event.is_set():
            now = self.clock()
            if until is not None and now >= until:
                break
            if now >= next_step:
                self.step(now)
                next_step += self.period_s
                if next_step < now - self.period_s:   # fell behind (suspended): no burst
                    next_step = now
            try:
                self.idle(max(0.0, next_step - self.clock()))
            except Exception as exc:  # noqa: BLE001
                self.fault("wait", exc, now)
                self._stop_event.wait(min(self.period_s, 0.1))
