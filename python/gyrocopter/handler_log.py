"""What a block's message handler says about the messages it drops.

A handler never dies (docs/architecture.md "Components"): a malformed message is
dropped, counted and warned about, the warnings rate-limited (every one of the
first ``WARN_FIRST``, then one in ``WARN_EVERY``) so a flood cannot drown the
log; an unexpected exception is logged with its traceback and the handler goes
on. The blocks keep their own counters (``n_dropped``, ``n_errors``) and call
these. No GNU Radio import.
"""
from __future__ import annotations

import traceback

WARN_FIRST = 20
WARN_EVERY = 100


def warn_now(n):
    """Whether the n-th drop (1-based) is warned about."""
    return n <= WARN_FIRST or n % WARN_EVERY == 0


def traceback_text(exc, limit=4):
    """The exception's traceback, its last ``limit`` frames, as text for the log."""
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=limit))


def drop_malformed(block, what, exc):
    """Count a malformed ``what`` in ``block.n_dropped`` and warn (rate-limited)."""
    block.n_dropped += 1
    if warn_now(block.n_dropped):
        block.logger.warn(f"dropping malformed {what} ({block.n_dropped} so far): {exc}")


def drop_on_error(block, what, exc):
    """An unexpected exception while handling a ``what``: counted in ``block.n_dropped``
    and ``block.n_errors``, logged with its traceback."""
    block.n_dropped += 1
    block.n_errors += 1
    block.logger.error(f"error handling a {what} (dropped, handler continues): {exc!r}\n"
                       f"{traceback_text(exc)}")
