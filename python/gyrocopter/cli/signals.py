"""SIGTERM and SIGHUP end a `gyrocopter` command like Ctrl-C (docs/cli.md).

systemd's stop, `timeout` and a closed SSH session send SIGTERM or SIGHUP;
``install_stop_signals`` makes them raise ``Terminated`` (a
KeyboardInterrupt) in the main thread, so every command that keeps partial
results on Ctrl-C keeps them on those too (marked ``complete: false``), and
exits with 128 + the signal's number.
"""
from __future__ import annotations

import signal
import threading

EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
# signals that end a command like Ctrl-C (systemd's stop, `timeout`, a closed SSH session)
STOP_SIGNALS = ("SIGTERM", "SIGHUP")


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where Ctrl-C's KeyboardInterrupt would be, so
    every command ends as on Ctrl-C (partial results marked incomplete)."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def install_stop_signals():
    """SIGTERM and SIGHUP raise Terminated in the main thread (like Ctrl-C)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for name in STOP_SIGNALS:
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, None):
            signal.signal(sig, _raise_terminated)


def interrupted_status(exc):
    """Exit status of a command ended by Ctrl-C (130) or a stop signal (128 + signal)."""
    return 128 + exc.signum if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def interrupted_by(exc):
    """'Ctrl-C' or the signal's name, for the messages."""
    return signal.Signals(exc.signum).name if isinstance(exc, Terminated) else "Ctrl-C"
